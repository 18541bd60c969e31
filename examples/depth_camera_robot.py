"""A rover with a panning depth camera rolls toward a cluster of balls; depth is rendered every step.

Run: python examples/depth_camera_robot.py [OUT_DIR]
The rover slides forward under a velocity actuator while a position actuator pans its camera head
from side to side. Each simulation step renders a 160 x 120 depth image (one Warp cast for all
pixels); every 30 steps a line reports what the centre pixel sees and the nearest obstacle. With
OUT_DIR, the last frame is written there as a 16-bit PNG (millimetres) and a colour preview.
The camera sits inside the head sphere; it excludes its own body (the default
``bodyexclude="auto"``), so it sees out of the head rather than the head's inside.
"""

import os
import sys

import mujoco
import numpy as np

import raysensor as rs

XML = """<mujoco model="depth camera rover">
  <option timestep="0.01" integrator="implicitfast"/>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 1"/>
    <geom name="back wall" type="plane" size="3 1 1" pos="6 0 1" euler="0 -90 0"/>
    <geom name="red ball" type="sphere" size="0.5" pos="3.5 0.6 0.5" rgba=".9 .2 .2 1"/>
    <geom name="green ball" type="sphere" size="0.3" pos="2.5 -0.8 0.3" rgba=".2 .8 .2 1"/>
    <geom name="blue ball" type="sphere" size="0.2" pos="4.2 -0.2 0.2" rgba=".2 .3 .9 1"/>
    <body name="rover" pos="0 0 0.25">
      <joint name="drive" type="slide" axis="1 0 0" damping="10"/>
      <geom name="chassis" type="sphere" size="0.2" mass="5" contype="0" conaffinity="0"/>
      <body name="head" pos="0 0 0.4">
        <joint name="pan" type="hinge" axis="0 0 1"/>
        <geom name="head" type="sphere" size="0.12" mass="2" contype="0" conaffinity="0"/>
        <camera name="eye" pos="0.06 0 0" xyaxes="0 -1 0 0.3 0 1" fovy="60" resolution="160 120"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <velocity name="drive" joint="drive" kv="50"/>
    <position name="pan" joint="pan" kp="2" kv="0.3"/>
  </actuator>
</mujoco>"""


def main(steps: int = 300, report_every: int = 30, out: str | None = None) -> None:
    model = mujoco.MjModel.from_xml_string(XML)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    camera = rs.DepthCamera(model, "eye", max_range=10.0)  # 160 x 120 from the model
    floor = model.geom("floor").id
    for step in range(steps):
        data.ctrl[:] = [0.8, 0.6 * np.sin(2 * np.pi * data.time / 1.5)]  # forward at 0.8 m/s, pan +-34 deg
        mujoco.mj_step(model, data)
        frame = camera.render(data)  # mj_step leaves cam_xpos / cam_xmat current
        if step % report_every == 0 or step == steps - 1:
            centre = frame.geomid[camera.height // 2, camera.width // 2]
            seen = f"{model.geom(centre).name} at depth {frame.depth[camera.height // 2, camera.width // 2]:.2f} m" \
                if centre >= 0 else "nothing"
            obstacle = (frame.geomid >= 0) & (frame.geomid != floor)
            near = np.where(obstacle, frame.depth, np.inf)
            row, col = np.unravel_index(np.argmin(near), near.shape)
            nearest = f"nearest obstacle {model.geom(frame.geomid[row, col]).name} at depth {near[row, col]:.2f} m" \
                if np.isfinite(near[row, col]) else "no obstacle in view"
            print(f"t={data.time:4.2f}s rover x={data.qpos[0]:+.2f} pan={np.degrees(data.qpos[1]):+5.1f} deg: "
                  f"{np.mean(frame.geomid >= 0):.0%} of pixels hit; centre sees {seen}; {nearest}")
    if out:
        os.makedirs(out, exist_ok=True)
        rs.io.save_depth_png(os.path.join(out, "rover_depth.png"), frame.depth)
        rs.io.save_depth_preview(os.path.join(out, "rover_depth_preview.png"), frame.depth)
        print(f"wrote {out}/rover_depth.png and {out}/rover_depth_preview.png")


if __name__ == "__main__":
    main(out=sys.argv[1] if len(sys.argv) > 1 else None)
