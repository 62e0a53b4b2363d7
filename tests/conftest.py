"""Shared fixtures: the paper's butterfly, built once per test session."""

import pytest

from papilio.physics import flapping, model


@pytest.fixture(scope="session")
def butterfly():
    return model.build()


@pytest.fixture(scope="session")
def curve():
    return flapping.FlappingCurve.from_params(flapping.FlappingParams())
