"""The README's MJCF example works as printed."""

import math
import pathlib
import re

import mujoco
import pytest

README = pathlib.Path(__file__).resolve().parents[1] / "README.md"


def test_readme_mjcf_example_falls_at_its_terminal_velocity():
    blocks = re.findall(r"```xml\n(.*?)```", README.read_text(), flags=re.S)
    assert blocks, "README has no ```xml block"
    model = mujoco.MjModel.from_xml_string(blocks[0])
    data = mujoco.MjData(model)
    while data.time < 20:
        mujoco.mj_step(model, data)
    expected = math.sqrt(2 * 0.001 * 9.81 / (1.28 * 2.2 * 0.1 * 0.1))
    assert expected == pytest.approx(0.835, abs=5e-4)  # the figure the README states
    assert -data.qvel[2] == pytest.approx(expected, rel=1e-6)


def test_readme_swallowtail_table_covers_every_key_of_the_preset():
    from papilio.config import presets
    text = README.read_text()
    table = text[text.index("## The `swallowtail` preset"):text.index("## Aerodynamics")]
    for key in presets.sources("swallowtail"):  # rows name `section.key`, or `key` after one
        field = key.split(".")[1]
        assert f"`{key}`" in table or f", `{field}`" in table, key


def test_readme_gymnasium_examples_run():
    """The README's two python blocks of the Gymnasium section, the training one
    shortened to 2 generations of 4 candidates over 50 steps."""
    text = README.read_text()
    section = text[text.index("## Gymnasium environments"):text.index("## Video and glTF")]
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    assert len(blocks) == 2
    exec(compile(blocks[0], "README first env example", "exec"), {})
    short = blocks[1].replace("POPULATION, GENERATIONS, STEPS = 16, 40, 3000",
                              "POPULATION, GENERATIONS, STEPS = 4, 2, 50")
    assert short != blocks[1]
    exec(compile(short, "README pycma example", "exec"), {})
