"""Morphology -> MuJoCo: the butterfly as an MjSpec and a compiled MjModel.

Three rigid bodies: ``body`` (free-floating) and ``wing_left``/``wing_right``,
each wing with a flapping hinge (about the body's long axis) and a feathering
hinge (about the wing's span, carried by the flapping). Position servos with
feed-forward drive all four hinges. Every body carries papilio.aero panels.
No contacts: the butterfly is in the air. What viewers and renderers show is
its look (papilio.physics.looks, body_looks): meshes on bodies welded to the
body, the abdomen and the wings, without mass or panels; the geoms that carry
the mass and the panels are in GEOM_GROUP_PHYSICS, which they hide.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
from typing import ClassVar

import mujoco
import numpy as np

from papilio import parameters
from papilio.parameters import param
from papilio.physics import aero, body_looks, looks, morphology, wings

BODY = "body"
ABDOMEN = "abdomen"
"""The abdomen's body and its hinge's (and servo's) name, where the butterfly has one."""
WINGS = ("wing_left", "wing_right")
FLAP_JOINTS = ("flap_left", "flap_right")
FEATHER_JOINTS = ("feather_left", "feather_right")
GRAVITY_M_S2 = 9.81
"""Standard gravity, m/s^2 (assumption: the paper gives the weight 3.13 mN)."""
START_HEIGHT_M = 1.0
"""Height of the body's frame above the (visual only) ground at qpos0, m."""

LOOK = "_look"
"""Suffix of the name of the body welded to a rigid body that carries its look
(body_look, abdomen_look; a wing's is WING_LOOK)."""
WING_LOOK = "_pattern"
"""Suffix of a wing's look body (wing_left_pattern, wing_right_pattern)."""
WING_MATERIAL = "wing_pattern"
"""The material (and texture) of the wings' look."""
GEOM_GROUP_PHYSICS = 3
"""Geom group of the meshes that carry the mass and the panels: MuJoCo's viewers and
renderers show groups 0 to 2 unless told to, so they show the look."""
_PHYSICS_RGBA = (0.10, 0.09, 0.08, 1.0)


class ModelError(ValueError):
    """A model parameter is invalid; the message names it."""


@dataclasses.dataclass(frozen=True)
class ServoParams:
    """Position servos on the wing hinges, tuned per joint to one response."""

    SECTION: ClassVar[str] = "servo"
    """Its config section."""

    natural_frequency_rad_s: float = param(
        1.0e4, unit="rad/s", bounds="[1, 1e9]", plugin="servo",
        source="Assumption: far above the 63 rad/s wingbeat, so the wing follows its target to"
               " ~0.01 deg",
        doc="Servo natural frequency.")
    damping_ratio: float = param(1.0, unit="", bounds="(0, 1000]", plugin="servo",
                                 source="Assumption: critical damping",
                                 doc="Servo damping ratio.")

    def validate(self) -> None:
        parameters.check(self, self.SECTION, ModelError)

    def feedforward(self, angle: np.ndarray, rate: np.ndarray,
                    acceleration: np.ndarray) -> np.ndarray:
        """The servo command that makes the joint follow angle(t) exactly.

        With kp = I wn^2 and kv = 2 zeta wn I the joint obeys
        I q'' = kp (ctrl - q) - kv q'; ctrl = q_d + (2 zeta / wn) q_d' +
        q_d'' / wn^2 leaves e'' + 2 zeta wn e' + wn^2 e = 0 for e = q - q_d.
        """
        wn = self.natural_frequency_rad_s
        return angle + (2 * self.damping_ratio / wn) * rate + acceleration / wn**2


@dataclasses.dataclass(frozen=True)
class ButterflyModel:
    """A compiled butterfly and the addresses the simulation needs."""

    spec: mujoco.MjSpec
    model: mujoco.MjModel
    butterfly: morphology.ButterflyParams
    aero: aero.AeroParams
    servo: ServoParams
    body_id: int
    flap_qpos: np.ndarray
    """(2,) qpos addresses of the left and right flapping joints."""
    feather_qpos: np.ndarray
    """(2,) qpos addresses of the left and right feathering joints."""
    flap_ctrl: np.ndarray
    """(2,) ctrl indices of the flapping servos."""
    feather_ctrl: np.ndarray
    """(2,) ctrl indices of the feathering servos."""
    abdomen_ctrl: int | None = None
    """ctrl index of the abdomen's servo; None: the butterfly has no abdomen."""
    look: looks.LookParams = dataclasses.field(default_factory=looks.LookParams)

    def to_xml(self) -> str:
        """MJCF of the model (meshes inline); it names its texture's PNG (assets) by a
        file name beside it."""
        return self.spec.to_xml()

    @property
    def assets(self) -> dict[str, bytes]:
        """The files that to_xml names, by name: the wings' texture PNG."""
        return dict(self.spec.assets)


def _build_spec(butterfly: morphology.ButterflyParams, aero_params: aero.AeroParams,
                look: looks.LookParams, timestep_s: float, with_plugin: bool
                ) -> mujoco.MjSpec:
    spec = mujoco.MjSpec()
    _set_options(spec, timestep_s)
    instance = aero.add_instance(spec, aero_params) if with_plugin else None
    _add_scene(spec)
    _add_wing_material(spec, look)
    body = _add_body(spec, butterfly, instance)
    for side, wing_name, flap, feather in zip((+1, -1), WINGS, FLAP_JOINTS, FEATHER_JOINTS):
        _add_wing(spec, body, butterfly, look, side, wing_name, flap, feather, instance)
    # the body's look last: the bodies that move keep the ids they had without it
    thorax_end = butterfly.abdomen_hinge_m if butterfly.has_abdomen else _THORAX_END * (
        butterfly.body_length_m / _PROFILE_LENGTH)
    _add_look(spec, body, body_looks.head_and_thorax(butterfly, thorax_end))
    if butterfly.has_abdomen:
        hinge = np.array([butterfly.abdomen_hinge_m, 0.0, 0.0])
        _add_look(spec, spec.body(ABDOMEN), body_looks.abdomen(butterfly, thorax_end), hinge)
    else:
        _add_look(spec, body, body_looks.abdomen(butterfly, thorax_end), name="abdomen_look")
    return spec


_THORAX_END, _PROFILE_LENGTH = -0.004, 0.030
"""Where the drawn thorax ends on a butterfly without an abdomen hinge, m on a body of
_PROFILE_LENGTH m (scaled to body_length_m): butterfly.abdomen_hinge_m's default."""


def _add_look(spec: mujoco.MjSpec, owner: mujoco.MjsBody, parts: list[body_looks.Part],
              origin: np.ndarray | None = None, name: str | None = None) -> None:
    """parts (in the body frame) on a body welded to owner, whose frame is at origin in
    the body frame (default: the body frame's), without mass or panels."""
    origin = np.zeros(3) if origin is None else origin
    look = owner.add_body(name=name or f"{owner.name}{LOOK}")
    for part in parts:
        mesh_name = f"{look.name}_{part.name}"
        spec.add_mesh(name=mesh_name, uservert=(part.vertices - origin).ravel().tolist(),
                      userface=part.faces.ravel().tolist()).inertia = (
            mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL)
        look.add_geom(name=mesh_name, type=mujoco.mjtGeom.mjGEOM_MESH, meshname=mesh_name,
                      mass=0, rgba=part.rgba, contype=0, conaffinity=0)


def _add_wing_material(spec: mujoco.MjSpec, look: looks.LookParams) -> None:
    """The wings' texture (its PNG served to MuJoCo from spec.assets) and material:
    non-metallic, slightly rough."""
    png = looks.texture_png(look)
    file_name = pathlib.Path(look.texture).name
    spec.assets = {**spec.assets, file_name: png}
    spec.add_texture(name=WING_MATERIAL, type=mujoco.mjtTexture.mjTEXTURE_2D, file=file_name)
    material = spec.add_material(name=WING_MATERIAL, specular=0.15, shininess=0.2,
                                 reflectance=0.0, metallic=looks.METALLIC,
                                 roughness=looks.ROUGHNESS)
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = WING_MATERIAL


def _set_options(spec: mujoco.MjSpec, timestep_s: float) -> None:
    """The physics options: Euler at timestep_s, gravity, no fluid, no constraints."""
    spec.modelname = "papilio_butterfly"
    spec.compiler.degree = False
    spec.option.timestep = timestep_s
    # semi-implicit Euler; the servos' damping is joint damping, which Euler
    # integrates implicitly (M + dt D), so the stiff servos stay stable
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_EULER
    spec.option.gravity = [0.0, 0.0, -GRAVITY_M_S2]
    spec.option.density = 0.0  # MuJoCo's own fluid model stays off:
    spec.option.viscosity = 0.0  # papilio.aero is the only air
    # no contacts in the air, and the servos keep the hinges inside their
    # ranges (targets are checked or clipped), so no constraint is ever active
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
    # a blow-up must stay visible in the state, never restart the flight silently
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_AUTORESET
    spec.visual.global_.offwidth = 1920
    spec.visual.global_.offheight = 1080
    spec.stat.extent = 0.15
    spec.stat.center = [0.0, 0.0, START_HEIGHT_M]


def _add_scene(spec: mujoco.MjSpec) -> None:
    """The sky, the ground and the lights of viewers and videos."""
    # the scene for viewers and videos: a headlight and an oblique sun shade the wings
    # and the body apart; the sky is light blue and the ground pale grey-green, neither
    # yellow nor black, so that the swallowtail stands out (the video tests find it by colour)
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.55, 0.55, 0.55]
    spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, width=256, height=256,
                     rgb1=[0.55, 0.72, 0.92], rgb2=[0.95, 0.97, 1.0])
    grid = spec.add_texture(name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D,
                            builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, width=256, height=256,
                            rgb1=[0.80, 0.82, 0.76], rgb2=[0.72, 0.75, 0.68])
    ground = spec.add_material(name="ground", texrepeat=[20, 20])
    ground.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = grid.name
    world = spec.worldbody
    world.add_light(name="sun", pos=[0, 0, 5], dir=[0.3, 0.4, -0.87],
                    type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
    world.add_geom(name="ground", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[20, 20, 0.1],
                   material="ground", contype=0, conaffinity=0)


def _add_body(spec: mujoco.MjSpec, butterfly: morphology.ButterflyParams, instance
              ) -> mujoco.MjsBody:
    """The body on its free joint, with its mesh, its panels and the tracking camera;
    with an abdomen, the head and thorax, and the abdomen on its pitch hinge."""
    world = spec.worldbody
    body = world.add_body(name=BODY, pos=[0.0, 0.0, START_HEIGHT_M])
    body.add_freejoint(name="root")
    if butterfly.has_abdomen:
        (vertices, faces), abdomen = morphology.split_body_meshes(butterfly)
        mass = butterfly.body_mass_kg - butterfly.abdomen_mass_kg
    else:
        vertices, faces = morphology.body_mesh(butterfly)
        mass = butterfly.body_mass_kg
    spec.add_mesh(name="body", uservert=vertices.ravel().tolist(),
                  userface=faces.ravel().tolist())
    body.add_geom(name="body", type=mujoco.mjtGeom.mjGEOM_MESH, meshname="body",
                  mass=mass, rgba=_PHYSICS_RGBA, group=GEOM_GROUP_PHYSICS, contype=0,
                  conaffinity=0)
    if instance:
        aero.attach(body, instance)
    if butterfly.has_abdomen:
        _add_abdomen(spec, body, butterfly, abdomen, instance)
    body.add_camera(name="track", mode=mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM,
                    pos=[-0.12, -0.22, 0.10], xyaxes=[0.88, -0.48, 0, 0.2, 0.37, 0.91])
    return body


def _add_abdomen(spec: mujoco.MjSpec, body: mujoco.MjsBody,
                 butterfly: morphology.ButterflyParams, mesh: tuple[np.ndarray, np.ndarray],
                 instance) -> None:
    """The abdomen: a body on a pitch hinge at abdomen_hinge_m on the long axis, with
    its mesh (in the body frame, moved to the hinge) and its panels."""
    hinge = np.array([butterfly.abdomen_hinge_m, 0.0, 0.0])
    abdomen = body.add_body(name=ABDOMEN, pos=hinge.tolist())
    # about +y: positive turns -x (where the abdomen lies) up, so raises the tail
    abdomen.add_joint(name=ABDOMEN, type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 1, 0],
                      range=list(butterfly.abdomen_range_rad),
                      limited=mujoco.mjtLimited.mjLIMITED_TRUE)
    vertices, faces = mesh
    spec.add_mesh(name=ABDOMEN, uservert=(vertices - hinge).ravel().tolist(),
                  userface=faces.ravel().tolist())
    abdomen.add_geom(name=ABDOMEN, type=mujoco.mjtGeom.mjGEOM_MESH, meshname=ABDOMEN,
                     mass=butterfly.abdomen_mass_kg, rgba=_PHYSICS_RGBA,
                     group=GEOM_GROUP_PHYSICS, contype=0, conaffinity=0)
    if instance:
        aero.attach(abdomen, instance)


def _add_wing(spec: mujoco.MjSpec, body: mujoco.MjsBody, butterfly: morphology.ButterflyParams,
              look: looks.LookParams, side: int, wing_name: str, flap: str, feather: str,
              instance) -> None:
    """One wing (side +1 left, -1 right) on its flapping and feathering hinges,
    with its mesh and its panels, and its look on a body welded to it."""
    hx, hy, hz = butterfly.hinge_pos_m
    wing = body.add_body(name=wing_name, pos=[hx, side * hy, hz])
    vertices, faces = morphology.wing_mesh(butterfly, side)
    com, inertia = wings.wing_inertia(vertices, faces, butterfly.wing_mass_kg)
    wing.explicitinertial = True
    wing.mass = butterfly.wing_mass_kg
    wing.ipos = com
    wing.fullinertia = wings.full_inertia(inertia)
    # flapping about the long axis: +x raises the left wing, -x the right
    wing.add_joint(name=flap, type=mujoco.mjtJoint.mjJNT_HINGE, axis=[side, 0, 0],
                   range=list(butterfly.flap_range_rad),
                   limited=mujoco.mjtLimited.mjLIMITED_TRUE)
    # feathering about the span: -y lifts the leading edge on both sides
    wing.add_joint(name=feather, type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, -1, 0],
                   range=list(butterfly.feather_range_rad),
                   limited=mujoco.mjtLimited.mjLIMITED_TRUE)
    mesh = spec.add_mesh(name=wing_name, uservert=vertices.ravel().tolist(),
                         userface=faces.ravel().tolist())
    mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL
    wing.add_geom(name=wing_name, type=mujoco.mjtGeom.mjGEOM_MESH, meshname=wing_name,
                  mass=0, rgba=_PHYSICS_RGBA, group=GEOM_GROUP_PHYSICS, contype=0,
                  conaffinity=0)
    pattern = wing.add_body(name=f"{wing_name}{WING_LOOK}")
    for sheet in looks.wing_sheets(look, butterfly, side):
        name = f"{wing_name}_{sheet.name}"
        spec.add_mesh(name=name, uservert=sheet.vertices.ravel().tolist(),
                      userface=sheet.faces.ravel().tolist(),
                      usertexcoord=sheet.texcoords.ravel().tolist()).inertia = (
            mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL)
        pattern.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_MESH, meshname=name, mass=0,
                         material=WING_MATERIAL, contype=0, conaffinity=0)
    if instance:
        aero.attach(wing, instance)


def _with_wing_chord(butterfly: morphology.ButterflyParams, params: aero.AeroParams
                     ) -> aero.AeroParams:
    """params for the plugin: where the rotational force or added mass needs a
    chord and none is set, the wings' mean chord (the plugin's own rule, a
    sheet's area over its bounding box's longest side, takes the diagonal of a
    broad butterfly wing)."""
    if params.chord_m > 0 or not (params.rotational or params.added_mass):
        return params
    return dataclasses.replace(params, chord_m=wings.mean_wing_chord_m(butterfly))


def _check_added_mass(butterfly: morphology.ButterflyParams, params: aero.AeroParams) -> None:
    """Refuse the lagged added mass on a wing that carries more air than its own mass.

    The plugin's added mass, -(pi/4) rho c dA dv_n/dt on each panel, takes
    dv_n/dt from the last step, so its force lags by a step; a body whose
    added mass m_a exceeds its mass m then amplifies each step's error by
    m_a / m and diverges (test_aero's falling plate is stable at m_a = m / 2).
    aero.added_inertia holds the wings' air in the mass matrix instead.
    """
    params = _with_wing_chord(butterfly, params)
    added = 0.25 * math.pi * params.rho_kg_m3 * params.chord_m * wings.wing_area_m2(butterfly)
    mass = butterfly.wing_mass_kg
    if added >= mass:
        raise ModelError(
            f"aero.added_mass: the added mass of the wing ({added * 1e3:.4f} g of air,"
            f" (pi/4) rho c A) is not below its mass ({mass * 1e3:.4f} g), where the"
            " plugin's added mass, which lags a step, is unstable; set aero.added_mass ="
            " false (aero.added_inertia = true holds the wings' air as hinge armature"
            " instead), or make the wing heavier than the air it carries")


def _add_wing_air(spec: mujoco.MjSpec, butterfly: morphology.ButterflyParams,
                  params: aero.AeroParams) -> None:
    """aero.added_inertia: each wing's added inertia as the armature of its hinges."""
    for side, flap, feather in zip((+1, -1), FLAP_JOINTS, FEATHER_JOINTS):
        flap_inertia, feather_inertia = wings.wing_added_inertia(butterfly, params, side)
        spec.joint(flap).armature = flap_inertia
        spec.joint(feather).armature = feather_inertia


def _joint_inertia(model: mujoco.MjModel, dofs: list[int]) -> np.ndarray:
    """M_jj at qpos0: a hinge's inertia with the other joints held (with
    aero.added_inertia, its armature: the air's).

    Both wings flap together, so the body barely rolls and the wing's own
    inertia about its hinge is what the servo moves.
    """
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    mass_matrix = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, mass_matrix)
    return mass_matrix[dofs, dofs]


def compile_reason(error: ValueError) -> str:
    """MuJoCo's compile error on one line, each of its lines once. MuJoCo 4.0 appends
    the last warning that a plugin's init gave twice (user_model.cc, in its longjmp
    branch and again in its catch); papilio's plugins give each message once."""
    lines = [" ".join(line.split()) for line in str(error).splitlines()]
    return " ".join(dict.fromkeys(line for line in lines if line))


def _compile(spec: mujoco.MjSpec) -> mujoco.MjModel:
    """spec compiled; raises ModelError with MuJoCo's reason (a mass, inertia or mesh it
    refuses) on one line."""
    try:
        return spec.compile()
    except ValueError as error:
        raise ModelError(f"MuJoCo cannot compile the butterfly ({compile_reason(error)}):"
                         " check the [butterfly] masses and lengths") from None


def build(butterfly: morphology.ButterflyParams | None = None,
          aero_params: aero.AeroParams | None = None,
          servo: ServoParams | None = None,
          timestep_s: float = 1e-4 / 1.2, with_plugin: bool = True,
          check_added_mass: bool = True, look: looks.LookParams | None = None
          ) -> ButterflyModel:
    """Build and compile the butterfly; dt defaults to the paper's (1/1.2) 1e-4 s.

    with_plugin=False leaves out papilio.aero (the same model in vacuum), for
    the naive Python baseline that applies the forces itself. With
    aero_params.added_mass, a wing whose added mass is not below its own mass
    raises ModelError (the plugin's lagged added mass is unstable there), unless
    check_added_mass is False (to test the force itself). look (default: P. xuthus's)
    is what renderers show; it changes nothing of the physics.
    """
    butterfly = butterfly or morphology.preset("ooe2009")
    aero_params = aero_params or aero.AeroParams()
    servo = servo or ServoParams()
    look = look or looks.LookParams()
    butterfly.validate()
    look.validate()
    if with_plugin and aero_params.added_mass and check_added_mass:
        _check_added_mass(butterfly, aero_params)
    aero_params.validate()
    servo.validate()
    if not (math.isfinite(timestep_s) and 0 < timestep_s <= 0.01):
        raise ModelError(f"flight.dt_s must be in (0, 0.01] s, got {timestep_s!r}")

    plugin_params = _with_wing_chord(butterfly, aero_params)
    spec = _build_spec(butterfly, plugin_params, look, timestep_s, with_plugin)
    if aero_params.added_inertia:
        _add_wing_air(spec, butterfly, aero_params)
    joints = FLAP_JOINTS + FEATHER_JOINTS + ((ABDOMEN,) if butterfly.has_abdomen else ())
    for joint in joints:  # gains are set below, once the inertia is known
        spec.add_actuator(name=joint, target=joint,
                          trntype=mujoco.mjtTrn.mjTRN_JOINT).set_to_position(kp=1.0, kv=0.0)
    model = _compile(spec)
    dofs = [model.joint(j).dofadr[0] for j in joints]
    wn, zeta = servo.natural_frequency_rad_s, servo.damping_ratio
    for joint, inertia in zip(joints, _joint_inertia(model, dofs)):
        spec.actuator(joint).set_to_position(kp=inertia * wn**2, kv=0.0)
        spec.joint(joint).damping = [2 * zeta * wn * inertia, 0.0, 0.0]
    model = _compile(spec)

    return ButterflyModel(
        spec=spec, model=model, butterfly=butterfly, aero=aero_params, servo=servo,
        body_id=model.body(BODY).id,
        flap_qpos=np.array([model.joint(j).qposadr[0] for j in FLAP_JOINTS]),
        feather_qpos=np.array([model.joint(j).qposadr[0] for j in FEATHER_JOINTS]),
        flap_ctrl=np.array([model.actuator(j).id for j in FLAP_JOINTS]),
        feather_ctrl=np.array([model.actuator(j).id for j in FEATHER_JOINTS]),
        abdomen_ctrl=model.actuator(ABDOMEN).id if butterfly.has_abdomen else None,
        look=look)
