cmake_minimum_required(VERSION 3.18)
project(papilio_plugins LANGUAGES C)

# One library, libpapilio_plugins, holds papilio's two MuJoCo engine plugins,
# papilio.aero (csrc/aero) and papilio.drive (csrc/drive), registered together
# (csrc/register.c); csrc/README.md says the layout.
#
# The MuJoCo headers come from the mujoco-core wheel that pip installs into the
# build environment (build-system.requires in pyproject.toml). The library does
# not link libmujoco: papilio._native makes the already loaded libmujoco's
# symbols global before it loads the library, so the plugins use exactly the
# MuJoCo of the running process, and Python checks at load that its version matches.
find_package(Python COMPONENTS Interpreter REQUIRED)
execute_process(
  COMMAND "${Python_EXECUTABLE}" -c
    "import importlib.metadata as md, pathlib; print(pathlib.Path(md.distribution('mujoco-core').locate_file('mujoco')).resolve())"
  OUTPUT_VARIABLE MUJOCO_DIR
  OUTPUT_STRIP_TRAILING_WHITESPACE
  COMMAND_ERROR_IS_FATAL ANY)
message(STATUS "MuJoCo: ${MUJOCO_DIR}")

add_library(papilio_plugins MODULE
  csrc/register.c
  csrc/common/config.c
  csrc/common/version.c
  csrc/aero/added_mass.c
  csrc/aero/apply.c
  csrc/aero/config.c
  csrc/aero/eq1.c
  csrc/aero/loops.c
  csrc/aero/momentum.c
  csrc/aero/panels.c
  csrc/aero/plugin.c
  csrc/aero/quasisteady.c
  csrc/aero/rows.c
  csrc/aero/strip_loop.c
  csrc/aero/strips.c
  csrc/aero/wind.c
  csrc/drive/config.c
  csrc/drive/control.c
  csrc/drive/curve.c
  csrc/drive/flight.c
  csrc/drive/network.c
  csrc/drive/plugin.c
  csrc/drive/reward.c)
target_include_directories(papilio_plugins PRIVATE "${MUJOCO_DIR}/include" csrc)
target_link_libraries(papilio_plugins PRIVATE m)
if(APPLE)
  target_link_options(papilio_plugins PRIVATE -undefined dynamic_lookup)
endif()
# -fno-math-errno: sqrt needs no errno branch, so the per-panel loops vectorise;
# -ffp-contract=off: no fused multiply-adds, so that papilio.drive's flapping
# commands have the bits of the Python path's numpy on every CPU
target_compile_options(papilio_plugins PRIVATE -Wall -Wextra -Wno-unused-parameter -fno-math-errno
                       -ffp-contract=off)
set_target_properties(papilio_plugins PROPERTIES
  C_STANDARD 11
  C_VISIBILITY_PRESET hidden
  PREFIX "lib")
install(TARGETS papilio_plugins LIBRARY DESTINATION papilio)
