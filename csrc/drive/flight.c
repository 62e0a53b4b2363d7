// Each step of a flight: the servo commands before the actuators (compute), and
// after the step the flight's end and its sums (advance).

#include <math.h>

#include "drive/drive.h"

static void drive_start(const mjModel* m, const mjData* d, const Drive* drive,
                        mjtNum* state) {
  for (int i = 0; i < STATE_WEIGHTS; i++) state[i] = 0;
  state[STATE_CLOSEST] = INFINITY;
  for (int k = 0; k < drive->ntarget; k++) state[STATE_WEIGHTS + drive->nweight + k] = NAN;
  body_com(drive, d->qpos, state + STATE_COM0);
  state[STATE_FINAL_PITCH] = body_pitch(d->qpos + drive->qpos_free + 3);
  for (int i = 0; i < 4; i++) state[STATE_AMPLITUDE + i] = 1.0;
  state[STATE_LAST_CONTROL] = -1;
  state[STATE_STARTED] = 1;
}

// The flapping command of side at the step within a control period: the
// curve's feed-forward, or with the network's modulation the ramp of
// papilio.simulation._FlapModulation.commands.
static double flap_command(const Drive* drive, const mjtNum* state, int side, int within,
                           const double curve[3]) {
  if (!drive->modulates) return feedforward(drive, curve[0], curve[1], curve[2]);
  double ramp = within / (double)drive->control_steps;
  double period = drive->control_steps * drive->dt;
  const mjtNum* a_state = state + STATE_AMPLITUDE + 2 * side;
  const mjtNum* d_state = state + STATE_OFFSET + 2 * side;
  double a0 = a_state[0], a1 = a_state[1], d0 = d_state[0], d1 = d_state[1];
  double a = a0 + (a1 - a0) * ramp, offset = d0 + (d1 - d0) * ramp;
  double a_rate = (a1 - a0) / period, d_rate = (d1 - d0) / period;
  double angle = curve[0], rate = curve[1], acc = curve[2];
  double target = angle + (a - 1.0) * (angle - drive->centre) + offset;
  double target_rate = rate + (a - 1.0) * rate + a_rate * (angle - drive->centre) + d_rate;
  double target_acc = acc + (a - 1.0) * acc + 2 * a_rate * rate;
  return feedforward(drive, target, target_rate, target_acc);
}

// The feathering command of side at the step within a control period: the
// network's, or with command_shape linear the feed-forward of the ramp from the
// last one to it (papilio.flight.stroke.feathering_commands).
static double feather_command(const Drive* drive, const mjtNum* state, int side,
                              int within) {
  double to = state[STATE_FEATHER + side];
  if (drive->command_shape == SHAPE_HOLD) return to;
  double from = state[STATE_FEATHER_FROM + side];
  double ramp = within / (double)drive->control_steps;
  double rate = (to - from) / (drive->control_steps * drive->dt);
  return feedforward(drive, from + (to - from) * ramp, rate, 0.0);
}

// Before the actuators: the servo commands of the step that starts now.
void drive_compute(const mjModel* m, mjData* d, int instance, int capability_bit) {
  const Drive* drive = (const Drive*)d->plugin_data[instance];
  if (!drive) return;
  mjtNum* state = d->plugin_state + m->plugin_stateadr[instance];
  double step = round(d->time / drive->dt);
  if (step == 0 || !state[STATE_STARTED]) {
    drive_start(m, d, drive, state);
    observe_state(d, drive, state, step * drive->dt);
    state[STATE_PROGRESS] = reward_progress(drive, state);
  }
  int within = (int)fmod(step, drive->control_steps);
  if (within == 0 && step != state[STATE_LAST_CONTROL]) {
    control(m, d, drive, state, step * drive->dt);
    state[STATE_LAST_CONTROL] = step;
  }
  double time = step * drive->dt, curve[3];
  curve_at(drive, time, curve);
  for (int side = 0; side < 2; side++) {
    d->ctrl[drive->flap_act[side]] = flap_command(drive, state, side, within, curve);
    d->ctrl[drive->feather_act[side]] = feather_command(drive, state, side, within);
  }
  if (drive->abdomen_act >= 0) d->ctrl[drive->abdomen_act] = state[STATE_ABDOMEN];
}

// The status after a step: non-finite, too fast, or still FLYING.
static int step_status(const mjModel* m, const mjData* d, const Drive* drive) {
  int status = FLYING;
  for (int i = 0; i < m->nq; i++) {
    if (!isfinite(d->qpos[i])) { status = NON_FINITE; break; }
  }
  for (int i = 0; i < m->nv && status == FLYING; i++) {
    if (!isfinite(d->qvel[i])) status = NON_FINITE;
  }
  const mjtNum* v = d->qvel + drive->dof_free;
  if (status == FLYING &&
      v[0] * v[0] + v[1] * v[1] + v[2] * v[2] >
          drive->divergence_speed * drive->divergence_speed) {
    status = TOO_FAST;
  }
  return status;
}

// The fitness's term of the step that ends at step, its centre of mass at com.
static double step_term(const mjData* d, const Drive* drive, const mjtNum* state,
                        const double com[3], double step) {
  double x = com[0] - state[STATE_COM0], y = com[2] - state[STATE_COM0 + 2];
  double term = 0.0;
  if (drive->fitness == FIT_LITERAL || drive->fitness == FIT_CORRECTED) {
    double factor = drive->fitness == FIT_LITERAL ? fabs(1.0 - y) : 1.0 - fabs(y);
    double h = fabs(y) <= drive->level_band ? x : factor * x;
    term = (fabs(y) <= drive->altitude_limit ? h : 0.0) * (drive->dt / PAPER_DT);
  } else if (drive->fitness == FIT_CRUISE) {
    int level = fabs(y) <= drive->altitude_tolerance;
    if (drive->course_tolerance > 0) {
      level &= fabs(com[1] - state[STATE_COM0 + 1]) <= drive->course_tolerance;
    }
    term = level ? drive->dt : 0.0;
  } else if (drive->fitness == FIT_FOLLOW) {  // papilio.tasks.fitness.Follow
    double point[3], gap[3];
    target_at(d, drive, state, step * drive->dt, point);
    for (int j = 0; j < 3; j++) gap[j] = com[j] - state[STATE_COM0 + j] - point[j];
    double q = sqrt(gap[0] * gap[0] + gap[1] * gap[1] + gap[2] * gap[2]) / drive->target_radius;
    term = drive->dt / (1.0 + q * q);
  }
  return term;
}

// The servos' work over the step (papilio.simulation.servo_power) added to state.
static void add_work(const mjModel* m, const mjData* d, const Drive* drive, mjtNum* state) {
  int acts[4] = {drive->flap_act[0], drive->flap_act[1], drive->feather_act[0],
                 drive->feather_act[1]};
  double positive = 0.0, net = 0.0;
  for (int i = 0; i < 4; i++) {
    double velocity = d->qvel[drive->act_dof[i]];
    double power = (m->actuator_gear[6 * acts[i]] * d->actuator_force[acts[i]]
                    - m->dof_damping[drive->act_dof[i]] * velocity) * velocity;
    positive += power > 0 ? power : 0.0;
    net += power;
  }
  state[STATE_POSITIVE_WORK] += positive * drive->dt;
  state[STATE_NET_WORK] += net * drive->dt;
}

// The course (papilio.course.Progress.walk): the next point passed when the
// centre of mass com comes within target_radius of it, or the closest approach.
static void walk_course(const Drive* drive, mjtNum* state, const double com[3], double step) {
  int next = (int)state[STATE_NEXT_TARGET];
  if (next >= drive->ntarget || moving_target(drive)) return;
  double gap[3];
  const mjtNum* point = state + STATE_WEIGHTS + drive->nweight + drive->ntarget + 3 * next;
  for (int j = 0; j < 3; j++) gap[j] = com[j] - state[STATE_COM0 + j] - point[j];
  double distance = sqrt(gap[0] * gap[0] + gap[1] * gap[1] + gap[2] * gap[2]);
  if (distance <= drive->target_radius) {
    state[STATE_WEIGHTS + drive->nweight + next] = step * drive->dt;
    state[STATE_NEXT_TARGET] = next + 1;
    state[STATE_CLOSEST] = INFINITY;
    if (next + 1 == drive->ntarget) state[STATE_STATUS] = COMPLETE;
  } else if (distance < state[STATE_CLOSEST]) {
    state[STATE_CLOSEST] = distance;
  }
}

// The step's bookkeeping of a flight still flying: check the new state, add the step
// to the sums, walk the course.
static void keep_sums(const mjModel* m, const mjData* d, const Drive* drive, mjtNum* state,
                      double step) {
  state[STATE_LAST_STEP] = step;
  state[STATE_STATUS] = step_status(m, d, drive);
  if (state[STATE_STATUS] != FLYING) {
    state[STATE_STEPS] = step - 1;  // the step that failed does not count
    return;
  }
  double com[3];
  body_com(drive, d->qpos, com);
  state[STATE_SCORE] += step_term(d, drive, state, com, step);
  add_work(m, d, drive, state);
  for (int i = 0; i < 3; i++) state[STATE_FINAL_COM + i] = com[i] - state[STATE_COM0 + i];
  state[STATE_FINAL_PITCH] = body_pitch(d->qpos + drive->qpos_free + 3);
  state[STATE_STEPS] = step;
  if (fabs(com[2] - state[STATE_COM0 + 2]) > drive->altitude_limit) {
    state[STATE_STATUS] = LEFT_BAND;
  }
  walk_course(drive, state, com, step);
}

// After the step: the flight's bookkeeping (once per step, while it flies), and at the
// end of a control period, ended flights too, what the next period starts from.
void drive_advance(const mjModel* m, mjData* d, int instance) {
  const Drive* drive = (const Drive*)d->plugin_data[instance];
  if (!drive) return;
  mjtNum* state = d->plugin_state + m->plugin_stateadr[instance];
  if (!state[STATE_STARTED]) return;
  double step = round(d->time / drive->dt);
  if (state[STATE_STATUS] == FLYING && step > state[STATE_LAST_STEP]) {
    keep_sums(m, d, drive, state, step);
  }
  if (fmod(step, drive->control_steps) == 0 && step > state[STATE_LAST_OBSERVED]) {
    period_end(d, drive, state, step);
  }
}
