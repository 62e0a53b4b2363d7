"""The code of README.md and of the docs works as printed.

A block is picked by an HTML comment on the line before it (blank lines between are allowed),
not by the headings around it:

- ``<!-- docs-test: exec NAME -->`` before a python block: executed; blocks with the same NAME
  on one page run in order in one namespace, in a temporary working directory;
- ``<!-- docs-test: check NAME -->`` before a block or a table: handed to the check of that
  name below (CHECKS).
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
import re
import subprocess
import tomllib

import mujoco
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
PAGES = [README, *sorted((ROOT / "docs").rglob("*.md"))]
MARKER = re.compile(r"^<!-- docs-test: (exec|check) ([a-z0-9-]+) -->\s*$")
FENCE = re.compile(r"^```(\w*)")


@dataclasses.dataclass(frozen=True)
class Block:
    page: pathlib.Path
    line: int  # of the marker, 1-based
    kind: str  # exec or check
    name: str
    lang: str  # the fence's language; "table" for a table
    text: str

    def where(self) -> str:
        return f"{self.page.relative_to(ROOT)}:{self.line}"


def blocks_of(page: pathlib.Path) -> list[Block]:
    lines = page.read_text().splitlines()
    found = []
    for i, line in enumerate(lines):
        marker = MARKER.match(line)
        if not marker:
            continue
        j = i + 1
        while j < len(lines) and not lines[j].strip():
            j += 1
        fence = FENCE.match(lines[j]) if j < len(lines) else None
        if fence:
            end = next(k for k in range(j + 1, len(lines)) if lines[k].startswith("```"))
            lang, text = fence.group(1), "\n".join(lines[j + 1:end]) + "\n"
        elif j < len(lines) and lines[j].startswith("|"):
            end = j
            while end < len(lines) and lines[end].startswith("|"):
                end += 1
            lang, text = "table", "\n".join(lines[j:end]) + "\n"
        else:
            lang, text = "", ""
        found.append(Block(page, i + 1, marker.group(1), marker.group(2), lang, text))
    return found


BLOCKS = [block for page in PAGES for block in blocks_of(page)]
EXEC_GROUPS: dict[tuple[pathlib.Path, str], list[Block]] = {}
for _block in BLOCKS:
    if _block.kind == "exec":
        EXEC_GROUPS.setdefault((_block.page, _block.name), []).append(_block)


def the_block(name: str) -> Block:
    matches = [b for b in BLOCKS if b.kind == "check" and b.name == name]
    assert len(matches) == 1, f"check {name!r}: {len(matches)} blocks marked for it"
    return matches[0]


# -- the checks ---------------------------------------------------------------------------


def check_mjcf_terminal_velocity(block: Block, tmp_path: pathlib.Path) -> None:
    """The aerodynamics page's MJCF: a plate that falls at its terminal velocity."""
    assert block.lang == "xml"
    model = mujoco.MjModel.from_xml_string(block.text)
    data = mujoco.MjData(model)
    while data.time < 20:
        mujoco.mj_step(model, data)
    expected = math.sqrt(2 * 0.001 * 9.81 / (1.28 * 2.2 * 0.1 * 0.1))
    assert expected == pytest.approx(0.835, abs=5e-4)  # the figure the page states
    assert "0.835 m/s" in block.page.read_text()
    assert -data.qvel[2] == pytest.approx(expected, rel=1e-6)


def check_swallowtail_sources(block: Block, tmp_path: pathlib.Path) -> None:
    """The swallowtail table names every key the preset sets: rows name `section.key`, or
    `key` after one."""
    from papilio.config import presets
    assert block.lang == "table"
    for key in presets.sources("swallowtail"):
        field = key.split(".")[1]
        assert f"`{key}`" in block.text or f", `{field}`" in block.text, key


def check_gym_pycma(block: Block, tmp_path: pathlib.Path) -> None:
    """The pycma example, shortened to 2 generations of 4 candidates over 50 steps."""
    assert block.lang == "python"
    short = block.text.replace("POPULATION, GENERATIONS, STEPS = 16, 30, 3000",
                               "POPULATION, GENERATIONS, STEPS = 4, 2, 50")
    assert short != block.text
    exec(compile(short, block.where(), "exec"), {})


def check_sweep_spec(block: Block, tmp_path: pathlib.Path) -> None:
    """The sweeps page's spec is valid: a grid of 16 points."""
    from papilio.experiments import sweep_spec
    assert block.lang == "toml"
    spec = sweep_spec.parse_spec(tomllib.loads(block.text))
    assert (spec.mode, spec.size, spec.metric) == ("grid", 16, "sim_time_s")
    assert spec.points(tmp_path)[13].values == (0.0, 0.375)


def check_drive_rollout(block: Block, tmp_path: pathlib.Path) -> None:
    """The compiled drive's example flies `papilio model --weights cruise` with mujoco alone,
    shortened to its first second."""
    from papilio import cli
    assert block.lang == "python"
    assert cli.main(["model", "--preset", "swallowtail", "--weights", "cruise",
                     "--out", str(tmp_path / "cruise.xml")]) == 0
    short = block.text.replace("nstep=round(10 / m.opt.timestep)", "nstep=round(1 / m.opt.timestep)")
    assert short != block.text
    namespace: dict = {}
    exec(compile(short, block.where(), "exec"), namespace)
    model = namespace["m"]
    assert namespace["status"] == 0  # still flying
    assert namespace["steps"] == round(1 / model.opt.timestep)


CHECKS = {
    "mjcf-terminal-velocity": check_mjcf_terminal_velocity,
    "swallowtail-sources": check_swallowtail_sources,
    "gym-pycma": check_gym_pycma,
    "sweep-spec": check_sweep_spec,
    "drive-rollout": check_drive_rollout,
}


# -- the tests ----------------------------------------------------------------------------


def test_every_marker_names_a_known_check_and_precedes_a_block():
    for block in BLOCKS:
        assert block.lang, f"{block.where()}: no code block or table after the marker"
        if block.kind == "exec":
            assert block.lang == "python", f"{block.where()}: exec needs a python block"
        else:
            assert block.name in CHECKS, f"{block.where()}: unknown check {block.name!r}"
    for name in CHECKS:
        the_block(name)  # each check finds exactly one block


@pytest.mark.parametrize("name", sorted(CHECKS))
def test_check(name, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    CHECKS[name](the_block(name), tmp_path)


@pytest.mark.parametrize("group", sorted(EXEC_GROUPS, key=str),
                         ids=lambda g: f"{g[0].relative_to(ROOT)}:{g[1]}")
def test_exec_blocks_run(group, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": "__docs__"}
    for block in EXEC_GROUPS[group]:
        exec(compile(block.text, block.where(), "exec"), namespace)


def test_readme_is_short_and_its_links_resolve():
    text = README.read_text()
    assert len(text.splitlines()) <= 150
    links = re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text)
    local = [link for link in links if "://" not in link and not link.startswith("mailto:")]
    assert any(link.startswith("docs/") for link in local)
    for link in local:
        assert (ROOT / link).exists(), link


def test_make_test_builds_the_docs_strictly():
    plan = subprocess.run(["make", "-n", "-B", "test"], cwd=ROOT, capture_output=True,
                          text=True, check=True).stdout
    assert "mkdocs build --strict" in plan
    assert plan.index("mkdocs build --strict") < plan.index("pytest")
