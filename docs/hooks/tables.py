"""mkdocs hook: tables generated at build time from papilio's own declarations.

- ``<!-- config-tables -->`` becomes one table per config section (key, unit, default of the
  ``ooe2009`` preset, value of the ``swallowtail`` preset where it differs), read from
  ``papilio.config.schema``: its sections and keys in the order a run's ``config.toml`` writes
  them, each default from the section's parameter dataclass.
- ``<!-- subpackage-table -->`` becomes the table of papilio's subpackages and the first line
  of each one's docstring.
- ``<!-- drive-state-table -->`` becomes the table of the papilio.drive plugin's plugin_state
  slots and its status codes, as the installed library lays them out.

The installed package is imported, so the tables follow the code.
"""

from __future__ import annotations

import importlib
import math

SUBPACKAGES = ("physics", "control", "flight", "tasks", "compiled", "config", "runs", "outputs",
               "experiments", "env", "cli")

# a key's unit from its name's suffix, longest first
UNITS = (("_kg_m3", "kg/m³"), ("_w_kg", "W/kg"), ("_m_s", "m/s"), ("_rad_s", "rad/s"),
         ("_deg_s", "deg/s"), ("_per_s", "1/s"), ("_hz", "Hz"), ("_deg", "deg"), ("_rad", "rad"),
         ("_kg", "kg"), ("_m", "m"), ("_s", "s"))


def _schema():
    return importlib.import_module("papilio.config.schema")


def unit(key: str) -> str:
    for suffix, name in UNITS:
        if key.endswith(suffix):
            return name
    return ""


def _value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, float):
        return "inf" if math.isinf(value) else repr(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    return str(value)


def sections() -> dict[str, dict[str, object]]:
    """Every section's keys with their defaults, as a run's config.toml writes them.

    schema.sections() where the schema has it; until then the section names of its key
    declarations (_SECTIONS) and the TOML form of the default RunConfig (to_dict)."""
    schema = _schema()
    if hasattr(schema, "sections"):
        return schema.sections()
    table = schema.to_dict(schema.RunConfig())
    return {name: table[name] for name in schema._SECTIONS}


def _swallowtail() -> dict[str, dict[str, object]]:
    schema = _schema()
    table = schema.to_dict(schema.from_dict({"preset": "swallowtail"}))
    return {name: table[name] for name in table if isinstance(table[name], dict)}


def config_tables() -> str:
    swallowtail = _swallowtail()
    out = []
    for section, keys in sections().items():
        out += [f"### `[{section}]`", "", "| key | unit | default (`ooe2009`) | `swallowtail` |",
                "|---|---|---|---|"]
        for key, default in keys.items():
            other = swallowtail.get(section, {}).get(key, default)
            shown = "" if other == default else f"`{_value(other)}`"
            out.append(f"| `{key}` | {unit(key)} | `{_value(default)}` | {shown} |")
        out.append("")
    return "\n".join(out)


def subpackage_table() -> str:
    out = ["| subpackage | owns |", "|---|---|"]
    for name in SUBPACKAGES:
        module = importlib.import_module(f"papilio.{name}")
        doc = (module.__doc__ or "").strip().splitlines()
        page = "env-cli" if name in ("env", "cli") else name
        out.append(f"| [`papilio.{name}`]({page}.md) | {doc[0] if doc else ''} |")
    return "\n".join(out) + "\n"


def drive_state_table() -> str:
    drive = importlib.import_module("papilio.compiled.drive")
    out = ["| slot | offset | size |", "|---|---|---|"]
    for name, (offset, size) in sorted(drive.STATE_SLOTS.items(), key=lambda item: item[1]):
        out.append(f"| `{name}` | {offset} | {size} |")
    out.append(f"| the network's weights (`WEIGHTS`) | {drive.WEIGHTS} | as the network takes |")
    statuses = ", ".join(f"{status.value} `{status.name.lower()}`" for status in drive.Status)
    return "\n".join(out) + f"\n\nThe `status` slot's values: {statuses}.\n"


def on_page_markdown(markdown: str, page, config, files) -> str:
    if "<!-- config-tables -->" in markdown:
        markdown = markdown.replace("<!-- config-tables -->", config_tables())
    if "<!-- subpackage-table -->" in markdown:
        markdown = markdown.replace("<!-- subpackage-table -->", subpackage_table())
    if "<!-- drive-state-table -->" in markdown:
        markdown = markdown.replace("<!-- drive-state-table -->", drive_state_table())
    return markdown
