"""papilio.aero against a numpy reference, analytic cases and MuJoCo's fluid model."""

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from papilio.physics import aero, aero_reference, wings

RHO, CD, G = 1.28, 2.2, 9.81


def plate_xml(geom: str, mass: float = 1e-3, config: str = "", extra: str = "",
              pose: str = "") -> str:
    return f"""
<mujoco>
  <option timestep="1e-3" gravity="0 0 -{G}"/>
  <extension><plugin plugin="papilio.aero"><instance name="air">{config}</instance>
  </plugin></extension>
  {extra}
  <worldbody>
    <body name="plate" {pose}><freejoint/>{geom.format(mass=mass)}<plugin instance="air"/></body>
  </worldbody>
</mujoco>"""


BOX_PLATE = '<geom type="box" size="0.05 0.04 0.0005" mass="{mass}"/>'
SHEET_MESH = """<geom type="mesh" mesh="sheet" mass="{mass}" contype="0" conaffinity="0"/>"""
SHEET_ASSET = """<asset><mesh name="sheet" inertia="shell"
  vertex="-0.05 -0.04 0  0.05 -0.04 0  0.05 0.04 0  -0.05 0.04 0  0 0 0"
  face="0 1 4  1 2 4  2 3 4  3 0 4"/></asset>"""
CUBE = '<geom type="box" size="0.02 0.02 0.02" mass="{mass}"/>'
PLATE_AREA = 4 * 0.05 * 0.04


def _random_states(model, data, seed, count=25):
    """Set data to count random states of the butterfly (any pose, fast motion)."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        data.qpos[:] = model.qpos0
        data.qpos[3:7] = rng.normal(size=4)
        data.qpos[3:7] /= np.linalg.norm(data.qpos[3:7])
        data.qpos[7:] = rng.uniform(-1.2, 1.2, size=model.nq - 7)
        data.qvel[:] = rng.normal(scale=[2, 2, 2, 30, 30, 30, 80, 10, 80, 10])
        yield


@pytest.mark.parametrize("force_model", ["eq1", "quasisteady"])
def test_plugin_matches_numpy_reference_on_random_states(force_model):
    from papilio.physics import model as butterfly_model
    butterfly = butterfly_model.build(aero_params=aero.AeroParams(model=force_model))
    model = butterfly.model
    data = mujoco.MjData(model)
    table = aero_reference.panel_table(model)
    # the plugin tabulates C_L and C_D (within 2e-12 of the formulas)
    tolerance = 1e-12 if force_model == "eq1" else 1e-11
    for _ in _random_states(model, data, seed=7):
        panels = aero.panel_forces(model, data)  # runs mj_forward
        reference = aero_reference.forces(model, data, table, force_model=force_model)
        scale = np.abs(reference.qfrc).max()
        aerodynamic = data.qfrc_passive - data.qfrc_damper  # the servos' damping is joint damping
        np.testing.assert_allclose(aerodynamic, reference.qfrc, rtol=0, atol=tolerance * scale)
        force_scale = np.abs(reference.force).max()
        np.testing.assert_allclose(panels.force, reference.force, rtol=0,
                                   atol=tolerance * force_scale)
        # lift across each panel's velocity, drag along it
        speed = np.linalg.norm(panels.velocity, axis=1)
        unit = panels.velocity / np.where(speed > 0, speed, 1)[:, None]
        np.testing.assert_allclose(np.einsum("ni,ni->n", panels.lift, unit), 0,
                                   atol=1e-12 * force_scale)
        np.testing.assert_allclose(np.cross(panels.drag, unit), 0, atol=1e-12 * force_scale)
        np.testing.assert_allclose(panels.centroid, reference.centroid, atol=1e-15)
        np.testing.assert_allclose(panels.velocity, reference.velocity,
                                   atol=1e-12 * np.abs(reference.velocity).max())
    if force_model == "quasisteady":
        assert np.abs(panels.lift[panels.two_sided]).max() > 0  # the wings feel lift


def test_panel_table_matches_reference(butterfly):
    model = butterfly.model
    data = mujoco.MjData(model)
    panels = aero.panel_forces(model, data)
    table = aero_reference.panel_table(model)
    np.testing.assert_array_equal(panels.body, table.body)
    np.testing.assert_array_equal(panels.geom, table.geom)
    np.testing.assert_array_equal(panels.two_sided, table.two_sided)
    np.testing.assert_allclose(panels.area, table.area, rtol=1e-12)


@pytest.mark.parametrize("geom, extra", [(BOX_PLATE, ""), (SHEET_MESH, SHEET_ASSET)])
def test_falling_plate_reaches_terminal_velocity(geom, extra):
    mass = 1e-3
    model = mujoco.MjModel.from_xml_string(plate_xml(geom, mass, extra=extra))
    data = mujoco.MjData(model)
    for _ in range(20000):
        mujoco.mj_step(model, data)
    expected = math.sqrt(2 * mass * G / (RHO * CD * PLATE_AREA))
    assert data.qvel[2] == pytest.approx(-expected, rel=1e-6)
    np.testing.assert_allclose(data.qvel[[0, 1, 3, 4, 5]], 0, atol=1e-9)


def test_drag_of_a_plate_at_a_known_speed_acts_along_its_normal():
    model = mujoco.MjModel.from_xml_string(plate_xml(BOX_PLATE, pose='euler="0 0.3 0"'))
    data = mujoco.MjData(model)
    velocity = np.array([0.7, -0.2, 1.5])
    data.qvel[:3] = velocity
    panels = aero.panel_forces(model, data)
    normal = data.xmat[1].reshape(3, 3)[:, 2]
    v_n = velocity @ normal
    expected = -0.5 * RHO * CD * PLATE_AREA * abs(v_n) * v_n * normal
    np.testing.assert_allclose(panels.force[0], expected, rtol=1e-12)
    np.testing.assert_allclose(data.qfrc_passive[:3], expected, rtol=1e-12)


def test_closed_cube_feels_its_windward_face_only():
    model = mujoco.MjModel.from_xml_string(plate_xml(CUBE))
    data = mujoco.MjData(model)
    data.qvel[0] = 2.0
    panels = aero.panel_forces(model, data)
    assert not panels.two_sided.any() and len(panels.area) == 6
    face = 0.04 * 0.04
    np.testing.assert_allclose(data.qfrc_passive[:3], [-0.5 * RHO * CD * face * 4.0, 0, 0],
                               rtol=1e-12)
    assert np.count_nonzero(np.abs(panels.force).sum(axis=1)) == 1


def test_closed_slab_and_open_sheet_feel_the_same_force():
    slab = '<geom type="box" size="0.05 0.04 0.01" mass="{mass}"/>'  # thick: 6 one-sided faces
    sheet = '<geom type="box" size="0.05 0.04 0.0005" mass="{mass}"/>'  # thin: one plate
    results = []
    for geom in (slab, sheet):
        model = mujoco.MjModel.from_xml_string(plate_xml(geom))
        data = mujoco.MjData(model)
        data.qvel[:3] = [0, 0, -1.3]
        mujoco.mj_forward(model, data)
        results.append(data.qfrc_passive[:3].copy())
    np.testing.assert_allclose(results[0], results[1], rtol=1e-12)


@pytest.mark.parametrize("model_config", ["", '<config key="model" value="quasisteady"/>'])
def test_wind_is_relative_motion(model_config):
    still = mujoco.MjModel.from_xml_string(plate_xml(BOX_PLATE, pose='euler="0.2 0.4 0"',
                                                     config=model_config))
    windy = mujoco.MjModel.from_xml_string(plate_xml(
        BOX_PLATE, pose='euler="0.2 0.4 0"',
        config=model_config + '<config key="wind" value="-1 0.5 -2"/>'))
    moving, resting = mujoco.MjData(still), mujoco.MjData(windy)
    moving.qvel[:3] = [1, -0.5, 2]
    mujoco.mj_forward(still, moving)
    mujoco.mj_forward(windy, resting)
    np.testing.assert_allclose(moving.qfrc_passive, resting.qfrc_passive, rtol=1e-12)
    assert np.abs(moving.qfrc_passive).max() > 0


def test_config_rho_and_cd_scale_the_force():
    base = mujoco.MjModel.from_xml_string(plate_xml(BOX_PLATE))
    scaled = mujoco.MjModel.from_xml_string(plate_xml(
        BOX_PLATE, config='<config key="rho" value="2.56"/><config key="cd" value="1.1"/>'))
    forces = []
    for model in (base, scaled):
        data = mujoco.MjData(model)
        data.qvel[2] = -1
        mujoco.mj_forward(model, data)
        forces.append(data.qfrc_passive[2])
    assert forces[1] == pytest.approx(forces[0], rel=1e-14)


@pytest.mark.parametrize("config", ['<config key="cd" value="fast"/>',
                                    '<config key="rho" value="-1"/>',
                                    '<config key="wind" value="1 2"/>',
                                    '<config key="model" value="vortex"/>',
                                    '<config key="lift" value="0.2 nan 2 7"/>',
                                    '<config key="drag" value="1 2 3"/>'])
def test_bad_config_is_refused(config):
    with pytest.raises(ValueError, match="plugin"):
        mujoco.MjModel.from_xml_string(plate_xml(BOX_PLATE, config=config))


def test_matches_mujoco_fluid_model_at_normal_incidence():
    """MuJoCo's ellipsoid model (doc/computation/fluid.rst) drags a geom with
    f = -rho [C_blunt A_proj + C_slender (A_max - A_proj)] |v| v; a flat ellipsoid of
    semi-axes a, b moving along its thin axis has A_proj = A_max = pi a b. Eq. 1 on
    the box plate of the same half-sizes gives 1/2 rho cd 4 a b v^2: the two agree
    for C_blunt = 2 cd / pi."""
    a, b = 0.05, 0.04
    blunt = 2 * CD / math.pi
    mujoco_fluid = mujoco.MjModel.from_xml_string(f"""
<mujoco><option density="{RHO}" viscosity="0" gravity="0 0 0"/>
  <worldbody><body><freejoint/>
    <geom type="box" size="{a} {b} 0.0005" mass="1e-3" fluidshape="ellipsoid"
          fluidcoef="{blunt} 0 0 0 0"/>
  </body></worldbody></mujoco>""")
    papilio_fluid = mujoco.MjModel.from_xml_string(plate_xml(BOX_PLATE))
    results = []
    for model in (mujoco_fluid, papilio_fluid):
        data = mujoco.MjData(model)
        data.qvel[2] = -1.7
        mujoco.mj_forward(model, data)
        results.append(data.qfrc_passive[:3].copy())
    assert results[0][2] > 0
    np.testing.assert_allclose(results[1], results[0], rtol=1e-9, atol=1e-15)


def test_aero_params_validate():
    with pytest.raises(aero.AeroError, match="aero.cd"):
        aero.AeroParams(cd=-1).validate()
    with pytest.raises(aero.AeroError, match="aero.rho_kg_m3"):
        aero.AeroParams(rho_kg_m3=float("nan")).validate()


def test_body_sums_of_the_panel_forces(butterfly):
    model = butterfly.model
    data = mujoco.MjData(model)
    data.qvel[:] = np.random.default_rng(1).normal(scale=[1, 1, 1, 5, 5, 5, 50, 5, 50, 5])
    panels = aero.panel_forces(model, data)
    force = panels.body_force(model.nbody)
    torque = panels.body_torque(data)
    np.testing.assert_allclose(force.sum(axis=0), data.qfrc_passive[:3], rtol=1e-10)
    # per body: the force and torque about its centre of mass, from the panels one by one
    for body in (1, 2, 4):  # body, wing_left, wing_right
        rows = panels.body == body
        np.testing.assert_allclose(force[body], panels.force[rows].sum(axis=0), rtol=1e-12)
        arm = panels.centroid[rows] - data.xipos[body]
        np.testing.assert_allclose(torque[body], np.cross(arm, panels.force[rows]).sum(axis=0),
                                   rtol=1e-12)


# ---------------------------------------------------------------- quasisteady

QS = '<config key="model" value="quasisteady"/>'


def _plate_in_wind(geom, extra, pitch_deg, speed=2.0):
    """A plate pitched by pitch_deg about y, at rest in a stream along +x: the
    force on it (qfrc_passive of its free joint) and its panels."""
    model = mujoco.MjModel.from_xml_string(plate_xml(
        geom, extra=extra, pose=f'euler="0 {pitch_deg!r} 0"',  # MJCF angles are degrees
        config=QS + f'<config key="wind" value="{speed} 0 0"/>'))
    data = mujoco.MjData(model)
    panels = aero.panel_forces(model, data)
    return data.qfrc_passive[:3].copy(), panels


@pytest.mark.parametrize("geom, extra, rtol", [
    (BOX_PLATE, "", 1e-11),  # the plugin tabulates C_L and C_D within 2e-12
    (SHEET_MESH, SHEET_ASSET, 1e-7),  # MuJoCo stores mesh vertices as float32
])
@pytest.mark.parametrize("angle", [1.0, 5.0, 12.5, 25.0, 45.0, 60.0, 75.0, 89.0])
def test_a_plate_in_a_steady_stream_feels_the_configured_coefficients(geom, extra, rtol, angle):
    speed = 2.0
    q = 0.5 * RHO * speed**2 * PLATE_AREA
    for side in (+1, -1):  # the plate pitched nose-down or nose-up: lift changes sign
        # euler about +y by +angle tilts the normal toward +x: the stream hits its top
        force, panels = _plate_in_wind(geom, extra, side * angle, speed)
        lift = aero_reference.lift_coefficient(angle)
        drag = aero_reference.drag_coefficient(angle)
        # the air moves along +x past the plate: drag along +x, lift across it in x-z,
        # pushing the plate away from the side the stream strikes
        expected = q * np.array([drag, 0.0, side * lift])
        np.testing.assert_allclose(force, expected, rtol=rtol, atol=1e-15)
        np.testing.assert_allclose(panels.drag.sum(axis=0), [q * drag, 0, 0], rtol=rtol,
                                   atol=1e-15)
        np.testing.assert_allclose(panels.lift.sum(axis=0), [0, 0, side * q * lift],
                                   rtol=rtol, atol=1e-15)


def test_the_default_coefficients_are_dickinson_lehmann_sane_1999():
    angle = np.array([2.0, 45.0, 90.0])  # above the zero-lift blend
    np.testing.assert_allclose(aero_reference.lift_coefficient(angle),
                               0.225 + 1.58 * np.sin(np.radians(2.13 * angle - 7.20)))
    np.testing.assert_allclose(aero_reference.drag_coefficient(0.0),
                               1.92 - 1.55 * np.cos(np.radians(-9.82)))
    np.testing.assert_allclose(aero_reference.drag_coefficient(angle),
                               1.92 - 1.55 * np.cos(np.radians(2.04 * angle - 9.82)))
    assert aero.AeroParams().lift_coefficients == (0.225, 1.58, 2.13, 7.20)
    assert aero.AeroParams().drag_coefficients == (1.92, 1.55, 2.04, 9.82)
    assert aero.AeroParams().model == "eq1"  # the paper's model stays the default


def test_edge_on_and_face_on_plates_feel_drag_only():
    speed = 2.0
    q = 0.5 * RHO * speed**2 * PLATE_AREA
    for angle in (0.0, 90.0):
        force, _ = _plate_in_wind(BOX_PLATE, "", angle, speed)
        np.testing.assert_allclose(force, [q * aero_reference.drag_coefficient(angle), 0, 0],
                                   rtol=1e-12, atol=1e-12 * q)


def test_configured_coefficients_are_used():
    lift, drag = "0.1 1.2 2.0 0.0", "1.4 1.0 2.0 0.0"  # Wang, Birch & Dickinson 2004's form
    model = mujoco.MjModel.from_xml_string(plate_xml(
        BOX_PLATE, pose='euler="0 30 0"',
        config=QS + f'<config key="wind" value="1 0 0"/><config key="lift" value="{lift}"/>'
                    f'<config key="drag" value="{drag}"/>'))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    q = 0.5 * RHO * PLATE_AREA
    expected_lift = 0.1 + 1.2 * math.sin(math.radians(60))
    expected_drag = 1.4 - math.cos(math.radians(60))
    np.testing.assert_allclose(data.qfrc_passive[:3], [q * expected_drag, 0, q * expected_lift],
                               rtol=1e-12)


def test_quasisteady_keeps_eq1_on_closed_bodies():
    forces = []
    for config in ("", QS):
        model = mujoco.MjModel.from_xml_string(plate_xml(CUBE, config=config))
        data = mujoco.MjData(model)
        data.qvel[:3] = [2.0, 0.3, -0.4]
        mujoco.mj_forward(model, data)
        forces.append(data.qfrc_passive.copy())
    np.testing.assert_array_equal(forces[0], forces[1])


@pytest.mark.parametrize("field, value, message", [
    ("model", "vortex", "aero.model must be one of eq1, quasisteady, got 'vortex'"),
    ("lift_coefficients", (0.2, float("inf"), 2.0, 7.0),
     "aero.lift_coefficients must be a list of 4 finite"),
    ("drag_coefficients", (1.0, 2.0), "aero.drag_coefficients must be a list of 4"),
])
def test_bad_quasisteady_params_name_the_key(field, value, message):
    with pytest.raises(aero.AeroError, match=message.replace("(", r"\(")):
        aero.AeroParams(**{field: value}).validate()


def _mujoco_plate_coefficients(angle_deg, blunt, kutta, speed=1.7):
    """MuJoCo's ellipsoid model on the box plate's ellipsoid at rest in a stream
    along +x, pitched by angle_deg: its force as (C_D, C_L) on the box's area."""
    a, b = 0.05, 0.04
    model = mujoco.MjModel.from_xml_string(f"""
<mujoco><option density="{RHO}" viscosity="0" gravity="0 0 0" wind="{speed} 0 0"/>
  <worldbody><body euler="0 {angle_deg!r} 0"><freejoint/>
    <geom type="box" size="{a} {b} 0.0005" mass="1e-3" fluidshape="ellipsoid"
          fluidcoef="{blunt} 0 0 {kutta} 0"/>
  </body></worldbody></mujoco>""")
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    q = 0.5 * RHO * speed**2 * PLATE_AREA
    return data.qfrc_passive[0] / q, data.qfrc_passive[2] / q


def test_quasisteady_meets_mujoco_fluid_model_face_on_and_differs_off_it():
    """Face-on (a = 90 deg) both are pure drag: MuJoCo's blunt drag
    rho C_blunt pi a b v^2 equals 1/2 rho C_D(90) 4 a b v^2 for C_blunt = 2 C_D(90)/pi.
    Off it they differ by design, as the README's table says: MuJoCo's projected area
    of a flat ellipsoid (doc/computation/fluid.rst) stays pi a b at any incidence but
    near edge-on, so its blunt drag keeps the face-on value, and its Kutta lift
    (C_K = 1) is (pi/4) sin 2a, where the quasisteady plate follows C_D(a) and C_L(a)."""
    drag_90 = aero_reference.drag_coefficient(90.0)
    blunt = 2 * drag_90 / math.pi
    speed = 1.7
    q = 0.5 * RHO * speed**2 * PLATE_AREA
    ours, _ = _plate_in_wind(BOX_PLATE, "", 90.0, speed)
    theirs = np.array(_mujoco_plate_coefficients(90.0, blunt, 0.0, speed))
    np.testing.assert_allclose(ours[[0, 2]] / q, theirs, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(ours[[0, 2]] / q, [drag_90, 0], atol=1e-12)
    for angle in (15.0, 30.0, 45.0, 60.0, 75.0):
        drag, _ = _mujoco_plate_coefficients(angle, blunt, 0.0, speed)
        _, lift = _mujoco_plate_coefficients(angle, 0.0, 1.0, speed)
        assert drag == pytest.approx(drag_90, rel=1e-3)
        assert lift == pytest.approx(math.pi / 4 * math.sin(math.radians(2 * angle)), rel=1e-3)
        assert abs(drag - aero_reference.drag_coefficient(angle)) > 0.1  # they differ


# ---------------------------------------------------------------- rotational force, added mass

ROTATIONAL = QS + '<config key="rotational" value="on"/>'
ADDED_MASS = QS + '<config key="added_mass" value="on"/>'
BOX_CHORD, BOX_SPAN = 2 * 0.04, 2 * 0.05  # the box plate's mean chord: area / longest side
STREAM_PLATE = '<geom type="box" size="0.04 0.05 0.0005" mass="{mass}"/>'
"""A plate whose chord, 0.08 m, lies along a stream in x and its span, 0.1 m, along y."""


def test_rotational_and_added_mass_match_the_reference_on_random_states():
    """Both terms on the butterfly's wings, plugin against the numpy twin: the
    twin takes each panel's dv_n/dt as the backward difference of its own
    normal speeds (from MuJoCo's Jacobians) between two states dt apart."""
    from papilio.physics import model as butterfly_model
    params = aero.AeroParams(model="quasisteady", rotational=True, added_mass=True)
    built = butterfly_model.build(aero_params=params, check_added_mass=False)
    model = built.model
    chord = wings.mean_wing_chord_m(built.butterfly)  # what build gives the plugin
    data = mujoco.MjData(model)
    table = aero_reference.panel_table(model)
    dt, rng = 1e-4, np.random.default_rng(3)
    for _ in _random_states(model, data, seed=11, count=10):
        data.time = 0.0
        mujoco.mj_forward(model, data)  # the plugin stores this state's velocities
        before = aero_reference.forces(model, data, table, force_model="quasisteady")
        # a second state dt later: moved along its velocity, its velocity changed
        data.time = dt
        mujoco.mj_integratePos(model, data.qpos, data.qvel, dt)
        data.qvel[:] += rng.normal(size=model.nv) * [0.2, 0.2, 0.2, 3, 3, 3, 8, 1, 8, 1]
        panels = aero.panel_forces(model, data)
        after = aero_reference.forces(model, data, table, force_model="quasisteady")
        rate = (after.normal_speed - before.normal_speed) / dt
        reference = aero_reference.forces(model, data, table, force_model="quasisteady",
                                          rotational=True, added_mass=True, normal_rate=rate,
                                          chord=chord)
        scale = np.abs(reference.force).max()
        for term in ("force", "rotational", "added_mass"):  # the rate's difference loses
            np.testing.assert_allclose(getattr(panels, term), getattr(reference, term),
                                       rtol=0, atol=1e-9 * scale)  # digits: 1e-9
        np.testing.assert_allclose(data.qfrc_passive - data.qfrc_damper, reference.qfrc,
                                   rtol=0, atol=1e-9 * np.abs(reference.qfrc).max())
        assert np.abs(panels.rotational).max() > 1e-3 * scale
        assert np.abs(panels.added_mass).max() > 1e-3 * scale
        # both act along each panel's normal
        for term in (panels.rotational, panels.added_mass):
            np.testing.assert_allclose(np.cross(term, panels.normal), 0, atol=1e-12 * scale)


@pytest.mark.parametrize("pitch_deg", [10.0, 30.0, -30.0])
@pytest.mark.parametrize("rate", [4.0, -4.0])
def test_a_pitching_plate_feels_sane_dickinson_rotational_force(pitch_deg, rate):
    """A plate of chord c and span b in a stream U, turning at w about its span:
    C_rot rho U w c^2 b along its normal (Sane & Dickinson 2002), on the side of
    the translational normal force when the turn raises the angle of attack."""
    speed = 2.0
    crot = 0.5 * math.pi
    model = mujoco.MjModel.from_xml_string(plate_xml(
        STREAM_PLATE, pose=f'euler="0 {pitch_deg!r} 0"',
        config=ROTATIONAL + f'<config key="wind" value="{speed} 0 0"/>'))
    data = mujoco.MjData(model)
    data.qvel[3:6] = [0, rate, 0]  # about the plate's span (y), the axis across the stream
    panels = aero.panel_forces(model, data)
    normal = panels.normal[0]
    translational = panels.lift[0] + panels.drag[0]
    pushes = np.sign(translational @ normal)  # the side the stream pushes the plate to
    # turning about +y raises the angle of attack when it turns the plate's front face
    # further into the stream: d(angle)/dt = rate * sign(pitch)
    raises = np.sign(rate * pitch_deg)
    expected = crot * RHO * speed * abs(rate) * BOX_CHORD**2 * BOX_SPAN
    np.testing.assert_allclose(panels.rotational[0], pushes * raises * expected * normal,
                               rtol=1e-12, atol=1e-15)


def test_rotation_about_the_flow_gives_no_rotational_force():
    model = mujoco.MjModel.from_xml_string(plate_xml(
        BOX_PLATE, pose='euler="0 20 0"', config=ROTATIONAL + '<config key="wind" value="2 0 0"/>'))
    data = mujoco.MjData(model)
    data.qvel[3:6] = [5.0, 0, 0]  # about the stream's direction
    panels = aero.panel_forces(model, data)
    np.testing.assert_allclose(panels.rotational, 0, atol=1e-18)


def test_a_plate_falling_from_rest_accelerates_with_its_added_mass():
    """A horizontal plate of mass m released from rest in air accelerates at
    (m g - D) / (m + m_a), D = 1/2 rho A C_D(90 deg) v^2 its drag and
    m_a = (pi/4) rho c^2 b (Sane & Dickinson 2001's strip model of a plate of
    chord c and span b)."""
    added = 0.25 * math.pi * RHO * BOX_CHORD**2 * BOX_SPAN
    mass = 2 * added  # the lagged added mass is stable where m_a < m
    model = mujoco.MjModel.from_xml_string(plate_xml(BOX_PLATE, mass=mass, config=ADDED_MASS)
                                           .replace('timestep="1e-3"', 'timestep="1e-5"'))
    data = mujoco.MjData(model)
    mujoco.mj_step(model, data, nstep=100)  # 1 ms: the lag's error halves every step
    for _ in range(5):
        mujoco.mj_step(model, data, nstep=400)
        speed = data.qvel[2]
        drag = 0.5 * RHO * PLATE_AREA * aero_reference.drag_coefficient(90.0) * speed**2
        mujoco.mj_step(model, data)
        rate = (data.qvel[2] - speed) / model.opt.timestep
        np.testing.assert_allclose(rate, -(mass * G - drag) / (mass + added), rtol=1e-4)
    assert data.plugin_state.size == 2 + 12  # time, stored flag, one geom's slot


def test_the_lagged_added_mass_diverges_where_it_exceeds_the_mass():
    """Where m_a > m each step's acceleration error is amplified by m_a / m: a
    plate of mass m_a / 2 released from rest oscillates ever wider."""
    added = 0.25 * math.pi * RHO * BOX_CHORD**2 * BOX_SPAN
    model = mujoco.MjModel.from_xml_string(plate_xml(BOX_PLATE, mass=added / 2,
                                                     config=ADDED_MASS)
                                           .replace('timestep="1e-3"', 'timestep="1e-5"'))
    data = mujoco.MjData(model)
    rates = []
    for _ in range(25):  # before MuJoCo's huge-value check resets it
        before = data.qvel[2]
        mujoco.mj_step(model, data)
        rates.append((data.qvel[2] - before) / model.opt.timestep)
    rates = np.array(rates)
    assert np.all(np.sign(rates[1:]) != np.sign(rates[:-1]))  # it flips every step
    assert abs(rates[-1]) > 1e6 * G  # and grows about twofold each step


def test_without_added_mass_the_plate_falls_at_g():
    model = mujoco.MjModel.from_xml_string(plate_xml(BOX_PLATE, config=QS)
                                           .replace('timestep="1e-3"', 'timestep="1e-5"'))
    data = mujoco.MjData(model)
    mujoco.mj_step(model, data)
    np.testing.assert_allclose(data.qacc[2], -G, rtol=1e-9)
    assert data.plugin_state.size == 0


def test_added_mass_state_follows_time_and_reset():
    """dv_n/dt is a backward difference over the last step: reading the forces
    after every step (mj_forward at the new time) leaves the flight bit for bit
    as it was; an earlier time than the stored one (a new flight) starts afresh."""
    model = mujoco.MjModel.from_xml_string(plate_xml(BOX_PLATE, mass=0.01, config=ADDED_MASS,
                                                     pose='euler="0 20 0"'))
    plain, read = mujoco.MjData(model), mujoco.MjData(model)
    for data in (plain, read):
        data.qvel[:6] = [1.0, 0.0, 0.5, 0.0, 3.0, 0.0]
    for _ in range(20):
        mujoco.mj_step(model, plain)
        mujoco.mj_step(model, read)
        panels = aero.panel_forces(model, read)
    np.testing.assert_array_equal(plain.qpos, read.qpos)
    np.testing.assert_array_equal(plain.qvel, read.qvel)
    assert np.abs(panels.added_mass).max() > 0
    read.time = 0.0  # before the stored time, without a reset
    np.testing.assert_array_equal(aero.panel_forces(model, read).added_mass, 0)
    mujoco.mj_resetData(model, read)
    np.testing.assert_array_equal(read.plugin_state, 0)


@pytest.mark.parametrize("key, value, message", [
    ("rotational", "yes", "config 'rotational' must be on or off"),
    ("added_mass", "1", "config 'added_mass' must be on or off"),
    ("crot", "nan", "config 'crot' must hold 1 finite decimal number"),
    ("crot", "0x1p-3", "config 'crot' must hold 1 finite decimal number"),
    ("chord", "-0.01", "chord must be >= 0 m"),
])
def test_bad_rotational_and_added_mass_config_is_refused(key, value, message):
    with pytest.raises(ValueError, match=message):
        mujoco.MjModel.from_xml_string(plate_xml(
            BOX_PLATE, config=QS + f'<config key="{key}" value="{value}"/>'))


@pytest.mark.parametrize("field, value, message", [
    ("rotational", 1, "aero.rotational must be true or false, got 1"),
    ("rotational_coefficient", float("inf"), "aero.rotational_coefficient must be a finite"),
    ("chord_m", -1.0, "aero.chord_m must be a number >= 0"),
])
def test_bad_rotational_params_name_the_key(field, value, message):
    with pytest.raises(aero.AeroError, match=message):
        aero.AeroParams(model="quasisteady", **{field: value}).validate()


@pytest.mark.parametrize("config, extra, message", [
    ('<config key="added_mass" value="on"/>', "", "terms of model quasisteady"),
    (ADDED_MASS, "", "needs a one-stage integrator"),
])
def test_the_plugin_refuses_added_mass_where_it_cannot_work(config, extra, message):
    xml = plate_xml(BOX_PLATE, config=config)
    if "one-stage" in message:
        xml = xml.replace('timestep="1e-3"', 'timestep="1e-3" integrator="RK4"')
    with pytest.raises(ValueError, match=message):
        model = mujoco.MjModel.from_xml_string(xml)
        mujoco.MjData(model)


def test_rotational_and_added_mass_need_the_quasisteady_model():
    with pytest.raises(aero.AeroError, match="terms of the quasisteady model"):
        aero.AeroParams(model="eq1", added_mass=True).validate()


def test_the_butterflys_added_mass_exceeds_its_wings_mass_and_is_refused():
    """The lagged added mass is unstable where m_a exceeds the mass that carries
    it; the swallowtail's wing carries about twice its own mass of air."""
    from papilio.config import schema as run_config
    from papilio.physics import model as butterfly_model
    config = run_config.from_dict({"preset": "swallowtail"})
    params = dataclasses.replace(config.aero, added_mass=True)
    with pytest.raises(butterfly_model.ModelError, match="added mass of the wing"):
        butterfly_model.build(config.butterfly, aero_params=params)


def test_lift_goes_to_zero_at_zero_incidence_and_is_continuous():
    """Dickinson 1999's formula gives C_L(0) = 0.027; a two-sided sheet's lift changes side
    with v . n, so the plugin blends it to zero below about 1 deg, ending on a knot of its
    table. On an edge-on plate it then gives no lift, on either side of v . n = 0."""
    from papilio.physics import coefficients
    assert coefficients.dickinson_lift(0.0) == pytest.approx(0.02697, abs=1e-5)
    angle = np.linspace(0.0, 3.0, 3001)
    flown = aero_reference.lift_coefficient(angle)
    assert flown[0] == 0.0
    assert np.abs(np.diff(flown)).max() < 1e-4  # no jump: steps of 1e-3 deg
    above = angle >= coefficients.ZERO_LIFT_BLEND_DEG
    np.testing.assert_array_equal(flown[above], coefficients.dickinson_lift(angle[above]))
    np.testing.assert_allclose(coefficients.SETS["dickinson1999"].lift_coefficient(angle),
                               flown, rtol=0, atol=1e-15)
    # a set whose C_L(0) is 0 is left as its formula
    normal = coefficients.SETS["normal_force"]
    np.testing.assert_array_equal(normal.lift_coefficient(angle),
                                  coefficients.dickinson_lift(angle, normal.lift))


@pytest.mark.parametrize("tilt", [1e-15, -1e-15, 0.5, -0.5])
def test_a_plate_almost_edge_on_feels_a_lift_that_shrinks_with_its_angle(tilt):
    """A plate pitched by tilt degrees in a stream: lift q dA C_L(|tilt|) as flown, none
    at a rounding-sized tilt (without the blend: q dA C_L(0), 5.5e-4 N here)."""
    speed = 2.0
    q = 0.5 * RHO * speed**2 * PLATE_AREA
    _, panels = _plate_in_wind(BOX_PLATE, "", tilt, speed)
    lift = np.linalg.norm(panels.lift.sum(axis=0))
    expected = q * float(aero_reference.lift_coefficient(abs(tilt)))
    assert lift == pytest.approx(expected, rel=1e-9, abs=1e-15)
    assert lift < 1e-12 or abs(tilt) > 1e-10
