"""A Livox Avia's rosette returns (three 0.1 s frames of its non-repetitive scan) drawn over MuJoCo's own
rendering of the demo scene, with the robot's depth-camera frustum: the picture in docs/sensors.md.

    MUJOCO_GL=egl python examples/livox_overlay.py [out.png]
"""

import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported: its Renderer offscreen, no display needed

import mujoco
import numpy as np

import raysensor as rs
from raysensor.bench.models import DEMO_XML
from raysensor.io import save_image
from raysensor.overlay import overlay

spec = mujoco.MjSpec.from_string(DEMO_XML)  # the demo scene and a camera that looks on from behind the robot
spec.worldbody.add_camera(name="view", pos=[-3.2, -3.0, 2.6], xyaxes=[0.68, -0.73, 0, 0.3, 0.28, 0.91], fovy=55)
model = spec.compile()
data = mujoco.MjData(model)
mujoco.mj_forward(model, data)

pitch = np.radians(15)  # the lidar on the robot, 0.3 m up, looking along +x and 15 degrees down
lidar = rs.Lidar(model, body="robot", pattern=rs.patterns.livox("avia"), pos=(0.1, 0, 0.3),
                 quat=(np.cos(pitch / 2), 0, np.sin(pitch / 2), 0))
points = np.concatenate([lidar.scan(data).points_world for _ in range(3)])  # each scan: the next frame
image = overlay(model, data, "view", points=points, frustum=rs.DepthCamera(model, "depth"), frustum_range=1.5)
out = sys.argv[1] if len(sys.argv) > 1 else "livox_overlay.png"
save_image(out, image)
print(f"{len(points)} rays, {np.isfinite(points[:, 0]).sum()} returns over 3 frames; wrote {out}")
