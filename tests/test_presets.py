"""Presets: every number with its source, applied before a config's own keys."""

import math

import numpy as np
import pytest

from papilio import cli
from papilio.config import schema as config, presets
from papilio.physics import flapping
from papilio.runs import folders as runs


def test_every_preset_names_a_source_for_every_key_and_data_file():
    assert set(presets.names()) >= {"ooe2009", "swallowtail"}
    for name in presets.names():
        layer = presets.overlay(name)  # raises on a key or data file without a source
        sources = presets.sources(name)
        assert {f"{s}.{k}" for s, keys in layer.items() for k in keys} == set(sources)


def test_ooe2009_is_the_papers_defaults():
    assert presets.overlay("ooe2009") == {}
    assert config.from_dict({"preset": "ooe2009"}) == config.RunConfig()


def test_swallowtail_preset_signature():
    run = config.from_dict({"preset": "swallowtail"})
    assert run.preset == "swallowtail"
    assert run.aero.model == "quasisteady"
    assert run.aero.rho_kg_m3 == pytest.approx(101325 / (287.05 * 293.15), rel=1e-3)
    assert run.flapping.keyframes == "flapping_swallowtail.csv"
    curve = flapping.FlappingCurve.from_params(run.flapping)
    low, high = np.degrees(curve.range_rad)
    assert high - low == pytest.approx(103.0)  # Dudley 1990's mean stroke amplitude
    assert run.butterfly.total_mass_kg == pytest.approx(0.319e-3)
    assert run.flight.initial_velocity_m_s == (1.5, 0.0, 0.0)
    assert run.flight.initial_pitch_rad == 0.0


def test_a_config_overrides_the_preset_and_a_preset_starts_afresh():
    run = config.from_dict({"preset": "swallowtail", "flapping": {"frequency_hz": 12.0},
                            "butterfly": {"wing_rings": 3}})
    assert run.flapping.frequency_hz == 12.0 and run.butterfly.wing_rings == 3
    assert run.aero.model == "quasisteady"  # the preset's, kept
    # switching preset leaves nothing of the other one behind
    assert config.from_dict({"preset": "ooe2009"}, run) == config.RunConfig()


def test_a_run_config_of_a_preset_reloads_to_itself(tmp_path):
    run = config.from_dict({"preset": "swallowtail", "flight": {"duration_s": 2.0}})
    path = tmp_path / "config.toml"
    path.write_text(config.dumps(run))
    assert config.load(path) == run


def test_preset_with_a_config_file_is_refused(tmp_path, capsys):
    path = tmp_path / "run.toml"
    path.write_text('preset = "swallowtail"\n')
    code = cli.main(["fly", "--config", str(path), "--preset", "ooe2009", "--out",
                     str(tmp_path / "run")])
    assert code == 2 and "--preset" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_a_key_without_a_source_is_refused_with_its_name():
    table = {"flapping": {"frequency_hz": 11.0}, "sources": {}}
    with pytest.raises(presets.PresetError, match=r"flapping.frequency_hz has no source"):
        presets.check(table, "mine")
    with pytest.raises(presets.PresetError, match=r"\[sources\] names aero.cd, which it does"):
        presets.check({"sources": {"aero.cd": "a book"}}, "mine")


def test_a_data_file_without_a_source_line_is_refused(tmp_path):
    curve = tmp_path / "curve.csv"
    curve.write_text("# a curve\nphase,angle_deg\n0,10\n0.5,-10\n")
    table = {"flapping": {"keyframes": str(curve)},
             "sources": {"flapping.keyframes": "see the file"}}
    with pytest.raises(presets.PresetError, match="has no '# Source:' or '# Provenance:' line"):
        presets.check(table, "mine")
    curve.write_text("# Source: measured by hand\nphase,angle_deg\n0,10\n0.5,-10\n")
    presets.check(table, "mine")


def test_an_unknown_preset_lists_the_known_ones(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("preset = 'monarch'\n")
    assert cli.main(["fly", "--config", str(bad), "--out", str(tmp_path / "run")]) == 2
    error = capsys.readouterr().err
    assert "unknown preset 'monarch'" in error and "ooe2009, swallowtail" in error


def test_fly_with_the_swallowtail_preset(tmp_path):
    out = tmp_path / "run"
    assert cli.main(["fly", "--preset", "swallowtail", "--duration", "0.1", "--quiet",
                     "--out", str(out)]) == 0
    run = config.load(out / runs.CONFIG)
    assert run.preset == "swallowtail" and run.aero.model == "quasisteady"
    assert run.flight.initial_velocity_m_s[0] == 1.5
    assert math.isclose(run.flapping.frequency_hz, 10.0)


@pytest.mark.parametrize("fast", [False, True])
def test_the_swallowtail_flaps_symmetrically_to_rounding(fast):
    """Level at 1.5 m/s its wings start edge-on to the flow. Flapping alone, both sides
    move as mirror images to rounding over the first millisecond (before C_L was blended
    to zero at zero incidence, the flight drifted sideways by 2.2e-8 m in it, fast mode).
    Later the flight's roll grows the rounding, as in ooe2009: about 1e-10 m by 20 ms."""
    from papilio.config import factory
    from papilio.config import fast as fast_mode
    run = config.from_dict({"preset": "swallowtail", "flight": {"duration_s": 1e-3}})
    if fast:
        run = fast_mode.apply(run)
    butterfly, curve = factory.build(run)
    record = factory.flights_of(run, butterfly, curve).run(1)
    bound = 1e-14 if fast else 1e-11  # the paper's dt: 4.8e-12 m (ooe2009's 1.2e-12)
    assert np.abs(record.com_m[0, :, 1]).max() < bound
    assert np.abs(record.feather_rad[0, :, 0] - record.feather_rad[0, :, 1]).max() < 1e-12
    assert np.abs(record.flap_rad[0, :, 0] - record.flap_rad[0, :, 1]).max() < 1e-12
