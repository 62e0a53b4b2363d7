"""Loads the compiled ``papilio.aero`` and ``papilio.drive`` plugins into the running MuJoCo.

MuJoCo calls :func:`load_plugin` at ``import mujoco`` through the
``mujoco.plugins`` entry point, so any program that imports mujoco can load
MJCF that uses ``papilio.aero`` or ``papilio.drive``. Only the standard
library is imported here: this runs while ``mujoco`` itself is still being
imported.
"""

import ctypes
import os
import pathlib
import sys

_LIBRARY_NAME = {"darwin": "libpapilio_plugins.dylib", "win32": "papilio_plugins.dll"}.get(
        sys.platform, "libpapilio_plugins.so")

_library = None


def _libmujoco_path() -> pathlib.Path:
    import importlib.util

    spec = importlib.util.find_spec("mujoco")
    if spec is None or not spec.submodule_search_locations:
        raise ImportError("papilio.aero needs the mujoco package: pip install 'mujoco>=4.0.1,<4.1'")
    for location in spec.submodule_search_locations:
        for candidate in sorted(pathlib.Path(location).glob("libmujoco.so*")) + sorted(
                pathlib.Path(location).glob("libmujoco*.dylib")):
            return candidate
    raise ImportError(f"no libmujoco found in {list(spec.submodule_search_locations)}")


def library() -> ctypes.CDLL:
    """The plugin library, loaded (and the plugin registered) on first call."""
    global _library
    if _library is not None:
        return _library
    if sys.platform != "win32":
        # Promote the libmujoco that the mujoco package already loaded to global
        # scope, so that the plugin's MuJoCo symbols resolve against it.
        ctypes.CDLL(str(_libmujoco_path()), mode=os.RTLD_NOW | ctypes.RTLD_GLOBAL)
    path = pathlib.Path(__file__).with_name(_LIBRARY_NAME)
    if not path.exists():
        raise ImportError(
                f"papilio's compiled plugin {path} is missing: reinstall papilio with"
                " 'pip install .' so that it is built")
    lib = ctypes.CDLL(str(path))
    try:
        lib.papilio_header_version.restype = ctypes.c_int
        lib.papilio_aero_ncol.restype = ctypes.c_int
        lib.papilio_aero_npanel.restype = ctypes.c_int
        lib.papilio_aero_npanel.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int]
        lib.papilio_aero_panels.restype = ctypes.c_int
        lib.papilio_aero_panels.argtypes = [
                ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int, ctypes.c_void_p]
        lib.papilio_aero_loops.restype = ctypes.c_char_p
        lib.papilio_aero_loops.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int]
        lib.papilio_drive_curve.restype = ctypes.c_int
        lib.papilio_drive_curve.argtypes = [
                ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int, ctypes.c_double, ctypes.c_void_p]
        lib.papilio_drive_weights_offset.restype = ctypes.c_int
        lib.papilio_drive_state_slots.restype = ctypes.c_int
        lib.papilio_drive_state_slot.restype = ctypes.c_char_p
        lib.papilio_drive_state_slot.argtypes = [
                ctypes.c_int, ctypes.POINTER(ctypes.c_int), ctypes.POINTER(ctypes.c_int)]
        for function in (lib.papilio_drive_status_name, lib.papilio_drive_input_name):
            function.restype = ctypes.c_char_p
            function.argtypes = [ctypes.c_int]
        for function in (lib.papilio_aero_attribute, lib.papilio_drive_attribute):
            function.restype = ctypes.c_char_p
            function.argtypes = [ctypes.c_int]
        lib.papilio_aero_wind.restype = ctypes.c_int
        lib.papilio_aero_wind.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int,
                                          ctypes.c_double, ctypes.c_void_p, ctypes.c_void_p]
        lib.papilio_wind_modes.restype = None
        lib.papilio_wind_modes.argtypes = [ctypes.c_double, ctypes.c_double, ctypes.c_double,
                                           ctypes.c_int, ctypes.c_void_p]
    except AttributeError as error:  # a library built from other sources
        raise ImportError(f"papilio's compiled plugin {path} does not match its Python"
                          f" ({error}): reinstall papilio with 'pip install .'") from None
    _library = lib
    return lib


def check_version(runtime_version: int) -> None:
    """Raise if the plugin was compiled against another MuJoCo than the running one."""
    built = library().papilio_header_version()
    if built != runtime_version:
        raise ImportError(
                f"papilio.aero was compiled against MuJoCo {built} but MuJoCo"
                f" {runtime_version} is running: reinstall papilio (pip install"
                " --force-reinstall --no-deps papilio) to rebuild it")


def drive_state_slots() -> dict[str, tuple[int, int]]:
    """The named slots of a papilio.drive instance's plugin_state, as the
    compiled plugin lays them out: name -> (offset, size)."""
    lib, offset, size = library(), ctypes.c_int(), ctypes.c_int()
    slots = {}
    for i in range(lib.papilio_drive_state_slots()):
        name = lib.papilio_drive_state_slot(i, ctypes.byref(offset), ctypes.byref(size))
        slots[name.decode()] = (offset.value, size.value)
    return slots


def drive_status_names() -> tuple[str, ...]:
    """The names of papilio.drive's status codes 0, 1, ... (plugin_state slot "status")."""
    lib, names = library(), []
    while (name := lib.papilio_drive_status_name(len(names))) is not None:
        names.append(name.decode())
    return tuple(names)


def drive_input_names() -> tuple[str, ...]:
    """The names of papilio.drive's input kinds, in the order of plugin_state slot
    "observed" (papilio.control.signals.INPUTS' names)."""
    lib, names = library(), []
    while (name := lib.papilio_drive_input_name(len(names))) is not None:
        names.append(name.decode())
    return tuple(names)


def attributes(plugin: str) -> tuple[str, ...]:
    """The config attributes that the compiled plugin ("papilio.aero" or
    "papilio.drive") declares to MuJoCo."""
    lib = library()
    function = {"papilio.aero": lib.papilio_aero_attribute,
                "papilio.drive": lib.papilio_drive_attribute}[plugin]
    names = []
    while (name := function(len(names))) is not None:
        names.append(name.decode())
    return tuple(names)


def load_plugin() -> None:
    """Entry point of group ``mujoco.plugins``: registers ``papilio.aero`` and
    ``papilio.drive``."""
    library()
