"""The attached sensors (raysensor/mjcf/attached.py): mj_step / mj_forward fill sensordata as the same
sensors built in Python and called by hand; noise keyed by seed, world and step; errors; attach's
refusals; one cast launch per stage."""

import copy

import mujoco
import numpy as np
import pytest

import raysensor as rs
from raysensor.mjcf.callback import HOOK
from mjcf_scenes import ISSUE_SENSORS, ISSUE_TEXTS, by_hand, issue_sensors_in_python, moving, posed, text, user, world
from mjcf_scenes import no_callback_left  # noqa: F401 - autouse: each test leaves the sensor callback as it was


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


def test_errors_forget_a_sensor_that_recovered():
    model = world(user("l", 360), text("l", "lidar pattern=spinning channels=4 horizontal_samples=90"))
    data = posed(model)
    with rs.attach(model) as sensors:
        data.qpos[:] = np.nan
        with pytest.warns(RuntimeWarning, match="'l' failed"):
            mujoco.mj_forward(model, data)
        assert "l" in sensors.errors and np.all(np.isnan(data.sensor("l").data))
        data.qpos[:] = 0
        mujoco.mj_forward(model, data)
        assert "l" not in sensors.errors and np.all(np.isfinite(data.sensor("l").data))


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
    for handle in list(HOOK.attached.values()):
        handle.detach()


def test_a_models_sensors_are_cast_in_one_launch_per_stage(monkeypatch):
    from raysensor.scene import casting as scene_module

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
