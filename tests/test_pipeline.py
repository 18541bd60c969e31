"""The sensors' one pipeline: a call's worlds and their keys; rays turned into the world frame."""

import mujoco
import numpy as np
import pytest

from raysensor.bench.models import demo_model
from raysensor.sensors.pipeline import Rays, batch


def test_batch_of_a_call():
    model = demo_model()
    datas = [mujoco.MjData(model) for _ in range(3)]
    worlds, end, keys, batched = batch(datas[0], None, None)
    assert worlds == [datas[0]] and end is None and keys.tolist() == [0] and not batched
    worlds, end, keys, batched = batch(datas, None, [2, 0], end=datas[::-1])
    assert worlds == [datas[2], datas[0]] and end == [datas[0], datas[2]] and batched
    np.testing.assert_array_equal(keys, [2, 0])  # a picked world draws as in the whole batch
    assert batch(datas, [5, 6, 7], None)[2].tolist() == [5, 6, 7]
    with pytest.raises(TypeError, match="sequence of them"):
        batch(iter(datas), None, None)


def test_rays_in_the_world_frame():
    origins, directions = np.array([[0.0, 0, 0], [1, 0, 0]]), np.array([[0.0, 0, 1], [0, 1, 0]])
    rays = Rays(origins, directions, "float32")
    assert len(rays) == 2 and not rays.shared_origin and rays.directions.dtype == np.float32
    turn = np.array([[[0.0, -1, 0], [1, 0, 0], [0, 0, 1]]])  # 90 degrees about z
    pnt, vec = rays.world(np.array([[0.0, 0, 2]]), turn)
    np.testing.assert_allclose(pnt, [[[0, 0, 2], [0, 1, 2]]])
    np.testing.assert_allclose(vec, [[[0, 0, 1], [-1, 0, 0]]])
