// Registers papilio's two MuJoCo engine plugins, papilio.aero and papilio.drive,
// when the library is loaded (MuJoCo's plugin-library convention).

#include <mujoco/mujoco.h>

#include "common/papilio.h"

mjPLUGIN_LIB_INIT(papilio_plugins) {
  aero_register();
  drive_register();
}
