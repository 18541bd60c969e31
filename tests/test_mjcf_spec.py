"""The MjSpec writers (raysensor/mjcf/spec.py): add_lidar and add_depth_camera write what they were
given, every pattern preset and Pattern object through them, and their refusals up front."""

import mujoco
import numpy as np
import pytest

import raysensor as rs
from raysensor import effects as fx, mjcf
from mjcf_scenes import WORLD
from mjcf_scenes import no_callback_left  # noqa: F401 - autouse: each test leaves the sensor callback as it was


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


def mjcf_world_xml():
    return WORLD.format(sensors="", texts="")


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
