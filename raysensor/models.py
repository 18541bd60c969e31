"""Built-in scenes for the demo, the benchmarks and the examples."""

from __future__ import annotations

import mujoco
import numpy as np

DEMO_XML = """<mujoco model="raysensor demo">
  <visual><global offwidth="640" offheight="480"/></visual>
  <asset>
    <material name="grey" rgba=".6 .6 .6 1"/>
  </asset>
  <worldbody>
    <light pos="0 0 5"/>
    <geom name="floor" type="plane" size="0 0 1" material="grey"/>
    <geom name="wall" type="plane" size="4 1.5 1" pos="4 0 1.5" euler="0 -90 0" rgba=".8 .7 .5 1"/>
    <geom name="big" type="sphere" size="0.6" pos="2 0.3 0.6" rgba=".9 .2 .2 1"/>
    <geom name="small" type="sphere" size="0.15" pos="1 -0.6 0.15" rgba=".2 .8 .2 1"/>
    <body name="ball" pos="1.5 1.2 0.4"><freejoint/><geom name="ball" type="sphere" size="0.4" rgba=".2 .3 .9 1"/></body>
    <body name="robot" pos="-1 0 0.5">
      <joint name="slide" type="slide" axis="1 0 0"/>
      <geom name="chassis" type="sphere" size="0.2" rgba=".3 .3 .3 1"/>
      <camera name="depth" pos="0.25 0 0.3" xyaxes="0 -1 0 0.2 0 1" fovy="60" resolution="640 480"/>
      <site name="lidar" pos="0 0 0.3"/>
    </body>
  </worldbody>
</mujoco>"""


def demo_model() -> mujoco.MjModel:
    """A floor, a wall, three spheres and a robot body carrying a depth camera and a lidar site."""
    return mujoco.MjModel.from_xml_string(DEMO_XML)


def spheres_model(nsphere: int, seed: int = 0) -> mujoco.MjModel:
    """A floor plane plus ``nsphere`` random spheres in front of a camera at the origin (benchmarks)."""
    rng = np.random.default_rng(seed)
    pos = np.column_stack([rng.uniform(2, 12, nsphere), rng.uniform(-5, 5, nsphere), rng.uniform(0, 3, nsphere)])
    radius = rng.uniform(0.05, 0.5, nsphere)
    geoms = "".join(f'<geom type="sphere" size="{r:.4f}" pos="{p[0]:.4f} {p[1]:.4f} {p[2]:.4f}"/>'
                    for p, r in zip(pos, radius))
    xml = f"""<mujoco><worldbody><geom name="floor" type="plane" size="0 0 1"/>{geoms}
      <camera name="cam" pos="0 0 1.5" xyaxes="0 -1 0 0 0 1" fovy="60" resolution="640 480"/>
      <site name="lidar" pos="0 0 1.5"/></worldbody></mujoco>"""
    return mujoco.MjModel.from_xml_string(xml)
