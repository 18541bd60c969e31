"""Issue 17's keys for sensors declared in the model file: exclusion, min_range, depth sensors on a
site or body with intrinsics of their own; and the MjSpec writers refusing up front."""

import mujoco
import numpy as np
import pytest

import raysensor as rs
from raysensor import mjcf
from test_mjcf import user, world, text


def posed(model):
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return data


def declared_values(model, name):
    data = posed(model)
    with rs.attach(model) as sensors:
        mujoco.mj_forward(model, data)
        return data.sensor(name).data.copy(), sensors[name], data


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


def test_spec_writers_refuse_up_front_and_leave_the_spec_as_it_was():
    spec = mujoco.MjSpec.from_string(mjcf_world_xml())
    rs.add_lidar(spec, "l", site="lidar", pattern="vlp16", horizontal_samples=90)
    before = spec.to_xml()
    for call in (lambda: rs.add_lidar(spec, "l", site="lidar"),  # the name is taken
                 lambda: rs.add_lidar(spec, "m", site="nosite"),
                 lambda: rs.add_depth_camera(spec, "d", camera="nocam"),
                 lambda: rs.add_depth_camera(spec, "d", body="base", width=0)):
        with pytest.raises(ValueError):
            call()
        assert spec.to_xml() == before
    rs.add_depth_camera(spec, "d", body="base", fovy=50, width=32, height=24)
    model = spec.compile()
    assert model.sensor("d").dim[0] == 32 * 24 and model.sensor("l").dim[0] == 16 * 90


def mjcf_world_xml():
    from test_mjcf import WORLD
    return WORLD.format(sensors="", texts="")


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


@pytest.mark.parametrize("pattern", [rs.patterns.vlp16(90), rs.patterns.hdl32e(60), rs.patterns.os1(32, 64),
                                     rs.patterns.spinning(5, (-40, 7.5), 33, 120.0),
                                     rs.patterns.spinning(elevations=[-3.3, 0.1, 12.0], horizontal_samples=7)])
def test_add_lidar_takes_a_pattern_object(pattern):
    spec = mujoco.MjSpec.from_string(mjcf_world_xml())
    rs.add_lidar(spec, "l", site="lidar", pattern=pattern)
    model = spec.compile()
    with rs.attach(model) as sensors:
        np.testing.assert_array_equal(sensors["l"].pattern.directions, pattern.directions)


def test_add_lidar_refuses_a_pattern_the_text_cannot_hold():
    spec = mujoco.MjSpec.from_string(mjcf_world_xml())
    for pattern in (rs.patterns.grid(), rs.patterns.from_directions([[1, 0, 0], [0, 1, 0.2]])):
        with pytest.raises(ValueError, match="a preset or a spinning"):
            rs.add_lidar(spec, "l", site="lidar", pattern=pattern)
    with pytest.raises(ValueError, match="drop channels"):
        rs.add_lidar(spec, "l", site="lidar", pattern=rs.patterns.vlp16(), channels=4)
    assert spec.sensor("l") is None
