"""A depth camera on a body or site with intrinsics of its own, for models that ship no camera (issue 17)."""

import mujoco
import numpy as np
import pytest

import raysensor as rs

ROBOT = """<mujoco><worldbody><geom type="plane" size="0 0 1"/>
  <geom type="box" size="0.5 0.5 0.5" pos="3 0.5 0.5"/><geom type="sphere" size="0.4" pos="2.5 -1 0.6"/>
  <body name="torso_link" pos="0 0 1" euler="0 0 10"><freejoint/><geom type="capsule" size="0.1 0.3"/>
    <site name="chest" pos="0.1 0 0.2" euler="0 -10 0"/>{camera}</body></worldbody></mujoco>"""
POS, QUAT = (0.15, 0.0, 0.25), (0.5, 0.5, -0.5, -0.5)  # looking forward (+x), up +z


def posed(xml):
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


@pytest.mark.parametrize("lens, attrs", [
    (dict(fovy=60.0), 'fovy="60"'),
    (dict(), ''),  # MuJoCo's default fovy, 45 degrees
    (dict(sensorsize=(0.008, 0.006), focal=(0.005, 0.006), principal=(0.0004, -0.0003)),
     'sensorsize="0.008 0.006" focal="0.005 0.006" principal="0.0004 -0.0003"'),
])
def test_body_camera_renders_as_the_model_camera_it_stands_for(lens, attrs):
    """Before: "the model has no cameras" (the intrinsics came from a model camera)."""
    model, data = posed(ROBOT.format(camera=""))
    cam = rs.DepthCamera(model, body="torso_link", pos=POS, quat=QUAT, width=48, height=36, **lens)
    quat = " ".join(map(str, QUAT))
    ref_model, ref_data = posed(ROBOT.format(
        camera=f'<camera name="c" pos="{" ".join(map(str, POS))}" quat="{quat}" {attrs} resolution="48 36"/>'))
    ref = rs.DepthCamera(ref_model, "c")
    assert cam.intrinsics == pytest.approx(ref.intrinsics, rel=1e-6)  # MuJoCo keeps sensorsize in float32 and (cam.width, cam.height) == (48, 36)
    frame, expected = cam.render(data), ref.render(ref_data)
    assert np.mean(frame.geomid == expected.geomid) > 0.995
    same = (frame.geomid == expected.geomid) & (frame.geomid >= 0)
    np.testing.assert_allclose(frame.depth[same], expected.depth[same], rtol=1e-5, atol=1e-6)
    assert cam.camid is None and cam.name == "torso_link"


def test_site_camera_and_default_size():
    model, data = posed(ROBOT.format(camera=""))
    cam = rs.DepthCamera(model, site="chest", quat=QUAT)
    assert (cam.width, cam.height) == (320, 240)
    assert np.isfinite(cam.render(data).depth).mean() > 0.5


@pytest.mark.parametrize("kw, error, words", [
    (dict(), ValueError, "needs a model camera, or body= or site="),
    (dict(body="torso_link", site="chest"), ValueError, "not both"),
    (dict(body="torso_link", fovy=0), ValueError, "fovy must be in"),
    (dict(body="torso_link", fovy="wide"), TypeError, "fovy"),
    (dict(body="torso_link", sensorsize=(0.01, 0.01)), ValueError, "needs focal"),
    (dict(body="torso_link", focal=(0.01, 0.01)), ValueError, "need sensorsize"),
    (dict(body="torso_link", sensorsize=(0.01, -1), focal=(1, 1)), ValueError, "positive"),
    (dict(body="torso_link", fovy=50, sensorsize=(0.01, 0.01), focal=(1, 1)), ValueError, "not both"),
    (dict(body="nobody"), ValueError, "body 'nobody'"),
])
def test_bad_mounts_are_refused(kw, error, words):
    model, _ = posed(ROBOT.format(camera=""))
    with pytest.raises(error, match=words):
        rs.DepthCamera(model, **kw)


def test_a_model_camera_keeps_its_intrinsics():
    model, _ = posed(ROBOT.format(camera='<camera name="c"/>'))
    with pytest.raises(ValueError, match="fovy: a model camera has its own intrinsics"):
        rs.DepthCamera(model, "c", fovy=60)
