"""Eq. 4 against MuJoCo's own explicit step of a plate."""

import mujoco
import numpy as np
import pytest

from papilio.physics import stability

RHO, CD = 1.28, 2.2


def one_step_velocity(dt: float, v: float, mass: float, area: float) -> float:
    half = np.sqrt(area) / 2
    model = mujoco.MjModel.from_xml_string(f"""
<mujoco><option timestep="{dt}" gravity="0 0 0" integrator="Euler"/>
  <extension><plugin plugin="papilio.aero"><instance name="air"/></plugin></extension>
  <worldbody><body><freejoint/>
    <geom type="box" size="{half} {half} 1e-5" mass="{mass}"/><plugin instance="air"/>
  </body></worldbody></mujoco>""")
    data = mujoco.MjData(model)
    data.qvel[2] = v
    mujoco.mj_step(model, data)
    return data.qvel[2]


def test_eq4_bound_is_where_explicit_drag_reverses_the_motion():
    mass, area, v = 1e-4, 1e-3, 3.0
    bound = 4 * mass / (RHO * CD * area * v)  # eq. 4 with sigma = mass / area
    assert one_step_velocity(0.9 * bound, v, mass, area) > -v
    assert one_step_velocity(1.1 * bound, v, mass, area) < -v


def test_bounds_of_the_paper_model(butterfly, curve):
    result = stability.bounds(butterfly.butterfly, butterfly.aero, butterfly.servo, curve)
    assert all(b.dt_max_s > 0 for b in result)
    tight = stability.binding(result)
    assert tight.dt_max_s > 1e-4 / 1.2  # the paper's step is stable
    assert tight.dt_max_s == pytest.approx(2 / butterfly.servo.natural_frequency_rad_s)


def test_scaling_keeps_density_and_shape(butterfly):
    big = stability.scaled(butterfly.butterfly, 100)
    assert big.total_mass_kg == pytest.approx(butterfly.butterfly.total_mass_kg * 1e6)
    assert big.wing_length_m == pytest.approx(5.5)
