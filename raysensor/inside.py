"""Which geoms contain a point (float64, on the host): what ``bodyexclude="auto"`` skips.

A sensor inside a geom sees out of it in MuJoCo's renderer (back faces are culled), while ``mj_ray``
returns the exit point; a sensor outside every geom of its body must still see that body.
"""

from __future__ import annotations

from collections.abc import Callable

import mujoco
import numpy as np

from .guards import warn
from .intersect import (GEOM_BOX as _BOX, GEOM_CAPSULE as _CAPSULE, GEOM_CYLINDER as _CYLINDER,
                        GEOM_ELLIPSOID as _ELLIPSOID, GEOM_HFIELD as _HFIELD, GEOM_MESH as _MESH, GEOM_PLANE,
                        GEOM_SPHERE as _SPHERE, GEOM_TYPES)
from .scene import RayHits, Scene, _check_bodyexclude, geom_mask

_SDF = int(mujoco.mjtGeom.mjGEOM_SDF)


def geoms_containing(model: mujoco.MjModel, data: mujoco.MjData, point, geoms: np.ndarray | None = None) -> np.ndarray:
    """Ids (ascending) of the geoms among ``geoms`` (default: all) whose solid contains the world-frame
    ``point`` (3,), surface included, posed by ``data.geom_xpos`` / ``geom_xmat``.

    Sphere, capsule, ellipsoid, cylinder and box: exact. Plane: never. Mesh: its convex hull (its
    bounding box where the model has no hull). Height field: below the surface (bilinear between the
    grid's samples) within its footprint and above its base. SDF: its bounding box.
    """
    ids = np.arange(model.ngeom) if geoms is None else np.asarray(geoms, dtype=np.int64)
    p = np.asarray(point, dtype=np.float64)
    # the point in each geom's frame: geom_xmat's columns are the geom's axes
    local = np.einsum("gji,gj->gi", data.geom_xmat[ids].reshape(-1, 3, 3), p - data.geom_xpos[ids])
    size, kind = model.geom_size[ids], model.geom_type[ids]
    x, y, z = local.T
    r2 = x * x + y * y
    inside = np.zeros(len(ids), bool)
    inside |= (kind == _SPHERE) & (np.einsum("gi,gi->g", local, local) <= size[:, 0] ** 2)
    zc = np.clip(z, -size[:, 1], size[:, 1])  # nearest point of a capsule's axis segment
    inside |= (kind == _CAPSULE) & (r2 + (z - zc) ** 2 <= size[:, 0] ** 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        inside |= (kind == _ELLIPSOID) & (np.sum((local / size) ** 2, axis=1) <= 1)
    inside |= (kind == _CYLINDER) & (r2 <= size[:, 0] ** 2) & (np.abs(z) <= size[:, 1])
    inside |= (kind == _BOX) & np.all(np.abs(local) <= size, axis=1)
    box = np.all(np.abs(local - model.geom_aabb[ids, :3]) <= model.geom_aabb[ids, 3:], axis=1)
    inside |= (kind == _SDF) & box
    for k in np.flatnonzero(box & ((kind == _MESH) | (kind == _HFIELD))):
        g = ids[k]
        inside[k] = _in_hull(model, g, local[k]) if kind[k] == _MESH else _below_hfield(model, g, local[k])
    return ids[inside]


def _in_hull(model: mujoco.MjModel, geom: int, local: np.ndarray) -> bool:
    """Inside the convex hull of the geom's mesh (its vertices are in the geom's frame); the bounding
    box test has already passed, which is all there is where the mesh has no hull."""
    mesh = int(model.geom_dataid[geom])
    adr = int(model.mesh_graphadr[mesh])
    if adr < 0:
        return True
    nvert, nface = int(model.mesh_graph[adr]), int(model.mesh_graph[adr + 1])
    # graph: numvert, numface, vert_edgeadr, vert_globalid, edge_localid (numvert + 3 numface), face_globalid
    start = adr + 2 + 3 * nvert + 3 * nface
    faces = model.mesh_graph[start:start + 3 * nface].reshape(nface, 3)
    vert = model.mesh_vert[model.mesh_vertadr[mesh]:model.mesh_vertadr[mesh] + model.mesh_vertnum[mesh]]
    a, b, c = (vert[faces[:, i]].astype(np.float64) for i in range(3))
    normal = np.cross(b - a, c - a)
    centre = vert[np.unique(faces)].astype(np.float64).mean(axis=0)  # inside the hull
    normal *= np.where(np.einsum("fi,fi->f", normal, a - centre) < 0, -1.0, 1.0)[:, None]  # outward
    return bool(np.all(np.einsum("fi,fi->f", normal, local - a) <= 0))


def _below_hfield(model: mujoco.MjModel, geom: int, local: np.ndarray) -> bool:
    """Within the footprint (checked by the bounding box), above the base and below the surface."""
    h = int(model.geom_dataid[geom])
    sx, sy, top, base = model.hfield_size[h]
    nrow, ncol = int(model.hfield_nrow[h]), int(model.hfield_ncol[h])
    elevation = model.hfield_data[model.hfield_adr[h]:model.hfield_adr[h] + nrow * ncol].reshape(nrow, ncol)
    # rows run along y from -sy, columns along x from -sx
    col = (local[0] + sx) / (2 * sx) * (ncol - 1)
    row = (local[1] + sy) / (2 * sy) * (nrow - 1)
    c0, r0 = min(int(col), ncol - 2) if ncol > 1 else 0, min(int(row), nrow - 2) if nrow > 1 else 0
    fc, fr = col - c0, row - r0
    patch = elevation[r0:r0 + 2, c0:c0 + 2]
    patch = np.pad(patch, ((0, 2 - patch.shape[0]), (0, 2 - patch.shape[1])), mode="edge")
    height = ((1 - fr) * ((1 - fc) * patch[0, 0] + fc * patch[0, 1]) + fr * ((1 - fc) * patch[1, 0] + fc * patch[1, 1]))
    return bool(-base <= local[2] <= height * top)


def check_auto_bodyexclude(model: mujoco.MjModel, bodyexclude) -> int | str:
    """A sensor's ``bodyexclude``: ``"auto"``, -1 or a body id."""
    if isinstance(bodyexclude, str):
        if bodyexclude != "auto":
            raise ValueError(f"bodyexclude must be 'auto', -1 or a body id, got {bodyexclude!r}")
        return bodyexclude
    return _check_bodyexclude(model, bodyexclude)


def auto_candidates(scene: Scene) -> np.ndarray:
    """The geoms that ``bodyexclude="auto"`` looks for the sensor inside: those the scene's filters
    let rays test (planes contain nothing)."""
    model = scene.model
    mask = geom_mask(model, scene.geomgroup, scene.flg_static) & (model.geom_type != GEOM_PLANE)
    return np.flatnonzero(mask)


def auto_bodies(model: mujoco.MjModel, worlds: list[mujoco.MjData], points: np.ndarray, geoms: np.ndarray
                ) -> np.ndarray:
    """:func:`auto_body` for each world (``points`` (W, 3)): (W,) body ids. Geoms whose bounding
    sphere (``geom_rbound``) does not hold the point are ruled out for every world at once, so a
    sensor outside every geom (the usual case) costs no per-world test."""
    centres = worlds[0].geom_xpos[geoms][None] if len(worlds) == 1 else np.stack([d.geom_xpos[geoms] for d in worlds])
    offset = centres - points[:, None]  # (W, G, 3)
    reach = _reach(model, geoms)
    near = np.einsum("wgi,wgi->wg", offset, offset) <= reach * reach
    bodies = np.full(len(worlds), -1)
    for w in np.flatnonzero(near.any(axis=1)):
        bodies[w] = auto_body(model, worlds[w], points[w], geoms[near[w]])
    return bodies


_REACH: dict[tuple, tuple] = {}  # (id(model), geoms) -> (model, geom_size, geom_rbound, reach), see _reach
REACH_MAX = 16


def _reach(model: mujoco.MjModel, geoms: np.ndarray) -> np.ndarray:
    """A radius about each geom's centre that holds its solid: geom_rbound, or the bound of its size
    as it is now where that is larger (a size changed at run time); inf where neither bounds it.
    Kept for the last REACH_MAX (model, geoms) while the model's sizes stay as they were."""
    key = (id(model), geoms.tobytes())
    cached = _REACH.get(key)
    if (cached is not None and cached[0] is model and np.array_equal(cached[1], model.geom_size)
            and np.array_equal(cached[2], model.geom_rbound)):
        return cached[3]
    reach = np.where(model.geom_rbound[geoms] > 0, model.geom_rbound[geoms], np.inf)
    kind, size = model.geom_type[geoms], model.geom_size[geoms]
    for t in (_SPHERE, _CAPSULE, _ELLIPSOID, _CYLINDER, _BOX):
        of = kind == t
        reach[of] = np.maximum(reach[of], GEOM_TYPES[t].rbound(size[of], np.zeros(of.sum())))
    if len(_REACH) >= REACH_MAX:
        _REACH.pop(next(iter(_REACH)), None)
    _REACH[key] = (model, model.geom_size.copy(), model.geom_rbound.copy(), reach)
    return reach


def auto_body(model: mujoco.MjModel, data: mujoco.MjData, point, geoms: np.ndarray) -> int:
    """The body that ``bodyexclude="auto"`` skips for a sensor at the world-frame ``point``: the body of
    the lowest-id geom among ``geoms`` that contains it, or -1 (none). A ray can skip one body only:
    where geoms of several bodies contain the point, a warning names them and the others still block."""
    ids = geoms_containing(model, data, point, geoms)
    if not len(ids):
        return -1
    bodies = model.geom_bodyid[ids]
    if np.any(bodies != bodies[0]):
        names = sorted({model.body(b).name or str(b) for b in bodies})
        warn(f"the sensor at {np.asarray(point).tolist()} is inside geoms of bodies {names}; bodyexclude='auto' "
             f"skips only {model.body(bodies[0]).name or bodies[0]!r}, the others block its rays")
    return int(bodies[0])


def cast_excluding(scene: Scene, worlds: list[mujoco.MjData], ends: list[mujoco.MjData] | None, batched: bool,
                   bodies: np.ndarray | None, nray: int, cast: Callable) -> RayHits:
    """Pose the worlds (and their ``ends``) and cast them with ``cast(index, bodyexclude, poses)``,
    where ``index`` picks the worlds' rows of per-world inputs (0 for one MjData) and ``bodyexclude``
    is the per-ray body array for :meth:`Scene.cast` (None: none). ``bodies`` (W,) is each world's
    body to skip (-1: none) or None; worlds that skip different bodies are cast in separate calls
    (a Scene's per-ray exclusion is shared by its worlds). The poses are the call's own, not the
    Scene's last update, so that threads sharing a sensor do not see each other's."""
    def per_ray(body):
        return None if body is None or body < 0 else np.full(nray, body, np.int32)

    groups = [None] if bodies is None else bodies if len(bodies) == 1 else np.unique(bodies)
    if len(groups) == 1:
        poses = scene.posed(worlds if batched else worlds[0], None if ends is None else ends if batched else ends[0])
        return cast(slice(None) if batched else 0, per_ray(groups[0]), poses)
    out = None
    for body in groups:
        idx = np.flatnonzero(bodies == body)
        poses = scene.posed([worlds[i] for i in idx], None if ends is None else [ends[i] for i in idx])
        hits = cast(idx, per_ray(body), poses)
        if out is None:  # RayHits, or Readings
            out = type(hits)(*(np.empty((len(worlds), *a.shape[1:]), a.dtype) for a in hits))
        for whole, part in zip(out, hits):
            whole[idx] = part
    return out
