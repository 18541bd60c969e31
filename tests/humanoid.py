"""A dm_control-humanoid-like model of spheres and planes (no downloads): a torso with a trackcom
camera 2 m away, limbs of sphere chains on hinged bodies, sites at turned frames."""

import mujoco


def limb(name: str, pos: str, axis: str, euler: str, n: int = 3) -> str:
    beads = "".join(f'<geom type="sphere" size="0.05" pos="0 0 {-0.1 * k:.2f}"/>' for k in range(n))
    return (f'<body name="{name}" pos="{pos}" euler="{euler}"><joint name="{name}" type="hinge" axis="{axis}"/>'
            f'{beads}<site name="{name}_site" pos="0 0.03 -0.1" euler="13 -27 41"/></body>')


HUMANOID_XML = f"""<mujoco model="humanoid-like">
  <visual><global offwidth="320" offheight="240"/></visual>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 1" rgba=".5 .5 .5 1"/>
    <light pos="0 0 4"/>
    <body name="torso" pos="0 0 1.3">
      <freejoint/>
      <camera name="back" mode="trackcom" pos="-2 0 0.4" xyaxes="0 -1 0 0.2 0 1"/>
      <camera name="side" mode="trackcom" pos="0 -2 0.6" xyaxes="1 0 0 0 0.3 1"/>
      <geom name="torso" type="sphere" size="0.11" rgba=".8 .6 .4 1"/>
      <geom name="upper_waist" type="sphere" size="0.07" pos="0 0 -0.12"/>
      <site name="torso_site" pos="0.05 0 0.05" euler="7 11 -23"/>
      <body name="head" pos="0 0 0.19"><geom name="head" type="sphere" size="0.09"/>
        <camera name="egocentric" pos="0.02 0 0.02" xyaxes="0 -1 0 0.1 0 1"/>
        <site name="head_site" pos="0.09 0 0" euler="0 80 5"/></body>
      {limb("right_upper_arm", "0 -0.17 0.06", "1 0 0", "0 30 -20")}
      {limb("left_upper_arm", "0 0.17 0.06", "1 0 0", "0 -30 20")}
      <body name="pelvis" pos="0 0 -0.3"><joint name="abdomen" type="hinge" axis="0 1 0"/>
        <geom name="butt" type="sphere" size="0.09"/>
        {limb("right_thigh", "0 -0.1 -0.04", "0 1 0", "5 0 0", 5)}
        {limb("left_thigh", "0 0.1 -0.04", "0 1 0", "-5 0 0", 5)}
      </body>
    </body>
  </worldbody>
</mujoco>"""


def humanoid_model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(HUMANOID_XML)
