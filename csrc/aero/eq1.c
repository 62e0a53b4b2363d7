// Eq. 1 of Ooe et al. (aero.h): the pressure force along each panel's normal,
// dF = -1/2 rho cd dA |v_n| v_n n; its per-panel loop (both builds, loops.h)
// and its parts on one panel (the panel rows, rows.c).

#include <math.h>

#include "aero/loops.h"

// Eq. 1 for one panel of area dA moving at v_n along its normal: the signed
// force along the normal, N (k = rho cd / 2). A one-sided panel pushes only
// when it advances into the air.
static inline double eq1(double k, double area, int two_sided, double v_n) {
  if (!two_sided && v_n <= 0) return 0;
  return -k * area * fabs(v_n) * v_n;
}

// Eq. 1 on every panel of group, moving with the geom frame's v_g and w_g
// (relative to the air; geom frame): v_n = v_g . n + w_g . (c x n), its
// strength s (eq1) into S_FX, then force += s n and torque += s (c x n) over
// the panels in order, as sum_forces_body does. The products are formed inside the
// sum rather than stored first: storing six per panel made the air 5-15 %
// dearer. k = rho cd / 2.
LOOP_BODY void eq1_group_body(const Aero* aero, const Group* group, double k,
                              const double vg[3], const double wg[3], double force[3],
                              double torque[3]) {
  const int start = group->start, n = group->end - group->start;
  double* const* S = aero->sheet;
  const double* restrict nx = S[S_NX] + start;
  const double* restrict ny = S[S_NY] + start;
  const double* restrict nz = S[S_NZ] + start;
  const double* restrict mx = S[S_MX] + start;
  const double* restrict my = S[S_MY] + start;
  const double* restrict mz = S[S_MZ] + start;
  const double* restrict area = S[S_AREA] + start;
  double* restrict strength = S[S_FX];
  const double vg0 = vg[0], vg1 = vg[1], vg2 = vg[2], wg0 = wg[0], wg1 = wg[1], wg2 = wg[2];
  const int one_sided = !group->two_sided;
  IVDEP
  for (int i = 0; i < n; i++) {
    double v_n = vg0 * nx[i] + vg1 * ny[i] + vg2 * nz[i] + wg0 * mx[i] + wg1 * my[i] +
                 wg2 * mz[i];
    double s = -k * area[i] * fabs(v_n) * v_n;  // eq1(), without its branch
    strength[i] = one_sided && v_n <= 0 ? 0.0 : s;
  }
  double f0 = force[0], f1 = force[1], f2 = force[2];
  double t0 = torque[0], t1 = torque[1], t2 = torque[2];
  for (int i = 0; i < n; i++) {
    const double s = strength[i];
    f0 += s * nx[i];
    f1 += s * ny[i];
    f2 += s * nz[i];
    t0 += s * mx[i];
    t1 += s * my[i];
    t2 += s * mz[i];
  }
  force[0] = f0, force[1] = f1, force[2] = f2;
  torque[0] = t0, torque[1] = t1, torque[2] = t2;
}

void eq1_group_portable(const Aero* aero, const Group* group, double k, const double vg[3],
                        const double wg[3], double force[3], double torque[3]) {
  eq1_group_body(aero, group, k, vg, wg, force, torque);
}

#if HAVE_AVX2_LOOPS
AVX2 void eq1_group_avx2(const Aero* aero, const Group* group, double k, const double vg[3],
                         const double wg[3], double force[3], double torque[3]) {
  eq1_group_body(aero, group, k, vg, wg, force, torque);
}
#endif

// Eq. 1's force on one panel moving at v (its geom frame), N, geom frame, as
// its parts across and along v (out[0..2], out[3..5]).
void eq1_parts(const Aero* aero, const Panel* panel, const double v[3], double out[6]) {
  double f[3], s = eq1(0.5 * aero->rho * aero->cd, panel->area, panel->two_sided,
                       dot3(v, panel->normal));
  for (int j = 0; j < 3; j++) f[j] = s * panel->normal[j];
  double speed2 = dot3(v, v), along = speed2 > 0 ? dot3(f, v) / speed2 : 0;
  for (int j = 0; j < 3; j++) {
    out[3 + j] = along * v[j];
    out[j] = f[j] - out[3 + j];
  }
}
