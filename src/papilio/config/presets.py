"""Named presets: TOML overlays of a run configuration, every number with its source.

A preset is a file ``papilio/data/presets/NAME.toml`` holding config sections
(``[butterfly]``, ``[flapping]``, ``[aero]``, ``[flight]``, ...) and a
``[sources]`` table that gives, for every key the preset sets, where its value
comes from (a publication, the paper, or "assumption: ..."). Every data file a
preset names (planform, body profile, flapping keyframes) must carry a
``# Source:`` or ``# Provenance:`` comment line. ``ooe2009`` sets nothing: the
defaults of papilio's parameter classes are the paper's, each with its source
in its docstring. papilio.config.schema applies a preset's keys before a config's own.
"""

from __future__ import annotations

from typing import Any

from papilio import files
from papilio.data import DATA_DIR
from papilio.physics import morphology

PRESET_DIR = DATA_DIR / "presets"
DATA_KEYS = {("butterfly", "planform"), ("butterfly", "body_profile"), ("look", "outline"),
             ("flapping", "keyframes")}
"""Keys whose values name data files."""
SOURCE_MARKERS = ("# source:", "# provenance:")


class PresetError(ValueError):
    """A preset is unknown or breaks the rules above; the message says which."""


def names() -> tuple[str, ...]:
    """The known presets, sorted."""
    return tuple(sorted(path.stem for path in PRESET_DIR.glob("*.toml")))


def _read(name: str) -> dict[str, Any]:
    path = PRESET_DIR / f"{name}.toml"
    if name not in names():
        raise PresetError(f"unknown preset {name!r}; choose one of: {', '.join(names())}")
    return files.read_toml(path, "preset file", PresetError)


def check(table: dict[str, Any], name: str) -> None:
    """Raise PresetError unless every key of table has a source and every data
    file it names carries a source line."""
    sources = table.get("sources", {})
    for section, keys in table.items():
        if section == "sources":
            continue
        if not isinstance(keys, dict):
            raise PresetError(f"preset {name}: [{section}] must be a table of keys")
        for key, value in keys.items():
            source = sources.get(f"{section}.{key}")
            if not (isinstance(source, str) and source.strip()):
                raise PresetError(f"preset {name}: {section}.{key} has no source: add"
                                  f" \"{section}.{key}\" = \"...\" to its [sources] table")
            if (section, key) in DATA_KEYS:
                check_data_file(value, f"preset {name}: {section}.{key}")
    for key in sources:
        section, _, field = key.partition(".")
        if field not in table.get(section, {}):
            raise PresetError(f"preset {name}: [sources] names {key}, which it does not set")


def check_data_file(name: str, what: str) -> None:
    """Raise PresetError unless the data file has a '# Source:' or '# Provenance:' line."""
    path = morphology.resolve_data_file(name)
    lines = files.read_text(path, morphology.MAX_TABLE_BYTES, f"{what}: the data file",
                            PresetError).splitlines()
    if not any(line.strip().lower().startswith(SOURCE_MARKERS) for line in lines):
        raise PresetError(f"{what}: the data file {path} has no '# Source:' or"
                          " '# Provenance:' line saying where its numbers come from")


def overlay(name: str) -> dict[str, Any]:
    """The config sections that preset name sets (without its sources), checked."""
    table = _read(name)
    check(table, name)
    return {section: keys for section, keys in table.items() if section != "sources"}


def sources(name: str) -> dict[str, str]:
    """Each key the preset sets ('section.key') and its source."""
    table = _read(name)
    check(table, name)
    return dict(table.get("sources", {}))
