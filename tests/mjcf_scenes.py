"""The world, declarations and helpers that the tests of sensors declared in the model file share.

``no_callback_left`` is autouse in each test module that imports it."""

import mujoco
import numpy as np
import pytest

import raysensor as rs
from raysensor import effects as fx
from raysensor.mjcf.callback import HOOK

WORLD = """<mujoco><option timestep="0.01"/><worldbody>
  <geom name="floor" type="plane" size="0 0 1"/>
  <geom name="ball" type="sphere" size=".5" pos="2 0 .5"/>
  <geom name="crate" type="box" size=".3 .3 .3" pos="-1 1.5 .3" rgba=".2 .4 .9 1"/>
  <geom name="post" type="capsule" size=".1 .6" pos="0 -2 .6"/>
  <body name="base" pos="0 0 .2">
    <joint name="x" type="slide" axis="1 0 0"/><joint name="yaw" type="hinge" axis="0 0 1"/>
    <geom name="chassis" type="sphere" size=".15" mass="5"/>
    <site name="lidar" pos="0 0 .3"/>
    <camera name="head" pos=".1 0 .2" xyaxes="0 -1 0 0 0 1"/>
  </body>
  <body name="arm" pos="0 1 .5"><geom type="box" size=".05 .05 .2"/></body>
</worldbody>
<sensor>{sensors}</sensor>
<custom>{texts}</custom></mujoco>"""

# the issue's declaration, as written
ISSUE_SENSORS = """
  <user name="front_lidar" objtype="site" objname="lidar" needstage="pos" datatype="real"
        dim="5760" noise="0.01"/>
  <user name="head_depth" objtype="camera" objname="head" needstage="pos" datatype="real" dim="3072"/>"""
ISSUE_TEXTS = """
  <text name="raysensor:front_lidar"
        data="lidar pattern=spinning channels=16 vertical_fov=-15,15 horizontal_samples=360 dropout=0.02"/>
  <text name="raysensor:head_depth" data="depth width=64 height=48"/>"""


def world(sensors: str = ISSUE_SENSORS, texts: str = ISSUE_TEXTS) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(WORLD.format(sensors=sensors, texts=texts))


def user(name: str, dim: int, obj: str = 'objtype="site" objname="lidar"', extra: str = "") -> str:
    return f'<user name="{name}" {obj} needstage="pos" datatype="real" dim="{dim}" {extra}/>'


def text(name: str, data: str) -> str:
    return f'<text name="raysensor:{name}" data="{data}"/>'


@pytest.fixture(autouse=True)
def no_callback_left():
    """Every test leaves MuJoCo's sensor callback as it found it (none)."""
    assert mujoco.get_mjcb_sensor() is None
    yield
    attached = list(HOOK.attached.values())
    for handle in attached:
        handle.detach()
    leftover = mujoco.get_mjcb_sensor()
    mujoco.set_mjcb_sensor(None)
    assert not attached and leftover is None, "a test left sensors attached or a sensor callback set"


def moving(model: mujoco.MjModel) -> mujoco.MjData:
    data = mujoco.MjData(model)
    data.qvel[:2] = [0.8, 1.5]  # the base drives and turns: every step sees another scene
    return data


def by_hand(model, data, sensor, step, world=0):
    """The value a declared sensor of this configuration writes, from a Python sensor called by hand."""
    sensor.frame = step
    if isinstance(sensor, rs.Lidar):
        scan = sensor.scan(data, world=world)
        return np.where(scan.hit, scan.range, -1.0)
    frame = sensor.render(data, world=world)
    hit = frame.geomid >= 0 if frame.status is None else frame.status == fx.Status.HIT
    return np.where(hit, frame.depth, -1.0).ravel()


def issue_sensors_in_python(model):
    """The issue's two sensors built in Python: seeds are the sensors' ids (the text's default)."""
    lidar = rs.Lidar(model, "lidar", rs.patterns.spinning(16, (-15, 15), 360), seed=0,
                     effects=[fx.Dropout(0.02), fx.RangeNoise(s0=0.01)])
    depth = rs.DepthCamera(model, "head", 64, 48, seed=1)
    return lidar, depth


def posed(model):
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return data
