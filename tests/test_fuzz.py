"""Property-based fuzzing of what papilio reads, through the real command (in this
process): mutated configs, targets files, data tables (keyframes, planform, body
profile), weights and checkpoints.

Whatever the input, the command ends with exit status 0, or 2 and one line on stderr
that starts ``papilio: error:``; it raises nothing (no traceback), prints no warning,
writes nothing under --out when it refuses (a refused resume leaves its run folder as
it was), and each case ends within CASE_S seconds and MEMORY_BYTES more memory.

The run's size: FUZZ_EXAMPLES cases per kind (default 30, under a minute for the
eight kinds); ``PAPILIO_FUZZ_EXAMPLES=300 pytest tests/test_fuzz.py`` runs a long one, and
``PAPILIO_FUZZ_REPORT=FILE`` appends each case's outcome to FILE as a JSON line.
"""

from __future__ import annotations

import collections
import contextlib
import io
import json
import math
import os
import pathlib
import resource
import shutil
import signal
import sys
import tempfile
import time

import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings, strategies as st

from papilio import cli
from papilio.config import schema as config
from papilio.runs import folders as runs

FUZZ_EXAMPLES = int(os.environ.get("PAPILIO_FUZZ_EXAMPLES", "30"))
REPORT = os.environ.get("PAPILIO_FUZZ_REPORT")
CASE_S = 60.0
"""The longest a case may take, s (the flights are 20 ms long, the optimisations one
generation of two particles)."""
MEMORY_BYTES = 2 << 30
"""The most a case may add to the process's address space, bytes."""
FLIGHT = ["--duration", "0.02", "--quiet"]
OPTIMIZE = ["--duration", "0.02", "--particles", "2", "--iterations", "1", "--threads", "1",
            "--quiet"]
OUTCOMES: collections.Counter = collections.Counter()

FUZZ = settings(max_examples=FUZZ_EXAMPLES, deadline=None, database=None,
                suppress_health_check=list(HealthCheck))


class Hang(Exception):
    """A case ran past CASE_S."""


@pytest.fixture(scope="module")
def place():
    """A folder of the hostile paths the cases name: a FIFO, a folder, a symlink to
    /dev/zero, a file over every limit (sparse), a file that is not UTF-8."""
    folder = pathlib.Path(tempfile.mkdtemp(prefix="papilio-fuzz-"))
    os.mkfifo(folder / "fifo")
    (folder / "folder").mkdir()
    (folder / "zero").symlink_to("/dev/zero")
    with open(folder / "huge", "wb") as file:
        file.truncate(200 << 20)
    (folder / "latin1.csv").write_bytes(b"phase,angle_deg\n0,\xe90\n")
    yield folder
    shutil.rmtree(folder)


@pytest.fixture(scope="module", autouse=True)
def bounded_memory():
    """The process's address space capped at its size now plus MEMORY_BYTES, so a case
    that would grow without bound raises MemoryError (a failure) instead."""
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    with open("/proc/self/statm") as statm:
        size = int(statm.read().split()[0]) * resource.getpagesize()
    limit = size + MEMORY_BYTES
    resource.setrlimit(resource.RLIMIT_AS, (limit if hard == resource.RLIM_INFINITY
                                            else min(limit, hard), hard))
    yield
    resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


def run(argv: list[str], kind: str) -> tuple[int, str, str]:
    """The command's exit status, stdout and stderr (file descriptors 1 and 2 too, so
    MuJoCo's own printing would show), within CASE_S."""
    streams = [tempfile.TemporaryFile(mode="w+b") for _ in range(2)]
    saved = [os.dup(1), os.dup(2)]

    def alarm(signum, frame):
        raise Hang(f"ran past {CASE_S} s")

    previous = signal.signal(signal.SIGALRM, alarm)
    sys.stdout.flush()
    sys.stderr.flush()
    os.dup2(streams[0].fileno(), 1)
    os.dup2(streams[1].fileno(), 2)
    out, err = io.StringIO(), io.StringIO()
    start = time.monotonic()
    try:
        signal.setitimer(signal.ITIMER_REAL, CASE_S)
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = cli.main(argv)
    except BaseException as error:  # a traceback, a hang, a MemoryError: the failure
        code = f"{type(error).__name__}: {error}"
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in saved:
            os.close(fd)
    raw = [stream.seek(0) or stream.read().decode(errors="replace") for stream in streams]
    for stream in streams:
        stream.close()
    outcome = ("exit 0" if code == 0 else "exit 2" if code == 2
               else "failure" if isinstance(code, str) else f"exit {code}")
    OUTCOMES[(kind, outcome)] += 1
    if REPORT:
        with open(REPORT, "a") as report:
            report.write(json.dumps({"kind": kind, "outcome": outcome, "argv": argv[:1],
                                     "wall_s": round(time.monotonic() - start, 3),
                                     "error": err.getvalue().strip()[:300]}) + "\n")
    assert not isinstance(code, str), f"{argv}: {code}"
    return code, out.getvalue() + raw[0], err.getvalue() + raw[1]


def check(code: int, out: str, err: str, argv: list[str]) -> None:
    """Exit 0, or 2 with one line; never a traceback or a warning."""
    assert code in (0, 2), (argv, code, err)
    assert "Traceback" not in out + err and "Warning" not in out + err, (argv, out, err)
    if code == 2:
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("papilio: error: "), (argv, err)
    else:
        assert err.strip() == "" or err.startswith("papilio: warning:"), (argv, err)


# ------------------------------------------------------------------ values

EDGE_FLOATS = [1e308, -1e308, 5e-324, -5e-324, 1e-308, 0.0, -0.0, 1e-12, 1e-6, 1e-3, 0.5,
               1.0, 2.0, 10.0, 1e3, 86400.0, 1e6, 1e9, 1e12, 1e30, math.inf, -math.inf,
               math.nan]
HUGE_INTS = [10**400, -(10**400), 2**63, -(2**63), 2**53 + 1, 10**6, 10**9]


def numbers() -> st.SearchStrategy:
    return st.one_of(st.sampled_from(EDGE_FLOATS), st.sampled_from(HUGE_INTS),
                     st.floats(allow_nan=True, allow_infinity=True),
                     st.floats(-1e3, 1e3), st.integers(-5, 40))


def strings(place: pathlib.Path) -> st.SearchStrategy:
    paths = [str(place / name) for name in ("fifo", "folder", "zero", "huge", "latin1.csv")]
    return st.one_of(st.sampled_from(["/dev/zero", "/dev/urandom", "", "none", "mlp", "cmaes",
                                      "quasisteady", "1-cos", "waypoints", "gust",
                                      "planform_papilio_xuthus.csv", "nonexistent.csv",
                                      "a\0b", "../../etc/passwd", *paths]),
                     st.text(max_size=20))


def values(place: pathlib.Path) -> st.SearchStrategy:
    scalar = st.one_of(numbers(), strings(place), st.booleans())
    return st.one_of(scalar, st.lists(numbers(), max_size=5),
                     st.lists(st.lists(numbers(), min_size=3, max_size=3), max_size=4),
                     st.lists(strings(place), max_size=3),
                     st.dictionaries(st.text(max_size=5), numbers(), max_size=2))


KNOWN = st.sampled_from([(section, key) for section, table in config.sections().items()
                         for key in table])
"""A (section, key) of the config."""
UNKNOWN = st.tuples(st.sampled_from([*config.SECTIONS, "nonsense"]),
                    st.text(min_size=1, max_size=8))
"""A key that the config does not have (mostly)."""


def plausible(section: str, key: str, place: pathlib.Path) -> st.SearchStrategy:
    """Values of the key's own kind within (or at the edges of) its declared bounds, of
    moderate size: configs that pass the checks, to fly."""
    declared = config.keys(section).get(key) if section in config.SECTIONS else None
    if declared is None:
        return values(place)
    declaration, kind = declared.declaration, declared.kind.name
    if declaration.choices:
        return st.sampled_from(declaration.choices)
    bounds = declaration.bounds
    scale = 180 / math.pi if declaration.degrees else 1.0
    low = max(bounds.low * scale, -1e3) if bounds else -1e3
    high = min(bounds.high * scale, 1e3) if bounds else 1e3
    number = st.one_of(st.floats(low, high), st.sampled_from([low, high]))
    if kind == "an integer":
        return st.integers(int(max(low, -5)), int(min(high, 40)))
    if kind == "a number":
        return number
    if kind == "true or false":
        return st.booleans()
    if kind == "a string":
        return strings(place)
    if kind.startswith("a list of points"):
        return st.lists(st.lists(st.floats(-2, 2), min_size=3, max_size=3), min_size=1,
                        max_size=4)
    if kind == "a list of integers":
        return st.lists(st.integers(1, 16), min_size=1, max_size=3)
    if kind == "a list of strings":
        from papilio.control import signals
        return st.lists(st.sampled_from([*signals.INPUTS, *signals.OUTPUTS]), min_size=1,
                        max_size=4)
    size = int(kind.split()[3]) if kind.startswith("a list of ") else 1
    return st.lists(number, min_size=size, max_size=size).map(sorted)


BASE = {"flight": {"duration_s": 0.02}, "search": {"particles": 2, "iterations": 1}}


def toml_text(table: dict) -> str | None:
    try:
        return tomli_w.dumps(table)
    except (TypeError, ValueError, OverflowError):
        return None  # a value TOML cannot hold (a NaN key, a mixed array)


def written(out: pathlib.Path) -> list[str]:
    """What is under out's name beside it: out, its staging folders, its lock."""
    return sorted(p.name for p in out.parent.iterdir()
                  if p.name.startswith((out.name, f".{out.name}")))


# ------------------------------------------------------------------ configs

@st.composite
def mutated_configs(draw, place):
    table = json.loads(json.dumps(BASE))
    for _ in range(draw(st.integers(1, 3))):
        # of 20: 2 an unknown key, 4 a hostile value of a known one, 14 one of its kind
        choice = draw(st.integers(0, 19))
        section, key = draw(UNKNOWN if choice < 2 else KNOWN)
        table.setdefault(section, {})
        if isinstance(table[section], dict):
            table[section][key] = draw(values(place) if choice < 6
                                       else plausible(section, key, place))
    if draw(st.integers(0, 9)) == 0:
        table["preset"] = draw(st.sampled_from(["ooe2009", "swallowtail", "monarch"]))
    return table


@pytest.mark.parametrize("command", ["fly", "optimize"])
def test_mutated_configs(tmp_path_factory, place, command):
    @FUZZ
    @given(table=mutated_configs(place),
           raw=st.one_of(*[st.none()] * 7, st.binary(min_size=1, max_size=64),
                         st.integers(1, 6000).map(lambda n: b"\n[z]\nv = " + b"7" * n)))
    def case(table, raw):
        folder = tmp_path_factory.mktemp("config")
        path = folder / "config.toml"
        text = toml_text(table)
        if raw is not None or text is None:
            path.write_bytes((text or "").encode() + (raw or b""))
        else:
            path.write_text(text)
        out = folder / "out"
        argv = [command, "--config", str(path), "--out", str(out),
                *(FLIGHT if command == "fly" else OPTIMIZE)]
        code, stdout, stderr = run(argv, f"{command} config")
        check(code, stdout, stderr, argv)
        if code == 2:
            assert written(out) == [], (argv, written(out))
    case()


# ------------------------------------------------------------------ targets files

@st.composite
def targets_files(draw):
    cell = st.one_of(st.sampled_from(["0.5", "0", "-1", "1e308", "nan", "inf", "x", "y", "z",
                                      "", " ", "1e-300", "0x10", "1_0", "\0", "\"1\""]),
                     st.floats(-10, 10).map(repr), st.text(max_size=6))
    point = st.lists(st.floats(-3, 3).map(repr), min_size=3, max_size=3)
    rows = draw(st.one_of(st.lists(st.one_of(point, point, point, st.lists(cell, max_size=5)),
                                   max_size=40),
                          st.lists(st.lists(cell, min_size=0, max_size=5), max_size=300)))
    lines = [",".join(row) for row in rows]
    if draw(st.booleans()):
        lines.insert(draw(st.integers(0, len(lines))), "x,y,z")
    if draw(st.booleans()):
        lines.insert(0, "# " + draw(st.text(max_size=20)))
    data = "\n".join(lines).encode("utf-8", errors="surrogatepass")
    return data + draw(st.one_of(st.just(b""), st.binary(max_size=16)))


def test_mutated_targets_files(tmp_path_factory, place):
    @FUZZ
    @given(data=targets_files())
    def case(data):
        folder = tmp_path_factory.mktemp("targets")
        path = folder / "course.csv"
        path.write_bytes(data)
        out = folder / "out"
        argv = ["fly", "--task", "waypoints", "--targets", str(path), "--out", str(out),
                *FLIGHT]
        code, stdout, stderr = run(argv, "targets")
        check(code, stdout, stderr, argv)
        if code == 2:
            assert written(out) == []
    case()


# ------------------------------------------------------------------ data tables

TABLES = {"flapping.keyframes": ("phase", "angle_deg"), "butterfly.planform": ("span_m", "chord_m"),
          "butterfly.body_profile": ("axial_m", "radius_m")}


def plausible_rows(key: str) -> st.SearchStrategy:
    """Rows of a table of its kind: keyframes with increasing phases, a star-shaped
    outline, a body profile closed at both ends (any sizes, near or far from sense)."""
    size = st.floats(1e-6, 10.0)
    if key == "flapping.keyframes":
        return st.lists(st.floats(0, 0.999999), min_size=3, max_size=20, unique=True).flatmap(
            lambda phases: st.lists(st.floats(-80, 95), min_size=len(phases),
                                    max_size=len(phases)).map(
                lambda angles: [(repr(p), repr(a)) for p, a in zip(sorted(phases), angles)]))
    if key == "butterfly.planform":
        return st.lists(st.floats(-math.pi / 2, math.pi / 2), min_size=3, max_size=20,
                        unique=True).flatmap(
            lambda turns: st.lists(size, min_size=len(turns), max_size=len(turns)).map(
                lambda radii: [(repr(r * math.cos(t)), repr(r * math.sin(t)))
                               for t, r in zip(sorted(turns, reverse=True), radii)]))
    return st.lists(st.floats(-1, 1), min_size=3, max_size=20, unique=True).flatmap(
        lambda axial: st.lists(size, min_size=len(axial), max_size=len(axial)).map(
            lambda radii: [(repr(x), repr(0.0 if i in (0, len(axial) - 1) else r))
                           for i, (x, r) in enumerate(zip(sorted(axial, reverse=True),
                                                          radii))]))


@st.composite
def tables(draw, key):
    cell = st.one_of(st.floats(-2, 2).map(repr), st.sampled_from(
        ["0", "1", "-1", "1e-300", "1e300", "nan", "inf", "", "0.999999999999", "x"]))
    hostile = st.lists(st.lists(cell, min_size=2, max_size=2).map(tuple), max_size=30)
    rows = draw(st.one_of(plausible_rows(key), plausible_rows(key), hostile))
    columns = ",".join(TABLES[key])
    header = draw(st.one_of(st.just(columns), st.just(columns), st.just(columns),
                            st.text(max_size=10)))
    lines = ["# " + draw(st.text(max_size=10)), header, *(",".join(row) for row in rows)]
    return "\n".join(lines).encode("utf-8", errors="surrogatepass")


@pytest.mark.parametrize("key", sorted(TABLES))
def test_mutated_data_tables(tmp_path_factory, place, key):
    @FUZZ
    @given(data=tables(key))
    def case(data):
        folder = tmp_path_factory.mktemp("table")
        path = folder / "table.csv"
        path.write_bytes(data)
        out = folder / "out"
        argv = ["fly", "--set", f"{key}={path}", "--out", str(out), *FLIGHT]
        code, stdout, stderr = run(argv, f"{key} table")
        check(code, stdout, stderr, argv)
        if code == 2:
            assert written(out) == []
    case()


# ------------------------------------------------------------------ weights and checkpoints

@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A finished optimisation of two generations (PSO) and its config."""
    folder = tmp_path_factory.mktemp("trained")
    cfg = folder / "small.toml"
    cfg.write_text(tomli_w.dumps({"flight": {"duration_s": 0.02},
                                  "search": {"particles": 2, "iterations": 2}}))
    out = folder / "run"
    assert cli.main(["optimize", "--config", str(cfg), "--out", str(out), "--quiet",
                     "--threads", "1"]) == 0
    return out


def paths_of(value, prefix=()):
    """Every path into a JSON value (keys and indices), the root's included."""
    yield prefix
    if isinstance(value, dict):
        for key, item in value.items():
            yield from paths_of(item, (*prefix, key))
    elif isinstance(value, list):
        for index, item in enumerate(value[:4]):
            yield from paths_of(item, (*prefix, index))


def replaced(value, path, new):
    if not path:
        return new
    copy = value.copy()
    copy[path[0]] = replaced(value[path[0]], path[1:], new)
    return copy


@st.composite
def mutated_json(draw, original, place):
    """original with one to three of its parts replaced, dropped or cut; now and then
    its text cut short or with bytes of garbage."""
    value = original
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(list(paths_of(value))))
        if path and draw(st.integers(0, 4)) == 0:  # drop it
            parent = value
            for step in path[:-1]:
                parent = parent[step]
            if isinstance(parent, dict):
                value = replaced(value, path[:-1], {k: v for k, v in parent.items()
                                                    if k != path[-1]})
            continue
        value = replaced(value, path, draw(st.one_of(values(place), st.floats(-3, 3))))
    try:
        text = json.dumps(value)
    except (TypeError, ValueError, OverflowError):
        text = json.dumps(original)
    cut = draw(st.one_of(st.none(), st.integers(0, len(text))))
    data = text[:cut].encode() if cut is not None else text.encode()
    return data + draw(st.one_of(st.just(b""), st.just(b""), st.binary(max_size=16)))


def test_mutated_weights(tmp_path_factory, place, trained):
    original = json.loads((trained / runs.WEIGHTS).read_text())

    @FUZZ
    @given(data=mutated_json(original, place))
    def case(data):
        folder = tmp_path_factory.mktemp("weights")
        shutil.copy(trained / runs.CONFIG, folder / runs.CONFIG)
        (folder / runs.WEIGHTS).write_bytes(data)
        out = folder / "out"
        argv = ["fly", "--weights", str(folder), "--out", str(out), *FLIGHT]
        code, stdout, stderr = run(argv, "weights")
        check(code, stdout, stderr, argv)
        if code == 2:
            assert written(out) == []
    case()


def test_mutated_checkpoints(tmp_path_factory, place, trained):
    original = json.loads((trained / runs.CHECKPOINT).read_text())

    @FUZZ
    @given(data=mutated_json(original, place))
    def case(data):
        folder = tmp_path_factory.mktemp("checkpoint") / "run"
        shutil.copytree(trained, folder)
        (folder / runs.CHECKPOINT).write_bytes(data)
        before = {p.name: p.read_bytes() for p in folder.iterdir()}
        argv = ["optimize", "--resume", str(folder), "--quiet", "--threads", "1"]
        code, stdout, stderr = run(argv, "checkpoint")
        check(code, stdout, stderr, argv)
        if code == 2:
            assert {p.name: p.read_bytes() for p in folder.iterdir()} == before
    case()


def teardown_module():
    if OUTCOMES:
        print("\nfuzz outcomes: " + ", ".join(f"{kind} {outcome}: {count}" for
                                               (kind, outcome), count in sorted(
                                                   OUTCOMES.items())))
