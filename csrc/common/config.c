// Reading plugin config attributes (config.h).

#include "common/config.h"

#include <math.h>
#include <string.h>
#include <stdlib.h>

static int is_space(char c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r'; }

int config_given(const mjModel* m, int instance, const char* key) {
  const char* text = mj_getPluginConfig(m, instance, key);
  return text && text[0];
}

int config_vector(const mjModel* m, int instance, const char* plugin, const char* key,
                  double* out, int n) {
  return config_exact(m, instance, plugin, key, out, n, 0);
}

int config_whole(const mjModel* m, int instance, const char* plugin, const char* key,
                 double low, double high, double* out) {
  if (config_vector(m, instance, plugin, key, out, 1)) return -1;
  if (*out != floor(*out) || *out < low || *out > high) {
    mju_warning("%s: config '%s' must be a whole number from %.0f to %.0f, got %g", plugin,
                key, low, high, *out);
    return -1;
  }
  return 0;
}

// The next number of *p, written in decimal (no hex, inf or nan), into *value;
// 1 and *p past it, 0 at the end of the text, -1 if what comes next is no finite
// decimal number.
static int next_number(const char** p, double* value) {
  while (is_space(**p)) (*p)++;
  if (!**p) return 0;
  char* end = NULL;
  *value = strtod(*p, &end);
  if (end == *p || !isfinite(*value) || (*end && !is_space(*end))) return -1;
  for (const char* c = *p; c < end; c++) {
    if (!strchr("0123456789+-.eE", *c)) return -1;  // strtod also reads 0x1p3, inf, nan
  }
  *p = end;
  return 1;
}

// How many numbers the text holds (counting past max without storing), the
// first max of them into out; -1 if it holds something else.
static int parse_numbers(const char* text, double* out, int max) {
  const char* p = text;
  int n = 0, got;
  double value;
  while ((got = next_number(&p, &value)) == 1) {
    if (n < max) out[n] = value;
    n++;
  }
  return got < 0 ? -1 : n;
}

int config_peek(const mjModel* m, int instance, const char* key, double* out, int max) {
  const char* text = mj_getPluginConfig(m, instance, key);
  if (!text) return 0;
  return parse_numbers(text, out, max);
}

int config_numbers(const mjModel* m, int instance, const char* plugin, const char* key,
                   double* out, int max) {
  const char* text = mj_getPluginConfig(m, instance, key);
  if (!text) return 0;
  int n = parse_numbers(text, out, max);
  if (n < 0) {
    mju_warning("%s: config '%s' must hold finite decimal numbers, got '%.60s'", plugin, key,
                text);
    return -1;
  }
  if (n > max) {
    mju_warning("%s: config '%s' holds %d numbers, more than the %d allowed", plugin, key, n,
                max);
    return -1;
  }
  return n;
}

int config_exact(const mjModel* m, int instance, const char* plugin, const char* key,
                 double* out, int n, int required) {
  const char* text = mj_getPluginConfig(m, instance, key);
  int got = text ? parse_numbers(text, NULL, 0) : 0;
  if (got < 0) {
    mju_warning("%s: config '%s' must hold %d finite decimal number(s), got '%.60s'", plugin,
                key, n, text);
    return -1;
  }
  if (got == 0 && !required) return 0;
  if (got != n) {
    mju_warning("%s: config '%s' must hold %d number(s), got %d", plugin, key, n, got);
    return -1;
  }
  parse_numbers(text, out, n);
  return 0;
}

// The index of the word p[0..len) among names, or -1.
static int find_name(const char* p, int len, const char** names, int nname) {
  int found = -1;
  for (int i = 0; i < nname; i++) {
    if ((int)strlen(names[i]) == len && strncmp(p, names[i], len) == 0) found = i;
  }
  return found;
}

int config_names(const mjModel* m, int instance, const char* plugin, const char* key,
                 const char** names, int nname, int* out, int max) {
  const char* text = mj_getPluginConfig(m, instance, key);
  if (!text) return 0;
  int n = 0;
  const char* p = text;
  for (;;) {
    while (is_space(*p)) p++;
    if (!*p) break;
    int len = 0;
    while (p[len] && !is_space(p[len])) len++;
    int found = find_name(p, len, names, nname);
    if (found < 0 || n == max) {
      char allowed[256];
      config_join(allowed, sizeof(allowed), names, nname);
      mju_warning("%s: config '%s': unknown or repeated name '%.*s'; choose from: %s", plugin,
                  key, len, p, allowed);
      return -1;
    }
    for (int i = 0; i < n; i++) {
      if (out[i] == found) {
        mju_warning("%s: config '%s' names '%s' twice", plugin, key, names[found]);
        return -1;
      }
    }
    out[n++] = found;
    p += len;
  }
  return n;
}

int config_choice(const mjModel* m, int instance, const char* plugin, const char* key,
                  const char** names, int nname, int fallback) {
  const char* text = mj_getPluginConfig(m, instance, key);
  if (!text || !text[0]) return fallback;
  for (int i = 0; i < nname; i++) {
    if (strcmp(text, names[i]) == 0) return i;
  }
  char allowed[128];
  config_join(allowed, sizeof(allowed), names, nname);
  mju_warning("%s: config '%s' must be one of %s, got '%s'", plugin, key, allowed, text);
  return -1;
}

int config_switch(const mjModel* m, int instance, const char* plugin, const char* key) {
  const char* text = mj_getPluginConfig(m, instance, key);
  if (!text || !text[0] || strcmp(text, "off") == 0) return 0;
  if (strcmp(text, "on") == 0) return 1;
  mju_warning("%s: config '%s' must be on or off, got '%s'", plugin, key, text);
  return -1;
}

int config_refuse(const mjModel* m, int instance, const char* plugin,
                  const char* const* keys, int n, const char* why) {
  for (int k = 0; k < n; k++) {
    if (config_given(m, instance, keys[k])) {
      mju_warning("%s: config '%s' %s", plugin, keys[k], why);
      return -1;
    }
  }
  return 0;
}

void config_join(char* out, size_t size, const char** names, int nname) {
  out[0] = 0;
  for (int i = 0; i < nname; i++) {
    strncat(out, names[i], size - strlen(out) - 2);
    if (i + 1 < nname) strncat(out, ", ", size - strlen(out) - 1);
  }
}
