"""Random MuJoCo scenes and rays that exercise every mj_ray rule (shared by the tests)."""

from __future__ import annotations

import mujoco
import numpy as np



def _vec(a) -> str:
    return " ".join(f"{x:.9g}" for x in a)


def random_scene(seed: int) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """Planes (finite, infinite, tilted), spheres on world, static, free, mocap and nested bodies,
    groups -1..7, alpha-0 geoms, materials (one invisible), coincident and overlapping spheres."""
    rng = np.random.default_rng(seed)

    def sphere(pos, extra=""):
        r = rng.choice([rng.uniform(0.05, 0.3), rng.uniform(0.3, 1.5)])
        group = int(rng.integers(-1, 8))
        look = rng.choice(["", "", "", ' rgba="1 0 0 0"', ' material="clear"', ' material="red"',
                           ' material="clear" rgba="1 1 1 1"', ' material="red" rgba="1 1 1 0"'])
        return f'<geom type="sphere" size="{r:.6g}" pos="{_vec(pos)}" group="{group}"{look}{extra}/>'

    world = []
    for _ in range(rng.integers(1, 4)):
        size = rng.choice(["0 0 1", f"{rng.uniform(0.5, 4):.4g} {rng.uniform(0.5, 4):.4g} 1",
                           f"0 {rng.uniform(1, 3):.4g} 1"])
        euler = rng.uniform(-40, 40, 3) if rng.random() < 0.6 else np.zeros(3)
        world.append(f'<geom type="plane" size="{size}" pos="{_vec(rng.uniform(-3, 3, 3) * [1, 1, 0.3])}" '
                     f'euler="{_vec(euler)}" group="{rng.integers(0, 7)}"/>')
    for _ in range(rng.integers(2, 6)):
        world.append(sphere(rng.uniform(-3, 3, 3)))
    if rng.random() < 0.5:  # a box
        world.append(f'<geom type="box" size=".2 .2 .2" pos="{_vec(rng.uniform(-3, 3, 3))}" group="6"/>')

    bodies = []
    for _ in range(rng.integers(2, 6)):
        kind = rng.choice(["free", "static", "mocap", "nested"])
        pos = rng.uniform(-3, 3, 3)
        inner = [sphere(rng.uniform(-0.5, 0.5, 3)) for _ in range(rng.integers(1, 4))]
        if rng.random() < 0.4:  # a coincident twin: ties go to the lower geom id
            inner.append(inner[0])
        euler = _vec(rng.uniform(-90, 90, 3))
        if kind == "free":
            bodies.append(f'<body pos="{_vec(pos)}" euler="{euler}"><freejoint/>{"".join(inner)}</body>')
        elif kind == "static":
            bodies.append(f'<body pos="{_vec(pos)}" euler="{euler}">{"".join(inner)}</body>')
        elif kind == "mocap":
            bodies.append(f'<body mocap="true" pos="{_vec(pos)}" euler="{euler}">{"".join(inner)}</body>')
        else:
            child = "".join(sphere(rng.uniform(-0.4, 0.4, 3)) for _ in range(2))
            bodies.append(f'<body pos="{_vec(pos)}" euler="{euler}"><joint type="hinge" axis="0 0 1"/>'
                          f'{"".join(inner)}<body pos="0.6 0 0"><joint type="ball"/>{child}'
                          f'<body pos="0 0.5 0">{sphere([0, 0, 0])}</body></body></body>')
    xml = f"""<mujoco><compiler boundmass="1e-3" boundinertia="1e-6"/>
      <asset><material name="clear" rgba="0 1 0 0"/><material name="red" rgba="1 0 0 1"/></asset>
      <worldbody>{"".join(world)}{"".join(bodies)}</worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    data.qpos[:] = rng.normal(size=model.nq) * 0.5
    if model.nmocap:
        data.mocap_pos[:] += rng.normal(size=(model.nmocap, 3)) * 0.3
    mujoco.mj_forward(model, data)
    return model, data


def random_rays(model: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator, n: int):
    """(pnt, vec, kind): a mix of rays (kind 0) aimed near spheres, (1) from inside spheres, (2) from
    their surfaces, (3) grazing their silhouettes to ~1e-6 r, (4) at random; |vec| from 1e-2 to 1e2."""
    spheres = np.flatnonzero(model.geom_type == mujoco.mjtGeom.mjGEOM_SPHERE)
    kinds = rng.integers(0, 5, n)
    pnt = rng.uniform(-5, 5, (n, 3))
    vec = rng.normal(size=(n, 3))
    g = rng.choice(spheres, n)
    c = data.geom_xpos[g]
    r = model.geom_size[g, 0]
    unit = rng.normal(size=(n, 3))
    unit /= np.linalg.norm(unit, axis=1, keepdims=True)
    inside = kinds == 1
    pnt[inside] = c[inside] + unit[inside] * (r[inside] * rng.uniform(0, 0.99, inside.sum()))[:, None]
    surface = kinds == 2
    pnt[surface] = c[surface] + unit[surface] * r[surface, None]
    aim = (kinds == 0) | (kinds == 3)  # toward a sphere; kind 3 grazes its silhouette
    to_c = c[aim] - pnt[aim]
    perp = np.cross(to_c, rng.normal(size=to_c.shape))
    perp /= np.linalg.norm(perp, axis=1, keepdims=True)
    offset = np.where(kinds[aim] == 3, r[aim] * (1 + rng.normal(size=aim.sum()) * 1e-6),
                      r[aim] * rng.uniform(0, 1.2, aim.sum()))
    vec[aim] = to_c + perp * offset[:, None]
    vec *= 10.0 ** rng.uniform(-2, 2, (n, 1))
    return pnt, vec, kinds
