"""The viewer bundle that ships in the package is generated: it must be what a fresh
build of web/ gives, byte for byte (rebuild it with `make viewer`)."""

import pathlib
import subprocess

WEB = pathlib.Path(__file__).resolve().parents[1] / "web"
SHIPPED = pathlib.Path(__file__).resolve().parents[1] / "src/papilio/outputs/viewer_page"


def test_the_shipped_bundle_is_a_fresh_build_of_web(tmp_path):
    out = tmp_path / "viewer.js"
    subprocess.run(["node", str(WEB / "build.mjs"), str(out)], check=True, timeout=120)
    shipped = (SHIPPED / "viewer.js").read_bytes()
    assert shipped.startswith(b"// GENERATED from web/src/viewer.js")
    assert out.read_bytes() == shipped, "the bundle is stale: run `make viewer` and commit it"
    assert (tmp_path / "viewer.js.LEGAL.txt").read_bytes() == (
        SHIPPED / "viewer.js.LEGAL.txt").read_bytes()
