"""Hard-case families: scenes and rays that stress the numerics of the cast, judged against float64
``mj_ray`` with the tolerance model (:mod:`raysensor.check`) by ``raysensor bench accuracy`` and
``tests/bench/test_hard_cases.py``.

Each family is a function ``family(rng, n) -> Case`` building a model (MJCF strings; meshes from
numpy vertices) and about ``n`` rays ``pnt + x * vec`` in the world frame (lengths in metres);
its docstring says what it stresses. :func:`hard_cases` builds them all.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from ..sensors.rays import world_pixel_rays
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
    model = spheres_model(30)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    pnt, vec = world_pixel_rays(model, data, "cam", 64, 48)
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


# ---------------------------------------------------------------- the other geom types


def _frame(data: mujoco.MjData, g: int) -> tuple[np.ndarray, np.ndarray]:
    """(position (3,), rotation (3, 3)) of geom ``g``: world = position + rotation @ local."""
    return data.geom_xpos[g].copy(), data.geom_xmat[g].reshape(3, 3).copy()


def _world(data: mujoco.MjData, g: int, local: np.ndarray) -> np.ndarray:
    """Points ``local`` (..., 3) in geom ``g``'s frame moved into the world frame (float64)."""
    pos, rot = _frame(data, g)
    return pos + np.asarray(local) @ rot.T


def _around(rng: np.random.Generator, c: np.ndarray, n: int, lo: float, hi: float) -> np.ndarray:
    """``n`` points at distances ``lo`` to ``hi`` from ``c`` in random directions."""
    return c + _sphere_dirs(rng, n) * rng.uniform(lo, hi, (n, 1))


def _signed_tiny(rng: np.random.Generator, n: int, lo: float = -7, hi: float = -2) -> np.ndarray:
    """``n`` relative offsets of random sign and magnitude 10**lo to 10**hi (log-uniform)."""
    return rng.choice([-1.0, 1.0], n) * 10.0 ** rng.uniform(lo, hi, n)


def _mesh_vertices(model: mujoco.MjModel, g: int) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (V, 3) float64 in geom ``g``'s frame, as MuJoCo stores them (recentred, float32),
    faces (F, 3)) of mesh geom ``g``."""
    m = model.geom_dataid[g]
    v0, f0 = model.mesh_vertadr[m], model.mesh_faceadr[m]
    vert = model.mesh_vert[v0:v0 + model.mesh_vertnum[m]].astype(np.float64)
    return vert, model.mesh_face[f0:f0 + model.mesh_facenum[m]].astype(np.int64)


def _mesh_edges(faces: np.ndarray) -> np.ndarray:
    """The distinct edges (E, 2) of a triangle list, as vertex index pairs."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    return np.unique(np.sort(e, axis=1), axis=0)


CAPSULE_RADIUS, CAPSULE_HALF = 1e-3, 10.0


def thin_far_capsule(rng: np.random.Generator, n: int) -> Case:
    """A capsule of radius 1 mm and half-length 10 m, 200 m from the sensor at the origin, its axis
    across the view: rays across its 2 mm width, grazing its silhouette (impact parameter within
    10% of the radius) and aimed at the rims of its two hemispherical caps. Stresses the side's
    quadratic for a long thin shape (float32's ulp at 200 m is 1.5% of the radius) and the seam
    between side and caps."""
    c = 200 * _unit(np.array([1.0, -2.0, 0.5]))
    axis = _unit(_unit(np.cross(c, [0.2, 0.3, 1.0])) + 0.2 * _unit(c))
    r, half = CAPSULE_RADIUS, CAPSULE_HALF
    model, data = _posed(f'<geom type="capsule" size="{r!r} {half!r}" pos="{_v(c)}" zaxis="{_v(axis)}"/>')
    o = np.zeros(3)
    m = int(0.7 * n)
    s = rng.uniform(-half, half, m)  # along the axis
    p = c + s[:, None] * axis
    across = _unit(np.cross(axis, p - o))  # perpendicular to the axis and to the line of sight
    graze = rng.uniform(0, 1, m) < 0.6
    h = np.where(graze, rng.choice([-1.0, 1.0], m) * r * (1 + rng.uniform(-0.1, 0.1, m)), rng.uniform(-1.2, 1.2, m) * r)
    side = p + h[:, None] * across
    k = n - m
    end = c + rng.choice([-1.0, 1.0], (k, 1)) * half * axis
    w = _unit(end - o)
    e1 = _unit(np.cross(axis, w))
    e2 = np.cross(w, e1)
    psi = rng.uniform(0, 2 * np.pi, (k, 1))
    rim = end + r * (1 + rng.uniform(-0.1, 0.1, (k, 1))) * (np.cos(psi) * e1 + np.sin(psi) * e2)
    return Case("1 mm x 20 m capsule 200 m away, grazing", model, data, o, np.concatenate([side, rim]) - o)


def flat_ellipsoid(rng: np.random.Generator, n: int) -> Case:
    """A very flat ellipsoid (semi-axes 1, 1, 1e-3 m, tilted) seen edge-on from 6 m in its plane (across
    its 2 mm thickness, exactly in its plane, grazing its flat faces' silhouette and the rim's tips)
    and face-on from 6 m along its normal (across the disc and within 1e-7 to 1e-3 of the rim).
    Stresses the per-axis scaling to the unit sphere: the rim's radius of curvature is 1e-6 m."""
    c, size = np.array([3.0, -2.0, 1.5]), np.array([1.0, 1.0, 1e-3])
    model, data = _posed(f'<geom type="ellipsoid" size="{_v(size)}" pos="{_v(c)}" euler="20 -35 50"/>')
    m = n // 2
    theta = 0.7
    view, perp = np.array([np.cos(theta), np.sin(theta), 0.0]), np.array([-np.sin(theta), np.cos(theta), 0.0])
    s = rng.uniform(-1.05, 1.05, m)
    tip = rng.uniform(0, 1, m) < 0.2
    s[tip] = rng.choice([-1.0, 1.0], tip.sum()) * (1 + _signed_tiny(rng, tip.sum(), -7, -3))
    kind = rng.uniform(0, 1, m)
    k = np.where(kind < 0.25, 0.0, np.where(kind < 0.75, rng.uniform(-1.2, 1.2, m),
                                             rng.choice([-1.0, 1.0], m) * (1 + rng.uniform(-0.05, 0.05, m))))
    z = size[2] * np.sqrt(np.maximum(1 - s * s, 0)) * k
    edge_targets = s[:, None] * perp + z[:, None] * [0.0, 0.0, 1.0]
    edge_origin = 6 * view
    q = n - m
    rho = np.where(rng.uniform(0, 1, q) < 0.5, np.sqrt(rng.uniform(0, 1, q)), 1 + _signed_tiny(rng, q, -7, -3))
    phi = rng.uniform(0, 2 * np.pi, q)
    face_targets = np.stack([rho * np.cos(phi), rho * np.sin(phi), np.zeros(q)], -1)
    face_origin = np.array([0.3, -0.2, 6.0])
    pnt = _world(data, 0, np.concatenate([np.tile(edge_origin, (m, 1)), np.tile(face_origin, (q, 1))]))
    target = _world(data, 0, np.concatenate([edge_targets, face_targets]))
    return Case("flat ellipsoid (1 x 1 x 1e-3) edge-on and face-on", model, data, pnt, target - pnt)


BOX_HALF = np.array([0.5, 0.25, 0.125])  # the axis-aligned box: binary sizes, so its faces are exact


def box_edges(rng: np.random.Generator, n: int) -> Case:
    """A tilted box (half sizes 0.5, 0.3, 0.2 m): rays from 1.5-4 m aimed exactly at points on its
    edges and at its corners, and within 1e-7 to 1e-2 (relative) inside or outside them. An
    axis-aligned box with binary sizes and position: rays with one or two direction components of
    exactly zero, whose origins lie exactly in a face's plane (or 2^-10 to 2^-24 of it inside or
    outside, or well inside): rays along faces and edges. Stresses the slab test where a direction
    component is zero (no division by it) and the seams between faces."""
    c_t, half_t, c_a = np.array([1.5, 0.5, 1.0]), np.array([0.5, 0.3, 0.2]), np.array([-1.5, 0.75, 1.25])
    model, data = _posed(f'<geom type="box" size="{_v(half_t)}" pos="{_v(c_t)}" euler="25 40 -15"/>'
                         f'<geom type="box" size="{_v(BOX_HALF)}" pos="{_v(c_a)}"/>')
    m = n // 2
    local = rng.uniform(-1, 1, (m, 3)) * half_t
    feature = rng.uniform(0, 1, m)
    pair = rng.integers(0, 3, m)  # the axis along an edge: the other two sit at +-half
    for i in range(m):
        on = [a for a in range(3) if a != pair[i]] if feature[i] < 0.8 else [0, 1, 2]  # edge, corner
        local[i, on] = rng.choice([-1.0, 1.0], len(on)) * half_t[on]
        if feature[i] >= 0.4 and feature[i] < 0.8:  # grazed: just inside or outside the edge
            local[i, on] *= 1 + _signed_tiny(rng, len(on))
    target = _world(data, 0, local)
    src = _around(rng, c_t, m, 1.5, 4.0)

    k = n - m
    vec = rng.normal(size=(k, 3))
    nzero = rng.integers(1, 3, k)  # one or two components exactly zero
    origin = np.zeros((k, 3))
    for i in range(k):
        zero = rng.choice(3, nzero[i], replace=False)
        vec[i, zero] = 0.0
        free = [a for a in range(3) if a not in zero]
        for a in zero:  # in a face's plane, near it, or inside
            kind = rng.uniform()
            side = rng.choice([-1.0, 1.0])
            if kind < 0.5:
                origin[i, a] = side * BOX_HALF[a]
            elif kind < 0.8:
                origin[i, a] = side * BOX_HALF[a] * (1 + rng.choice([-1.0, 1.0]) * 2.0 ** -rng.integers(10, 25))
            else:
                origin[i, a] = rng.uniform(-1, 1) * BOX_HALF[a]
        for a in free:  # outside, looking back across the box
            origin[i, a] = -np.sign(vec[i, a]) * rng.uniform(1.5, 3) * BOX_HALF[a]
    return Case("box edges, corners and rays along faces", model, data, np.concatenate([src, c_a + origin]),
                np.concatenate([target - src, vec]))


CYL_ALIGNED = (np.array([-1.0, -2.0, 0.5]), 0.25, 0.5)  # centre, radius, half-height: binary, exact


def cylinder_rims(rng: np.random.Generator, n: int) -> Case:
    """A tilted cylinder (radius 0.4, half-height 0.6 m): rays from 1.5-4 m aimed exactly at its two
    rims, within 1e-7 to 1e-2 (relative) inside or outside them, at its caps, and grazing its side's
    silhouette. An axis-aligned cylinder (binary sizes): rays parallel to its axis at radii of exactly
    r, r (1 +- 2^-10..2^-24) and inside (cap hits face-on, rays sliding down the side), and rays
    parallel to the caps in their planes. Stresses the rim, where the side's quadratic and the cap's
    plane meet, and the axis-parallel case of the side's quadratic (a = 0)."""
    c, r, half = np.array([0.5, 2.0, 1.0]), 0.4, 0.6
    ca, ra, ha = CYL_ALIGNED
    model, data = _posed(f'<geom type="cylinder" size="{r} {half}" pos="{_v(c)}" euler="-30 20 70"/>'
                         f'<geom type="cylinder" size="{ra} {ha}" pos="{_v(ca)}"/>')
    m = 2 * n // 3
    src = _around(rng, c, m, 1.5, 4.0)
    phi = rng.uniform(0, 2 * np.pi, m)
    rad, z = np.full(m, r), rng.choice([-1.0, 1.0], m) * half
    kind = rng.uniform(0, 1, m)
    graze = (kind >= 0.35) & (kind < 0.6)
    rad[graze] *= 1 + _signed_tiny(rng, graze.sum())
    z[graze] *= 1 + _signed_tiny(rng, graze.sum())
    cap = (kind >= 0.6) & (kind < 0.75)
    rad[cap] = r * np.sqrt(rng.uniform(0, 1, cap.sum()))
    local = np.stack([rad * np.cos(phi), rad * np.sin(phi), z], -1)
    target = _world(data, 0, local)
    sil = kind >= 0.75  # the side's silhouette seen from the origin: impact parameter r (1 +- tiny)
    axis = data.geom_xmat[0].reshape(3, 3)[:, 2]
    across = _unit(np.cross(axis, c - src[sil]))
    target[sil] = c + rng.uniform(-half, half, (sil.sum(), 1)) * axis + \
        (r * (1 + _signed_tiny(rng, sil.sum())))[:, None] * across * rng.choice([-1.0, 1.0], (sil.sum(), 1))

    k = n - m
    along = rng.uniform(0, 1, k) < 0.6
    origin, vec = np.zeros((k, 3)), np.zeros((k, 3))
    q = along.sum()  # parallel to the axis
    rr = np.where(rng.uniform(0, 1, q) < 0.4, ra, ra * np.sqrt(rng.uniform(0, 1, q)))
    near = rng.uniform(0, 1, q) < 0.3
    rr[near] = ra * (1 + rng.choice([-1.0, 1.0], near.sum()) * 2.0 ** -rng.integers(10, 25, near.sum()))
    quarter = rng.integers(0, 4, q) * (np.pi / 2)  # at 0, 90, 180, 270 degrees: exact coordinates
    ang = np.where(rng.uniform(0, 1, q) < 0.5, quarter, rng.uniform(0, 2 * np.pi, q))
    up = rng.choice([-1.0, 1.0], q)
    origin[along] = np.stack([np.round(rr * np.cos(ang), 15), np.round(rr * np.sin(ang), 15),
                              -up * rng.uniform(1.5, 3, q) * ha], -1)
    vec[along] = np.stack([np.zeros(q), np.zeros(q), up * rng.uniform(0.5, 2, q)], -1)
    q = k - along.sum()  # parallel to the caps, in a cap's plane or 2^-10..2^-24 of it
    zc = rng.choice([-1.0, 1.0], q) * ha * np.where(rng.uniform(0, 1, q) < 0.5, 1.0,
                                                    1 + rng.choice([-1.0, 1.0], q) * 2.0 ** -rng.integers(10, 25, q))
    az = rng.uniform(0, 2 * np.pi, q)
    d = np.stack([np.cos(az), np.sin(az), np.zeros(q)], -1)
    offset = rng.uniform(-1.1, 1.1, (q, 1)) * ra * np.stack([-d[:, 1], d[:, 0], np.zeros(q)], -1)
    origin[~along] = -3 * ra * d + offset + np.c_[np.zeros((q, 2)), zc]
    vec[~along] = d
    return Case("cylinder rims, caps and axis-parallel rays", model, data, np.concatenate([src, ca + origin]),
                np.concatenate([target - src, vec]))


def _surface_points(model: mujoco.MjModel, g: int, rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` points on geom ``g``'s surface in its own frame (float64; box, cylinder caps and a
    quarter of the capsule's and cylinder's side points on binary coordinates, so exactly on it)."""
    t, size = model.geom_type[g], model.geom_size[g]
    grid = 2.0**-10
    if t == mujoco.mjtGeom.mjGEOM_BOX:
        p = np.round(rng.uniform(-1, 1, (n, 3)) * size / grid) * grid
        face = rng.integers(0, 3, n)
        p[np.arange(n), face] = rng.choice([-1.0, 1.0], n) * size[face]
        return p
    if t == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
        return _sphere_dirs(rng, n) * size
    if t == mujoco.mjtGeom.mjGEOM_MESH:
        vert, faces = _mesh_vertices(model, g)
        w = rng.dirichlet(np.ones(3), n)
        return np.einsum("nk,nkj->nj", w, vert[faces[rng.integers(0, len(faces), n)]])
    r, half = size[0], size[1]
    phi = np.where(rng.uniform(0, 1, n) < 0.25, rng.integers(0, 4, n) * (np.pi / 2), rng.uniform(0, 2 * np.pi, n))
    ring = np.stack([np.round(np.cos(phi), 15), np.round(np.sin(phi), 15), np.zeros(n)], -1)
    side = r * ring + np.c_[np.zeros((n, 2)), np.round(rng.uniform(-half, half, n) / grid) * grid]
    end = rng.uniform(0, 1, n) < 0.4
    sign = rng.choice([-1.0, 1.0], n)
    if t == mujoco.mjtGeom.mjGEOM_CAPSULE:  # hemispherical caps
        u = _sphere_dirs(rng, n)
        u[:, 2] = np.abs(u[:, 2]) * sign
        cap = r * u + np.c_[np.zeros((n, 2)), sign * half]
        cap[rng.uniform(0, 1, n) < 0.2] *= 0  # the poles, exactly
        cap[np.all(cap == 0, axis=1)] = np.c_[np.zeros((n, 2)), sign * (half + r)][np.all(cap == 0, axis=1)]
    else:  # flat caps
        cap = np.c_[np.round(ring[:, :2] * r * np.sqrt(rng.uniform(0, 1, (n, 1))) / grid) * grid, sign * half]
    return np.where(end[:, None], cap, side)


def _convex_mesh() -> tuple[np.ndarray, np.ndarray]:
    from .models import capsule_mesh

    return capsule_mesh(0.3, 0.25, nu=10, nv=3)


def _nonconvex_mesh() -> tuple[np.ndarray, np.ndarray]:
    from .models import star_prism_mesh

    return star_prism_mesh(5, 0.6, 0.25, 0.2)


def solid_origins(rng: np.random.Generator, n: int) -> Case:
    """Rays from inside and from on the surface of each solid: a capsule, a cylinder and a box
    (axis-aligned, binary sizes and positions, so many surface points are exact), a rotated
    ellipsoid and a rotated convex mesh; origins at the centre, inside (a surface point moved
    0-99.9% of the way to the centre), on the surface (exactly or within float64 rounding) and
    within 1e-7 to 1e-4 (relative) inside or outside it; random directions. Stresses the exit root
    from inside and the choice between the two roots (or none) for an origin on the surface."""
    from .models import mesh_xml

    model, data = _posed_with(
        f"<asset>{mesh_xml('convex', _convex_mesh())}</asset>",
        '<geom type="capsule" size="0.25 0.5" pos="0 0 1"/><geom type="cylinder" size="0.375 0.25" pos="2 0 1"/>'
        '<geom type="box" size="0.5 0.25 0.125" pos="-2 0.5 1"/>'
        '<geom type="ellipsoid" size="0.6 0.3 0.15" pos="0 2 1" euler="30 -40 10"/>'
        '<geom type="mesh" mesh="convex" pos="2 2 1" euler="-20 50 35"/>')
    pnts = []
    per = n // model.ngeom
    for g in range(model.ngeom):
        surf = _surface_points(model, g, rng, per)
        kind = rng.uniform(0, 1, per)
        scale = np.where(kind < 0.1, 0.0, np.where(kind < 0.4, rng.uniform(0, 0.999, per),
                                                   np.where(kind < 0.8, 1.0, 1 + _signed_tiny(rng, per, -7, -4))))
        pnts.append(_world(data, g, surf * scale[:, None]))
    pnt = np.concatenate(pnts)
    return Case("origins inside and on capsule, cylinder, box, ellipsoid, mesh", model, data, pnt,
                _sphere_dirs(rng, len(pnt)))


def _posed_with(assets: str, worldbody: str) -> tuple[mujoco.MjModel, mujoco.MjData]:
    model = mujoco.MjModel.from_xml_string(f"<mujoco>{assets}<worldbody>{worldbody}</worldbody></mujoco>")
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def mesh_edges(rng: np.random.Generator, n: int) -> Case:
    """A convex mesh (a capsule of 10 x 8 triangles) and a non-convex one (a five-pointed star prism),
    both rotated: rays from 1.2-3 m aimed exactly at their vertices and at points on their shared
    edges, and at points 1e-7 to 1e-3 m off them (silhouette edges grazed, the star's concave
    notches). Stresses watertightness: no ray may slip between two triangles through the edge or
    vertex they share (Warp's BVH traversal and its triangle test)."""
    from .models import mesh_xml

    model, data = _posed_with(
        f"<asset>{mesh_xml('convex', _convex_mesh())}{mesh_xml('star', _nonconvex_mesh())}</asset>",
        '<geom type="mesh" mesh="convex" pos="0 0 1" euler="15 -25 40"/>'
        '<geom type="mesh" mesh="star" pos="2 0.5 1" euler="-35 20 10"/>')
    pnts, targets = [], []
    for g, count in ((0, n // 2), (1, n - n // 2)):
        vert, faces = _mesh_vertices(model, g)
        edges = _mesh_edges(faces)
        kind = rng.uniform(0, 1, count)
        at_vertex = kind < 0.4
        e = edges[rng.integers(0, len(edges), count)]
        s = rng.uniform(0, 1, (count, 1))
        local = np.where(at_vertex[:, None], vert[rng.integers(0, len(vert), count)],
                         (1 - s) * vert[e[:, 0]] + s * vert[e[:, 1]])
        off = kind >= 0.75
        local[off] += _sphere_dirs(rng, off.sum()) * 10.0 ** rng.uniform(-7, -3, (off.sum(), 1))
        targets.append(_world(data, g, local))
        pnts.append(_around(rng, data.geom_xpos[g], count, 1.2, 3.0))
    pnt, target = np.concatenate(pnts), np.concatenate(targets)
    return Case("mesh shared edges and vertices (convex and star)", model, data, pnt, target - pnt)


def mesh_slivers(rng: np.random.Generator, n: int) -> Case:
    """A rotated rod of 800 side facets, each two slivers 1 m long and 0.08 mm wide (ALOHA's rods are
    drawn so): rays from 2-3 m aimed at points on its side, at every angle to it, grazing included.
    Stresses the distance to a sliver, which the watertight test's barycentric weights round by as
    much as the face is long for its width."""
    from .models import mesh_xml, rod_mesh

    model, data = _posed_with(f"<asset>{mesh_xml('rod', rod_mesh())}</asset>",
                              '<geom type="mesh" mesh="rod" pos="0.3 -0.2 1" euler="20 -35 50"/>')
    vert, _ = _mesh_vertices(model, 0)
    radius = np.hypot(vert[:, 0], vert[:, 1]).max()
    a, z = rng.uniform(0, 2 * np.pi, n), rng.uniform(-0.45, 0.45, n)
    # on the side, a hair inside the facets' corners (their chords)
    target = _world(data, 0, np.column_stack([0.9999 * radius * np.cos(a), 0.9999 * radius * np.sin(a), z]))
    away = _world(data, 0, np.column_stack([np.cos(a), np.sin(a), np.zeros(n)]) + rng.normal(size=(n, 3)) * 0.6)
    pnt = target + _unit(away - data.geom_xpos[0]) * rng.uniform(2, 3, (n, 1))
    return Case("mesh slivers (a rod's 1 m x 0.08 mm facets)", model, data, pnt, target - pnt)


def _hfield_grid(model: mujoco.MjModel, g: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(x (ncol,), y (nrow,), top z (nrow, ncol), size (4,)) of height-field geom ``g``, its frame, m."""
    h = model.geom_dataid[g]
    nrow, ncol, size = model.hfield_nrow[h], model.hfield_ncol[h], model.hfield_size[h].astype(np.float64)
    z = model.hfield_data[model.hfield_adr[h]:model.hfield_adr[h] + nrow * ncol].reshape(nrow, ncol) * size[2]
    return np.linspace(-size[0], size[0], ncol), np.linspace(-size[1], size[1], nrow), z.astype(np.float64), size


def _terrain(rng: np.random.Generator, nrow: int, ncol: int) -> np.ndarray:
    y, x = np.meshgrid(np.linspace(0, 1, nrow), np.linspace(0, 1, ncol), indexing="ij")
    return 0.5 + 0.3 * np.sin(5 * x + 1) * np.cos(4 * y) + 0.2 * rng.uniform(0, 1, (nrow, ncol))


def hfield_cells(rng: np.random.Generator, n: int) -> Case:
    """A 9 x 12 height field (4 x 3 m, 0.6 m high on a 0.3 m base), slightly tilted: rays from above
    aimed exactly at its cells' shared edges and at its grid vertices, rays grazing the top at
    1e-3 to 0.1 rad, rays from outside aimed at its four sides (exactly at the edge profile too) and
    from below at its base (its edges and corners too). Stresses the cell-edge seams between
    triangles, the top surface's meeting with the side walls, and the base box."""
    nrow, ncol = 9, 12
    elev = _terrain(rng, nrow, ncol)
    model, data = _posed_with(
        f'<asset><hfield name="h" nrow="{nrow}" ncol="{ncol}" size="2 1.5 0.6 0.3" elevation="{_v(elev)}"/></asset>',
        '<geom type="hfield" hfield="h" pos="0.5 -0.5 0.2" euler="5 -4 25"/>')
    xs, ys, z, size = _hfield_grid(model, 0)
    kind = rng.uniform(0, 1, n)
    local, src = np.zeros((n, 3)), np.zeros((n, 3))
    for i in range(n):
        if kind[i] < 0.45:  # cell edges (a third at grid vertices), from above
            c, j = rng.integers(0, ncol), rng.integers(0, nrow)
            s = 0.0 if kind[i] < 0.15 else rng.uniform()
            if rng.uniform() < 0.5 and j + 1 < nrow:  # along y at column c
                local[i] = [xs[c], (1 - s) * ys[j] + s * ys[j + 1], (1 - s) * z[j, c] + s * z[j + 1, c]]
            elif c + 1 < ncol:  # along x at row j
                local[i] = [(1 - s) * xs[c] + s * xs[c + 1], ys[j], (1 - s) * z[j, c] + s * z[j, c + 1]]
            else:
                local[i] = [xs[c], ys[j], z[j, c]]
            d = _sphere_dirs(rng, 1)[0]
            d[2] = abs(d[2]) + 0.2
            src[i] = local[i] + _unit(d) * rng.uniform(1, 4)
        elif kind[i] < 0.6:  # grazing the top from beside it, above its highest point
            az = rng.uniform(0, 2 * np.pi)
            el = 10.0 ** rng.uniform(-3, -1)
            d = np.array([np.cos(az) * np.cos(el), np.sin(az) * np.cos(el), -np.sin(el)])
            src[i] = np.array([0.0, 0.0, z.max() * 1.01 + 0.05]) - d * rng.uniform(0.5, 3)
            local[i] = src[i] + d
        elif kind[i] < 0.85:  # the four sides, below the edge profile (a third exactly on it)
            wall = rng.integers(0, 4)
            s = rng.uniform()
            if wall < 2:  # x = -+size[0]: the profile along y of the first or last column
                c = 0 if wall == 0 else ncol - 1
                j = min(int(s * (nrow - 1)), nrow - 2)
                f = s * (nrow - 1) - j
                y, top = (1 - f) * ys[j] + f * ys[j + 1], (1 - f) * z[j, c] + f * z[j + 1, c]
                p, out = np.array([xs[c], y, 0.0]), np.array([-1.0 if wall == 0 else 1.0, 0, 0])
            else:
                j = 0 if wall == 2 else nrow - 1
                c = min(int(s * (ncol - 1)), ncol - 2)
                f = s * (ncol - 1) - c
                x, top = (1 - f) * xs[c] + f * xs[c + 1], (1 - f) * z[j, c] + f * z[j, c + 1]
                p, out = np.array([x, ys[j], 0.0]), np.array([0, -1.0 if wall == 2 else 1.0, 0])
            p[2] = top if rng.uniform() < 0.33 else rng.uniform(-size[3], top)
            local[i] = p
            src[i] = p + out * rng.uniform(0.5, 3) + rng.normal(size=3) * [0.3, 0.3, 0.2] * (1 - np.abs(out))
        else:  # the base from below, its edges and corners too
            p = np.array([rng.uniform(-1, 1) * size[0], rng.uniform(-1, 1) * size[1], -size[3]])
            if rng.uniform() < 0.4:
                a = rng.integers(0, 2)
                p[a] = rng.choice([-1.0, 1.0]) * size[a]
                if rng.uniform() < 0.3:
                    p[1 - a] = rng.choice([-1.0, 1.0]) * size[1 - a]
            local[i] = p
            src[i] = p - np.array([rng.normal() * 0.5, rng.normal() * 0.5, rng.uniform(0.5, 3)])
    pnt, target = _world(data, 0, src), _world(data, 0, local)
    return Case("height-field cell edges, sides and base", model, data, pnt, target - pnt)


EVERY_TYPE = """<geom type="plane" size="0 0 1"/>
  <geom type="sphere" size="0.3" pos="3 0.8 0.6"/>
  <geom type="capsule" size="0.05 0.6" pos="2.5 -0.8 1" euler="80 10 0"/>
  <geom type="ellipsoid" size="0.4 0.25 0.02" pos="4 -0.2 1.8" euler="10 60 20"/>
  <geom type="cylinder" size="0.2 0.4" pos="5 1.5 0.8" euler="0 30 0"/>
  <geom type="box" size="0.3 0.2 0.5" pos="4.5 -1.8 0.7" euler="0 0 35"/>
  <geom type="mesh" mesh="star" pos="3.5 2.2 1.4" euler="60 0 20"/>
  <geom type="hfield" hfield="h" pos="7 0 0.01"/>"""
EVERY_TYPE_SENSOR = np.array([0.0, 0.0, 1.5])  # in the layout's frame


def every_type(rng: np.random.Generator, n: int, offset: bool) -> Case:
    """One geom of each of the eight types (a floor plane, sphere, capsule, flat ellipsoid, cylinder,
    box, star-prism mesh, height field) within 9 m of a sensor 1.5 m above the floor; rays from the
    sensor, a third in random forward directions, the rest aimed at random points around each
    bounded geom (a fifth of those at its bounding sphere's silhouette) or on the height field.
    With ``offset`` the layout and sensor sit 1e5 m from the world origin: float32's error there is
    relative to the sensor, as near the origin (the recentring), not to 1e5 m."""
    from .models import mesh_xml

    elev = _terrain(np.random.default_rng(7), 8, 8)
    p = OFFSET if offset else np.zeros(3)
    model, data = _posed_with(
        f'<asset>{mesh_xml("star", _nonconvex_mesh())}'
        f'<hfield name="h" nrow="8" ncol="8" size="1.5 1.5 0.5 0.1" elevation="{_v(elev)}"/></asset>',
        f'<body name="layout" pos="{_v(p)}">{EVERY_TYPE}</body>')
    o = p + EVERY_TYPE_SENSOR
    vec = _sphere_dirs(rng, n) * [1, 1, 0.5] + [1, 0, -0.2]
    aim = np.flatnonzero(rng.uniform(0, 1, n) >= 1 / 3)
    bounded = np.flatnonzero((model.geom_type != mujoco.mjtGeom.mjGEOM_PLANE))
    g = rng.choice(bounded, len(aim))
    hf = model.geom_type[g] == mujoco.mjtGeom.mjGEOM_HFIELD
    r = model.geom_rbound[g]
    sil = rng.uniform(0, 1, len(g)) < 0.2
    target = data.geom_xpos[g] + _sphere_dirs(rng, len(g)) * (r * np.where(sil, 1.0, rng.uniform(0, 0.8, len(g))))[:, None]
    h = np.flatnonzero(hf)
    size = model.hfield_size[0]
    target[h] = data.geom_xpos[g[h]] + rng.uniform(-1, 1, (len(h), 3)) * [size[0], size[1], 0] + [0, 0, 0.3 * size[2]]
    vec[aim] = target - o
    where = "1e5 m from the origin" if offset else "near the origin"
    return Case(f"every type, scene and sensor {where}", model, data, o, vec)


def hard_cases(n: int = 2000, seed: int = 0) -> list[Case]:
    """Every hard-case family, about ``n`` rays each: spheres and planes first, then the other types."""
    rng = np.random.default_rng(seed)
    cases = [tiny_far_sphere(rng, n), grazing_big_sphere(rng, n), tangent_sweep(rng, n), surface_origins(rng, n),
             offset_scene(rng, n), planet(rng, n)]
    cases += [grazing_plane(rng, n // 2, tilted, offset) for tilted in (False, True) for offset in (False, True)]
    cases += [plane_edges(rng, n), vec_lengths(rng, n), coincident_spheres(rng, n)]
    cases += [thin_far_capsule(rng, n), flat_ellipsoid(rng, n), box_edges(rng, n), cylinder_rims(rng, n),
              solid_origins(rng, n), mesh_edges(rng, n),
              mesh_slivers(np.random.default_rng((seed, 1)), n),  # its own rays: the others' stay as they were
              hfield_cells(rng, n)]
    every = int(rng.integers(2**32))  # the same rays relative to the layout, near and far
    cases += [every_type(np.random.default_rng(every), n, offset) for offset in (False, True)]
    return cases
