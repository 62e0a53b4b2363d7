"""The flapping curve: interpolation, periodicity, derivatives, calibration."""

import math

import numpy as np
import pytest

from papilio.flight import analysis
from papilio.physics import flapping


def test_default_curve_spans_the_papers_range(curve):
    lo, hi = curve.range_rad
    assert math.degrees(lo) == pytest.approx(-75) and math.degrees(hi) == pytest.approx(90)
    time = np.linspace(0, curve.period_s, 5001)
    angle = np.degrees(curve.angle(time))
    assert angle.min() >= -75 - 1e-9 and angle.max() <= 90 + 1e-9
    assert curve.frequency_hz == 10.0


def test_curve_passes_through_its_keyframes(curve):
    np.testing.assert_allclose(curve.angle(curve.phase / curve.frequency_hz), curve.angle_rad,
                               atol=1e-12)


def test_curve_is_periodic_and_smooth(curve):
    period = curve.period_s
    for t in (0.0, 0.013, 0.0731):
        assert curve.angle(t + period) == pytest.approx(curve.angle(t), abs=1e-12)
    eps = 1e-9  # across the wrap: angle and rate are continuous
    assert curve.angle(period - eps) == pytest.approx(curve.angle(period + eps), abs=1e-6)
    assert curve.rate(period - eps) == pytest.approx(curve.rate(period + eps), rel=1e-5, abs=1e-4)


def test_derivatives_agree_with_finite_differences(curve):
    # between keyframes: the acceleration of a piecewise cubic jumps at them
    phase = np.concatenate([curve.phase, [1.0]])
    inside = (phase[:-1, None] + np.diff(phase)[:, None] * np.array([0.25, 0.5, 0.75])).ravel()
    time = np.concatenate([inside, inside + 1]) / curve.frequency_hz
    h = 1e-6
    numeric_rate = (curve.angle(time + h) - curve.angle(time - h)) / (2 * h)
    np.testing.assert_allclose(curve.rate(time), numeric_rate, rtol=1e-6, atol=1e-4)
    numeric_acc = (curve.rate(time + h) - curve.rate(time - h)) / (2 * h)
    np.testing.assert_allclose(curve.acceleration(time), numeric_acc, rtol=1e-4, atol=1e-2)


def test_flapping_state_follows_the_stroke(curve):
    # the downstroke takes 37.5 % of the wingbeat, starting at phase 0
    assert curve.state(0.2 * curve.period_s) == -1
    assert curve.state(0.6 * curve.period_s) == 1


def test_default_curve_supports_the_weight_with_the_body_held(butterfly, curve):
    """The paper's calibration: mean vertical force over a wingbeat ~ the weight."""
    _, force = analysis.held_body_lift(butterfly, curve)
    weight = analysis.weight_n(butterfly)
    assert weight == pytest.approx(3.13e-3, rel=1e-3)
    assert force.mean() == pytest.approx(weight, rel=0.02)


def test_symmetric_strokes_give_almost_no_lift(butterfly):
    phase, angle = flapping.stroke_keyframes(0.5, math.radians(-75), math.radians(90))
    symmetric = flapping.FlappingCurve(phase, angle, 10.0)
    _, force = analysis.held_body_lift(butterfly, symmetric)
    assert abs(force.mean()) < 0.02 * analysis.weight_n(butterfly)


@pytest.mark.parametrize("text, message", [
    ("phase,angle_deg\n0.0,10\n0.5,20\n", "at least 3"),
    ("phase,angle_deg\n0.0,10\n0.6,20\n0.5,0\n", "increase strictly"),
    ("phase,angle\n0.0,10\n0.3,20\n0.6,0\n", "phase,angle_deg"),
    ("phase,angle_deg\n0.0,10\n0.3,abc\n0.6,0\n", "could not convert"),
])
def test_bad_keyframe_files_name_the_problem(tmp_path, text, message):
    path = tmp_path / "curve.csv"
    path.write_text(text)
    with pytest.raises(flapping.FlappingError, match=message):
        flapping.FlappingCurve.from_csv(str(path), 10.0)


def test_missing_keyframe_file_is_reported(tmp_path):
    with pytest.raises(flapping.FlappingError, match="cannot read"):
        flapping.FlappingCurve.from_csv(str(tmp_path / "absent.csv"), 10.0)


def test_curve_outside_the_joint_range_is_refused(curve):
    with pytest.raises(flapping.FlappingError, match="flap_range_deg"):
        curve.check_within((math.radians(-60), math.radians(90)))
