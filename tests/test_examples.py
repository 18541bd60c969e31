"""Every example runs to completion as a script (`python examples/NAME.py`)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parent.parent
EXAMPLES = sorted((ROOT / "examples").glob("*.py"))
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}  # this checkout's raysensor, installed or not


def test_there_are_examples():
    assert {"mobile_base_lidar.py", "regression_vs_mj_ray.py", "dm_control_style_depth.py",
            "sensors_in_the_model.py"} <= {p.name for p in EXAMPLES}


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.name)
def test_example_runs(path, tmp_path):
    if path.name == "livox_overlay.py":
        from test_overlay import renderer_works
        if renderer_works() is not None:
            pytest.skip(f"no OpenGL context for mujoco.Renderer: {renderer_works()}")
    done = subprocess.run([sys.executable, str(path)], cwd=tmp_path, capture_output=True, text=True, timeout=120,
                          env=ENV)
    assert done.returncode == 0, f"{path.name} exited {done.returncode}:\n{done.stdout[-2000:]}\n{done.stderr[-2000:]}"
    assert done.stdout.strip(), f"{path.name} printed nothing"


def test_regression_example_passes_on_a_humanoid(tmp_path):
    """The example judges the lidar with the tolerance model: it passes on a humanoid-like model whose
    turned sites made the exact comparison fail by one ulp."""
    from humanoid import HUMANOID_XML

    model = tmp_path / "humanoid.xml"
    model.write_text(HUMANOID_XML)
    path = Path(__file__).parent.parent / "examples" / "regression_vs_mj_ray.py"
    done = subprocess.run([sys.executable, str(path), str(model)], cwd=tmp_path, capture_output=True, text=True,
                          timeout=120, env=ENV)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-2000:]
    assert "3 passed, 0 failed" in done.stdout


def test_dm_control_style_example_sees_the_body_and_agrees_with_mj_ray(tmp_path):
    """The dm_control-style example: its trackcom camera sees the runner, writes both images, and every
    sampled pixel agrees with mj_ray."""
    import re

    path = Path(__file__).parent.parent / "examples" / "dm_control_style_depth.py"
    done = subprocess.run([sys.executable, str(path), str(tmp_path / "out")], cwd=tmp_path, capture_output=True,
                          text=True, timeout=120, env=ENV)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-2000:]
    body = float(re.search(r"([\d.]+)% on the runner's body", done.stdout).group(1))
    assert body > 1.0, done.stdout
    checked = re.search(r"(\d+) rays: (\d+) agree, (\d+) differ within rounding bands, 0 wrong geom, 0 beyond", done.stdout)
    assert checked and int(checked.group(1)) > 3000, done.stdout
    for name in ("runner_depth.png", "runner_depth_preview.png"):
        assert (tmp_path / "out" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "UserWarning" not in done.stderr  # nothing beyond the PNG's range is left to warn about


def test_demo_pictures_show_a_robots_geom_types():
    """The built-in scene's depth camera (the README's picture) sees capsules, boxes, a cylinder and
    meshes (a non-convex ring and the robot's head), not only spheres and planes."""
    import mujoco
    import numpy as np

    import raysensor as rs
    from raysensor.bench.models import demo_model

    model = demo_model()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    geomid = rs.DepthCamera(model, "depth", 160, 120).render(data).geomid
    seen = {model.geom(g).name for g in np.unique(geomid[geomid >= 0])}
    assert {"ring", "head", "upper_arm", "forearm", "pedestal", "torso", "crate", "barrel"} <= seen, seen
    kinds = set(model.geom_type[np.unique(geomid[geomid >= 0])])
    G = mujoco.mjtGeom
    assert {G.mjGEOM_CAPSULE, G.mjGEOM_BOX, G.mjGEOM_MESH, G.mjGEOM_CYLINDER} <= kinds


def test_sensors_in_the_model_example_writes_its_images(tmp_path):
    """The declared-sensors example: mj_step fills both sensors (returns and depths every report) and it
    writes the range image and the depth PNGs at their sizes."""
    import re

    path = Path(__file__).parent.parent / "examples" / "sensors_in_the_model.py"
    done = subprocess.run([sys.executable, str(path), str(tmp_path / "out")], cwd=tmp_path, capture_output=True,
                          text=True, timeout=120, env=ENV)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-2000:]
    assert "lidar 11520 rays on body 'base' with an offset" in done.stdout
    reports = re.findall(r"lidar (\d+)% returns, nearest ([\d.]+) m; depth camera nearest ([\d.]+) m", done.stdout)
    assert len(reports) == 3 and all(20 < int(r) < 100 and float(a) > 0 and float(b) > 0 for r, a, b in reports)
    for name, (width, height) in {"range_image.png": (720, 16), "depth.png": (80, 60),
                                  "depth_preview.png": (80, 60)}.items():
        png = (tmp_path / "out" / name).read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and (int.from_bytes(png[16:20], "big"), int.from_bytes(png[20:24], "big")) == (width, height)
