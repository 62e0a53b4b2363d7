// The flapping curve of papilio.drive: config "keyframes" as a periodic
// shape-preserving cubic (scipy's PchipInterpolator, bit for bit), evaluated as
// scipy's PPoly is, and the servo's feed-forward command.

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "common/config.h"
#include "drive/drive.h"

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

// The keyframes (phase, angle pairs) into table; returns how many, or -1 with a
// warning.
static int read_keyframes(const mjModel* m, int instance, double* table) {
  const char* text = mj_getPluginConfig(m, instance, "keyframes");
  int count = 0;  // numbers in the text, for the message
  for (const char* p = text; p && *p; p++) {
    if ((p == text || p[-1] == ' ' || p[-1] == '\t' || p[-1] == '\n') && *p != ' ' &&
        *p != '\t' && *p != '\n') {
      count++;
    }
  }
  if (count % 2 || count < 6 || count > 2 * MAX_KEYFRAMES) {
    mju_warning(DRIVE_PLUGIN ": config 'keyframes' must hold 3 to %d (phase, angle) pairs,"
                " got %d number(s)", MAX_KEYFRAMES, count);
    return -1;
  }
  int got = config_numbers(m, instance, DRIVE_PLUGIN, "keyframes", table, 2 * MAX_KEYFRAMES);
  if (got < 0) return -1;
  int n = got / 2;
  for (int i = 0; i < n; i++) {
    double phase = table[2 * i];
    if (phase < 0 || phase >= 1 || (i > 0 && phase <= table[2 * i - 2])) {
      mju_warning(DRIVE_PLUGIN ": config 'keyframes': phases must increase strictly within"
                  " [0, 1)");
      return -1;
    }
  }
  double closest = table[0] + 1 - table[2 * (n - 1)];  // the last to the next wingbeat's first
  for (int i = 1; i < n; i++) closest = fmin(closest, table[2 * i] - table[2 * i - 2]);
  if (closest < MIN_PHASE_STEP) {
    mju_warning(DRIVE_PLUGIN ": config 'keyframes': phases must lie at least %g of a wingbeat"
                " apart, the last from the first one's next too (got %g)", MIN_PHASE_STEP,
                closest);
    return -1;
  }
  return n;
}

// The n keyframes of table wrapped as papilio.flapping does: the last and first
// keyframes of the neighbouring wingbeats on either side, into knots x and
// values y; returns the number of knots, and the angles' range in low, high.
static int wrap_keyframes(const double* table, int n, double* x, double* y, double* low,
                          double* high) {
  int wrap = n - 1 < 3 ? n - 1 : 3, nknot = n + 2 * wrap;
  for (int i = 0; i < wrap; i++) {
    x[i] = table[2 * (n - wrap + i)] - 1;
    y[i] = table[2 * (n - wrap + i) + 1];
    x[wrap + n + i] = table[2 * i] + 1;
    y[wrap + n + i] = table[2 * i + 1];
  }
  *low = INFINITY;
  *high = -INFINITY;
  for (int i = 0; i < n; i++) {
    x[wrap + i] = table[2 * i];
    y[wrap + i] = table[2 * i + 1];
    *low = fmin(*low, y[wrap + i]);
    *high = fmax(*high, y[wrap + i]);
  }
  return nknot;
}

// The curve through nknot knots (x, y) into drive, with its range [low, high],
// which must lie in the flapping joint's; 0, or -1 (with a warning).
static int fit_curve(const mjModel* m, Drive* drive, const double* x, const double* y,
                     int nknot, double low, double high) {
  drive->npiece = nknot - 1;
  drive->x = malloc(nknot * sizeof(double));
  drive->c = malloc(4 * drive->npiece * sizeof(double));
  if (!drive->x || !drive->c) return -1;
  memcpy(drive->x, x, nknot * sizeof(double));
  if (pchip(x, y, nknot, drive->c)) return -1;
  drive->centre = (low + high) / 2;
  drive->half_stroke = (high - low) / 2;
  int joint = m->actuator_trnid[2 * drive->flap_act[0]];
  drive->flap_low = m->jnt_range[2 * joint];
  drive->flap_high = m->jnt_range[2 * joint + 1];
  if (low < drive->flap_low - 1e-9 || high > drive->flap_high + 1e-9) {
    mju_warning(DRIVE_PLUGIN ": config 'keyframes': the curve spans [%g, %g] rad, outside"
                " the flapping joint's range [%g, %g]", low, high, drive->flap_low,
                drive->flap_high);
    return -1;
  }
  double span = drive->flap_high - drive->flap_low;
  drive->amplitude_max = high > low ? span / (high - low) : INFINITY;
  return 0;
}

int read_curve(const mjModel* m, int instance, Drive* drive) {
  // the table, and the wrapped knots and values (3 more on each side)
  double* table = malloc((2 * MAX_KEYFRAMES + 1 + 2 * (MAX_KEYFRAMES + 6)) * sizeof(double));
  if (!table) return -1;
  double* x = table + 2 * MAX_KEYFRAMES + 1;
  double* y = x + MAX_KEYFRAMES + 6;
  int status = -1;
  int n = read_keyframes(m, instance, table);
  if (n >= 0) {
    double low, high;
    int nknot = wrap_keyframes(table, n, x, y, &low, &high);
    status = fit_curve(m, drive, x, y, nknot, low, high);
  }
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
void curve_at(const Drive* drive, double time, double out[3]) {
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

double feedforward(const Drive* drive, double angle, double rate, double acc) {
  double wn = drive->wn;
  return angle + (2 * drive->zeta / wn) * rate + acc / (wn * wn);
}
