"""A finished sweep's tables and figure: results.csv (one row per point, in
order, floats exact), timing.csv (each point's wall time) and sweep.png."""

from __future__ import annotations

import csv
import io
import json
import math
import pathlib
from typing import Any

import numpy as np

from papilio.experiments.sweep_spec import METRICS, SweepSpec
from papilio.outputs import plots
from papilio.runs import folders as runs


def columns(spec: SweepSpec) -> list[str]:
    """The columns of results.csv."""
    return ["index", *(axis.key for axis in spec.axes), "status", "error", "terminated",
            "failure", *METRICS, "config"]


def _cell(value: Any) -> str:
    """A value as results.csv writes it: floats exactly (repr), lists and tables as JSON."""
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, dict)):
        return json.dumps(value, separators=(",", ":"))
    return str(value)


def write_results(path: pathlib.Path, spec: SweepSpec, records: list[dict]) -> None:
    """results.csv: one row per point in order; the config column holds the full
    config of a point that flew and the overrides of one whose config was refused."""
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(columns(spec))
    for r in records:
        writer.writerow([_cell(v) for v in (
            r["index"], *r["values"], r["status"], r["error"], r.get("terminated"),
            r.get("failure"), *(r.get(m) for m in METRICS), r.get("config", r["point"]))])
    runs.write_text(path, text.getvalue())


def write_timing(path: pathlib.Path, records: list[dict]) -> None:
    """timing.csv: each point's wall time, s (kept out of results.csv: it differs
    from run to run)."""
    runs.write_text(path, "index,wall_s\n" + "".join(
        f"{r['index']},{r['wall_s']!r}\n" for r in records))


def write_plot(path: pathlib.Path, spec: SweepSpec, records: list[dict]) -> None:
    """sweep.png: the spec's metric over the points (NaN for refused configs)."""
    metric = np.array([r.get(spec.metric, math.nan) for r in records], dtype=float)
    with runs.atomic_path(path, suffix=".png") as target:
        plots.sweep([axis.key for axis in spec.axes], [tuple(r["values"]) for r in records],
                    metric, spec.metric, target)
