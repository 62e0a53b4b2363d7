"""The MJCF that `papilio model` writes works in plain MuJoCo, papilio not imported."""

import subprocess
import sys
import textwrap

from papilio import cli

STEP_WITH_MUJOCO_ONLY = textwrap.dedent("""
    import sys
    import mujoco
    import numpy as np
    assert "papilio.physics.model" not in sys.modules  # only the entry point ran
    m = mujoco.MjModel.from_xml_path(sys.argv[1])
    d = mujoco.MjData(m)
    flap = [m.actuator(name).id for name in ("flap_left", "flap_right")]
    peak = 0.0
    for step in range(1200):  # one 10 Hz wingbeat, wings driven by the servos
        d.ctrl[flap] = 1.2 * np.cos(2 * np.pi * 10 * d.time)
        mujoco.mj_step(m, d)
        aero = d.qfrc_passive[:3]  # free joint: no springs or dampers, so all aerodynamic
        peak = max(peak, float(np.abs(aero).max()))
    print(peak, int(np.isfinite(d.qpos).all()))
""")


def test_written_mjcf_flies_in_a_fresh_mujoco(tmp_path):
    xml = tmp_path / "butterfly.xml"
    assert cli.main(["model", "--out", str(xml)]) == 0
    text = xml.read_text()
    assert 'plugin="papilio.aero"' in text and '<plugin instance="aero"/>' in text
    result = subprocess.run([sys.executable, "-c", STEP_WITH_MUJOCO_ONLY, str(xml)],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    peak, finite = result.stdout.split()
    assert float(peak) > 1e-3  # mN-scale flapping force on the body, in qfrc_passive
    assert finite == "1"


def test_mjcf_without_the_plugin_feels_no_air(tmp_path):
    xml = tmp_path / "butterfly.xml"
    assert cli.main(["model", "--out", str(xml)]) == 0
    vacuum = tmp_path / "vacuum.xml"
    vacuum.write_text(xml.read_text().replace('<plugin instance="aero"/>', ""))
    result = subprocess.run([sys.executable, "-c", STEP_WITH_MUJOCO_ONLY, str(vacuum)],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert float(result.stdout.split()[0]) == 0.0
