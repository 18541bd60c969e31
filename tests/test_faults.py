"""Fault injection: what a robot script in a simulation loop meets (issue 12). Cases that could hang
or crash run in a subprocess with a timeout."""

import multiprocessing
import os
import pickle
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import mujoco
import numpy as np
import pytest

import raysensor as rs
from humanoid import humanoid_model
from raysensor.bench.models import demo_model
from raysensor.check import compare, mj_ray_reference
from raysensor.cli import main

ROOT = Path(__file__).parent.parent


def posed(model, qpos=None):
    data = mujoco.MjData(model)
    if qpos is not None:
        data.qpos[:] = qpos
    mujoco.mj_forward(model, data)
    return data


def run_python(code: str, timeout: float = 120) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{ROOT / 'tests'}"}
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          timeout=timeout, env=env)


# ---- 2: fork and spawn ---------------------------------------------------------------------------

def test_forked_child_casts_with_threads():
    """A split cast (2 slices of >= 256 tiles) in the parent, then fork: the child's split cast returns."""
    done = run_python("""
        import os, numpy as np, mujoco, raysensor as rs
        from raysensor.bench.models import spheres_model
        model = spheres_model(10); data = mujoco.MjData(model); mujoco.mj_forward(model, data)
        scene = rs.Scene(model); scene.update(data)
        vec = np.random.default_rng(0).normal(size=(20000, 3)) + [1, 0, 0]
        first = scene.cast([0, 0, 1.5], vec, threads=2)
        pid = os.fork()
        if pid == 0:
            again = scene.cast([0, 0, 1.5], vec, threads=2)
            os._exit(0 if np.array_equal(again.geomid, first.geomid) else 3)
        _, status = os.waitpid(pid, 0)
        print("child", os.waitstatus_to_exitcode(status))
    """, timeout=60)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "child 0" in done.stdout


def _render_in_worker(camera):
    data = mujoco.MjData(camera.model)
    mujoco.mj_forward(camera.model, data)
    return camera.render(data).depth


def test_sensors_pickle_and_run_in_a_spawned_worker():
    model = demo_model()
    data = posed(model)
    cam = rs.DepthCamera(model, "depth", 64, 48, geomgroup=[1, 1, 1, 0, 0, 0])
    cam.render(data)
    lidar = rs.Lidar(model, "lidar", rs.patterns.vlp16(), effects=[rs.effects.Intensity()])
    scene = rs.Scene(model, bodyexclude=2)
    rf = rs.Rangefinders(model)
    for original in (cam, lidar, scene, rf):
        copy = pickle.loads(pickle.dumps(original))
        assert type(copy) is type(original) and copy.model is not model
        assert pickle.loads(pickle.dumps(copy)).model.ngeom == model.ngeom
    cam2 = pickle.loads(pickle.dumps(cam))
    assert cam2.frame == cam.frame == 1 and cam2.width == 64 and cam2.scene.geomgroup.tolist() == [1, 1, 1, 0, 0, 0]
    np.testing.assert_array_equal(cam2.render(posed(cam2.model)).depth, cam.render(data).depth)
    lidar2 = pickle.loads(pickle.dumps(lidar))
    np.testing.assert_array_equal(lidar2.scan(posed(lidar2.model)).intensity, lidar.scan(data).intensity)
    scene2 = pickle.loads(pickle.dumps(scene))
    scene.update(data)
    scene2.update(posed(scene2.model))
    vec = np.random.default_rng(1).normal(size=(500, 3))
    np.testing.assert_array_equal(scene2.cast([0, 0, 1], vec).dist, scene.cast([0, 0, 1], vec).dist)
    with multiprocessing.get_context("spawn").Pool(1) as pool:
        depth = pool.apply_async(_render_in_worker, (cam,)).get(timeout=120)
    np.testing.assert_array_equal(depth, cam.render(data).depth)


# ---- 5: MjData of another model ------------------------------------------------------------------

def test_data_of_another_model_with_the_same_structure_is_refused():
    model = demo_model()
    other = demo_model()
    other.geom_size[model.geom("big").id, 0] = 0.1  # same structure, another size
    for call in (lambda d: rs.Scene(model).update(d), rs.DepthCamera(model, "depth", 8, 6).render,
                 rs.Lidar(model, "lidar", [[1, 0, 0]]).scan, rs.Rangefinders(model)):
        with pytest.raises(ValueError, match="another model.*mujoco.MjData"):
            call(posed(other))


# ---- 6: poses that mj_forward never filled, or that diverged --------------------------------------

SENSED = """<mujoco><worldbody><geom type="plane" size="0 0 1"/>
  <body name="b" pos="0 0 1"><freejoint/><geom type="sphere" size="0.1"/>
    <camera name="eye" pos="0 0 0.3"/><site name="tip" pos="0 0 0.3"/></body></worldbody>
  <sensor><rangefinder site="tip"/></sensor></mujoco>"""


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_forgotten_mj_forward_is_named(precision):
    model = mujoco.MjModel.from_xml_string(SENSED)
    fresh = mujoco.MjData(model)  # no mj_forward: cam_xmat and site_xmat are zeros
    cam = rs.DepthCamera(model, "eye", 8, 6, precision=precision)
    with pytest.raises(ValueError, match=r"camera 'eye' has no valid pose.*cam_xmat = \[0\.0.*mj_forward.*mj_kinematics"):
        cam.render(fresh)
    with pytest.raises(ValueError, match=r"site 'tip' has no valid pose.*site_xmat.*mj_forward"):
        rs.Lidar(model, "tip", [[1, 0, 0]], precision=precision).scan(fresh)
    with pytest.raises(ValueError, match=r"site 'tip' has no valid pose.*mj_forward"):
        rs.Rangefinders(model, precision=precision)(fresh)


def test_nan_camera_position_is_named():
    model = mujoco.MjModel.from_xml_string(SENSED)
    data = posed(model)
    data.cam_xpos[0, 1] = np.nan
    data2 = posed(model)
    with pytest.raises(ValueError, match=r"camera 'eye' has no valid pose in world 1 \(cam_xpos = \[0.0, nan"):
        rs.DepthCamera(model, "eye", 8, 6).render([data2, data])
    data.site_xpos[0, 2] = np.inf
    with pytest.raises(ValueError, match=r"site 'tip' has no valid pose \(site_xpos = .*inf"):
        rs.Lidar(model, "tip", [[1, 0, 0]]).scan(data)


# ---- 7: warnings point at the user's line; the CLI stays quiet ----------------------------------

def test_warnings_point_at_the_callers_line():
    model = mujoco.MjModel.from_xml_string("""<mujoco><asset><mesh name="m" vertex="0 0 0 1 0 0 0 1 0 0 0 1"/>
      </asset><worldbody><geom type="sdf" mesh="m"/>
      <camera name="c" pos="0 0 5"/><site name="s"/></worldbody></mujoco>""")  # an SDF geom: not cast, warned
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rs.DepthCamera(model, "c", 4, 3)
        rs.Lidar(model, "s", [[1, 0, 0]])
        rs.Rangefinders(model)
        rs.io.save_depth_png(os.devnull, np.full((2, 2), 100.0))
    assert len(caught) == 4
    assert all(w.filename == __file__ for w in caught), [(w.filename, w.lineno) for w in caught]


def test_cli_prints_no_raw_warnings_banner_or_cuda_note(tmp_path):
    xml = tmp_path / "m.xml"
    xml.write_text('<mujoco><worldbody><geom type="plane" size="0 0 1"/><geom type="box" size=".2 .2 .2"/>'
                   '<camera name="c" pos="0 -3 1" xyaxes="1 0 0 0 .3 1" resolution="32 24"/></worldbody></mujoco>')
    done = subprocess.run([sys.executable, "-m", "raysensor.cli", "render", str(xml), "--camera", "c", "-o",
                           str(tmp_path / "d.png")], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("raysensor render:") and "Warp" not in done.stdout
    err = done.stderr.strip().splitlines()
    assert "CUDA" not in done.stderr and "Warning:" not in done.stderr and "warnings.warn" not in done.stderr
    assert all(line.startswith("raysensor render: warning: ") for line in err) and len(err) == 1  # the 16-bit range


# ---- 8: bad input on the command line and in the API ----------------------------------------------

@pytest.mark.parametrize("argv", [
    ["demo", "--out", "/proc/raysensor-demo"],
    ["render", "{model}", "--camera", "c", "-W", "100000", "-H", "100000"],
    ["render", "{model}", "--camera", "c", "-o", "/proc/depth.png"],
    ["render", "{model}", "--camera", "c", "--geomgroup", "7"],
    ["bench", "speed", "--repeat", "0"],
    ["bench", "effects", "--repeat", "0"],
    ["bench", "accuracy", "--quick", "{bad}"],
    ["scan", "{model}", "--site", "s", "-o", "/proc/scan.ply"],
], ids=lambda a: " ".join(a[:2]))
def test_cli_bad_input_is_one_line_and_exit_2(argv, tmp_path, capsys):
    model, bad = tmp_path / "m.xml", tmp_path / "bad.xml"
    model.write_text('<mujoco><worldbody><geom type="plane" size="0 0 1"/><camera name="c" pos="0 0 1"/>'
                     '<site name="s" pos="0 0 1"/></worldbody></mujoco>')
    bad.write_text("not a model <")
    assert main([a.format(model=model, bad=bad) for a in argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"raysensor {argv[0]}") and ": error: " in err[0], err


@pytest.mark.parametrize("threads, exc", [("2", TypeError), (1.5, TypeError), (True, TypeError), (0, ValueError)])
def test_threads_must_be_a_positive_int(threads, exc):
    model = demo_model()
    data = posed(model)
    scene = rs.Scene(model)
    scene.update(data)
    with pytest.raises(exc, match="threads must be None or an int >= 1"):
        scene.cast([0, 0, 1], [[1, 0, 0]], threads=threads)
    with pytest.raises(exc, match="threads"):
        rs.DepthCamera(model, "depth", 8, 6).render(data, threads=threads)
    with pytest.raises(exc, match="threads"):
        rs.Lidar(model, "lidar", [[1, 0, 0]], effects=[rs.effects.Intensity()]).scan(data, threads=threads)


# ---- 10: image size when the camera declares none -------------------------------------------------

def test_default_image_size_follows_mujoco_renderer(tmp_path, capsys):
    model = mujoco.MjModel.from_xml_string(SENSED)  # the camera declares no resolution (MuJoCo: 1 x 1)
    assert tuple(model.cam_resolution[0]) == (1, 1)
    assert (rs.DepthCamera(model, "eye").width, rs.DepthCamera(model, "eye").height) == (320, 240)
    assert (rs.DepthCamera(model, "eye", 640).width, rs.DepthCamera(model, "eye", 640).height) == (640, 480)
    assert rs.DepthCamera(model, "eye", height=60).width == 80
    declared = demo_model()  # 640 x 480 declared: one side keeps that aspect ratio
    assert rs.DepthCamera(declared, "depth", 64).height == 48
    xml = tmp_path / "m.xml"
    xml.write_text(SENSED)
    assert main(["render", str(xml), "--camera", "eye", "-o", str(tmp_path / "d.npy")]) == 0
    assert "320 x 240 (mujoco.Renderer's default: the camera declares no resolution)" in capsys.readouterr().out
    assert np.load(tmp_path / "d.npy").shape == (240, 320)


# ---- 13: bodyexclude="auto" skips only what the sensor sits inside --------------------------------

def test_trackcom_camera_sees_the_torso():
    model = humanoid_model()
    data = posed(model)
    torso = model.body("torso").id
    for name in ("back", "side"):
        cam = rs.DepthCamera(model, name, 64, 48)
        assert model.cam_bodyid[cam.camid] == torso and len(cam.excluded_geoms(data)) == 0
        frame = cam.render(data)
        seen = set(np.unique(frame.geomid)) - {-1}
        assert model.geom("torso").id in seen and model.geom("head").id in seen, name


def test_camera_inside_a_geom_sees_out_of_it():
    model = humanoid_model()
    data = posed(model)
    cam = rs.DepthCamera(model, "egocentric", 32, 24)  # inside the head sphere
    assert list(cam.excluded_geoms(data)) == [model.geom("head").id]
    frame = cam.render(data)
    assert not np.any(frame.geomid == model.geom("head").id)
    assert (frame.geomid >= 0).mean() > 0.3  # the floor
    # the rays are mj_ray's with the head geom skipped
    rot = data.cam_xmat[cam.camid].reshape(3, 3)
    vec = cam.directions.reshape(-1, 3) @ rot.T
    ref = mj_ray_reference(model, data, data.cam_xpos[cam.camid], vec, geomexclude=[model.geom("head").id])
    hits = rs.RayHits(np.where(frame.geomid >= 0, frame.range, -1).ravel(), frame.geomid.ravel(),
                      frame.normal.reshape(-1, 3))
    assert compare(model, data, data.cam_xpos[cam.camid], vec, hits, ref).ok


def test_auto_follows_the_pose_and_batches_split_by_body():
    """A lidar site on a sliding body: inside a world sphere in one world, in the open in the other."""
    model = mujoco.MjModel.from_xml_string("""<mujoco><worldbody><geom type="plane" size="0 0 1"/>
      <body name="wall"><geom name="shell" type="sphere" size="0.5" pos="0 0 1"/></body>
      <body name="cart" pos="0 0 1"><joint name="x" type="slide" axis="1 0 0"/>
        <geom name="base" type="sphere" size="0.1" pos="0.15 0 -0.26"/><site name="s"/></body>
    </worldbody></mujoco>""")
    inside, outside = posed(model, [0.0]), posed(model, [2.0])
    pattern = rs.patterns.spinning(4, (-60, 20), 36)
    lidar = rs.Lidar(model, "s", pattern)
    assert list(lidar.excluded_geoms(inside)) == [model.geom("shell").id] and len(lidar.excluded_geoms(outside)) == 0
    single = [lidar.scan(d) for d in (inside, outside)]
    batch = lidar.scan([inside, outside])
    for w in range(2):
        np.testing.assert_array_equal(batch.geomid[w], single[w].geomid)
        np.testing.assert_array_equal(batch.range[w], single[w].range)
    assert not np.any(single[0].geomid == model.geom("shell").id)  # it sees out of the shell
    assert np.any(single[1].geomid == model.geom("shell").id)  # and sees the shell from outside
    assert np.any(single[1].geomid == model.geom("base").id)  # its own body is not hidden


# ---- 14: the Scene's filters on the sensors, and what mujoco.Renderer draws ----------------------

FILTERED = """<mujoco><visual><global offwidth="80" offheight="60"/></visual><worldbody>
  <light pos="0 0 5" dir="0 0 -1"/>
  <geom name="floor" type="plane" size="0 0 1" rgba=".5 .5 .5 1"/>
  <geom name="ball" type="sphere" size="0.5" pos="2 0 0.5" rgba="1 0 0 1"/>
  <geom name="collider" type="sphere" size="0.7" pos="2 1.5 0.7" group="3" rgba="0 1 0 1"/>
  <body name="mover" pos="2 -1.5 0.4"><freejoint/><geom name="moving" type="sphere" size="0.4" rgba="0 0 1 1"/></body>
  <camera name="c" pos="-1 0 1.2" xyaxes="0 -1 0 0.35 0 1" fovy="60" resolution="80 60"/>
  <site name="s" pos="0 0 1"/></worldbody></mujoco>"""


def test_sensor_filters():
    model = mujoco.MjModel.from_xml_string(FILTERED)
    data = posed(model)
    collider, floor, moving = (model.geom(n).id for n in ("collider", "floor", "moving"))
    every = rs.DepthCamera(model, "c").render(data)
    drawn = rs.DepthCamera(model, "c", geomgroup=(1, 1, 1, 0, 0, 0)).render(data)
    dynamic = rs.DepthCamera(model, "c", flg_static=False).render(data)
    assert np.any(every.geomid == collider) and not np.any(drawn.geomid == collider)
    assert set(np.unique(dynamic.geomid)) == {-1, moving}
    pattern = rs.patterns.spinning(8, (-30, 10), 90)
    scan = rs.Lidar(model, "s", pattern, geomgroup=(1, 1, 1, 0, 0, 0), flg_static=False).scan(data)
    assert set(np.unique(scan.geomid)) <= {-1, moving} and np.any(scan.geomid == moving)
    assert np.any(rs.Lidar(model, "s", pattern).scan(data).geomid == floor)


def test_matches_mujoco_renderer_depth_and_segmentation():
    """Where EGL works: geomgroup=(1, 1, 1, 0, 0, 0) sees what mujoco.Renderer draws by default."""
    done = run_python("""
        import os
        os.environ.setdefault("MUJOCO_GL", "egl")
        import json, mujoco, numpy as np
        import raysensor as rs
        from test_faults import FILTERED
        model = mujoco.MjModel.from_xml_string(FILTERED)
        data = mujoco.MjData(model); mujoco.mj_forward(model, data)
        try:
            renderer = mujoco.Renderer(model, 60, 80)
        except Exception as err:
            print(json.dumps({"skip": str(err)})); raise SystemExit
        renderer.update_scene(data, "c")
        renderer.enable_depth_rendering(); depth = renderer.render().copy(); renderer.disable_depth_rendering()
        renderer.enable_segmentation_rendering(); seg = renderer.render().copy()
        geom = np.where(seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM), seg[..., 0], -1)
        frame = rs.DepthCamera(model, "c", geomgroup=(1, 1, 1, 0, 0, 0)).render(data)
        same = frame.geomid == geom
        both = same & (geom >= 0) & (depth < 0.9 * model.vis.map.zfar * model.stat.extent)
        rel = np.abs(frame.depth[both] - depth[both]) / depth[both]
        print(json.dumps({"same": float(same.mean()), "rel": float(np.median(rel)),
                          "collider_drawn": bool(np.any(geom == model.geom("collider").id)),
                          "collider_seen": bool(np.any(frame.geomid == model.geom("collider").id))}))
    """)
    assert done.returncode == 0, done.stderr[-2000:]
    import json

    result = json.loads(done.stdout.strip().splitlines()[-1])
    if "skip" in result:
        pytest.skip(f"mujoco.Renderer does not start here: {result['skip']}")
    assert not result["collider_drawn"] and not result["collider_seen"]
    assert result["same"] > 0.97  # sphere silhouettes differ by the renderer's tessellation
    assert result["rel"] < 2e-3


# ---- 1: a NaN geom pose is ignored, as mj_ray ignores it -------------------------------------------

def _spheres(n):
    geoms = "".join(f'<geom name="s{k}" size="0.3" pos="{k % 5} {k // 5} 1"/>' for k in range(n))
    model = mujoco.MjModel.from_xml_string(f'<mujoco><worldbody><geom type="plane" size="0 0 1"/>{geoms}'
                                           '</worldbody></mujoco>')
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


@pytest.mark.parametrize("n", [4, 20])  # brute force and culled
def test_nan_geom_pose_hides_only_that_geom(n):
    from raysensor.check import compare, mj_ray_reference

    model, data = _spheres(n)
    data.geom_xpos[3] = np.nan
    rng = np.random.default_rng(n)
    targets = data.geom_xpos[rng.choice([g for g in range(1, model.ngeom) if g != 3], 2000)]
    pnt = np.array([2.0, 2.0, 6.0])
    vec = targets + rng.normal(size=(2000, 3)) * 0.1 - pnt
    with pytest.warns(UserWarning, match="s2 have a non-finite pose"):
        hits = rs.ray(model, data, pnt, vec)
    result = compare(model, data, pnt, vec, hits, mj_ray_reference(model, data, pnt, vec))
    assert result.ok, result.summary()
    assert (hits.geomid > 0).mean() > 0.5  # the other spheres are seen


# ---- 3: threads sharing one sensor get their own poses ---------------------------------------------

def test_threads_sharing_a_camera_get_their_own_frames():
    from concurrent.futures import ThreadPoolExecutor

    model = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><geom type="plane" size="0 0 1"/>'
        '<body name="b" pos="0 0 1"><freejoint/><geom size=".5"/></body>'
        + "".join(f'<geom size="0.3" pos="{k % 5} {k // 5} 1"/>' for k in range(12))
        + '<camera name="c" pos="2 -6 3" xyaxes="1 0 0 0 .4 1"/></worldbody></mujoco>')
    worlds = []
    for x in (0.0, 3.0):
        d = mujoco.MjData(model)
        d.qpos[:3] = [x, 0, 1]
        mujoco.mj_forward(model, d)
        worlds.append(d)
    cam = rs.DepthCamera(model, "c", 64, 48)
    serial = [cam.render(d).depth for d in worlds]
    assert not np.array_equal(serial[0], serial[1])
    with ThreadPoolExecutor(4) as pool:
        frames = list(pool.map(lambda k: (k % 2, cam.render(worlds[k % 2], threads=1).depth), range(200)))
    wrong = sum(not np.array_equal(depth, serial[k]) for k, depth in frames)
    assert wrong == 0


# ---- 4: run-time model edits are honoured as mj_ray honours them -----------------------------------

@pytest.mark.parametrize("n", [4, 10])  # brute force and culled
def test_model_edits_sizes_visibility_groups_rbound(n):
    from raysensor.check import mj_ray_reference

    model, data = _spheres(n)
    scene = rs.Scene(model, geomgroup=[1, 1, 0, 0, 0, 0])
    pnt, vec = np.array([[1.0, 0.0, 5.0], [1.0, 0.0, 5.0], [3.0, 0.0, 5.0]]), np.array([[0, 0, -1.0]] * 3)
    vec[1] = [0.0, 0.09, -1.0]  # misses the r = 0.3 sphere s1, hits it grown to r = 0.6

    def same():
        scene.update(data)
        ours = scene.cast(pnt, vec)
        ref = mj_ray_reference(model, data, pnt, vec, geomgroup=[1, 1, 0, 0, 0, 0])
        np.testing.assert_array_equal(ours.geomid, ref.geomid)
        np.testing.assert_allclose(ours.dist, ref.dist, rtol=1e-5)
        return ours

    same()
    model.geom_size[2, 0] = 0.6  # grown, geom_rbound left at 0.3: mj_ray clips it to that sphere
    assert same().geomid[1] != 2
    model.geom_rbound[2] = 0.6  # ... and with its rbound: hit
    assert same().geomid[1] == 2
    model.geom_rgba[4, 3] = 0  # hidden at run time (the sphere at x = 3)
    assert same().geomid[2] != 4
    model.geom_rgba[4, 3] = 1
    model.geom_group[4] = 3  # moved to a group the filter hides
    assert same().geomid[2] != 4
    model.geom_group[4] = 1
    assert same().geomid[2] == 4


def test_model_edits_materials():
    """A geom's visibility read from its material (mat_rgba's alpha, geom_matid), edited at run time."""
    model = mujoco.MjModel.from_xml_string(
        '<mujoco><asset><material name="clear" rgba="1 1 1 1"/></asset><worldbody>'
        '<geom type="plane" size="5 5 .1"/><geom name="a" type="sphere" pos="0 0 1" size=".3" material="clear"/>'
        '<geom name="b" type="box" pos="1 0 1" size=".3 .3 .3" rgba="1 1 1 0"/></worldbody></mujoco>')
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    scene = rs.Scene(model)
    pnt, vec = np.array([[0.0, 0.0, 3.0], [1.0, 0.0, 3.0]]), np.array([[0, 0, -1.0]] * 2)

    def hits():
        scene.update(data)
        ours = scene.cast(pnt, vec)
        np.testing.assert_array_equal(ours.geomid, mj_ray_reference(model, data, pnt, vec).geomid)
        return ours.geomid.tolist()

    assert hits() == [1, 0]  # the box's own alpha is 0: the floor
    model.mat_rgba[0, 3] = 0  # the sphere's material made clear
    assert hits() == [0, 0]
    model.geom_matid[2] = 0  # the box takes the (clear) material: still unseen
    model.mat_rgba[0, 3] = 1  # ... then the material is made opaque: both seen
    assert hits() == [1, 2]
    model.geom_matid[1] = -1  # the sphere's own rgba (alpha 1) instead of its material's
    model.mat_rgba[0, 3] = 0
    assert hits() == [1, 0]
