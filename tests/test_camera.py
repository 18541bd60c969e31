"""DepthCamera against MuJoCo: its camera rangefinder sensor, mj_ray, and (where OpenGL works) its renderer."""

import copy
import json
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

import raysensor as rs
from raysensor.bench.models import demo_model, spheres_model
from raysensor.check import AGREE, U32, compare, mj_ray_reference

FOVY = 'fovy="55"'
SENSOR = 'sensorsize="0.036 0.024" focal="0.02 0.022" principal="{px} {py}"'


def scene_xml(camera: str, width: int, height: int, sensor: bool = True) -> str:
    """A floor, a finite wall and spheres; the camera rides a rotated body on hinge and slide joints
    that also carries a sphere in front of the lens (the rangefinder skips the camera's body)."""
    rangefinder = '<sensor><rangefinder camera="cam" data="dist dir origin normal depth"/></sensor>' if sensor else ""
    return f"""<mujoco><worldbody>
      <geom name="floor" type="plane" size="0 0 1"/>
      <geom name="wall" type="plane" size="2 1 1" pos="3 0 1" euler="0 -90 0"/>
      <geom type="sphere" size="0.6" pos="1.8 0.4 0.6"/>
      <geom type="sphere" size="0.25" pos="1 -0.5 0.25"/>
      <geom type="sphere" size="0.15" pos="0.8 0.6 1.2"/>
      <body name="rig" pos="-1 0 1" euler="10 -5 20">
        <joint name="yaw" type="hinge" axis="0 0 1"/><joint name="slide" type="slide" axis="1 0 0"/>
        <geom name="own" type="sphere" size="0.05" pos="0.3 0 0"/>
        <camera name="cam" pos="0.1 0 0" xyaxes="0 -1 0 0.3 0 1" resolution="{width} {height}" {camera}/>
      </body></worldbody>{rangefinder}</mujoco>"""


def posed(xml: str, qpos=(0.3, 0.2)) -> tuple[mujoco.MjModel, mujoco.MjData]:
    model = mujoco.MjModel.from_xml_string(xml)
    return model, pose(model, qpos)


def pose(model: mujoco.MjModel, qpos=(0.3, 0.2)) -> mujoco.MjData:
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_forward(model, data)
    return data


def world_rays(cam: rs.DepthCamera, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
    """The pixel-centre rays in the world frame: origins (H * W, 3) and unit directions (H * W, 3)."""
    rot = data.cam_xmat[cam.camid].reshape(3, 3)
    return data.cam_xpos[cam.camid] + cam.origins.reshape(-1, 3) @ rot.T, cam.directions.reshape(-1, 3) @ rot.T


CASES = [  # camera attributes, width, height, the rangefinder's principal (sensor cameras)
    (FOVY, 32, 24, None),
    (FOVY, 17, 9, None),
    ('fovy="80"', 8, 21, None),
    (SENSOR, 31, 20, (0.018, 0.012)),   # principal at the centre in the rangefinder's convention
    (SENSOR, 24, 24, (0.012, 0.015)),   # off centre, non-square pixels
    ('projection="orthographic" fovy="2.5"', 20, 20, None),  # square: the conventions agree (see intrinsics)
]


@pytest.mark.parametrize("attrs, width, height, principal", CASES)
def test_matches_camera_rangefinder(attrs, width, height, principal):
    """Pixel rays, range (dist), depth, normals and misses equal MuJoCo's camera rangefinder."""
    rf_attrs = cam_attrs = attrs
    if principal is not None:
        # the rangefinder measures principal from the corner, the renderer (and DepthCamera) from the
        # centre: principal = sensorsize / 2 - p here gives the rangefinder's image with principal = p
        rf_attrs = attrs.format(px=principal[0], py=principal[1])
        cam_attrs = attrs.format(px=0.018 - principal[0], py=0.012 - principal[1])
    model, data = posed(scene_xml(rf_attrs, width, height))
    sensor = data.sensordata.reshape(height, width, 11)  # per pixel, row-major from the top-left
    cam_model = mujoco.MjModel.from_xml_string(scene_xml(cam_attrs, width, height))
    rig = model.body("rig").id
    cam = rs.DepthCamera(cam_model, "cam", bodyexclude=rig)  # the rangefinder skips the camera's body
    frame = cam.render(pose(cam_model))  # the same pose, in the camera's own model
    assert frame.depth.shape == (height, width) and frame.depth.dtype == np.float32

    mj_dist, mj_dir, mj_origin = sensor[..., 0], sensor[..., 1:4], sensor[..., 4:7]
    mj_normal, mj_depth = sensor[..., 7:10], sensor[..., 10]
    hit = mj_dist >= 0
    assert 0.2 < hit.mean() < 0.95  # hits and misses both tested
    pnt, dirs = world_rays(cam, data)
    np.testing.assert_allclose(dirs.reshape(height, width, 3)[hit], mj_dir[hit], rtol=0, atol=2 * U32)
    np.testing.assert_allclose(pnt, mj_origin.reshape(-1, 3), rtol=0, atol=1e-12)

    ref = mj_ray_reference(model, data, pnt, dirs, bodyexclude=cam.bodyexclude)
    ref = rs.RayHits(mj_dist.ravel(), ref.geomid, mj_normal.reshape(-1, 3))  # the sensor's answers
    ours = rs.RayHits(np.where(frame.geomid >= 0, frame.range, -1).ravel(), frame.geomid.ravel(),
                      frame.normal.reshape(-1, 3))
    cmp = compare(model, data, pnt, dirs, ours, ref)
    assert cmp.ok, cmp.summary()
    agree = cmp.status == AGREE
    assert agree.mean() > 0.99, cmp.summary()
    both = agree & hit.ravel()
    depth_err = np.abs(frame.depth.ravel() - mj_depth.ravel())[both]
    assert np.all(depth_err <= cmp.bound[both] + 2 * U32 * mj_depth.ravel()[both])
    np.testing.assert_allclose(frame.normal.reshape(-1, 3)[both], mj_normal.reshape(-1, 3)[both], atol=1e-5)
    miss = agree & ~hit.ravel()
    assert np.all(np.isinf(frame.depth.ravel()[miss])) and np.all(frame.geomid.ravel()[miss] == -1)
    assert np.all(np.isnan(frame.points.reshape(-1, 3)[miss]))


def test_world_body_camera():
    """A camera on the world body: "auto" excludes nothing; bodyexclude=0 is the rangefinder's view."""
    model, data = posed("""<mujoco><worldbody><geom type="plane" size="0 0 1"/>
      <body pos="1 0 0.3"><freejoint/><geom type="sphere" size="0.3"/></body>
      <camera name="cam" pos="-1 0 1" xyaxes="0 -1 0 1 0 1" fovy="60" resolution="16 12"/></worldbody>
      <sensor><rangefinder camera="cam" data="dist"/></sensor></mujoco>""", qpos=[1, 0, 0.3, 1, 0, 0, 0])
    auto = rs.DepthCamera(model, "cam")
    assert auto.bodyexclude == "auto" and len(auto.excluded_geoms(data)) == 0
    frame = auto.render(data)
    assert np.all(frame.geomid >= 0)  # the floor fills what the sphere does not
    rf = rs.DepthCamera(model, 0, bodyexclude=0).render(data)
    mj_dist = data.sensordata.reshape(12, 16)
    assert np.array_equal(rf.geomid >= 0, mj_dist >= 0) and 0 < (mj_dist >= 0).mean() < 1
    np.testing.assert_allclose(rf.range[mj_dist >= 0], mj_dist[mj_dist >= 0], rtol=1e-5)


@pytest.fixture(scope="module")
def many_spheres():
    model = spheres_model(60, seed=3)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def test_cross_check_mj_ray(many_spheres):
    """Range, geom, normal against mj_ray with the tolerance model; depth and points follow from range."""
    model, data = many_spheres
    cam = rs.DepthCamera(model, "cam", 40, 30)
    frame = cam.render(data)
    pnt, dirs = world_rays(cam, data)
    ref = mj_ray_reference(model, data, pnt, dirs)
    ours = rs.RayHits(np.where(frame.geomid >= 0, frame.range, -1).ravel(), frame.geomid.ravel(),
                      frame.normal.reshape(-1, 3))
    cmp = compare(model, data, pnt, dirs, ours, ref)
    assert cmp.ok and (cmp.status == AGREE).mean() > 0.99, cmp.summary()
    assert len(np.unique(ref.geomid)) > 10  # many spheres in view
    hit = (cmp.status == AGREE) & (ref.geomid >= 0)
    # depth along the optical axis: the hit point's distance in front of the camera plane
    ref_points = pnt + ref.dist[:, None] * dirs
    axis = -data.cam_xmat[cam.camid].reshape(3, 3)[:, 2]
    ref_depth = (ref_points - pnt) @ axis
    slack = cmp.bound[hit] + 4 * U32 * ref.dist[hit]
    assert np.all(np.abs(frame.depth.ravel()[hit] - ref_depth[hit]) <= slack)
    assert np.all(np.abs(frame.points.reshape(-1, 3)[hit] - ref_points[hit]).max(-1) <= slack + 4 * U32 * 20)


def test_intrinsics_defaults_and_overrides(many_spheres):
    model, _ = many_spheres
    cam = rs.DepthCamera(model, "cam")
    assert (cam.width, cam.height) == (640, 480)  # the model's resolution
    f = 480 / (2 * np.tan(np.radians(60) / 2))
    np.testing.assert_allclose(cam.intrinsics, (f, f, 320, 240))
    small = rs.DepthCamera(model, "cam", width=33, height=7)
    np.testing.assert_allclose(small.intrinsics, (7 / (2 * np.tan(np.radians(60) / 2)),) * 2 + (16.5, 3.5))
    # the top-left pixel looks up and to the left (-x, +y in the camera frame); the centre of a
    # 33 x 7 image is exactly the optical axis
    d = small.directions
    assert d.shape == (7, 33, 3) and d[0, 0, 0] < 0 < d[0, 0, 1]
    np.testing.assert_allclose(d[3, 16], [0, 0, -1], atol=1e-15)
    assert np.all(small.origins == 0)
    # orthographic: square pixels of fovy / H, origins on the image plane, parallel rays (MuJoCo's
    # renderer; its rangefinder spreads the width over fovy instead)
    ortho = copy.copy(model)
    ortho.cam_projection[0], ortho.cam_fovy[0] = mujoco.mjtProjection.mjPROJ_ORTHOGRAPHIC, 2.8
    cam = rs.DepthCamera(ortho, "cam", 33, 7)
    np.testing.assert_allclose(cam.intrinsics, (2.5, 2.5, 16.5, 3.5))
    np.testing.assert_allclose(cam.origins[0, 0], [-16 * 0.4, 3 * 0.4, 0])
    np.testing.assert_allclose(cam.origins[6, 32], [16 * 0.4, -3 * 0.4, 0])
    assert np.all(cam.directions == [0, 0, -1])


@pytest.mark.parametrize("attrs, k", [(FOVY, 1), (FOVY, 2), ('projection="orthographic" fovy="3"', 2)])
def test_batch_equals_single(attrs, k):
    model, _ = posed(scene_xml(attrs, 20, 15, sensor=False))
    cam = rs.DepthCamera(model, "cam", supersample=k)
    worlds = [pose(model, q) for q in [(0, 0), (0.4, 0.3), (-0.5, -0.4)]]
    batch = cam.render(worlds)
    assert batch.depth.shape == (3, 15, 20) and batch.normal.shape == (3, 15, 20, 3)
    for w, data in enumerate(worlds):
        single = cam.render(data)
        for name, a, b in zip(rs.DepthFrame._fields, batch, single):
            np.testing.assert_array_equal(a[w], b, err_msg=name)
    assert not np.array_equal(batch.depth[0], batch.depth[1])  # the poses do differ


def test_max_range_and_no_hit(many_spheres):
    model, data = many_spheres
    full = rs.DepthCamera(model, "cam", 32, 24).render(data)
    near = rs.DepthCamera(model, "cam", 32, 24, max_range=8.0, no_hit=0.0).render(data)
    far = (full.geomid >= 0) & (full.range > 8.0)
    kept = (full.geomid >= 0) & ~far
    assert far.sum() > 20 and kept.sum() > 20
    assert np.all(near.depth[far] == 0) and np.all(near.range[far] == 0) and np.all(near.geomid[far] == -1)
    assert np.all(np.isnan(near.points[far])) and np.all(near.normal[far] == 0)
    assert np.all(near.depth[full.geomid < 0] == 0)
    for a, b in zip(near, full):
        np.testing.assert_array_equal(a[kept], b[kept])


@pytest.mark.parametrize("orthographic", [False, True])
def test_supersample_nearest_subray(many_spheres, orthographic):
    """k x k sub-rays on a regular grid inside each pixel; a pixel takes its nearest hitting sub-ray."""
    model, data = many_spheres
    W, H, k = 12, 9, 3
    if orthographic:
        model = copy.copy(model)
        model.cam_projection[0], model.cam_fovy[0] = mujoco.mjtProjection.mjPROJ_ORTHOGRAPHIC, 4.0
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
    cam = rs.DepthCamera(model, "cam", W, H, supersample=k)
    frame = cam.render(data)
    f = H / 4.0 if orthographic else H / (2 * np.tan(np.radians(60) / 2))
    sub = (np.arange(k) + 0.5) / k
    cols = (np.arange(W)[:, None] + sub).ravel()
    rows = (np.arange(H)[:, None] + sub).ravel()
    x, y = np.meshgrid((cols - W / 2) / f, -(rows - H / 2) / f)
    R = data.cam_xmat[cam.camid].reshape(3, 3)
    if orthographic:  # parallel rays from the image plane: distances along them are depths
        pnt = data.cam_xpos[cam.camid] + np.stack([x, y, np.zeros_like(x)], -1).reshape(-1, 3) @ R.T
        vec = np.broadcast_to(-R[:, 2], pnt.shape)
    else:  # rays with camera-frame z = -1: distances along them are depths
        pnt, vec = data.cam_xpos[cam.camid], np.stack([x, y, -np.ones_like(x)], -1).reshape(-1, 3) @ R.T
    ref = mj_ray_reference(model, data, pnt, vec)
    depth = np.where(ref.geomid >= 0, ref.dist, np.inf).reshape(H, k, W, k).transpose(0, 2, 1, 3).reshape(H, W, -1)
    gid = ref.geomid.reshape(H, k, W, k).transpose(0, 2, 1, 3).reshape(H, W, -1)
    nearest = depth.min(-1)
    hit = np.isfinite(nearest)
    assert np.array_equal(frame.geomid >= 0, hit)
    np.testing.assert_allclose(frame.depth[hit], nearest[hit], rtol=1e-5)
    pick = np.take_along_axis(gid, depth.argmin(-1)[..., None], -1)[..., 0]
    assert (frame.geomid == pick).mean() > 0.98
    # sub-rays see silhouettes the centre ray misses, or nearer surfaces than the centre ray's
    centre = rs.DepthCamera(model, "cam", W, H).render(data)
    assert np.sum((frame.geomid >= 0) & (centre.geomid < 0)) + np.sum(frame.depth < centre.depth - 1e-3) > 0
    assert np.all(frame.depth <= centre.depth + 1e-5 * np.where(np.isfinite(centre.depth), centre.depth, 0))


def test_float64_matches_rangefinder():
    """precision="float64" agrees with the camera rangefinder to float64 rounding."""
    model, data = posed(scene_xml(FOVY, 24, 18))
    sensor = data.sensordata.reshape(18, 24, 11)
    frame = rs.DepthCamera(model, "cam", bodyexclude=model.body("rig").id, precision="float64").render(data)
    assert frame.depth.dtype == frame.range.dtype == frame.normal.dtype == frame.points.dtype == np.float64
    assert frame.geomid.dtype == np.int32
    hit = sensor[..., 0] >= 0
    assert np.array_equal(frame.geomid >= 0, hit) and 0.2 < hit.mean() < 1
    np.testing.assert_allclose(frame.range[hit], sensor[..., 0][hit], rtol=1e-12)
    np.testing.assert_allclose(frame.depth[hit], sensor[..., 10][hit], rtol=1e-12)
    np.testing.assert_allclose(frame.normal[hit], sensor[..., 7:10][hit], atol=1e-12)


RENDER_SCRIPT = r"""
import json, os, sys
os.environ.setdefault("MUJOCO_GL", "egl")
import mujoco, numpy as np
model = mujoco.MjModel.from_xml_string(sys.stdin.read())
data = mujoco.MjData(model)
data.qpos[:] = (0.3, 0.2)
mujoco.mj_forward(model, data)
try:
    renderer = mujoco.Renderer(model, model.cam_resolution[0][1], model.cam_resolution[0][0])
except Exception as err:
    print(json.dumps({"no_gl": repr(err)}))
    sys.exit(0)
renderer.enable_depth_rendering()
renderer.update_scene(data, "cam")
print(json.dumps({"depth": renderer.render().tolist()}))
"""


@pytest.mark.parametrize("attrs", [FOVY, SENSOR.format(px=0.004, py=-0.003), 'projection="orthographic" fovy="2.5"'])
def test_matches_mujoco_renderer(attrs):
    """MuJoCo's OpenGL depth image (skipped without an OpenGL context): same intrinsics, principal
    convention and orthographic extent (square pixels). Its spheres are tessellated, so only pixels off
    the silhouettes agree closely."""
    W, H = 36, 24
    xml = scene_xml(attrs, W, H, sensor=False).replace(
        "<mujoco>", f'<mujoco><visual><global offwidth="{W}" offheight="{H}"/><map znear="0.01" zfar="50"/></visual>')
    run = subprocess.run([sys.executable, "-c", RENDER_SCRIPT], input=xml, capture_output=True, text=True, timeout=60)
    if run.returncode != 0 or "no_gl" in run.stdout:
        pytest.skip(f"no OpenGL context for mujoco.Renderer: {(run.stdout + run.stderr)[-300:]}")
    gl_depth = np.array(json.loads(run.stdout.splitlines()[-1])["depth"])
    model, data = posed(xml)
    frame = rs.DepthCamera(model, "cam", bodyexclude=-1).render(data)
    hit = np.isfinite(frame.depth)
    gl_hit = gl_depth < 0.99 * model.vis.map.zfar * model.stat.extent  # the far clip plane where empty
    assert 0.3 < hit.mean() and np.mean(hit == gl_hit) > 0.97
    g = np.pad(frame.geomid, 1, constant_values=-2)
    inner = np.all([g[1:-1, 1:-1] == g[1 + dy:g.shape[0] - 1 + dy, 1 + dx:g.shape[1] - 1 + dx]
                    for dy, dx in [(-1, 0), (1, 0), (0, -1), (0, 1)]], axis=0) & hit  # off the silhouettes
    plane = model.geom_type[frame.geomid] == mujoco.mjtGeom.mjGEOM_PLANE
    err = np.abs(gl_depth - frame.depth)
    depth = np.where(hit, frame.depth, 1)
    assert (inner & plane).sum() > 100 and (inner & ~plane).sum() > 50
    # exact up to the depth buffer's float32 rounding: relative for perspective (reversed z), and for
    # orthographic cameras linear in z, so absolute: a few 2^-24 of the far clip distance
    far = model.vis.map.zfar * model.stat.extent
    slack = 1e-5 * depth + (4 * 2**-24 * far if "orthographic" in attrs else 0)
    assert np.all(err[inner & plane] < slack[inner & plane])
    assert np.all(err[inner & ~plane] < 0.02 * depth[inner & ~plane])  # the renderer's spheres are polyhedra


def test_bad_input(many_spheres):
    model, data = many_spheres
    with pytest.raises(ValueError, match=r"camera 'nope' is not in the model; its cameras are \['cam'\]"):
        rs.DepthCamera(model, "nope")
    with pytest.raises(ValueError, match="camera id"):
        rs.DepthCamera(model, 1)
    with pytest.raises(TypeError, match="camera must be"):
        rs.DepthCamera(model, 0.0)
    with pytest.raises(TypeError, match="model must be"):
        rs.DepthCamera("model.xml", "cam")
    for kwargs, err, what in [
        (dict(width=0), ValueError, "width"), (dict(height=2.5), TypeError, "height"),
        (dict(supersample=0), ValueError, "supersample"), (dict(supersample=2.0), TypeError, "supersample"),
        (dict(max_range=-1.0), ValueError, "max_range"), (dict(max_range="far"), TypeError, "max_range"),
        (dict(no_hit="inf"), TypeError, "no_hit"), (dict(bodyexclude="self"), ValueError, "bodyexclude"),
        (dict(bodyexclude=model.nbody), ValueError, "bodyexclude"), (dict(precision="half"), ValueError, "precision"),
    ]:
        with pytest.raises(err, match=what):
            rs.DepthCamera(model, "cam", **{"width": 8, "height": 6, **kwargs})
    cam = rs.DepthCamera(model, "cam", 8, 6)
    other = mujoco.MjModel.from_xml_string(scene_xml(FOVY, 8, 6, sensor=False))
    with pytest.raises(ValueError, match="another model"):
        cam.render(mujoco.MjData(other))
    with pytest.raises(TypeError, match="data must be"):
        cam.render([data, "data"])


def test_example_runs():
    script = Path(__file__).parents[1] / "examples" / "depth_camera_robot.py"
    run = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
    lines = [line for line in run.stdout.splitlines() if line.startswith("t=")]
    assert len(lines) == 11 and "green ball" in run.stdout


# --- the command line -------------------------------------------------------------------------

def test_cli_demo(tmp_path, capsys):
    from raysensor.cli import main
    from test_io import read_ply, read_png

    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "depth pixels on a 1-in-8 grid against mj_ray: 4800 rays: 4800 agree" in printed
    depth = np.load(out / "depth.npy")  # lossless: the floor reaches beyond 16-bit millimetres
    assert depth.shape == (480, 640) and read_png(out / "depth_preview.png").shape == (480, 640, 3)
    model = demo_model()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    frame = rs.DepthCamera(model, "depth").render(data)
    assert np.nanmax(depth[np.isfinite(depth)]) > 65.535
    np.testing.assert_array_equal(depth, frame.depth)
    header, table, _ = read_ply(out / "scan.ply")
    assert "property ushort ring" in header and len(table) > 1000 and set(np.unique(table["ring"])) == set(range(16))
    assert read_png(out / "scan_topview.png").shape == (512, 512, 3)


def test_cli_render(tmp_path, capsys):
    from raysensor.cli import main
    from test_io import read_png

    xml = tmp_path / "scene.xml"
    xml.write_text(scene_xml(FOVY, 32, 24, sensor=False))
    out = tmp_path / "img" / "d.png"
    out.parent.mkdir()
    assert main(["render", str(xml), "--camera", "cam", "-W", "20", "-H", "14", "-o", str(out)]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    model, data = posed(scene_xml(FOVY, 32, 24, sensor=False), qpos=(0, 0))
    frame = rs.DepthCamera(model, "cam", 20, 14).render(data)
    mm = np.rint(frame.depth.astype(np.float64) * 1000)
    expected = np.where(np.isfinite(frame.depth) & (mm <= 65535), mm, 0)  # beyond 16 bits: 0, no data
    np.testing.assert_array_equal(read_png(out), expected)
    assert read_png(tmp_path / "img" / "d_preview.png").shape == (14, 20, 3)

    assert main(["render", str(tmp_path / "missing.xml"), "--camera", "cam"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("raysensor render: error: cannot load model") and "\n" not in err
    assert main(["render", str(xml), "--camera", "nope", "-o", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err.strip()
    assert "camera 'nope' is not in the model" in err and "\n" not in err
    assert main(["render", str(xml), "--camera", "cam", "-W", "0", "-o", str(tmp_path / "x.png")]) == 2
    assert "width must be >= 1" in capsys.readouterr().err


def test_frame_cloud_and_labels_against_the_frame():
    from raysensor import effects as fx
    model = demo_model()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    cam = rs.DepthCamera(model, "depth", 48, 36, effects=[fx.Intensity()],
                         bodyexclude=int(model.body("robot").id))
    frame = cam.render(data)
    hit = frame.hit
    assert 0 < hit.sum() < hit.size
    cloud = frame.cloud(labels=("geomid", "bodyid", "matid", "group"))
    assert cloud.dtype.names[:6] == ("x", "y", "z", "intensity", "ring", "time") and len(cloud) == hit.sum()
    xyz = np.stack([cloud["x"], cloud["y"], cloud["z"]], 1)
    # camera frame: range along the pixel's ray; -z is the depth
    np.testing.assert_allclose(xyz, (frame.range[..., None] * cam.directions)[hit], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(-cloud["z"], frame.depth[hit], rtol=1e-6)
    np.testing.assert_array_equal(cloud["ring"], np.nonzero(hit)[0])  # the pixel's row
    np.testing.assert_array_equal(cloud["intensity"], frame.intensity[hit])
    np.testing.assert_array_equal(cloud["bodyid"], model.geom_bodyid[frame.geomid[hit]])
    np.testing.assert_array_equal(frame.matid, np.where(hit, model.geom_matid[np.maximum(frame.geomid, 0)], -1))
    np.testing.assert_array_equal(frame.group[~hit], -1)
    world = frame.cloud(frame="world", misses="nan")
    assert len(world) == hit.size and np.all(np.isnan(world["x"][~hit.ravel()]))
    np.testing.assert_allclose(world["y"][hit.ravel()], frame.points[hit][:, 1], rtol=1e-6)
    with pytest.raises(ValueError, match="misses must be one of"):
        frame.cloud(misses="zero")
