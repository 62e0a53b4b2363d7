// The MuJoCo headers this library was compiled against.

#include <mujoco/mujoco.h>

#include "common/papilio.h"

PAPILIO_EXPORT int papilio_header_version(void) { return mjVERSION_HEADER; }
