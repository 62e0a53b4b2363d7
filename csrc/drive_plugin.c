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
//     its own, clipped to the feathering joint's range, held over each control
//     period (0 without a network).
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
// in the body frame) and distance.
// A flight starts at time 0, wherever the data is then: forward at time 0
// restarts the bookkeeping there (a host that starts at another time gets the
// step index since time 0 as its steps, and the network's first output at the
// next control period). The time step, the joints' ranges and the body's
// centre of mass are read when the data is made: change them in the model, not
// in a live one.
//
// plugin_state layout (STATE_* below; papilio.drive reads it by these offsets):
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
//   27... the network's weights (nweight), then when each point was passed
//   (s, NaN until then; ntarget), then the points (x y z each; ntarget), set
//   from config "targets" at reset: a host may give each simulation its own.
//
// Config attributes (all numbers SI, angles in rad):
//   keyframes        "phase angle ..." of one wingbeat, phases in [0, 1)  required
//   frequency        wingbeat frequency, Hz                                 required
//   servo            "wn zeta": servo natural frequency (rad/s), damping    required
//   body             the free body whose pose is observed          default "body"
//   flap             the two flapping actuators    default "flap_left flap_right"
//   feather          the two feathering actuators  default "feather_left feather_right"
//   control_period   network period, s (a multiple of the time step)  default 1e-3
//   network          none, paper, mlp or external: the host writes the six
//                    per-side commands (feathering left, right, offset left,
//                    right, rad; amplitude left, right) into the weights' place
//                    of plugin_state before each control period  default none
//   layers           units per layer, inputs to outputs (mlp; paper: 4 4 1)
//   inputs           mlp inputs: pitch altitude flap flap_state forward_velocity
//                    vertical_velocity pitch_rate roll roll_rate yaw_rate
//                    target_forward target_left target_up target_distance
//   scales           one scale per input (its unit)
//   outputs          mlp outputs: feathering flap_offset flap_amplitude, each for
//                    both wings, or per side: feathering_left feathering_right
//                    flap_offset_left flap_offset_right flap_amplitude_left
//                    flap_amplitude_right (not a shared one and its sides)
//   mirror           false or true (mlp, shared outputs): the outputs set the
//                    left wing; the right wing's come from a second pass on
//                    the state's mirror image (roll, roll_rate, yaw_rate and
//                    target_left negated, flap the right wing's)  default false
//   offset_range     "low high" of flap_offset, rad          default "-0.349 0.349"
//   amplitude_range  "low high" of flap_amplitude            default "0.7 1.1"
//   stroke_rate      "amplitude offset": the most the stroke's amplitude factor
//                    (1/s) and offset (rad/s) change per second, each command
//                    met over as many control periods as it takes; the joint's
//                    range comes first (papilio.simulation.FlightParams)
//                                                                default none
//   weights          the network's weights (layer by layer: matrix row-major, biases)
//   altitude_limit   m                                               default 0.5
//   divergence_speed m/s                                             default 100
//   fitness          none, literal, corrected or cruise              default none
//   level_band       eq. 5's |y| up to which h = x, m                default 0.05
//   altitude_tolerance  cruise's level tolerance, m                  default 0.05
//   course_tolerance    cruise's course tolerance, m (0: none)        default 0
//   targets          the course: "x y z ..." relative to the start's centre of
//                    mass, world frame, m (1 to 256 points)          default none
//   target_radius    m                                               default 0.1
// A malformed or missing value makes the model fail to load with a message
// naming the key.

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <mujoco/mujoco.h>

#define PAPILIO_EXPORT __attribute__((visibility("default")))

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
  STATE_WEIGHTS,
};

enum { FLYING = 0, LEFT_BAND = 1, NON_FINITE = 2, TOO_FAST = 3, COMPLETE = 4 };
#define MAX_TARGETS 256  // papilio.course.MAX_TARGETS
enum { NET_NONE = 0, NET_PAPER, NET_MLP, NET_EXTERNAL };
#define NEXTERNAL 6  // the external commands: feathering, offset, amplitude, left and right
enum { FIT_NONE = 0, FIT_LITERAL, FIT_CORRECTED, FIT_CRUISE, FIT_WAYPOINTS };
enum { IN_PITCH = 0, IN_ALTITUDE, IN_FLAP, IN_FLAP_STATE, IN_FORWARD, IN_VERTICAL,
       IN_PITCH_RATE, IN_ROLL, IN_ROLL_RATE, IN_YAW_RATE, IN_TARGET_FORWARD, IN_TARGET_LEFT,
       IN_TARGET_UP, IN_TARGET_DISTANCE, NINPUT_KIND };
// the three kinds of output, then each kind per side (left, right)
enum { OUT_FEATHERING = 0, OUT_OFFSET, OUT_AMPLITUDE, NKIND, NOUTPUT_KIND = NKIND * 3 };

static const char* kInputNames[NINPUT_KIND] = {
    "pitch", "altitude", "flap", "flap_state", "forward_velocity", "vertical_velocity",
    "pitch_rate", "roll", "roll_rate", "yaw_rate", "target_forward", "target_left",
    "target_up", "target_distance"};
static const char* kOutputNames[NOUTPUT_KIND] = {
    "feathering", "flap_offset", "flap_amplitude", "feathering_left", "feathering_right",
    "flap_offset_left", "flap_offset_right", "flap_amplitude_left", "flap_amplitude_right"};

// The kind (OUT_*) of an output and its side: 0 left, 1 right, -1 both.
static int output_kind(int output) { return output < NKIND ? output : (output - NKIND) / 2; }
static int output_side(int output) { return output < NKIND ? -1 : (output - NKIND) % 2; }

#define MAX_LAYERS 16
#define MAX_UNITS 1024
#define PAPER_DT (1e-4 / 1.2)

static const char* kAttributes[] = {
    "keyframes", "frequency", "servo", "body", "flap", "feather", "control_period",
    "network", "layers", "inputs", "scales", "outputs", "mirror", "offset_range",
    "amplitude_range", "stroke_rate", "weights", "altitude_limit", "divergence_speed", "fitness",
    "level_band", "altitude_tolerance", "course_tolerance", "targets", "target_radius"};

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
  int act_qpos[4], act_dof[4];  // flap left, right, feather left, right
  int body, qpos_free, dof_free;
  double ipos[3];
  int control_steps;
  double dt;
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
  // the course: ntarget points (in plugin_state), 0: none
  int ntarget;
  double target_radius;
} Drive;

// ---------------------------------------------------------------- config

// Up to max numbers of a key into out; returns how many, or -1 (with a
// warning) if the text holds something else or a non-finite number.
static int parse_numbers(const mjModel* m, int instance, const char* key, double* out,
                         int max) {
  const char* text = mj_getPluginConfig(m, instance, key);
  if (!text) return 0;
  const char* p = text;
  int n = 0;
  for (;;) {
    while (*p == ' ' || *p == '\t' || *p == '\n' || *p == '\r') p++;
    if (!*p) break;
    char* end = NULL;
    double value = strtod(p, &end);
    if (end == p || !isfinite(value)) {
      mju_warning("papilio.drive: config '%s' must hold finite numbers, got '%.60s'", key,
                  text);
      return -1;
    }
    if (n == max) {
      mju_warning("papilio.drive: config '%s' holds more than %d numbers", key, max);
      return -1;
    }
    out[n++] = value;
    p = end;
  }
  return n;
}

// Exactly n numbers, or the defaults when the key is absent (required: an error).
static int read_exact(const mjModel* m, int instance, const char* key, double* out, int n,
                      int required) {
  double buffer[8];
  int got = parse_numbers(m, instance, key, buffer, 8);
  if (got < 0) return -1;
  if (got == 0 && !required) return 0;
  if (got != n) {
    mju_warning("papilio.drive: config '%s' must hold %d number(s), got %d", key, n, got);
    return -1;
  }
  memcpy(out, buffer, n * sizeof(double));
  return 0;
}

// The words of a key, each matched against names; returns how many, -1 on an unknown one.
static int read_names(const mjModel* m, int instance, const char* key, const char** names,
                      int nname, int* out, int max) {
  const char* text = mj_getPluginConfig(m, instance, key);
  if (!text) return 0;
  int n = 0;
  const char* p = text;
  for (;;) {
    while (*p == ' ' || *p == '\t' || *p == '\n' || *p == '\r') p++;
    if (!*p) break;
    int len = 0;
    while (p[len] && p[len] != ' ' && p[len] != '\t' && p[len] != '\n' && p[len] != '\r') {
      len++;
    }
    int found = -1;
    for (int i = 0; i < nname; i++) {
      if ((int)strlen(names[i]) == len && strncmp(p, names[i], len) == 0) found = i;
    }
    if (found < 0 || n == max) {
      char allowed[256] = "";
      for (int i = 0; i < nname; i++) {
        strncat(allowed, names[i], sizeof(allowed) - strlen(allowed) - 2);
        if (i + 1 < nname) strncat(allowed, ", ", sizeof(allowed) - strlen(allowed) - 1);
      }
      mju_warning("papilio.drive: config '%s': unknown or repeated name '%.*s'; choose from:"
                  " %s", key, len, p, allowed);
      return -1;
    }
    for (int i = 0; i < n; i++) {
      if (out[i] == found) {
        mju_warning("papilio.drive: config '%s' names '%s' twice", key, names[found]);
        return -1;
      }
    }
    out[n++] = found;
    p += len;
  }
  return n;
}

// One of names (default when absent), or -1 with a warning.
static int read_choice(const mjModel* m, int instance, const char* key, const char** names,
                       int nname, int fallback) {
  const char* text = mj_getPluginConfig(m, instance, key);
  if (!text || !text[0]) return fallback;
  for (int i = 0; i < nname; i++) {
    if (strcmp(text, names[i]) == 0) return i;
  }
  char allowed[128] = "";
  for (int i = 0; i < nname; i++) {
    strncat(allowed, names[i], sizeof(allowed) - strlen(allowed) - 2);
    if (i + 1 < nname) strncat(allowed, ", ", sizeof(allowed) - strlen(allowed) - 1);
  }
  mju_warning("papilio.drive: config '%s' must be one of %s, got '%s'", key, allowed, text);
  return -1;
}

// Two actuator names (key, else fallback) on hinge joints.
static int read_actuators(const mjModel* m, int instance, const char* key,
                          const char* fallback, int out[2]) {
  const char* text = mj_getPluginConfig(m, instance, key);
  if (!text || !text[0]) text = fallback;
  char a[128], b[128], extra[2];
  if (sscanf(text, "%127s %127s %1s", a, b, extra) != 2) {
    mju_warning("papilio.drive: config '%s' must name two actuators, got '%s'", key, text);
    return -1;
  }
  const char* names[2] = {a, b};
  for (int i = 0; i < 2; i++) {
    int id = mj_name2id(m, mjOBJ_ACTUATOR, names[i]);
    if (id < 0 || m->actuator_trntype[id] != mjTRN_JOINT ||
        m->jnt_type[m->actuator_trnid[2 * id]] != mjJNT_HINGE) {
      mju_warning("papilio.drive: config '%s': '%s' is not an actuator on a hinge joint"
                  " (id %d)", key, names[i], id);
      return -1;
    }
    out[i] = id;
  }
  return 0;
}

// The shape-preserving cubic of scipy's PchipInterpolator through (x, y),
// n > 2 points: its slopes (weighted harmonic means inside, Moler's one-sided
// three-point estimate at the ends), then the pieces as CubicHermiteSpline
// writes them, operation for operation, so that the curve has scipy's bits.
static double sign(double v) { return (v > 0) - (v < 0); }

static double edge_slope(double h0, double h1, double m0, double m1) {
  double d = ((2 * h0 + h1) * m0 - h0 * m1) / (h0 + h1);
  if (sign(d) != sign(m0)) return 0.0;
  if (sign(m0) != sign(m1) && fabs(d) > 3. * fabs(m0)) return 3. * m0;
  return d;
}

static int pchip(const double* x, const double* y, int n, double* c) {
  double* h = malloc(3 * n * sizeof(double));
  if (!h) return -1;
  double *mk = h + n, *dk = h + 2 * n;
  for (int k = 0; k < n - 1; k++) {
    h[k] = x[k + 1] - x[k];
    mk[k] = (y[k + 1] - y[k]) / h[k];
  }
  for (int k = 1; k < n - 1; k++) {
    if (sign(mk[k]) != sign(mk[k - 1]) || mk[k] == 0 || mk[k - 1] == 0) {
      dk[k] = 0.0;
    } else {
      double w1 = 2 * h[k] + h[k - 1], w2 = h[k] + 2 * h[k - 1];
      dk[k] = 1.0 / ((w1 / mk[k - 1] + w2 / mk[k]) / (w1 + w2));
    }
  }
  dk[0] = edge_slope(h[0], h[1], mk[0], mk[1]);
  dk[n - 1] = edge_slope(h[n - 2], h[n - 3], mk[n - 2], mk[n - 3]);
  for (int k = 0; k < n - 1; k++) {
    double slope = (y[k + 1] - y[k]) / h[k];
    double t = (dk[k] + dk[k + 1] - 2 * slope) / h[k];
    c[4 * k + 0] = t / h[k];
    c[4 * k + 1] = (slope - dk[k]) / h[k] - t;
    c[4 * k + 2] = dk[k];
    c[4 * k + 3] = y[k];
  }
  free(h);
  return 0;
}

static void drive_free(Drive* drive) {
  if (!drive) return;
  free(drive->x);
  free(drive->c);
  free(drive);
}

#define MAX_KEYFRAMES 1000  // papilio.morphology.MAX_TABLE_ROWS

static int read_curve(const mjModel* m, int instance, Drive* drive) {
  // the table, and the wrapped knots and values (3 more on each side)
  double* table = malloc((2 * MAX_KEYFRAMES + 1 + 2 * (MAX_KEYFRAMES + 6)) * sizeof(double));
  if (!table) return -1;
  double* x = table + 2 * MAX_KEYFRAMES + 1;
  double* y = x + MAX_KEYFRAMES + 6;
  int status = -1;
  const char* text = mj_getPluginConfig(m, instance, "keyframes");
  int count = 0;  // numbers in the text, for the message
  for (const char* p = text; p && *p; p++) {
    if ((p == text || p[-1] == ' ' || p[-1] == '\t' || p[-1] == '\n') && *p != ' ' &&
        *p != '\t' && *p != '\n') {
      count++;
    }
  }
  if (count % 2 || count < 6 || count > 2 * MAX_KEYFRAMES) {
    mju_warning("papilio.drive: config 'keyframes' must hold 3 to %d (phase, angle) pairs,"
                " got %d number(s)", MAX_KEYFRAMES, count);
    goto done;
  }
  int got = parse_numbers(m, instance, "keyframes", table, 2 * MAX_KEYFRAMES);
  if (got < 0) goto done;
  int n = got / 2;
  for (int i = 0; i < n; i++) {
    double phase = table[2 * i];
    if (phase < 0 || phase >= 1 || (i > 0 && phase <= table[2 * i - 2])) {
      mju_warning("papilio.drive: config 'keyframes': phases must increase strictly within"
                  " [0, 1)");
      goto done;
    }
  }
  // wrap the table as papilio.flapping does: the last and first keyframes of
  // the neighbouring wingbeats on either side
  int wrap = n - 1 < 3 ? n - 1 : 3, nknot = n + 2 * wrap;
  for (int i = 0; i < wrap; i++) {
    x[i] = table[2 * (n - wrap + i)] - 1;
    y[i] = table[2 * (n - wrap + i) + 1];
    x[wrap + n + i] = table[2 * i] + 1;
    y[wrap + n + i] = table[2 * i + 1];
  }
  double low = INFINITY, high = -INFINITY;
  for (int i = 0; i < n; i++) {
    x[wrap + i] = table[2 * i];
    y[wrap + i] = table[2 * i + 1];
    low = fmin(low, y[wrap + i]);
    high = fmax(high, y[wrap + i]);
  }
  drive->npiece = nknot - 1;
  drive->x = malloc(nknot * sizeof(double));
  drive->c = malloc(4 * drive->npiece * sizeof(double));
  if (!drive->x || !drive->c) goto done;
  memcpy(drive->x, x, nknot * sizeof(double));
  if (pchip(x, y, nknot, drive->c)) goto done;
  drive->centre = (low + high) / 2;
  drive->half_stroke = (high - low) / 2;
  int joint = m->actuator_trnid[2 * drive->flap_act[0]];
  drive->flap_low = m->jnt_range[2 * joint];
  drive->flap_high = m->jnt_range[2 * joint + 1];
  if (low < drive->flap_low - 1e-9 || high > drive->flap_high + 1e-9) {
    mju_warning("papilio.drive: config 'keyframes': the curve spans [%g, %g] rad, outside"
                " the flapping joint's range [%g, %g]", low, high, drive->flap_low,
                drive->flap_high);
    goto done;
  }
  double span = drive->flap_high - drive->flap_low;
  drive->amplitude_max = high > low ? span / (high - low) : INFINITY;
  status = 0;
done:
  free(table);
  return status;
}

// Piece of phase (scipy's find_interval: x[i] <= phase < x[i + 1]).
static int piece_of(const Drive* drive, double phase) {
  int lo = 0, hi = drive->npiece - 1;
  while (lo < hi) {
    int mid = (lo + hi + 1) / 2;
    if (drive->x[mid] <= phase) lo = mid; else hi = mid - 1;
  }
  return lo;
}

// The curve's angle (rad), rate (rad/s) and acceleration (rad/s^2) at time,
// evaluated as scipy's PPoly and its derivatives are (powers of s summed from
// the constant term up).
static void curve_at(const Drive* drive, double time, double out[3]) {
  double phase = fmod(time * drive->frequency, 1.0);
  if (phase != 0 && phase < 0) phase += 1.0;
  int i = piece_of(drive, phase);
  const double* c = drive->c + 4 * i;
  double s = phase - drive->x[i], s2 = s * s, s3 = s2 * s;
  out[0] = 0.0 + c[3] * 1.0 * 1.0;
  out[0] = out[0] + c[2] * s * 1.0;
  out[0] = out[0] + c[1] * s2 * 1.0;
  out[0] = out[0] + c[0] * s3 * 1.0;
  double r = 0.0 + (c[2] * 1.0) * 1.0 * 1.0;
  r = r + (c[1] * 2.0) * s * 1.0;
  r = r + (c[0] * 3.0) * s2 * 1.0;
  double a = 0.0 + (c[1] * 2.0) * 1.0 * 1.0;
  a = a + (c[0] * 6.0) * s * 1.0;
  out[1] = r * drive->frequency;
  out[2] = a * (drive->frequency * drive->frequency);
}

static double feedforward(const Drive* drive, double angle, double rate, double acc) {
  double wn = drive->wn;
  return angle + (2 * drive->zeta / wn) * rate + acc / (wn * wn);
}

// -1 (with a warning: config 'key' why) if any of the n keys is given, else 0.
static int refuse_keys(const mjModel* m, int instance, const char* const* keys, int n,
                       const char* why) {
  for (int k = 0; k < n; k++) {
    const char* text = mj_getPluginConfig(m, instance, keys[k]);
    if (text && text[0]) {
      mju_warning("papilio.drive: config '%s' %s", keys[k], why);
      return -1;
    }
  }
  return 0;
}

static int read_network(const mjModel* m, int instance, Drive* drive) {
  static const char* kNetworks[] = {"none", "paper", "mlp", "external"};
  drive->network = read_choice(m, instance, "network", kNetworks, 4, NET_NONE);
  if (drive->network < 0) return -1;
  static const char* kNetworkKeys[] = {"layers", "inputs", "scales", "outputs", "mirror",
                                       "weights"};
  drive->mirror = 0;
  if (drive->network == NET_EXTERNAL) {
    if (refuse_keys(m, instance, kNetworkKeys, 6,
                    "does not apply to network external (the host writes the commands into"
                    " plugin_state)")) {
      return -1;
    }
    drive->ninput = 0;
    drive->noutput = NEXTERNAL;
    for (int o = 0; o < NEXTERNAL; o++) drive->output[o] = NKIND + o;
    drive->nlayer = 0;
    drive->nweight = NEXTERNAL;
  }
  if (drive->network == NET_NONE) {
    if (refuse_keys(m, instance, kNetworkKeys, 6,
                    "needs a network (config 'network' paper or mlp)")) {
      return -1;
    }
    drive->nweight = 0;
    return 0;
  }
  double sizes[MAX_LAYERS + 1];
  int nsize = 0;
  if (drive->network == NET_PAPER) {
    nsize = 3;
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
    if (refuse_keys(m, instance, keys, 7,
                    "applies to network mlp; the paper's network is 4-4-1 with fixed inputs")) {
      return -1;
    }
  } else if (drive->network == NET_MLP) {
    nsize = parse_numbers(m, instance, "layers", sizes, MAX_LAYERS + 1);
    if (nsize < 0) return -1;
    if (nsize < 2) {
      mju_warning("papilio.drive: config 'layers' must give the units of at least the input"
                  " and the output layer");
      return -1;
    }
    drive->ninput = read_names(m, instance, "inputs", kInputNames, NINPUT_KIND,
                               drive->input, NINPUT_KIND);
    if (drive->ninput < 0) return -1;
    drive->noutput = read_names(m, instance, "outputs", kOutputNames, NOUTPUT_KIND,
                                drive->output, NOUTPUT_KIND);
    if (drive->noutput < 0) return -1;
    for (int a = 0; a < drive->noutput; a++) {
      for (int b = 0; b < drive->noutput; b++) {
        if (output_side(drive->output[a]) < 0 && output_side(drive->output[b]) >= 0 &&
            output_kind(drive->output[a]) == output_kind(drive->output[b])) {
          mju_warning("papilio.drive: config 'outputs' names '%s' for both wings and '%s' for"
                      " one: choose one of the two", kOutputNames[drive->output[a]],
                      kOutputNames[drive->output[b]]);
          return -1;
        }
      }
    }
    static const char* kBooleans[] = {"false", "true"};
    drive->mirror = read_choice(m, instance, "mirror", kBooleans, 2, 0);
    if (drive->mirror < 0) return -1;
    for (int o = 0; o < drive->noutput && drive->mirror; o++) {
      if (output_side(drive->output[o]) >= 0) {
        mju_warning("papilio.drive: config 'mirror' true takes outputs for both wings"
                    " (feathering, flap_offset, flap_amplitude), each then set per wing,"
                    " got '%s'", kOutputNames[drive->output[o]]);
        return -1;
      }
    }
    if (drive->ninput != sizes[0] || drive->noutput != sizes[nsize - 1]) {
      mju_warning("papilio.drive: config 'layers' must start with the number of 'inputs' (%d)"
                  " and end with the number of 'outputs' (%d)", drive->ninput,
                  drive->noutput);
      return -1;
    }
    double scales[NINPUT_KIND];
    int nscale = parse_numbers(m, instance, "scales", scales, NINPUT_KIND);
    if (nscale < 0) return -1;
    if (nscale != drive->ninput) {
      mju_warning("papilio.drive: config 'scales' must hold one number per input (%d), got %d",
                  drive->ninput, nscale);
      return -1;
    }
    for (int i = 0; i < nscale; i++) {
      if (!(scales[i] > 0)) {
        mju_warning("papilio.drive: config 'scales' must be > 0");
        return -1;
      }
      drive->scale[drive->input[i]] = scales[i];
    }
  }
  if (drive->network != NET_EXTERNAL) {
    drive->nlayer = nsize - 1;
    drive->nweight = 0;
  } else {
    nsize = 0;
  }
  for (int l = 0; l < nsize; l++) {
    if (sizes[l] != floor(sizes[l]) || sizes[l] < 1 || sizes[l] > MAX_UNITS) {
      mju_warning("papilio.drive: config 'layers' must hold whole numbers from 1 to %d",
                  MAX_UNITS);
      return -1;
    }
    drive->sizes[l] = (int)sizes[l];
    if (l > 0) drive->nweight += drive->sizes[l - 1] * drive->sizes[l] + drive->sizes[l];
  }
  // output ranges (low, nominal, high), as papilio.controllers
  double offset[2] = {-20 * mjPI / 180, 20 * mjPI / 180}, amplitude[2] = {0.7, 1.1};
  if (read_exact(m, instance, "offset_range", offset, 2, 0)) return -1;
  if (read_exact(m, instance, "amplitude_range", amplitude, 2, 0)) return -1;
  if (!(offset[0] < 0 && 0 < offset[1]) || !(0 < amplitude[0] && amplitude[0] < 1 &&
                                             1 < amplitude[1])) {
    mju_warning("papilio.drive: config 'offset_range' must be low < 0 < high and"
                " 'amplitude_range' 0 < low < 1 < high");
    return -1;
  }
  double ranges[NOUTPUT_KIND][3] = {{drive->feather_low, 0.0, drive->feather_high},
                                    {offset[0], 0.0, offset[1]},
                                    {amplitude[0], 1.0, amplitude[1]}};
  drive->modulates = 0;
  for (int o = 0; o < drive->noutput; o++) {
    const double* r = ranges[output_kind(drive->output[o])];
    drive->low[o] = r[0];
    drive->nominal[o] = r[1];
    drive->high[o] = r[2];
    drive->half[o] = (r[2] - r[0]) / 2;
    drive->shift[o] = atanh((2 * r[1] - r[0] - r[2]) / (r[2] - r[0]));
    drive->tanh_shift[o] = tanh(drive->shift[o]);
    if (output_kind(drive->output[o]) != OUT_FEATHERING) drive->modulates = 1;
  }
  // the config's weights are checked here (reset copies them into the state)
  const char* weights = mj_getPluginConfig(m, instance, "weights");
  if (weights && weights[0]) {
    double* buffer = malloc((drive->nweight + 1) * sizeof(double));
    int got = buffer ? parse_numbers(m, instance, "weights", buffer, drive->nweight + 1) : -1;
    free(buffer);
    if (got < 0) return -1;
    if (got != drive->nweight) {
      mju_warning("papilio.drive: config 'weights' must hold %d numbers for this network,"
                  " got %d", drive->nweight, got);
      return -1;
    }
  }
  return 0;
}

// The number of points of config "targets" (numbers / 3), or 0 without it.
static int count_targets(const mjModel* m, int instance) {
  double buffer[3 * MAX_TARGETS + 1];
  int n = parse_numbers(m, instance, "targets", buffer, 3 * MAX_TARGETS + 1);
  return n > 0 && n % 3 == 0 && n <= 3 * MAX_TARGETS ? n / 3 : 0;
}

static int read_course(const mjModel* m, int instance, Drive* drive) {
  const char* text = mj_getPluginConfig(m, instance, "targets");
  drive->ntarget = 0;
  drive->target_radius = 0.1;
  if (read_exact(m, instance, "target_radius", &drive->target_radius, 1, 0)) return -1;
  if (!(drive->target_radius > 0)) {
    mju_warning("papilio.drive: config 'target_radius' must be > 0 m");
    return -1;
  }
  if (text && text[0]) {
    double buffer[3 * MAX_TARGETS + 1];
    int n = parse_numbers(m, instance, "targets", buffer, 3 * MAX_TARGETS + 1);
    if (n < 0) return -1;
    if (n < 3 || n % 3 != 0 || n > 3 * MAX_TARGETS) {
      mju_warning("papilio.drive: config 'targets' must hold 1 to %d points of 3 numbers"
                  " x y z (m), got %d numbers", MAX_TARGETS, n);
      return -1;
    }
    drive->ntarget = n / 3;
  }
  int observes = 0;
  for (int i = 0; i < drive->ninput; i++) observes |= drive->input[i] >= IN_TARGET_FORWARD;
  if ((observes || drive->fitness == FIT_WAYPOINTS) && !drive->ntarget) {
    mju_warning("papilio.drive: the network's target inputs and fitness 'waypoints' need a"
                " course: config 'targets'");
    return -1;
  }
  return 0;
}

static Drive* drive_build(const mjModel* m, int instance) {
  Drive* drive = calloc(1, sizeof(Drive));
  if (!drive) return NULL;
  if (m->opt.integrator == mjINT_RK4) {
    mju_warning("papilio.drive: needs a one-stage integrator (Euler, implicit or"
                " implicitfast): it sets each step's controls once, at the step's start");
    goto fail;
  }
  if (read_actuators(m, instance, "flap", "flap_left flap_right", drive->flap_act) ||
      read_actuators(m, instance, "feather", "feather_left feather_right",
                     drive->feather_act)) {
    goto fail;
  }
  int feather_joint = m->actuator_trnid[2 * drive->feather_act[0]];
  drive->feather_low = m->jnt_range[2 * feather_joint];
  drive->feather_high = m->jnt_range[2 * feather_joint + 1];
  int acts[4] = {drive->flap_act[0], drive->flap_act[1], drive->feather_act[0],
                 drive->feather_act[1]};
  for (int i = 0; i < 4; i++) {
    int joint = m->actuator_trnid[2 * acts[i]];
    drive->act_qpos[i] = m->jnt_qposadr[joint];
    drive->act_dof[i] = m->jnt_dofadr[joint];
  }
  const char* body = mj_getPluginConfig(m, instance, "body");
  if (!body || !body[0]) body = "body";
  drive->body = mj_name2id(m, mjOBJ_BODY, body);
  if (drive->body < 0 || m->body_jntnum[drive->body] < 1 ||
      m->jnt_type[m->body_jntadr[drive->body]] != mjJNT_FREE) {
    mju_warning("papilio.drive: config 'body': '%s' is not a body with a free joint", body);
    goto fail;
  }
  drive->qpos_free = m->jnt_qposadr[m->body_jntadr[drive->body]];
  drive->dof_free = m->jnt_dofadr[m->body_jntadr[drive->body]];
  mju_copy3(drive->ipos, m->body_ipos + 3 * drive->body);

  const char* required[3] = {mj_getPluginConfig(m, instance, "keyframes"),
                             mj_getPluginConfig(m, instance, "frequency"),
                             mj_getPluginConfig(m, instance, "servo")};
  if (!required[0] || !required[0][0] || !required[1] || !required[1][0] || !required[2] ||
      !required[2][0]) {
    mju_warning("papilio.drive: config 'keyframes', 'frequency' and 'servo' are required");
    goto fail;
  }
  if (read_curve(m, instance, drive)) goto fail;
  double frequency, servo[2];
  if (read_exact(m, instance, "frequency", &frequency, 1, 1) ||
      read_exact(m, instance, "servo", servo, 2, 1)) {
    goto fail;
  }
  if (!(frequency > 0) || !(servo[0] > 0) || !(servo[1] > 0)) {
    mju_warning("papilio.drive: config 'frequency' and 'servo' (wn zeta) must be > 0");
    goto fail;
  }
  drive->frequency = frequency;
  drive->wn = servo[0];
  drive->zeta = servo[1];

  drive->dt = m->opt.timestep;
  double period = 1e-3;
  if (read_exact(m, instance, "control_period", &period, 1, 0)) goto fail;
  double steps = round(period / drive->dt);
  if (steps < 1 || steps > 1e9 || fabs(steps * drive->dt - period) > 1e-6 * period) {
    mju_warning("papilio.drive: config 'control_period' (%g s) must be a whole multiple of"
                " the time step (%g s)", period, drive->dt);
    goto fail;
  }
  drive->control_steps = (int)steps;
  if (read_network(m, instance, drive)) goto fail;
  double stroke_rate[2] = {INFINITY, INFINITY};
  if (read_exact(m, instance, "stroke_rate", stroke_rate, 2, 0)) goto fail;
  if (!(stroke_rate[0] > 0 && stroke_rate[1] > 0)) {
    mju_warning("papilio.drive: config 'stroke_rate' (amplitude 1/s, offset rad/s) must be"
                " > 0");
    goto fail;
  }
  drive->amplitude_step = stroke_rate[0] * (drive->control_steps * drive->dt);
  drive->offset_step = stroke_rate[1] * (drive->control_steps * drive->dt);

  drive->altitude_limit = 0.5;
  drive->divergence_speed = 100;
  drive->level_band = 0.05;
  drive->altitude_tolerance = 0.05;
  drive->course_tolerance = 0;
  if (read_exact(m, instance, "course_tolerance", &drive->course_tolerance, 1, 0)) goto fail;
  if (!(drive->course_tolerance >= 0)) {
    mju_warning("papilio.drive: config 'course_tolerance' must be >= 0 m (0: none)");
    goto fail;
  }
  if (read_exact(m, instance, "altitude_limit", &drive->altitude_limit, 1, 0) ||
      read_exact(m, instance, "divergence_speed", &drive->divergence_speed, 1, 0) ||
      read_exact(m, instance, "level_band", &drive->level_band, 1, 0) ||
      read_exact(m, instance, "altitude_tolerance", &drive->altitude_tolerance, 1, 0)) {
    goto fail;
  }
  if (!(drive->altitude_limit > 0 && drive->divergence_speed > 0 && drive->level_band > 0 &&
        drive->altitude_tolerance > 0)) {
    mju_warning("papilio.drive: config 'altitude_limit', 'divergence_speed', 'level_band' and"
                " 'altitude_tolerance' must be > 0");
    goto fail;
  }
  static const char* kFitness[] = {"none", "literal", "corrected", "cruise", "waypoints"};
  drive->fitness = read_choice(m, instance, "fitness", kFitness, 5, FIT_NONE);
  if (drive->fitness < 0) goto fail;
  if (read_course(m, instance, drive)) goto fail;
  return drive;

fail:
  drive_free(drive);
  return NULL;
}

// ---------------------------------------------------------------- the flight

// Centre of mass of the body (world) from its free joint's pose.
static void body_com(const Drive* drive, const mjtNum* qpos, double com[3]) {
  double arm[3];
  mju_rotVecQuat(arm, drive->ipos, qpos + drive->qpos_free + 3);
  for (int i = 0; i < 3; i++) com[i] = qpos[drive->qpos_free + i] + arm[i];
}

// Nose-up pitch: the elevation of the body's x axis (papilio.simulation.body_pitch).
static double body_pitch(const mjtNum* quat) {
  double w = quat[0], x = quat[1], y = quat[2], z = quat[3];
  double nx = 1 - 2 * (y * y + z * z), ny = 2 * (x * y + w * z), nz = 2 * (x * z - w * y);
  return atan2(nz, hypot(nx, ny));
}

// Roll, right wing down positive (papilio.simulation.body_roll).
static double body_roll(const mjtNum* quat) {
  double w = quat[0], x = quat[1], y = quat[2], z = quat[3];
  return atan2(2 * (y * z + w * x), 1 - 2 * (x * x + y * y));
}

// The network's layers on drive->scratch[0] (its scaled inputs), weights w
// (papilio.controllers.MLPController's layout); returns its last layer's values.
static const double* run_network(Drive* drive, const mjtNum* w) {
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

// Run the network on the data's state; store its outputs in state.
static void control(const mjModel* m, const mjData* d, const Drive* drive0, mjtNum* state,
                    double time) {
  Drive* drive = (Drive*)drive0;  // scratch only
  const mjtNum* qpos = d->qpos;
  const mjtNum* qvel = d->qvel;
  // per side (left, right), as papilio.controllers.MLPController sets them
  double feathering[2] = {0.0, 0.0}, amplitude[2] = {1.0, 1.0}, offset[2] = {0.0, 0.0};
  if (drive->network == NET_EXTERNAL) {  // the host's commands, in their ranges
    for (int o = 0; o < NEXTERNAL; o++) {
      double y = fmin(fmax(state[STATE_WEIGHTS + o], drive->low[o]), drive->high[o]);
      int kind = output_kind(drive->output[o]), side = output_side(drive->output[o]);
      double* target = kind == OUT_FEATHERING ? feathering : kind == OUT_OFFSET ? offset
                                                                                 : amplitude;
      target[side] = y;
    }
  } else if (drive->network != NET_NONE) {
    double com[3];
    body_com(drive, qpos, com);
    double value[NINPUT_KIND];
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
    if (drive->ntarget) {  // the next point seen from the body
      int next = (int)state[STATE_NEXT_TARGET];
      if (next > drive->ntarget - 1) next = drive->ntarget - 1;
      double to[3], seen[3], inverse[4];
      const mjtNum* point = state + STATE_WEIGHTS + drive->nweight + drive->ntarget + 3 * next;
      for (int j = 0; j < 3; j++) to[j] = state[STATE_COM0 + j] + point[j] - com[j];
      mju_negQuat(inverse, qpos + drive->qpos_free + 3);
      mju_rotVecQuat(seen, to, inverse);
      double distance = sqrt(seen[0] * seen[0] + seen[1] * seen[1] + seen[2] * seen[2]);
      double scale = 1.0 / fmax(distance, 1e-12);
      value[IN_TARGET_FORWARD] = seen[0] * scale;
      value[IN_TARGET_LEFT] = seen[1] * scale;
      value[IN_TARGET_UP] = seen[2] * scale;
      value[IN_TARGET_DISTANCE] = distance;
    }

    // mirrored, the right wing's pass sees the state reflected left to right
    for (int pass = 0; pass < 1 + drive->mirror; pass++) {
      double* in = drive->scratch[0];
      for (int i = 0; i < drive->ninput; i++) {
        int kind = drive->input[i];
        double sign = pass && (kind == IN_ROLL || kind == IN_ROLL_RATE || kind == IN_YAW_RATE ||
                               kind == IN_TARGET_LEFT) ? -1.0 : 1.0;
        // the mirror image's flap angle is the right wing's
        double v = pass && kind == IN_FLAP ? qpos[drive->act_qpos[1]] : value[kind];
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
        int kind = output_kind(drive->output[o]), side = output_side(drive->output[o]);
        double* target = kind == OUT_FEATHERING ? feathering
                         : kind == OUT_OFFSET   ? offset
                                                : amplitude;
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
  for (int side = 0; side < 2; side++) {
    state[STATE_FEATHER + side] = fmin(fmax(feathering[side], drive->feather_low),
                                       drive->feather_high);
    // the stroke's change limited, then kept inside the flapping joint
    // (papilio.simulation._FlapModulation.update)
    mjtNum* a_state = state + STATE_AMPLITUDE + 2 * side;
    mjtNum* d_state = state + STATE_OFFSET + 2 * side;
    double a = fmin(fmax(amplitude[side], a_state[1] - drive->amplitude_step),
                    a_state[1] + drive->amplitude_step);
    double d_ = fmin(fmax(offset[side], d_state[1] - drive->offset_step),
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

// Before the actuators: the servo commands of the step that starts now.
static void drive_compute(const mjModel* m, mjData* d, int instance, int capability_bit) {
  const Drive* drive = (const Drive*)d->plugin_data[instance];
  if (!drive) return;
  mjtNum* state = d->plugin_state + m->plugin_stateadr[instance];
  double step = round(d->time / drive->dt);
  if (step == 0 || !state[STATE_STARTED]) drive_start(m, d, drive, state);
  int within = (int)fmod(step, drive->control_steps);
  if (within == 0 && step != state[STATE_LAST_CONTROL]) {
    control(m, d, drive, state, step * drive->dt);
    state[STATE_LAST_CONTROL] = step;
  }
  double time = step * drive->dt, curve[3];
  curve_at(drive, time, curve);
  for (int side = 0; side < 2; side++) {
    double flap;
    if (!drive->modulates) {
      flap = feedforward(drive, curve[0], curve[1], curve[2]);
    } else {  // the ramp of papilio.simulation._FlapModulation.commands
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
      flap = feedforward(drive, target, target_rate, target_acc);
    }
    d->ctrl[drive->flap_act[side]] = flap;
    d->ctrl[drive->feather_act[side]] = state[STATE_FEATHER + side];
  }
}

// After the step: check the new state and add the step to the sums.
static void drive_advance(const mjModel* m, mjData* d, int instance) {
  const Drive* drive = (const Drive*)d->plugin_data[instance];
  if (!drive) return;
  mjtNum* state = d->plugin_state + m->plugin_stateadr[instance];
  double step = round(d->time / drive->dt);
  if (state[STATE_STATUS] != FLYING || !state[STATE_STARTED] ||
      step <= state[STATE_LAST_STEP]) {
    return;
  }
  state[STATE_LAST_STEP] = step;
  for (int i = 0; i < m->nq; i++) {
    if (!isfinite(d->qpos[i])) { state[STATE_STATUS] = NON_FINITE; break; }
  }
  for (int i = 0; i < m->nv && state[STATE_STATUS] == FLYING; i++) {
    if (!isfinite(d->qvel[i])) state[STATE_STATUS] = NON_FINITE;
  }
  const mjtNum* v = d->qvel + drive->dof_free;
  if (state[STATE_STATUS] == FLYING &&
      v[0] * v[0] + v[1] * v[1] + v[2] * v[2] >
          drive->divergence_speed * drive->divergence_speed) {
    state[STATE_STATUS] = TOO_FAST;
  }
  if (state[STATE_STATUS] != FLYING) {
    state[STATE_STEPS] = step - 1;  // the step that failed does not count
    return;
  }
  double com[3];
  body_com(drive, d->qpos, com);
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
  }
  state[STATE_SCORE] += term;
  // the servos' work over the step (papilio.simulation.servo_power)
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
  for (int i = 0; i < 3; i++) state[STATE_FINAL_COM + i] = com[i] - state[STATE_COM0 + i];
  state[STATE_FINAL_PITCH] = body_pitch(d->qpos + drive->qpos_free + 3);
  state[STATE_STEPS] = step;
  if (fabs(y) > drive->altitude_limit) state[STATE_STATUS] = LEFT_BAND;
  int next = (int)state[STATE_NEXT_TARGET];
  if (next < drive->ntarget) {  // the course (papilio.course.Progress.walk)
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
}

// ---------------------------------------------------------------- plugin

// The state's size from the config alone (the model's other arrays are not
// filled yet when MuJoCo asks); init checks the config in full.
static int drive_nstate(const mjModel* m, int instance) {
  const char* network = mj_getPluginConfig(m, instance, "network");
  int course = 4 * count_targets(m, instance);  // pass times and points
  if (!network || !network[0] || strcmp(network, "none") == 0) return STATE_WEIGHTS + course;
  if (strcmp(network, "paper") == 0) return STATE_WEIGHTS + 25 + course;
  if (strcmp(network, "external") == 0) return STATE_WEIGHTS + NEXTERNAL + course;
  double sizes[MAX_LAYERS + 1];
  int n = parse_numbers(m, instance, "layers", sizes, MAX_LAYERS + 1), nweight = 0;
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
    parse_numbers(m, instance, "weights", plugin_state + STATE_WEIGHTS, nweight);
  }
  if (ntarget) {
    parse_numbers(m, instance, "targets", plugin_state + STATE_WEIGHTS + nweight + ntarget,
                  3 * ntarget);
  }
  const char* network = mj_getPluginConfig(m, instance, "network");
  if (network && strcmp(network, "external") == 0 && nweight == NEXTERNAL) {
    plugin_state[STATE_WEIGHTS + 4] = plugin_state[STATE_WEIGHTS + 5] = 1.0;  // amplitude 1
  }
}

mjPLUGIN_LIB_INIT(papilio_drive) {
  mjpPlugin plugin;
  mjp_defaultPlugin(&plugin);
  plugin.name = "papilio.drive";
  plugin.capabilityflags |= mjPLUGIN_PASSIVE;
  plugin.nattribute = sizeof(kAttributes) / sizeof(kAttributes[0]);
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
  if (!plugin || strcmp(plugin->name, "papilio.drive") != 0) return -1;
  const Drive* drive = (const Drive*)d->plugin_data[instance];
  if (!drive) return -1;
  curve_at(drive, time, out);
  out[3] = feedforward(drive, out[0], out[1], out[2]);
  return 0;
}

// Offset of the weights in a papilio.drive instance's plugin_state.
PAPILIO_EXPORT int papilio_drive_weights_offset(void) { return STATE_WEIGHTS; }
