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
//   With config "elements" strips, each sheet's terms are summed over
//   "strips" strips instead of its panels (strips.c, strip_loop.c): bands of
//   equal width across the sheet's span axis (the axis of its body's last
//   hinge, a wing's feathering joint; else the major axis of its area through
//   the area's centroid), each with its area dA, its chord c = dA / width, the
//   point a where the axis crosses it and its centroid, where its force acts.
//   A strip's v is the velocity of a less its part along the span; its lift
//   and drag are a panel's at that v; its rotational force takes
//   C_rot = crot (3/4 - x0) / (1/2), x0 the axis's place behind the leading
//   edge in chords (the leading edge: the chordwise side v moves toward), and
//   its added mass its own c.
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
// Config attributes: README.md in this folder (the names: kAttributes, plugin.c).
// The wind, gust, turbulence and shear add up (wind.h). Each body's panels
// feel the air's velocity at the body's frame origin at the step's time.
//
// Besides the plugin, the library exports papilio_aero_npanel and
// papilio_aero_panels so that Python can read every panel's force for a state.
//
// The files: plugin.c (the instance's build, callbacks and exports), config.c
// (its attributes), panels.c (panels and their per-step layout), strips.c (a
// sheet's strips), apply.c (a step's forces into qfrc_passive), eq1.c,
// quasisteady.c and strip_loop.c (the per-panel and per-strip loops; their
// shared steps in sheet_terms.h), loops.c (their two builds), added_mass.c (the
// state of the added mass), momentum.c (momentum_hold), rows.c (the panel rows
// for Python), wind.c (the air's motion).
#ifndef PAPILIO_AERO_AERO_H_
#define PAPILIO_AERO_AERO_H_

#include <mujoco/mujoco.h>

#include "aero/wind.h"

#define AERO_PLUGIN "papilio.aero"  // how its messages start

#define THIN_RATIO 0.1
#define DEFAULT_RHO 1.28
#define DEFAULT_CD 2.2
#define DEFAULT_CROT (0.5 * mjPI)
#define TABLE_N 1024    // cubic pieces of C_L and C_D over t = tan(a/2) in [0, 1]
// Below an angle of attack, C_L is blended linearly to zero at a = 0
// (papilio.coefficients.ZERO_LIFT_BLEND_DEG): a two-sided sheet's lift changes
// side with v . n, so a formula with C_L(0) != 0 would jump there, and turn the
// rounding of v . n on a panel that lies edge-on into a force.
// The blend ends on the table's 9th knot, a = 2 atan(9 / TABLE_N) = 1.007 deg, so
// that no piece spans its corner.
#define ZERO_LIFT_BLEND_KNOT 9
#define NSLOT_STATE 12  // plugin_state per geom (added mass): v, w, dv/dt, dw/dt
#define NMOMENTUM_STATE 15  // plugin_state of momentum_hold: this step's and the last's

enum { MODEL_EQ1 = 0, MODEL_QUASISTEADY = 1 };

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
// A strip (config "elements" strips, strips.c) is a panel too: its area, the
// centroid of its area, the sheet's normal, and what only strips have.
typedef struct {
  int geom;
  int two_sided;
  double area;
  double centroid[3];
  double normal[3];
  double moment[3];  // centroid x normal: with it v_n = v_g . n + w_g . moment
  int strip;         // 1: a strip of a sheet, 0: a panel
  double axis[3];    // strip: where the feathering axis crosses it (its span position)
  double chord;      // strip: its chord, area / width, m
  double offset;     // strip: its centroid's chordwise distance from the axis, in chords
  double span[3];    // strip: the sheet's span direction, the feathering axis (unit)
  double chordwise[3];  // strip: normal x span, the chordwise direction (unit)
} Panel;

// The panels of one geom, for the per-step loop.
typedef struct {
  int body;       // index into Aero.body
  int geom;
  int two_sided;
  int start, end; // panel range
  int slot;       // the geom's place among the instance's geoms (plugin_state)
  double chord;   // mean chord of a sheet, m (rotational force, added mass)
  int strips;     // 1: the group's panels are strips (strip_loop.c)
  double span[3];       // strips: the span direction (geom frame)
  double chordwise[3];  // strips: the chordwise direction (geom frame)
} Group;

// Per-panel numbers, one array each, so that the per-step loops over a geom's
// panels vectorise. Geometry (geom frame, from the panels): centroid c, normal
// n, moment c x n, area; scratch for one group: velocity v relative to the
// air, v_n = v . n, s = |v|, |v_t| (v_t = v - v_n n), the coefficients,
// s / |v_t|, the terms (see sheet_group), and each panel's force and its
// moment about the geom origin (eq. 1's signed strength s_eq1 in S_FX).
// Strips add their axis point a, chord and offset (geometry) and their C_rot
// (scratch; strip_loop.c).
enum {
  S_CX, S_CY, S_CZ, S_NX, S_NY, S_NZ, S_MX, S_MY, S_MZ, S_AREA,  // geometry
  S_AX, S_AY, S_AZ, S_CHORD, S_OFFSET,                            // strips' geometry
  S_VX, S_VY, S_VZ, S_VN, S_SPEED, S_ACROSS, S_CL, S_CDRAG, S_PER_ACROSS,
  S_LIFT_N, S_LIFT_V, S_DRAG_V, S_ROT_N, S_AM_N, S_CROT,
  S_FX, S_FY, S_FZ, S_TX, S_TY, S_TZ,
  NSHEET
};

typedef struct PanelLoops PanelLoops;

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
  int strips;       // config "elements" strips: strips per sheet; 0: panels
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

// One build of the panel loops (loops.h), each a copy of the same loop bodies.
struct PanelLoops {
  const char* name;
  void (*sheet_group)(const Aero* aero, const Group* group, const double vg[3],
                      const double wg[3], const double* rate);
  void (*strip_group)(const Aero* aero, const Group* group, const double vg[3],
                      const double wg[3], const double* rate);
  void (*sum_forces)(const Aero* aero, int n, double force[3], double torque[3]);
  void (*eq1_group)(const Aero* aero, const Group* group, double k, const double vg[3],
                    const double wg[3], double force[3], double torque[3]);
};

// ---------------------------------------------------------------- vectors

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

// ---------------------------------------------------------------- across files

// config.c: the instance's attributes into aero (defaults first); 0, or -1
// with a warning naming the key.
int aero_read_config(const mjModel* m, int instance, Aero* aero);

// panels.c: the panels of the instance's bodies, then their per-step layout
// (groups, the per-panel arrays, each sheet's chord); 0, or -1.
int aero_build_panels(const mjModel* m, int instance, Aero* aero);
int aero_build_groups(const mjModel* m, Aero* aero);

// quasisteady.c: the coefficient tables (TABLE_N cubic pieces of C_L, C_D).
void build_table(double* table, const double l[4], const double d[4]);

// strips.c: whether geom g is a sheet (two-sided panels); the strips of sheet g
// of body b (at most nstrip, written to out); returns how many, or -1 with a
// warning naming config 'elements'.
int geom_is_sheet(const mjModel* m, int g);
int sheet_strips(const mjModel* m, int b, int g, int nstrip, Panel* out);

// The quasi-steady loop of a sheet group: its strips' or its panels' (loops.h).
static inline void quasisteady_group(const Aero* aero, const Group* group, const double vg[3],
                                     const double wg[3], const double* rate) {
  if (group->strips) {
    aero->loops->strip_group(aero, group, vg, wg, rate);
  } else {
    aero->loops->sheet_group(aero, group, vg, wg, rate);
  }
}

// eq1.c: eq. 1's force on one panel moving at v (geom frame), N, geom frame, as
// its parts across and along v (out[0..2], out[3..5]).
void eq1_parts(const Aero* aero, const Panel* panel, const double v[3], double out[6]);

// loops.c: the build of the panel loops that config "loops" asks for; NULL
// (with a warning) for a bad value.
const PanelLoops* read_loops(const mjModel* m, int instance);

// added_mass.c: plugin_state of an instance with added mass: [time, stored,
// then per geom slot NSLOT_STATE numbers: v, w (geom frame, at time) and their
// rates].
enum { STATE_FRESH, STATE_ADVANCE, STATE_SAME };
int has_state(const Aero* aero);
int state_mode(const mjtNum* state, double time);
void geom_rates(mjtNum* state, int slot, int mode, double time, const double v[3],
                const double w[3], double rate[6]);
int added_mass_nstate(const mjModel* m, int instance);

// apply.c: a step's forces, and the motion they come from.
void rotation(double out[9], const double w[3], double t);
void body_air(const mjData* d, const Aero* aero, const mjtNum* origin, double air[3]);
const double* geom_velocity(const mjData* d, int g, const mjtNum* origin,
                            const mjtNum body_vel[6], const double air[3],
                            const double* turn, double v_geom[3], double w_geom[3],
                            double arm[3], double turned[9]);
void add_body_wrench(const mjModel* m, const mjData* d, int b, const double force[3],
                     const double torque[3], const double point[3], mjtNum* qfrc);
void aero_apply(const mjModel* m, mjData* d, int instance, const Aero* aero);

// momentum.c: hold the tree's linear momentum (config "momentum").
void momentum_hold(const mjModel* m, mjData* d, const Aero* aero, mjtNum* state,
                   const double force[3]);
int momentum_setup(const mjModel* m, int instance, Aero* aero);

// rows.c: one row per panel (columns COL_*) for the state in d.
void aero_rows(const mjModel* m, const mjData* d, int instance, const Aero* aero,
               mjtNum* rows);

#endif  // PAPILIO_AERO_AERO_H_
