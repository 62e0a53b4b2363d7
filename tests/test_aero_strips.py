"""papilio.aero's strips (config elements = strips) against the numpy twin, the
panels, analytic plates, and the refusals."""

import math

import mujoco
import numpy as np
import pytest

from papilio.config import schema as config
from papilio.physics import aero, aero_reference, strips, wings
from papilio.physics import model as butterfly_model

RHO, G = 1.28, 9.81
QS = '<config key="model" value="quasisteady"/>'
CHORD, SPAN = 0.04, 0.12
SPAN_PLATE = f'<geom type="box" size="{CHORD / 2} {SPAN / 2} 0.0005" mass="{{mass}}"/>'
"""A plate whose chord lies along x and whose longer side, its span, along y."""
SHEET_ASSET = f"""<asset><mesh name="sheet" inertia="shell"
  vertex="-{CHORD / 2} -{SPAN / 2} 0  {CHORD / 2} -{SPAN / 2} 0  {CHORD / 2} {SPAN / 2} 0
          -{CHORD / 2} {SPAN / 2} 0  0 0 0"
  face="0 1 4  1 2 4  2 3 4  3 0 4"/></asset>"""
SHEET_MESH = '<geom type="mesh" mesh="sheet" mass="{mass}" contype="0" conaffinity="0"/>'


def strips_config(n: int = 12, extra: str = "") -> str:
    return (QS + '<config key="elements" value="strips"/>'
            f'<config key="strips" value="{n}"/>' + extra)


def plate_xml(geom: str, config: str, pose: str = "", joint: str = "<freejoint/>",
              mass: float = 1e-3, asset: str = "") -> str:
    return f"""
<mujoco>
  <option timestep="1e-3" gravity="0 0 -{G}"/>
  <extension><plugin plugin="papilio.aero"><instance name="air">{config}</instance>
  </plugin></extension>
  {asset}
  <worldbody>
    <body name="plate" {pose}>{joint}{geom.format(mass=mass)}<plugin instance="air"/></body>
  </worldbody>
</mujoco>"""


def _forward(xml: str, qvel=None) -> tuple[mujoco.MjModel, mujoco.MjData]:
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    if qvel is not None:
        data.qvel[:] = qvel
    mujoco.mj_forward(model, data)
    return model, data


def _random_states(model, data, seed, count):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        data.qpos[:] = model.qpos0
        data.qpos[3:7] = rng.normal(size=4)
        data.qpos[3:7] /= np.linalg.norm(data.qpos[3:7])
        data.qpos[7:] = rng.uniform(-1.2, 1.2, size=model.nq - 7)
        data.qvel[:] = rng.normal(scale=[2, 2, 2, 30, 30, 30, 80, 10, 80, 10])
        yield


def test_the_plugins_strips_match_the_numpy_twin_on_the_butterfly():
    """Random states of the butterfly with strips and the rotational force: every
    strip's force and the generalized force. The twin cuts the wing by integrating
    its chord over the span, about the axis that data.xaxis gives; the plugin
    clips triangles about the joint's axis in the body frame. MuJoCo's geom_xmat of
    a wing differs from its geom_quat by 8e-9, whence 1e-7."""
    params = aero.AeroParams(model="quasisteady", rotational=True, elements="strips",
                             strips=20)
    model = butterfly_model.build(aero_params=params).model
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    table = aero_reference.panel_table(model)
    cut = aero_reference.strip_table(model, data, 20)
    assert len(cut.area) == 40
    for _ in _random_states(model, data, seed=5, count=10):
        panels = aero.panel_forces(model, data)
        reference = aero_reference.forces(model, data, table, force_model="quasisteady",
                                          rotational=True, strips=cut)
        scale = np.abs(reference.force).max()
        for term in ("force", "rotational"):
            np.testing.assert_allclose(getattr(panels, term), getattr(reference, term),
                                       rtol=0, atol=1e-7 * scale)
        np.testing.assert_allclose(panels.velocity, reference.velocity, rtol=0,
                                   atol=1e-7 * np.abs(reference.velocity).max())
        np.testing.assert_allclose(data.qfrc_passive - data.qfrc_damper, reference.qfrc,
                                   rtol=0, atol=1e-7 * np.abs(reference.qfrc).max())
        assert np.abs(panels.rotational).max() > 1e-3 * scale


def test_the_strips_added_mass_matches_the_twin():
    """The lagged added mass with each strip's own chord, on a hinged plate: the twin
    takes each strip's dv_n/dt as the difference of its centroid's normal speed
    between two states dt apart."""
    xml = plate_xml(SPAN_PLATE, strips_config(6, '<config key="added_mass" value="on"/>'
                                                 '<config key="rotational" value="on"/>'
                                                 '<config key="wind" value="1.5 0 0.3"/>'),
                    pose='euler="0 20 0"', joint='<joint type="hinge" axis="0 1 0"'
                                                 f' pos="-{CHORD / 4} 0 0"/>')
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    table = aero_reference.panel_table(model)
    dt = 1e-4
    data.qvel[0] = 3.0
    mujoco.mj_forward(model, data)  # the plugin stores this state's velocities
    cut = aero_reference.strip_table(model, data, 6)
    normal_speed = lambda r: np.einsum("ni,ni->n", r.velocity, r.normal)  # noqa: E731
    kw = dict(force_model="quasisteady", wind=(1.5, 0, 0.3), strips=cut)
    before = aero_reference.forces(model, data, table, **kw)
    data.time = dt
    mujoco.mj_integratePos(model, data.qpos, data.qvel, dt)
    data.qvel[0] = 3.5
    panels = aero.panel_forces(model, data)
    after = aero_reference.forces(model, data, table, **kw)
    rate = (normal_speed(after) - normal_speed(before)) / dt
    reference = aero_reference.forces(model, data, table, rotational=True, added_mass=True,
                                      normal_rate=rate, **kw)
    scale = np.abs(reference.force).max()
    for term in ("force", "rotational", "added_mass"):
        np.testing.assert_allclose(getattr(panels, term), getattr(reference, term), rtol=0,
                                   atol=1e-9 * scale)
    assert np.abs(panels.added_mass).max() > 1e-2 * scale


@pytest.mark.parametrize("geom, asset, rtol", [(SPAN_PLATE, "", 1e-12),
                                                (SHEET_MESH, SHEET_ASSET, 1e-7)])
@pytest.mark.parametrize("angle", [1.0, 15.0, 40.0, 75.0, 89.0, -30.0])
def test_strips_and_panels_agree_where_no_air_flows_along_the_span(geom, asset, rtol, angle):
    """A plate at rest in a stream across its span, pitched about the span: the
    strips' and the panels' force and moment are the same (with the rotational
    force on: the plate does not turn), and they are 1/2 rho U^2 S C(a)."""
    speed = 1.7
    extra = f'<config key="wind" value="{speed} 0 0"/><config key="rotational" value="on"/>'
    runs = []
    for config in (QS + extra, strips_config(9, extra)):
        model, data = _forward(plate_xml(geom, config, pose=f'euler="0 {angle!r} 0"',
                                         asset=asset))
        runs.append(data.qfrc_passive.copy())
    np.testing.assert_allclose(runs[1], runs[0], rtol=0, atol=rtol * np.abs(runs[0]).max())
    q = 0.5 * RHO * speed**2 * CHORD * SPAN
    a = abs(angle)
    lift = float(aero_reference.lift_coefficient(a)) * math.copysign(1.0, angle)
    np.testing.assert_allclose(runs[1][:3], q * np.array(
        [aero_reference.drag_coefficient(a), 0, lift]), rtol=rtol * 10, atol=1e-15)


def test_strips_leave_out_the_air_along_the_span():
    """A plate yawed in a stream: the strips feel only the stream's part U_n across
    the span, at the angle asin(|U . n| / |U_n|), where the panels feel the whole
    stream at a lower angle."""
    speed, pitch, yaw = 2.0, 20.0, 35.0
    extra = f'<config key="wind" value="{speed} 0 0"/>'
    turn = np.zeros(4)
    mujoco.mju_euler2Quat(turn, np.radians([0.0, pitch, yaw]), "xyz")
    pose = f'quat="{" ".join(repr(float(x)) for x in turn)}"'
    model, data = _forward(plate_xml(SPAN_PLATE, strips_config(8, extra), pose=pose))
    cut = aero.panel_forces(model, data)
    panels = aero.panel_forces(*_forward(plate_xml(SPAN_PLATE, QS + extra, pose=pose)))
    air = np.array([speed, 0, 0])
    normal, span = data.xmat[1].reshape(3, 3)[:, 2], data.xmat[1].reshape(3, 3)[:, 1]
    across = air - (air @ span) * span
    assert abs(air @ span) > 0.4 * speed  # a good part of the stream runs along the span
    angle = math.degrees(math.asin(abs(across @ normal) / np.linalg.norm(across)))
    q = 0.5 * RHO * (across @ across) * CHORD * SPAN
    force = cut.force.sum(axis=0)
    drag = force @ across / np.linalg.norm(across)
    np.testing.assert_allclose(drag, q * aero_reference.drag_coefficient(angle), rtol=1e-10)
    np.testing.assert_allclose(np.linalg.norm(force - drag * across / np.linalg.norm(across)),
                               q * aero_reference.lift_coefficient(angle), rtol=1e-10)
    np.testing.assert_allclose(force @ span, 0, atol=1e-15)  # nothing along the span
    assert np.linalg.norm(panels.force.sum(axis=0) - force) > 0.05 * np.linalg.norm(force)


def test_a_falling_plate_with_strips_settles_at_its_terminal_velocity():
    """Face-on, v_t = sqrt(2 m g / (rho S C_D(90 deg)))."""
    mass = 1e-3
    model = mujoco.MjModel.from_xml_string(plate_xml(SPAN_PLATE, strips_config(7), mass=mass))
    data = mujoco.MjData(model)
    mujoco.mj_step(model, data, nstep=3000)
    terminal = math.sqrt(2 * mass * G / (RHO * CHORD * SPAN
                                         * aero_reference.drag_coefficient(90.0)))
    np.testing.assert_allclose(-data.qvel[2], terminal, rtol=1e-6)


@pytest.mark.parametrize("behind", [0.0, 0.25, 0.5, 1.0])
@pytest.mark.parametrize("rate", [5.0, -5.0])
def test_the_rotational_force_turns_about_the_real_axis(behind, rate):
    """A plate hinged across a stream U at x0 chords behind its leading edge and
    turning at w about the hinge: C_rot rho U w c^2 b with Sane & Dickinson 2002's
    theoretical C_rot = pi (3/4 - x0) (crot's pi/2 at the quarter chord); the
    panels take pi/2 wherever the axis is."""
    speed, pitch = 2.0, 25.0
    extra = (f'<config key="wind" value="{speed} 0 0"/><config key="rotational" value="on"/>')
    # the stream runs along +x, so the leading edge is the plate's -x edge
    hinge = f'<joint type="hinge" axis="0 1 0" pos="{(behind - 0.5) * CHORD!r} 0 0"/>'
    model, data = _forward(plate_xml(SPAN_PLATE, strips_config(5, extra),
                                     pose=f'euler="0 {pitch} 0"', joint=hinge), qvel=[rate])
    cut = aero.panel_forces(model, data)
    normal = cut.normal[0]
    translational = (cut.lift + cut.drag).sum(axis=0)
    pushes = np.sign(translational @ normal)
    raises = np.sign(rate * pitch)
    expected = math.pi * (0.75 - behind) * RHO * speed * abs(rate) * CHORD**2 * SPAN
    np.testing.assert_allclose(cut.rotational.sum(axis=0), pushes * raises * expected * normal,
                               rtol=1e-10, atol=1e-15)


def test_strips_cut_the_sheet_into_equal_bands():
    model, data = _forward(plate_xml(SPAN_PLATE, strips_config(6)))
    cut = aero.panel_forces(model, data)
    assert len(cut.area) == 6
    np.testing.assert_allclose(cut.area, CHORD * SPAN / 6, rtol=1e-12)
    np.testing.assert_allclose(np.sort(cut.centroid[:, 1]),
                               (np.arange(6) + 0.5) * SPAN / 6 - SPAN / 2, atol=1e-15)


def test_the_wings_strips_are_the_numpy_strips_of_its_mesh():
    params = aero.AeroParams(model="quasisteady", elements="strips", strips=20)
    built = butterfly_model.build(aero_params=params)
    data = mujoco.MjData(built.model)
    mujoco.mj_forward(built.model, data)
    rows = aero.panel_forces(built.model, data)
    wing = built.model.body("wing_left").id
    vertices, faces = butterfly_model.morphology.wing_mesh(built.butterfly, +1)
    cut = strips.sheet_strips(vertices, faces, np.zeros(3), wings.FEATHER_AXIS, 20)
    mine = rows.body == wing
    np.testing.assert_allclose(rows.area[mine], cut.area, rtol=1e-6)  # float32 vertices
    np.testing.assert_allclose(rows.centroid[mine], cut.centroid + data.xpos[wing], atol=1e-8)
    assert rows.area[mine].sum() == pytest.approx(wings.wing_area_m2(built.butterfly),
                                                  rel=1e-6)


@pytest.mark.parametrize("config, geom, asset, message", [
    (strips_config(), '<geom type="box" size="0.02 0.02 0.02" mass="{mass}"/>', "",
     "config 'elements' is strips, but no body of this instance carries a sheet"),
    ('<config key="elements" value="strips"/>', SPAN_PLATE, "",
     "config 'elements' strips is an element of model quasisteady"),
    (QS + '<config key="elements" value="strip"/>', SPAN_PLATE, "",
     "config 'elements' must be"),
    (strips_config(0), SPAN_PLATE, "", "config 'strips'"),
    (strips_config(), SHEET_MESH, SHEET_ASSET.replace('0 0 0"', '0 0 0.01"'),
     "config 'elements' strips needs flat sheets"),
])
def test_the_plugin_refuses_strips_where_there_is_no_flat_sheet(config, geom, asset, message):
    with pytest.raises(ValueError, match=message):
        model = mujoco.MjModel.from_xml_string(plate_xml(geom, config, asset=asset))
        mujoco.MjData(model)


def test_strips_need_the_quasisteady_model_in_the_config():
    with pytest.raises(config.ConfigError, match="^aero.elements = 'strips' needs aero.model"):
        config.from_dict({"aero": {"elements": "strips"}})
    with pytest.raises(config.ConfigError, match=r"^aero.strips must be an integer in \[1, "):
        config.from_dict({"aero": {"model": "quasisteady", "strips": 0}})
