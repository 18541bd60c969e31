"""Overlays on mujoco.Renderer's image: the projection (no OpenGL needed), then the drawing and
`raysensor render --overlay` where an OpenGL context starts (MUJOCO_GL=egl; skipped elsewhere)."""

import functools
import json
import os
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

import raysensor as rs
from raysensor.overlay import _frustum_points, _project

XML = """<mujoco><visual><global offwidth="160" offheight="120"/></visual><worldbody>
  <light pos="0 0 5"/>
  <geom name="floor" type="plane" size="0 0 1" rgba=".5 .5 .5 1"/>
  <geom name="wall" type="box" size=".1 3 1.5" pos="4 0 1.5" rgba=".6 .6 .7 1"/>
  <geom name="ball" type="sphere" size=".4" pos="2 .8 .4"/>
  <site name="lidar" pos="0 0 .5"/>
  <camera name="eye" pos="0 -.2 .6" xyaxes="0 -1 0 0 0 1" fovy="50" resolution="32 24"/>
  <camera name="view" pos="-1.5 -2.5 2" xyaxes="0.86 -0.5 0 0.2 0.35 0.91" fovy="60"/>
</worldbody></mujoco>"""
ROOT = Path(__file__).parent.parent


@pytest.fixture(scope="module")
def scene():
    model = mujoco.MjModel.from_xml_string(XML)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def test_projection_inverts_the_pixel_rays(scene):
    """A camera's own hit points project back onto the pixels whose rays found them."""
    model, data = scene
    cam = rs.DepthCamera(model, "view", 40, 30)
    frame = cam.render(data)
    hit = frame.geomid >= 0
    row, col, depth = _project(model, data, cam.camid, 40, 30, frame.points[hit].astype(np.float64))
    rows, cols = np.nonzero(hit)
    np.testing.assert_array_equal(row, rows)
    np.testing.assert_array_equal(col, cols)
    np.testing.assert_allclose(depth, frame.depth[hit], rtol=1e-5)


def test_frustum_edges_start_at_the_camera_and_reach_its_image_corners(scene):
    model, data = scene
    cam = rs.DepthCamera(model, "eye")
    pts = _frustum_points(model, data, cam, 2.0, samples=11)
    assert pts.shape == (8 * 11, 3)
    np.testing.assert_allclose(pts[0], data.cam_xpos[cam.camid], atol=1e-12)
    # the far end of the first edge: the image's top-left corner at depth 2 along the optical axis
    local = (pts[10] - data.cam_xpos[cam.camid]) @ data.cam_xmat[cam.camid].reshape(3, 3)
    fx, fy, cx, cy = cam.intrinsics
    np.testing.assert_allclose(local, [-cx / fx * 2, cy / fy * 2, -2], atol=1e-12)


@functools.cache
def renderer_works() -> str | None:
    """None where mujoco.Renderer starts in a fresh process with MUJOCO_GL=egl, else why not."""
    script = ("import os; os.environ.setdefault('MUJOCO_GL', 'egl'); import mujoco; "
              "m = mujoco.MjModel.from_xml_string('<mujoco/>'); mujoco.Renderer(m, 8, 8).close()")
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60,
                         env={**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")})
    return None if run.returncode == 0 else (run.stdout + run.stderr)[-300:]


OVERLAY_SCRIPT = r"""
import json, os, sys
os.environ.setdefault("MUJOCO_GL", "egl")
import mujoco, numpy as np
import raysensor as rs
from raysensor.io import colourise
from raysensor.overlay import _project, overlay
model = mujoco.MjModel.from_xml_string(sys.stdin.read())
data = mujoco.MjData(model); mujoco.mj_forward(model, data)
view = model.camera("view").id
with mujoco.Renderer(model, 120, 160) as r:
    r.update_scene(data, camera=view); plain = r.render().copy()
scan = rs.Lidar(model, "lidar", rs.patterns.spinning(4, (-20, 5), 24)).scan(data)
points = scan.points_world[scan.hit].astype(np.float64)
values = np.linspace(0, 1, len(points))
drawn = overlay(model, data, "view", points=points, values=values, width=160, height=120, radius=0)
row, col, depth = _project(model, data, view, 160, 120, points)
inside = (row >= 0) & (row < 120) & (col >= 0) & (col < 160) & (depth > 0)
lo, hi = np.percentile(values, (2, 98))
expected = colourise((values - lo) / (hi - lo))
same = [bool(np.array_equal(drawn[int(r), int(c)], e)) for r, c, e in zip(row[inside], col[inside], expected[inside])]
frustum = overlay(model, data, "view", frustum=rs.DepthCamera(model, "eye"), frustum_range=1.5, width=160, height=120)
apex_r, apex_c, _ = _project(model, data, view, 160, 120, data.cam_xpos[model.camera("eye").id][None])
print(json.dumps({"inside": int(inside.sum()), "same": float(np.mean(same)),
                  "changed": int(np.any(drawn != plain, axis=2).sum()),
                  "apex": frustum[int(apex_r[0]), int(apex_c[0])].tolist(),
                  "white": int(np.all(frustum == 255, axis=2).sum())}))
"""


def test_overlay_draws_points_and_frustum_over_the_renderers_image():
    why = renderer_works()
    if why is not None:
        pytest.skip(f"no OpenGL context for mujoco.Renderer: {why}")
    run = subprocess.run([sys.executable, "-c", OVERLAY_SCRIPT], input=XML, capture_output=True, text=True,
                         timeout=120, cwd=ROOT)
    assert run.returncode == 0, run.stderr[-2000:]
    result = json.loads(run.stdout.strip().splitlines()[-1])
    # every point in view is drawn in its colour, except where a nearer point took its pixel
    assert result["inside"] > 20 and result["same"] > 0.8 and result["changed"] >= 0.8 * result["inside"]
    assert result["apex"] == [255, 255, 255] and result["white"] > 100


def test_cli_render_overlay(tmp_path):
    why = renderer_works()
    if why is not None:
        pytest.skip(f"no OpenGL context for mujoco.Renderer: {why}")
    model = tmp_path / "scene.xml"
    model.write_text(XML)
    out = tmp_path / "overlay.png"
    cmd = [sys.executable, "-m", "raysensor.cli", "render", str(model), "--camera", "view", "--overlay", "lidar",
           "--pattern", "avia", "--frames", "2", "-W", "160", "-H", "120", "-o", str(out)]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=ROOT,
                         env={**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")})
    assert run.returncode == 0, run.stderr[-2000:]
    assert "returns of 2 scan(s)" in run.stdout and out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    bad = subprocess.run(cmd[:7] + ["--overlay", "nowhere"], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert bad.returncode == 2 and "no declared sensor, site or camera" in bad.stderr
