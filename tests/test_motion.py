"""Motion distortion: each ray cast at its own time in the sweep, checked against mj_ray posed then."""

import mujoco
import numpy as np
import pytest

import raysensor as rs
from raysensor.check import compare, mj_ray_reference
from raysensor.effects import MotionDistortion, RangeNoise

XML = """<mujoco><worldbody>
  <geom type="plane" size="0 0 1"/>
  <body name="target" mocap="true" pos="3 -2 1"><geom size="0.6"/></body>
  <body name="wall" mocap="true" pos="-4 0 1.5" euler="0 90 0"><geom type="plane" size="2 2 1"/></body>
  <body name="base" mocap="true" pos="0 0 1"><site name="lidar"/><geom size="0.1" rgba="1 1 1 1"/></body>
</worldbody></mujoco>"""


def states(rate):
    """The sweep's start and end: the target crosses the view, the wall turns, the lidar drives and turns."""
    model = mujoco.MjModel.from_xml_string(XML)
    start, end = mujoco.MjData(model), mujoco.MjData(model)
    mujoco.mj_forward(model, start)
    end.time = 1.0 / rate
    end.mocap_pos[:] = start.mocap_pos
    end.mocap_pos[0] = [3, 2, 1]
    end.mocap_pos[2] = [0.5, 0.2, 1]
    end.mocap_quat[1] = [np.cos(0.2), 0, np.sin(0.2), 0]
    end.mocap_quat[2] = [np.cos(0.15), 0, 0, np.sin(0.15)]
    mujoco.mj_forward(model, end)
    return model, start, end


def posed(model, start, end, t):
    """An MjData with every mocap body at fraction t of the way (positions linearly, slerp)."""
    d = mujoco.MjData(model)
    d.mocap_pos[:] = (1 - t) * start.mocap_pos + t * end.mocap_pos
    for b in range(model.nmocap):
        turn = np.zeros(3)
        mujoco.mju_subQuat(turn, end.mocap_quat[b], start.mocap_quat[b])
        d.mocap_quat[b] = start.mocap_quat[b]
        mujoco.mju_quatIntegrate(d.mocap_quat[b], turn, t)
    mujoco.mj_forward(model, d)
    return d


def test_lidar_sees_each_thing_where_it_was_at_each_rays_time():
    rate = 10.0
    model, start, end = states(rate)
    pattern = rs.patterns.spinning(channels=8, vertical_fov=(-20, 10), horizontal_samples=240)
    lidar = rs.Lidar(model, "lidar", pattern, effects=[MotionDistortion(rotation_rate=rate)])
    scan = lidar.scan(start, end=end)
    turned = np.mod(pattern.azimuth - pattern.azimuth[0], 360)
    np.testing.assert_allclose(scan.time, turned / 360 / rate)
    site = model.site("lidar").id
    body = model.body("base").id
    seen = set()
    for t in np.unique(scan.time):
        sel = scan.time == t
        d = posed(model, start, end, t * rate)
        o = d.site_xpos[site]
        vec = pattern.directions[sel] @ d.site_xmat[site].reshape(3, 3).T
        ref = mj_ray_reference(model, d, o, vec, bodyexclude=body)
        hits = rs.RayHits(scan._dist[sel], scan.geomid[sel], scan.normal[sel])
        result = compare(model, d, o, vec, hits, ref)
        assert result.ok, f"t={t}: {result.summary()}"
        np.testing.assert_allclose(scan.points_world[sel][ref.geomid >= 0], (o + ref.dist[:, None] * vec)[ref.geomid >= 0],
                                   atol=1e-4)
        seen.update(ref.geomid[ref.geomid >= 0].tolist())
    assert {1, 2} <= seen  # the moving target and the turning wall are in the scan
    # without the motion the target is elsewhere: the distortion is real
    still = rs.Lidar(model, "lidar", pattern).scan(start)
    assert np.mean(still.geomid != scan.geomid) > 0.01


def test_batch_and_effects_stay_reproducible():
    model, start, end = states(5.0)
    pattern = rs.patterns.spinning(channels=4, vertical_fov=(-10, 0), horizontal_samples=90)
    effects = [MotionDistortion(rotation_rate=5.0), RangeNoise(s0=0.01)]
    lidar = rs.Lidar(model, "lidar", pattern, effects=effects, seed=3)
    batch = lidar.scan([start, start], end=[end, end], world=[0, 1])
    lidar.frame = 0
    one = lidar.scan(start, end=end, world=1)
    np.testing.assert_array_equal(batch.range[1], one.range)
    np.testing.assert_array_equal(batch.time[0], one.time)
    assert not np.array_equal(batch.range[0], batch.range[1])  # different worlds draw differently


def test_bad_motion_input():
    model, start, end = states(10.0)
    pattern = rs.patterns.spinning(channels=2, vertical_fov=(-5, 5), horizontal_samples=36)
    with pytest.raises(ValueError, match="rotation_rate must be"):
        MotionDistortion(rotation_rate=0.0)
    with pytest.raises(ValueError, match="one of rotation_rate"):
        MotionDistortion(rotation_rate=1.0, readout_time=0.01)
    with pytest.raises(ValueError, match="readout_time must be"):
        MotionDistortion(readout_time=-1.0)
    with pytest.raises(ValueError, match="takes rotation_rate"):
        rs.Lidar(model, "lidar", pattern, effects=[MotionDistortion(readout_time=0.01)])
    with pytest.raises(ValueError, match="alignment='site'"):
        rs.Lidar(model, "lidar", pattern, alignment="yaw", effects=[MotionDistortion(rotation_rate=10.0)])
    lidar = rs.Lidar(model, "lidar", pattern, effects=[MotionDistortion(rotation_rate=10.0)])
    with pytest.raises(ValueError, match="end is required"):
        lidar.scan(start)
    with pytest.raises(ValueError, match="longer than"):
        rs.Lidar(model, "lidar", pattern, effects=[MotionDistortion(rotation_rate=1.0)]).scan(start, end=end)
    with pytest.raises(ValueError, match="must be positive"):
        lidar.scan(end, end=start)
    with pytest.raises(ValueError, match="one MjData per world"):
        lidar.scan([start, start], end=[end])
    with pytest.raises(ValueError, match="end is for a Lidar with MotionDistortion"):
        rs.Lidar(model, "lidar", pattern).scan(start, end=end)


CAMERA = XML.replace('<site name="lidar"/>', '<camera name="cam" xyaxes="0 -1 0 0.3 0 1" fovy="70"/>')


@pytest.mark.parametrize("supersample", [1, 2])
def test_rolling_shutter_reads_each_row_at_its_time(supersample):
    model = mujoco.MjModel.from_xml_string(CAMERA)
    _, start, end = states(10.0)
    start, end = (mujoco.MjData(model) for _ in range(2))
    mujoco.mj_forward(model, start)
    end.time = 0.05
    end.mocap_pos[:] = start.mocap_pos
    end.mocap_pos[0] = [3, 2, 1]
    end.mocap_quat[2] = [np.cos(0.2), 0, 0, np.sin(0.2)]
    mujoco.mj_forward(model, end)
    W, H = 24, 16
    cam = rs.DepthCamera(model, "cam", W, H, supersample=supersample,
                         effects=[MotionDistortion(readout_time=0.05)])
    frame = cam.render(start, end=end)
    np.testing.assert_allclose(frame.time, np.repeat(np.arange(H) / H * 0.05, W).reshape(H, W))
    cid, body = model.camera("cam").id, model.body("base").id
    still = rs.DepthCamera(model, "cam", W, H, supersample=supersample)
    for r in range(H):
        d = posed(model, start, end, r / H)
        ref = still.render(d)  # the same camera, everything posed at this row's time
        np.testing.assert_array_equal(frame.geomid[r], ref.geomid[r])
        np.testing.assert_allclose(frame.depth[r], ref.depth[r], rtol=1e-5)
        hit = ref.geomid[r] >= 0
        if supersample == 1:  # (supersampled pixels may pick another sub-ray at an equal depth)
            np.testing.assert_allclose(frame.points[r][hit], ref.points[r][hit], atol=1e-4)
        # the points are seen from the camera's pose at this row's time
        along = (frame.points[r][hit] - d.cam_xpos[cid]) @ -d.cam_xmat[cid].reshape(3, 3)[:, 2]
        np.testing.assert_allclose(along, frame.depth[r][hit], rtol=1e-4)
        if supersample == 1:  # and against mj_ray directly
            vec = cam.directions[r] @ d.cam_xmat[cid].reshape(3, 3).T
            mj = mj_ray_reference(model, d, d.cam_xpos[cid], vec, bodyexclude=body)
            assert compare(model, d, d.cam_xpos[cid], vec, rs.RayHits(frame.range[r], frame.geomid[r],
                                                                      frame.normal[r]), mj).ok
    assert np.mean(still.render(start).geomid != frame.geomid) > 0.01  # the shutter shows
    with pytest.raises(ValueError, match="takes readout_time"):
        rs.DepthCamera(model, "cam", W, H, effects=[MotionDistortion(rotation_rate=10.0)])
    with pytest.raises(ValueError, match="end is required"):
        cam.render(start)
