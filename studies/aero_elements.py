"""Figures of the quasisteady model's coefficient sets, strips and added inertia.

Prints: each coefficient set's glide polar; how closely the strips meet the panels on
a plate in a stream across its span (a box and an open mesh, 1-89 deg); the
swallowtail's held-body vertical force over a wingbeat (feathering 0, its flapping
curve) with panels and with strips, and with each set; and each wing's added inertia
about its hinges against the wing's own, for 10-80 strips, with the cross inertia of its
flapping and feathering that the armature leaves out.

Run:

    .venv/bin/python studies/aero_elements.py
"""

import dataclasses

import mujoco
import numpy as np

from papilio.config import schema as config
from papilio.flight import analysis
from papilio.physics import coefficients, flapping, model, morphology, strips, wings

PLATE = '<geom type="box" size="0.02 0.06 0.0005" mass="1e-3"/>'
MESH = '<geom type="mesh" mesh="sheet" mass="1e-3" contype="0" conaffinity="0"/>'
MESH_ASSET = """<asset><mesh name="sheet" inertia="shell"
  vertex="-0.02 -0.06 0  0.02 -0.06 0  0.02 0.06 0  -0.02 0.06 0  0 0 0"
  face="0 1 4  1 2 4  2 3 4  3 0 4"/></asset>"""


def polars() -> None:
    print("glide polars (C_D(0); best C_L/C_D at; C_L top at):")
    for name, chosen in coefficients.SETS.items():
        p = chosen.polar()
        print(f"  {name:14s} {p.drag_at_zero:.4f}; {p.best_lift_to_drag:.3f} at"
              f" {p.best_angle_deg:.2f} deg; {p.max_lift:.3f} at {p.max_lift_angle_deg:.2f} deg")


def _stream_force(geom: str, asset: str, elements: str, angle: float) -> np.ndarray:
    config_xml = ('<config key="model" value="quasisteady"/><config key="wind" value="1.7 0 0"/>'
                  f'<config key="elements" value="{elements}"/><config key="strips" value="9"/>')
    m = mujoco.MjModel.from_xml_string(f"""<mujoco><option gravity="0 0 0"/>
      <extension><plugin plugin="papilio.aero"><instance name="air">{config_xml}</instance>
      </plugin></extension>{asset}
      <worldbody><body euler="0 {float(angle)!r} 0"><freejoint/>{geom}<plugin instance="air"/>
      </body></worldbody></mujoco>""")
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    return d.qfrc_passive.copy()


def plate_agreement() -> None:
    print("strips (9) against panels on a plate across a stream, max |dF| / |F| over 1-89 deg:")
    for label, geom, asset in (("box", PLATE, ""), ("open mesh", MESH, MESH_ASSET)):
        worst = 0.0
        for angle in np.linspace(1.0, 89.0, 45):
            panels = _stream_force(geom, asset, "panels", angle)
            cut = _stream_force(geom, asset, "strips", angle)
            worst = max(worst, np.abs(cut - panels).max() / np.abs(panels).max())
        print(f"  {label:10s} {worst:.2e}")


def held_lift() -> None:
    base = config.from_dict({"preset": "swallowtail"})
    curve = flapping.FlappingCurve.from_params(base.flapping)
    print("swallowtail, body held, feathering 0: vertical force over a wingbeat / weight"
          " (mean; largest, smallest)")
    cases = {"panels": {}, "strips (20)": {"elements": "strips"},
             "strips (40)": {"elements": "strips", "strips": 40},
             "panels, rotational": {"rotational": True},
             "strips (20), rotational": {"elements": "strips", "rotational": True}}
    for coefficient_set in coefficients.SETS:
        for label, keys in cases.items():
            params = dataclasses.replace(base.aero, coefficients=coefficient_set, **keys)
            butterfly = model.build(base.butterfly, params, base.servo,
                                    timestep_s=base.flight.dt_s)
            _, force = analysis.held_body_lift(butterfly, curve)
            weight = analysis.weight_n(butterfly)
            print(f"  {coefficient_set:14s} {label:24s} {force.mean() / weight:+.3f}"
                  f" ({force.max() / weight:+.2f}, {force.min() / weight:+.2f})")


def added_inertia() -> None:
    base = config.from_dict({"preset": "swallowtail"})
    without = model.build(base.butterfly, dataclasses.replace(base.aero, added_inertia=False))
    data = mujoco.MjData(without.model)
    mujoco.mj_forward(without.model, data)
    full = np.zeros((without.model.nv, without.model.nv))
    mujoco.mj_fullM(without.model, data, full)
    dofs = [without.model.joint(j).dofadr[0] for j in ("flap_left", "feather_left")]
    own = full[dofs, dofs]
    print(f"a wing's own inertia about its flapping, feathering hinges: {own[0] * 1e7:.4f},"
          f" {own[1] * 1e7:.4f} g cm^2")
    for n in (10, 20, 40, 80):
        flap, feather = wings.wing_added_inertia(
            base.butterfly, dataclasses.replace(base.aero, strips=n))
        print(f"  {n:3d} strips: air {flap * 1e7:.4f}, {feather * 1e7:.4f} g cm^2;"
              f" {flap / own[0]:.3f}, {feather / own[1]:.3f} times the wing's")
    # what the armature leaves out: the cross inertia of flapping and feathering
    vertices, faces = morphology.wing_mesh(base.butterfly, +1)
    cut = strips.sheet_strips(vertices, faces, np.zeros(3), wings.FEATHER_AXIS, base.aero.strips)
    heave = np.cross(cut.centroid, cut.normal)
    half = 0.5 * cut.chord
    cross = np.sum(np.pi * base.aero.rho_kg_m3 * half**2 * cut.width
                   * (heave @ wings.flap_axis(+1)) * (heave @ wings.FEATHER_AXIS))
    flap, feather = wings.wing_added_inertia(base.butterfly, base.aero)
    print(f"  left out, the cross inertia of flapping and feathering: {cross * 1e7:.4f} g cm^2,"
          f" {cross / np.sqrt(flap * feather):.3f} of the two armatures' geometric mean")


if __name__ == "__main__":
    polars()
    plate_agreement()
    added_inertia()
    held_lift()
