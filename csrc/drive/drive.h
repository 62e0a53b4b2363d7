// papilio.drive: the wing drive, the feathering network and a flight's
// bookkeeping as a MuJoCo engine plugin, so that a butterfly flaps and flies
// with its trained network in any MuJoCo host (the viewer, mujoco.rollout, C),
// with no Python between a flight's first and last step.
//
// Each step, before the actuators are computed (the plugin's passive-force
// callback, which adds no force), the plugin writes the butterfly's four servo
// commands into ctrl:
//
//   - flapping (each wing): the feed-forward command of the flapping curve,
//       ctrl = q_d + (2 zeta / wn) q_d' + q_d'' / wn^2,
//     where q_d(t) is a periodic shape-preserving cubic (PCHIP) through the
//     keyframes, wrapped over one wingbeat, and wn, zeta the servos' natural
//     frequency and damping ratio; the network may modulate q_d to
//     q_c + a (q_d - q_c) + d (amplitude factor a, offset d, q_c the middle of
//     the curve's range), for both wings or each on its own, a and d ramped
//     linearly over each control period from their old values to the new ones;
//   - feathering (each wing): the network's output, for both wings or each on
//     its own, clipped to the feathering joint's range (0 without a network),
//     held over each control period ("command_shape" hold), or ("linear") its
//     target ramped linearly from the period's last command to the new one,
//     reaching it as the next period starts, the command being the target's
//     feed-forward f + (2 zeta / wn) f' (f' the ramp's rate).
//
// The network ("network" paper or mlp) runs at the start of every control
// period on the state of that moment: inputs (each divided by its scale)
// through tanh hidden layers to a linear output layer, mapped onto each
// output's range as papilio.controllers does (the paper's 4-4-1 by
// (1 + tanh) / 2 onto the feathering range; the mlp by a shifted tanh that
// gives the output's nominal value at 0). Its weights live in plugin_state,
// one copy per simulation, set from config "weights" when the data is reset.
//
// After each step (the advance callback) the plugin checks the new state and
// keeps the flight's sums: a flight ends when its altitude leaves the band
// (|z - z0| > altitude_limit, that step counted), or on a non-finite state or a
// body speed above divergence_speed (that step not counted); from then on the
// sums stay as they were and the physics goes on (a host stops when it likes).
// The sums: the fitness's per-step terms ("fitness" literal, corrected: Ooe et
// al.'s eq. 5 on the paper's scale of one term per 1/1.2e-4 s; cruise: seconds
// within altitude_tolerance of the start, and with course_tolerance within it of
// the straight course along x too), and the servos' positive and net
// mechanical work, P = (gear F - D v) v per servo, positive summing max(P, 0).
// With "targets" the flight flies a course (papilio.course): it passes each
// point when its body's centre of mass comes within target_radius of it, in
// order; the plugin keeps the next point, the closest approach to it and when
// each was passed, and the flight ends, that step counted, when it passes the
// last one. The network may observe the next point's direction (a unit vector
// in the body frame) and distance. With "target_interval" the course is one
// moving target instead, at point i at time i * target_interval, linearly in
// between and held at the last point after it: the network observes it where
// it is at each control period, no point is passed, and the flight never
// completes; with "target_body", a mocap body, the target is wherever that
// body is (a host, or a user dragging it in the viewer, moves it): read from
// mjData's mocap_pos at each control period, and at each step for fitness
// "follow", whose per-step term is dt / (1 + (d / target_radius)^2), d the
// distance from the centre of mass to the target.
// A flight starts at time 0, wherever the data is then: forward at time 0
// restarts the bookkeeping there (a host that starts at another time gets the
// step index since time 0 as its steps, and the network's first output at the
// next control period). The time step, the joints' ranges and the body's
// centre of mass are read when the data is made: change them in the model, not
// in a live one.
//
// plugin_state layout (STATE_* below; plugin.c exports it by name, from which
// papilio.drive reads its offsets):
//   0 status: 0 flying, 1 left the altitude band, 2 non-finite state,
//     3 body speed above divergence_speed, 4 passed the course's last point
//   1 steps flown, 2 score (fitness sum), 3 positive work J, 4 net work J,
//   5-7 body centre of mass at the start (world, m),
//   8-10 centre of mass at the last counted step, relative to the start (m),
//   11 body pitch there (rad), 12-13 feathering command, left and right (rad),
//   14-17 amplitude factor: left from, to; right from, to;
//   18-21 offset (rad): left from, to; right from, to,
//   22 last control step, 23 last counted step, 24 started (1 after time 0),
//   25 the course's next point, 26 closest approach to it (m),
//   27-28 the feathering commands before the latest, left and right (rad),
//   29 the abdomen's target (rad),
//   30-43 every input of the network (IN_* order, each in its unit, unscaled) on the
//     state that the latest control period starts from: written after the step
//     that ends a period and at the flight's start, for every network ("external"
//     too), so that a host reads what a network would observe (papilio.env);
//     the target's four are 0 without a course,
//   44-46 the body's centre of mass then, relative to the start (world, m),
//   47 the step of that observation,
//   48 the reward's progress then (reward.c: the score, or on a course of points
//     k + (1 - d / l)), 49 the reward of the control period that ended there,
//   50-51 its terms (reward.c; 0 where the reward has fewer),
//   52... the network's weights (nweight), then when each point was passed
//   (s, NaN until then; ntarget), then the points (x y z each; ntarget), set
//   from config "targets" at reset: a host may give each simulation its own.
//
// Config attributes: README.md in this folder (the names: kAttributes,
// plugin.c). A malformed or missing value makes the model fail to load with a
// message naming the key.
//
// The files: plugin.c (the callbacks, registration and exports), config.c (the
// attributes, but for those of the curve and the network), curve.c (the
// flapping curve), network.c (the network's config and layers), control.c (a
// control period's commands), flight.c (each step's commands, the flight's end
// and sums), reward.c (a control period's observation and reward for a host).
#ifndef PAPILIO_DRIVE_DRIVE_H_
#define PAPILIO_DRIVE_DRIVE_H_

#include <mujoco/mujoco.h>

#define DRIVE_PLUGIN "papilio.drive"  // how its messages start

enum {
  STATE_STATUS = 0,
  STATE_STEPS,
  STATE_SCORE,
  STATE_POSITIVE_WORK,
  STATE_NET_WORK,
  STATE_COM0,
  STATE_FINAL_COM = STATE_COM0 + 3,
  STATE_FINAL_PITCH = STATE_FINAL_COM + 3,
  STATE_FEATHER,     // left, right
  STATE_AMPLITUDE = STATE_FEATHER + 2,  // left from, to; right from, to
  STATE_OFFSET = STATE_AMPLITUDE + 4,   // the same
  STATE_LAST_CONTROL = STATE_OFFSET + 4,
  STATE_LAST_STEP,
  STATE_STARTED,
  STATE_NEXT_TARGET,
  STATE_CLOSEST,
  STATE_FEATHER_FROM,  // left, right
  STATE_ABDOMEN = STATE_FEATHER_FROM + 2,  // the abdomen's target, rad
  STATE_OBSERVED,  // every input (IN_*, unscaled) at the latest control period's start
  STATE_COM = STATE_OBSERVED + 14,  // the centre of mass then, relative to the start (m)
  STATE_LAST_OBSERVED = STATE_COM + 3,  // the step of the latest observation
  STATE_PROGRESS,  // the reward's progress at the latest control period's start
  STATE_REWARD,    // the latest control period's reward, then its two terms
  STATE_WEIGHTS = STATE_REWARD + 3,
};

// A flight's status (STATE_STATUS); plugin.c exports their names.
enum { FLYING = 0, LEFT_BAND = 1, NON_FINITE = 2, TOO_FAST = 3, COMPLETE = 4, NSTATUS };
#define MAX_TARGETS 256  // papilio.course.MAX_TARGETS
enum { NET_NONE = 0, NET_PAPER, NET_MLP, NET_EXTERNAL };
#define NEXTERNAL 6  // the external commands: feathering, offset, amplitude, left and right
enum { FIT_NONE = 0, FIT_LITERAL, FIT_CORRECTED, FIT_CRUISE, FIT_WAYPOINTS, FIT_FOLLOW };
enum { SHAPE_HOLD = 0, SHAPE_LINEAR };  // config "command_shape"
enum { IN_PITCH = 0, IN_ALTITUDE, IN_FLAP, IN_FLAP_STATE, IN_FORWARD, IN_VERTICAL,
       IN_PITCH_RATE, IN_ROLL, IN_ROLL_RATE, IN_YAW_RATE, IN_TARGET_FORWARD, IN_TARGET_LEFT,
       IN_TARGET_UP, IN_TARGET_DISTANCE, NINPUT_KIND };
// the three kinds of output of the wings, then each kind per side (left, right), then
// the abdomen's pitch (a kind of its own, NKIND, for the body)
enum { OUT_FEATHERING = 0, OUT_OFFSET, OUT_AMPLITUDE, NKIND, NWING_OUTPUT = NKIND * 3,
       OUT_ABDOMEN = NWING_OUTPUT, NOUTPUT_KIND };

_Static_assert(STATE_COM - STATE_OBSERVED == NINPUT_KIND, "STATE_OBSERVED holds every input");

#define MAX_LAYERS 16
#define MAX_UNITS 1024
#define PAPER_DT (1e-4 / 1.2)

typedef struct {
  // the flapping curve: npiece cubic pieces on knots x, coefficients of
  // s^3, s^2, s, 1 (s = phase - x[i]) as scipy's PPoly keeps them
  int npiece;
  double* x;
  double* c;
  double frequency, wn, zeta;
  double centre, half_stroke, amplitude_max, flap_low, flap_high;
  double feather_low, feather_high;
  int flap_act[2], feather_act[2];
  int abdomen_act;  // the abdomen's servo ("abdomen"), or -1
  double abdomen_low, abdomen_high;  // its joint's range
  int act_qpos[4], act_dof[4];  // flap left, right, feather left, right
  int body, qpos_free, dof_free;
  double ipos[3];
  int control_steps;
  double dt;
  int command_shape;  // SHAPE_*: the feathering command within a control period
  // the network
  int network, nlayer, nweight, ninput, noutput;
  int sizes[MAX_LAYERS + 1];
  int input[NINPUT_KIND], output[NOUTPUT_KIND];
  double scale[NINPUT_KIND];
  int mirror;  // 1: the right wing's outputs from the inputs' mirror image
  double low[NOUTPUT_KIND], nominal[NOUTPUT_KIND], high[NOUTPUT_KIND];
  double half[NOUTPUT_KIND], shift[NOUTPUT_KIND], tanh_shift[NOUTPUT_KIND];
  int modulates;
  double amplitude_step, offset_step;  // the most a and d change per control period
  double scratch[2][MAX_UNITS];
  // termination and sums
  double altitude_limit, divergence_speed, level_band, altitude_tolerance, course_tolerance;
  int fitness;
  // the reward (reward.c): the flight time that it is a share of, s; the cruise's speed
  double duration, target_speed, speed_tolerance;
  // the course: ntarget points (in plugin_state), 0: none
  int ntarget;
  double target_radius;
  double target_interval;  // > 0: the course is one moving target's path ("target_interval", s)
  int target_mocap;  // the mocap index of "target_body", or -1
} Drive;

// Whether the network's target is one moving target (a path or a mocap body), not a course.
static inline int moving_target(const Drive* drive) {
  return drive->target_interval > 0 || drive->target_mocap >= 0;
}

#define MAX_KEYFRAMES 1000  // papilio.morphology.MAX_TABLE_ROWS
#define MIN_PHASE_STEP 1e-6  // papilio.flapping.MIN_PHASE_STEP, of a wingbeat

// The kind (OUT_*, or NKIND for the abdomen) of an output and its side: 0 left,
// 1 right, -1 both wings (or the body).
static inline int output_kind(int output) {
  return output < NKIND ? output : output == OUT_ABDOMEN ? NKIND : (output - NKIND) / 2;
}
static inline int output_side(int output) {
  return output < NKIND || output == OUT_ABDOMEN ? -1 : (output - NKIND) % 2;
}

// ---------------------------------------------------------------- across files

// config.c
Drive* drive_build(const mjModel* m, int instance);
void drive_free(Drive* drive);
int count_targets(const mjModel* m, int instance);

// curve.c: config "keyframes" into the curve (and its range); the curve's
// angle, rate and acceleration at time; the servo's feed-forward command.
int read_curve(const mjModel* m, int instance, Drive* drive);
void curve_at(const Drive* drive, double time, double out[3]);
double feedforward(const Drive* drive, double angle, double rate, double acc);

// network.c: the network's config (0, or -1 with a warning); its layers on
// drive->scratch[0] with weights w, returning the last layer's values.
extern const char* kInputNames[NINPUT_KIND];
extern const char* kOutputNames[NOUTPUT_KIND];
int read_network(const mjModel* m, int instance, Drive* drive);
const double* run_network(Drive* drive, const mjtNum* w);

// control.c: the body's centre of mass and attitude; a control period's commands.
void body_com(const Drive* drive, const mjtNum* qpos, double com[3]);
double body_pitch(const mjtNum* quat);
double body_roll(const mjtNum* quat);
void target_at(const mjData* d, const Drive* drive, const mjtNum* state, double time,
               double point[3]);
void control(const mjModel* m, const mjData* d, const Drive* drive, mjtNum* state,
             double time);
void observe_state(const mjData* d, const Drive* drive, mjtNum* state, double time);

// reward.c: the reward's progress on the state (at a control period's start); the
// observation, the progress and the reward of the control period that ends at step.
double reward_progress(const Drive* drive, const mjtNum* state);
void period_end(const mjData* d, const Drive* drive, mjtNum* state, double step);

// flight.c: the plugin's compute and advance callbacks.
void drive_compute(const mjModel* m, mjData* d, int instance, int capability_bit);
void drive_advance(const mjModel* m, mjData* d, int instance);

#endif  // PAPILIO_DRIVE_DRIVE_H_
