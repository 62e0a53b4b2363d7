// A control period's commands: the network's inputs from the state, its
// outputs (or the host's commands) per wing, and the stroke's limits.

#include <math.h>

#include "drive/drive.h"

// Centre of mass of the body (world) from its free joint's pose.
void body_com(const Drive* drive, const mjtNum* qpos, double com[3]) {
  double arm[3];
  mju_rotVecQuat(arm, drive->ipos, qpos + drive->qpos_free + 3);
  for (int i = 0; i < 3; i++) com[i] = qpos[drive->qpos_free + i] + arm[i];
}

// Nose-up pitch: the elevation of the body's x axis (papilio.simulation.body_pitch).
double body_pitch(const mjtNum* quat) {
  double w = quat[0], x = quat[1], y = quat[2], z = quat[3];
  double nx = 1 - 2 * (y * y + z * z), ny = 2 * (x * y + w * z), nz = 2 * (x * z - w * y);
  return atan2(nz, hypot(nx, ny));
}

// Roll, right wing down positive (papilio.simulation.body_roll).
double body_roll(const mjtNum* quat) {
  double w = quat[0], x = quat[1], y = quat[2], z = quat[3];
  return atan2(2 * (y * z + w * x), 1 - 2 * (x * x + y * y));
}

// The commands per side (left, right), as papilio.controllers.MLPController sets them,
// and the abdomen's target (0: straight).
typedef struct {
  double feathering[2], amplitude[2], offset[2];
  double abdomen;
} Commands;

// The commands' array of an output's kind.
static double* commands_of(Commands* commands, int kind) {
  return kind == OUT_FEATHERING ? commands->feathering
         : kind == OUT_OFFSET   ? commands->offset
                                : commands->amplitude;
}

// network external: the host's actions, each clipped to [-1, 1] and mapped linearly
// from [-1, 0] and [0, 1] onto [low, nominal] and [nominal, high] of its command's range
// (papilio.env's actions).
static void external_commands(const Drive* drive, const mjtNum* state, Commands* commands) {
  for (int o = 0; o < NEXTERNAL; o++) {
    double a = fmin(fmax(state[STATE_WEIGHTS + o], -1.0), 1.0);
    double nominal = drive->nominal[o];
    double y = nominal + a * (a >= 0 ? drive->high[o] - nominal : nominal - drive->low[o]);
    int kind = output_kind(drive->output[o]), side = output_side(drive->output[o]);
    commands_of(commands, kind)[side] = y;
  }
}

// The target at time, relative to the start's centre of mass (world, m): the
// course's next point; a moving target's path, linearly between its points
// (papilio.flight.course.target_at); or the mocap body "target_body".
void target_at(const mjData* d, const Drive* drive, const mjtNum* state, double time,
               double point[3]) {
  if (drive->target_mocap >= 0) {
    for (int j = 0; j < 3; j++) {
      point[j] = d->mocap_pos[3 * drive->target_mocap + j] - state[STATE_COM0 + j];
    }
    return;
  }
  const mjtNum* points = state + STATE_WEIGHTS + drive->nweight + drive->ntarget;
  int last = drive->ntarget - 1;
  if (drive->target_interval > 0) {
    double s = time / drive->target_interval, i = floor(s);
    if (i < last) {
      const mjtNum* a = points + 3 * (int)i;
      double f = s - i;
      for (int j = 0; j < 3; j++) point[j] = a[j] + (a[3 + j] - a[j]) * f;
      return;
    }
  } else if (state[STATE_NEXT_TARGET] < last) {
    last = (int)state[STATE_NEXT_TARGET];
  }
  for (int j = 0; j < 3; j++) point[j] = points[3 * last + j];
}

// The target seen from the body at time: its direction (a unit vector in the
// body frame) and distance, into value.
static void observe_target(const mjData* d, const Drive* drive, const mjtNum* state,
                           double time, const double com[3], double* value) {
  double point[3], to[3], seen[3], inverse[4];
  target_at(d, drive, state, time, point);
  for (int j = 0; j < 3; j++) to[j] = state[STATE_COM0 + j] + point[j] - com[j];
  mju_negQuat(inverse, d->qpos + drive->qpos_free + 3);
  mju_rotVecQuat(seen, to, inverse);
  double distance = sqrt(seen[0] * seen[0] + seen[1] * seen[1] + seen[2] * seen[2]);
  double scale = 1.0 / fmax(distance, 1e-12);
  value[IN_TARGET_FORWARD] = seen[0] * scale;
  value[IN_TARGET_LEFT] = seen[1] * scale;
  value[IN_TARGET_UP] = seen[2] * scale;
  value[IN_TARGET_DISTANCE] = distance;
}

// Every input's value (IN_*, unscaled) on the data's state at time (the target's
// four 0 without a course), and the body's centre of mass (world, m) into com.
static void observe(const mjData* d, const Drive* drive, const mjtNum* state, double time,
                    double value[NINPUT_KIND], double com[3]) {
  const mjtNum* qpos = d->qpos;
  const mjtNum* qvel = d->qvel;
  body_com(drive, qpos, com);
  value[IN_PITCH] = body_pitch(qpos + drive->qpos_free + 3);
  value[IN_ALTITUDE] = com[2] - state[STATE_COM0 + 2];
  value[IN_FLAP] = qpos[drive->act_qpos[0]];
  double curve[3];
  curve_at(drive, time, curve);
  value[IN_FLAP_STATE] = curve[1] > 0 ? 1.0 : -1.0;
  // the centre of mass's velocity v + R (w x ipos); w in the body frame
  const mjtNum* v = qvel + drive->dof_free;
  double arm[3], moved[3];
  mju_cross(arm, v + 3, drive->ipos);
  mju_rotVecQuat(moved, arm, qpos + drive->qpos_free + 3);
  value[IN_FORWARD] = v[0] + moved[0];
  value[IN_VERTICAL] = v[2] + moved[2];
  value[IN_PITCH_RATE] = -v[4];  // body y points left: nose up is negative about it
  value[IN_ROLL] = body_roll(qpos + drive->qpos_free + 3);
  value[IN_ROLL_RATE] = v[3];
  value[IN_YAW_RATE] = v[5];
  if (drive->ntarget || drive->target_mocap >= 0) {
    observe_target(d, drive, state, time, com, value);
  } else {
    value[IN_TARGET_FORWARD] = value[IN_TARGET_LEFT] = value[IN_TARGET_UP] = 0.0;
    value[IN_TARGET_DISTANCE] = 0.0;
  }
}

// The inputs and the centre of mass (relative to the start) on the data's state at
// time into state's STATE_OBSERVED and STATE_COM.
void observe_state(const mjData* d, const Drive* drive, mjtNum* state, double time) {
  double com[3];
  observe(d, drive, state, time, state + STATE_OBSERVED, com);
  for (int j = 0; j < 3; j++) state[STATE_COM + j] = com[j] - state[STATE_COM0 + j];
}

// The network's outputs on the inputs' values, mapped onto their ranges, into
// commands; mirrored, the right wing's pass sees the state reflected left to
// right.
static void network_commands(const mjData* d, Drive* drive, const mjtNum* state,
                             const double value[NINPUT_KIND], Commands* commands) {
  for (int pass = 0; pass < 1 + drive->mirror; pass++) {
    double* in = drive->scratch[0];
    for (int i = 0; i < drive->ninput; i++) {
      int kind = drive->input[i];
      double sign = pass && (kind == IN_ROLL || kind == IN_ROLL_RATE || kind == IN_YAW_RATE ||
                             kind == IN_TARGET_LEFT) ? -1.0 : 1.0;
      // the mirror image's flap angle is the right wing's
      double v = pass && kind == IN_FLAP ? d->qpos[drive->act_qpos[1]] : value[kind];
      in[i] = sign * v / drive->scale[kind];
    }
    const double* last = run_network(drive, state + STATE_WEIGHTS);
    for (int o = 0; o < drive->noutput; o++) {
      double y;
      if (drive->network == NET_PAPER) {
        y = drive->low[o] + (drive->high[o] - drive->low[o]) * 0.5 * (1.0 + tanh(last[o]));
      } else {
        y = drive->nominal[o] + drive->half[o] * (tanh(last[o] + drive->shift[o])
                                                  - drive->tanh_shift[o]);
        y = fmin(fmax(y, drive->low[o]), drive->high[o]);
      }
      if (drive->output[o] == OUT_ABDOMEN) {  // a mirrored network's: its two passes' mean
        commands->abdomen = drive->mirror ? (pass ? 0.5 * (commands->abdomen + y) : y) : y;
        continue;
      }
      int kind = output_kind(drive->output[o]), side = output_side(drive->output[o]);
      double* target = commands_of(commands, kind);
      if (drive->mirror) {
        target[pass] = y;
      } else if (side < 0) {
        target[0] = target[1] = y;
      } else {
        target[side] = y;
      }
    }
  }
}

// The commands into state: the feathering clipped to its joint's range (the last
// one kept as where the linear command shape starts from), the
// stroke's change limited, then kept inside the flapping joint
// (papilio.simulation._FlapModulation.update).
static void store_commands(const Drive* drive, const Commands* commands, mjtNum* state) {
  state[STATE_ABDOMEN] = fmin(fmax(commands->abdomen, drive->abdomen_low), drive->abdomen_high);
  for (int side = 0; side < 2; side++) {
    state[STATE_FEATHER_FROM + side] = state[STATE_FEATHER + side];
    state[STATE_FEATHER + side] = fmin(fmax(commands->feathering[side], drive->feather_low),
                                       drive->feather_high);
    mjtNum* a_state = state + STATE_AMPLITUDE + 2 * side;
    mjtNum* d_state = state + STATE_OFFSET + 2 * side;
    double a = fmin(fmax(commands->amplitude[side], a_state[1] - drive->amplitude_step),
                    a_state[1] + drive->amplitude_step);
    double d_ = fmin(fmax(commands->offset[side], d_state[1] - drive->offset_step),
                     d_state[1] + drive->offset_step);
    a = fmin(fmax(a, 0.0), drive->amplitude_max);
    double reach = a * drive->half_stroke;
    d_ = fmin(fmax(d_, drive->flap_low - drive->centre + reach),
              drive->flap_high - drive->centre - reach);
    a_state[0] = a_state[1];
    a_state[1] = a;
    d_state[0] = d_state[1];
    d_state[1] = d_;
  }
}

// Run the network on the data's state; store its outputs in state.
void control(const mjModel* m, const mjData* d, const Drive* drive0, mjtNum* state,
             double time) {
  Drive* drive = (Drive*)drive0;  // scratch only
  Commands commands = {{0.0, 0.0}, {1.0, 1.0}, {0.0, 0.0}, 0.0};
  if (drive->network == NET_EXTERNAL) {
    external_commands(drive, state, &commands);
  } else if (drive->network != NET_NONE) {
    double value[NINPUT_KIND], com[3];
    observe(d, drive, state, time, value, com);
    network_commands(d, drive, state, value, &commands);
  }
  store_commands(drive, &commands, state);
}
