"""A flight as an animated glTF 2.0 binary (.glb) for CG tools and the web.

One mesh per rigid body (the body, the two wings and, with its hinge, the abdomen)
from the model's look (papilio.physics.looks: the wings textured, the PNG embedded,
with texture coordinates), flat-shaded, and one node per body animated by translation and
rotation channels sampled from the simulated trajectory; a course's points as empty
nodes (course_point_0, ...), a moving target as an empty node (target) animated along its
path. glTF is Y-up in
metres: MuJoCo's (x forward, y left, z up) becomes glTF's (x, z, -y), so the
butterfly flies along +x with +y up. Rotations are glTF's (x, y, z, w).
"""

from __future__ import annotations

import pathlib

import mujoco
import numpy as np
import pygltflib

from papilio.physics import looks, model
from papilio.runs import replay, folders as runs

class GltfError(ValueError):
    """An export option is invalid; the message names it."""


def y_up(vectors: np.ndarray) -> np.ndarray:
    """MuJoCo's z-up vectors (..., 3) in glTF's y-up frame."""
    return np.stack([vectors[..., 0], vectors[..., 2], -vectors[..., 1]], axis=-1)


def _y_up_quat(quat: np.ndarray) -> np.ndarray:
    """MuJoCo quaternions (..., 4) w x y z as glTF rotations x y z w in the y-up frame:
    the same rotation about the axis mapped like a vector."""
    w, x, y, z = quat[..., 0], quat[..., 1], quat[..., 2], quat[..., 3]
    return np.stack([x, z, -y, w], axis=-1)


def _rotation(quat: np.ndarray) -> np.ndarray:
    matrix = np.zeros(9)
    mujoco.mju_quat2Mat(matrix, quat)
    return matrix.reshape(3, 3)


def _bodies(m: mujoco.MjModel) -> list[str]:
    """The rigid bodies that get a node: the body, the wings and, where it has a hinge,
    the abdomen."""
    return [model.BODY, *model.WINGS] + (
        [model.ABDOMEN] if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, model.ABDOMEN) >= 0
        else [])


def _body_parts(m: mujoco.MjModel, body: int) -> list[tuple[np.ndarray, np.ndarray,
                                                            np.ndarray | None, tuple]]:
    """Flat-shaded triangles of what a body looks like: the mesh geoms of the body and
    of the bodies welded to it (no joints: its look), the physics' own meshes
    (model.GEOM_GROUP_PHYSICS) left out, in the body's frame: per geom, positions and
    normals (3 per face, y-up, float32), texture coordinates (2 per face vertex, or None)
    and its material's key (("texture", MuJoCo material id) or ("rgba", colour))."""
    parts = []
    welded = [(body, np.zeros(3), np.eye(3))] + [
        (child, m.body_pos[child], _rotation(m.body_quat[child]))
        for child in range(m.nbody)
        if m.body_parentid[child] == body and m.body_jntnum[child] == 0 and child != body]
    for owner, offset, turn in welded:
        start = m.body_geomadr[owner]
        for geom in range(start, start + m.body_geomnum[owner]):
            if (m.geom_type[geom] != mujoco.mjtGeom.mjGEOM_MESH
                    or m.geom_group[geom] == model.GEOM_GROUP_PHYSICS):
                continue
            mesh = m.geom_dataid[geom]
            vertices = m.mesh_vert[m.mesh_vertadr[mesh]:m.mesh_vertadr[mesh]
                                   + m.mesh_vertnum[mesh]]
            faces = m.mesh_face[m.mesh_faceadr[mesh]:m.mesh_faceadr[mesh] + m.mesh_facenum[mesh]]
            in_owner = vertices.astype(float) @ _rotation(m.geom_quat[geom]).T + m.geom_pos[geom]
            triangles = (in_owner @ turn.T + offset)[faces]  # (nf, 3, 3), body frame
            normal = np.cross(triangles[:, 1] - triangles[:, 0],
                              triangles[:, 2] - triangles[:, 0])
            area = np.linalg.norm(normal, axis=1)
            keep = area > 0  # a face without area has no normal
            triangles, faces = triangles[keep], faces[keep]
            normal = normal[keep] / area[keep, None]
            material = m.geom_matid[geom]
            textured = (material >= 0 and m.mesh_texcoordadr[mesh] >= 0
                        and m.mat_texid[material, mujoco.mjtTextureRole.mjTEXROLE_RGB] >= 0)
            uv = None
            if textured:
                corners = m.mesh_facetexcoord[m.mesh_faceadr[mesh]:m.mesh_faceadr[mesh]
                                              + m.mesh_facenum[mesh]][keep]
                uv = m.mesh_texcoord[m.mesh_texcoordadr[mesh] + corners].reshape(-1, 2)
            key = (("texture", int(material)) if textured
                   else ("rgba", tuple(float(c) for c in m.geom_rgba[geom])))
            parts.append((y_up(triangles.reshape(-1, 3)).astype(np.float32),
                          y_up(np.repeat(normal, 3, axis=0)).astype(np.float32),
                          None if uv is None else uv.astype(np.float32), key))
    return parts


class _Buffer:
    """The .glb's one binary buffer and its views and accessors."""

    def __init__(self, document: pygltflib.GLTF2):
        self.document = document
        self.data = bytearray()

    def add(self, array: np.ndarray, kind: str, target: int | None = None,
            bounds: bool = False) -> int:
        array = np.ascontiguousarray(array, dtype=np.float32)
        while len(self.data) % 4:
            self.data.append(0)
        view = pygltflib.BufferView(buffer=0, byteOffset=len(self.data),
                                    byteLength=array.nbytes, target=target)
        self.data.extend(array.tobytes())
        self.document.bufferViews.append(view)
        flat = array.reshape(len(array), -1)
        accessor = pygltflib.Accessor(
            bufferView=len(self.document.bufferViews) - 1, componentType=pygltflib.FLOAT,
            count=len(array), type=kind,
            min=flat.min(axis=0).tolist() if bounds else None,
            max=flat.max(axis=0).tolist() if bounds else None)
        self.document.accessors.append(accessor)
        return len(self.document.accessors) - 1

    def add_image(self, png: bytes) -> int:
        """An embedded PNG image; returns its index."""
        while len(self.data) % 4:
            self.data.append(0)
        self.document.bufferViews.append(pygltflib.BufferView(
            buffer=0, byteOffset=len(self.data), byteLength=len(png)))
        self.data.extend(png)
        self.document.images.append(pygltflib.Image(
            bufferView=len(self.document.bufferViews) - 1, mimeType="image/png"))
        return len(self.document.images) - 1


class _Materials:
    """The document's materials, one per geom colour or MuJoCo textured material, each
    non-metallic and slightly rough (papilio.physics.looks), double-sided."""

    def __init__(self, document: pygltflib.GLTF2, buffer: _Buffer):
        self.document, self.buffer = document, buffer
        self.index: dict[tuple, int] = {}

    def _add(self, name: str, factor: list[float], texture: int | None = None) -> int:
        self.document.materials.append(pygltflib.Material(
            name=name, doubleSided=True,
            pbrMetallicRoughness=pygltflib.PbrMetallicRoughness(
                baseColorFactor=factor, metallicFactor=looks.METALLIC,
                roughnessFactor=looks.ROUGHNESS,
                baseColorTexture=None if texture is None else pygltflib.TextureInfo(
                    index=texture))))
        return len(self.document.materials) - 1

    def of(self, butterfly: model.ButterflyModel, key: tuple) -> int:
        """The index of the material of a part's key (see _body_parts)."""
        m = butterfly.model
        if key[0] == "texture":
            texture = m.mat_texid[key[1], mujoco.mjtTextureRole.mjTEXROLE_RGB]
            png = butterfly.assets[butterfly.spec.texture(m.tex(texture).name).file]
            key = ("texture", m.mat(key[1]).name, png)
        if key not in self.index:
            if key[0] == "rgba":
                rgba = key[1]  # MuJoCo's colours are sRGB; glTF's factors are linear
                self.index[key] = self._add(f"colour_{len(self.index)}",
                                            [c ** 2.2 for c in rgba[:3]] + [rgba[3]])
            else:
                self.document.samplers.append(pygltflib.Sampler(
                    magFilter=pygltflib.LINEAR, minFilter=pygltflib.LINEAR_MIPMAP_LINEAR,
                    wrapS=pygltflib.CLAMP_TO_EDGE, wrapT=pygltflib.CLAMP_TO_EDGE))
                self.document.textures.append(pygltflib.Texture(
                    sampler=len(self.document.samplers) - 1,
                    source=self.buffer.add_image(key[2])))
                self.index[key] = self._add(key[1], [1.0, 1.0, 1.0, 1.0],
                                            len(self.document.textures) - 1)
        return self.index[key]


def flight_document(flights: list[replay.Flight], fps: float = 60.0,
                    spacing_m: float = 0.0) -> pygltflib.GLTF2:
    """The glTF document of one or more flights (the i-th shifted by i spacing_m
    to the side), animated at fps samples per second; its scene's extras hold
    that rate (papilio_fps, 1/s) and the animation's length (papilio_duration_s, s)."""
    document = pygltflib.GLTF2(asset=pygltflib.Asset(version="2.0", generator="papilio"))
    buffer = _Buffer(document)
    materials = _Materials(document, buffer)
    animation = pygltflib.Animation(name="flight", channels=[], samplers=[])
    duration = max(flight.duration_s for flight in flights)
    times = np.arange(0.0, duration + 0.5 / fps, 1.0 / fps)
    times = times[times <= duration + 1e-9]
    # glTF times are seconds with no frame rate: the sample rate and the animation's
    # length go into the scene's extras (Blender's importer makes them custom
    # properties of its scene; papilio.outputs.blender sets the frame rate and range from them)
    scene = pygltflib.Scene(nodes=[], extras={"papilio_fps": float(fps),
                                              "papilio_duration_s": float(times[-1])})
    time_accessor = buffer.add(times, "SCALAR", bounds=True)
    for index, flight in enumerate(flights):
        m = flight.butterfly.model
        pos, quat = flight.poses(times)
        pos = pos + flight.offset(index, spacing_m)
        for body_name in _bodies(m):
            body = m.body(body_name).id
            # a node and its mesh share one name, the flight's index in it where there are
            # several: a loader that names each primitive after its mesh with a counter
            # (three.js: wing_right, wing_right_1, ...) then never names one as another
            # flight's node, which that flight's animation would move instead of its own
            name = f"{body_name}_{index}" if len(flights) > 1 else body_name
            document.meshes.append(pygltflib.Mesh(name=name, primitives=[
                pygltflib.Primitive(attributes=pygltflib.Attributes(
                    POSITION=buffer.add(positions, "VEC3", pygltflib.ARRAY_BUFFER, bounds=True),
                    NORMAL=buffer.add(normals, "VEC3", pygltflib.ARRAY_BUFFER),
                    TEXCOORD_0=None if uv is None else buffer.add(uv, "VEC2",
                                                                  pygltflib.ARRAY_BUFFER)),
                    material=materials.of(flight.butterfly, key))
                for positions, normals, uv, key in _body_parts(m, body)]))
            rotation = _y_up_quat(quat[:, body])
            # keep neighbouring samples on the same hemisphere, so interpolation is short
            flip = np.cumprod(np.where(np.sum(rotation[1:] * rotation[:-1], axis=1) < 0,
                                       -1.0, 1.0))
            rotation[1:] *= flip[:, None]
            document.nodes.append(pygltflib.Node(
                name=name, mesh=len(document.meshes) - 1, translation=y_up(pos[0, body]).tolist(),
                rotation=rotation[0].tolist()))
            node = len(document.nodes) - 1
            scene.nodes.append(node)
            for path, values, kind in (("translation", y_up(pos[:, body]), "VEC3"),
                                       ("rotation", rotation, "VEC4")):
                animation.samplers.append(pygltflib.AnimationSampler(
                    input=time_accessor, output=buffer.add(values, kind), interpolation="LINEAR"))
                animation.channels.append(pygltflib.AnimationChannel(
                    sampler=len(animation.samplers) - 1,
                    target=pygltflib.AnimationChannelTarget(node=node, path=path)))
        if flight.targets_m is not None:
            _add_course(document, buffer, animation, scene, flight, times, time_accessor,
                        flight.offset(index, spacing_m), f"_{index}" if len(flights) > 1 else "")
    document.scenes.append(scene)
    document.scene = 0
    document.animations.append(animation)
    document.buffers.append(pygltflib.Buffer(byteLength=len(buffer.data)))
    document.set_binary_blob(bytes(buffer.data))
    return document


def _add_course(document: pygltflib.GLTF2, buffer: _Buffer, animation: pygltflib.Animation,
                scene: pygltflib.Scene, flight: replay.Flight, times: np.ndarray,
                time_accessor: int, shift: np.ndarray, suffix: str) -> None:
    """A flight's course as empty nodes course_point_<k><suffix> at its points, or
    its moving target as the empty node target<suffix>, its translation sampled at
    times (an artist places a flower or a marker on them)."""
    if flight.target_interval_s > 0:
        track = y_up(flight.target_track(times) + shift)
        document.nodes.append(pygltflib.Node(name=f"target{suffix}",
                                             translation=track[0].tolist()))
        scene.nodes.append(len(document.nodes) - 1)
        animation.samplers.append(pygltflib.AnimationSampler(
            input=time_accessor, output=buffer.add(track, "VEC3"), interpolation="LINEAR"))
        animation.channels.append(pygltflib.AnimationChannel(
            sampler=len(animation.samplers) - 1, target=pygltflib.AnimationChannelTarget(
                node=len(document.nodes) - 1, path="translation")))
        return
    for k, point in enumerate(y_up(flight.targets_m + shift)):
        document.nodes.append(pygltflib.Node(name=f"course_point_{k}{suffix}",
                                             translation=point.tolist()))
        scene.nodes.append(len(document.nodes) - 1)


def export_glb(run_dirs: list[pathlib.Path], out: pathlib.Path, fps: float = 60.0,
               spacing_m: float = 0.3) -> pathlib.Path:
    """Write the flights of run_dirs as one animated .glb; the file appears whole or not at all."""
    if not (np.isfinite(fps) and 1 <= fps <= 1000):
        raise GltfError(f"--fps must be in [1, 1000], got {fps}")
    out = pathlib.Path(out)
    runs.check_file_destination(out, example="flight.glb")
    flights = [replay.load(run_dir) for run_dir in run_dirs]
    document = flight_document(flights, fps, spacing_m)
    with runs.atomic_path(out) as temporary:
        document.save_binary(str(temporary))
    return out
