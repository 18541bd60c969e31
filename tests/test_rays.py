"""Ray generation: divergence cones, and a camera's pixel rays in the world frame as the camera casts them."""

import mujoco
import numpy as np
import pytest

import raysensor as rs
from raysensor import effects as fx
from raysensor.bench.models import demo_model
from raysensor.sensors.rays import cone_rays, world_pixel_rays


@pytest.mark.parametrize("rings", [0, 1, 2])
def test_cone_rays_layout(rings):
    div = fx.BeamDivergence(0.01, rings)
    beams = np.array([[1.0, 0, 0], [0, 0, -1.0], [0.6, 0.8, 0]])
    sub = cone_rays(beams, div).reshape(3, -1, 3)
    assert sub.shape[1] == div.subrays == [1, 7, 19][rings]
    np.testing.assert_allclose(np.linalg.norm(sub, axis=-1), 1, rtol=1e-12)
    angle = np.arccos(np.clip(np.einsum("bsj,bj->bs", sub, beams), -1, 1))
    expect = np.concatenate([[0.0], *(np.full(6 * k, k / rings * 0.01) for k in range(1, rings + 1))])
    np.testing.assert_allclose(angle, np.broadcast_to(expect, angle.shape), atol=1e-7)


def test_world_pixel_rays_are_the_cameras():
    model = demo_model()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    cam = rs.DepthCamera(model, "depth", 16, 12)
    pnt, vec = world_pixel_rays(model, data, "depth", 16, 12)
    rot = data.cam_xmat[cam.camid].reshape(3, 3)
    np.testing.assert_array_equal(pnt, np.broadcast_to(data.cam_xpos[cam.camid], (16 * 12, 3)))
    np.testing.assert_array_equal(vec, cam.directions.reshape(-1, 3) @ rot.T)
