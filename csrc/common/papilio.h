// What papilio's plugins share: the export macro of the library's C interface
// and each plugin's registration (register.c calls them when the library loads).
#ifndef PAPILIO_COMMON_PAPILIO_H_
#define PAPILIO_COMMON_PAPILIO_H_

#if defined(_WIN32)
#define PAPILIO_EXPORT __declspec(dllexport)
#else
#define PAPILIO_EXPORT __attribute__((visibility("default")))
#endif

// Register papilio.aero (aero/plugin.c) and papilio.drive (drive/plugin.c).
void aero_register(void);
void drive_register(void);

// The MuJoCo version whose headers this library was compiled against (Python
// compares it with the running MuJoCo's before it uses the plugins).
PAPILIO_EXPORT int papilio_header_version(void);

#endif  // PAPILIO_COMMON_PAPILIO_H_
