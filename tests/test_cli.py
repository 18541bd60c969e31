"""The command line's cases from issue 17: check casts as render does; sensors refuses what attach
refuses; bad options end in one line and exit 2; --version; nothing of Warp on stdout."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from raysensor.cli import main

ROOT = Path(__file__).parent.parent
MODEL = """<mujoco><worldbody><geom name="floor" type="plane" size="0 0 1"/>
  <geom type="sphere" size="0.5" pos="2 0 0.5"/>
  <body name="robot" pos="0 0 0.5"><geom name="shell" type="sphere" size="0.2"/>
    <camera name="eye" pos="0 0 0" xyaxes="0 -1 0 0 0 1"/><site name="lidar" pos="0 0 0.3"/></body>
</worldbody>{extra}</mujoco>"""


@pytest.fixture
def model_file(tmp_path):
    def write(extra=""):
        path = tmp_path / "m.xml"
        path.write_text(MODEL.format(extra=extra))
        return str(path)
    return write


def test_check_casts_cameras_as_render_does(model_file, capsys):
    """A camera without a resolution was checked with one ray, excluding its whole body (the shell it
    sits in and anything else of the robot); now with render's size and exclusion."""
    assert main(["check", model_file(), "--rays", "200"]) == 0
    out = capsys.readouterr().out
    assert "camera 'eye' (32x24 pixel rays)" in out and "OK" in out


@pytest.mark.parametrize("argv, words", [
    (["check", "{m}", "--seed", "-1"], "--seed must be >= 0"),
    (["render", "{m}", "--camera", "eye", "--geomgroup", ""], "--geomgroup must be comma-separated"),
    (["render", "{m}", "--camera", "eye", "-o", "{tmp}/x.jpg"], "-o must name a .png"),
    (["scan", "{m}", "--site", "7"], "site id must be in"),
])
def test_bad_options_are_one_line_and_exit_2(argv, words, model_file, tmp_path, capsys):
    argv = [a.format(m=model_file(), tmp=tmp_path) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x.jpg").exists()


def test_site_and_camera_take_ids_alike(model_file, tmp_path, capsys):
    assert main(["scan", model_file(), "--site", "0", "-o", str(tmp_path / "s.ply")]) == 0
    assert main(["render", model_file(), "--camera", "0", "-o", str(tmp_path / "d.npy")]) == 0


def test_sensors_refuses_what_attach_refuses(model_file, capsys):
    extra = """<sensor><user name="l" objtype="site" objname="lidar" needstage="pos" datatype="real" dim="28800"/>
      </sensor><custom><text name="raysensor:l" data="lidar bodyexclude=nobody"/></custom>"""
    assert main(["sensors", model_file(extra)]) == 2
    assert "bodyexclude: the model has no body named 'nobody'" in capsys.readouterr().err


def test_version(capsys):
    with pytest.raises(SystemExit) as done:
        main(["--version"])
    assert done.value.code == 0 and capsys.readouterr().out.startswith("raysensor ")


def test_library_prints_nothing_on_stdout():
    code = """
import mujoco, raysensor as rs
from raysensor.bench.models import spheres_model
model = spheres_model(3); data = mujoco.MjData(model); mujoco.mj_forward(model, data)
rs.DepthCamera(model, "cam", 16, 12).render(data); rs.Lidar(model, body=0, pattern=[[1, 0, 0]]).scan(data)
"""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, env=env)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout == ""


def test_installed_versions_meet_the_declared_floors():
    """The suite runs on what pyproject.toml declares as the oldest versions it supports."""
    import re

    import mujoco
    import warp

    text = (ROOT / "pyproject.toml").read_text()
    declared = dict(re.findall(r'"([\w-]+)>=([\d.]+)', text))
    ceilings = dict(re.findall(r'"([\w-]+)>=[\d.]+,<([\d.]+)"', text))
    for name, version in (("mujoco", mujoco.__version__), ("warp-lang", warp.config.version)):
        floor = tuple(int(x) for x in declared[name].split("."))
        assert tuple(int(x) for x in version.split(".")[:len(floor)]) >= floor, (name, version)
        if name in ceilings:
            ceiling = tuple(int(x) for x in ceilings[name].split("."))
            assert tuple(int(x) for x in version.split(".")[:len(ceiling)]) < ceiling, (name, version)
