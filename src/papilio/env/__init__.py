"""Gymnasium environments: papilio's butterfly behind the env API, for any learner."""

from __future__ import annotations

import gymnasium

from papilio.env.rendering import (MARKER_M, VIEWER_FPS, Frames, add_course, has_display,
                                   quiet_mujoco)
from papilio.env.single import ButterflyEnv
from papilio.env.spec import (ACTIONS, COURSE_POINTS, DEFAULT_DURATION_S, ENVS, INFO_KEYS,
                              OBSERVATION_BOUNDS, REASONS, RESET_OPTIONS, STEP_LIMIT,
                              STROKE_RATES, TIME_ROUNDING_S, EnvError, checked_actions,
                              episode_steps, run_config_for)
from papilio.env.vector import ButterflyVectorEnv
from papilio.flight.params import FlightParams

__all__ = ["ACTIONS", "COURSE_POINTS", "DEFAULT_DURATION_S", "ENVS", "INFO_KEYS", "MARKER_M",
           "OBSERVATION_BOUNDS", "REASONS", "RESET_OPTIONS", "STEP_LIMIT", "STROKE_RATES",
           "TIME_ROUNDING_S", "VIEWER_FPS", "ButterflyEnv", "ButterflyVectorEnv", "EnvError", "Frames",
           "add_course", "checked_actions", "episode_steps", "has_display", "quiet_mujoco",
           "register", "run_config_for"]


def register() -> None:
    """Register ENVS with gymnasium (done when papilio.env is imported)."""
    for env_id, task in ENVS.items():
        if env_id not in gymnasium.registry:
            steps = episode_steps(FlightParams(duration_s=DEFAULT_DURATION_S))
            gymnasium.register(env_id, entry_point=ButterflyEnv, kwargs={"task": task},
                               vector_entry_point=ButterflyVectorEnv, max_episode_steps=steps)


register()
