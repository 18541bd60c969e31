"""A mobile base whose model file declares its lidar and depth camera; mj_step fills their sensordata.

Run: python examples/sensors_in_the_model.py [OUT_DIR]
The base has no site where a lidar would go: the lidar is mounted on the base's body with an offset
(pos= in its text). rs.attach(model) builds both sensors from the model file; from then on every
mj_step writes the lidar's ranges (16 rings x 720, -1 where nothing is hit, with the declared range
noise and dropout) and the camera's depth image (80 x 60, row-major) into data.sensordata, as for
MuJoCo's own sensors. At the end it writes the last scan as a range image and the last depth image as
a 16-bit PNG (millimetres) with a colour preview.
"""

import os
import sys

import mujoco
import numpy as np

import raysensor as rs

XML = """<mujoco model="mobile base with declared sensors">
  <option timestep="0.01"/>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 1"/>
    <geom name="wall" type="box" size="0.1 4 0.8" pos="4 0 0.8"/>
    <geom name="pillar" type="cylinder" size="0.3 1" pos="2 1.5 1"/>
    <geom name="ball" type="sphere" size="0.4" pos="1.5 -1.2 0.4"/>
    <geom name="crate" type="box" size="0.3 0.3 0.3" pos="-1.5 1 0.3" euler="0 0 30"/>
    <body name="base" pos="0 0 0.15">
      <joint name="x" type="slide" axis="1 0 0" damping="5"/>
      <joint name="y" type="slide" axis="0 1 0" damping="5"/>
      <joint name="yaw" type="hinge" axis="0 0 1" damping="2"/>
      <geom name="chassis" type="box" size="0.3 0.2 0.1" mass="10"/>
      <camera name="front" pos="0.3 0 0.15" xyaxes="0 -1 0 0 0 1" fovy="70"/>
    </body>
  </worldbody>
  <actuator>
    <velocity name="vx" joint="x" kv="40"/>
    <velocity name="vy" joint="y" kv="40"/>
    <velocity name="wz" joint="yaw" kv="10"/>
  </actuator>
  <sensor>
    <user name="lidar" objtype="body" objname="base" needstage="pos" datatype="real" dim="11520" noise="0.01"/>
    <user name="depth" objtype="camera" objname="front" needstage="pos" datatype="real" dim="4800"/>
  </sensor>
  <custom>
    <text name="raysensor:lidar" data="lidar pattern=vlp16 horizontal_samples=720 pos=0,0,0.25 dropout=0.01"/>
    <text name="raysensor:depth" data="depth width=80 height=60"/>
  </custom>
</mujoco>"""


def main(out: str = ".", steps: int = 300) -> None:
    model = mujoco.MjModel.from_xml_string(XML)
    data = mujoco.MjData(model)
    with rs.attach(model) as sensors:
        lidar = sensors["lidar"]
        print(f"declared: {', '.join(f'{n} ({type(s).__name__})' for n, s in sensors.items())}; "
              f"lidar {lidar.nray} rays on {lidar.mount!r}")
        for step in range(steps):
            yaw = data.qpos[2]
            data.ctrl[:] = [0.6 * np.cos(yaw), 0.6 * np.sin(yaw), 0.8]  # drive in a circle
            mujoco.mj_step(model, data)
            if step % 100 == 0:
                ranges = data.sensor("lidar").data
                depth = data.sensor("depth").data
                print(f"t={data.time:4.2f}s: lidar {np.mean(ranges > 0):.0%} returns, nearest "
                      f"{ranges[ranges > 0].min():.2f} m; depth camera nearest {depth[depth > 0].min():.2f} m")
        scan = data.sensor("lidar").data.reshape(16, 720)  # ring-major: a range image, ring 0 (lowest) first
        depth = data.sensor("depth").data.reshape(60, 80)
    os.makedirs(out, exist_ok=True)
    rs.io.save_depth_preview(os.path.join(out, "range_image.png"), scan[::-1])  # highest ring on top
    rs.io.save_depth_png(os.path.join(out, "depth.png"), np.where(depth > 0, depth, np.inf))
    rs.io.save_depth_preview(os.path.join(out, "depth_preview.png"), depth)
    print(f"stepped {steps} times to t={data.time:.2f}s; wrote range_image.png (16 x 720), depth.png (80 x 60, "
          f"16-bit mm) and depth_preview.png in {os.path.abspath(out)}")


if __name__ == "__main__":
    main(*sys.argv[1:2])
