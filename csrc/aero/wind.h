// The air's velocity in time and space for papilio.aero: a uniform wind, a
// discrete gust, continuous turbulence and a wind shear with height, summed.
//
//   uniform     W, m/s (world)
//   gust        in time, the same everywhere: for t0 <= t <= t0 + T,
//                 1-cos:        V (1 - cos(2 pi (t - t0) / T)) / 2
//                 sharp-edged:  V
//               else 0 (the 1 - cos gust of the aircraft gust standards,
//               e.g. EASA CS-25.341, and their older sharp-edged gust, both
//               met at a fixed point instead of along a flight path)
//   turbulence  a frozen field carried by the uniform wind (Taylor), as a sum
//               of random Fourier modes (Kraichnan 1970) with Dryden's
//               isotropic energy spectrum
//                 E(k) = (8 / pi) sigma^2 L (kL)^4 / (1 + (kL)^2)^3,
//               whose longitudinal correlation is exp(-r / L):
//                 u(x, t) = sum_n q_n s_n cos(k_n d_n . (x - W t) + phi_n),
//               d_n uniform on the sphere, s_n a unit vector across d_n (so the
//               field is divergence free), phi_n uniform, k_n log-spaced over
//               [WIND_K_MIN, WIND_K_MAX] / L, q_n = 2 sqrt(E(k_n) dk_n);
//               the draws come from splitmix64 seeded by the config's seed
//               (papilio.wind repeats them in Python bit for bit)
//   shear       the log law of the surface layer,
//                 U(z) = U_ref ln(z / z0) / ln(z_ref / z0) for z > z0, else 0.
#ifndef PAPILIO_AERO_WIND_H_
#define PAPILIO_AERO_WIND_H_

#include <stdint.h>

#define WIND_K_MIN 1e-2  // lowest wavenumber of the modes, times L
#define WIND_K_MAX 1e3   // highest, times L
#define WIND_MAX_MODES 4096

enum { GUST_NONE = 0, GUST_ONE_MINUS_COS = 1, GUST_SHARP_EDGED = 2 };

typedef struct {
  double uniform[3];       // m/s
  int gust;                // GUST_*
  double gust_start;       // s
  double gust_duration;    // s
  double gust_velocity[3]; // peak, m/s
  int nmode;               // 0: no turbulence
  double* mode;            // per mode: k d (3, rad/m), q s (3, m/s), phi (rad)
  double shear[3];         // U_ref, m/s; all 0: no shear
  double shear_height;     // z_ref, m
  double shear_roughness;  // z0, m
} Wind;

// The modes of turbulence of standard deviation sigma (m/s, per component) and
// length scale L (m), drawn from seed; mode must hold 7 * nmode numbers.
void wind_modes(double sigma, double length, uint64_t seed, int nmode, double* mode);

// The air's velocity at time t (s) and world position pos (m), m/s.
void wind_velocity(const Wind* wind, double t, const double pos[3], double out[3]);

// 1 if the air moves the same at every time and place (no gust, turbulence or
// shear): its velocity is then wind->uniform.
int wind_is_uniform(const Wind* wind);

#endif  // PAPILIO_AERO_WIND_H_
