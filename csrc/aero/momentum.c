// Hold the linear momentum P of the instance's tree (config "momentum"; the fast
// mode). The tree's only external forces are gravity, its air (force, the
// instance's total, world) and xfrc_applied and qfrc_applied on the root's free
// joint, so over a step of dt P must change by exactly dt times their sum F.
// Semi-implicit Euler in joint coordinates misses that by O(dt^2) a step, all
// the same way while the wings flap (a downward pull in vacuum, 1.5 % of the
// weight at six times the paper's step). Each step measures the last step's
// miss, P_now - (P_last + dt F_last), and applies its negative over the coming
// step as a force at the tree's centre of mass, so the misses do not add up.
//
// state (NMOMENTUM_STATE): this step's time, stored (0/1), P and F (the
// correction included); the last step's stored (0/1), P and F. A compute at the
// stored time again (mj_forward before mj_step, a state set in between) redoes
// this step's numbers against the last step's; a step that does not follow the
// stored one by the model's time step (to a millionth of it, for the clock's
// rounding) starts afresh, with no correction.

#include <math.h>

#include "aero/aero.h"

enum { TIME, NOW, NOW_P, NOW_F = NOW_P + 3, LAST = NOW_F + 3, LAST_P, LAST_F = LAST_P + 3 };

// The tree's momentum: the sum of m v at each body's centre of mass; cvel is
// [angular, linear] at the tree's centre of mass c, so v = v_c + w x (xipos - c).
static void tree_momentum(const mjModel* m, const mjData* d, int root, double momentum[3]) {
  const mjtNum* com = d->subtree_com + 3 * root;
  for (int b = root; b < m->nbody && m->body_rootid[b] == root; b++) {
    if (m->body_mass[b] == 0) continue;
    const mjtNum* cvel = d->cvel + 6 * b;
    double arm[3], spin[3];
    for (int j = 0; j < 3; j++) arm[j] = d->xipos[3 * b + j] - com[j];
    cross3(spin, cvel, arm);
    for (int j = 0; j < 3; j++) momentum[j] += m->body_mass[b] * (cvel[3 + j] + spin[j]);
  }
}

// The tree's external force: its air, qfrc_applied on the root's free joint,
// gravity and xfrc_applied.
static void tree_external(const mjModel* m, const mjData* d, int root, const double force[3],
                          double external[3]) {
  const int gravity = !(m->opt.disableflags & mjDSBL_GRAVITY);
  const int dof = m->jnt_dofadr[m->body_jntadr[root]];
  for (int j = 0; j < 3; j++) {
    external[j] = force[j] + d->qfrc_applied[dof + j] +
                  (gravity ? m->body_subtreemass[root] * m->opt.gravity[j] : 0);
  }
  for (int b = root; b < m->nbody && m->body_rootid[b] == root; b++) {
    for (int j = 0; j < 3; j++) external[j] += d->xfrc_applied[6 * b + j];
  }
}

void momentum_hold(const mjModel* m, mjData* d, const Aero* aero, mjtNum* state,
                   const double force[3]) {
  const int root = aero->root;
  const double dt = m->opt.timestep;
  if (!(state[NOW] != 0 && d->time == state[TIME])) {
    int next = state[NOW] != 0 && fabs(d->time - state[TIME] - dt) <= 1e-6 * dt;
    state[LAST] = next;
    for (int j = 0; j < 6; j++) state[LAST_P + j] = next ? state[NOW_P + j] : 0;
  }
  double momentum[3] = {0, 0, 0}, correction[3] = {0, 0, 0};
  tree_momentum(m, d, root, momentum);
  double external[3];
  tree_external(m, d, root, force, external);
  for (int j = 0; j < 3; j++) {
    if (state[LAST] != 0) {
      correction[j] = (state[LAST_P + j] + dt * state[LAST_F + j] - momentum[j]) / dt;
    }
    state[NOW_P + j] = momentum[j];
    state[NOW_F + j] = external[j] + correction[j];
  }
  state[TIME] = d->time;
  state[NOW] = 1;
  const double none[3] = {0, 0, 0};
  add_body_wrench(m, d, root, correction, none, d->subtree_com + 3 * root, d->qfrc_passive);
}

// The instance's tree for momentum_hold: its bodies must share one root with a
// free joint. 0, or -1 with a warning.
int momentum_setup(const mjModel* m, int instance, Aero* aero) {
  aero->root = aero->nbody ? m->body_rootid[aero->body[0]] : 0;
  int ok = aero->root > 0 && m->body_jntnum[aero->root] > 0 &&
           m->jnt_type[m->body_jntadr[aero->root]] == mjJNT_FREE;
  for (int i = 0; i < aero->nbody; i++) ok = ok && m->body_rootid[aero->body[i]] == aero->root;
  if (!ok) {
    mju_warning(AERO_PLUGIN ": momentum needs the instance's bodies in one tree whose"
                " root has a free joint");
    return -1;
  }
  aero->momentum_state = added_mass_nstate(m, instance);  // it follows added mass's
  return 0;
}
