// The air's velocity in time and space (wind.h says what each part is).

#include "aero/wind.h"

#include <math.h>

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

// splitmix64 (Steele, Lea & Flood 2014): one 64-bit draw per call.
static uint64_t next_draw(uint64_t* state) {
  uint64_t z = (*state += 0x9E3779B97F4A7C15ull);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

// A uniform number in [0, 1) from the draw's top 53 bits.
static double uniform01(uint64_t* state) {
  return (double)(next_draw(state) >> 11) * (1.0 / 9007199254740992.0);
}

void wind_modes(double sigma, double length, uint64_t seed, int nmode, double* mode) {
  uint64_t state = seed;
  const double span = log(WIND_K_MAX / WIND_K_MIN);
  for (int n = 0; n < nmode; n++) {
    double* out = mode + 7 * n;
    double k = WIND_K_MIN * exp(span * (n + 0.5) / nmode) / length;
    double dk = k * span / nmode;
    double kl2 = (k * length) * (k * length);
    double energy = 8.0 / M_PI * sigma * sigma * length * kl2 * kl2 /
                    ((1.0 + kl2) * (1.0 + kl2) * (1.0 + kl2));
    double q = 2.0 * sqrt(energy * dk);
    // the direction d, uniform on the sphere
    double cz = 2.0 * uniform01(&state) - 1.0;
    double sz = sqrt(1.0 - cz * cz);
    double azimuth = 2.0 * M_PI * uniform01(&state);
    double d[3] = {sz * cos(azimuth), sz * sin(azimuth), cz};
    // e1, e2: an orthonormal pair across d; s at a uniform angle between them
    double a[3] = {0.0, 0.0, 1.0};
    if (fabs(cz) >= 0.9) {
      a[0] = 1.0;
      a[2] = 0.0;
    }
    double e1[3] = {a[1] * d[2] - a[2] * d[1], a[2] * d[0] - a[0] * d[2],
                    a[0] * d[1] - a[1] * d[0]};
    double norm = sqrt(e1[0] * e1[0] + e1[1] * e1[1] + e1[2] * e1[2]);
    for (int j = 0; j < 3; j++) e1[j] /= norm;
    double e2[3] = {d[1] * e1[2] - d[2] * e1[1], d[2] * e1[0] - d[0] * e1[2],
                    d[0] * e1[1] - d[1] * e1[0]};
    double psi = 2.0 * M_PI * uniform01(&state);
    double c = cos(psi), s = sin(psi);
    for (int j = 0; j < 3; j++) {
      out[j] = k * d[j];
      out[3 + j] = q * (c * e1[j] + s * e2[j]);
    }
    out[6] = 2.0 * M_PI * uniform01(&state);
  }
}

int wind_is_uniform(const Wind* wind) {
  return wind->gust == GUST_NONE && wind->nmode == 0 && wind->shear[0] == 0 &&
         wind->shear[1] == 0 && wind->shear[2] == 0;
}

void wind_velocity(const Wind* wind, double t, const double pos[3], double out[3]) {
  for (int j = 0; j < 3; j++) out[j] = wind->uniform[j];
  if (wind->gust != GUST_NONE) {
    double since = t - wind->gust_start;
    if (since >= 0 && since <= wind->gust_duration) {
      double shape = 1.0;
      if (wind->gust == GUST_ONE_MINUS_COS) {
        shape = 0.5 * (1.0 - cos(2.0 * M_PI * since / wind->gust_duration));
      }
      for (int j = 0; j < 3; j++) out[j] += shape * wind->gust_velocity[j];
    }
  }
  if (wind->nmode) {
    // the frozen field, carried by the uniform wind
    double x[3];
    for (int j = 0; j < 3; j++) x[j] = pos[j] - wind->uniform[j] * t;
    for (int n = 0; n < wind->nmode; n++) {
      const double* mode = wind->mode + 7 * n;
      double c = cos(mode[0] * x[0] + mode[1] * x[1] + mode[2] * x[2] + mode[6]);
      for (int j = 0; j < 3; j++) out[j] += c * mode[3 + j];
    }
  }
  if (wind->shear[0] != 0 || wind->shear[1] != 0 || wind->shear[2] != 0) {
    if (pos[2] > wind->shear_roughness) {
      double factor = log(pos[2] / wind->shear_roughness) /
                      log(wind->shear_height / wind->shear_roughness);
      for (int j = 0; j < 3; j++) out[j] += factor * wind->shear[j];
    }
  }
}
