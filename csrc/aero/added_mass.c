// The added mass's state: the rates of each geom frame's motion, a backward
// difference over the last time step, kept in plugin_state (layout: aero.h).

#include <string.h>

#include "aero/aero.h"

// 1 if the instance keeps state for its added mass.
int has_state(const Aero* aero) {
  return aero->model == MODEL_QUASISTEADY && aero->added_mass;
}

// How the state relates to d's time: nothing stored (or an earlier flight's
// later time), an earlier time to difference against, or this time again.
int state_mode(const mjtNum* state, double time) {
  if (state[1] == 0 || time < state[0]) return STATE_FRESH;
  return time > state[0] ? STATE_ADVANCE : STATE_SAME;
}

// The rates of the geom frame's velocity and angular velocity (geom frame) for
// slot, a backward difference over the last step; updates the stored ones.
void geom_rates(mjtNum* state, int slot, int mode, double time, const double v[3],
                const double w[3], double rate[6]) {
  mjtNum* stored = state + 2 + NSLOT_STATE * slot;
  if (mode == STATE_SAME) {
    for (int j = 0; j < 6; j++) rate[j] = stored[6 + j];
    return;
  }
  double now[6] = {v[0], v[1], v[2], w[0], w[1], w[2]};
  double dt = time - state[0];
  for (int j = 0; j < 6; j++) {
    rate[j] = mode == STATE_ADVANCE ? (now[j] - stored[j]) / dt : 0;
    stored[j] = now[j];
    stored[6 + j] = rate[j];
  }
}

// Number of geoms of the bodies of instance (the added mass's state slots).
static int instance_ngeom(const mjModel* m, int instance) {
  int n = 0;
  for (int b = 0; b < m->nbody; b++) {
    if (m->body_plugin[b] == instance) n += m->body_geomnum[b];
  }
  return n;
}

// Added mass keeps state (see has_state), and so does momentum_hold, after it;
// the config is read as in aero_build, which warns about bad values.
int added_mass_nstate(const mjModel* m, int instance) {
  const char* model = mj_getPluginConfig(m, instance, "model");
  const char* added_mass = mj_getPluginConfig(m, instance, "added_mass");
  if (!model || strcmp(model, "quasisteady") != 0) return 0;
  if (!added_mass || strcmp(added_mass, "on") != 0) return 0;
  return 2 + NSLOT_STATE * instance_ngeom(m, instance);
}
