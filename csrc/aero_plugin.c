// papilio.aero: quasi-steady panel aerodynamics as a MuJoCo passive-force plugin.
//
// Every panel (a small flat surface element) of every body that references an
// instance of this plugin gets a force at its centroid, by one of two models
// (config "model"):
//
//   eq1 (the default): eq. 1 of Ooe et al., a pressure force along the normal,
//
//     dF = -1/2 * rho * cd * dA * |v_n| * v_n * n
//
//   where n is the panel's unit normal, v = v_centroid - wind its velocity
//   relative to the air, v_n = v . n and dA its area;
//
//   quasisteady: blade-element quasi-steady forces on sheet panels: the
//   translational lift and drag,
//
//     dF = 1/2 * rho * dA * |v|^2 * (C_L(a) e_L - C_D(a) v/|v|)
//
//   with the angle of attack a = asin(|v_n| / |v|) in [0, 90] deg, the lift
//   direction e_L perpendicular to v in the plane of v and n, on the side the
//   plate deflects the air from (-sign(v_n) n, less its part along v), and the
//   coefficients of Dickinson, Lehmann & Sane 1999 (Science 284:1954) unless
//   configured:
//
//     C_L(a) = l0 + l1 sin(l2 a - l3),   C_D(a) = d0 - d1 cos(d2 a - d3)
//     (a, l3, d3 in degrees; defaults l = 0.225 1.58 2.13 7.20,
//      d = 1.92 1.55 2.04 9.82), tabulated at init as TABLE_N cubic pieces in
//     t = tan(a/2) (within 2e-12 of the formulas); and, each switched on by
//     its own key, the rotational force (Sane & Dickinson 2002) and added mass
//     (Sane & Dickinson 2001), both along the normal, per unit area of a
//     strip of chord c (config "chord", else the sheet's area over the
//     longest side of its bounding box, see geom_span):
//
//     dF_rot = -C_rot * rho * c * dA * |v| * (w . e) n,   e = n x v / |n x v|
//     dF_am  = -(pi/4) * rho * c * dA * dv_n/dt n
//
//   with w the panel's angular velocity, so w . e is the rate at which the
//   rotation raises the angle of attack times sign(v_n) (e: the in-plane axis
//   across the flow), and dv_n/dt the rate of change of the normal speed, a
//   backward difference over the last time step (kept in plugin_state).
//   Lagging a step, the added mass is stable only where it is below the mass
//   it acts on, and only under the one-stage integrators (not RK4).
//   Faces of closed surfaces (bodies) keep eq. 1.
//
// Panels come from the body's geoms when an mjData is made:
//   - mesh geom, closed (every edge shared by exactly two faces): each triangle
//     is a one-sided panel with its outward normal. It pushes on the air only
//     when it advances into it (v_n > 0), so a closed body feels its windward
//     side only and a cube moving face-first feels one face, not two.
//   - mesh geom, open (some edge used by one face): each triangle is a
//     two-sided panel, a thin sheet such as a wing; it feels v_n of either sign.
//   - box geom: if its smallest half-size is at most THIN_RATIO times the
//     middle one it is one two-sided plate (area = its largest face); otherwise
//     its six faces are one-sided panels, as a closed mesh.
//   - any other geom type carries no panels.
// A thin plate meshed as a closed slab and the same plate as an open sheet get
// the same force (up to the rim): both rules are the same physics.
//
// Config attributes (per instance, all optional):
//   model "eq1" or "quasisteady"              default eq1
//   rho   air density, kg/m^3                 default 1.28 (Ooe et al.)
//   cd    eq. 1's drag coefficient            default 2.2  (Ooe et al.)
//   wind  air velocity "wx wy wz", m/s, world default "0 0 0"
//   lift  "l0 l1 l2 l3" of C_L (quasisteady)  default Dickinson et al. 1999
//   drag  "d0 d1 d2 d3" of C_D (quasisteady)  default Dickinson et al. 1999
//   rotational "on" or "off" (quasisteady)    default off
//   crot  C_rot (quasisteady, rotational)     default pi/2 = pi (0.75 - 1/4):
//         Sane & Dickinson 2002's theory for rotation about the quarter chord
//   added_mass "on" or "off" (quasisteady)    default off
//   chord mean chord of every sheet, m        default each sheet's own
//   gust  "none", "1-cos" or "sharp-edged"     default none
//   gust_time "start duration", s               (with a gust)
//   gust_velocity "vx vy vz", peak, m/s, world (with a gust)
//   turbulence "sigma L": m/s per component, m  default none (sigma 0)
//   turbulence_seed  integer >= 0 of its modes  default 0
//   turbulence_modes how many, 1..4096          default 64
//   shear "ux uy uz z_ref z0": the log law's velocity at height z_ref above
//         the ground z = 0 (m/s, world; m) and its roughness length z0 (m)
//                                               default none
//   loops "auto" or "portable": which build of the panel loops runs; auto takes
//         the AVX2 one where the CPU has it (the same bits)  default auto
// The wind, gust, turbulence and shear add up (wind.h). Each body's panels
// feel the air's velocity at the body's frame origin at the step's time.
//
// Besides the plugin, the library exports papilio_aero_npanel and
// papilio_aero_panels so that Python can read every panel's force for a state.

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <mujoco/mujoco.h>

#include "wind.h"

#if defined(_WIN32)
#define PAPILIO_EXPORT __declspec(dllexport)
#else
#define PAPILIO_EXPORT __attribute__((visibility("default")))
#endif

// The per-panel arrays of a loop never overlap: let the compiler vectorise it.
#if defined(__GNUC__) && !defined(__clang__)
#define IVDEP _Pragma("GCC ivdep")
#elif defined(__clang__)
#define IVDEP _Pragma("clang loop vectorize(assume_safety)")
#else
#define IVDEP
#endif

// The panel loops come in two builds: the portable one (on x86-64, SSE2: two panels
// at a time) and, on x86-64 Linux with GCC or Clang, one for AVX2 (four at a time), which
// an instance runs where the CPU has it (config "loops"). Without FMA and without
// contraction (-ffp-contract=off) both do the same operations in the same order: the
// same bits. Each loop's body is written once and inlined into both builds.
#if defined(__x86_64__) && defined(__linux__) && defined(__GNUC__)
#define HAVE_AVX2_LOOPS 1
#else
#define HAVE_AVX2_LOOPS 0
#endif
#if defined(__GNUC__)
#define LOOP_BODY static inline __attribute__((always_inline))
#else
#define LOOP_BODY static inline
#endif

#define THIN_RATIO 0.1
#define DEFAULT_RHO 1.28
#define DEFAULT_CD 2.2
#define DEFAULT_CROT (0.5 * mjPI)
#define TABLE_N 1024    // cubic pieces of C_L and C_D over t = tan(a/2) in [0, 1]
#define NSLOT_STATE 12  // plugin_state per geom (added mass): v, w, dv/dt, dw/dt
#define NMOMENTUM_STATE 15  // plugin_state of momentum_hold: this step's and the last's

enum { MODEL_EQ1 = 0, MODEL_QUASISTEADY = 1 };
static const double kDefaultLift[4] = {0.225, 1.58, 2.13, 7.20};
static const double kDefaultDrag[4] = {1.92, 1.55, 2.04, 9.82};

// Columns of one row of papilio_aero_panels' output.
enum {
  COL_BODY = 0,      // body id
  COL_GEOM,          // geom id
  COL_TWO_SIDED,     // 1: two-sided sheet, 0: one-sided face of a closed surface
  COL_AREA,          // m^2
  COL_CENTROID,      // world position, m (3)
  COL_NORMAL = 7,    // world unit normal (3)
  COL_VELOCITY = 10, // centroid velocity relative to the air, world, m/s (3)
  COL_FORCE = 13,    // aerodynamic force, world, N (3)
  COL_LIFT = 16,     // translational force across the velocity, world, N (3)
  COL_DRAG = 19,     // translational force along the velocity, world, N (3)
  COL_ROTATIONAL = 22,  // rotational force, world, N (3)
  COL_ADDED_MASS = 25,  // added-mass force, world, N (3)
  NCOL = 28             // force = lift + drag + rotational + added mass
};

// One panel, in the frame of its geom. The panels of a geom are contiguous.
typedef struct {
  int geom;
  int two_sided;
  double area;
  double centroid[3];
  double normal[3];
  double moment[3];  // centroid x normal: with it v_n = v_g . n + w_g . moment
} Panel;

// The panels of one geom, for the per-step loop.
typedef struct {
  int body;       // index into Aero.body
  int geom;
  int two_sided;
  int start, end; // panel range
  int slot;       // the geom's place among the instance's geoms (plugin_state)
  double chord;   // mean chord of a sheet, m (rotational force, added mass)
} Group;

// Per-panel numbers, one array each, so that the per-step loops over a geom's
// panels vectorise. Geometry (geom frame, from the panels): centroid c, normal
// n, moment c x n, area; scratch for one group: velocity v relative to the
// air, v_n = v . n, s = |v|, |v_t| (v_t = v - v_n n), the coefficients,
// s / |v_t|, the terms (see sheet_group), and each panel's force and its
// moment about the geom origin (eq. 1's signed strength s_eq1 in S_FX).
enum {
  S_CX, S_CY, S_CZ, S_NX, S_NY, S_NZ, S_MX, S_MY, S_MZ, S_AREA,  // geometry
  S_VX, S_VY, S_VZ, S_VN, S_SPEED, S_ACROSS, S_CL, S_CDRAG, S_PER_ACROSS,
  S_LIFT_N, S_LIFT_V, S_DRAG_V, S_ROT_N, S_AM_N,
  S_FX, S_FY, S_FZ, S_TX, S_TY, S_TZ,
  NSHEET
};

typedef struct PanelLoops PanelLoops;
static const PanelLoops* read_loops(const mjModel* m, int instance);

// Per-mjData instance data: the config and the panel table, built by init().
typedef struct {
  int model;        // MODEL_*
  double rho;
  double cd;
  Wind wind;        // the air's velocity in time and space
  int uniform_wind; // wind_is_uniform(&wind): every geom feels wind.uniform
  double lift[4];   // C_L(a) = lift[0] + lift[1] sin(lift[2] a - lift[3]), degrees
  double drag[4];   // C_D(a) = drag[0] - drag[1] cos(drag[2] a - drag[3]), degrees
  int rotational;   // quasisteady: the rotational force is on
  double crot;      // its coefficient C_rot
  int added_mass;   // quasisteady: added mass is on
  double chord;     // mean chord of every sheet, m; <= 0: each sheet's own
  double* table;    // TABLE_N pieces: C_L's cubic in x, then C_D's (8 numbers each)
  int nbody;
  int* body;        // bodies of this instance (nbody)
  int* panel_start; // first panel of each body (nbody + 1)
  int npanel;
  Panel* panel;
  int ngroup;
  Group* group;
  double* wrench;   // per body: force (3), torque about its origin (3); scratch
  double* sheet[NSHEET];  // per panel: geometry, then scratch (S_*)
  const PanelLoops* loops;  // the build of the panel loops that it runs
  double back;      // s: the pose is taken this long before the step's (config "pose":
                    // 0 for "step", half the time step for "midpoint")
  int momentum;     // config "momentum": hold the tree's linear momentum (momentum_hold)
  int root;         // the root body of the instance's tree (its free body)
  int momentum_state;  // where momentum_hold's state starts in the instance's plugin_state
} Aero;

static const char* kAttributes[] = {
    "model", "rho",  "cd",         "wind",           "lift",           "drag",
    "rotational", "crot", "added_mass", "chord", "gust", "gust_time", "gust_velocity",
    "turbulence", "turbulence_seed", "turbulence_modes", "shear", "loops", "pose", "momentum"};

// ---------------------------------------------------------------- config

static int read_numbers(const mjModel* m, int instance, const char* key,
                        double* out, int n) {
  const char* text = mj_getPluginConfig(m, instance, key);
  if (!text || !text[0]) {
    return 0;  // absent: caller keeps its default
  }
  char* end = NULL;
  const char* p = text;
  for (int i = 0; i < n; i++) {
    out[i] = strtod(p, &end);
    if (end == p) {
      mju_warning("papilio.aero: config '%s' must hold %d number(s), got '%s'",
                  key, n, text);
      return -1;
    }
    p = end;
  }
  while (*p == ' ' || *p == '\t' || *p == '\n') p++;
  if (*p) {
    mju_warning("papilio.aero: config '%s' must hold %d number(s), got '%s'",
                key, n, text);
    return -1;
  }
  for (int i = 0; i < n; i++) {
    if (!isfinite(out[i])) {
      mju_warning("papilio.aero: config '%s' must hold finite numbers, got '%s'", key,
                  text);
      return -1;
    }
  }
  return 0;
}

// The "model" attribute: MODEL_EQ1 when absent, -1 (with a warning) if unknown.
static int read_model(const mjModel* m, int instance) {
  const char* text = mj_getPluginConfig(m, instance, "model");
  if (!text || !text[0] || strcmp(text, "eq1") == 0) return MODEL_EQ1;
  if (strcmp(text, "quasisteady") == 0) return MODEL_QUASISTEADY;
  mju_warning("papilio.aero: config 'model' must be eq1 or quasisteady, got '%s'", text);
  return -1;
}

// An "on"/"off" attribute: 0 when absent, -1 (with a warning) if neither.
static int read_switch(const mjModel* m, int instance, const char* key) {
  const char* text = mj_getPluginConfig(m, instance, key);
  if (!text || !text[0] || strcmp(text, "off") == 0) return 0;
  if (strcmp(text, "on") == 0) return 1;
  mju_warning("papilio.aero: config '%s' must be on or off, got '%s'", key, text);
  return -1;
}

// The "pose" attribute: "step" (or absent) evaluates the air on the step's pose,
// 0 s back; "midpoint" on the pose half a time step earlier, which semi-implicit
// Euler's velocity belongs to. -1 (with a warning) for anything else.
static double read_pose(const mjModel* m, int instance) {
  const char* text = mj_getPluginConfig(m, instance, "pose");
  if (!text || !text[0] || strcmp(text, "step") == 0) return 0;
  if (strcmp(text, "midpoint") == 0) return 0.5 * m->opt.timestep;
  mju_warning("papilio.aero: config 'pose' must be step or midpoint, got '%s'", text);
  return -1;
}

// A whole number in [low, high] from one number of config key (absent: keeps
// *out); 0, or -1 with a warning.
static int read_whole(const mjModel* m, int instance, const char* key, double low,
                      double high, double* out) {
  if (read_numbers(m, instance, key, out, 1)) return -1;
  if (*out != floor(*out) || *out < low || *out > high) {
    mju_warning("papilio.aero: config '%s' must be a whole number from %.0f to %.0f, got %g",
                key, low, high, *out);
    return -1;
  }
  return 0;
}

// The gust, turbulence and shear attributes into wind (its uniform part is
// "wind"); 0, or -1 with a warning naming the key.
static int read_wind(const mjModel* m, int instance, Wind* wind) {
  const char* gust = mj_getPluginConfig(m, instance, "gust");
  wind->gust = GUST_NONE;
  if (gust && gust[0] && strcmp(gust, "none") != 0) {
    if (strcmp(gust, "1-cos") == 0) {
      wind->gust = GUST_ONE_MINUS_COS;
    } else if (strcmp(gust, "sharp-edged") == 0) {
      wind->gust = GUST_SHARP_EDGED;
    } else {
      mju_warning("papilio.aero: config 'gust' must be none, 1-cos or sharp-edged, got '%s'",
                  gust);
      return -1;
    }
    double time[2] = {0, -1};
    if (read_numbers(m, instance, "gust_time", time, 2) ||
        read_numbers(m, instance, "gust_velocity", wind->gust_velocity, 3)) {
      return -1;
    }
    if (time[1] <= 0) {
      mju_warning("papilio.aero: a gust needs config 'gust_time' \"start duration\" (s) with a"
                  " duration > 0 s, got duration %g", time[1]);
      return -1;
    }
    wind->gust_start = time[0];
    wind->gust_duration = time[1];
  }
  double turbulence[2] = {0, 1}, seed = 0, nmode = 64;
  if (read_numbers(m, instance, "turbulence", turbulence, 2) ||
      read_whole(m, instance, "turbulence_seed", 0, 9007199254740991.0, &seed) ||
      read_whole(m, instance, "turbulence_modes", 1, WIND_MAX_MODES, &nmode)) {
    return -1;
  }
  if (turbulence[0] < 0 || turbulence[1] <= 0) {
    mju_warning("papilio.aero: config 'turbulence' must be \"sigma L\" with sigma >= 0 m/s"
                " and L > 0 m, got '%g %g'", turbulence[0], turbulence[1]);
    return -1;
  }
  if (turbulence[0] > 0) {
    wind->nmode = (int)nmode;
    wind->mode = (double*)malloc(sizeof(double) * 7 * wind->nmode);
    if (!wind->mode) return -1;
    wind_modes(turbulence[0], turbulence[1], (uint64_t)seed, wind->nmode, wind->mode);
  }
  double shear[5] = {0, 0, 0, 1, 0.03};
  if (read_numbers(m, instance, "shear", shear, 5)) return -1;
  if (shear[3] <= 0 || shear[4] <= 0 || shear[4] >= shear[3]) {
    mju_warning("papilio.aero: config 'shear' must be \"ux uy uz z_ref z0\" with"
                " 0 < z0 < z_ref (m), got z_ref %g, z0 %g", shear[3], shear[4]);
    return -1;
  }
  for (int j = 0; j < 3; j++) wind->shear[j] = shear[j];
  wind->shear_height = shear[3];
  wind->shear_roughness = shear[4];
  return 0;
}

// The coefficient tables: C(a(t)), a = 2 atan(t), as TABLE_N cubic Hermite
// pieces from the formulas' values and slopes at the knots, each stored as
// its polynomial in x = t * TABLE_N - i in [0, 1].
static void build_table(double* table, const double l[4], const double d[4]) {
  const double h = 1.0 / TABLE_N, deg = 180.0 / mjPI;
  double value[2][TABLE_N + 1], slope[2][TABLE_N + 1];  // d/dx, per piece
  for (int i = 0; i <= TABLE_N; i++) {
    double t = i * h, a = 2 * atan(t), da_dx = 2 / (1 + t * t) * h;
    double phase_l = (l[2] * a * deg - l[3]) / deg, phase_d = (d[2] * a * deg - d[3]) / deg;
    value[0][i] = l[0] + l[1] * sin(phase_l);
    slope[0][i] = l[1] * l[2] * cos(phase_l) * da_dx;
    value[1][i] = d[0] - d[1] * cos(phase_d);
    slope[1][i] = d[1] * d[2] * sin(phase_d) * da_dx;
  }
  for (int i = 0; i < TABLE_N; i++) {
    for (int c = 0; c < 2; c++) {
      double f0 = value[c][i], f1 = value[c][i + 1], m0 = slope[c][i], m1 = slope[c][i + 1];
      double* p = table + 8 * i + 4 * c;
      p[0] = f0;
      p[1] = m0;
      p[2] = 3 * (f1 - f0) - 2 * m0 - m1;
      p[3] = 2 * (f0 - f1) + m0 + m1;
    }
  }
}

// ---------------------------------------------------------------- panels

static int compare_edges(const void* a, const void* b) {
  uint64_t x = *(const uint64_t*)a, y = *(const uint64_t*)b;
  return (x > y) - (x < y);
}

// 1 if every undirected edge of the faces is used by exactly two faces.
static int mesh_is_closed(const int* face, int nface) {
  int nedge = 3 * nface;
  uint64_t* edge = (uint64_t*)malloc(sizeof(uint64_t) * nedge);
  if (!edge) return 0;
  for (int f = 0; f < nface; f++) {
    for (int k = 0; k < 3; k++) {
      uint64_t a = (uint32_t)face[3 * f + k];
      uint64_t b = (uint32_t)face[3 * f + (k + 1) % 3];
      edge[3 * f + k] = a < b ? (a << 32) | b : (b << 32) | a;
    }
  }
  qsort(edge, nedge, sizeof(uint64_t), compare_edges);
  int closed = 1;
  for (int i = 0; i < nedge && closed;) {
    int j = i;
    while (j < nedge && edge[j] == edge[i]) j++;
    closed = (j - i == 2);
    i = j;
  }
  free(edge);
  return closed;
}

// Number of panels a geom contributes.
static int geom_npanel(const mjModel* m, int g) {
  if (m->geom_type[g] == mjGEOM_MESH) {
    return m->mesh_facenum[m->geom_dataid[g]];
  }
  if (m->geom_type[g] == mjGEOM_BOX) {
    const mjtNum* s = m->geom_size + 3 * g;
    mjtNum lo = mju_min(s[0], mju_min(s[1], s[2]));
    mjtNum hi = mju_max(s[0], mju_max(s[1], s[2]));
    mjtNum mid = s[0] + s[1] + s[2] - lo - hi;
    return lo <= THIN_RATIO * mid ? 1 : 6;
  }
  return 0;
}

// Write the panels of geom g to out; return how many.
static int geom_panels(const mjModel* m, int g, Panel* out) {
  if (m->geom_type[g] == mjGEOM_MESH) {
    int mesh = m->geom_dataid[g];
    const float* vert = m->mesh_vert + 3 * m->mesh_vertadr[mesh];
    const int* face = m->mesh_face + 3 * m->mesh_faceadr[mesh];
    int nface = m->mesh_facenum[mesh];
    int two_sided = !mesh_is_closed(face, nface);
    int n = 0;
    for (int f = 0; f < nface; f++) {
      double p[3][3], e1[3], e2[3], cross[3];
      for (int k = 0; k < 3; k++) {
        for (int j = 0; j < 3; j++) p[k][j] = vert[3 * face[3 * f + k] + j];
      }
      mju_sub3(e1, p[1], p[0]);
      mju_sub3(e2, p[2], p[0]);
      mju_cross(cross, e1, e2);
      double twice_area = mju_norm3(cross);
      if (twice_area <= 0) continue;  // degenerate triangle: no panel
      Panel* panel = out + n++;
      panel->geom = g;
      panel->two_sided = two_sided;
      panel->area = 0.5 * twice_area;
      for (int j = 0; j < 3; j++) {
        panel->centroid[j] = (p[0][j] + p[1][j] + p[2][j]) / 3.0;
        panel->normal[j] = cross[j] / twice_area;
      }
    }
    return n;
  }
  if (m->geom_type[g] == mjGEOM_BOX) {
    const mjtNum* s = m->geom_size + 3 * g;
    int thin_axis = 0;
    for (int k = 1; k < 3; k++) {
      if (s[k] < s[thin_axis]) thin_axis = k;
    }
    if (geom_npanel(m, g) == 1) {
      int a = (thin_axis + 1) % 3, b = (thin_axis + 2) % 3;
      Panel* panel = out;
      memset(panel, 0, sizeof(Panel));
      panel->geom = g;
      panel->two_sided = 1;
      panel->area = 4 * s[a] * s[b];
      panel->normal[thin_axis] = 1;
      return 1;
    }
    for (int k = 0; k < 6; k++) {
      int axis = k / 2, a = (axis + 1) % 3, b = (axis + 2) % 3;
      double sign = (k % 2) ? -1.0 : 1.0;
      Panel* panel = out + k;
      memset(panel, 0, sizeof(Panel));
      panel->geom = g;
      panel->two_sided = 0;
      panel->area = 4 * s[a] * s[b];
      panel->centroid[axis] = sign * s[axis];
      panel->normal[axis] = sign;
    }
    return 6;
  }
  return 0;
}

// The longest side of geom g's bounding box in its own frame, m (for a mesh,
// of its vertices, which MuJoCo stores in the mesh's principal axes).
static double geom_span(const mjModel* m, int g) {
  if (m->geom_type[g] == mjGEOM_MESH) {
    int mesh = m->geom_dataid[g];
    const float* vert = m->mesh_vert + 3 * m->mesh_vertadr[mesh];
    double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (int v = 0; v < m->mesh_vertnum[mesh]; v++) {
      for (int j = 0; j < 3; j++) {
        lo[j] = fmin(lo[j], vert[3 * v + j]);
        hi[j] = fmax(hi[j], vert[3 * v + j]);
      }
    }
    return fmax(hi[0] - lo[0], fmax(hi[1] - lo[1], hi[2] - lo[2]));
  }
  const mjtNum* s = m->geom_size + 3 * g;
  return 2 * mju_max(s[0], mju_max(s[1], s[2]));
}

// Number of geoms of the bodies of instance (the added mass's state slots).
static int instance_ngeom(const mjModel* m, int instance) {
  int n = 0;
  for (int b = 0; b < m->nbody; b++) {
    if (m->body_plugin[b] == instance) n += m->body_geomnum[b];
  }
  return n;
}

static void aero_free(Aero* aero) {
  if (!aero) return;
  free(aero->body);
  free(aero->panel_start);
  free(aero->panel);
  free(aero->group);
  free(aero->wrench);
  free(aero->table);
  free(aero->wind.mode);
  for (int k = 0; k < NSHEET; k++) free(aero->sheet[k]);
  free(aero);
}

static int added_mass_nstate(const mjModel* m, int instance);

static Aero* aero_build(const mjModel* m, int instance) {
  Aero* aero = (Aero*)calloc(1, sizeof(Aero));
  if (!aero) return NULL;
  aero->rho = DEFAULT_RHO;
  aero->cd = DEFAULT_CD;
  memcpy(aero->lift, kDefaultLift, sizeof(kDefaultLift));
  memcpy(aero->drag, kDefaultDrag, sizeof(kDefaultDrag));
  aero->crot = DEFAULT_CROT;
  aero->model = read_model(m, instance);
  aero->rotational = read_switch(m, instance, "rotational");
  aero->added_mass = read_switch(m, instance, "added_mass");
  aero->loops = read_loops(m, instance);
  aero->back = read_pose(m, instance);
  aero->momentum = read_switch(m, instance, "momentum");
  if (aero->back < 0 || aero->momentum < 0 || aero->model < 0 || aero->rotational < 0 ||
      aero->added_mass < 0 || !aero->loops ||
      read_numbers(m, instance, "crot", &aero->crot, 1) ||
      read_numbers(m, instance, "chord", &aero->chord, 1) ||
      read_numbers(m, instance, "rho", &aero->rho, 1) ||
      read_numbers(m, instance, "cd", &aero->cd, 1) ||
      read_numbers(m, instance, "wind", aero->wind.uniform, 3) ||
      read_wind(m, instance, &aero->wind) ||
      read_numbers(m, instance, "lift", aero->lift, 4) ||
      read_numbers(m, instance, "drag", aero->drag, 4)) {
    aero_free(aero);
    return NULL;
  }
  if (aero->rho < 0 || aero->cd < 0) {
    mju_warning("papilio.aero: rho and cd must be >= 0, got rho=%g cd=%g",
                aero->rho, aero->cd);
    aero_free(aero);
    return NULL;
  }
  if (aero->model == MODEL_EQ1 && (aero->rotational || aero->added_mass)) {
    mju_warning("papilio.aero: rotational and added_mass are terms of model quasisteady");
    aero_free(aero);
    return NULL;
  }
  if (aero->added_mass && m->opt.integrator == mjINT_RK4) {
    mju_warning("papilio.aero: added_mass needs a one-stage integrator (Euler, implicit,"
                " implicitfast): its backward difference spans RK4's stages");
    aero_free(aero);
    return NULL;
  }
  if (aero->chord < 0) {
    mju_warning("papilio.aero: chord must be >= 0 m (0: each sheet's own), got %g",
                aero->chord);
    aero_free(aero);
    return NULL;
  }
  aero->uniform_wind = wind_is_uniform(&aero->wind);
  if (aero->momentum && m->opt.integrator == mjINT_RK4) {
    mju_warning("papilio.aero: momentum needs a one-stage integrator (Euler, implicit,"
                " implicitfast): it corrects each whole step");
    aero_free(aero);
    return NULL;
  }
  if (aero->model == MODEL_QUASISTEADY) {
    aero->table = (double*)malloc(sizeof(double) * 8 * TABLE_N);
    if (!aero->table) {
      aero_free(aero);
      return NULL;
    }
    build_table(aero->table, aero->lift, aero->drag);
  }

  int npanel = 0;
  for (int b = 0; b < m->nbody; b++) {
    if (m->body_plugin[b] != instance) continue;
    aero->nbody++;
    for (int g = m->body_geomadr[b]; g >= 0 && g < m->body_geomadr[b] + m->body_geomnum[b]; g++) {
      npanel += geom_npanel(m, g);
    }
  }
  aero->body = (int*)malloc(sizeof(int) * (aero->nbody > 0 ? aero->nbody : 1));
  aero->panel_start = (int*)malloc(sizeof(int) * (aero->nbody + 1));
  aero->panel = (Panel*)malloc(sizeof(Panel) * (npanel > 0 ? npanel : 1));
  if (!aero->body || !aero->panel_start || !aero->panel) {
    aero_free(aero);
    return NULL;
  }

  int i = 0;
  aero->npanel = 0;
  for (int b = 0; b < m->nbody; b++) {
    if (m->body_plugin[b] != instance) continue;
    aero->body[i] = b;
    aero->panel_start[i] = aero->npanel;
    for (int g = m->body_geomadr[b]; g >= 0 && g < m->body_geomadr[b] + m->body_geomnum[b]; g++) {
      aero->npanel += geom_panels(m, g, aero->panel + aero->npanel);
    }
    i++;
  }
  aero->panel_start[aero->nbody] = aero->npanel;
  if (aero->momentum) {
    aero->root = aero->nbody ? m->body_rootid[aero->body[0]] : 0;
    int ok = aero->root > 0 && m->body_jntnum[aero->root] > 0 &&
             m->jnt_type[m->body_jntadr[aero->root]] == mjJNT_FREE;
    for (i = 0; i < aero->nbody; i++) ok = ok && m->body_rootid[aero->body[i]] == aero->root;
    if (!ok) {
      mju_warning("papilio.aero: momentum needs the instance's bodies in one tree whose"
                  " root has a free joint");
      aero_free(aero);
      return NULL;
    }
    aero->momentum_state = added_mass_nstate(m, instance);  // it follows added mass's
  }

  // the per-step layout: groups of panels sharing a geom, one array per number
  int n = aero->npanel > 0 ? aero->npanel : 1;
  aero->group = (Group*)malloc(sizeof(Group) * n);
  aero->wrench = (double*)malloc(sizeof(double) * 6 * (aero->nbody > 0 ? aero->nbody : 1));
  if (!aero->group || !aero->wrench) {
    aero_free(aero);
    return NULL;
  }
  for (int k = 0; k < NSHEET; k++) {
    aero->sheet[k] = (double*)calloc(n, sizeof(double));
    if (!aero->sheet[k]) {
      aero_free(aero);
      return NULL;
    }
  }
  aero->ngroup = 0;
  int slot0 = 0;  // slot of the body's first geom
  for (i = 0; i < aero->nbody; i++) {
    for (int p = aero->panel_start[i]; p < aero->panel_start[i + 1]; p++) {
      Panel* panel = aero->panel + p;
      mju_cross(panel->moment, panel->centroid, panel->normal);
      for (int j = 0; j < 3; j++) {
        aero->sheet[S_CX + j][p] = panel->centroid[j];
        aero->sheet[S_NX + j][p] = panel->normal[j];
        aero->sheet[S_MX + j][p] = panel->moment[j];
      }
      aero->sheet[S_AREA][p] = panel->area;
      Group* last = aero->ngroup ? aero->group + aero->ngroup - 1 : NULL;
      if (last && last->geom == panel->geom) {
        last->end = p + 1;
      } else {
        Group* group = aero->group + aero->ngroup++;
        group->body = i;
        group->geom = panel->geom;
        group->two_sided = panel->two_sided;
        group->start = p;
        group->end = p + 1;
        group->slot = slot0 + panel->geom - m->body_geomadr[aero->body[i]];
        group->chord = 0;
      }
    }
    slot0 += m->body_geomnum[aero->body[i]];
  }
  // each sheet's mean chord: its area over its span
  for (int gi = 0; gi < aero->ngroup; gi++) {
    Group* group = aero->group + gi;
    if (!group->two_sided) continue;
    double area = 0;
    for (int p = group->start; p < group->end; p++) area += aero->panel[p].area;
    double span = geom_span(m, group->geom);
    group->chord = aero->chord > 0 ? aero->chord : (span > 0 ? area / span : 0);
  }
  return aero;
}

// ---------------------------------------------------------------- forces

static inline void cross3(double out[3], const double a[3], const double b[3]) {
  out[0] = a[1] * b[2] - a[2] * b[1];
  out[1] = a[2] * b[0] - a[0] * b[2];
  out[2] = a[0] * b[1] - a[1] * b[0];
}

static inline double dot3(const double a[3], const double b[3]) {
  return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

// out = R^T v for a row-major 3x3 R (world -> geom frame)
static inline void mul_transpose(double out[3], const double* R, const double v[3]) {
  out[0] = R[0] * v[0] + R[3] * v[1] + R[6] * v[2];
  out[1] = R[1] * v[0] + R[4] * v[1] + R[7] * v[2];
  out[2] = R[2] * v[0] + R[5] * v[1] + R[8] * v[2];
}

// out = R v (geom -> world frame)
static inline void mul(double out[3], const double* R, const double v[3]) {
  out[0] = R[0] * v[0] + R[1] * v[1] + R[2] * v[2];
  out[1] = R[3] * v[0] + R[4] * v[1] + R[5] * v[2];
  out[2] = R[6] * v[0] + R[7] * v[1] + R[8] * v[2];
}

// The rotation matrix (row-major) of the rotation vector t * w (rad), by
// Rodrigues' formula. Below 0.1 rad (half a step of a wing's turn is about
// 0.03 rad) its two factors come from their Taylor series, whose first omitted
// terms are below 3e-18 there, rather than from sin and cos.
static void rotation(double out[9], const double w[3], double t) {
  double v[3] = {t * w[0], t * w[1], t * w[2]};
  double a, b;  // sin(angle) / angle, (1 - cos(angle)) / angle^2
  double square = dot3(v, v);
  if (square < 0.01) {
    a = 1 - square / 6 * (1 - square / 20 * (1 - square / 42 * (1 - square / 72)));
    b = 0.5 * (1 - square / 12 * (1 - square / 30 * (1 - square / 56 * (1 - square / 90))));
  } else {
    double angle = sqrt(square);
    a = sin(angle) / angle;
    b = (1 - cos(angle)) / square;
  }
  double K[9] = {0, -v[2], v[1], v[2], 0, -v[0], -v[1], v[0], 0};
  for (int i = 0; i < 3; i++) {
    for (int j = 0; j < 3; j++) {
      double KK = K[3 * i] * K[j] + K[3 * i + 1] * K[3 + j] + K[3 * i + 2] * K[6 + j];
      out[3 * i + j] = (i == j) + a * K[3 * i + j] + b * KK;
    }
  }
}

// The air's velocity (world) that the panels of the body with frame origin
// `origin` feel: the wind at that origin at the step's time.
static void body_air(const mjData* d, const Aero* aero, const mjtNum* origin, double air[3]) {
  if (aero->uniform_wind) {
    for (int j = 0; j < 3; j++) air[j] = aero->wind.uniform[j];
  } else {
    wind_velocity(&aero->wind, d->time, origin, air);
  }
}

// Velocity of geom g's frame relative to the air and its angular velocity,
// both in the geom frame, for a body moving with body_vel ([angular, linear]
// at its frame origin, world) in air moving at air (world). Also returns the
// geom origin's offset from the body origin (world) in arm. Returns the geom
// frame's orientation (world, row-major): the geom's own xmat, or with turn
// the turned one, written to turned.
//
// turn (NULL: none) turns the body's pose about its origin first: the midpoint
// pose (Aero.back) is the step's turned back by half a step of body_vel.
static const double* geom_velocity(const mjData* d, int g, const mjtNum* origin,
                                   const mjtNum body_vel[6], const double air[3],
                                   const double* turn, double v_geom[3], double w_geom[3],
                                   double arm[3], double turned[9]) {
  const double* xmat = d->geom_xmat + 9 * g;
  const double* R = xmat;
  const double* gpos = d->geom_xpos + 3 * g;
  double spin[3], v_world[3];
  for (int j = 0; j < 3; j++) arm[j] = gpos[j] - origin[j];
  if (turn) {
    double moved[3];
    for (int i = 0; i < 3; i++) {
      for (int j = 0; j < 3; j++) {
        turned[3 * i + j] = turn[3 * i] * xmat[j] + turn[3 * i + 1] * xmat[3 + j] +
                            turn[3 * i + 2] * xmat[6 + j];
      }
    }
    R = turned;
    mul(moved, turn, arm);
    for (int j = 0; j < 3; j++) arm[j] = moved[j];
  }
  cross3(spin, body_vel, arm);
  for (int j = 0; j < 3; j++) v_world[j] = body_vel[3 + j] + spin[j] - air[j];
  mul_transpose(v_geom, R, v_world);
  mul_transpose(w_geom, R, body_vel);
  return R;
}

// Eq. 1 for one panel of area dA moving at v_n along its normal: the signed
// force along the normal, N (k = rho cd / 2). A one-sided panel pushes only
// when it advances into the air.
static inline double eq1(double k, double area, int two_sided, double v_n) {
  if (!two_sided && v_n <= 0) return 0;
  return -k * area * fabs(v_n) * v_n;
}

// C_L and C_D at t = tan(a/2) in [0, 1], from the table.
LOOP_BODY void coefficients(const double* table, double t, double* cl, double* cdrag) {
  double u = t * TABLE_N;
  int i = (int)u;
  if (i > TABLE_N - 1) i = TABLE_N - 1;
  double x = u - i;
  const double* p = table + 8 * i;
  *cl = p[0] + x * (p[1] + x * (p[2] + x * p[3]));
  *cdrag = p[4] + x * (p[5] + x * (p[6] + x * p[7]));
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
  double* const* S = aero->sheet;
  const double* restrict cx = S[S_CX] + start;
  const double* restrict cy = S[S_CY] + start;
  const double* restrict cz = S[S_CZ] + start;
  const double* restrict nx = S[S_NX] + start;
  const double* restrict ny = S[S_NY] + start;
  const double* restrict nz = S[S_NZ] + start;
  const double* restrict area = S[S_AREA] + start;
  double* restrict vx = S[S_VX];
  double* restrict vy = S[S_VY];
  double* restrict vz = S[S_VZ];
  double* restrict vn = S[S_VN];
  double* restrict speed = S[S_SPEED];
  double* restrict across = S[S_ACROSS];
  double* restrict cl = S[S_CL];
  double* restrict cdrag = S[S_CDRAG];
  double* restrict per_across = S[S_PER_ACROSS];
  double* restrict lift_n = S[S_LIFT_N];
  double* restrict lift_v = S[S_LIFT_V];
  double* restrict drag_v = S[S_DRAG_V];
  double* restrict rot_n = S[S_ROT_N];
  double* restrict am_n = S[S_AM_N];
  // the panels' motion: v = v_g + w_g x c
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
  // the coefficients, with one division for t and s / |v_t|
  IVDEP
  for (int i = 0; i < n; i++) {
    double t = 1.0;
    per_across[i] = 0;
    if (across[i] > 1e-12 * speed[i]) {
      double sum = speed[i] + across[i], r = 1.0 / (across[i] * sum);
      per_across[i] = speed[i] * sum * r;
      t = fabs(vn[i]) * across[i] * r;
    }
    coefficients(aero->table, t, cl + i, cdrag + i);
  }
  // translational lift and drag
  const double half_rho = 0.5 * aero->rho;
  IVDEP
  for (int i = 0; i < n; i++) {
    double k = half_rho * area[i], lift = k * cl[i] * per_across[i];
    double side = (double)(vn[i] < 0) - (double)(vn[i] > 0);
    drag_v[i] = -k * cdrag[i] * speed[i];
    lift_n[i] = side * lift * speed[i] * speed[i];
    lift_v[i] = lift * fabs(vn[i]);
  }
  // rotational: w . e |v|, e = n x v / |n x v| (|n x v| = |v_t|)
  if (aero->rotational) {
    const double rot = -aero->crot * aero->rho * group->chord;
    IVDEP
    for (int i = 0; i < n; i++) {
      double ex = ny[i] * vz[i] - nz[i] * vy[i];
      double ey = nz[i] * vx[i] - nx[i] * vz[i];
      double ez = nx[i] * vy[i] - ny[i] * vx[i];
      rot_n[i] = rot * area[i] * per_across[i] * (wg0 * ex + wg1 * ey + wg2 * ez);
    }
  } else {
    memset(rot_n, 0, sizeof(double) * n);
  }
  // added mass: dv_n/dt = dv_g/dt . n + dw_g/dt . (c x n)
  if (rate) {
    const double am = -0.25 * mjPI * aero->rho * group->chord;
    const double* restrict mx = S[S_MX] + start;
    const double* restrict my = S[S_MY] + start;
    const double* restrict mz = S[S_MZ] + start;
    const double r0 = rate[0], r1 = rate[1], r2 = rate[2], r3 = rate[3], r4 = rate[4],
                 r5 = rate[5];
    IVDEP
    for (int i = 0; i < n; i++) {
      double a_n = r0 * nx[i] + r1 * ny[i] + r2 * nz[i] + r3 * mx[i] + r4 * my[i] + r5 * mz[i];
      am_n[i] = am * area[i] * a_n;
    }
  } else {
    memset(am_n, 0, sizeof(double) * n);
  }
  // each panel's force and its moment about the geom origin, c x f
  double* restrict fx = S[S_FX];
  double* restrict fy = S[S_FY];
  double* restrict fz = S[S_FZ];
  double* restrict tx = S[S_TX];
  double* restrict ty = S[S_TY];
  double* restrict tz = S[S_TZ];
  IVDEP
  for (int i = 0; i < n; i++) {
    double along_n = lift_n[i] + rot_n[i] + am_n[i];
    double along_v = lift_v[i] + drag_v[i];
    double x = along_n * nx[i] + along_v * vx[i];
    double y = along_n * ny[i] + along_v * vy[i];
    double z = along_n * nz[i] + along_v * vz[i];
    fx[i] = x;
    fy[i] = y;
    fz[i] = z;
    tx[i] = cy[i] * z - cz[i] * y;
    ty[i] = cz[i] * x - cx[i] * z;
    tz[i] = cx[i] * y - cy[i] * x;
  }
}

// Eq. 1's force on one panel moving at v (its geom frame), N, geom frame, as
// its parts across and along v (out[0..2], out[3..5]).
static void eq1_parts(const Aero* aero, const Panel* panel, const double v[3], double out[6]) {
  double f[3], s = eq1(0.5 * aero->rho * aero->cd, panel->area, panel->two_sided,
                       dot3(v, panel->normal));
  for (int j = 0; j < 3; j++) f[j] = s * panel->normal[j];
  double speed2 = dot3(v, v), along = speed2 > 0 ? dot3(f, v) / speed2 : 0;
  for (int j = 0; j < 3; j++) {
    out[3 + j] = along * v[j];
    out[j] = f[j] - out[3 + j];
  }
}

// ---------------------------------------------------------------- added mass

// plugin_state of an instance with added mass: [time, stored, then per geom
// slot NSLOT_STATE numbers: v, w (geom frame, at time) and their rates].
enum { STATE_FRESH, STATE_ADVANCE, STATE_SAME };

static int has_state(const Aero* aero) {
  return aero->model == MODEL_QUASISTEADY && aero->added_mass;
}

// How the state relates to d's time: nothing stored (or an earlier flight's
// later time), an earlier time to difference against, or this time again.
static int state_mode(const mjtNum* state, double time) {
  if (state[1] == 0 || time < state[0]) return STATE_FRESH;
  return time > state[0] ? STATE_ADVANCE : STATE_SAME;
}

// The rates of the geom frame's velocity and angular velocity (geom frame) for
// slot, a backward difference over the last step; updates the stored ones.
static void geom_rates(mjtNum* state, int slot, int mode, double time, const double v[3],
                       const double w[3], double rate[6]) {
  mjtNum* stored = state + 2 + NSLOT_STATE * slot;
  if (mode == STATE_SAME) {
    for (int j = 0; j < 6; j++) rate[j] = stored[6 + j];
    return;
  }
  double now[6] = {v[0], v[1], v[2], w[0], w[1], w[2]};
  double dt = time - state[0];
  for (int j = 0; j < 6; j++) {
    rate[j] = mode == STATE_ADVANCE ? (now[j] - stored[j]) / dt : 0;
    stored[j] = now[j];
    stored[6 + j] = rate[j];
  }
}

// Add a wrench on body b (force and torque about point, world frame) to qfrc:
// qfrc_j += cdof_j . (torque about the com frame's origin, force) for every
// dof j that moves b. cdof is MuJoCo's motion subspace of each dof, rotation
// first, with its linear part at the subtree com of b's root (subtree_com).
static void add_body_wrench(const mjModel* m, const mjData* d, int b,
                            const double force[3], const double torque[3],
                            const double point[3], mjtNum* qfrc) {
  const mjtNum* com = d->subtree_com + 3 * m->body_rootid[b];
  double offset[3], shift[3], wrench[6];
  for (int j = 0; j < 3; j++) offset[j] = point[j] - com[j];
  cross3(shift, offset, force);
  for (int j = 0; j < 3; j++) {
    wrench[j] = torque[j] + shift[j];
    wrench[3 + j] = force[j];
  }
  for (int body = b; body > 0; body = m->body_parentid[body]) {
    for (int dof = m->body_dofadr[body];
         dof >= 0 && dof < m->body_dofadr[body] + m->body_dofnum[body]; dof++) {
      const mjtNum* cdof = d->cdof + 6 * dof;
      qfrc[dof] += dot3(cdof, wrench) + dot3(cdof + 3, wrench + 3);
    }
  }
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

// One build of the panel loops (HAVE_AVX2_LOOPS), each a copy of the bodies above.
struct PanelLoops {
  const char* name;
  void (*sheet_group)(const Aero* aero, const Group* group, const double vg[3],
                      const double wg[3], const double* rate);
  void (*sum_forces)(const Aero* aero, int n, double force[3], double torque[3]);
  void (*eq1_group)(const Aero* aero, const Group* group, double k, const double vg[3],
                    const double wg[3], double force[3], double torque[3]);
};

static void sheet_group_portable(const Aero* aero, const Group* group, const double vg[3],
                                 const double wg[3], const double* rate) {
  sheet_group_body(aero, group, vg, wg, rate);
}
static void sum_forces_portable(const Aero* aero, int n, double force[3], double torque[3]) {
  sum_forces_body(aero, n, force, torque);
}
static void eq1_group_portable(const Aero* aero, const Group* group, double k,
                               const double vg[3], const double wg[3], double force[3],
                               double torque[3]) {
  eq1_group_body(aero, group, k, vg, wg, force, torque);
}
static const PanelLoops kPortableLoops = {"portable", sheet_group_portable,
                                          sum_forces_portable, eq1_group_portable};

#if HAVE_AVX2_LOOPS
#define AVX2 __attribute__((target("avx2")))
AVX2 static void sheet_group_avx2(const Aero* aero, const Group* group, const double vg[3],
                                  const double wg[3], const double* rate) {
  sheet_group_body(aero, group, vg, wg, rate);
}
AVX2 static void sum_forces_avx2(const Aero* aero, int n, double force[3], double torque[3]) {
  sum_forces_body(aero, n, force, torque);
}
AVX2 static void eq1_group_avx2(const Aero* aero, const Group* group, double k,
                                const double vg[3], const double wg[3], double force[3],
                                double torque[3]) {
  eq1_group_body(aero, group, k, vg, wg, force, torque);
}
static const PanelLoops kAvx2Loops = {"avx2", sheet_group_avx2, sum_forces_avx2,
                                      eq1_group_avx2};
#endif

// The "loops" attribute: "auto" (or absent) runs the AVX2 build where the CPU has it,
// "portable" the portable one; NULL (with a warning) for anything else.
static const PanelLoops* read_loops(const mjModel* m, int instance) {
  const char* text = mj_getPluginConfig(m, instance, "loops");
  int portable = text && strcmp(text, "portable") == 0;
  if (text && text[0] && !portable && strcmp(text, "auto") != 0) {
    mju_warning("papilio.aero: config 'loops' must be auto or portable, got '%s'", text);
    return NULL;
  }
#if HAVE_AVX2_LOOPS
  __builtin_cpu_init();
  if (!portable && __builtin_cpu_supports("avx2")) return &kAvx2Loops;
#endif
  return &kPortableLoops;
}

// Hold the linear momentum P of the instance's tree (config "momentum"; the fast
// mode). The tree's only external forces are gravity, its air (force, the
// instance's total, world) and xfrc_applied and qfrc_applied on the root's free
// joint, so over a step of dt P must change by exactly dt times their sum F.
// Semi-implicit Euler in joint coordinates misses that by O(dt^2) a step, all
// the same way while the wings flap (a downward pull in vacuum, 1.5 % of the
// weight at six times the paper's step). Each step measures the last step's
// miss, P_now - (P_last + dt F_last), and applies its negative over the coming
// step as a force at the tree's centre of mass, so the misses do not add up.
//
// state (NMOMENTUM_STATE): this step's time, stored (0/1), P and F (the
// correction included); the last step's stored (0/1), P and F. A compute at the
// stored time again (mj_forward before mj_step, a state set in between) redoes
// this step's numbers against the last step's; a step that does not follow the
// stored one by the model's time step (to a millionth of it, for the clock's
// rounding) starts afresh, with no correction.
static void momentum_hold(const mjModel* m, mjData* d, const Aero* aero, mjtNum* state,
                          const double force[3]) {
  enum { TIME, NOW, NOW_P, NOW_F = NOW_P + 3, LAST = NOW_F + 3, LAST_P, LAST_F = LAST_P + 3 };
  const int root = aero->root;
  const double dt = m->opt.timestep;
  if (!(state[NOW] != 0 && d->time == state[TIME])) {
    int next = state[NOW] != 0 && fabs(d->time - state[TIME] - dt) <= 1e-6 * dt;
    state[LAST] = next;
    for (int j = 0; j < 6; j++) state[LAST_P + j] = next ? state[NOW_P + j] : 0;
  }
  // sum of m v at each body's centre of mass; cvel is [angular, linear] at the
  // tree's centre of mass c, so v = v_c + w x (xipos - c)
  double momentum[3] = {0, 0, 0}, correction[3] = {0, 0, 0};
  const mjtNum* com = d->subtree_com + 3 * root;
  for (int b = root; b < m->nbody && m->body_rootid[b] == root; b++) {
    if (m->body_mass[b] == 0) continue;
    const mjtNum* cvel = d->cvel + 6 * b;
    double arm[3], spin[3];
    for (int j = 0; j < 3; j++) arm[j] = d->xipos[3 * b + j] - com[j];
    cross3(spin, cvel, arm);
    for (int j = 0; j < 3; j++) momentum[j] += m->body_mass[b] * (cvel[3 + j] + spin[j]);
  }
  const int gravity = !(m->opt.disableflags & mjDSBL_GRAVITY);
  const int dof = m->jnt_dofadr[m->body_jntadr[root]];
  double external[3];
  for (int j = 0; j < 3; j++) {
    external[j] = force[j] + d->qfrc_applied[dof + j] +
                  (gravity ? m->body_subtreemass[root] * m->opt.gravity[j] : 0);
  }
  for (int b = root; b < m->nbody && m->body_rootid[b] == root; b++) {
    for (int j = 0; j < 3; j++) external[j] += d->xfrc_applied[6 * b + j];
  }
  for (int j = 0; j < 3; j++) {
    if (state[LAST] != 0) {
      correction[j] = (state[LAST_P + j] + dt * state[LAST_F + j] - momentum[j]) / dt;
    }
    state[NOW_P + j] = momentum[j];
    state[NOW_F + j] = external[j] + correction[j];
  }
  state[TIME] = d->time;
  state[NOW] = 1;
  const double none[3] = {0, 0, 0};
  add_body_wrench(m, d, root, correction, none, d->subtree_com + 3 * root, d->qfrc_passive);
}

// Apply every panel's force to qfrc_passive, as one wrench per body.
//
// The work is done in each geom's frame. A panel at centroid c with normal n
// moves relative to the air at v_g + w_g x c (v_g, w_g: the geom frame's
// velocity relative to the air and its angular velocity, geom frame), so its
// normal speed is v_n = v_g . n + w_g . (c x n), and its force s n (s from
// eq. 1) adds s n to the geom's force and s (c x n) to its torque about the
// geom origin: six numbers per panel, precomputed, carry all of it. The
// normal speed's rate (added mass) follows from the rates of v_g and w_g the
// same way.
static void aero_apply(const mjModel* m, mjData* d, int instance, const Aero* aero) {
  const double k = 0.5 * aero->rho * aero->cd;
  double* wrench = aero->wrench;
  mjtNum body_vel[6];  // of the group's body: [angular, linear] at its origin
  double air[3];       // the air's velocity there
  double turn[9];      // the midpoint pose's turn of that body (Aero.back > 0)
  int current = -1;
  mjtNum* state = has_state(aero) ? d->plugin_state + m->plugin_stateadr[instance] : NULL;
  int mode = state ? state_mode(state, d->time) : STATE_SAME;
  memset(wrench, 0, sizeof(double) * 6 * aero->nbody);
  for (int gi = 0; gi < aero->ngroup; gi++) {
    const Group* group = aero->group + gi;
    const mjtNum* origin = d->xpos + 3 * aero->body[group->body];
    if (group->body != current) {
      current = group->body;
      mj_objectVelocity(m, d, mjOBJ_XBODY, aero->body[current], body_vel, 0);
      body_air(d, aero, origin, air);
      if (aero->back > 0) rotation(turn, body_vel, -aero->back);
    }
    double v_geom[3], w_geom[3], arm[3], turned[9];
    const double* R = geom_velocity(d, group->geom, origin, body_vel, air,
                                    aero->back > 0 ? turn : NULL, v_geom, w_geom, arm, turned);

    double force[3] = {0, 0, 0}, torque[3] = {0, 0, 0};
    if (aero->model == MODEL_QUASISTEADY && group->two_sided) {
      double rate[6] = {0, 0, 0, 0, 0, 0};
      if (state) geom_rates(state, group->slot, mode, d->time, v_geom, w_geom, rate);
      // the whole relative velocity counts: v_g + w_g x c per panel
      aero->loops->sheet_group(aero, group, v_geom, w_geom, state ? rate : NULL);
      aero->loops->sum_forces(aero, group->end - group->start, force, torque);
    } else {
      aero->loops->eq1_group(aero, group, k, v_geom, w_geom, force, torque);
    }
    // to the world frame, torque about the body origin: R tau + arm x R F
    double force_world[3], torque_world[3], shift[3];
    mul(force_world, R, force);
    mul(torque_world, R, torque);
    cross3(shift, arm, force_world);
    double* body_wrench = wrench + 6 * group->body;
    for (int j = 0; j < 3; j++) {
      body_wrench[j] += force_world[j];
      body_wrench[3 + j] += torque_world[j] + shift[j];
    }
  }
  if (state) {
    state[0] = d->time;
    state[1] = 1;
  }
  for (int i = 0; i < aero->nbody; i++) {
    add_body_wrench(m, d, aero->body[i], wrench + 6 * i, wrench + 6 * i + 3,
                    d->xpos + 3 * aero->body[i], d->qfrc_passive);
  }
  if (aero->momentum) {
    double total[3] = {0, 0, 0};
    for (int i = 0; i < aero->nbody; i++) {
      for (int j = 0; j < 3; j++) total[j] += wrench[6 * i + j];
    }
    momentum_hold(m, d, aero, d->plugin_state + m->plugin_stateadr[instance] +
                  aero->momentum_state, total);
  }
}

// Fill one row per panel (columns COL_*) for the state in d, computing each
// panel's velocity directly as v_g + w_g x c rather than through the moments.
// The added mass uses the rates that the last compute at d's time stored.
static void aero_rows(const mjModel* m, const mjData* d, int instance, const Aero* aero,
                      mjtNum* rows) {
  const mjtNum* state = has_state(aero) ? d->plugin_state + m->plugin_stateadr[instance]
                                        : NULL;
  int current = state && state[1] != 0 && state[0] == d->time;
  for (int gi = 0; gi < aero->ngroup; gi++) {
    const Group* group = aero->group + gi;
    int b = aero->body[group->body], g = group->geom;
    mjtNum body_vel[6];
    double air[3];
    mj_objectVelocity(m, d, mjOBJ_XBODY, b, body_vel, 0);
    body_air(d, aero, d->xpos + 3 * b, air);
    double v_geom[3], w_geom[3], arm[3], turned[9], turn[9], rate[6] = {0, 0, 0, 0, 0, 0};
    if (aero->back > 0) rotation(turn, body_vel, -aero->back);
    const double* R = geom_velocity(d, g, d->xpos + 3 * b, body_vel, air,
                                    aero->back > 0 ? turn : NULL, v_geom, w_geom, arm, turned);
    if (current) {
      for (int j = 0; j < 6; j++) rate[j] = state[2 + NSLOT_STATE * group->slot + 6 + j];
    }
    int sheet = aero->model == MODEL_QUASISTEADY && group->two_sided;
    if (sheet) aero->loops->sheet_group(aero, group, v_geom, w_geom, state ? rate : NULL);
    double* const* S = aero->sheet;
    for (int p = group->start; p < group->end; p++) {
      const Panel* panel = aero->panel + p;
      const double* n = panel->normal;
      double v[3], terms[12] = {0}, total[3];  // lift, drag, rotational, added mass
      if (sheet) {
        int i = p - group->start;
        v[0] = S[S_VX][i];
        v[1] = S[S_VY][i];
        v[2] = S[S_VZ][i];
        for (int j = 0; j < 3; j++) {
          terms[j] = S[S_LIFT_N][i] * n[j] + S[S_LIFT_V][i] * v[j];
          terms[3 + j] = S[S_DRAG_V][i] * v[j];
          terms[6 + j] = S[S_ROT_N][i] * n[j];
          terms[9 + j] = S[S_AM_N][i] * n[j];
        }
      } else {
        cross3(v, w_geom, panel->centroid);
        for (int j = 0; j < 3; j++) v[j] += v_geom[j];
        eq1_parts(aero, panel, v, terms);
      }
      for (int j = 0; j < 3; j++) total[j] = terms[j] + terms[3 + j] + terms[6 + j] + terms[9 + j];
      mjtNum* row = rows + NCOL * p;
      row[COL_BODY] = b;
      row[COL_GEOM] = g;
      row[COL_TWO_SIDED] = panel->two_sided;
      row[COL_AREA] = panel->area;
      mul(row + COL_CENTROID, R, panel->centroid);
      for (int j = 0; j < 3; j++) {  // the geom origin, moved back with its body
        row[COL_CENTROID + j] += aero->back > 0 ? d->xpos[3 * b + j] -
                                 aero->back * body_vel[3 + j] + arm[j]
                                                : d->geom_xpos[3 * g + j];
      }
      mul(row + COL_NORMAL, R, panel->normal);
      mul(row + COL_VELOCITY, R, v);
      mul(row + COL_FORCE, R, total);
      mul(row + COL_LIFT, R, terms);
      mul(row + COL_DRAG, R, terms + 3);
      mul(row + COL_ROTATIONAL, R, terms + 6);
      mul(row + COL_ADDED_MASS, R, terms + 9);
    }
  }
}

// ---------------------------------------------------------------- callbacks

// Added mass keeps state (see has_state), and so does momentum_hold, after it;
// the config is read as in aero_build, which warns about bad values.
static int added_mass_nstate(const mjModel* m, int instance) {
  const char* model = mj_getPluginConfig(m, instance, "model");
  const char* added_mass = mj_getPluginConfig(m, instance, "added_mass");
  if (!model || strcmp(model, "quasisteady") != 0) return 0;
  if (!added_mass || strcmp(added_mass, "on") != 0) return 0;
  return 2 + NSLOT_STATE * instance_ngeom(m, instance);
}

static int aero_nstate(const mjModel* m, int instance) {
  const char* momentum = mj_getPluginConfig(m, instance, "momentum");
  int hold = momentum && strcmp(momentum, "on") == 0;
  return added_mass_nstate(m, instance) + (hold ? NMOMENTUM_STATE : 0);
}

static int aero_init(const mjModel* m, mjData* d, int instance) {
  Aero* aero = aero_build(m, instance);
  if (!aero) return -1;
  d->plugin_data[instance] = (uintptr_t)aero;
  return 0;
}

static void aero_destroy(mjData* d, int instance) {
  aero_free((Aero*)d->plugin_data[instance]);
  d->plugin_data[instance] = 0;
}

static void aero_reset(const mjModel* m, mjtNum* plugin_state,
                       void* plugin_data, int instance) {
  int n = m->plugin_statenum[instance];
  for (int i = 0; i < n; i++) plugin_state[i] = 0;  // nothing stored
}

static void aero_compute(const mjModel* m, mjData* d, int instance,
                         int capability_bit) {
  const Aero* aero = (const Aero*)d->plugin_data[instance];
  if (aero) aero_apply(m, d, instance, aero);
}

// ---------------------------------------------------------------- exports

// Number of panels of instance in d, or -1 if it is not a papilio.aero instance.
PAPILIO_EXPORT int papilio_aero_npanel(const mjModel* m, const mjData* d,
                                       int instance) {
  if (instance < 0 || instance >= m->nplugin) return -1;
  const mjpPlugin* plugin = mjp_getPluginAtSlot(m->plugin[instance]);
  if (!plugin || strcmp(plugin->name, "papilio.aero") != 0) return -1;
  const Aero* aero = (const Aero*)d->plugin_data[instance];
  return aero ? aero->npanel : -1;
}

// Fill rows (npanel x NCOL, columns as COL_*) for the state in d, whose position
// and velocity stages must be current (mj_forward). Returns npanel, or -1.
PAPILIO_EXPORT int papilio_aero_panels(const mjModel* m, mjData* d,
                                       int instance, mjtNum* rows) {
  int npanel = papilio_aero_npanel(m, d, instance);
  if (npanel < 0) return -1;
  aero_rows(m, d, instance, (const Aero*)d->plugin_data[instance], rows);
  return npanel;
}

mjPLUGIN_LIB_INIT(papilio_aero) {
  mjpPlugin plugin;
  mjp_defaultPlugin(&plugin);
  plugin.name = "papilio.aero";
  plugin.capabilityflags |= mjPLUGIN_PASSIVE;
  plugin.nattribute = sizeof(kAttributes) / sizeof(kAttributes[0]);
  plugin.attributes = kAttributes;
  plugin.nstate = aero_nstate;
  plugin.init = aero_init;
  plugin.destroy = aero_destroy;
  plugin.reset = aero_reset;
  plugin.compute = aero_compute;
  mjp_registerPlugin(&plugin);
}

// The air's velocity (m/s, world) that instance's geoms feel at time t (s) and
// world position pos (m), into out. Returns 0, or -1 if instance is not a
// papilio.aero instance of d.
PAPILIO_EXPORT int papilio_aero_wind(const mjModel* m, const mjData* d, int instance,
                                     double t, const double* pos, double* out) {
  if (papilio_aero_npanel(m, d, instance) < 0) return -1;
  wind_velocity(&((const Aero*)d->plugin_data[instance])->wind, t, pos, out);
  return 0;
}

// The turbulence modes that a config draws (wind.h), for papilio.wind's check.
PAPILIO_EXPORT void papilio_wind_modes(double sigma, double length, double seed, int nmode,
                                       double* mode) {
  wind_modes(sigma, length, (uint64_t)seed, nmode, mode);
}

// The build of the panel loops that instance of d runs ("avx2" or "portable"),
// or NULL if it is not a papilio.aero instance.
PAPILIO_EXPORT const char* papilio_aero_loops(const mjModel* m, const mjData* d,
                                              int instance) {
  if (papilio_aero_npanel(m, d, instance) < 0) return NULL;
  return ((const Aero*)d->plugin_data[instance])->loops->name;
}

// Columns of a row of papilio_aero_panels (Python sizes its buffer with it).
PAPILIO_EXPORT int papilio_aero_ncol(void) { return NCOL; }

// The MuJoCo version whose headers this library was compiled against.
PAPILIO_EXPORT int papilio_aero_header_version(void) { return mjVERSION_HEADER; }
