"""MuJoCo's sensor callback while sensors are attached (raysensor/mjcf/callback.py): several models;
detach and the callback set before; compiling while attached; a sensor that fails inside it; cutoff
after it; rollout."""

import mujoco
import numpy as np
import pytest

import raysensor as rs
from raysensor.mjcf.callback import SENSOR_FN
from mjcf_scenes import ISSUE_SENSORS, ISSUE_TEXTS, WORLD, by_hand, issue_sensors_in_python, moving, text, user, world
from mjcf_scenes import no_callback_left  # noqa: F401 - autouse: each test leaves the sensor callback as it was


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

    @SENSOR_FN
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
