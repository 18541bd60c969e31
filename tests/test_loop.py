"""Sensors in a simulation loop (issue 17): equal copies of a model, sensor rates, some worlds."""

import os
import pickle
import subprocess
import sys
import textwrap
from pathlib import Path

import mujoco
import numpy as np
import pytest

import raysensor as rs
from raysensor.bench.models import demo_model, spheres_model

ROOT = Path(__file__).parent.parent


def posed(model, qpos=None):
    data = mujoco.MjData(model)
    if qpos is not None:
        data.qpos[:] = qpos
    mujoco.mj_forward(model, data)
    return data


# ---- equal copies of a model are the same model -------------------------------------------------

def test_pickled_model_data_and_sensors_render_alike_in_a_spawned_process(tmp_path):
    """multiprocessing's spawn hands work over as pickles: MjData pickles its own copy of the model
    (d2.model is not m2), which raysensor once refused as "another model"."""
    model = demo_model()
    data = posed(model)
    cam = rs.DepthCamera(model, "depth", 64, 48, effects=[rs.effects.RangeNoise(0.01)])
    lidar = rs.Lidar(model, "lidar", rs.patterns.vlp16())
    depth, ranges = cam.render(data).depth, lidar.scan(data).range
    cam.frame = 0
    blob = tmp_path / "work.pkl"
    blob.write_bytes(pickle.dumps((model, data, cam, lidar)))
    m2, d2, cam2, _ = pickle.loads(blob.read_bytes())
    assert d2.model is not m2 and cam2.model is m2
    np.testing.assert_array_equal(cam2.render(d2).depth, depth)
    code = f"""
        import pickle, numpy as np
        m2, d2, cam2, lidar2 = pickle.loads(open({str(blob)!r}, "rb").read())
        np.savez({str(tmp_path / "out.npz")!r}, depth=cam2.render(d2).depth, range=lidar2.scan(d2).range)
    """
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, timeout=300,
                          env=env)
    assert done.returncode == 0, done.stderr[-2000:]
    out = np.load(tmp_path / "out.npz")
    np.testing.assert_array_equal(out["depth"], depth)
    np.testing.assert_array_equal(out["range"], ranges)


def test_a_different_model_is_still_refused():
    model = demo_model()
    lidar = rs.Lidar(model, "lidar", [[1, 0, 0]])
    lidar.scan(posed(pickle.loads(pickle.dumps(model))))  # an equal copy
    other = demo_model()
    other.geom_size[0, 0] += 1
    with pytest.raises(ValueError, match="another model"):
        lidar.scan(posed(other))
    with pytest.raises(ValueError, match="another model"):
        lidar.scan(posed(spheres_model(3)))


# ---- sensor rates: MuJoCo 4.1's sensor interval, for attached sensors ------------------------------

RATED = """<mujoco><option timestep="{timestep}" gravity="0 0 0"/><worldbody>
  <geom name="floor" type="plane" size="0 0 1"/>
  <body name="drone" pos="0 0 1"><joint name="z" type="slide" axis="0 0 1" damping="0"/>
    <geom type="box" size="0.05 0.05 0.02" pos="0.3 0 0" contype="0" conaffinity="0"/>
    <site name="down" zaxis="0 0 -1"/></body></worldbody>
  <sensor><rangefinder name="mujoco" site="down" {attrs}/>
    <user name="ours" objtype="site" objname="down" needstage="pos" datatype="real" dim="1"/></sensor>
  <custom><text name="raysensor:ours" data="lidar pattern=grid resolution=1 size=0,0 direction=0,0,1 {text}"/></custom>
</mujoco>"""


def rated(timestep=0.003, attrs='interval="0.01 -0.004" nsample="1"', text="interval=0.01,-0.004"):
    model = mujoco.MjModel.from_xml_string(RATED.format(timestep=timestep, attrs=attrs, text=text))
    data = mujoco.MjData(model)
    data.qvel[0] = 2.0
    return model, data


def casts(sensors, name):
    """Count the sensor's casts in the callback."""
    sensor, count = sensors[name], [0]
    frame_cast = sensor.frame_cast

    def counted(*args, **kwargs):
        count[0] += 1
        return frame_cast(*args, **kwargs)

    sensor.frame_cast = counted
    return count


@pytest.mark.parametrize("timestep, phase", [(0.003, -0.004), (0.002, 0.0), (0.003, 0.0)])
def test_interval_holds_as_mujocos_own_sensors(timestep, phase):
    """A rangefinder with the same interval (and nsample="1", without which MuJoCo 4.1 ignores the
    interval) reads the same values at the same steps; raysensor casts only on its ticks. Before,
    the user sensor was cast and changed on every step."""
    model, data = rated(timestep, f'interval="0.01 {phase}" nsample="1"', f"interval=0.01,{phase}")
    with rs.attach(model) as sensors:
        count = casts(sensors, "ours")
        ours, theirs = [], []
        for _ in range(40):
            mujoco.mj_step(model, data)
            ours.append(data.sensor("ours").data[0])
            theirs.append(data.sensor("mujoco").data[0])
    ours, theirs = np.array(ours), np.array(theirs)
    np.testing.assert_allclose(ours, theirs, atol=1e-5)
    changed = np.count_nonzero(np.diff(theirs))
    assert 0 < changed < 15 and count[0] == changed + (ours[0] != 0)


def test_interval_from_the_sensors_own_attribute():
    """The user sensor's own interval (MjSpec; MJCF's <user> takes none) rates it as the text key does."""
    model, _ = rated(text="")
    spec = mujoco.MjSpec.from_string(RATED.format(timestep=0.003, attrs='interval="0.01 -0.004" nsample="1"', text=""))
    spec.sensor("ours").interval = [0.01, -0.004]
    model = spec.compile()
    assert model.sensor_interval[model.sensor("ours").id].tolist() == [0.01, -0.004]
    data = mujoco.MjData(model)
    data.qvel[0] = 2.0
    with rs.attach(model) as sensors:
        assert sensors.declarations["ours"].interval == (0.01, -0.004)
        for _ in range(20):
            mujoco.mj_step(model, data)
            assert data.sensor("ours").data[0] == pytest.approx(data.sensor("mujoco").data[0], abs=1e-5)
    spec.sensor("ours").interval = [0.01, 0]
    spec.text("raysensor:ours").data += " interval=0.02"
    with pytest.raises(ValueError, match="interval is given twice"):
        rs.attach(spec.compile())


def test_forward_and_inverse_do_not_recast_between_ticks():
    model, data = rated()
    with rs.attach(model) as sensors:
        count = casts(sensors, "ours")
        for _ in range(3):  # t = 0.009: the first tick (0.006) has been cast
            mujoco.mj_step(model, data)
        held, n = data.sensor("ours").data.copy(), count[0]
        assert n == 1
        data.qpos[0] += 0.5  # a new pose, not yet due
        for call in (mujoco.mj_forward, mujoco.mj_inverse, mujoco.mj_forward):
            call(model, data)
            assert count[0] == n and data.sensor("ours").data == held
            assert data.sensor("mujoco").data == pytest.approx(held, abs=1e-5)  # MuJoCo's own holds too
        mujoco.mj_resetData(model, data)  # time goes back: the first tick again
        for _ in range(3):
            mujoco.mj_step(model, data)
        assert count[0] == n + 1


def test_without_interval_every_call_casts():
    model, data = rated(attrs="", text="")
    with rs.attach(model) as sensors:
        count = casts(sensors, "ours")
        for _ in range(5):
            mujoco.mj_step(model, data)
        mujoco.mj_forward(model, data)
    assert count[0] == 6


@pytest.mark.parametrize("text", ["interval=0", "interval=0.01,0.002", "interval=0.01,-0.01", "interval=a"])
def test_bad_intervals_are_refused(text):
    model, _ = rated(attrs="", text=text)
    with pytest.raises(ValueError, match="interval"):
        rs.attach(model)


# ---- worlds=: cast only some worlds of a batch ----------------------------------------------------

def test_batch_calls_cast_only_the_worlds_asked_for():
    """An RL loop refreshes the environments that reset: each picked world reads what it reads in
    the whole batch, noise included."""
    model = demo_model()
    batch = [posed(model, model.qpos0 + 0.02 * k) for k in range(4)]
    noise = [rs.effects.RangeNoise(0.01)]
    cam = rs.DepthCamera(model, "depth", 32, 24, effects=noise)
    lidar = rs.Lidar(model, "lidar", rs.patterns.spinning(4, (-10, 10), 90), effects=noise)
    rf = rs.Rangefinders(model)
    for sensor, call, field in ((cam, cam.render, "depth"), (lidar, lidar.scan, "range"), (rf, rf, None)):
        whole = call(batch)
        sensor.frame = 0  # the same frame's draws
        part = call(batch, worlds=[3, 1])
        whole, part = (whole, part) if field is None else (getattr(whole, field), getattr(part, field))
        assert part.shape[0] == 2
        np.testing.assert_array_equal(part, whole[[3, 1]])
    with pytest.raises(ValueError, match="worlds must be indices in"):
        cam.render(batch, worlds=[4])
    with pytest.raises(TypeError, match="worlds must be a sequence of int"):
        lidar.scan(batch, worlds=[0.5])
    with pytest.raises(TypeError, match="worlds= picks worlds of a sequence"):
        lidar.scan(batch[0], worlds=[0])
