"""The paper's butterfly: a pinned signature of the compiled model."""

import math

import mujoco
import numpy as np
import pytest

from papilio.physics import aero, model, morphology, wings


def test_preset_carries_the_papers_numbers():
    p = morphology.preset("ooe2009")
    assert p.body_mass_kg == 0.266e-3
    assert p.wing_mass_kg == 0.0265e-3
    assert p.total_mass_kg == pytest.approx(0.319e-3, rel=1e-12)
    assert p.body_mass_kg / (2 * p.wing_mass_kg) == pytest.approx(5.0, rel=0.01)
    assert p.wing_length_m == 0.055
    assert np.degrees(p.flap_range_rad) == pytest.approx([-75, 90])
    assert np.degrees(p.feather_range_rad) == pytest.approx([-5, 20])
    assert aero.AeroParams().rho_kg_m3 == 1.28 and aero.AeroParams().cd == 2.2


def test_model_signature(butterfly):
    m = butterfly.model
    names = [m.body(i).name for i in range(m.nbody)]
    # the *_pattern and *_look bodies carry the look (papilio.physics.looks), welded to
    # the wings and the body, without mass or panels
    assert names == ["world", "body", "wing_left", "wing_left_pattern", "wing_right",
                     "wing_right_pattern", "body_look", "abdomen_look"]
    np.testing.assert_allclose(m.body_mass[1:], [0.266e-3, 0.0265e-3, 0, 0.0265e-3, 0, 0, 0],
                               rtol=1e-12)
    looks = [3, 5, 6, 7]
    assert m.body_jntnum[looks].tolist() == [0] * 4 and m.body_plugin[looks].tolist() == [-1] * 4
    assert set(m.geom_group[m.body_plugin[m.geom_bodyid] >= 0]) == {model.GEOM_GROUP_PHYSICS}
    assert m.body_subtreemass[1] == pytest.approx(0.319e-3, rel=1e-12)
    assert (m.nq, m.nv, m.nu) == (11, 10, 4)
    for joint, (lo, hi) in (("flap_left", (-75, 90)), ("flap_right", (-75, 90)),
                            ("feather_left", (-5, 20)), ("feather_right", (-5, 20))):
        np.testing.assert_allclose(np.degrees(m.joint(joint).range), [lo, hi])
    assert m.opt.timestep == pytest.approx(1e-4 / 1.2, rel=1e-15)
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONSTRAINT  # no contacts, no limits
    assert m.nplugin == 1


def test_panel_counts(butterfly):
    data = mujoco.MjData(butterfly.model)
    panels = aero.panel_forces(butterfly.model, data)
    counts = np.bincount(panels.body, minlength=6)
    # body: 6 around x 9 rings of the profile -> 6 * 2 * 8 + 2 * 6 caps;
    # wing: 20 sectors of the 21-point outline x 2 rings -> 20 * (1 + 2)
    assert counts.tolist() == [0, 108, 60, 0, 60, 0]
    assert not panels.two_sided[panels.body == 1].any()  # closed body: one-sided
    assert panels.two_sided[panels.body > 1].all()  # open wings: two-sided sheets


def test_wing_geometry():
    p = morphology.preset("ooe2009")
    vertices, faces = morphology.wing_mesh(p)
    assert np.linalg.norm(vertices, axis=1).max() == pytest.approx(0.055, rel=1e-12)
    assert np.all(vertices[:, 1] >= 0) and np.all(vertices[:, 2] == 0)
    mirrored, _ = morphology.wing_mesh(p, side=-1)
    np.testing.assert_allclose(mirrored[:, 1], -vertices[:, 1])
    area = morphology.triangle_areas(vertices, faces).sum()
    assert area == pytest.approx(18.2e-4, rel=0.01)  # one wing, m^2


def test_wing_inertia_matches_mujocos_shell_inertia(butterfly):
    """Our thin-plate inertia against MuJoCo's own shell inertia of the same mesh."""
    p = morphology.preset("ooe2009")
    vertices, faces = morphology.wing_mesh(p)
    spec = mujoco.MjSpec()
    mesh = spec.add_mesh(name="wing", uservert=vertices.ravel().tolist(),
                         userface=faces.ravel().tolist())
    mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL
    body = spec.worldbody.add_body(name="wing")
    body.add_freejoint()
    body.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname="wing", mass=p.wing_mass_kg,
                  contype=0, conaffinity=0)
    shell = spec.compile()
    ours = butterfly.model.body("wing_left")
    np.testing.assert_allclose(shell.body_ipos[1], ours.ipos, atol=1e-9)
    np.testing.assert_allclose(np.sort(shell.body_inertia[1]), np.sort(ours.inertia), rtol=1e-6)


def test_body_mesh_is_closed_and_outward():
    p = morphology.preset("ooe2009")
    vertices, faces = morphology.body_mesh(p)
    tri = vertices[faces]
    volume = np.einsum("fi,fi->f", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6
    assert volume > 0  # outward normals
    assert np.ptp(vertices[:, 0]) == pytest.approx(p.body_length_m, rel=1e-12)


def test_wings_hinge_about_the_long_axis_with_the_papers_signs(butterfly):
    """+flap raises either wing; +feather lifts either wing's leading edge."""
    m = butterfly.model
    data = mujoco.MjData(m)
    for side, wing in ((+1, "wing_left"), (-1, "wing_right")):
        for joint, test in (("flap", "raises"), ("feather", "leading edge up")):
            data.qpos[:] = m.qpos0
            data.qpos[m.joint(f"{joint}_{wing[5:]}").qposadr[0]] = math.radians(10)
            mujoco.mj_kinematics(m, data)
            frame = data.xmat[m.body(wing).id].reshape(3, 3)
            if joint == "flap":  # the span (y * side) gains height
                assert side * frame[2, 1] > 0.1, test
            else:  # the chord (x) gains height
                assert frame[2, 0] > 0.1, test


@pytest.mark.parametrize("field, value, message", [
    ("body_mass_kg", -1.0, "butterfly.body_mass_kg"),
    ("wing_rings", 0, "butterfly.wing_rings"),
    ("flap_range_rad", (1.0, 0.5), "butterfly.flap_range_deg"),
    ("hinge_pos_m", (float("nan"), 0.0, 0.0), "butterfly.hinge_pos_m"),
])
def test_bad_morphology_names_the_field(field, value, message):
    import dataclasses
    params = dataclasses.replace(morphology.preset("ooe2009"), **{field: value})
    with pytest.raises(morphology.MorphologyError, match=message):
        params.validate()


def test_unknown_preset_lists_the_known_ones():
    with pytest.raises(morphology.MorphologyError, match="ooe2009"):
        morphology.preset("monarch")


def test_servo_gains_follow_the_joint_inertia(butterfly):
    m = butterfly.model
    wn = butterfly.servo.natural_frequency_rad_s
    for joint in model.FLAP_JOINTS + model.FEATHER_JOINTS:
        kp = m.actuator(joint).gainprm[0]
        damping = m.joint(joint).damping[0]
        inertia = kp / wn**2
        assert damping == pytest.approx(2 * butterfly.servo.damping_ratio * wn * inertia)


@pytest.mark.parametrize("field, value", [
    ("wing_rings", morphology.MAX_WING_RINGS + 1), ("wing_rings", 100_000),
    ("body_segments", 2), ("body_segments", morphology.MAX_BODY_SEGMENTS + 1),
])
def test_panel_resolution_beyond_its_bounds_is_refused_at_once(field, value):
    import dataclasses
    import time
    params = dataclasses.replace(morphology.preset("ooe2009"), **{field: value})
    start = time.perf_counter()
    with pytest.raises(morphology.MorphologyError, match=f"butterfly.{field} must be an integer"
                       r" in \["):
        params.validate()
    assert time.perf_counter() - start < 5  # refused, not built (the mesh took minutes)


def test_too_many_panels_in_all_names_the_keys(tmp_path):
    import dataclasses
    # a 400-point outline at the largest ring count: 399 * 199 panels per wing
    angle = np.linspace(np.pi / 2 - 0.05, -np.pi / 2 + 0.05, 400)
    planform = tmp_path / "fine.csv"
    planform.write_text("# a fine half-disc\nspan_m,chord_m\n" + "".join(
        f"{np.cos(a):.6f},{np.sin(a):.6f}\n" for a in angle))
    params = dataclasses.replace(morphology.preset("ooe2009"), planform=str(planform),
                                 wing_rings=morphology.MAX_WING_RINGS)
    with pytest.raises(morphology.MorphologyError,
                       match=r"wing_rings = 100 .* give 158,910 panels .* at most 20,000"):
        params.validate()


def test_a_table_longer_than_the_limit_is_refused(tmp_path):
    path = tmp_path / "long.csv"
    path.write_text("span_m,chord_m\n" + "0.1,0.0\n" * (morphology.MAX_TABLE_ROWS + 1))
    with pytest.raises(morphology.MorphologyError, match="at most 1000 rows"):
        morphology.read_table(str(path), ("span_m", "chord_m"))


@pytest.mark.parametrize("rings, segments", [(50, 64), (morphology.MAX_WING_RINGS,
                                                      morphology.MAX_BODY_SEGMENTS)])
def test_fine_meshes_build_with_the_panel_count_of_their_resolution(rings, segments):
    # a flat plate's principal moments lie on A + B = C, which MuJoCo's compiler
    # rejected for the right wing at 50 rings before the wing had a thickness
    import dataclasses
    params = dataclasses.replace(morphology.preset("ooe2009"), wing_rings=rings,
                                 body_segments=segments)
    butterfly = model.build(params)
    wing, body = morphology.panel_counts(params)
    assert wing == 20 * (2 * rings - 1) and body == 2 * segments * 9
    areas = [morphology.triangle_areas(*morphology.wing_mesh(params, side)).sum()
             for side in (+1, -1)]
    assert areas == pytest.approx([18.2e-4] * 2, rel=2e-3)
    masses = butterfly.model.body_mass[[butterfly.model.body(w).id for w in model.WINGS]]
    np.testing.assert_allclose(masses, params.wing_mass_kg)


def test_wing_thickness_only_where_the_flat_plate_is_rejected():
    import dataclasses
    for rings, thick in ((2, False), (50, True)):  # the paper's wing stays a flat plate
        params = dataclasses.replace(morphology.preset("ooe2009"), wing_rings=rings)
        vertices, faces = morphology.wing_mesh(params, -1)
        mass = params.wing_mass_kg
        _, flat = morphology.plate_inertia(vertices, faces, mass)
        _, used = wings.wing_inertia(vertices, faces, mass)
        if not thick:
            np.testing.assert_array_equal(used, flat)
            continue
        across = mass * wings.WING_THICKNESS_M**2 / 12  # in-plane axes gain m t^2 / 12
        np.testing.assert_allclose(np.diag(used) - np.diag(flat), [across, across, 0],
                                   rtol=1e-6, atol=1e-9 * across)
