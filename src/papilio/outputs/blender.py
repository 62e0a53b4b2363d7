"""A papilio .glb opened in Blender at its own frame rate and frame range.

glTF keeps time in seconds and has no frame rate. Blender's glTF importer turns
seconds into frames at the scene's frame rate of the moment (24 frames/s unless
set), putting 0 s on frame 0, and leaves the scene's frame range as it was
(1-250 in a new file). papilio's export writes its sample rate and the
animation's length into the glTF scene's extras (``papilio_fps``, 1/s, and
``papilio_duration_s``, s; the importer makes them custom properties of the
Blender scene). import_flight reads them from the file, sets the frame rate
before importing, so that one sample falls on one frame, and the frame range
after.

This module runs inside Blender (or with the ``bpy`` module from PyPI): it
imports only bpy and the standard library. From a shell, with Blender's own
Python: ``blender --python src/papilio/outputs/blender.py -- flight.glb``.
"""

from __future__ import annotations

import json
import math
import os
import pathlib
import stat
import struct
import sys

import bpy


JSON_BYTES = 64 << 20
"""Largest JSON chunk of a .glb this reads, bytes (papilio's are a few kB)."""


def timing(path: str | pathlib.Path) -> tuple[float, float]:
    """The sample rate (1/s) and the animation's length (s) of a papilio .glb,
    from its scene's extras; raises ValueError for any other file (one that is not a
    regular file, or whose JSON chunk is longer than the file or than JSON_BYTES)."""
    with open(path, "rb") as glb:
        if not stat.S_ISREG(os.fstat(glb.fileno()).st_mode):
            raise ValueError(f"{path} is not a regular file")
        header = glb.read(20)
        if len(header) < 20 or header[:4] != b"glTF" or header[16:20] != b"JSON":
            raise ValueError(f"{path} is not a glTF binary (.glb)")
        length = struct.unpack_from("<I", header, 12)[0]
        if length > min(JSON_BYTES, os.fstat(glb.fileno()).st_size - 20):
            raise ValueError(f"{path} is not a glTF binary (.glb): its JSON chunk is cut short"
                             " or too long")
        document = json.loads(glb.read(length))
    scenes = document.get("scenes") or [{}]
    extras = scenes[document.get("scene", 0)].get("extras") or {}
    if "papilio_fps" not in extras or "papilio_duration_s" not in extras:
        raise ValueError(f"{path} has no papilio_fps and papilio_duration_s in its scene's"
                         " extras: export it again with papilio export --format glb")
    return float(extras["papilio_fps"]), float(extras["papilio_duration_s"])


def import_flight(path: str | pathlib.Path) -> bpy.types.Scene:
    """Import a papilio .glb into the current scene and set the scene's frame rate
    to the export's sample rate (rounded: Blender's is a whole number of frames
    per second) and its frame range to the animation's, frame 0 to the last.
    Returns the scene."""
    fps, duration_s = timing(path)
    scene = bpy.context.scene
    scene.render.fps = round(fps)
    scene.render.fps_base = 1.0  # the importer multiplies by it, Blender's playback divides
    bpy.ops.import_scene.gltf(filepath=str(path))
    scene.frame_start = 0
    scene.frame_end = math.ceil(duration_s * scene.render.fps - 1e-6)  # the last sample's frame
    scene.frame_set(0)
    return scene


if __name__ == "__main__":  # as Blender runs it: blender --python blender.py -- FLIGHT.glb
    arguments = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    if len(arguments) != 1:
        sys.exit("usage: blender --python blender.py -- FLIGHT.glb")
    import_flight(arguments[0])
