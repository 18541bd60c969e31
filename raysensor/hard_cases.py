"""Hard-case families: scenes and rays that stress the numerics of the cast, judged against float64
``mj_ray`` with the tolerance model (:mod:`raysensor.check`) by ``raysensor bench accuracy`` and
``tests/test_hard_cases.py``.

Each family is a function ``family(rng, n) -> Case`` building a model (MJCF strings; meshes from
numpy vertices) and about ``n`` rays ``pnt + x * vec`` in the world frame (lengths in metres);
its docstring says what it stresses. :func:`hard_cases` builds them all.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from .models import spheres_model

# ---------------------------------------------------------------- the case and shared helpers


@dataclass
class Case:
    """One hard-case family: a model posed by ``data`` and rays ``pnt + x * vec`` (world frame)."""

    name: str
    model: mujoco.MjModel
    data: mujoco.MjData
    pnt: np.ndarray  # (3,) or (N, 3)
    vec: np.ndarray  # (N, 3)


def _v(a) -> str:
    return " ".join(f"{x:.17g}" for x in np.ravel(a))


def _posed(worldbody: str) -> tuple[mujoco.MjModel, mujoco.MjData]:
    model = mujoco.MjModel.from_xml_string(f"<mujoco><worldbody>{worldbody}</worldbody></mujoco>")
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def _unit(a: np.ndarray) -> np.ndarray:
    return a / np.linalg.norm(a, axis=-1, keepdims=True)


def _sphere_dirs(rng: np.random.Generator, n: int) -> np.ndarray:
    return _unit(rng.normal(size=(n, 3)))


def _perp_basis(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    e1 = _unit(np.cross(axis, [0.3, -0.5, 0.8]))
    return e1, np.cross(_unit(axis), e1)


def impact_rays(o: np.ndarray, c: np.ndarray, h: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """Unit directions from ``o`` whose lines pass at distance ``h`` from ``c``, on the side ``phi``
    (angle around the axis o -> c); ``h`` must not exceed |c - o|."""
    axis = c - o
    e1, e2 = _perp_basis(axis)
    side = np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2
    sin_b = h / np.linalg.norm(axis)
    return np.sqrt(1 - sin_b**2)[:, None] * _unit(axis) + sin_b[:, None] * side


# ---------------------------------------------------------------- spheres and planes


def tiny_far_sphere(rng: np.random.Generator, n: int) -> Case:
    """A 1 cm sphere 1 km away, rays from the origin across its whole disc (and a little beyond)."""
    c, r = 1000 * _unit(np.array([1.0, 2.0, 2.0])), 0.01
    model, data = _posed(f'<geom type="sphere" size="{r}" pos="{_v(c)}"/>')
    h = r * 1.05 * np.sqrt(rng.uniform(0, 1, n))
    return Case("1 cm sphere 1 km away", model, data, np.zeros(3), impact_rays(np.zeros(3), c, h, rng.uniform(0, 7, n)))


def grazing_big_sphere(rng: np.random.Generator, n: int) -> Case:
    """A 1 km sphere 10 km away; rays whose impact parameter is within 1e-5 r of the radius."""
    c, r = 1e4 * _unit(np.array([2.0, -1.0, 2.0])), 1000.0
    model, data = _posed(f'<geom type="sphere" size="{r}" pos="{_v(c)}"/>')
    h = r * (1 + rng.uniform(-1e-5, 1e-5, n))
    return Case("1 km sphere 10 km away, grazing", model, data, np.zeros(3),
                impact_rays(np.zeros(3), c, h, rng.uniform(0, 7, n)))


TANGENT_CENTRE, TANGENT_HALF_WIDTH = np.array([0.3, -0.7, 1.1]), 1e-5


def tangent_sweep(rng: np.random.Generator, n: int, nsweep: int = 8) -> Case:
    """Parallel rays along +x past a unit sphere, ``nsweep`` sweeps (``n // nsweep`` rays each, ordered)
    of the impact parameter h from 1 - 1e-5 to 1 + 1e-5 in random directions around the axis."""
    model, data = _posed(f'<geom type="sphere" size="1" pos="{_v(TANGENT_CENTRE)}"/>')
    h = np.linspace(1 - TANGENT_HALF_WIDTH, 1 + TANGENT_HALF_WIDTH, n // nsweep)
    phi = rng.uniform(0, 2 * np.pi, nsweep)
    side = np.stack([np.zeros(nsweep), np.cos(phi), np.sin(phi)], -1)
    pnt = TANGENT_CENTRE + np.array([-5.0, 0, 0]) + side[:, None, :] * h[None, :, None]
    return Case("tangent sweep across a unit sphere", model, data, pnt.reshape(-1, 3),
                np.tile([1.0, 0, 0], (pnt.shape[0] * pnt.shape[1], 1)))


def surface_origins(rng: np.random.Generator, n: int) -> Case:
    """Origins at the centre, inside off-centre, within 1e-6 r of the surface and exactly on it (points
    representable in binary), for a 5 m and a 0.039 m sphere; random directions."""
    spheres = [(np.array([1.0, 2.0, 3.0]), 5.0), (np.array([-20.5, 0.25, 0.125]), 5 * 2.0**-7)]
    model, data = _posed("".join(f'<geom type="sphere" size="{r!r}" pos="{_v(c)}"/>' for c, r in spheres))
    exact = np.array([[3, 4, 0], [0, -3, 4], [-4, 0, -3], [5, 0, 0], [0, 0, -5], [0, 3, -4]])  # |.| = 5
    pnts = []
    for c, r in spheres:
        m = n // 8
        u = _sphere_dirs(rng, m)
        pnts += [np.tile(c, (m, 1)), c + u * (r * rng.uniform(0, 0.999, m))[:, None],
                 c + u * (r * (1 + rng.uniform(-1e-6, 1e-6, m)))[:, None], c + r / 5 * exact[rng.integers(0, 6, m)]]
    pnt = np.concatenate(pnts)
    return Case("origins at the centre, inside, near and on the surface", model, data, pnt,
                _sphere_dirs(rng, len(pnt)))


OFFSET = np.array([7e4, -7e4, 1e3])  # |OFFSET| ~ 1e5 m
LAYOUT = """<geom type="plane" size="0 0 1"/>
  <geom type="plane" size="3 1.5 1" pos="6 0 1.5" euler="0 -80 10"/>
  <geom type="sphere" size="0.5" pos="3 0.5 0.5"/><geom type="sphere" size="0.2" pos="2 -1 0.3"/>
  <geom type="sphere" size="1.2" pos="5 -3 1.5"/><geom type="sphere" size="0.05" pos="1.5 0.3 1.4"/>
  <geom type="sphere" size="0.3" pos="4 2 2.5"/>"""
SENSOR = np.array([0.0, 0.0, 1.5])  # in the layout's frame


def offset_model() -> tuple[mujoco.MjModel, mujoco.MjData]:
    """The layout (two planes, five spheres) on a mocap body: move it through ``data.mocap_pos``."""
    return _posed(f'<body name="layout" mocap="true">{LAYOUT}</body>')


def layout_rays(model: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator, n: int):
    """(pnt, vec): from the layout's sensor, half at random forward, half aimed near each sphere's
    silhouette (impact parameter 0 to 1.1 r, a fifth within 1e-6 r of it)."""
    o = data.xpos[model.body("layout").id] + SENSOR
    vec = _sphere_dirs(rng, n) * [1, 1, 0.5] + [1, 0, -0.2]
    spheres = np.flatnonzero(model.geom_type == mujoco.mjtGeom.mjGEOM_SPHERE)
    aim = rng.uniform(0, 1, n) < 0.5
    g = rng.choice(spheres, aim.sum())
    r = model.geom_size[g, 0]
    graze = rng.uniform(0, 1, len(g)) < 0.2
    h = r * np.where(graze, 1 + rng.uniform(-1e-6, 1e-6, len(g)), rng.uniform(0, 1.1, len(g)))
    c = data.geom_xpos[g]
    vec[aim] = [impact_rays(o, cg, hg[None], p[None])[0] for cg, hg, p in zip(c, h, rng.uniform(0, 7, len(g)))]
    return o, vec


def offset_scene(rng: np.random.Generator, n: int) -> Case:
    """Two planes and five spheres with their sensor, all 1e5 m from the world origin."""
    model, data = offset_model()
    data.mocap_pos[0] = OFFSET
    mujoco.mj_forward(model, data)
    return Case("scene and sensor 1e5 m from the origin", model, data, *layout_rays(model, data, rng, n))


def planet(rng: np.random.Generator, n: int) -> Case:
    """A planet-sized ground sphere (r = 6.4e6 m) seen from 1 cm above, at the pole and off-axis;
    elevations from straight down to 0.5 degrees up, most of them within a degree of the horizon."""
    r = 6.4e6
    c = np.array([0.0, 0.0, -r])
    model, data = _posed(f'<geom type="sphere" size="{r!r}" pos="{_v(c)}"/>')
    up = np.array([[0.0, 0, 1], _unit(np.array([1.0, 2.0, 3.0]))])[rng.integers(0, 2, n)]
    pnt = c + up * (r + 0.01)
    near_horizon = rng.uniform(0, 1, n) < 0.8
    el = np.where(near_horizon, -(10.0 ** rng.uniform(-7, np.log10(0.02), n)), rng.uniform(-np.pi / 2, 0.01, n))
    east = _unit(np.cross(up, [0.3, 0.1, 0.2]))
    north = np.cross(up, east)
    az = rng.uniform(0, 2 * np.pi, n)[:, None]
    horiz = np.cos(az) * east + np.sin(az) * north
    return Case("planet-sized ground sphere from 1 cm above", model, data, pnt,
                np.cos(el)[:, None] * horiz + np.sin(el)[:, None] * up)


def grazing_plane(rng: np.random.Generator, n: int, tilted: bool, offset: bool) -> Case:
    """Rays from 1 m above an infinite plane meeting it at angles from 1e-7 to 0.1 rad."""
    euler = "20 35 -10" if tilted else "0 0 0"
    p = OFFSET if offset else np.zeros(3)
    model, data = _posed(f'<geom type="plane" size="0 0 1" pos="{_v(p)}" euler="{euler}"/>')
    axes = data.geom_xmat[0].reshape(3, 3).T  # rows: local x, y, z
    angle = 10.0 ** rng.uniform(-7, -1, n)
    az = rng.uniform(0, 2 * np.pi, n)[:, None]
    along = np.cos(az) * axes[0] + np.sin(az) * axes[1]
    pnt = p + axes[2] + rng.uniform(-5, 5, (n, 1)) * axes[0] + rng.uniform(-5, 5, (n, 1)) * axes[1]
    vec = np.cos(angle)[:, None] * along - np.sin(angle)[:, None] * axes[2]
    what = ("tilted" if tilted else "axis-aligned") + (", 1e5 m off" if offset else "")
    return Case(f"grazing plane ({what})", model, data, pnt, vec)


def plane_edges(rng: np.random.Generator, n: int) -> Case:
    """A tilted finite plane (4 x 6 m): rays from above aimed just inside and outside its edges and
    corners (relative offsets 1e-7 to 1e-2 of the half size), and rays parallel to it from above,
    below and within it, next to an axis-aligned floor with exactly parallel rays."""
    model, data = _posed('<geom type="plane" size="2 3 1" pos="1 -2 3" euler="30 -20 45"/>'
                         '<geom type="plane" size="0 0 1" pos="0 0 -10"/>')
    axes = data.geom_xmat[0].reshape(3, 3).T
    p, half = data.geom_xpos[0], model.geom_size[0, :2]
    m = n // 2
    local = rng.uniform(-1, 1, (m, 2)) * half
    edge = rng.integers(0, 2, m)  # which local axis sits on an edge
    side = rng.choice([-1.0, 1.0], m)
    rel = rng.choice([-1.0, 1.0], m) * 10.0 ** rng.uniform(-7, -2, m)
    local[np.arange(m), edge] = side * half[edge] * (1 + rel)
    corner = rng.uniform(0, 1, m) < 0.2
    local[corner] = rng.choice([-1.0, 1.0], (corner.sum(), 2)) * half * (1 + rel[corner, None])
    target = p + local[:, :1] * axes[0] + local[:, 1:] * axes[1]
    src = target + axes[2] * rng.uniform(0.5, 5, (m, 1)) + _sphere_dirs(rng, m) * 0.4
    k = n - m
    az = rng.uniform(0, 2 * np.pi, k)[:, None]
    floor = rng.uniform(0, 1, k) < 0.5
    ax = np.where(floor[:, None, None], np.eye(3), axes[None])
    par = np.cos(az) * ax[:, 0] + np.sin(az) * ax[:, 1]
    height = rng.choice([-1.0, 0.0, 1.0], (k, 1)) * 10.0 ** rng.uniform(-6, 0, (k, 1))
    base = np.where(floor[:, None], [0, 0, -10.0], p) + rng.uniform(-3, 3, (k, 1)) * ax[:, 0] + height * ax[:, 2]
    return Case("finite plane edges and parallel rays", model, data, np.concatenate([src, base - 4 * par]),
                np.concatenate([target - src, par]))


def vec_lengths(rng: np.random.Generator, n: int) -> Case:
    """The typical scene's camera rays with |vec| from 1e-3 to 1e3."""
    from .bench import pixel_rays  # here, not at the top: bench imports this module

    model = spheres_model(30)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    pnt, vec = pixel_rays(model, data, "cam", 64, 48)
    pick = rng.integers(0, len(vec), n)
    return Case("vec lengths from 1e-3 to 1e3", model, data, pnt[pick], vec[pick] * 10.0 ** rng.uniform(-3, 3, (n, 1)))


COINCIDENT = 4  # geoms 0..COINCIDENT-1 are identical spheres: exact ties go to geom 0


def coincident_spheres(rng: np.random.Generator, n: int) -> Case:
    """Four identical spheres, then six whose centres differ from theirs by 1e-7 to 1e-12 along x, y
    and z (the even powers also 3e-8 to 3e-12 smaller, so inside them): geom 0 is nearest for rays
    that meet the cluster where the surface normal points to -x, -y and -z."""
    c, r = np.array([0.4, -0.3, 2.0]), 0.5
    geoms = [(c, r)] * COINCIDENT + [(c + np.eye(3)[(k - 7) // 2] * 10.0**-k, r * (1 - 3 * 10.0**-k * (k % 2 == 0)))
                                     for k in range(7, 13)]
    model, data = _posed("".join(f'<geom type="sphere" size="{rr!r}" pos="{_v(cc)}"/>' for cc, rr in geoms))
    pnt = c + _sphere_dirs(rng, n) * rng.uniform(1.2, 4, (n, 1))
    target = c + _sphere_dirs(rng, n) * r * rng.uniform(0, 1.05, (n, 1))
    return Case("coincident and nearly coincident spheres", model, data, pnt, target - pnt)


def hard_cases(n: int = 2000, seed: int = 0) -> list[Case]:
    """Every hard-case family, about ``n`` rays each."""
    rng = np.random.default_rng(seed)
    cases = [tiny_far_sphere(rng, n), grazing_big_sphere(rng, n), tangent_sweep(rng, n), surface_origins(rng, n),
             offset_scene(rng, n), planet(rng, n)]
    cases += [grazing_plane(rng, n // 2, tilted, offset) for tilted in (False, True) for offset in (False, True)]
    cases += [plane_edges(rng, n), vec_lengths(rng, n), coincident_spheres(rng, n)]
    return cases
