cmake_minimum_required(VERSION 3.18)
project(papilio_aero LANGUAGES C)

# The MuJoCo headers come from the mujoco-core wheel that pip installs into the
# build environment (build-system.requires in pyproject.toml). The plugin does
# not link libmujoco: papilio._native makes the already loaded libmujoco's
# symbols global before it loads the plugin, so the plugin uses exactly the
# MuJoCo of the running process, and checks at load that its version matches.
find_package(Python COMPONENTS Interpreter REQUIRED)
execute_process(
  COMMAND "${Python_EXECUTABLE}" -c
    "import importlib.metadata as md, pathlib; print(pathlib.Path(md.distribution('mujoco-core').locate_file('mujoco')).resolve())"
  OUTPUT_VARIABLE MUJOCO_DIR
  OUTPUT_STRIP_TRAILING_WHITESPACE
  COMMAND_ERROR_IS_FATAL ANY)
message(STATUS "MuJoCo: ${MUJOCO_DIR}")

add_library(papilio_aero MODULE csrc/aero_plugin.c csrc/drive_plugin.c csrc/wind.c)
target_include_directories(papilio_aero PRIVATE "${MUJOCO_DIR}/include")
target_link_libraries(papilio_aero PRIVATE m)
if(APPLE)
  target_link_options(papilio_aero PRIVATE -undefined dynamic_lookup)
endif()
# -fno-math-errno: sqrt needs no errno branch, so the per-panel loops vectorise;
# -ffp-contract=off: no fused multiply-adds, so that papilio.drive's flapping
# commands have the bits of the Python path's numpy on every CPU
target_compile_options(papilio_aero PRIVATE -Wall -Wextra -Wno-unused-parameter -fno-math-errno
                       -ffp-contract=off)
set_target_properties(papilio_aero PROPERTIES
  C_STANDARD 11
  C_VISIBILITY_PRESET hidden
  PREFIX "lib")
install(TARGETS papilio_aero LIBRARY DESTINATION papilio)
