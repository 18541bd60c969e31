"""A depth image of a dm_control-style model, cross-checked against mj_ray.

Run: python examples/dm_control_style_depth.py [OUT_DIR]   (default OUT_DIR: ./raysensor-demo)
The model below is written in the dm_control suite's style (a cheetah-like planar runner): a floor
plane, capsule limbs under hinge joints on a body that slides and pitches in the x-z plane, visual
geoms in group 0 and collision-only copies of the feet in group 3, and tracking cameras that are
children of the torso with ``mode="trackcom"`` and no declared resolution. It runs a few hundred
steps with a gait-like control, renders the side camera's depth image with ``rs.DepthCamera``
(320 x 240, mujoco.Renderer's default for such cameras; groups 0-2, what the renderer draws), writes
it (out to 20 m) as a 16-bit PNG (millimetres) and a colour preview, and judges a sample of its pixels against
MuJoCo's ``mj_ray`` with raysensor's tolerance model. Exit status 1 if any pixel disagrees.
"""

import os
import sys

import mujoco
import numpy as np

import raysensor as rs
from raysensor.check import compare, mj_ray_reference

XML = """<mujoco model="runner">
  <compiler angle="radian"/>
  <option timestep="0.01"/>
  <default>
    <default class="runner">
      <joint limited="true" damping="0.05" armature="0.1" stiffness="4" type="hinge" axis="0 1 0"/>
      <geom type="capsule" contype="1" conaffinity="1" condim="3" friction=".4 .1 .1" rgba=".7 .45 .3 1"/>
      <motor ctrllimited="true" ctrlrange="-1 1"/>
    </default>
    <default class="collision">
      <geom group="3" rgba=".4 .8 .4 .5"/>
    </default>
  </default>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1=".1 .2 .3" rgb2=".2 .3 .4" width="300" height="300"/>
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true" reflectance=".2"/>
  </asset>
  <worldbody>
    <light name="light" pos="0 0 5" dir="0 0 -1"/>
    <geom name="ground" type="plane" size="0 0 .05" material="grid"/>
    <geom name="hurdle" type="box" size=".05 1 .15" pos="2.5 0 .15" rgba=".6 .6 .6 1"/>
    <geom name="rock" type="box" size=".2 .25 .1" pos="-1.5 .6 .1" euler="0 0 .4" rgba=".5 .5 .5 1"/>
    <body name="torso" pos="0 0 .7" childclass="runner">
      <camera name="side" pos="0 -3 0" quat="0.707 0.707 0 0" mode="trackcom"/>
      <camera name="back" pos="-2.5 0 .6" xyaxes="0 -1 0 .25 0 1" mode="trackcom"/>
      <joint name="rootx" type="slide" axis="1 0 0" limited="false" damping="0" armature="0" stiffness="0"/>
      <joint name="rootz" type="slide" axis="0 0 1" limited="false" damping="0" armature="0" stiffness="0"/>
      <joint name="rooty" type="hinge" limited="false" damping="0" armature="0" stiffness="0"/>
      <geom name="torso" fromto="-.5 0 0 .5 0 0" size=".046"/>
      <geom name="head" pos=".6 0 .1" axisangle="0 1 0 .87" size=".046 .15"/>
      <body name="bthigh" pos="-.5 0 0">
        <joint name="bthigh" range="-.52 1.05"/>
        <geom name="bthigh" pos=".1 0 -.13" axisangle="0 1 0 -3.8" size=".046 .145"/>
        <body name="bshin" pos=".16 0 -.25">
          <joint name="bshin" range="-.785 .785"/>
          <geom name="bshin" pos="-.14 0 -.07" axisangle="0 1 0 -2.03" size=".046 .15"/>
          <body name="bfoot" pos="-.28 0 -.14">
            <joint name="bfoot" range="-.4 .785"/>
            <geom name="bfoot" pos=".03 0 -.097" axisangle="0 1 0 -.27" size=".046 .094"/>
            <geom name="bfoot_collision" class="collision" pos=".03 0 -.097" axisangle="0 1 0 -.27" size=".05 .094"/>
          </body>
        </body>
      </body>
      <body name="fthigh" pos=".5 0 0">
        <joint name="fthigh" range="-1 .7"/>
        <geom name="fthigh" pos="-.07 0 -.12" axisangle="0 1 0 .52" size=".046 .133"/>
        <body name="fshin" pos="-.14 0 -.24">
          <joint name="fshin" range="-1.2 .87"/>
          <geom name="fshin" pos=".065 0 -.09" axisangle="0 1 0 -.6" size=".046 .106"/>
          <body name="ffoot" pos=".13 0 -.18">
            <joint name="ffoot" range="-.5 .5"/>
            <geom name="ffoot" pos=".045 0 -.07" axisangle="0 1 0 -.6" size=".046 .07"/>
            <geom name="ffoot_collision" class="collision" pos=".045 0 -.07" axisangle="0 1 0 -.6" size=".05 .07"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="bthigh" joint="bthigh" gear="120" class="runner"/>
    <motor name="bshin" joint="bshin" gear="90" class="runner"/>
    <motor name="bfoot" joint="bfoot" gear="60" class="runner"/>
    <motor name="fthigh" joint="fthigh" gear="120" class="runner"/>
    <motor name="fshin" joint="fshin" gear="60" class="runner"/>
    <motor name="ffoot" joint="ffoot" gear="30" class="runner"/>
  </actuator>
</mujoco>"""

RENDERED_GROUPS = (1, 1, 1, 0, 0, 0)  # what mujoco.Renderer draws by default: groups 0-2


def main(out: str = "raysensor-demo", steps: int = 200, sample: int = 3000) -> int:
    model = mujoco.MjModel.from_xml_string(XML)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    for _ in range(steps):  # a gait-like drive: the legs swing in antiphase (control in [-1, 1])
        phase = 2 * np.pi * 2.0 * data.time
        data.ctrl[:] = 0.8 * np.sin(phase + np.array([0, 0.5, 1.0, np.pi, np.pi + 0.5, np.pi + 1.0]))
        mujoco.mj_step(model, data)
    mujoco.mj_forward(model, data)  # cameras, geoms and sites at the final state

    camera = rs.DepthCamera(model, "side", geomgroup=RENDERED_GROUPS)  # 320 x 240: no resolution declared
    frame = camera.render(data)
    body = np.isin(frame.geomid, [g for g in range(model.ngeom) if model.geom_bodyid[g] != 0])
    print(f"runner at x = {data.qpos[0]:+.2f} m after {steps} steps; camera 'side' (trackcom) "
          f"{camera.width} x {camera.height}: {np.isfinite(frame.depth).mean():.1%} of pixels hit, "
          f"{body.mean():.1%} on the runner's body, depth {np.nanmin(frame.depth):.2f} to "
          f"{np.nanmax(np.where(np.isfinite(frame.depth), frame.depth, np.nan)):.2f} m")

    os.makedirs(out, exist_ok=True)
    png, preview = os.path.join(out, "runner_depth.png"), os.path.join(out, "runner_depth_preview.png")
    near = np.where(frame.depth <= 20.0, frame.depth, np.inf)  # the floor out to the horizon: kept to 20 m
    rs.io.save_depth_png(png, near)  # 16-bit millimetres, 0 where nothing is hit (or beyond 20 m)
    rs.io.save_depth_preview(preview, near)
    print(f"wrote {png} and {preview}")

    # cross-check: a random sample of pixels, plus every pixel on the body, against float64 mj_ray
    rng = np.random.default_rng(0)
    pixels = np.union1d(rng.choice(frame.depth.size, min(sample, frame.depth.size), replace=False),
                        np.flatnonzero(body)[::4])
    rot = data.cam_xmat[camera.camid].reshape(3, 3)
    pnt = data.cam_xpos[camera.camid]
    vec = camera.directions.reshape(-1, 3)[pixels] @ rot.T  # camera frame -> world frame
    geomid = frame.geomid.ravel()[pixels]
    hits = rs.RayHits(np.where(geomid >= 0, frame.range.ravel()[pixels], -1), geomid,
                      frame.normal.reshape(-1, 3)[pixels])
    reference = mj_ray_reference(model, data, pnt, vec, geomgroup=RENDERED_GROUPS,
                                 geomexclude=camera.excluded_geoms(data))
    result = compare(model, data, pnt, vec, hits, reference)
    print(f"{len(pixels)} pixels against mj_ray: {result.summary()}")
    print("OK: the depth image agrees with mj_ray within rounding" if result.ok else "FAILED: disagreements")
    return 0 if result.ok else 1


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:2]))
