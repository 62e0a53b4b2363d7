// The quasi-steady model on sheet panels (aero.h): the tabulated coefficients
// C_L and C_D, and the per-panel loop of the translational lift and drag, the
// rotational force and the added mass (both builds, loops.h; the steps it
// shares with the strips' loop in sheet_terms.h).

#include <math.h>
#include <string.h>

#include "aero/sheet_terms.h"

// The coefficient tables: C(a(t)), a = 2 atan(t), as TABLE_N cubic Hermite
// pieces from the formulas' values and slopes at the knots, each stored as
// its polynomial in x = t * TABLE_N - i in [0, 1]. C_L goes to zero at a = 0:
// C_L(a) - C_L(0) (1 - a / blend) on the pieces below the blend's knot
// (ZERO_LIFT_BLEND_KNOT, aero.h), whose end slopes carry the blend's.
void build_table(double* table, const double l[4], const double d[4]) {
  const double h = 1.0 / TABLE_N, deg = 180.0 / mjPI;
  const double lift0 = l[0] + l[1] * sin(-l[3] / deg);  // the formula's C_L(0)
  const double blend = 2 * atan(ZERO_LIFT_BLEND_KNOT * h);
  double value[2][TABLE_N + 1], slope[2][TABLE_N + 1];  // d/dx, per piece
  double blend_value[ZERO_LIFT_BLEND_KNOT + 1], blend_slope[ZERO_LIFT_BLEND_KNOT + 1];
  for (int i = 0; i <= TABLE_N; i++) {
    double t = i * h, a = 2 * atan(t), da_dx = 2 / (1 + t * t) * h;
    double phase_l = (l[2] * a * deg - l[3]) / deg, phase_d = (d[2] * a * deg - d[3]) / deg;
    value[0][i] = l[0] + l[1] * sin(phase_l);
    slope[0][i] = l[1] * l[2] * cos(phase_l) * da_dx;
    value[1][i] = d[0] - d[1] * cos(phase_d);
    slope[1][i] = d[1] * d[2] * sin(phase_d) * da_dx;
    if (i <= ZERO_LIFT_BLEND_KNOT) {
      blend_value[i] = lift0 * (1 - a / blend);
      blend_slope[i] = -lift0 / blend * da_dx;
    }
  }
  for (int i = 0; i < TABLE_N; i++) {
    for (int c = 0; c < 2; c++) {
      double f0 = value[c][i], f1 = value[c][i + 1], m0 = slope[c][i], m1 = slope[c][i + 1];
      if (c == 0 && lift0 != 0 && i < ZERO_LIFT_BLEND_KNOT) {
        f0 -= blend_value[i], f1 -= blend_value[i + 1];
        m0 -= blend_slope[i], m1 -= blend_slope[i + 1];
      }
      double* p = table + 8 * i + 4 * c;
      p[0] = f0;
      p[1] = m0;
      p[2] = 3 * (f1 - f0) - 2 * m0 - m1;
      p[3] = 2 * (f0 - f1) + m0 + m1;
    }
  }
}

// The panels' motion, v = v_g + w_g x c: v, v_n = v . n, s = |v| and |v_t|.
LOOP_BODY void sheet_motion(double* const* S, int start, int n, const double vg[3],
                            const double wg[3]) {
  const double* restrict cx = S[S_CX] + start;
  const double* restrict cy = S[S_CY] + start;
  const double* restrict cz = S[S_CZ] + start;
  const double* restrict nx = S[S_NX] + start;
  const double* restrict ny = S[S_NY] + start;
  const double* restrict nz = S[S_NZ] + start;
  double* restrict vx = S[S_VX];
  double* restrict vy = S[S_VY];
  double* restrict vz = S[S_VZ];
  double* restrict vn = S[S_VN];
  double* restrict speed = S[S_SPEED];
  double* restrict across = S[S_ACROSS];
  const double vg0 = vg[0], vg1 = vg[1], vg2 = vg[2], wg0 = wg[0], wg1 = wg[1], wg2 = wg[2];
  IVDEP
  for (int i = 0; i < n; i++) {
    double x = vg0 + wg1 * cz[i] - wg2 * cy[i];
    double y = vg1 + wg2 * cx[i] - wg0 * cz[i];
    double z = vg2 + wg0 * cy[i] - wg1 * cx[i];
    double normal = x * nx[i] + y * ny[i] + z * nz[i];
    double tx = x - normal * nx[i], ty = y - normal * ny[i], tz = z - normal * nz[i];
    vx[i] = x;
    vy[i] = y;
    vz[i] = z;
    vn[i] = normal;
    speed[i] = sqrt(x * x + y * y + z * z);
    across[i] = sqrt(tx * tx + ty * ty + tz * tz);
  }
}

// Rotational: w . e |v|, e = n x v / |n x v| (|n x v| = |v_t|); 0 when off.
LOOP_BODY void sheet_rotational(const Aero* aero, const Group* group, const double wg[3]) {
  const int start = group->start, n = group->end - group->start;
  double* const* S = aero->sheet;
  double* restrict rot_n = S[S_ROT_N];
  if (!aero->rotational) {
    memset(rot_n, 0, sizeof(double) * n);
    return;
  }
  const double* restrict nx = S[S_NX] + start;
  const double* restrict ny = S[S_NY] + start;
  const double* restrict nz = S[S_NZ] + start;
  const double* restrict area = S[S_AREA] + start;
  const double* restrict vx = S[S_VX];
  const double* restrict vy = S[S_VY];
  const double* restrict vz = S[S_VZ];
  const double* restrict per_across = S[S_PER_ACROSS];
  const double wg0 = wg[0], wg1 = wg[1], wg2 = wg[2];
  const double rot = -aero->crot * aero->rho * group->chord;
  IVDEP
  for (int i = 0; i < n; i++) {
    double ex = ny[i] * vz[i] - nz[i] * vy[i];
    double ey = nz[i] * vx[i] - nx[i] * vz[i];
    double ez = nx[i] * vy[i] - ny[i] * vx[i];
    rot_n[i] = rot * area[i] * per_across[i] * (wg0 * ex + wg1 * ey + wg2 * ez);
  }
}

// Added mass: dv_n/dt = dv_g/dt . n + dw_g/dt . (c x n); 0 without rate.
LOOP_BODY void sheet_added_mass(const Aero* aero, const Group* group, const double* rate) {
  const int start = group->start, n = group->end - group->start;
  double* const* S = aero->sheet;
  double* restrict am_n = S[S_AM_N];
  if (!rate) {
    memset(am_n, 0, sizeof(double) * n);
    return;
  }
  const double* restrict nx = S[S_NX] + start;
  const double* restrict ny = S[S_NY] + start;
  const double* restrict nz = S[S_NZ] + start;
  const double* restrict mx = S[S_MX] + start;
  const double* restrict my = S[S_MY] + start;
  const double* restrict mz = S[S_MZ] + start;
  const double* restrict area = S[S_AREA] + start;
  const double am = -0.25 * mjPI * aero->rho * group->chord;
  const double r0 = rate[0], r1 = rate[1], r2 = rate[2], r3 = rate[3], r4 = rate[4],
               r5 = rate[5];
  IVDEP
  for (int i = 0; i < n; i++) {
    double a_n = r0 * nx[i] + r1 * ny[i] + r2 * nz[i] + r3 * mx[i] + r4 * my[i] + r5 * mz[i];
    am_n[i] = am * area[i] * a_n;
  }
}

// The quasi-steady terms on the sheet panels of group, moving with the geom
// frame's v_g and w_g (relative to the air; geom frame), the normal speeds
// changing at rate = (dv_g/dt, dw_g/dt) (added mass; NULL: none). Each term
// of panel i is a multiple of its normal n or of its velocity v, written to
// aero->sheet[S_*][i - group->start]:
//   lift = LIFT_N n + LIFT_V v,  drag = DRAG_V v,
//   rotational = ROT_N n,        added mass = AM_N n;
// then their sum on each panel, and its moment about the geom origin, to
// S_F* and S_T*.
// With s = |v|, v_n = v . n, v_t = v - v_n n and t = tan(a/2) = |v_n| / (s + |v_t|):
// lift = -sign(v_n) 1/2 rho dA C_L s (s^2 n - v_n v) / |v_t| (a unit vector
// across v, in the plane of v and n, times 1/2 rho dA s^2 C_L), none exactly
// edge-on (v_n = 0: no side) or face-on (v_t = 0: no direction);
// drag = -1/2 rho dA C_D s v; rotational = -C_rot rho c dA s (w . (n x v)) / |v_t| n;
// added mass = -(pi/4) rho c dA (rate . (n, c x n)) n.
LOOP_BODY void sheet_group_body(const Aero* aero, const Group* group, const double vg[3],
                                const double wg[3], const double* rate) {
  const int start = group->start, n = group->end - group->start;
  sheet_motion(aero->sheet, start, n, vg, wg);
  sheet_coefficients(aero, n);
  sheet_translational(aero, start, n);
  sheet_rotational(aero, group, wg);
  sheet_added_mass(aero, group, rate);
  sheet_panel_forces(aero->sheet, start, n);
}

// force += sum of S_F*[0..n), torque += sum of S_T*[0..n), in panel order
// (a sum is not reordered, so that its bits stay those of a plain loop).
LOOP_BODY void sum_forces_body(const Aero* aero, int n, double force[3],
                               double torque[3]) {
  double* const* S = aero->sheet;
  const double* restrict fx = S[S_FX];
  const double* restrict fy = S[S_FY];
  const double* restrict fz = S[S_FZ];
  const double* restrict tx = S[S_TX];
  const double* restrict ty = S[S_TY];
  const double* restrict tz = S[S_TZ];
  double f0 = force[0], f1 = force[1], f2 = force[2];
  double t0 = torque[0], t1 = torque[1], t2 = torque[2];
  for (int i = 0; i < n; i++) {
    f0 += fx[i];
    f1 += fy[i];
    f2 += fz[i];
    t0 += tx[i];
    t1 += ty[i];
    t2 += tz[i];
  }
  force[0] = f0, force[1] = f1, force[2] = f2;
  torque[0] = t0, torque[1] = t1, torque[2] = t2;
}

void sheet_group_portable(const Aero* aero, const Group* group, const double vg[3],
                          const double wg[3], const double* rate) {
  sheet_group_body(aero, group, vg, wg, rate);
}
void sum_forces_portable(const Aero* aero, int n, double force[3], double torque[3]) {
  sum_forces_body(aero, n, force, torque);
}

#if HAVE_AVX2_LOOPS
AVX2 void sheet_group_avx2(const Aero* aero, const Group* group, const double vg[3],
                           const double wg[3], const double* rate) {
  sheet_group_body(aero, group, vg, wg, rate);
}
AVX2 void sum_forces_avx2(const Aero* aero, int n, double force[3], double torque[3]) {
  sum_forces_body(aero, n, force, torque);
}
#endif
