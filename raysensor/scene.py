"""MjModel -> geometry tables (which geoms a ray can hit); MjData -> poses; casting."""

from __future__ import annotations

import functools
import threading
from collections import OrderedDict
from collections.abc import Sequence
from typing import NamedTuple

import mujoco
import numpy as np
import warp as wp

from .guards import RebuildOnLoad, check_threads, same_model, warn
from .kernels.assets import TriangleSets, assets_struct
from .kernels.bvh import morton_order, refit_tree
from .kernels.cast import cast_structs, ray_kernel, tile_count
from .kernels.effects import params_struct
from .kernels.geoms import METHODS
from .kernels.launch import launch_sliced
from .kernels.types import BLOCKS_BELOW_WIDTH, CULL_ABOVE, GEOM_HFIELD, GEOM_MESH, GEOM_PLANE, GEOM_SPHERE, GEOM_TYPES, \
    PRECISIONS, geom_name

NGROUP = mujoco.mjNGROUP  # 6


class RayHits(NamedTuple):
    """Result of a cast, shaped like the rays (the last axis of ``vec`` dropped).

    dist: distance in units of |vec| (as mj_ray), -1 on a miss.
    geomid: int32 geom id, -1 on a miss.
    normal: unit world-frame surface normal at the hit, as mj_ray reports it (a mesh or height-field
      triangle's by its winding, whichever side was hit), zeros on a miss.
    """

    dist: np.ndarray
    geomid: np.ndarray
    normal: np.ndarray


def geom_mask(model: mujoco.MjModel, geomgroup=None, flg_static: bool = True, bodyexclude: int = -1) -> np.ndarray:
    """Boolean mask over geoms that mj_ray would test with these filters (any geom type)."""
    matid = model.geom_matid
    alpha = np.where(matid < 0, model.geom_rgba[:, 3], model.mat_rgba[np.maximum(matid, 0), 3] if model.nmat else 0)
    mask = alpha != 0
    if geomgroup is not None:
        group = np.clip(model.geom_group, 0, NGROUP - 1)
        mask &= geomgroup[group] != 0
    if not flg_static:
        mask &= model.body_weldid[model.geom_bodyid] != 0
    mask &= model.geom_bodyid != bodyexclude
    return mask


def _check_geomgroup(geomgroup) -> np.ndarray | None:
    if geomgroup is None:
        return None
    try:
        arr = np.asarray(geomgroup)
    except Exception as err:  # noqa: BLE001 - any conversion failure is a type error for the user
        raise TypeError(f"geomgroup must be None or a sequence of {NGROUP} flags, got {type(geomgroup).__name__}") from err
    if arr.shape != (NGROUP,) or not (np.issubdtype(arr.dtype, np.number) or arr.dtype == bool):
        raise ValueError(f"geomgroup must be None or {NGROUP} numeric flags, got shape {arr.shape} dtype {arr.dtype}")
    return arr.astype(np.uint8) if arr.dtype == bool else (arr != 0).astype(np.uint8)


def _check_bodyexclude(model: mujoco.MjModel, bodyexclude) -> int:
    if isinstance(bodyexclude, (bool, np.bool_)) or not isinstance(bodyexclude, (int, np.integer)):
        raise TypeError(f"bodyexclude must be an int body id or -1, got {type(bodyexclude).__name__}")
    if not -1 <= bodyexclude < model.nbody:
        raise ValueError(f"bodyexclude must be -1 or a body id in [0, {model.nbody - 1}], got {bodyexclude}")
    return int(bodyexclude)


def object_id(model: mujoco.MjModel, objtype: mujoco.mjtObj, value, what: str) -> int:
    """The id of a camera, site, ... given by name or id; ValueError/TypeError naming the bad value."""
    count = {mujoco.mjtObj.mjOBJ_CAMERA: model.ncam, mujoco.mjtObj.mjOBJ_SITE: model.nsite,
             mujoco.mjtObj.mjOBJ_BODY: model.nbody}[objtype]
    if isinstance(value, str):
        found = mujoco.mj_name2id(model, objtype, value)
        if found < 0:
            names = [mujoco.mj_id2name(model, objtype, i) for i in range(count)]
            raise ValueError(f"{what} {value!r} is not in the model; its {what}s are {names}")
        return found
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{what} must be a {what} name or an int id, got {type(value).__name__}")
    if not 0 <= value < count:
        raise ValueError(f"{what} id must be in [0, {count - 1}], got {value}" if count else
                         f"{what}: the model has no {what}s")
    return int(value)


def check_device(device) -> wp.Device:
    """The Warp device named by ``device`` (a name or a ``wp.Device``); ValueError naming the devices
    otherwise."""
    try:
        return wp.get_device(device)
    except Exception as err:  # noqa: BLE001 - Warp raises several types for unknown devices
        names = [d.alias for d in wp.get_devices()]
        raise ValueError(f"device must be one of {names}, got {device!r}") from err


def check_precision(precision) -> str:
    """``precision`` if it is "float32" or "float64"; ValueError otherwise."""
    if precision not in PRECISIONS:
        raise ValueError(f"precision must be one of {sorted(PRECISIONS)}, got {precision!r}")
    return precision


def _as_float_array(name: str, value) -> np.ndarray:
    """float32 and float64 arrays pass through uncopied; anything else numeric becomes float64."""
    if isinstance(value, np.ndarray) and value.dtype in (np.float32, np.float64):
        return value
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise TypeError(f"{name} must be a numeric array, got {type(value).__name__}") from err


class Readings(NamedTuple):
    """A cast with a sensor's effects applied in the kernel (:meth:`Scene.cast_frame_readings`),
    shaped like :class:`RayHits`: range (metres along the ray; the effects' fill values where the
    status is not a hit), geomid and normal (-1 and zeros there), status (uint8
    :class:`raysensor.effects.Status`), intensity (a last axis of 0 without Intensity)."""

    range: np.ndarray
    geomid: np.ndarray
    normal: np.ndarray
    status: np.ndarray
    intensity: np.ndarray


class Poses(NamedTuple):
    """The geoms' state for casting, made by :meth:`Scene.posed` (or :meth:`Scene.update`) from one
    MjData or a batch; immutable, so that several threads can cast with their own."""

    table: "_Table"
    nworld: int
    batched: bool
    xpos: np.ndarray  # (W, n, 3) float64 world-frame centres, table order
    xpos_end: np.ndarray | None  # with two states: (W, n, 3)
    clipped: bool  # some geom has mj_ray's bounding-sphere test (see Scene._shape)
    spheres: tuple | None  # the spheres' centres (W, k, 3), radii (k,), squared radii (k,) or (W, k): -inf moving
    model: object  # the kernel's Model struct (cast.cast_structs) for the model's sizes then
    data: dict  # the kernel's Data fields (numpy arrays): poses and culling tree


class _Shape(NamedTuple):
    """What a cast needs of the model's geom sizes, for one table (see Scene._shape)."""

    assets: object  # the kernel's triangle sets
    geom_size: np.ndarray  # the model's, when this was made
    geom_rbound: np.ndarray
    own: np.ndarray  # (n,) each geom's bounding radius for its shape and size now
    model: object  # the kernel's Model struct
    clipped: bool


class _Table:
    """The geoms a Scene casts against for one visibility mask: planes first, then the bounded geoms
    (ids ascending in each part), and the kernel specialised on the types present."""

    def __init__(self, scene: "Scene", mask: np.ndarray) -> None:
        model, types = scene.model, scene.model.geom_type
        supported = np.isin(types, list(GEOM_TYPES))
        unbounded = [t for t, g in GEOM_TYPES.items() if not g.bounded]
        first = mask & supported & np.isin(types, unbounded)
        rest = mask & supported & ~np.isin(types, unbounded)
        self.ids = np.concatenate([np.flatnonzero(first), np.flatnonzero(rest)]).astype(np.int32)
        self.nplane = int(first.sum())
        self.nbounded = int(rest.sum())
        self.types = tuple(sorted({int(t) for t in types[self.ids]}))
        self.skipped = {geom_name(t): int(n) for t, n in zip(*np.unique(types[mask & ~supported], return_counts=True))}
        tri = np.isin(types[self.ids], [GEOM_MESH, GEOM_HFIELD])
        self.dataid = np.full(len(self.ids), -1, np.int32)
        self.dataid[tri] = [scene._sets.slot(g) for g in self.ids[tri]]
        # a mesh or height field costs far more than a tile's cone test: cull them however few
        self.cull = self.nbounded > CULL_ABOVE or bool(np.isin(types[self.ids], [GEOM_MESH, GEOM_HFIELD]).any())
        dev = scene.device
        self.geom_type_host = types[self.ids]
        self.spheres = np.flatnonzero(self.geom_type_host == GEOM_SPHERE)  # table indices
        self.geom_type = wp.array(self.geom_type_host.astype(np.int32), dtype=wp.int32, device=dev)
        self.geom_id = wp.array(self.ids, dtype=wp.int32, device=dev)
        index = np.zeros(max(model.ngeom, 1), np.int32)
        index[self.ids] = np.arange(len(self.ids))
        self.geom_table = wp.array(index, dtype=wp.int32, device=dev)
        self.geom_bodyid = wp.array(model.geom_bodyid[self.ids].astype(np.int32), dtype=wp.int32, device=dev)
        self.geom_dataid = wp.array(self.dataid, dtype=wp.int32, device=dev)
        self.device = dev
        self._kernels: dict[tuple, wp.Kernel] = {}  # loaded variants (see ray_kernel)

    @functools.lru_cache(maxsize=4)
    def flat_tree(self, nworld: int) -> tuple:
        """The tree of a table that does not cull, in :meth:`Scene._tree`'s form: every bounded geom in
        table order, no nodes."""
        k0, nb = self.nplane, self.nbounded
        node = np.zeros((nworld, 2, 4))
        node[..., 3] = -1.0
        return np.ascontiguousarray(np.broadcast_to(np.arange(k0, k0 + nb, dtype=np.int32), (nworld, nb))), \
            np.zeros((nworld, 0, 4)), node

    def kernel(self, scene: "Scene", exclude_per_ray: bool = False, moving: bool = False,
               clipped: bool = False, sphere_gap: bool = False, effects: tuple | None = None,
               segmented: bool = False) -> wp.Kernel:
        key = (self.cull, scene._tests is not None, exclude_per_ray, moving, clipped, sphere_gap, effects, segmented)
        kernel = self._kernels.get(key)
        if kernel is None:
            kernel = ray_kernel(scene.precision, self.types or (GEOM_PLANE,), scene.method, cull=self.cull,
                                count_tests=key[1], exclude_per_ray=exclude_per_ray, moving=moving, clipped=clipped,
                                sphere_gap=sphere_gap, effects=effects, segmented=segmented)
            # load before any threaded launch, so it is built once (a CPU launch uses block_dim 1)
            kernel.module.load(scene.device, 1 if scene.device.is_cpu else None)
            self._kernels[key] = kernel
        return kernel


class Scene(RebuildOnLoad):
    """The geoms of a model that rays can hit, with poses for one or many worlds.

    Build once per model and filter set; call :meth:`update` each step (or :meth:`posed`, for a state
    of your own), then :meth:`cast` as often as needed. Every geom type mj_ray casts against is cast
    against: plane, sphere, capsule, ellipsoid, cylinder, box, mesh and height field. As mj_ray does,
    each update reads the model as it is then: geom sizes, visibility (rgba / material alpha) and
    groups; a change in which geom types are present selects another kernel (compiled once).

    Geoms mj_ray hits that raysensor does not (SDF geoms) are skipped: a warning names how many, and
    ``strict=True`` raises ``ValueError`` instead. A geom whose pose is not finite (a diverged body) is
    never hit, as in mj_ray; a warning names it once.

    A Scene pickles as its model and arguments and is rebuilt on load (it then needs an ``update``);
    it accepts only MjData made from its own model or an equal copy of it (same sizes and structure,
    as a pickled MjData's model is).
    """

    def __init__(self, model: mujoco.MjModel, geomgroup=None, flg_static: bool = True, bodyexclude: int = -1,
                 *, precision: str = "float32", device: str = "cpu", method: str = "stable",
                 strict: bool = False) -> None:
        if not isinstance(model, mujoco.MjModel):
            raise TypeError(f"model must be a mujoco.MjModel, got {type(model).__name__}")
        if method not in METHODS:
            raise ValueError(f"method must be one of {list(METHODS)}, got {method!r}")
        self.model = model
        self.precision = check_precision(precision)
        self.device = check_device(device)
        self._init_kwargs = dict(model=model, geomgroup=geomgroup, flg_static=flg_static, bodyexclude=bodyexclude,
                                 precision=precision, device=self.device.alias, method=method, strict=strict)
        self.method = method
        self.geomgroup = _check_geomgroup(geomgroup)
        self.flg_static = bool(flg_static)
        self.bodyexclude = _check_bodyexclude(model, bodyexclude)
        self._scalar, self._np_dtype = PRECISIONS[self.precision]
        self._sets = TriangleSets(model, assets_struct(self._scalar), self._scalar, self.device)
        self._tables: dict[bytes, _Table] = {}
        self._tests = None  # the benchmark's per-tile test counts (see bench.common.geom_tests_per_ray)
        self._tree_cache: dict = {}  # table -> (leaf order, key, tree): its culling tree and the poses it fits
        self._nonfinite_warned: set[int] = set()
        self._shape_cache: dict = {}  # table -> _Shape (see _shape)
        table = self._table()
        if table.skipped:
            what = ", ".join(f"{n} {t}" for t, n in table.skipped.items())
            msg = f"raysensor does not cast against {what} geom(s) that mj_ray would hit; skipping them"
            if strict:
                raise ValueError(msg)
            warn(msg)
        table.kernel(self)

        self._structs = cast_structs(self.precision)
        self._poses: Poses | None = None

    def _table(self, geomexclude: Sequence[int] = ()) -> _Table:
        """The table for the model's visibility and groups as they are now, without the geoms
        ``geomexclude`` (ids)."""
        mask = geom_mask(self.model, self.geomgroup, self.flg_static, self.bodyexclude)
        mask[list(geomexclude)] = False
        key = mask.tobytes()
        table = self._tables.get(key)
        if table is None:
            table = self._tables[key] = _Table(self, mask)
        return table

    @property
    def geom_ids(self) -> np.ndarray:
        """Model ids of the geoms cast against (for the model as it is now), planes first."""
        return self._table().ids

    @property
    def nworld(self) -> int:
        """Worlds of the last :meth:`update` (0 before the first)."""
        return 0 if self._poses is None else self._poses.nworld

    @property
    def batched(self) -> bool:
        """True when the last :meth:`update` was given a sequence of MjData (outputs carry a world axis)."""
        return self._poses is not None and self._poses.batched

    @property
    def moving(self) -> bool:
        """True when the last :meth:`update` was given two states (``end=``): casts take a per-ray
        ``time``."""
        return self._poses is not None and self._poses.xpos_end is not None

    def _worlds(self, data, name: str) -> tuple[list[mujoco.MjData], bool]:
        batched = not isinstance(data, mujoco.MjData)
        worlds = list(data) if batched else [data]
        if batched and not worlds:
            raise ValueError(f"{name} must hold at least one MjData")
        for d in worlds:
            self._check_data(d)
        return worlds, batched

    def _check_data(self, data) -> None:
        if not isinstance(data, mujoco.MjData):
            raise TypeError(f"data must be a mujoco.MjData or a sequence of them, got {type(data).__name__}")
        if not same_model(data.model, self.model):
            raise ValueError("data belongs to another model (data.model is not the MjModel this Scene or sensor "
                             "was built with, nor an equal copy of it): make it with mujoco.MjData(model) from that "
                             "model (after unpickling a Scene or sensor, from its .model)")

    def update(self, data: mujoco.MjData | Sequence[mujoco.MjData],
               end: mujoco.MjData | Sequence[mujoco.MjData] | None = None) -> None:
        """Read geom poses (``geom_xpos``, ``geom_xmat``) from one MjData or a sequence (a batch of worlds),
        for the following casts; see :meth:`posed`."""
        self._poses = self.posed(data, end)

    def posed(self, data: mujoco.MjData | Sequence[mujoco.MjData],
              end: mujoco.MjData | Sequence[mujoco.MjData] | None = None, *,
              geomexclude: Sequence[int] = ()) -> Poses:
        """The geoms' state from one MjData or a sequence (a batch of worlds), to pass as ``poses=`` to
        :meth:`cast` / :meth:`cast_frame` (what :meth:`update` stores for them).

        The caller has run ``mj_forward`` or ``mj_kinematics`` on each. With ``end`` (the same worlds at
        a later time), casts take each ray's ``time`` in [0, 1] between the two states: geoms move
        linearly from ``data``'s pose to ``end``'s and turn by slerp (motion distortion).
        geomexclude: geom ids that this state's casts skip (a sensor's exclusion; trusted, not checked).
        """
        worlds, batched = self._worlds(data, "data")
        table = self._table(geomexclude)
        shape = self._shape(table)
        ids = table.ids
        xpos, xmat = _poses(worlds, ids)
        finite = _finite(xpos, xmat)
        xpos_end = quat = quat_end = None
        if end is not None:
            ends, end_batched = self._worlds(end, "end")
            if end_batched != batched or len(ends) != len(worlds):
                raise ValueError(f"end must match data: {'a sequence of ' + str(len(worlds)) if batched else 'one'} "
                                 f"MjData, got {'a sequence of ' + str(len(ends)) if end_batched else 'one'}")
            xpos_end, xmat_end = _poses(ends, ids)
            finite_end = _finite(xpos_end, xmat_end)
            finite = finite_end if finite is None else finite if finite_end is None else finite & finite_end
            quat, quat_end = _warp_quats(xmat), _warp_quats(xmat_end)
        if finite is not None:
            self._warn_nonfinite(ids[~finite.all(axis=0)])
        tree_geom, tree_sphere, node_sphere = self._tree(table, xpos, xpos_end, shape.own, finite)
        state = dict(geom_xpos=xpos, geom_rot=np.swapaxes(xmat, -1, -2), tree_geom=tree_geom, tree_sphere=tree_sphere,
                     node_sphere=node_sphere)
        if end is not None:
            state.update(geom_xpos_end=xpos_end, geom_xquat=quat, geom_xquat_end=quat_end)
        for a in state.values():
            a.setflags(write=False)  # a state's arrays never change: casts bind each once (launch._Slot)
        return Poses(table, len(worlds), batched, xpos, xpos_end, shape.clipped, self._spheres(table, xpos, xpos_end),
                     shape.model, state)

    def _spheres(self, table: "_Table", xpos: np.ndarray, xpos_end: np.ndarray | None) -> tuple | None:
        """What :meth:`_sphere_gaps` reads of a state: None where it needs nothing (no spheres, or the
        textbook method, kept as it is to show its cost)."""
        if not len(table.spheres) or self.method != "stable":
            return None
        centre = xpos[:, table.spheres]
        radius = self.model.geom_size[table.ids[table.spheres], 0]
        radius2 = radius * radius
        if xpos_end is not None:
            radius2 = np.where(np.all(xpos_end[:, table.spheres] == centre, axis=-1), radius2, -np.inf)
        return centre, radius, radius2

    def _shape(self, table: "_Table") -> "_Shape":
        """What the cast needs of the model's geom sizes and triangle sets, rebuilt when they change."""
        self._sets.refresh()
        model, assets, cached = self.model, self._sets.assets(), self._shape_cache.get(table)
        if (cached is not None and cached.assets is assets
                and np.array_equal(cached.geom_size, model.geom_size)
                and np.array_equal(cached.geom_rbound, model.geom_rbound)):
            return cached
        ids = table.ids
        size = model.geom_size[ids]
        own = np.zeros(len(ids))  # the bounding radius of each geom's shape as it is now
        set_radius = self._sets.radii(table.dataid)
        types = model.geom_type[ids]
        for t in table.types:
            of = np.flatnonzero(types == t)
            own[of] = GEOM_TYPES[t].rbound(size[of], set_radius[of])
        # mj_ray skips a geom whose bounding sphere (geom_rbound, when > 0) the ray's line misses (see
        # intersect.within_rbound): a geom grown at run time without its rbound is clipped by it, so it
        # needs the test (cut); a geom inside its rbound passes it wherever it is hit
        rb = model.geom_rbound[ids]
        cut = np.where((rb > 0) & (rb < own), rb, -1.0)
        dev, s, dt = self.device, self._scalar, self._np_dtype
        tables = self._structs.Model()
        tables.nplane = table.nplane
        tables.geom_type, tables.geom_id, tables.geom_table = table.geom_type, table.geom_id, table.geom_table
        tables.geom_bodyid, tables.geom_dataid = table.geom_bodyid, table.geom_dataid
        tables.geom_size = wp.array(size.astype(dt), dtype=wp.types.vector(3, s), device=dev)
        tables.geom_rbound = wp.array(cut.astype(dt), dtype=s, device=dev)
        tables.assets = assets
        shape = self._shape_cache[table] = _Shape(assets, model.geom_size.copy(), model.geom_rbound.copy(), own, tables,
                                                  bool((cut >= 0).any()))
        return shape

    def _warn_nonfinite(self, geoms: np.ndarray) -> None:
        new = [int(g) for g in geoms if int(g) not in self._nonfinite_warned]
        if new:
            self._nonfinite_warned.update(new)
            names = [mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"#{g}" for g in new]
            warn(f"geom(s) {', '.join(names)} have a non-finite pose (geom_xpos / geom_xmat); rays pass through "
                 "them, as in mj_ray")

    def _tree(self, table: _Table, xpos, xpos_end, rbound, finite):
        """The bounded geoms' culling tree, as the kernel's Data holds it: (tree_geom (W, nb) table
        indices in tree order, tree_sphere (W, nb) their bounding spheres, node_sphere (W, 2L) the
        nodes'); a trivial one without culling. The leaf order is made once per table and world
        count (along a Morton curve of the first poses) and the spheres refitted to each state: kept
        while the geoms stand still."""
        nw, k0 = len(xpos), table.nplane
        if not table.cull:
            return table.flat_tree(nw)
        pos = xpos[:, k0:]
        move = None if xpos_end is None else xpos_end[:, k0:] - pos
        key = (rbound, pos, move, finite)  # rbound: _shape's array, the same object while sizes are
        cached = self._tree_cache.get(table)
        fresh = cached is None or len(cached[0]) != nw
        if not fresh and cached[1][0] is rbound and all(
                (a is None and b is None) or (a is not None and b is not None and np.array_equal(a, b))
                for a, b in zip(cached[1][1:], key[1:])):
            return cached[2]
        # a moving geom's path stays inside its bounding sphere at the midpoint, grown by half the move;
        # a geom with a non-finite pose is left out of the tree (radius -inf)
        radius = np.broadcast_to(rbound[k0:], pos.shape[:2])
        centre = pos
        if move is not None:
            radius, centre = radius + np.linalg.norm(move, axis=-1) / 2, pos + move / 2
        if finite is not None:
            ok = finite[:, k0:]
            radius, centre = np.where(ok, radius, -np.inf), np.where(ok[..., None], centre, 0.0)
        order = morton_order(centre) if fresh else cached[0]
        tree = (order + np.int32(k0), *refit_tree(order, centre, radius))
        self._tree_cache[table] = (order, key, tree)
        return tree

    def cast(self, pnt, vec, *, bodyexclude=None, time=None, threads: int | None = None,
             poses: Poses | None = None) -> RayHits:
        """Cast rays ``pnt + x * vec`` (x >= 0) in the world frame; see :class:`RayHits`.

        One world: ``pnt`` (3,) or (N, 3), ``vec`` (N, 3) or (3,) -> (N,) or ().
        A batch of W worlds: ``vec`` (W, N, 3) or (N, 3) shared by every world; ``pnt`` anything that
        broadcasts to (W, N, 3): (3,), (N, 3), (W, 1, 3) or (W, N, 3) -> (W, N).
        bodyexclude: None, or one body id per ray, (N,) ints (-1: none), shared by every world: each
        ray skips that body's geoms, as mj_ray's ``bodyexclude`` (on top of the Scene's own filter).
        time: after ``update(data, end)``, each ray's time between the two states, (N,) in [0, 1],
        shared by every world; required then, and refused otherwise.
        poses: a state from :meth:`posed` instead of the last :meth:`update`'s.
        Coordinates are recentred on each world's first ray origin before casting (in float64), so
        float32 error grows with the distance from the rays, not from the world's origin.
        """
        state = self._state(poses)
        pnt, vec = _as_float_array("pnt", pnt), _as_float_array("vec", vec)
        W = state.nworld
        if state.batched:
            if vec.ndim not in (2, 3) or vec.shape[-1] != 3 or (vec.ndim == 3 and vec.shape[0] != W):
                raise ValueError(f"vec must have shape (N, 3) or ({W}, N, 3) for {W} worlds, got {vec.shape}")
            out_shape = (W, vec.shape[-2])
        else:
            if vec.ndim not in (1, 2) or vec.shape[-1] != 3:
                raise ValueError(f"vec must have shape (N, 3) or (3,), got {vec.shape}")
            out_shape = vec.shape[:-1]
        N = vec.shape[-2] if vec.ndim >= 2 else 1
        try:
            pnt_b = np.broadcast_to(pnt, (W, N, 3) if state.batched else (N, 3) if vec.ndim == 2 else (3,))
        except ValueError:
            raise ValueError(f"pnt of shape {pnt.shape} does not broadcast against vec of shape {vec.shape}") from None
        pnt_b = pnt_b.reshape(W, N, 3)
        # Keep only the distinct origins: one per world, one per ray, or one in all.
        per_ray = pnt_b.strides[1] != 0 and N > 1
        per_world = pnt_b.strides[0] != 0 and W > 1
        origins = pnt_b[: W if per_world else 1, : N if per_ray else 1]
        vec_wstride = N if (state.batched and vec.ndim == 3) else 0
        return self._run(state, origins, per_world, per_ray, vec.reshape(-1, 3), vec_wstride, _IDENTITY, 0, N,
                         out_shape, threads, self._check_ray_bodies(bodyexclude, N),
                         self._check_time(state, time, N))

    def cast_frame(self, pos, xmat, vec, *, bodyexclude=None, time=None, image_width: int | None = None,
                   threads: int | None = None, poses: Poses | None = None) -> RayHits:
        """Cast rays from a frame (a site or camera): origin ``pos``, rotation ``xmat`` (MuJoCo's
        row-major ``site_xmat``/``cam_xmat``: its columns are the frame's axes in the world frame), and
        directions ``vec`` (N, 3) in that frame. The rotation is applied in the kernel; coordinates are
        recentred on ``pos``.

        One world: ``pos`` (3,), ``xmat`` (9,) or (3, 3) -> (N,).
        A batch of W worlds: ``pos`` (W, 3), ``xmat`` (W, 9) or (W, 3, 3) -> (W, N).
        bodyexclude, time, poses: as in :meth:`cast`.
        image_width: the rays are an image's pixels, row-major, this many to a row (N a multiple of it):
        where that is faster (scenes large enough to cull, images under 320 rays wide) the kernel takes
        them in blocks of 8 x 4 pixels instead of runs of 32; the results are the same.
        """
        return self._cast_frame(pos, xmat, vec, bodyexclude, time, image_width, threads, poses)

    def cast_frame_readings(self, pos, xmat, vec, effects, worlds, frame: int, *, bodyexclude=None,
                            image_width: int | None = None, threads: int | None = None,
                            poses: Poses | None = None) -> "Readings":
        """:meth:`cast_frame` with a sensor's per-ray effects (a prepared
        :class:`raysensor.effects.Effects` without BeamDivergence) applied in the cast kernel as each
        ray is written, keyed by ``worlds`` (each world's key index, (W,) ints) and ``frame``: the
        readings :meth:`raysensor.effects.Effects.apply` makes of the same cast, without a second pass.
        ``vec`` must be unit directions (the effects read distances along the unit ray)."""
        if effects.divergence is not None:
            raise ValueError("cast_frame_readings: BeamDivergence picks returns between the cast and the effects")
        keys = np.asarray(worlds, np.int32).reshape(-1)
        return self._cast_frame(pos, xmat, vec, bodyexclude, None, image_width, threads, poses, (effects, keys, frame))

    def cast_frames(self, frames: Sequence[tuple], *, effects: Sequence | None = None, threads: int | None = None,
                    poses: Poses | None = None) -> list["RayHits | Readings"]:
        """Several frames' casts in one world, in one launch (a model's sensors, each step): ``frames``
        holds, per frame, ``(pos, xmat, vec, bodyexclude, image_width)`` as :meth:`cast_frame` takes
        them, with ``bodyexclude`` one body id (-1: none) for all of the frame's rays. Each frame is
        cast about its own origin, so each result is bit for bit its own :meth:`cast_frame`'s.
        ``effects``: per frame None, or ``(Effects, world key, frame counter)`` to apply as
        :meth:`cast_frame_readings` would (that frame's result is then Readings); ``vec`` must then
        be unit directions."""
        state = self._state(poses)
        if state.batched or state.xpos_end is not None:
            raise ValueError("cast_frames: the state must be one MjData's, without a second state (end)")
        if not frames:
            return []
        dt = self._np_dtype
        pos, rot, dirs, bodies, widths = [], [], [], [], []
        for k, frame in enumerate(frames):
            if len(frame) != 5:
                raise ValueError(f"frames[{k}] must be (pos, xmat, vec, bodyexclude, image_width), got {len(frame)} items")
            p, m, v, body, width = frame
            p, m, v = _as_float_array("pos", p), _as_float_array("xmat", m), _as_float_array("vec", v)
            if p.shape != (3,) or m.shape not in ((9,), (3, 3)) or v.ndim != 2 or v.shape[1] != 3:
                raise ValueError(f"frames[{k}]: pos must be (3,), xmat (9,) or (3, 3) and vec (N, 3), got "
                                 f"{p.shape}, {m.shape} and {v.shape}")
            widths.append(_image_blocks(state, width, len(v), f"frames[{k}]: image_width"))
            pos.append(p)
            rot.append(m.reshape(3, 3))
            dirs.append(v)
            bodies.append(-1 if body is None else _check_bodyexclude(self.model, body))
        counts = np.array([len(v) for v in dirs])
        seg_ray = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
        seg_tile = np.concatenate([[0], np.cumsum([tile_count(1, n, w) if n else 0 for n, w in zip(counts, widths)])
                                   ]).astype(np.int32)
        R = int(seg_ray[-1])
        ref = np.stack(pos)
        if not np.all(np.isfinite(ref)):
            raise ValueError("pos must be finite")
        dist, geomid, normal = np.empty(R, dt), np.empty(R, np.int32), np.empty((R, 3), dt)
        ray_body = None if max(bodies) < 0 else np.repeat(np.array(bodies, np.int32), counts)
        flat = np.concatenate(dirs)
        check_threads(threads)
        effects = [None] * len(frames) if effects is None else list(effects)
        if len(effects) != len(frames):
            raise ValueError(f"effects must hold one entry per frame ({len(frames)}), got {len(effects)}")
        for k, e in enumerate(effects):
            if e is not None and (len(e) != 3 or e[0].divergence is not None):
                raise ValueError(f"effects[{k}] must be None or (Effects without BeamDivergence, world key, frame)")
        fused = [e for e in effects if e is not None]
        status = np.empty(R if fused else 0, np.uint8)
        intensity = np.empty(R if any(e[0].intensity for e in fused) else 0, dt)
        if R and self._launch(state, ref, np.zeros((len(ref), 3)), 1, 0, flat, 0, np.stack(rot), 1, ray_body, None,
                              0, 0, dist, geomid, normal, threads, effects if fused else None,
                              status if fused else None, intensity if len(intensity) else None,
                              segments=(seg_tile, seg_ray, np.array(widths, np.int32))):
            _check_directions(flat)
            raise ValueError(f"vec exceeds the {self.precision} range (|vec| must be below ~1e19 in float32); "
                             "use precision='float64'")
        out = []
        for (a, b), e in zip(zip(seg_ray[:-1], seg_ray[1:]), effects):
            hits = RayHits(dist[a:b], geomid[a:b], normal[a:b])
            out.append(hits if e is None else Readings(*hits, status[a:b], intensity[a:b] if e[0].intensity
                                                       else np.empty(0, dt)))
        return out

    def _segment_effects(self, effects: list) -> tuple[dict, tuple]:
        """The cast kernel's Readout fields and compiled-in effects for the frames of a segmented cast,
        each frame's ``(Effects, key, frame)`` or None: the effects of all frames compiled in, each
        frame's own switched on by its mask."""
        present = [e for e in effects if e is not None]
        flags = tuple(any(e[0].flags[k] for e in present) for k in range(len(present[0][0].flags)))
        Params = params_struct(self.precision)
        off = Params()  # mask 0: the frame keeps its bare cast
        params = wp.array([off if e is None else e[0]._params for e in effects], dtype=Params, device=self.device)
        ngeom = self.model.ngeom
        refl = np.concatenate([e[0].reflectivity if e is not None and e[0].intensity else np.zeros(ngeom)
                               for e in effects])
        keys = np.array([0 if e is None else e[1] for e in effects], np.int32)
        frames = np.array([0 if e is None else int(e[2]) % 2**31 for e in effects], np.int32)
        return dict(world=keys, geom_reflectivity=refl, seg_params=params, seg_frame=frames), flags

    def _cast_frame(self, pos, xmat, vec, bodyexclude, time, image_width, threads, poses, readings=None):
        state = self._state(poses)
        pos, vec = _as_float_array("pos", pos), _as_float_array("vec", vec)
        W = state.nworld
        if vec.ndim != 2 or vec.shape[1] != 3:
            raise ValueError(f"vec must have shape (N, 3), got {vec.shape}")
        lead = (W,) if state.batched else ()
        if pos.shape != (*lead, 3):
            raise ValueError(f"pos must have shape {(*lead, 3)}, got {pos.shape}")
        xmat = _as_float_array("xmat", xmat)
        if xmat.shape not in ((*lead, 9), (*lead, 3, 3)):
            raise ValueError(f"xmat must have shape {(*lead, 9)} or {(*lead, 3, 3)}, got {xmat.shape}")
        N = vec.shape[0]
        blocks = _image_blocks(state, image_width, N, "image_width")
        return self._run(state, pos.reshape(-1, 1, 3), True, False, vec, 0, xmat.reshape(-1, 3, 3), 1, N, (*lead, N),
                         threads, self._check_ray_bodies(bodyexclude, N), self._check_time(state, time, N), blocks,
                         readings)

    def _state(self, poses: Poses | None) -> Poses:
        state = self._poses if poses is None else poses
        if state is None:
            raise RuntimeError("call Scene.update(data) before casting")
        if not isinstance(state, Poses) or state.table not in self._tables.values():
            raise TypeError("poses must come from this Scene's posed()")
        return state

    def _check_ray_bodies(self, bodyexclude, nray: int) -> np.ndarray | None:
        if bodyexclude is None:
            return None
        body = np.asarray(bodyexclude)
        if body.shape != (nray,) or not np.issubdtype(body.dtype, np.integer):
            raise ValueError(f"bodyexclude must be None or {nray} int body ids (one per ray), got "
                             f"shape {body.shape} dtype {body.dtype}")
        if body.size and not (body.min() >= -1 and body.max() < self.model.nbody):
            raise ValueError(f"bodyexclude must hold -1 or body ids in [0, {self.model.nbody - 1}]")
        return body.astype(np.int32)

    @staticmethod
    def _check_time(state: Poses, time, nray: int) -> np.ndarray | None:
        moving = state.xpos_end is not None
        if time is None:
            if moving:
                raise ValueError("time is required after update(data, end): one value in [0, 1] per ray")
            return None
        if not moving:
            raise ValueError("time needs two states: call update(data, end) first")
        tau = np.asarray(time, dtype=np.float64)
        if tau.shape != (nray,):
            raise ValueError(f"time must have shape ({nray},), one per ray, got {tau.shape}")
        if not np.all((tau >= 0) & (tau <= 1)):
            raise ValueError("time must lie in [0, 1] (0: data's state, 1: end's)")
        return tau

    def _run(self, state: Poses, origins, per_world: bool, per_ray: bool, dirs, vec_wstride, rot, rot_wstride, nray,
             out_shape, threads, ray_body=None, ray_time=None, image_width: int = 0, readings=None
             ) -> "RayHits | Readings":
        """Launch the kernel; outputs are fresh host arrays shaped ``out_shape``. ``origins`` (Wo, No, 3):
        one per world (``per_world``) or one in all, one per ray (``per_ray``) or one per world.
        ``readings``: (Effects, world keys, frame) to apply in the kernel (then Readings are returned)."""
        check_threads(threads)
        if not np.all(np.isfinite(origins)):  # few: one per world, unless every ray has its own
            raise ValueError("pnt must be finite")
        W = state.nworld
        fx = None if readings is None else readings[0]
        if readings is not None and len(readings[1]) != W:
            raise ValueError(f"worlds must hold one key index per world ({W}), got {len(readings[1])}")
        if nray == 0:
            hits = RayHits(np.empty(out_shape, self._np_dtype), np.empty(out_shape, np.int32),
                           np.empty((*out_shape, 3), self._np_dtype))
            return hits if fx is None else Readings(*hits, np.empty(out_shape, np.uint8),
                                                    np.empty(out_shape if fx.intensity else (*out_shape[:-1], 0)))
        ref = origins[:, 0] if per_world else origins[:1, 0]  # (W, 3) or (1, 3): each world's reference point
        rel = (origins - origins[:, :1]).reshape(-1, 3)  # each world's origins about its first
        R = W * nray
        dt = self._np_dtype
        dist, geomid, normal = np.empty(R, dt), np.empty(R, np.int32), np.empty((R, 3), dt)
        status = None if fx is None else np.empty(R, np.uint8)
        intensity = None if fx is None or not fx.intensity else np.empty(R, dt)
        if R and self._launch(state, ref, rel, origins.shape[1] if per_world else 0, 1 if per_ray else 0, dirs,
                              vec_wstride, rot, rot_wstride, ray_body, ray_time, nray, image_width, dist, geomid,
                              normal, threads, readings, status, intensity):
            # the kernel flagged a bad ray: find it on the host for the message
            _check_directions(dirs)
            raise ValueError(f"vec exceeds the {self.precision} range (|vec| must be below ~1e19 in float32); "
                             "use precision='float64'")
        hits = RayHits(dist.reshape(out_shape), geomid.reshape(out_shape), normal.reshape(*out_shape, 3))
        if fx is None:
            return hits
        return Readings(*hits, status.reshape(out_shape), np.empty((*out_shape[:-1], 0), dt) if intensity is None
                        else intensity.reshape(out_shape))

    def _sphere_gaps(self, state: Poses, ref: np.ndarray) -> np.ndarray | None:
        """Each sphere's gap from its world's reference point to its surface, in float64 (NaN for
        other geoms, and for a sphere that moves between the two states: its centre is then known only
        in the kernel), in the worlds that need them: where float32's rounding of |f|^2 would cost
        |f|^2 - r^2 more than 1e-3 of itself (a planet seen from near its surface); NaN rows for the
        other worlds (cast as they would be alone), or None if no world needs them."""
        if state.spheres is None:
            return None
        centre, radius, radius2 = state.spheres
        offset = centre - ref[:, None]
        reach2 = np.einsum("wki,wki->wk", offset, offset)
        eps = 2.0**-24 if self.precision == "float32" else 2.0**-53
        near = np.abs(reach2 - radius2) < (4e3 * eps) * reach2  # never for a moving sphere (radius2 -inf)
        if not near.any():
            return None
        needed = near.any(axis=1)  # per world
        gap = np.sqrt(reach2) - radius
        gaps = np.full((len(reach2), state.xpos.shape[1]), np.nan)  # NaN: a world cast as without gaps
        gaps[:, state.table.spheres] = np.where(np.isfinite(radius2) & needed[:, None], gap, np.nan)
        return gaps

    def _launch(self, state: Poses, ref, origins, pnt_wstride, pnt_nstride, dirs, vec_wstride, rot, rot_wstride,
                ray_body, ray_time, nray, image_width, dist, geomid, normal, threads, readings=None, status=None,
                intensity=None, segments=None) -> bool:
        """Run the kernel into the given host arrays; True if it found a zero or non-finite ``vec``.
        ``segments``: (seg_tile, seg_ray, seg_width) of a segmented cast of one world's state (see
        :meth:`cast_frames`): the state's geometry is cast once per segment, about its ``ref``."""
        dev, s = self.device, self._scalar
        on_cpu = dev.is_cpu

        def put(a, dtype):  # the kernel writes host memory on the CPU; a GPU's output is copied back
            return a if on_cpu else wp.empty(a.shape[0], dtype, device=dev)

        bad = np.zeros(1, np.int32)
        hosts = dict(dist=dist, geomid=geomid, normal=normal, bad_ray=bad, status=status, intensity=intensity)
        out = dict(dist=put(dist, s), geomid=put(geomid, wp.int32), normal=put(normal, wp.types.vector(3, s)),
                   bad_ray=put(bad, wp.int32))
        if status is not None:
            out["status"] = put(status, wp.uint8)
        if intensity is not None:
            out["intensity"] = put(intensity, s)
        if self._tests is not None:
            out["tests"] = self._tests
        readout, flags = {}, None
        if readings is not None and segments is None:
            readout, flags = readings[0].readout(readings[1], readings[2]), readings[0].flags
        elif readings is not None:
            readout, flags = self._segment_effects(readings)
        gap = self._sphere_gaps(state, ref)
        kernel = state.table.kernel(self, exclude_per_ray=ray_body is not None, moving=ray_time is not None,
                                    clipped=state.clipped, sphere_gap=gap is not None,
                                    effects=flags, segmented=segments is not None)
        ntile = tile_count(1, nray, image_width)
        if len(ref) != state.nworld and segments is None:  # one reference point for all worlds
            ref = np.repeat(ref, state.nworld, axis=0)
        rays = dict(ref=ref, pnt=origins, pnt_wstride=pnt_wstride, pnt_nstride=pnt_nstride, vec=dirs,
                    vec_wstride=vec_wstride, xmat=rot, xmat_wstride=rot_wstride, nray=nray, image_width=image_width,
                    ntile=ntile)
        for name, value in (("bodyexclude", ray_body), ("time", ray_time), ("geom_gap", gap)):
            if value is not None:
                rays[name] = value
        if segments is not None:
            rays["seg_tile"], rays["seg_ray"], rays["seg_width"] = segments
        total = state.nworld * ntile if segments is None else int(segments[0][-1])
        launch_sliced(kernel, total, [state.model, state.data, rays, readout], [out], dev, threads, owner=self)
        if not on_cpu:
            for name, arr in out.items():
                if hosts.get(name) is not None:
                    hosts[name][...] = arr.numpy()
        return bool(bad[0])


_IDENTITY = np.eye(3)[None]


def _image_blocks(state: Poses, image_width, nray: int, what: str) -> int:
    """The kernel's block width for rays that are an image ``image_width`` wide (``what`` names it in
    the error): the width where blocks help, only where the kernel culls and in narrow images (see
    cast.BLOCKS_BELOW_WIDTH), else 0 (runs of rays)."""
    if image_width is not None and (isinstance(image_width, bool) or not isinstance(image_width, (int, np.integer))
                                    or image_width <= 0 or nray % image_width):
        raise ValueError(f"{what} must be None or a positive int dividing the {nray} rays, got {image_width!r}")
    blocks = GEOM_MESH in state.table.types or (state.table.cull and (image_width or 0) < BLOCKS_BELOW_WIDTH)
    return int(image_width or 0) if blocks else 0


def _poses(worlds: list[mujoco.MjData], ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(geom_xpos (W, n, 3), geom_xmat (W, n, 3, 3)) of the geoms ``ids`` in each world."""
    if len(worlds) == 1:
        return worlds[0].geom_xpos[ids][None], worlds[0].geom_xmat[ids].reshape(1, -1, 3, 3)
    return (np.stack([d.geom_xpos[ids] for d in worlds]),
            np.stack([d.geom_xmat[ids] for d in worlds]).reshape(len(worlds), -1, 3, 3))


def _finite(xpos: np.ndarray, xmat: np.ndarray) -> np.ndarray | None:
    """(W, n) which geoms have a finite pose, or None if all have (the common case, told by two sums)."""
    if np.isfinite(xpos.sum()) and np.isfinite(xmat.sum()):
        return None
    return np.isfinite(xpos).all(axis=2) & np.isfinite(xmat).all(axis=(2, 3))


def _warp_quats(xmat: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) -> unit quaternions (..., 4) in Warp's (x, y, z, w) order."""
    flat = xmat.reshape(-1, 9)
    out = np.empty((len(flat), 4))
    for k, m in enumerate(flat):
        mujoco.mju_mat2Quat(out[k], m)  # (w, x, y, z)
    return np.roll(out, -1, axis=1).reshape(*xmat.shape[:-2], 4)


def _check_directions(vec: np.ndarray) -> None:
    """mj_ray aborts the process on |vec| < mjMINVAL: refuse such rays (and NaN/inf) with a
    ValueError naming the first."""
    norm = np.linalg.norm(vec.reshape(-1, 3), axis=1)
    bad = ~(np.isfinite(norm) & (norm >= mujoco.mjMINVAL))
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise ValueError(f"vec must be finite with length >= {mujoco.mjMINVAL}: {int(bad.sum())} ray(s) are not "
                         f"(first at flat index {k}: {vec.reshape(-1, 3)[k].tolist()})")


_RAY_SCENES: "OrderedDict[tuple, Scene]" = OrderedDict()  # see ray
RAY_SCENES_MAX = 8
_RAY_LOCK = threading.Lock()


def ray(model: mujoco.MjModel, data: mujoco.MjData, pnt, vec, geomgroup=None, flg_static: bool = True,
        bodyexclude: int = -1, *, precision: str = "float32", device: str = "cpu") -> RayHits:
    """Vectorised ``mj_ray``: cast rays ``pnt + x * vec`` against the model's geoms.

    ``pnt``: (3,) shared origin or (N, 3); ``vec``: (N, 3), any non-zero length. Distances are in
    units of |vec|. Filters follow mj_ray. The :class:`Scene` for each (model, filters, precision,
    device) is kept between calls (the last ``RAY_SCENES_MAX``; it reads the model as it is at each
    call, as mj_ray does), and each call poses it for ``data`` afresh.
    """
    group = None if geomgroup is None else tuple(_check_geomgroup(geomgroup).tolist())
    key = (id(model), group, flg_static, bodyexclude, precision, device)
    with _RAY_LOCK:
        scene = _RAY_SCENES.pop(key, None)
    if scene is None or scene.model is not model:
        scene = Scene(model, geomgroup, flg_static, bodyexclude, precision=precision, device=device)
    with _RAY_LOCK:
        _RAY_SCENES[key] = scene  # most recent last; a Scene holds its model, so the id stays its own
        while len(_RAY_SCENES) > RAY_SCENES_MAX:
            _RAY_SCENES.popitem(last=False)
    return scene.cast(pnt, vec, poses=scene.posed(data))
