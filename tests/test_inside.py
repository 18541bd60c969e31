"""raysensor.inside.geoms_containing against mj_ray: for a convex solid, a point is inside exactly
when rays both ways along a line through it leave the solid (from outside at most one way meets it)."""

import mujoco
import numpy as np

from raysensor.inside import geoms_containing

XML = """<mujoco><asset><mesh name="m" vertex="0 0 0  1 0 0  0 2 0  0 0 3  1 2 3  1.2 1 0"/>
  <hfield name="h" nrow="3" ncol="4" size="1 1.5 0.5 0.1" elevation="0 0 0 0  0 1 .5 0  0 0 0 0"/></asset>
  <worldbody><body pos="0.1 0.2 0.3" euler="10 20 30">
    <geom type="sphere" size="0.7" pos="0.2 0 0"/>
    <geom type="capsule" size="0.3 0.6" pos="0 1 0" euler="40 0 10"/>
    <geom type="ellipsoid" size="0.3 0.6 0.9" pos="0 -1 0" euler="0 30 0"/>
    <geom type="cylinder" size="0.4 0.5" pos="1 0 1" euler="0 0 70"/>
    <geom type="box" size="0.3 0.5 0.2" pos="-1 0 0" euler="20 20 20"/>
    <geom type="mesh" mesh="m" pos="1 1 -1" euler="5 0 40"/>
    <geom type="plane" size="2 2 1" pos="0 0 -1"/>
  </body><geom name="terrain" type="hfield" hfield="h" pos="5 0 0"/></worldbody></mujoco>"""


def test_convex_geoms_agree_with_mj_ray():
    model = mujoco.MjModel.from_xml_string(XML)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    rng = np.random.default_rng(1)
    convex = np.flatnonzero(model.geom_type != mujoco.mjtGeom.mjGEOM_HFIELD)
    counts = np.zeros(model.ngeom, int)
    for _ in range(3000):
        g = int(rng.choice(convex))
        point = data.geom_xpos[g] + rng.uniform(-1, 1, 3) * model.geom_rbound[g].clip(max=2)
        inside = g in geoms_containing(model, data, point, [g])
        d = rng.normal(size=3)
        both = all(mujoco.mju_rayGeom(data.geom_xpos[g], data.geom_xmat[g], model.geom_size[g], point, s * d,
                                      int(model.geom_type[g]), np.zeros(3)) >= 0 for s in (1, -1)) \
            if model.geom_type[g] != mujoco.mjtGeom.mjGEOM_MESH else \
            all(mujoco.mj_rayMesh(model, data, g, point, s * d, np.zeros(3)) >= 0 for s in (1, -1))
        assert inside == both, (model.geom(g).type, point)
        counts[g] += inside
    assert counts[convex[:-1]].min() > 10  # every solid was found containing points
    assert counts[model.geom_type == mujoco.mjtGeom.mjGEOM_PLANE].sum() == 0  # a plane contains nothing


def test_height_field_below_its_surface():
    model = mujoco.MjModel.from_xml_string(XML)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    g = model.geom("terrain").id
    # the peak sample (row 1, column 1 of 3 x 4) is at x = -1 + 2/3, y = 0, height 0.5
    peak = np.array([5 - 1 / 3, 0, 0])
    assert g in geoms_containing(model, data, peak + [0, 0, 0.49])
    assert g not in geoms_containing(model, data, peak + [0, 0, 0.51])
    assert g in geoms_containing(model, data, [5.9, 1.4, -0.05])  # the base below a zero sample
    assert g not in geoms_containing(model, data, [5.9, 1.4, 0.02])  # above the cell's triangle (0.0167)
    assert g not in geoms_containing(model, data, [6.1, 0, -0.05])  # outside the footprint
