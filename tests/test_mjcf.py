"""Sensors declared in the model file: mj_step / mj_forward fill sensordata as the same sensors built in
Python and called by hand; declared effects and noise; several models; detach and the callback set
before; compiling while attached; bad declarations; the MjSpec writers; mounting on a body."""

import copy
import re

import mujoco
import numpy as np
import pytest

import raysensor as rs
from raysensor import cli, effects as fx, mjcf

WORLD = """<mujoco><option timestep="0.01"/><worldbody>
  <geom name="floor" type="plane" size="0 0 1"/>
  <geom name="ball" type="sphere" size=".5" pos="2 0 .5"/>
  <geom name="crate" type="box" size=".3 .3 .3" pos="-1 1.5 .3" rgba=".2 .4 .9 1"/>
  <geom name="post" type="capsule" size=".1 .6" pos="0 -2 .6"/>
  <body name="base" pos="0 0 .2">
    <joint name="x" type="slide" axis="1 0 0"/><joint name="yaw" type="hinge" axis="0 0 1"/>
    <geom name="chassis" type="sphere" size=".15" mass="5"/>
    <site name="lidar" pos="0 0 .3"/>
    <camera name="head" pos=".1 0 .2" xyaxes="0 -1 0 0 0 1"/>
  </body>
  <body name="arm" pos="0 1 .5"><geom type="box" size=".05 .05 .2"/></body>
</worldbody>
<sensor>{sensors}</sensor>
<custom>{texts}</custom></mujoco>"""

# the issue's declaration, as written
ISSUE_SENSORS = """
  <user name="front_lidar" objtype="site" objname="lidar" needstage="pos" datatype="real"
        dim="5760" noise="0.01"/>
  <user name="head_depth" objtype="camera" objname="head" needstage="pos" datatype="real" dim="3072"/>"""
ISSUE_TEXTS = """
  <text name="raysensor:front_lidar"
        data="lidar pattern=spinning channels=16 vertical_fov=-15,15 horizontal_samples=360 dropout=0.02"/>
  <text name="raysensor:head_depth" data="depth width=64 height=48"/>"""


def world(sensors: str = ISSUE_SENSORS, texts: str = ISSUE_TEXTS) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(WORLD.format(sensors=sensors, texts=texts))


def user(name: str, dim: int, obj: str = 'objtype="site" objname="lidar"', extra: str = "") -> str:
    return f'<user name="{name}" {obj} needstage="pos" datatype="real" dim="{dim}" {extra}/>'


def text(name: str, data: str) -> str:
    return f'<text name="raysensor:{name}" data="{data}"/>'


@pytest.fixture(autouse=True)
def no_callback_left():
    """Every test leaves MuJoCo's sensor callback as it found it (none)."""
    assert mujoco.get_mjcb_sensor() is None
    yield
    attached = list(mjcf._HOOK.attached.values())
    for handle in attached:
        handle.detach()
    leftover = mujoco.get_mjcb_sensor()
    mujoco.set_mjcb_sensor(None)
    assert not attached and leftover is None, "a test left sensors attached or a sensor callback set"


def moving(model: mujoco.MjModel) -> mujoco.MjData:
    data = mujoco.MjData(model)
    data.qvel[:2] = [0.8, 1.5]  # the base drives and turns: every step sees another scene
    return data


def by_hand(model, data, sensor, step, world=0):
    """The value a declared sensor of this configuration writes, from a Python sensor called by hand."""
    sensor.frame = step
    if isinstance(sensor, rs.Lidar):
        scan = sensor.scan(data, world=world)
        return np.where(scan.hit, scan.range, -1.0)
    frame = sensor.render(data, world=world)
    hit = frame.geomid >= 0 if frame.status is None else frame.status == fx.Status.HIT
    return np.where(hit, frame.depth, -1.0).ravel()


def issue_sensors_in_python(model):
    """The issue's two sensors built in Python: seeds are the sensors' ids (the text's default)."""
    lidar = rs.Lidar(model, "lidar", rs.patterns.spinning(16, (-15, 15), 360), seed=0,
                     effects=[fx.Dropout(0.02), fx.RangeNoise(s0=0.01)])
    depth = rs.DepthCamera(model, "head", 64, 48, seed=1)
    return lidar, depth


def test_issue_example_mj_step_fills_sensordata_as_the_python_sensors():
    model = world()
    data = moving(model)
    lidar, depth = issue_sensors_in_python(model)
    with rs.attach(model) as sensors:
        assert list(sensors) == ["front_lidar", "head_depth"]
        assert isinstance(sensors["front_lidar"], rs.Lidar) and isinstance(sensors["head_depth"], rs.DepthCamera)
        camera = sensors["head_depth"]
        assert sensors["front_lidar"].nray == 5760 and (camera.width, camera.height) == (64, 48)
        for step in range(5):
            before = copy.copy(data)  # the state mj_step's sensors see
            mujoco.mj_step(model, data)
            mujoco.mj_forward(model, before)
            lid, dep = by_hand(model, before, lidar, step), by_hand(model, before, depth, step)
            np.testing.assert_array_equal(data.sensor("front_lidar").data, lid)
            np.testing.assert_array_equal(data.sensor("head_depth").data, dep)
            assert 0.1 < np.mean(lid == -1) < 0.9 and np.mean(dep > 0) > 0.5  # hits and misses both
        assert not sensors.errors


def test_mj_forward_fills_the_same_values_as_mj_step_from_that_state():
    model = world()
    data = moving(model)
    with rs.attach(model):
        for _ in range(3):
            mujoco.mj_step(model, data)
        before = copy.copy(data)
        mujoco.mj_step(model, data)
        stepped = data.sensordata.copy()
        mujoco.mj_forward(model, before)
        np.testing.assert_array_equal(before.sensordata, stepped)
        lidar, depth = issue_sensors_in_python(model)
        np.testing.assert_array_equal(before.sensor("front_lidar").data, by_hand(model, before, lidar, 3))
        np.testing.assert_array_equal(before.sensor("head_depth").data, by_hand(model, before, depth, 3))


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


def test_noise_is_keyed_by_seed_world_and_step():
    model = world()
    with rs.attach(model) as sensors:
        a, b = mujoco.MjData(model), mujoco.MjData(model)
        mujoco.mj_forward(model, a)
        mujoco.mj_forward(model, b)
        np.testing.assert_array_equal(a.sensordata, b.sensordata)  # same seed, world and step
        sensors.set_world(b, 3)
        mujoco.mj_forward(model, b)
        assert not np.array_equal(a.sensordata, b.sensordata)
        lidar = issue_sensors_in_python(model)[0]
        np.testing.assert_array_equal(b.sensor("front_lidar").data, by_hand(model, b, lidar, 0, world=3))
        a.time = 0.05  # step 5
        mujoco.mj_forward(model, a)
        np.testing.assert_array_equal(a.sensor("front_lidar").data, by_hand(model, a, lidar, 5))
        with pytest.raises(ValueError, match="index"):
            sensors.set_world(b, -1)
        with pytest.raises(ValueError, match="attached model"):
            sensors.set_world(mujoco.MjData(world()), 1)


def test_two_models_attached_at_once_and_detached_one_by_one():
    one, two = world(), world(user("down", 4, extra='noise="0"'), text("down", "lidar pattern=grid size=0.1,0.1"))
    d1, d2 = mujoco.MjData(one), mujoco.MjData(two)
    s1, s2 = rs.attach(one), rs.attach(two)
    mujoco.mj_forward(one, d1)
    mujoco.mj_forward(two, d2)
    grid = rs.Lidar(two, "lidar", rs.patterns.grid(size=(0.1, 0.1))).scan(d2)
    np.testing.assert_array_equal(d2.sensordata, np.where(grid.hit, grid.range, -1))
    assert np.all((d2.sensordata > 0) & (d2.sensordata < 0.5))  # the chassis, below the site
    np.testing.assert_array_equal(d1.sensor("head_depth").data, by_hand(one, d1, issue_sensors_in_python(one)[1], 0))
    s1.detach()
    assert not s1.attached and s2.attached
    mujoco.mj_forward(one, d1)
    mujoco.mj_forward(two, d2)
    assert np.all(d1.sensordata == 0) and np.all(d2.sensordata > 0)  # MuJoCo zeroes a user sensor's slots
    s1.detach()  # twice: nothing more
    s2.detach()
    assert mujoco.get_mjcb_sensor() is None
    mujoco.mj_forward(two, d2)
    assert np.all(d2.sensordata == 0)


def test_compiling_a_model_with_user_sensors_while_attached():
    """A plain Python callback makes MuJoCo's compiler fail on any model with a user sensor; raysensor's
    native callback does not, and a model compiled meanwhile is not filled until attached."""
    xml = WORLD.format(sensors=ISSUE_SENSORS, texts=ISSUE_TEXTS)
    mujoco.set_mjcb_sensor(lambda m, d, stage: None)
    with pytest.raises(ValueError, match="Python exception raised"):
        mujoco.MjModel.from_xml_string(xml)
    mujoco.set_mjcb_sensor(None)
    model = world()
    with rs.attach(model):
        other = mujoco.MjModel.from_xml_string(xml)
        spec = mujoco.MjSpec.from_string(xml)
        compiled = spec.compile()
        data = mujoco.MjData(other)
        mujoco.mj_step(other, data)
        assert np.all(data.sensordata == 0)  # not attached
        with rs.attach(compiled):
            data = mujoco.MjData(compiled)
            mujoco.mj_forward(compiled, data)
            assert np.any(data.sensordata != 0)


def test_a_callback_set_before_is_called_and_restored():
    model = world(ISSUE_SENSORS + '<user name="mine" dim="1" needstage="pos"/>', ISSUE_TEXTS)
    calls = []

    def mine(m, d, stage):
        calls.append(stage)
        d.sensor("mine").data[0] = 42.0

    mujoco.set_mjcb_sensor(mine)
    data = mujoco.MjData(model)
    with rs.attach(model):
        assert mujoco.get_mjcb_sensor() is not mine
        plain = mujoco.MjModel.from_xml_string(WORLD.format(sensors='<user name="mine" dim="1"/>', texts=""))
        mujoco.mj_forward(model, data)
        assert data.sensor("mine").data[0] == 42.0 and np.any(data.sensor("head_depth").data > 0)
        other = mujoco.MjData(plain)
        mujoco.mj_forward(plain, other)  # a model raysensor does not know still gets the user's callback
        assert other.sensordata[0] == 42.0
    assert mujoco.get_mjcb_sensor() is mine
    mujoco.set_mjcb_sensor(None)


def test_a_native_callback_set_before_is_called_and_restored():
    model = world(ISSUE_SENSORS + '<user name="mine" dim="1" needstage="pos"/>', ISSUE_TEXTS)
    adr = int(model.sensor("mine").adr[0])

    @mjcf._SENSOR_FN
    def native(m, d, stage):  # writes through the raw mjData: sensordata is its own array
        data.sensordata[adr] = 7.0

    data = mujoco.MjData(model)
    mujoco.set_mjcb_sensor(native)
    with rs.attach(model):
        mujoco.mj_forward(model, data)
        assert data.sensordata[adr] == 7.0 and np.any(data.sensor("head_depth").data > 0)
    assert mujoco.get_mjcb_sensor() is native
    mujoco.set_mjcb_sensor(None)


def test_a_sensor_that_fails_in_the_callback_reads_nan_and_warns(monkeypatch):
    model = world()
    data = mujoco.MjData(model)
    with rs.attach(model) as sensors:
        for method in ("scan", "frame_cast"):  # alone, or in the model's one launch
            monkeypatch.setattr(sensors["front_lidar"], method, lambda *a, **k: 1 / 0)
        with pytest.warns(RuntimeWarning, match="'front_lidar' failed.*division by zero"):
            mujoco.mj_step(model, data)
        assert np.all(np.isnan(data.sensor("front_lidar").data)) and np.any(data.sensor("head_depth").data > 0)
        assert "division by zero" in sensors.errors["front_lidar"]
        for method in ("scan", "frame_cast"):
            monkeypatch.setattr(sensors["front_lidar"], method,
                                lambda *a, **k: (_ for _ in ()).throw(KeyboardInterrupt))
        with pytest.raises(KeyboardInterrupt):  # raised again once mj_step returns
            mujoco.mj_step(model, data)
            for _ in range(1000):
                pass


def test_cutoff_is_mujocos_applied_after_the_callback():
    model = world(user("short", 360, extra='cutoff="1.5"'),
                  text("short", "lidar pattern=spinning channels=4 horizontal_samples=90"))
    data = mujoco.MjData(model)
    with rs.attach(model):
        mujoco.mj_forward(model, data)
    scan = rs.Lidar(model, "lidar", rs.patterns.spinning(4, horizontal_samples=90)).scan(data)
    np.testing.assert_array_equal(data.sensordata, np.clip(np.where(scan.hit, scan.range, -1), -1.5, 1.5))
    assert np.any(data.sensordata == 1.5) and np.any(data.sensordata == -1)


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


@pytest.mark.parametrize("keys, make", [
    (dict(pattern="vlp16", horizontal_samples=60), lambda: rs.patterns.vlp16(60)),
    (dict(pattern="hdl32e", horizontal_samples=40), lambda: rs.patterns.hdl32e(40)),
    (dict(pattern="os1", channels=32, horizontal_samples=50), lambda: rs.patterns.os1(32, 50)),
    (dict(pattern="spinning", elevations=(-10, 0, 5), horizontal_fov=90, horizontal_samples=9),
     lambda: rs.patterns.spinning(elevations=(-10, 0, 5), horizontal_fov=90, horizontal_samples=9)),
    (dict(pattern="grid", resolution=0.05, size=(0.4, 0.2), direction=(0, 0.3, -1)),
     lambda: rs.patterns.grid(0.05, (0.4, 0.2), (0, 0.3, -1))),
    (dict(), lambda: rs.patterns.vlp16()),
], ids=["vlp16", "hdl32e", "os1", "spinning", "grid", "default"])
def test_every_pattern_preset_through_add_lidar(keys, make):
    spec = mujoco.MjSpec.from_string(WORLD.format(sensors="", texts=""))
    sensor = rs.add_lidar(spec, "scan", site="lidar", **keys)
    pattern = make()
    assert sensor.dim == len(pattern)
    model = spec.compile()
    data = mujoco.MjData(model)
    with rs.attach(model):
        mujoco.mj_forward(model, data)
    scan = rs.Lidar(model, "lidar", pattern, seed=int(model.sensor("scan").id)).scan(data)
    np.testing.assert_array_equal(data.sensordata, np.where(scan.hit, scan.range, -1))


def test_add_lidar_and_add_depth_camera_write_what_they_were_given():
    spec = mujoco.MjSpec.from_string(WORLD.format(sensors="", texts=""))
    effects = [fx.RangeLimits(0.2, 8.0), fx.Intensity(reflectivity={"floor": 0.3}, attenuation=0.01),
               fx.Dropout(0.1), fx.BeamDivergence(0.002, rings=1, mode="all", max_returns=3)]
    lidar = rs.add_lidar(spec, "l", body="base", pattern="spinning", channels=4, horizontal_samples=10,
                         pos=(0, 0, 0.5), quat=(1, 0, 0, 1), geomgroup=(1, 1, 1, 0, 0, 0), effects=effects,
                         outputs=("range", "status", "intensity"), noise=0.02, cutoff=30.0)
    depth = rs.add_depth_camera(spec, "d", camera="head", width=16, height=12, effects=[fx.Quantization(0.01)])
    assert lidar.dim == 40 * 3 * 3 and depth.dim == 192 and lidar.noise == 0.02 and lidar.cutoff == 30.0
    model = spec.compile()
    declared = mjcf.declarations(model)
    assert declared["l"].mount == ("body", model.body("base").id) and declared["l"].returns == 3
    assert repr(declared["l"].effects) == repr((*effects, fx.RangeNoise(s0=0.02)))  # NaN fill: compared by repr
    assert declared["l"].options["geomgroup"] == (1, 1, 1, 0, 0, 0)
    assert declared["d"].effects == (fx.Quantization(0.01),) and declared["d"].options["width"] == 16
    cam = mujoco.MjSpec.from_string(WORLD.format(sensors="", texts=""))
    cam.camera("head").resolution = [20, 10]
    assert rs.add_depth_camera(cam, "d", camera="head").dim == 200  # the camera's resolution
    with pytest.raises(ValueError, match="one of site=, body= or camera="):
        rs.add_lidar(spec, "x", site="lidar", body="base")
    with pytest.raises(ValueError, match="no camera 'nope'"):
        rs.add_depth_camera(spec, "x", camera="nope")
    with pytest.raises(ValueError, match="unknown key 'chanels'"):
        rs.add_lidar(spec, "x", site="lidar", chanels=4)
    with pytest.raises(TypeError, match="effects"):
        rs.add_lidar(spec, "x", site="lidar", effects=[fx.MotionDistortion(rotation_rate=10)])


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


LIDAR = 'objtype="site" objname="lidar"'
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


def test_attach_refuses_a_model_without_declarations_and_a_model_attached_twice():
    with pytest.raises(ValueError, match="declares no raysensor sensors"):
        rs.attach(world(user("l", 160), ""))
    with pytest.raises(TypeError, match="model must be a mujoco.MjModel"):
        rs.attach("model.xml")
    model = world()
    with rs.attach(model):
        with pytest.raises(ValueError, match="attached already"):
            rs.attach(model)
    with pytest.raises(KeyError, match="no declared raysensor sensor 'x'"):
        rs.attach(model)["x"]
    for handle in list(mjcf._HOOK.attached.values()):
        handle.detach()


def test_rollout_calls_the_attached_sensors():
    """mujoco.rollout (4.0.1) runs the sensor callback for each of its MjData, so attached sensors are filled;
    the sensors' own batch API (a list of MjData, one launch) is the cheaper way to many worlds."""
    from mujoco import rollout

    model = world()
    data = moving(model)
    state = np.empty(mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS))
    mujoco.mj_getState(model, data, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    with rs.attach(model):
        _, sensordata = rollout.rollout(model, mujoco.MjData(model), state[None], nstep=2)
    mujoco.mj_forward(model, data)  # the rollout's first step sees this state
    lidar, depth = issue_sensors_in_python(model)
    np.testing.assert_array_equal(sensordata[0, 0, :5760], by_hand(model, data, lidar, 0))
    np.testing.assert_array_equal(sensordata[0, 0, 5760:], by_hand(model, data, depth, 0))
    assert not np.array_equal(sensordata[0, 1], sensordata[0, 0])  # the second step moved on


def test_readme_key_table_is_the_modules():
    from pathlib import Path

    readme = (Path(__file__).parent.parent / "docs" / "mjcf.md").read_text()
    assert mjcf.key_table() in readme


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


def test_a_models_sensors_are_cast_in_one_launch_per_stage(monkeypatch):
    from raysensor import scene as scene_module

    model = world(ISSUE_SENSORS + user("side", 720),
                  ISSUE_TEXTS + text("side", "lidar pattern=spinning channels=2 horizontal_samples=360 "
                                             "quat=0.7071,0.7071,0,0"))
    data = moving(model)
    casts = []
    real = scene_module.launch_sliced
    monkeypatch.setattr(scene_module, "launch_sliced", lambda *a, **k: (casts.append(a[0]), real(*a, **k))[1])
    with rs.attach(model) as attached:
        alone = {name: d.make(model) for name, d in attached.declarations.items()}  # each cast by itself
        for step in range(3):
            before = copy.copy(data)  # the state mj_step's sensors see
            casts.clear()
            mujoco.mj_step(model, data)
            assert len(casts) == 1, f"step {step}: {len(casts)} cast launches for the model's 3 sensors"
            mujoco.mj_forward(model, before)
            for name, sensor in alone.items():  # and each reads what it reads alone, bit for bit
                np.testing.assert_array_equal(data.sensor(name).data, by_hand(model, before, sensor, step))


def test_a_declared_livox_lidar_continues_its_pattern_each_step_and_writes_labels():
    n = len(rs.patterns.livox("mid360"))
    model = world(user("livox", 3 * n), text("livox", "lidar pattern=mid360 outputs=range,bodyid,group"))
    data = moving(model)
    lidar = rs.Lidar(model, "lidar", rs.patterns.livox("mid360"), seed=int(model.sensor("livox").id))
    with rs.attach(model):
        for step in range(3):
            before = copy.copy(data)  # the state mj_step's sensors see
            mujoco.mj_step(model, data)
            mujoco.mj_forward(model, before)
            lidar.frame = step  # the step keys the frame of the pattern, as it keys the draws
            scan = lidar.scan(before)
            values = data.sensor("livox").data.reshape(n, 3)
            np.testing.assert_array_equal(values[:, 0], np.where(scan.hit, scan.range, -1))
            np.testing.assert_array_equal(values[:, 1], scan.bodyid)
            np.testing.assert_array_equal(values[:, 2], scan.group)
            assert set(np.unique(values[:, 1])) >= {-1, 0}
    assert not np.array_equal(scan.pattern.directions, rs.patterns.livox("mid360").frame(0).directions)


@pytest.mark.parametrize("keys, make", [
    (dict(pattern="rosette", fov=(60.0, 40.0), points_per_second=20_000, frame_rate=20, prism_rates=(90.1, -55.7)),
     lambda path: rs.patterns.rosette((60.0, 40.0), 20_000, 20, (90.1, -55.7))),
    (dict(pattern="mid360_style", points_per_second=40_000, lasers=2, nod_rate=50.3, elevation_range=(-10, 30)),
     lambda path: rs.patterns.mid360_style(40_000, lasers=2, nod_rate=50.3, elevation_range=(-10, 30))),
    (dict(pattern="avia", frame_rate=20), lambda path: rs.patterns.livox("avia", 20)),
    (dict(pattern="csv", rays_per_frame=3), lambda path: rs.patterns.from_csv(path, rays_per_frame=3)),
], ids=["rosette", "mid360_style", "avia", "csv"])
def test_livox_patterns_through_add_lidar(keys, make, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the csv path is relative to the working directory
    (tmp_path / "scan.csv").write_text("0,0,80\n0.001,90,95\n0.002,180,90\n0.003,-90,100\n")
    if keys["pattern"] == "csv":
        keys = {**keys, "path": "scan.csv"}
    spec = mujoco.MjSpec.from_string(WORLD.format(sensors="", texts=""))
    sensor = rs.add_lidar(spec, "scan", site="lidar", **keys)
    sequence = make("scan.csv")
    assert sensor.dim == len(sequence)
    model = spec.compile()
    data = mujoco.MjData(model)
    with rs.attach(model) as sensors:
        mujoco.mj_forward(model, data)
        np.testing.assert_array_equal(sensors["scan"].pattern.directions, sequence.frame(0).directions)
    scan = rs.Lidar(model, "lidar", sequence, seed=int(model.sensor("scan").id)).scan(data)
    np.testing.assert_array_equal(data.sensordata, np.where(scan.hit, scan.range, -1))
