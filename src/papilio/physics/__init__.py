"""The butterfly and the air: morphology, the flapping drive, the MuJoCo model, aerodynamics, wind and time-step stability."""
