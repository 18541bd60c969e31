"""Declarations in the model file (raysensor/mjcf/declare.py): declared effects and noise; the outputs'
layout; mounting on a body; bad declarations; issue 17's keys (exclusion, min_range, depth sensors on
a site or body with intrinsics of their own); the CLI's declared sensors."""

import re

import mujoco
import numpy as np
import pytest

import raysensor as rs
from raysensor import cli, effects as fx
from mjcf_scenes import ISSUE_SENSORS, ISSUE_TEXTS, WORLD, moving, posed, text, user, world
from mjcf_scenes import no_callback_left  # noqa: F401 - autouse: each test leaves the sensor callback as it was


def declared_values(model, name):
    data = posed(model)
    with rs.attach(model) as sensors:
        mujoco.mj_forward(model, data)
        return data.sensor(name).data.copy(), sensors[name], data


def test_declared_noise_is_applied_and_undeclared_noise_is_not():
    pattern = "lidar pattern=spinning channels=4 horizontal_samples=90"
    model = world(user("noisy", 360, extra='noise="0.05"') + user("clean", 360),
                  text("noisy", pattern) + text("clean", pattern))
    data = mujoco.MjData(model)
    with rs.attach(model) as sensors:
        assert sensors["clean"].effects is None  # nothing declared: the bare cast
        assert sensors["noisy"].effects.chosen == {fx.RangeNoise: fx.RangeNoise(s0=0.05)}
        mujoco.mj_forward(model, data)
        noisy, clean = data.sensor("noisy").data.copy(), data.sensor("clean").data.copy()
    bare = rs.Lidar(model, "lidar", rs.patterns.spinning(4, horizontal_samples=90)).scan(data)
    np.testing.assert_array_equal(clean, np.where(bare.hit, bare.range, -1))
    hit = clean > 0
    assert np.array_equal(noisy > -1, hit) and np.all(noisy[~hit] == -1)  # misses stay -1
    diff = noisy[hit] - clean[hit]
    assert np.all(diff != 0) and 0.03 < diff.std() < 0.07


def test_mujocos_own_rangefinder_reads_minus_one_on_a_miss_and_clamps_by_cutoff():
    """The convention the declared sensors follow."""
    model = world('<rangefinder site="lidar"/><rangefinder site="lidar" cutoff="0.2"/>', "")
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    np.testing.assert_array_equal(data.sensordata, [-1, -0.2])  # the site looks up (+z): a miss


def test_outputs_and_effects_layout():
    lidar_text = ("lidar pattern=spinning channels=3 horizontal_samples=20 outputs=range,geomid,normal,point,status,"
                  "intensity intensity range_limits.max_range=1.8 seed=7")
    depth_text = "depth width=8 height=6 outputs=geomid,depth,range,point"
    model = world(user("l", 60 * 10) + user("d", 48 * 6, 'objtype="camera" objname="head"'),
                  text("l", lidar_text) + text("d", depth_text))
    data = mujoco.MjData(model)
    with rs.attach(model) as sensors:
        mujoco.mj_forward(model, data)
        assert sensors["l"].effects.chosen[fx.RangeLimits] == fx.RangeLimits(max_range=1.8, no_return=-1, beyond_max=-1,
                                                                            too_near=-1, dropped=-1)
    lidar = rs.Lidar(model, "lidar", rs.patterns.spinning(3, horizontal_samples=20), seed=7, effects=[
        fx.Intensity(), fx.RangeLimits(max_range=1.8, no_return=-1, beyond_max=-1, too_near=-1, dropped=-1)])
    scan = lidar.scan(data)
    got = data.sensor("l").data.reshape(60, 10)
    np.testing.assert_array_equal(got[:, 0], scan.range)
    np.testing.assert_array_equal(got[:, 1], scan.geomid)
    np.testing.assert_array_equal(got[:, 2:5], scan.normal)
    np.testing.assert_array_equal(got[:, 5:8], np.where(scan.hit[:, None], scan.points_world, 0))
    np.testing.assert_array_equal(got[:, 8], scan.status)
    np.testing.assert_array_equal(got[:, 9], scan.intensity)
    assert {fx.Status.HIT, fx.Status.BEYOND_MAX, fx.Status.NO_RETURN} <= set(got[:, 8].astype(int))
    frame = rs.DepthCamera(model, "head", 8, 6, seed=1).render(data)
    got = data.sensor("d").data.reshape(48, 6)
    hit = frame.geomid.ravel() >= 0
    np.testing.assert_array_equal(got[:, 0], frame.geomid.ravel())
    np.testing.assert_array_equal(got[:, 1], np.where(hit, frame.depth.ravel(), -1))
    np.testing.assert_array_equal(got[:, 2], np.where(hit, frame.range.ravel(), -1))
    np.testing.assert_array_equal(got[:, 3:6], np.where(hit[:, None], frame.points.reshape(-1, 3), 0))


def test_mounting_on_a_body_with_an_offset_matches_a_site_and_a_camera_there():
    pos, quat = np.array([0.05, -0.02, 0.3]), np.array([0.9, 0.1, -0.2, 0.3])
    quat = quat / np.sqrt(quat @ quat)
    where = f'pos="{" ".join(map(repr, pos.tolist()))}" quat="{" ".join(map(repr, quat.tolist()))}"'
    xml = WORLD.format(sensors="", texts="").replace(
        '<site name="lidar" pos="0 0 .3"/>',
        f'<site name="lidar" pos="0 0 .3"/><site name="there" {where}/><camera name="cam_there" {where}/>')
    model = mujoco.MjModel.from_xml_string(xml)
    data = moving(model)
    for _ in range(20):
        mujoco.mj_step(model, data)
    pattern = rs.patterns.spinning(8, horizontal_samples=60)
    on_body = rs.Lidar(model, body="base", pattern=pattern, pos=pos, quat=quat)
    mounted, site = on_body.scan(data), rs.Lidar(model, "there", pattern).scan(data)
    xpos, xmat = on_body.mount.pose(data)
    np.testing.assert_allclose(xpos, data.site_xpos[model.site("there").id], atol=1e-12)
    np.testing.assert_allclose(xmat.ravel(), data.site_xmat[model.site("there").id], atol=1e-12)
    np.testing.assert_array_equal(mounted.geomid, site.geomid)
    np.testing.assert_allclose(mounted.range, site.range, rtol=1e-5)
    cam = rs.DepthCamera(model, "head", 32, 24, body="base", pos=pos, quat=quat).render(data)
    ref = rs.DepthCamera(model, "cam_there", 32, 24).render(data)
    np.testing.assert_array_equal(cam.geomid, ref.geomid)
    np.testing.assert_allclose(cam.depth, ref.depth, rtol=1e-5)
    # an offset from the camera's own frame
    offset = rs.DepthCamera(model, "head", 32, 24, pos=(0, 0, 0.1)).mount.pose(data)[0]
    np.testing.assert_allclose(offset, data.cam_xpos[model.camera("head").id]
                               + data.cam_xmat[model.camera("head").id].reshape(3, 3)[:, 2] * 0.1, atol=1e-12)
    # the declared lidar on a body with pos/quat equals the Python one
    spec = mujoco.MjSpec.from_string(xml)
    rs.add_lidar(spec, "l", body="base", pattern="spinning", channels=8, horizontal_samples=60, pos=pos, quat=quat)
    declared = spec.compile()
    d = mujoco.MjData(declared)
    d.qpos[:], d.qvel[:] = data.qpos, data.qvel
    with rs.attach(declared):
        mujoco.mj_forward(declared, d)
    scan = rs.Lidar(declared, body="base", pattern=pattern, pos=pos, quat=quat).scan(d)
    np.testing.assert_array_equal(d.sensordata, np.where(scan.hit, scan.range, -1))


def test_mount_arguments_are_checked():
    model = world("", "")
    with pytest.raises(ValueError, match="one of site, body= or camera="):
        rs.Lidar(model, "lidar", rs.patterns.vlp16(10), body="base")
    with pytest.raises(ValueError, match="one of site, body= or camera="):
        rs.Lidar(model, pattern=rs.patterns.vlp16(10))
    with pytest.raises(TypeError, match="needs a pattern"):
        rs.Lidar(model, "lidar")
    with pytest.raises(ValueError, match="body 'nope' is not in the model"):
        rs.Lidar(model, body="nope", pattern=rs.patterns.vlp16(10))
    with pytest.raises(ValueError, match="quat must be 4 finite numbers"):
        rs.Lidar(model, "lidar", rs.patterns.vlp16(10), quat=(1, 0, 0))
    with pytest.raises(ValueError, match="non-zero quaternion"):
        rs.DepthCamera(model, "head", 8, 6, quat=(0, 0, 0, 0))
    with pytest.raises(TypeError, match="pos must be 3 numbers"):
        rs.DepthCamera(model, "head", 8, 6, body="base", pos="up")
    data = mujoco.MjData(model)  # never posed: xmat is zero
    with pytest.raises(ValueError, match=r"body 'base' has no valid pose \(xpos = .*xmat = "):
        rs.Lidar(model, body="base", pattern=rs.patterns.vlp16(10)).scan(data)


V160 = "lidar pattern=vlp16 horizontal_samples=10"  # 160 rays: dim 160, so that the error shown is the other one
BAD = [  # (user sensors, texts, the error's words)
    (user("l", 5000), text("l", "lidar pattern=spinning channels=16 horizontal_samples=360"),
     "'l': dim is 5000; it must be 5760 = 5760 rays x 1 (range)"),
    (user("l", 10), text("l", "lidar pattern=vlp16 horizontal_samples=10 outputs=range,normal"),
     "'l': dim is 10; it must be 640 = 160 rays x 4 (range, normal)"),
    (user("d", 10, 'objtype="camera" objname="head"'), text("d", "depth"),
     "'d': dim is 10; it must be 76800 = 76800 pixels x 1 (depth)"),
    (user("l", 160), text("l", "lidar chanels=16"), "'l': unknown key 'chanels' for a lidar; the known keys: pattern, "
     "channels, vertical_fov"),
    (user("l", 160), text("l", "lidar width=3"), "'l': unknown key 'width' for a lidar"),
    (user("l", 160, 'objtype="geom" objname="ball"'), text("l", "lidar"),
     "'l': a lidar mounts on objtype 'site' or 'camera' or 'body', not 'geom'"),
    (user("l", 160, ""), text("l", "lidar"), "not 'unknown'"),
    (user("d", 48, 'objtype="geom" objname="ball"'), text("d", "depth width=8 height=6"),
     "'d': a depth mounts on objtype 'camera' or 'site' or 'body', not 'geom'"),
    (user("l", 160), text("m", "lidar"), "'m': the text 'raysensor:m' has no <user name='m'> sensor (the model's user "
     "sensors: ['l'])"),
    ('<rangefinder name="r" site="lidar"/>', text("r", "lidar"),
     "'r': must be a <user> sensor, not mjSENS_RANGEFINDER"),
    (user("l", 160), text("l", "radar"), "'l': the text must start with the sensor's kind, one of ['lidar', 'depth']"),
    (user("l", 160), text("l", "lidar channels=x"), "'l': channels='x': expected an integer"),
    (user("l", 160), text("l", "lidar vertical_fov=1,2,3"), "vertical_fov='1,2,3': expected 2 comma-separated numbers"),
    (user("l", 160), text("l", "lidar pattern=vlp32"), "pattern='vlp32': expected one of vlp16, hdl32e, os1"),
    (user("l", 160), text("l", "lidar pattern=vlp16 channels=4"), "'l': channels does not apply to pattern=vlp16 "
     "(its keys: horizontal_samples)"),
    (user("l", 160), text("l", "lidar dropout.p=0.1"),
     "'l': dropout has no parameter 'p'; its parameters: probability"),
    (user("l", 160), text("l", "lidar dropout=2"), "'l': Dropout.probability must be <= 1.0, got 2.0"),
    (user("l", 160), text("l", "lidar dropout"),
     "'l': dropout: Dropout.__init__() missing 1 required positional argument: 'probability'"),
    (user("l", 160), text("l", "lidar intensity_dropout=0.1,0.2,0.3"), "takes at most 2 values"),
    (user("l", 160), text("l", "lidar intensity.reflectivity=floor"), "expected geom:value pairs"),
    (user("l", 160), text("l", "lidar intensity=floor:1"), "give reflectivity by name"),
    (user("l", 160), text("l", f"{V160} intensity_dropout=0.1,0.2"), "IntensityDropout needs the Intensity effect"),
    (user("l", 160), text("l", "lidar motion_distortion.rotation_rate=10"), "motion_distortion needs the state at the "
     "end of the sweep"),
    (user("l", 160, extra='noise="0.1"'), text("l", "lidar range_noise=0.1"), "range noise is declared twice"),
    (user("l", 160).replace("real", "positive"), text("l", "lidar"), "datatype must be 'real'"),
    (user("l", 160), text("l", "lidar outputs=range,depth"), "a lidar has no output 'depth'"),
    (user("l", 160), text("l", "lidar outputs=intensity"), "the intensity output needs the intensity effect"),
    (user("l", 160), text("l", "lidar outputs=range,range"), "expected comma-separated outputs, each once"),
    (user("l", 160), text("l", "lidar pattern=vlp16 pattern=vlp16"), "pattern is given twice"),
    (user("l", 160), text("l", "lidar seed"), "seed needs a value"),
    (user("l", 160), text("l", f"{V160} bodyexclude=nope"), "bodyexclude: the model has no body named 'nope'"),
    (user("l", 160), text("l", f"{V160} quat=0,0,0,0"), "'l': quat must be a non-zero quaternion"),
]


@pytest.mark.parametrize("sensors, texts, message", BAD, ids=[m[:40] for _, _, m in BAD])
def test_bad_declarations_name_the_sensor_and_what_is_expected(sensors, texts, message):
    model = world(sensors, texts)
    with pytest.raises(ValueError) as err:
        rs.attach(model)
    assert str(err.value).startswith("raysensor sensor '") and message in str(err.value), str(err.value)
    assert mujoco.get_mjcb_sensor() is None  # nothing is installed for a bad model


def test_depth_on_a_body_with_its_own_fovy():
    model = world(user("eye", 48 * 36, 'objtype="body" objname="base"'),
                  text("eye", "depth fovy=60 width=48 height=36 pos=0.1,0,0.2 quat=0.5,0.5,-0.5,-0.5"))
    values, sensor, data = declared_values(model, "eye")
    cam = rs.DepthCamera(model, body="base", fovy=60, width=48, height=36, pos=(0.1, 0, 0.2), quat=(0.5, 0.5, -0.5, -0.5))
    assert sensor.camid is None and sensor.intrinsics == cam.intrinsics
    depth = cam.render(data).depth
    np.testing.assert_array_equal(values, np.where(np.isfinite(depth), depth, -1).ravel())


def test_depth_on_a_site_with_sensorsize_and_focal():
    model = world(user("eye", 320 * 240), text("eye", "depth sensorsize=0.008,0.006 focal=0.004,0.004"))
    values, sensor, _ = declared_values(model, "eye")
    assert (sensor.width, sensor.height) == (320, 240) and sensor.intrinsics[0] == pytest.approx(160)


def test_exclusion_keys():
    model = world(user("l", 360), text("l", "lidar pattern=spinning channels=4 horizontal_samples=90 "
                                            "subtree=base geomexclude=ball,post bodyexclude=arm min_range=0.5"))
    _, lidar, data = declared_values(model, "l")
    skipped = {model.geom(g).name for g in lidar.excluded_geoms(data)}
    assert skipped == {"chassis", "ball", "post", model.geom(model.body("arm").geomadr[0]).name}
    assert lidar.min_range == 0.5


@pytest.mark.parametrize("data, words", [
    ("depth fovy=60", "a depth sensor on a camera has the camera's intrinsics"),
    ("lidar geomexclude=nothing", "geomexclude: the model has no geom named 'nothing'"),
    ("lidar subtree=", "subtree: the model has no body named ''"),
])
def test_bad_keys_name_the_sensor(data, words):
    obj = 'objtype="camera" objname="head"' if data.startswith("depth") else 'objtype="site" objname="lidar"'
    model = world(user("s", 320 * 240 if data.startswith("depth") else 28800, obj), text("s", data))
    with pytest.raises(ValueError, match=words):
        rs.attach(model).detach()


def test_cli_sensors_lists_the_declarations(tmp_path, capsys):
    path = tmp_path / "robot.xml"
    path.write_text(WORLD.format(sensors=ISSUE_SENSORS, texts=ISSUE_TEXTS))
    assert cli.main(["sensors", str(path)]) == 0
    out = capsys.readouterr().out
    assert re.search(r"front_lidar +lidar +site 'lidar' +5760 +5760 +range +Dropout\(probability=0.02\), "
                     r"RangeNoise\(s0=0.01", out), out
    assert re.search(r"head_depth +depth +camera 'head' +3072 +3072 +depth +-", out), out
    bad = tmp_path / "bad.xml"
    bad.write_text(WORLD.format(sensors=user("l", 7), texts=text("l", "lidar")))
    assert cli.main(["sensors", str(bad)]) == 2
    assert "error: raysensor sensor 'l': dim is 7" in capsys.readouterr().err


def test_cli_scan_and_render_take_a_declared_sensor(tmp_path, capsys):
    path = tmp_path / "robot.xml"
    path.write_text(WORLD.format(sensors=ISSUE_SENSORS, texts=ISSUE_TEXTS))
    assert cli.main(["scan", str(path), "--sensor", "front_lidar", "-o", str(tmp_path / "s.ply")]) == 0
    assert "declared sensor 'front_lidar'" in capsys.readouterr().out
    assert (tmp_path / "s.ply").read_bytes().startswith(b"ply")
    assert cli.main(["render", str(path), "--sensor", "head_depth", "-o", str(tmp_path / "d.png")]) == 0
    assert "64 x 48" in capsys.readouterr().out
    assert cli.main(["render", str(path), "--sensor", "front_lidar"]) == 2
    assert "'front_lidar' is a lidar; render takes a depth sensor" in capsys.readouterr().err
    assert cli.main(["scan", str(path), "--sensor", "nope"]) == 2
    assert "no declared sensor 'nope'" in capsys.readouterr().err
    assert cli.main(["scan", str(path), "--sensor", "front_lidar", "--site", "lidar"]) == 2
    assert cli.main(["scan", str(path)]) == 2
