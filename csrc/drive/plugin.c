// papilio.drive: the wing drive, the feathering network and a flight's
// bookkeeping as a MuJoCo engine plugin (what it does: drive.h; the
// attributes: README.md). Its callbacks and registration, and the library's C
// interface for Python: the curve, the plugin_state layout, the statuses.

#include <stdint.h>
#include <string.h>

#include <mujoco/mujoco.h>

#include "common/config.h"
#include "common/papilio.h"
#include "drive/drive.h"

static const char* kAttributes[] = {
    "keyframes", "frequency", "servo", "body", "flap", "feather", "control_period",
    "command_shape", "network", "layers", "inputs", "scales", "outputs", "mirror", "offset_range",
    "amplitude_range", "stroke_rate", "weights", "altitude_limit", "divergence_speed", "fitness",
    "level_band", "altitude_tolerance", "course_tolerance", "targets", "target_radius",
    "abdomen", "target_interval", "target_body", "duration", "target_speed",
    "speed_tolerance"};
#define NATTRIBUTE ((int)(sizeof(kAttributes) / sizeof(kAttributes[0])))

// The named slots of plugin_state before STATE_WEIGHTS: name, offset, size.
static const struct {
  const char* name;
  int offset, size;
} kStateSlots[] = {
    {"status", STATE_STATUS, 1},
    {"steps", STATE_STEPS, 1},
    {"score", STATE_SCORE, 1},
    {"positive_work", STATE_POSITIVE_WORK, 1},
    {"net_work", STATE_NET_WORK, 1},
    {"com0", STATE_COM0, 3},
    {"final_com", STATE_FINAL_COM, 3},
    {"final_pitch", STATE_FINAL_PITCH, 1},
    {"feather", STATE_FEATHER, 2},
    {"amplitude", STATE_AMPLITUDE, 4},
    {"offset", STATE_OFFSET, 4},
    {"last_control", STATE_LAST_CONTROL, 1},
    {"last_step", STATE_LAST_STEP, 1},
    {"started", STATE_STARTED, 1},
    {"next_target", STATE_NEXT_TARGET, 1},
    {"closest", STATE_CLOSEST, 1},
    {"feather_from", STATE_FEATHER_FROM, 2},
    {"abdomen", STATE_ABDOMEN, 1},
    {"observed", STATE_OBSERVED, NINPUT_KIND},
    {"com", STATE_COM, 3},
    {"last_observed", STATE_LAST_OBSERVED, 1},
    {"progress", STATE_PROGRESS, 1},
    {"reward", STATE_REWARD, 3},
};
#define NSTATE_SLOT ((int)(sizeof(kStateSlots) / sizeof(kStateSlots[0])))

// The name of each status (FLYING, ...), in order.
static const char* kStatusNames[NSTATUS] = {"flying", "left_band", "non_finite", "too_fast",
                                            "complete"};

// The state's size from the config alone (the model's other arrays are not
// filled yet when MuJoCo asks); init checks the config in full.
static int drive_nstate(const mjModel* m, int instance) {
  const char* network = mj_getPluginConfig(m, instance, "network");
  int course = 4 * count_targets(m, instance);  // pass times and points
  if (!network || !network[0] || strcmp(network, "none") == 0) return STATE_WEIGHTS + course;
  if (strcmp(network, "paper") == 0) return STATE_WEIGHTS + 25 + course;
  if (strcmp(network, "external") == 0) return STATE_WEIGHTS + NEXTERNAL + course;
  double sizes[MAX_LAYERS + 1];
  int n = config_peek(m, instance, "layers", sizes, MAX_LAYERS + 1), nweight = 0;
  if (n > MAX_LAYERS + 1) n = 0;  // init refuses it
  for (int l = 1; l < n; l++) {
    if (sizes[l - 1] >= 1 && sizes[l] >= 1 && sizes[l - 1] <= MAX_UNITS &&
        sizes[l] <= MAX_UNITS) {
      nweight += (int)sizes[l - 1] * (int)sizes[l] + (int)sizes[l];
    }
  }
  return STATE_WEIGHTS + nweight + course;
}

static int drive_init(const mjModel* m, mjData* d, int instance) {
  Drive* drive = drive_build(m, instance);
  if (!drive) return -1;
  d->plugin_data[instance] = (uintptr_t)drive;
  return 0;
}

static void drive_destroy(mjData* d, int instance) {
  drive_free((Drive*)d->plugin_data[instance]);
  d->plugin_data[instance] = 0;
}

// Not started, and the config's weights (zeros without them) in the state.
static void drive_reset(const mjModel* m, mjtNum* plugin_state, void* plugin_data,
                        int instance) {
  int n = m->plugin_statenum[instance], ntarget = count_targets(m, instance);
  int nweight = n - STATE_WEIGHTS - 4 * ntarget;
  for (int i = 0; i < n; i++) plugin_state[i] = 0;
  if (nweight > 0 && mj_getPluginConfig(m, instance, "weights")) {
    config_peek(m, instance, "weights", plugin_state + STATE_WEIGHTS, nweight);
  }
  if (ntarget) {
    double* points = plugin_state + STATE_WEIGHTS + nweight + ntarget;
    config_peek(m, instance, "targets", points, 3 * ntarget);
  }
}

void drive_register(void) {
  mjpPlugin plugin;
  mjp_defaultPlugin(&plugin);
  plugin.name = DRIVE_PLUGIN;
  plugin.capabilityflags |= mjPLUGIN_PASSIVE;
  plugin.nattribute = NATTRIBUTE;
  plugin.attributes = kAttributes;
  plugin.nstate = drive_nstate;
  plugin.init = drive_init;
  plugin.destroy = drive_destroy;
  plugin.reset = drive_reset;
  plugin.compute = drive_compute;
  plugin.advance = drive_advance;
  mjp_registerPlugin(&plugin);
}

// ---------------------------------------------------------------- exports

// The flapping curve of a papilio.drive instance at time: angle, rate,
// acceleration and the servo's feed-forward command. Returns 0, or -1 if the
// instance is not papilio.drive.
PAPILIO_EXPORT int papilio_drive_curve(const mjModel* m, const mjData* d, int instance,
                                       double time, double out[4]) {
  if (instance < 0 || instance >= m->nplugin) return -1;
  const mjpPlugin* plugin = mjp_getPluginAtSlot(m->plugin[instance]);
  if (!plugin || strcmp(plugin->name, DRIVE_PLUGIN) != 0) return -1;
  const Drive* drive = (const Drive*)d->plugin_data[instance];
  if (!drive) return -1;
  curve_at(drive, time, out);
  out[3] = feedforward(drive, out[0], out[1], out[2]);
  return 0;
}

// Offset of the weights in a papilio.drive instance's plugin_state.
PAPILIO_EXPORT int papilio_drive_weights_offset(void) { return STATE_WEIGHTS; }

// The number of named slots of a papilio.drive instance's plugin_state before
// the weights (papilio_drive_state_slot gives each).
PAPILIO_EXPORT int papilio_drive_state_slots(void) { return NSTATE_SLOT; }

// The name of plugin_state slot i (0 .. papilio_drive_state_slots() - 1), its
// offset and its size (numbers) into *offset and *size; NULL if there is no slot i.
PAPILIO_EXPORT const char* papilio_drive_state_slot(int i, int* offset, int* size) {
  if (i < 0 || i >= NSTATE_SLOT) return NULL;
  *offset = kStateSlots[i].offset;
  *size = kStateSlots[i].size;
  return kStateSlots[i].name;
}

// The name of input kind i (the order of slot "observed"), or NULL if there is none.
PAPILIO_EXPORT const char* papilio_drive_input_name(int i) {
  return i >= 0 && i < NINPUT_KIND ? kInputNames[i] : NULL;
}

// The name of status code (the value of slot "status"), or NULL if there is none.
PAPILIO_EXPORT const char* papilio_drive_status_name(int code) {
  return code >= 0 && code < NSTATUS ? kStatusNames[code] : NULL;
}

// The name of papilio.drive's config attribute i (0, 1, ...), or NULL past the last.
PAPILIO_EXPORT const char* papilio_drive_attribute(int i) {
  return i >= 0 && i < NATTRIBUTE ? kAttributes[i] : NULL;
}
