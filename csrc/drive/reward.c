// A control period's reward, as papilio.tasks.task's rewards (their Python twin): what
// a host that steps the drive one control period at a time (papilio.env) reads back
// with the observation, in the state's STATE_PROGRESS and STATE_REWARD.
//
// Each fitness's reward, T the flight time (config "duration"):
//   cruise: level x speed_factor, level = the period's level time / T (the score's
//     gain), speed_factor = 1 / (1 + ((u - u_target) / u_tol)^2) at the forward speed u
//     that the period ends with (config "target_speed", "speed_tolerance");
//   waypoints: progress + finishing_bonus, progress the gain of k + (1 - d / l) (k
//     points passed, d the distance to the next, l its leg, within [0, 1]; K once the
//     last is passed), finishing_bonus (T - t_K) / T once the last was passed at t_K;
//   follow: closeness, the score's gain (dt / (1 + (d / r)^2) a step) over T;
//   the others: progress, the score's gain.

#include <math.h>

#include "drive/drive.h"

// The length of leg k of the course: from the start (the origin) or point k - 1 to
// point k, m (papilio.flight.course.legs).
static double leg_length(const Drive* drive, const mjtNum* state, int k) {
  const mjtNum* points = state + STATE_WEIGHTS + drive->nweight + drive->ntarget;
  double leg = 0.0;
  for (int j = 0; j < 3; j++) {
    double step = points[3 * k + j] - (k ? points[3 * (k - 1) + j] : 0.0);
    leg += step * step;
  }
  return sqrt(leg);
}

double reward_progress(const Drive* drive, const mjtNum* state) {
  if (drive->fitness != FIT_WAYPOINTS || !drive->ntarget || moving_target(drive)) {
    return state[STATE_SCORE];
  }
  int k = (int)state[STATE_NEXT_TARGET];
  if (k >= drive->ntarget) return drive->ntarget;
  // papilio.tasks.fitness.course_progress: d / l within [0, 1]
  double closer = 1.0 - state[STATE_OBSERVED + IN_TARGET_DISTANCE] / leg_length(drive, state, k);
  return k + fmin(fmax(closer, 0.0), 1.0);
}

void period_end(const mjData* d, const Drive* drive, mjtNum* state, double step) {
  observe_state(d, drive, state, step * drive->dt);
  state[STATE_LAST_OBSERVED] = step;
  double before = state[STATE_PROGRESS], after = reward_progress(drive, state);
  double gain = after - before, first = gain, second = 0.0, reward = gain;
  state[STATE_PROGRESS] = after;
  if (drive->fitness == FIT_CRUISE) {
    double q = (state[STATE_OBSERVED + IN_FORWARD] - drive->target_speed) /
               drive->speed_tolerance;
    first = gain / drive->duration;
    second = 1.0 / (1.0 + q * q);
    reward = first * second;
  } else if (drive->fitness == FIT_WAYPOINTS && drive->ntarget && !moving_target(drive)) {
    if (state[STATE_NEXT_TARGET] >= drive->ntarget) {  // papilio.tasks.fitness.finishing_bonus
      double last = state[STATE_WEIGHTS + drive->nweight + drive->ntarget - 1];
      second = (drive->duration - last) / drive->duration;
    }
    reward = first + second;
  } else if (drive->fitness == FIT_FOLLOW) {
    first = reward = gain / drive->duration;
  }
  state[STATE_REWARD] = reward;
  state[STATE_REWARD + 1] = first;
  state[STATE_REWARD + 2] = second;
}
