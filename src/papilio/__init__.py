"""papilio: a physics-based butterfly flight simulator.

Rigid bodies in MuJoCo, eq. 1 of Ooe et al. on every panel of the wings and the
body (the compiled ``papilio.aero`` plugin), wings driven by a flapping curve.
SI units throughout: m, kg, s, rad; degrees only where people read them.

This module stays light on purpose: MuJoCo imports ``papilio._native`` through
its ``mujoco.plugins`` entry point while it is itself being imported.
"""

__version__ = "0.1.0"
