"""Which geoms contain a point (float64, on the host): what ``bodyexclude="auto"`` skips.

A sensor inside a geom sees out of it in MuJoCo's renderer (back faces are culled), while ``mj_ray``
returns the exit point; a sensor outside every geom of its body must still see that body.
"""

from __future__ import annotations

import mujoco
import numpy as np

from .kernels.types import (GEOM_BOX as _BOX, GEOM_CAPSULE as _CAPSULE, GEOM_CYLINDER as _CYLINDER,
                        GEOM_ELLIPSOID as _ELLIPSOID, GEOM_HFIELD as _HFIELD, GEOM_MESH as _MESH, GEOM_PLANE,
                        GEOM_SPHERE as _SPHERE, GEOM_TYPES)
from .scene import Scene, geom_mask
from .scene.tables import unchanged

_SDF = int(mujoco.mjtGeom.mjGEOM_SDF)


def geoms_containing(model: mujoco.MjModel, data: mujoco.MjData, point, geoms: np.ndarray | None = None) -> np.ndarray:
    """Ids (ascending) of the geoms among ``geoms`` (default: all) whose solid contains the world-frame
    ``point`` (3,), surface included, posed by ``data.geom_xpos`` / ``geom_xmat``.

    Sphere, capsule, ellipsoid, cylinder and box: exact. Plane: never. Mesh: its own triangles, not its
    hull (the winding number of the surface about the point is at least 1/2, so an open or inward-wound
    mesh works too). Height field: below its triangulated surface (two triangles per cell, as mj_ray
    casts it) within its footprint and above its base. SDF: its bounding box.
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
        inside[k] = _in_mesh(model, g, local[k]) if kind[k] == _MESH else _below_hfield(model, g, local[k])
    return ids[inside]


def _in_mesh(model: mujoco.MjModel, geom: int, local: np.ndarray) -> bool:
    """Inside the geom's mesh (its vertices are in the geom's frame), by the winding number of its
    triangles about ``local``: the sum of their solid angles over 4 pi (van Oosterom and Strackee)."""
    mesh = int(model.geom_dataid[geom])
    vert = model.mesh_vert[model.mesh_vertadr[mesh]:model.mesh_vertadr[mesh] + model.mesh_vertnum[mesh]]
    face = model.mesh_face[model.mesh_faceadr[mesh]:model.mesh_faceadr[mesh] + model.mesh_facenum[mesh]]
    a, b, c = (vert[face[:, i]].astype(np.float64) - local for i in range(3))
    la, lb, lc = (np.linalg.norm(v, axis=1) for v in (a, b, c))
    if np.any((la == 0) | (lb == 0) | (lc == 0)):
        return True  # on a vertex: on the surface
    det = np.einsum("fi,fi->f", a, np.cross(b, c))
    den = la * lb * lc + np.einsum("fi,fi->f", a, b) * lc + np.einsum("fi,fi->f", b, c) * la \
        + np.einsum("fi,fi->f", c, a) * lb
    winding = np.sum(np.arctan2(det, den)) / (2 * np.pi)
    return bool(abs(winding) >= 0.5)


def _below_hfield(model: mujoco.MjModel, geom: int, local: np.ndarray) -> bool:
    """Within the footprint (checked by the bounding box), above the base and below the surface of
    the cell's two triangles, split along the (c, r)-(c+1, r+1) diagonal as mj_ray's."""
    h = int(model.geom_dataid[geom])
    sx, sy, top, base = model.hfield_size[h]
    nrow, ncol = int(model.hfield_nrow[h]), int(model.hfield_ncol[h])
    elevation = model.hfield_data[model.hfield_adr[h]:model.hfield_adr[h] + nrow * ncol].reshape(nrow, ncol)
    # rows run along y from -sy, columns along x from -sx
    col = (local[0] + sx) / (2 * sx) * (ncol - 1)
    row = (local[1] + sy) / (2 * sy) * (nrow - 1)
    c0, r0 = min(max(int(col), 0), ncol - 2), min(max(int(row), 0), nrow - 2)
    fc, fr = col - c0, row - r0
    h00, h01 = elevation[r0, c0], elevation[r0, c0 + 1]
    h10, h11 = elevation[r0 + 1, c0], elevation[r0 + 1, c0 + 1]
    if fc >= fr:  # the triangle (c, r), (c+1, r+1), (c+1, r)
        height = h00 + fc * (h01 - h00) + fr * (h11 - h01)
    else:  # (c, r), (c+1, r+1), (c, r+1)
        height = h00 + fr * (h10 - h00) + fc * (h11 - h10)
    return bool(-base <= local[2] <= height * top)


def _ids(model: mujoco.MjModel, objtype: mujoco.mjtObj, arg: str, value) -> list[int]:
    """One body or geom, or a sequence of them (names or ids) -> ids; errors name ``arg``."""
    kind, count = ("body", model.nbody) if objtype == mujoco.mjtObj.mjOBJ_BODY else ("geom", model.ngeom)
    items = [value] if isinstance(value, (str, int, np.integer)) else value
    try:
        items = list(items)
    except TypeError:
        items = [value]
    ids = []
    for v in items:
        if isinstance(v, str):
            found = mujoco.mj_name2id(model, objtype, v)
            if found < 0:
                raise ValueError(f"{arg}: the model has no {kind} named {v!r}")
            ids.append(found)
        elif isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_)):
            if not 0 <= v < count:
                raise ValueError(f"{arg}: {kind} id {v} is not in [0, {count - 1}]")
            ids.append(int(v))
        else:
            raise TypeError(f"{arg} must be a {kind} name or id, or a list of them, got {type(v).__name__} {v!r}")
    return ids


def exclusion(model: mujoco.MjModel, bodyexclude="auto", subtree=None, geomexclude=()) -> tuple[bool, np.ndarray]:
    """A sensor's exclusion: (auto, the geoms it always skips, ascending).

    bodyexclude: ``"auto"`` (skip the geoms the sensor sits inside, see :func:`auto_geoms`), -1 (none),
    or a body or a list of bodies (names or ids): their geoms. subtree: a body (name or id) whose geoms
    and every descendant's are skipped (a whole robot). geomexclude: geoms (names or ids) skipped."""
    auto = isinstance(bodyexclude, str) and bodyexclude == "auto"
    if auto or (isinstance(bodyexclude, (int, np.integer)) and not isinstance(bodyexclude, bool)
                and bodyexclude == -1):
        bodies = []
    else:
        bodies = _ids(model, mujoco.mjtObj.mjOBJ_BODY, "bodyexclude", bodyexclude)
    if subtree is not None:
        if isinstance(subtree, (bool, np.bool_)) or not isinstance(subtree, (str, int, np.integer)):
            raise TypeError(f"subtree must be one body (a name or id), got {subtree!r}")
        (root,) = _ids(model, mujoco.mjtObj.mjOBJ_BODY, "subtree", subtree)
        below = np.zeros(model.nbody, bool)
        below[root] = True
        for b in range(root + 1, model.nbody):  # a parent's id is below its children's
            below[b] = below[model.body_parentid[b]]
        bodies += np.flatnonzero(below).tolist()
    geoms = _ids(model, mujoco.mjtObj.mjOBJ_GEOM, "geomexclude", geomexclude)
    static = np.isin(model.geom_bodyid, bodies)
    static[geoms] = True
    return auto, np.flatnonzero(static)


def auto_candidates(scene: Scene) -> np.ndarray:
    """The geoms that ``bodyexclude="auto"`` looks for the sensor inside: those the scene's filters
    let rays test (planes contain nothing)."""
    model = scene.model
    mask = geom_mask(model, scene.geomgroup, scene.flg_static) & (model.geom_type != GEOM_PLANE)
    return np.flatnonzero(mask)


def auto_geoms(model: mujoco.MjModel, worlds: list[mujoco.MjData], points: np.ndarray, geoms: np.ndarray
               ) -> list[np.ndarray]:
    """For each world, the geoms among ``geoms`` that contain the sensor at ``points`` (W, 3) (see
    :func:`geoms_containing`): what ``bodyexclude="auto"`` skips. Geoms whose bounding sphere
    (``geom_rbound``) does not hold the point are ruled out for every world at once, so a sensor
    outside every geom (the usual case) costs no per-world test."""
    centres = worlds[0].geom_xpos[geoms][None] if len(worlds) == 1 else np.stack([d.geom_xpos[geoms] for d in worlds])
    offset = centres - points[:, None]  # (W, G, 3)
    reach = _reach(model, geoms)
    near = np.einsum("wgi,wgi->wg", offset, offset) <= reach * reach
    none = np.empty(0, np.int64)
    if not np.count_nonzero(near):
        return [none] * len(worlds)
    return [geoms_containing(model, worlds[w], points[w], geoms[near[w]]) if near[w].any() else none
            for w in range(len(worlds))]


_REACH: dict[tuple, tuple] = {}  # (id(model), geoms) -> (model, geom_size, geom_rbound, reach), see _reach
REACH_MAX = 16


def _reach(model: mujoco.MjModel, geoms: np.ndarray) -> np.ndarray:
    """A radius about each geom's centre that holds its solid: geom_rbound, or the bound of its size
    as it is now where that is larger (a size changed at run time); inf where neither bounds it.
    Kept for the last REACH_MAX (model, geoms) while the model's sizes stay as they were."""
    key = (id(model), geoms.tobytes())
    cached = _REACH.get(key)
    if (cached is not None and cached[0] is model and unchanged(cached[1], model.geom_size)
            and unchanged(cached[2], model.geom_rbound)):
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
