"""engine_timer: papilio's flights step without the mujoco package's timer."""

import mujoco
import numpy as np
import pytest
from mujoco import rollout

from papilio.compiled import drive
from papilio.config import schema as config
from papilio.config import factory
from papilio.flight.flights import Flights
from papilio.flight.record import DISCARD
from papilio.physics import engine_timer


def _step_time(data: mujoco.MjData) -> float:
    return float(data.timer[mujoco.mjtTimer.mjTIMER_STEP].duration)


def test_the_package_installs_a_timer_and_off_takes_it_away_for_the_block():
    assert engine_timer.installed(), "the mujoco package no longer installs its timer"
    m = mujoco.MjModel.from_xml_string("<mujoco><worldbody><body><freejoint/>"
                                       "<geom size='0.1'/></body></worldbody></mujoco>")
    data = mujoco.MjData(m)
    mujoco.mj_step(m, data)
    timed = _step_time(data)
    assert timed > 0
    with engine_timer.off():
        assert not engine_timer.installed()
        with engine_timer.off():  # nested: still off, and back only at the outer end
            mujoco.mj_step(m, data)
        assert not engine_timer.installed()
        mujoco.mj_step(m, data)
        assert _step_time(data) == timed  # the steps inside are not timed
    assert engine_timer.installed()
    mujoco.mj_step(m, data)
    assert _step_time(data) > timed


def test_off_comes_back_after_an_error():
    with pytest.raises(RuntimeError):
        with engine_timer.off():
            raise RuntimeError("inside")
    assert engine_timer.installed()


def test_a_timer_that_the_user_set_stays():
    calls = []

    def clock():
        calls.append(1)
        return float(len(calls))

    mujoco.set_mjcb_time(clock)
    try:
        with engine_timer.off():
            assert engine_timer.installed()
            m = mujoco.MjModel.from_xml_string("<mujoco/>")
            mujoco.mj_step(m, mujoco.MjData(m))
        assert calls
    finally:
        mujoco.set_mjcb_time(None)
    assert engine_timer.installed()  # None puts the package's default back


def test_a_flight_is_the_same_to_the_bit_with_or_without_the_timer():
    run_config = config.from_dict({"flight": {"duration_s": 0.05}})
    butterfly, curve = factory.build(run_config)
    flights = Flights(butterfly, curve, run_config.flight, nthread=1)
    m, data = butterfly.model, mujoco.MjData(butterfly.model)
    state, control = flights.rollout_inputs()
    timed, _ = rollout.rollout(m, data, state[None], control)
    with engine_timer.off():
        untimed, _ = rollout.rollout(m, data, state[None], control)
    assert np.array_equal(timed, untimed)


def test_papilio_runs_leave_the_timer_as_they_found_it():
    run_config = config.from_dict({"flight": {"duration_s": 0.01}})
    butterfly, curve = factory.build(run_config)
    flights = Flights(butterfly, curve, run_config.flight, nthread=1)
    flights.run(1, sink=DISCARD)
    assert engine_timer.installed()
    drive.CompiledFlights(flights, None, nthread=1).run(n=1)
    assert engine_timer.installed()


def test_off_leaves_everything_alone_where_libmujoco_cannot_be_reached(monkeypatch):
    def missing():
        raise ImportError("no libmujoco here")

    monkeypatch.setattr(engine_timer, "_slot", None)
    monkeypatch.setattr(engine_timer, "_no_slot", False)
    monkeypatch.setattr(engine_timer._native, "_libmujoco_path", missing)
    with engine_timer.off():  # no error: the flights just run timed
        m = mujoco.MjModel.from_xml_string("<mujoco/>")
        data = mujoco.MjData(m)
        mujoco.mj_step(m, data)
    assert data.timer[mujoco.mjtTimer.mjTIMER_STEP].duration > 0
    assert engine_timer._no_slot
