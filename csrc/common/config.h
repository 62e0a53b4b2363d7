// Reading a plugin instance's config attributes (MJCF <config key value>):
// numbers, lists of names, choices and switches, each with a warning that
// names the plugin and the key when the text is malformed. `plugin` is the
// plugin's name as its messages start ("papilio.aero", "papilio.drive").
//
// An absent attribute and one with empty text are the same: the reader keeps
// the caller's default (unless it says otherwise).
#ifndef PAPILIO_COMMON_CONFIG_H_
#define PAPILIO_COMMON_CONFIG_H_

#include <stddef.h>

#include <mujoco/mujoco.h>

// 1 if the attribute key is given (present, with non-empty text).
int config_given(const mjModel* m, int instance, const char* key);

// Exactly n finite numbers into out; absent: out kept. 0, or -1 with a warning
// that quotes the text.
int config_vector(const mjModel* m, int instance, const char* plugin, const char* key,
                  double* out, int n);

// A whole number in [low, high] from one number of key (absent: *out kept);
// 0, or -1 with a warning.
int config_whole(const mjModel* m, int instance, const char* plugin, const char* key,
                 double low, double high, double* out);

// Numbers are written in decimal: hex (0x1p3), inf and nan are refused.

// Up to max finite numbers of key into out; returns how many (0: absent), or
// -1 with a warning if the text holds something else or more than max.
int config_numbers(const mjModel* m, int instance, const char* plugin, const char* key,
                   double* out, int max);

// How many finite decimal numbers key holds (0: absent; counting past max), the
// first max of them into out; -1 if it holds something else. Silent: for the
// callbacks that MuJoCo calls before init checks the config (nstate).
int config_peek(const mjModel* m, int instance, const char* key, double* out, int max);

// Exactly n numbers into out; absent: out kept, unless required (an
// error). 0, or -1 with a warning that says how many it got.
int config_exact(const mjModel* m, int instance, const char* plugin, const char* key,
                 double* out, int n, int required);

// The words of key, each one of names (nname of them), as their indices into
// out (at most max, none twice); returns how many, or -1 with a warning.
int config_names(const mjModel* m, int instance, const char* plugin, const char* key,
                 const char** names, int nname, int* out, int max);

// The index of key's text among names; fallback when absent, -1 with a
// warning listing the allowed names when it is none of them.
int config_choice(const mjModel* m, int instance, const char* plugin, const char* key,
                  const char** names, int nname, int fallback);

// An "on"/"off" attribute: 1 on, 0 off or absent, -1 (with a warning) if neither.
int config_switch(const mjModel* m, int instance, const char* plugin, const char* key);

// -1 (with a warning: config 'key' why) if any of the n keys is given, else 0.
int config_refuse(const mjModel* m, int instance, const char* plugin,
                  const char* const* keys, int n, const char* why);

// names joined by ", " into out (size bytes, truncated to fit).
void config_join(char* out, size_t size, const char** names, int nname);

#endif  // PAPILIO_COMMON_CONFIG_H_
