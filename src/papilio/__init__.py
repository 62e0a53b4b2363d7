"""papilio: a physics-based butterfly flight simulator.

Rigid bodies in MuJoCo, eq. 1 of Ooe et al. on every panel of the wings and the
body (the compiled ``papilio.aero`` plugin), wings driven by a flapping curve.
SI units throughout: m, kg, s, rad; degrees only where people read them.

This module stays light on purpose: MuJoCo imports ``papilio._native`` through
its ``mujoco.plugins`` entry point while it is itself being imported.
"""

import os
import sys

__version__ = "0.1.0"

# Offscreen rendering on a machine without a display: MuJoCo reads MUJOCO_GL
# when it is first imported, so papilio sets its default (EGL) here, before
# any papilio module imports mujoco. An explicit MUJOCO_GL always wins.
if sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")
