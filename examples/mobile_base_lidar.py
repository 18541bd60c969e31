"""A mobile base with a spinning lidar drives among spheres, steering away from the nearest obstacle.

Run: python examples/mobile_base_lidar.py
The base has planar joints (slide x, slide y, hinge yaw) driven by velocity actuators; every few
steps the lidar scans (one batched Warp cast) and a simple rule turns the base away from obstacles
ahead. The lidar excludes its own body (the default ``bodyexclude="auto"``).
"""

import mujoco
import numpy as np

import raysensor as rs

rng = np.random.default_rng(7)
obstacles = "".join(
    f'<geom name="obstacle{i}" type="sphere" size="{r:.2f}" pos="{x:.2f} {y:.2f} {r:.2f}" rgba=".8 .3 .2 1"/>'
    for i, (x, y, r) in enumerate(zip(rng.uniform(-6, 6, 25), rng.uniform(-6, 6, 25), rng.uniform(0.2, 0.6, 25)))
    if np.hypot(x, y) > 1.5)

XML = f"""<mujoco model="mobile base">
  <option timestep="0.01"/>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 1"/>
    <geom name="fence_n" type="plane" size="8 1 1" pos="0 8 1" euler="90 0 0"/>
    <geom name="fence_s" type="plane" size="8 1 1" pos="0 -8 1" euler="-90 0 0"/>
    {obstacles}
    <body name="base" pos="0 0 0.2">
      <joint name="x" type="slide" axis="1 0 0" damping="5"/>
      <joint name="y" type="slide" axis="0 1 0" damping="5"/>
      <joint name="yaw" type="hinge" axis="0 0 1" damping="2"/>
      <geom name="chassis" type="sphere" size="0.2" mass="5" contype="0" conaffinity="0"/>
      <site name="lidar" pos="0 0 0.3"/>
    </body>
  </worldbody>
  <actuator>
    <velocity name="vx" joint="x" kv="40"/>
    <velocity name="vy" joint="y" kv="40"/>
    <velocity name="wz" joint="yaw" kv="10"/>
  </actuator>
</mujoco>"""


def main(steps: int = 600, scan_every: int = 10) -> None:
    model = mujoco.MjModel.from_xml_string(XML)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    lidar = rs.Lidar(model, "lidar", rs.patterns.spinning(channels=8, vertical_fov=(-15, 5), horizontal_samples=720),
                     max_range=10.0)
    floor = model.geom("floor").id
    ahead = np.abs(lidar.pattern.azimuth) < 30  # rays within 30 degrees of straight ahead
    speed, turn = 1.0, 0.0
    for step in range(steps):
        if step % scan_every == 0:
            scan = lidar.scan(data)
            obstacle = scan.hit & (scan.geomid != floor)
            near = np.where(obstacle, scan.range, np.inf)
            k = int(np.argmin(near))
            if np.isfinite(near[k]):
                name = model.geom(scan.geomid[k]).name
                nearest = f"nearest {name} at {near[k]:.2f} m, azimuth {scan.azimuth[k]:+.0f} deg"
            else:
                nearest = "no obstacle within 10 m"
            # steer: slow down and turn away from the obstacle side when something is close ahead
            front = np.min(near[ahead])
            on_left = lidar.pattern.azimuth > 0
            left, right = np.min(near[ahead & on_left]), np.min(near[ahead & ~on_left])
            speed = float(np.clip((front - 0.6) / 2, 0.0, 1.0))
            turn = 0.0 if front > 2.0 else (-2.0 if left < right else 2.0)
            if step % (scan_every * 10) == 0:
                x, y = data.qpos[:2]
                print(f"t={data.time:4.1f}s base at ({x:+.2f}, {y:+.2f}): {int(scan.hit.sum())} returns, "
                      f"{int(obstacle.sum())} on obstacles; {nearest}")
        yaw = data.qpos[2]
        data.ctrl[:] = [speed * np.cos(yaw), speed * np.sin(yaw), turn]
        mujoco.mj_step(model, data)
    x, y, yaw = data.qpos
    print(f"drove {steps} steps; final position ({x:+.2f}, {y:+.2f}), yaw {np.degrees(yaw):+.0f} deg")


if __name__ == "__main__":
    main()
