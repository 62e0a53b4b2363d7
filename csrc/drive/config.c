// papilio.drive's config attributes into its instance (README.md lists them),
// but for the curve's (curve.c) and the network's (network.c).

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common/config.h"
#include "drive/drive.h"

// Two actuator names (key, else fallback) on hinge joints.
static int read_actuators(const mjModel* m, int instance, const char* key,
                          const char* fallback, int out[2]) {
  const char* text = mj_getPluginConfig(m, instance, key);
  if (!text || !text[0]) text = fallback;
  char a[128], b[128], extra[2];
  if (sscanf(text, "%127s %127s %1s", a, b, extra) != 2) {
    mju_warning(DRIVE_PLUGIN ": config '%s' must name two actuators, got '%s'", key, text);
    return -1;
  }
  const char* names[2] = {a, b};
  for (int i = 0; i < 2; i++) {
    int id = mj_name2id(m, mjOBJ_ACTUATOR, names[i]);
    if (id < 0 || m->actuator_trntype[id] != mjTRN_JOINT ||
        m->jnt_type[m->actuator_trnid[2 * id]] != mjJNT_HINGE) {
      mju_warning(DRIVE_PLUGIN ": config '%s': '%s' is not an actuator on a hinge joint"
                  " (id %d)", key, names[i], id);
      return -1;
    }
    out[i] = id;
  }
  return 0;
}

// The four actuators drive four joints, one flapping and one feathering joint
// on each wing: left before right in each pair, the left wing on the body's +y
// side, and on each wing the flapping joint first (outer), then the feathering
// joint. 0, or -1 with a warning naming what is doubled or crossed.
static int check_wings(const mjModel* m, const Drive* drive) {
  int act[4] = {drive->flap_act[0], drive->flap_act[1], drive->feather_act[0],
                drive->feather_act[1]};
  int joint[4];
  for (int i = 0; i < 4; i++) joint[i] = m->actuator_trnid[2 * act[i]];
  for (int i = 0; i < 4; i++) {
    for (int j = 0; j < i; j++) {
      if (act[i] == act[j]) {
        mju_warning(DRIVE_PLUGIN ": config 'flap' and 'feather' must name four actuators;"
                    " they name '%s' twice", mj_id2name(m, mjOBJ_ACTUATOR, act[i]));
        return -1;
      }
      if (joint[i] == joint[j]) {
        mju_warning(DRIVE_PLUGIN ": config 'flap' and 'feather' must name four actuators on"
                    " four joints; '%s' and '%s' both drive joint '%s'",
                    mj_id2name(m, mjOBJ_ACTUATOR, act[j]), mj_id2name(m, mjOBJ_ACTUATOR, act[i]),
                    mj_id2name(m, mjOBJ_JOINT, joint[i]));
        return -1;
      }
    }
  }
  for (int side = 0; side < 2; side++) {
    int flap = joint[side], feather = joint[2 + side];
    if (m->jnt_bodyid[flap] != m->jnt_bodyid[feather] || flap > feather) {
      mju_warning(DRIVE_PLUGIN ": config 'flap' and 'feather': the %s actuators ('%s', '%s')"
                  " must drive the flapping joint and then the feathering joint of one wing",
                  side ? "right" : "left", mj_id2name(m, mjOBJ_ACTUATOR, act[side]),
                  mj_id2name(m, mjOBJ_ACTUATOR, act[2 + side]));
      return -1;
    }
  }
  int left = m->jnt_bodyid[joint[0]], right = m->jnt_bodyid[joint[1]];
  if (left == right || !(m->body_pos[3 * left + 1] > m->body_pos[3 * right + 1])) {
    mju_warning(DRIVE_PLUGIN ": config 'flap' and 'feather' name the left wing first: its"
                " body ('%s') must lie on the +y side of the right one's ('%s')",
                mj_id2name(m, mjOBJ_BODY, left), mj_id2name(m, mjOBJ_BODY, right));
    return -1;
  }
  return 0;
}

// The flapping and feathering actuators ("flap", "feather"), their joints'
// addresses and the feathering range; 0, or -1 with a warning.
static int read_joints(const mjModel* m, int instance, Drive* drive) {
  if (read_actuators(m, instance, "flap", "flap_left flap_right", drive->flap_act) ||
      read_actuators(m, instance, "feather", "feather_left feather_right",
                     drive->feather_act)) {
    return -1;
  }
  if (check_wings(m, drive)) return -1;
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
  return 0;
}

// The abdomen's servo ("abdomen": an actuator on a hinge joint, optional) and its
// joint's range; 0, or -1 with a warning.
static int read_abdomen(const mjModel* m, int instance, Drive* drive) {
  drive->abdomen_act = -1;
  drive->abdomen_low = drive->abdomen_high = 0.0;
  const char* name = mj_getPluginConfig(m, instance, "abdomen");
  if (!name || !name[0]) return 0;
  int id = mj_name2id(m, mjOBJ_ACTUATOR, name);
  if (id < 0 || m->actuator_trntype[id] != mjTRN_JOINT ||
      m->jnt_type[m->actuator_trnid[2 * id]] != mjJNT_HINGE) {
    mju_warning(DRIVE_PLUGIN ": config 'abdomen': '%s' is not an actuator on a hinge joint",
                name);
    return -1;
  }
  for (int i = 0; i < 2; i++) {
    if (id == drive->flap_act[i] || id == drive->feather_act[i]) {
      mju_warning(DRIVE_PLUGIN ": config 'abdomen': '%s' already drives a wing", name);
      return -1;
    }
  }
  int joint = m->actuator_trnid[2 * id];
  drive->abdomen_act = id;
  drive->abdomen_low = m->jnt_range[2 * joint];
  drive->abdomen_high = m->jnt_range[2 * joint + 1];
  return 0;
}

// The observed body ("body"), with a free joint; 0, or -1 with a warning.
static int read_body(const mjModel* m, int instance, Drive* drive) {
  const char* body = mj_getPluginConfig(m, instance, "body");
  if (!body || !body[0]) body = "body";
  drive->body = mj_name2id(m, mjOBJ_BODY, body);
  if (drive->body < 0 || m->body_jntnum[drive->body] < 1 ||
      m->jnt_type[m->body_jntadr[drive->body]] != mjJNT_FREE) {
    mju_warning(DRIVE_PLUGIN ": config 'body': '%s' is not a body with a free joint", body);
    return -1;
  }
  drive->qpos_free = m->jnt_qposadr[m->body_jntadr[drive->body]];
  drive->dof_free = m->jnt_dofadr[m->body_jntadr[drive->body]];
  mju_copy3(drive->ipos, m->body_ipos + 3 * drive->body);
  return 0;
}

// The required "keyframes", "frequency" and "servo"; 0, or -1 with a warning.
static int read_flapping(const mjModel* m, int instance, Drive* drive) {
  if (!config_given(m, instance, "keyframes") || !config_given(m, instance, "frequency") ||
      !config_given(m, instance, "servo")) {
    mju_warning(DRIVE_PLUGIN ": config 'keyframes', 'frequency' and 'servo' are required");
    return -1;
  }
  if (read_curve(m, instance, drive)) return -1;
  double frequency, servo[2];
  if (config_exact(m, instance, DRIVE_PLUGIN, "frequency", &frequency, 1, 1) ||
      config_exact(m, instance, DRIVE_PLUGIN, "servo", servo, 2, 1)) {
    return -1;
  }
  if (!(frequency > 0) || !(servo[0] > 0) || !(servo[1] > 0)) {
    mju_warning(DRIVE_PLUGIN ": config 'frequency' and 'servo' (wn zeta) must be > 0");
    return -1;
  }
  drive->frequency = frequency;
  drive->wn = servo[0];
  drive->zeta = servo[1];
  return 0;
}

// "control_period", a whole multiple of the time step, and how the feathering
// command goes within it ("command_shape"); 0, or -1 with a warning.
static int read_control_period(const mjModel* m, int instance, Drive* drive) {
  drive->dt = m->opt.timestep;
  double period = 1e-3;
  if (config_exact(m, instance, DRIVE_PLUGIN, "control_period", &period, 1, 0)) return -1;
  double steps = round(period / drive->dt);
  if (steps < 1 || steps > 1e9 || fabs(steps * drive->dt - period) > 1e-6 * period) {
    mju_warning(DRIVE_PLUGIN ": config 'control_period' (%g s) must be a whole multiple of"
                " the time step (%g s)", period, drive->dt);
    return -1;
  }
  drive->control_steps = (int)steps;
  static const char* kShapes[] = {"hold", "linear"};
  drive->command_shape = config_choice(m, instance, DRIVE_PLUGIN, "command_shape", kShapes, 2,
                                       SHAPE_HOLD);
  return drive->command_shape < 0 ? -1 : 0;
}

// "stroke_rate" as the most the amplitude factor and offset change per control
// period; 0, or -1 with a warning.
static int read_stroke_rate(const mjModel* m, int instance, Drive* drive) {
  double stroke_rate[2] = {INFINITY, INFINITY};
  if (config_exact(m, instance, DRIVE_PLUGIN, "stroke_rate", stroke_rate, 2, 0)) return -1;
  if (!(stroke_rate[0] > 0 && stroke_rate[1] > 0)) {
    mju_warning(DRIVE_PLUGIN ": config 'stroke_rate' (amplitude 1/s, offset rad/s) must be"
                " > 0");
    return -1;
  }
  drive->amplitude_step = stroke_rate[0] * (drive->control_steps * drive->dt);
  drive->offset_step = stroke_rate[1] * (drive->control_steps * drive->dt);
  return 0;
}

// The flight's limits and the fitness's tolerances; 0, or -1 with a warning.
static int read_limits(const mjModel* m, int instance, Drive* drive) {
  drive->altitude_limit = 0.5;
  drive->divergence_speed = 100;
  drive->level_band = 0.05;
  drive->altitude_tolerance = 0.05;
  drive->course_tolerance = 0;
  if (config_exact(m, instance, DRIVE_PLUGIN, "course_tolerance", &drive->course_tolerance, 1,
                   0)) {
    return -1;
  }
  if (!(drive->course_tolerance >= 0)) {
    mju_warning(DRIVE_PLUGIN ": config 'course_tolerance' must be >= 0 m (0: none)");
    return -1;
  }
  if (config_exact(m, instance, DRIVE_PLUGIN, "altitude_limit", &drive->altitude_limit, 1, 0) ||
      config_exact(m, instance, DRIVE_PLUGIN, "divergence_speed", &drive->divergence_speed, 1,
                   0) ||
      config_exact(m, instance, DRIVE_PLUGIN, "level_band", &drive->level_band, 1, 0) ||
      config_exact(m, instance, DRIVE_PLUGIN, "altitude_tolerance", &drive->altitude_tolerance,
                   1, 0)) {
    return -1;
  }
  if (!(drive->altitude_limit > 0 && drive->divergence_speed > 0 && drive->level_band > 0 &&
        drive->altitude_tolerance > 0)) {
    mju_warning(DRIVE_PLUGIN ": config 'altitude_limit', 'divergence_speed', 'level_band' and"
                " 'altitude_tolerance' must be > 0");
    return -1;
  }
  drive->duration = 10.0;
  drive->target_speed = 1.5;
  drive->speed_tolerance = 0.5;
  if (config_exact(m, instance, DRIVE_PLUGIN, "duration", &drive->duration, 1, 0) ||
      config_exact(m, instance, DRIVE_PLUGIN, "target_speed", &drive->target_speed, 1, 0) ||
      config_exact(m, instance, DRIVE_PLUGIN, "speed_tolerance", &drive->speed_tolerance, 1,
                   0)) {
    return -1;
  }
  if (!(drive->duration > 0 && drive->target_speed > 0 && drive->speed_tolerance > 0)) {
    mju_warning(DRIVE_PLUGIN ": config 'duration' (s), 'target_speed' and 'speed_tolerance'"
                " (m/s) must be > 0");
    return -1;
  }
  return 0;
}

// The number of points of config "targets" (numbers / 3), or 0 without it
// (silent: init checks the config).
int count_targets(const mjModel* m, int instance) {
  int n = config_peek(m, instance, "targets", NULL, 0);
  return n > 0 && n % 3 == 0 && n <= 3 * MAX_TARGETS ? n / 3 : 0;
}

// The course ("targets", "target_radius"), or one moving target: its path
// ("target_interval") or a mocap body ("target_body"); 0, or -1 with a warning.
static int read_course(const mjModel* m, int instance, Drive* drive) {
  const char* text = mj_getPluginConfig(m, instance, "targets");
  drive->ntarget = 0;
  drive->target_radius = 0.1;
  drive->target_interval = 0;
  drive->target_mocap = -1;
  if (config_exact(m, instance, DRIVE_PLUGIN, "target_radius", &drive->target_radius, 1, 0) ||
      config_exact(m, instance, DRIVE_PLUGIN, "target_interval", &drive->target_interval, 1,
                   0)) {
    return -1;
  }
  if (!(drive->target_radius > 0)) {
    mju_warning(DRIVE_PLUGIN ": config 'target_radius' must be > 0 m");
    return -1;
  }
  if (!(drive->target_interval >= 0)) {
    mju_warning(DRIVE_PLUGIN ": config 'target_interval' must be >= 0 s (0: a course of"
                " points passed in order)");
    return -1;
  }
  if (text && text[0]) {
    int n = config_peek(m, instance, "targets", NULL, 0);
    if (n < 0) return config_numbers(m, instance, DRIVE_PLUGIN, "targets", NULL, 0);  // warns
    if (n < 3 || n % 3 != 0 || n > 3 * MAX_TARGETS) {
      mju_warning(DRIVE_PLUGIN ": config 'targets' must hold 1 to %d points of 3 numbers"
                  " x y z (m), got %d numbers", MAX_TARGETS, n);
      return -1;
    }
    drive->ntarget = n / 3;
  }
  const char* body = mj_getPluginConfig(m, instance, "target_body");
  if (body && body[0]) {
    int id = mj_name2id(m, mjOBJ_BODY, body);
    if (id < 0 || m->body_mocapid[id] < 0) {
      mju_warning(DRIVE_PLUGIN ": config 'target_body': '%s' is not a mocap body (a body of"
                  " the world's with mocap=\"true\")", body);
      return -1;
    }
    if (drive->ntarget || drive->target_interval > 0) {
      mju_warning(DRIVE_PLUGIN ": config 'target_body' is the target: give it without"
                  " 'targets' and 'target_interval'");
      return -1;
    }
    drive->target_mocap = m->body_mocapid[id];
  }
  if (drive->target_interval > 0 && !drive->ntarget) {
    mju_warning(DRIVE_PLUGIN ": config 'target_interval' needs the moving target's path:"
                " config 'targets'");
    return -1;
  }
  int observes = 0;
  for (int i = 0; i < drive->ninput; i++) observes |= drive->input[i] >= IN_TARGET_FORWARD;
  if ((observes || drive->fitness == FIT_WAYPOINTS || drive->fitness == FIT_FOLLOW) &&
      !drive->ntarget && drive->target_mocap < 0) {
    mju_warning(DRIVE_PLUGIN ": the network's target inputs and fitness 'waypoints' and"
                " 'follow' need a target: config 'targets' (or 'target_body')");
    return -1;
  }
  if (drive->fitness == FIT_WAYPOINTS && moving_target(drive)) {
    mju_warning(DRIVE_PLUGIN ": fitness 'waypoints' needs a course of points to pass, not a"
                " moving target ('target_interval', 'target_body'): use fitness 'follow'");
    return -1;
  }
  if (drive->fitness == FIT_FOLLOW && !moving_target(drive)) {
    mju_warning(DRIVE_PLUGIN ": fitness 'follow' needs a moving target: config"
                " 'target_interval' with 'targets', or 'target_body'");
    return -1;
  }
  return 0;
}

void drive_free(Drive* drive) {
  if (!drive) return;
  free(drive->x);
  free(drive->c);
  free(drive);
}

Drive* drive_build(const mjModel* m, int instance) {
  Drive* drive = calloc(1, sizeof(Drive));
  if (!drive) return NULL;
  if (m->opt.integrator == mjINT_RK4) {
    mju_warning(DRIVE_PLUGIN ": needs a one-stage integrator (Euler, implicit or"
                " implicitfast): it sets each step's controls once, at the step's start");
    goto fail;
  }
  if (read_joints(m, instance, drive) || read_abdomen(m, instance, drive) ||
      read_body(m, instance, drive) ||
      read_flapping(m, instance, drive) || read_control_period(m, instance, drive) ||
      read_network(m, instance, drive) || read_stroke_rate(m, instance, drive) ||
      read_limits(m, instance, drive)) {
    goto fail;
  }
  static const char* kFitness[] = {"none", "literal", "corrected", "cruise", "waypoints",
                                   "follow"};
  drive->fitness = config_choice(m, instance, DRIVE_PLUGIN, "fitness", kFitness, 6, FIT_NONE);
  if (drive->fitness < 0) goto fail;
  if (read_course(m, instance, drive)) goto fail;
  return drive;

fail:
  drive_free(drive);
  return NULL;
}
