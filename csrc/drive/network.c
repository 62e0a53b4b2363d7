// papilio.drive's network: its config ("network", "layers", "inputs", "scales",
// "outputs", "mirror", the output ranges and "weights") and its layers, as
// papilio.controllers runs them.

#include <math.h>
#include <stdlib.h>

#include "common/config.h"
#include "drive/drive.h"

const char* kInputNames[NINPUT_KIND] = {
    "pitch", "altitude", "flap", "flap_state", "forward_velocity", "vertical_velocity",
    "pitch_rate", "roll", "roll_rate", "yaw_rate", "target_forward", "target_left",
    "target_up", "target_distance"};
const char* kOutputNames[NOUTPUT_KIND] = {
    "feathering", "flap_offset", "flap_amplitude", "feathering_left", "feathering_right",
    "flap_offset_left", "flap_offset_right", "flap_amplitude_left", "flap_amplitude_right",
    "abdomen"};

static const char* kNetworkKeys[] = {"layers", "inputs", "scales", "outputs", "mirror",
                                     "weights"};

// network external: the host's NEXTERNAL commands in the weights' place.
static int network_external(const mjModel* m, int instance, Drive* drive) {
  if (config_refuse(m, instance, DRIVE_PLUGIN, kNetworkKeys, 6,
                    "does not apply to network external (the host writes the commands into"
                    " plugin_state)")) {
    return -1;
  }
  drive->ninput = 0;
  drive->noutput = NEXTERNAL;
  for (int o = 0; o < NEXTERNAL; o++) drive->output[o] = NKIND + o;
  drive->nlayer = 0;
  drive->nweight = NEXTERNAL;
  return 0;
}

// network paper: the paper's 4-4-1 with fixed inputs; returns its layers' sizes
// (3 of them) in sizes, or -1.
static int network_paper(const mjModel* m, int instance, Drive* drive, double* sizes) {
  sizes[0] = 4; sizes[1] = 4; sizes[2] = 1;
  drive->ninput = 4;
  for (int i = 0; i < 4; i++) drive->input[i] = i;
  drive->scale[IN_PITCH] = mjPI / 2;
  drive->scale[IN_ALTITUDE] = 0.5;
  drive->scale[IN_FLAP] = mjPI / 2;
  drive->scale[IN_FLAP_STATE] = 1.0;
  drive->noutput = 1;
  drive->output[0] = OUT_FEATHERING;
  static const char* keys[] = {"layers", "inputs", "scales", "outputs", "mirror",
                               "offset_range", "amplitude_range"};
  if (config_refuse(m, instance, DRIVE_PLUGIN, keys, 7,
                    "applies to network mlp; the paper's network is 4-4-1 with fixed inputs")) {
    return -1;
  }
  return 3;
}

// The mlp's "outputs" (not a shared one and its sides) and "mirror" (which
// takes shared outputs only); 0, or -1 with a warning.
static int mlp_outputs(const mjModel* m, int instance, Drive* drive) {
  drive->noutput = config_names(m, instance, DRIVE_PLUGIN, "outputs", kOutputNames,
                                NOUTPUT_KIND, drive->output, NOUTPUT_KIND);
  if (drive->noutput < 0) return -1;
  for (int a = 0; a < drive->noutput; a++) {
    for (int b = 0; b < drive->noutput; b++) {
      if (output_side(drive->output[a]) < 0 && output_side(drive->output[b]) >= 0 &&
          output_kind(drive->output[a]) == output_kind(drive->output[b])) {
        mju_warning(DRIVE_PLUGIN ": config 'outputs' names '%s' for both wings and '%s' for"
                    " one: choose one of the two", kOutputNames[drive->output[a]],
                    kOutputNames[drive->output[b]]);
        return -1;
      }
    }
  }
  static const char* kBooleans[] = {"false", "true"};
  drive->mirror = config_choice(m, instance, DRIVE_PLUGIN, "mirror", kBooleans, 2, 0);
  if (drive->mirror < 0) return -1;
  for (int o = 0; o < drive->noutput && drive->mirror; o++) {
    if (output_side(drive->output[o]) >= 0) {
      mju_warning(DRIVE_PLUGIN ": config 'mirror' true takes outputs for both wings"
                  " (feathering, flap_offset, flap_amplitude), each then set per wing,"
                  " got '%s'", kOutputNames[drive->output[o]]);
      return -1;
    }
  }
  return 0;
}

// The mlp's "scales", one > 0 per input; 0, or -1 with a warning.
static int mlp_scales(const mjModel* m, int instance, Drive* drive) {
  double scales[NINPUT_KIND];
  int nscale = config_numbers(m, instance, DRIVE_PLUGIN, "scales", scales, NINPUT_KIND);
  if (nscale < 0) return -1;
  if (nscale != drive->ninput) {
    mju_warning(DRIVE_PLUGIN ": config 'scales' must hold one number per input (%d), got %d",
                drive->ninput, nscale);
    return -1;
  }
  for (int i = 0; i < nscale; i++) {
    if (!(scales[i] > 0)) {
      mju_warning(DRIVE_PLUGIN ": config 'scales' must be > 0");
      return -1;
    }
    drive->scale[drive->input[i]] = scales[i];
  }
  return 0;
}

// network mlp: "layers", "inputs", "outputs", "mirror" and "scales"; returns
// the number of layer sizes in sizes, or -1.
static int network_mlp(const mjModel* m, int instance, Drive* drive, double* sizes) {
  int nsize = config_numbers(m, instance, DRIVE_PLUGIN, "layers", sizes, MAX_LAYERS + 1);
  if (nsize < 0) return -1;
  if (nsize < 2) {
    mju_warning(DRIVE_PLUGIN ": config 'layers' must give the units of at least the input"
                " and the output layer");
    return -1;
  }
  drive->ninput = config_names(m, instance, DRIVE_PLUGIN, "inputs", kInputNames, NINPUT_KIND,
                               drive->input, NINPUT_KIND);
  if (drive->ninput < 0) return -1;
  if (mlp_outputs(m, instance, drive)) return -1;
  if (drive->ninput != sizes[0] || drive->noutput != sizes[nsize - 1]) {
    mju_warning(DRIVE_PLUGIN ": config 'layers' must start with the number of 'inputs' (%d)"
                " and end with the number of 'outputs' (%d)", drive->ninput,
                drive->noutput);
    return -1;
  }
  if (mlp_scales(m, instance, drive)) return -1;
  return nsize;
}

// The nsize layer sizes into drive, and the number of weights they take; 0,
// or -1 with a warning.
static int network_layers(Drive* drive, const double* sizes, int nsize) {
  for (int l = 0; l < nsize; l++) {
    if (sizes[l] != floor(sizes[l]) || sizes[l] < 1 || sizes[l] > MAX_UNITS) {
      mju_warning(DRIVE_PLUGIN ": config 'layers' must hold whole numbers from 1 to %d",
                  MAX_UNITS);
      return -1;
    }
    drive->sizes[l] = (int)sizes[l];
    if (l > 0) drive->nweight += drive->sizes[l - 1] * drive->sizes[l] + drive->sizes[l];
  }
  return 0;
}

// Each output's range (low, nominal, high), as papilio.controllers; 0, or -1
// with a warning.
static int network_ranges(const mjModel* m, int instance, Drive* drive) {
  double offset[2] = {-20 * mjPI / 180, 20 * mjPI / 180}, amplitude[2] = {0.7, 1.1};
  if (config_exact(m, instance, DRIVE_PLUGIN, "offset_range", offset, 2, 0)) return -1;
  if (config_exact(m, instance, DRIVE_PLUGIN, "amplitude_range", amplitude, 2, 0)) return -1;
  if (!(offset[0] < 0 && 0 < offset[1]) || !(0 < amplitude[0] && amplitude[0] < 1 &&
                                             1 < amplitude[1])) {
    mju_warning(DRIVE_PLUGIN ": config 'offset_range' must be low < 0 < high and"
                " 'amplitude_range' 0 < low < 1 < high");
    return -1;
  }
  double ranges[NKIND + 1][3] = {{drive->feather_low, 0.0, drive->feather_high},
                                 {offset[0], 0.0, offset[1]},
                                 {amplitude[0], 1.0, amplitude[1]},
                                 {drive->abdomen_low, 0.0, drive->abdomen_high}};
  drive->modulates = 0;
  for (int o = 0; o < drive->noutput; o++) {
    if (drive->output[o] == OUT_ABDOMEN && drive->abdomen_act < 0) {
      mju_warning(DRIVE_PLUGIN ": config 'outputs' 'abdomen' needs the abdomen's servo:"
                  " config 'abdomen' naming an actuator on a hinge joint");
      return -1;
    }
    const double* r = ranges[output_kind(drive->output[o])];
    drive->low[o] = r[0];
    drive->nominal[o] = r[1];
    drive->high[o] = r[2];
    drive->half[o] = (r[2] - r[0]) / 2;
    drive->shift[o] = atanh((2 * r[1] - r[0] - r[2]) / (r[2] - r[0]));
    drive->tanh_shift[o] = tanh(drive->shift[o]);
    int kind = output_kind(drive->output[o]);
    if (kind == OUT_OFFSET || kind == OUT_AMPLITUDE) drive->modulates = 1;
  }
  return 0;
}

// The config's weights, checked here (reset copies them into the state); 0, or
// -1 with a warning.
static int check_weights(const mjModel* m, int instance, const Drive* drive) {
  if (!config_given(m, instance, "weights")) return 0;
  int got = config_peek(m, instance, "weights", NULL, 0);
  if (got < 0) return config_numbers(m, instance, DRIVE_PLUGIN, "weights", NULL, 0);  // warns
  if (got != drive->nweight) {
    mju_warning(DRIVE_PLUGIN ": config 'weights' must hold %d numbers for this network,"
                " got %d", drive->nweight, got);
    return -1;
  }
  return 0;
}

int read_network(const mjModel* m, int instance, Drive* drive) {
  static const char* kNetworks[] = {"none", "paper", "mlp", "external"};
  drive->network = config_choice(m, instance, DRIVE_PLUGIN, "network", kNetworks, 4, NET_NONE);
  if (drive->network < 0) return -1;
  drive->mirror = 0;
  if (drive->network == NET_NONE) {
    if (config_refuse(m, instance, DRIVE_PLUGIN, kNetworkKeys, 6,
                      "needs a network (config 'network' paper or mlp)")) {
      return -1;
    }
    drive->nweight = 0;
    return 0;
  }
  double sizes[MAX_LAYERS + 1];
  int nsize = 0;
  if (drive->network == NET_EXTERNAL) {
    if (network_external(m, instance, drive)) return -1;
  } else {
    nsize = drive->network == NET_PAPER ? network_paper(m, instance, drive, sizes)
                                        : network_mlp(m, instance, drive, sizes);
    if (nsize < 0) return -1;
    drive->nlayer = nsize - 1;
    drive->nweight = 0;
  }
  if (network_layers(drive, sizes, nsize)) return -1;
  if (network_ranges(m, instance, drive)) return -1;
  return check_weights(m, instance, drive);
}

// The network's layers on drive->scratch[0] (its scaled inputs), weights w
// (papilio.controllers.MLPController's layout); returns its last layer's values.
const double* run_network(Drive* drive, const mjtNum* w) {
  double* in = drive->scratch[0];
  double* out = drive->scratch[1];
  for (int l = 0; l < drive->nlayer; l++) {
    int nin = drive->sizes[l], nout = drive->sizes[l + 1];
    const mjtNum* bias = w + nin * nout;
    for (int i = 0; i < nout; i++) {
      double sum = 0.0;
      for (int j = 0; j < nin; j++) sum += w[nin * i + j] * in[j];
      sum += bias[i];
      out[i] = l + 1 < drive->nlayer ? tanh(sum) : sum;
    }
    w = bias + nout;
    double* swap = in;
    in = out;
    out = swap;
  }
  return in;
}
