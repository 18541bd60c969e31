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
from raysensor.models import demo_model, spheres_model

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
