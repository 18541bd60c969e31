"""MjModel -> geometry tables (which geoms a ray can hit); MjData -> poses; casting."""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import mujoco
import numpy as np
import warp as wp

from .assets import TriangleSets
from .guards import RebuildOnLoad, check_threads, warn
from .cast import BLOCKS_BELOW_WIDTH, CULL_ABOVE, METHODS, PRECISIONS, bounding_tree, launch_sliced, ray_kernel, tile_count
from .intersect import GEOM_HFIELD, GEOM_MESH, GEOM_PLANE, GEOM_SPHERE, GEOM_TYPES, geom_funcs, geom_name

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
    try:
        return wp.get_device(device)
    except Exception as err:  # noqa: BLE001 - Warp raises several types for unknown devices
        names = [d.alias for d in wp.get_devices()]
        raise ValueError(f"device must be one of {names}, got {device!r}") from err


def check_precision(precision) -> str:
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


class Poses(NamedTuple):
    """The geoms' state for casting, made by :meth:`Scene.posed` (or :meth:`Scene.update`) from one
    MjData or a batch; immutable, so that several threads can cast with their own."""

    table: "_Table"
    nworld: int
    batched: bool
    xpos: np.ndarray  # (W, n, 3) float64 world-frame centres, table order
    rot: wp.array  # (W, n) rows = local axes
    size: wp.array  # (n,) geom_size as the model has it now
    cut: wp.array  # (n,) geom_rbound where mj_ray's bounding-sphere test can clip the geom, else -1
    box_clip: wp.array  # (n,) 1 where mj_ray's geom_size box test can clip a mesh, else 0
    clipped: bool  # some geom has cut >= 0 or box_clip
    order: wp.array  # (W, nbounded) table indices of the bounded geoms in tree order
    node_pos: np.ndarray  # (W, 2L, 3) float64 tree node centres (world frame)
    node_radius: wp.array  # (W, 2L)
    member_pos: np.ndarray  # (W, nbounded, 3) float64 the bounded geoms' bounding spheres in tree order
    member_radius: wp.array  # (W, nbounded)
    xpos_end: np.ndarray | None  # with two states: (W, n, 3)
    quat: wp.array | None  # with two states: (W, n) orientations at each state
    quat_end: wp.array | None
    assets: object  # the kernel's triangle sets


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
        self.cull = self.nbounded > CULL_ABOVE
        dev = scene.device
        self.geom_type_host = types[self.ids]
        self.geom_type = wp.array(self.geom_type_host.astype(np.int32), dtype=wp.int32, device=dev)
        self.geom_id = wp.array(self.ids, dtype=wp.int32, device=dev)
        index = np.zeros(max(model.ngeom, 1), np.int32)
        index[self.ids] = np.arange(len(self.ids))
        self.table_index = wp.array(index, dtype=wp.int32, device=dev)
        self.geom_body = wp.array(model.geom_bodyid[self.ids].astype(np.int32), dtype=wp.int32, device=dev)
        self.geom_dataid = wp.array(self.dataid, dtype=wp.int32, device=dev)
        self._kernels: dict[tuple, wp.Kernel] = {}  # loaded variants (see ray_kernel)

    def kernel(self, scene: "Scene", exclude_per_ray: bool = False, moving: bool = False,
               clipped: bool = False, sphere_gap: bool = False) -> wp.Kernel:
        key = (self.cull, scene._tests is not None, exclude_per_ray, moving, clipped, sphere_gap)
        kernel = self._kernels.get(key)
        if kernel is None:
            kernel = ray_kernel(scene.precision, self.types or (GEOM_PLANE,), scene.method, cull=self.cull,
                                count_tests=key[1], exclude_per_ray=exclude_per_ray, moving=moving, clipped=clipped,
                                sphere_gap=sphere_gap)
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
    it accepts only MjData made from its own model (``data.model is scene.model``).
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
        self._sets = TriangleSets(model, geom_funcs(self._scalar).assets, self._scalar, self.device)
        self._tables: dict[bytes, _Table] = {}
        self._tests = None  # the benchmark's per-tile test counts (see bench.tests_per_ray)
        self._tree_cache = None  # (key, tree): the culling tree and the poses it was built for
        self._nonfinite_warned: set[int] = set()
        self._arrays: dict[str, tuple[np.ndarray, wp.array]] = {}  # see _frozen
        table = self._table()
        if table.skipped:
            what = ", ".join(f"{n} {t}" for t, n in table.skipped.items())
            msg = f"raysensor does not cast against {what} geom(s) that mj_ray would hit; skipping them"
            if strict:
                raise ValueError(msg)
            warn(msg)
        table.kernel(self)

        dev, s = self.device, self._scalar
        # placeholders for inputs a kernel variant does not read
        self._no_body = wp.zeros(1, dtype=wp.int32, device=dev)
        self._no_quat = wp.zeros((1, 1), dtype=wp.types.quaternion(s), device=dev)
        self._no_time = wp.zeros(1, dtype=s, device=dev)
        self._no_tests = wp.empty(0, dtype=wp.int32, device=dev)
        self._poses: Poses | None = None

    def _table(self) -> _Table:
        """The table for the model's visibility and groups as they are now."""
        mask = geom_mask(self.model, self.geomgroup, self.flg_static, self.bodyexclude)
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
        return 0 if self._poses is None else self._poses.nworld

    @property
    def batched(self) -> bool:
        return self._poses is not None and self._poses.batched

    @property
    def moving(self) -> bool:
        return self._poses is not None and self._poses.quat is not None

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
        if data.model is not self.model:
            raise ValueError("data belongs to another model (data.model is not the MjModel this Scene or sensor "
                             "was built with): make it with mujoco.MjData(model) from that model (after unpickling "
                             "a Scene or sensor, from its .model)")

    def update(self, data: mujoco.MjData | Sequence[mujoco.MjData],
               end: mujoco.MjData | Sequence[mujoco.MjData] | None = None) -> None:
        """Read geom poses (``geom_xpos``, ``geom_xmat``) from one MjData or a sequence (a batch of worlds),
        for the following casts; see :meth:`posed`."""
        self._poses = self.posed(data, end)

    def posed(self, data: mujoco.MjData | Sequence[mujoco.MjData],
              end: mujoco.MjData | Sequence[mujoco.MjData] | None = None) -> Poses:
        """The geoms' state from one MjData or a sequence (a batch of worlds), to pass as ``poses=`` to
        :meth:`cast` / :meth:`cast_frame` (what :meth:`update` stores for them).

        The caller has run ``mj_forward`` or ``mj_kinematics`` on each. With ``end`` (the same worlds at
        a later time), casts take each ray's ``time`` in [0, 1] between the two states: geoms move
        linearly from ``data``'s pose to ``end``'s and turn by slerp (motion distortion).
        """
        worlds, batched = self._worlds(data, "data")
        table = self._table()
        self._sets.refresh()
        ids = table.ids
        xpos, xmat = _poses(worlds, ids)
        xpos_end = xmat_end = None
        if end is not None:
            ends, end_batched = self._worlds(end, "end")
            if end_batched != batched or len(ends) != len(worlds):
                raise ValueError(f"end must match data: {'a sequence of ' + str(len(worlds)) if batched else 'one'} "
                                 f"MjData, got {'a sequence of ' + str(len(ends)) if end_batched else 'one'}")
            xpos_end, xmat_end = _poses(ends, ids)
        finite = np.isfinite(xpos).all(axis=2) & np.isfinite(xmat).all(axis=(2, 3))
        if end is not None:
            finite &= np.isfinite(xpos_end).all(axis=2) & np.isfinite(xmat_end).all(axis=(2, 3))
        if not finite.all():
            self._warn_nonfinite(ids[~finite.all(axis=0)])
        size = self.model.geom_size[ids]
        own = np.zeros(len(ids))  # the bounding radius of each geom's shape as it is now
        set_radius = self._sets.radii(table.dataid)
        types = self.model.geom_type[ids]
        for t in table.types:
            of = np.flatnonzero(types == t)
            own[of] = GEOM_TYPES[t].rbound(size[of], set_radius[of])
        # mj_ray skips a geom whose bounding sphere (geom_rbound, when > 0) the ray's line misses (see
        # intersect.within_rbound): a geom grown at run time without its rbound is clipped by it, so it
        # needs the test (cut); a geom inside its rbound passes it wherever it is hit
        rb = self.model.geom_rbound[ids]
        cut = np.where((rb > 0) & (rb < own), rb, -1.0)
        # and tests a mesh against the box of half-sizes geom_size, which holds it unless a size changed
        meshes = types == GEOM_MESH
        box_clip = meshes & (np.any(self._sets.extents(table.dataid) > size, axis=1) | np.any(size <= 0, axis=1))
        # culling bounds the geom's own extent: a clipped geom is hit where it sticks out of rbound too
        order, node_pos, node_radius, member_pos, member_radius = self._tree(table, xpos, xpos_end, own, finite)
        s = self._scalar
        dev = self.device
        quat = quat_end = None
        if end is not None:
            qtype = wp.types.quaternion(s)
            quat = wp.array(_warp_quats(xmat).astype(self._np_dtype), dtype=qtype, device=dev)
            quat_end = wp.array(_warp_quats(xmat_end).astype(self._np_dtype), dtype=qtype, device=dev)
        frozen = self._frozen
        return Poses(
            table, len(worlds), batched, xpos, frozen("rot", np.swapaxes(xmat, -1, -2), wp.types.matrix((3, 3), s)),
            frozen("size", size, wp.types.vector(3, s)), frozen("cut", cut, s),
            frozen("box_clip", box_clip.astype(np.int32), wp.int32), bool((cut >= 0).any() or box_clip.any()),
            frozen("order", order, wp.int32), node_pos, frozen("node_radius", node_radius, s), member_pos,
            frozen("member_radius", member_radius, s), xpos_end, quat, quat_end, self._sets.assets())

    def _frozen(self, name: str, values: np.ndarray, dtype) -> wp.array:
        """A device array holding ``values``: the previous update's for ``name`` if they are unchanged
        (a still scene, a model nobody edited), else a new one. Arrays are never written after they
        are made, so states made by different threads can share them."""
        values = np.asarray(values, dtype=np.int32 if dtype == wp.int32 else self._np_dtype)
        cached = self._arrays.get(name)
        if cached is not None and cached[0].shape == values.shape and np.array_equal(cached[0], values):
            return cached[1]
        arr = wp.array(values, dtype=dtype, device=self.device)
        self._arrays[name] = values, arr
        return arr

    def _warn_nonfinite(self, geoms: np.ndarray) -> None:
        new = [int(g) for g in geoms if int(g) not in self._nonfinite_warned]
        if new:
            self._nonfinite_warned.update(new)
            names = [mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"#{g}" for g in new]
            warn(f"geom(s) {', '.join(names)} have a non-finite pose (geom_xpos / geom_xmat); rays pass through "
                 "them, as in mj_ray")

    def _tree(self, table: _Table, xpos, xpos_end, rbound, finite):
        """The bounded geoms' culling tree (cached while they stand still): (order (W, nb) of table
        indices, node centres (W, 2L, 3), node radii (W, 2L), and the geoms' own bounding spheres in
        that order, centres (W, nb, 3) and radii (W, nb)); a trivial one without culling."""
        nw, nb, k0 = len(xpos), table.nbounded, table.nplane
        if not table.cull:
            return (np.ascontiguousarray(np.broadcast_to(np.arange(k0, k0 + nb, dtype=np.int32), (nw, nb))),
                    np.zeros((nw, 2, 3)), np.full((nw, 2), -1.0), np.zeros((nw, 0, 3)), np.zeros((nw, 0)))
        pos = xpos[:, k0:]
        move = np.zeros_like(pos) if xpos_end is None else xpos_end[:, k0:] - pos
        key = (table, np.stack([pos, move]), rbound[k0:], finite)
        cached = self._tree_cache
        if cached is not None and cached[0][0] is key[0] and all(np.array_equal(a, b) for a, b in
                                                                   zip(cached[0][1:], key[1:])):
            return cached[1]
        # a moving geom's path stays inside its bounding sphere at the midpoint, grown by half the move;
        # a geom with a non-finite pose is left out of the tree (radius -inf: an empty slot)
        ok = finite[:, k0:]
        radius = np.where(ok, rbound[k0:] + np.linalg.norm(move, axis=-1) / 2, -np.inf)
        centre = np.where(ok[..., None], pos + move / 2, 0.0)
        order, node_pos, node_radius = bounding_tree(centre, radius)
        tree = ((order + k0).astype(np.int32), node_pos, node_radius,
                np.take_along_axis(centre, order[..., None], axis=1), np.take_along_axis(radius, order, axis=1))
        self._tree_cache = (key, tree)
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
        if image_width is not None and (isinstance(image_width, bool) or not isinstance(image_width, (int, np.integer))
                                        or image_width <= 0 or N % image_width):
            raise ValueError(f"image_width must be None or a positive int dividing the {N} rays, got {image_width!r}")
        # blocks help only where the kernel culls, and only in narrow images (see cast.BLOCKS_BELOW_WIDTH)
        blocks = int(image_width or 0) if state.table.cull and (image_width or 0) < BLOCKS_BELOW_WIDTH else 0
        return self._run(state, pos.reshape(-1, 1, 3), True, False, vec, 0, xmat.reshape(-1, 3, 3), 1, N, (*lead, N),
                         threads, self._check_ray_bodies(bodyexclude, N), self._check_time(state, time, N), blocks)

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
        moving = state.quat is not None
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
             out_shape, threads, ray_body=None, ray_time=None, image_width: int = 0) -> RayHits:
        """Launch the kernel; outputs are fresh host arrays shaped ``out_shape``. ``origins`` (Wo, No, 3):
        one per world (``per_world``) or one in all, one per ray (``per_ray``) or one per world."""
        check_threads(threads)
        if not np.all(np.isfinite(origins)):  # few: one per world, unless every ray has its own
            raise ValueError("pnt must be finite")
        W = state.nworld
        if nray == 0:
            return RayHits(np.empty(out_shape, self._np_dtype), np.empty(out_shape, np.int32),
                           np.empty((*out_shape, 3), self._np_dtype))
        ref = np.broadcast_to(origins[:, 0], (W, 3)) if per_world else np.broadcast_to(origins[0, 0], (W, 3))
        rel = (origins - origins[:, :1]).reshape(-1, 3)  # each world's origins about its first
        R = W * nray
        dt = self._np_dtype
        dist, geomid, normal = np.empty(R, dt), np.empty(R, np.int32), np.empty((R, 3), dt)
        if R and self._launch(state, ref, rel, origins.shape[1] if per_world else 0, 1 if per_ray else 0, dirs,
                              vec_wstride, rot, rot_wstride, ray_body, ray_time, nray, image_width, dist, geomid,
                              normal, threads):
            # the kernel flagged a bad ray: find it on the host for the message
            _check_directions(dirs)
            raise ValueError(f"vec exceeds the {self.precision} range (|vec| must be below ~1e19 in float32); "
                             "use precision='float64'")
        return RayHits(dist.reshape(out_shape), geomid.reshape(out_shape), normal.reshape(*out_shape, 3))

    def _sphere_gaps(self, state: Poses, ref: np.ndarray, moving: bool) -> tuple[np.ndarray, bool]:
        """Each sphere's gap from its world's reference point to its surface, in float64 (NaN for
        other geoms, and for a sphere that moves between the two states: its centre is then known only
        in the kernel), and whether the cast needs them: where float32's rounding of |f|^2 would cost
        |f|^2 - r^2 more than 1e-3 of itself (a planet seen from near its surface)."""
        table = state.table
        still = (table.geom_type_host == GEOM_SPHERE)[None]
        if moving:
            still = still & np.all(state.xpos_end == state.xpos, axis=-1)
        reach = np.linalg.norm(state.xpos - ref[:, None], axis=-1)
        radius = self.model.geom_size[table.ids, 0]
        gap = np.where(still, reach - radius, np.nan)
        if self.method != "stable":  # the textbook quadratic is kept as it is, to show its cost
            return gap, False
        eps = 2.0**-24 if self.precision == "float32" else 2.0**-53
        with np.errstate(invalid="ignore"):
            needed = still & (4 * eps * reach**2 > 1e-3 * np.abs(gap * (2 * radius + gap)))
        return gap, bool(np.any(needed))

    def _launch(self, state: Poses, ref, origins, pnt_wstride, pnt_nstride, dirs, vec_wstride, rot, rot_wstride,
                ray_body, ray_time, nray, image_width, dist, geomid, normal, threads) -> bool:
        """Run the kernel into the given host arrays; True if it found a zero or non-finite ``vec``."""
        dev, s, dt = self.device, self._scalar, self._np_dtype
        vec3 = wp.types.vector(3, s)
        on_cpu = dev.is_cpu

        def out(a, dtype):
            return wp.array(a, dtype=dtype, device=dev, copy=False) if on_cpu else wp.empty(a.shape[0], dtype, device=dev)

        def arg(a, dtype):
            return wp.array(np.ascontiguousarray(a, dt), dtype=dtype, device=dev, copy=not on_cpu)

        def recentred(xpos):  # world-frame centres about each world's reference point, then rounded
            return arg(xpos - ref[:, None], vec3)

        table = state.table
        bad = wp.zeros(1, dtype=wp.int32, device=dev)
        outs = [out(dist, s), out(geomid, wp.int32), out(normal, vec3), bad,
                self._no_tests if self._tests is None else self._tests]
        bodies = self._no_body if ray_body is None else wp.array(ray_body, dtype=wp.int32, device=dev)
        geom_pos = recentred(state.xpos)
        gap, sphere_gap = self._sphere_gaps(state, ref, ray_time is not None)
        kernel = table.kernel(self, exclude_per_ray=ray_body is not None, moving=ray_time is not None,
                              clipped=state.clipped, sphere_gap=sphere_gap)
        if ray_time is None:
            moving = [geom_pos, self._no_quat, self._no_quat, self._no_time]
        else:
            moving = [recentred(state.xpos_end), state.quat, state.quat_end, arg(ray_time, s)]
        inputs = [table.geom_type, table.geom_id, table.table_index, table.geom_body, table.geom_dataid, state.size,
                  state.cut, state.box_clip, table.nplane, geom_pos, arg(gap, s), state.rot, *moving[:3], state.order,
                  recentred(state.member_pos), state.member_radius, recentred(state.node_pos), state.node_radius,
                  state.assets, moving[3], arg(origins, vec3), pnt_wstride, pnt_nstride, arg(dirs, vec3), vec_wstride,
                  arg(rot, wp.types.matrix((3, 3), s)), rot_wstride, bodies, nray, image_width]
        ntile = tile_count(1, nray, image_width)
        launch_sliced(kernel, state.nworld * ntile, [*inputs, ntile], outs, dev, threads)
        if not on_cpu:
            for host, arr in zip((dist, geomid, normal), outs):
                host[...] = arr.numpy()
        return bool(bad.numpy()[0])


_IDENTITY = np.eye(3)[None]


def _poses(worlds: list[mujoco.MjData], ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(geom_xpos (W, n, 3), geom_xmat (W, n, 3, 3)) of the geoms ``ids`` in each world."""
    return (np.stack([d.geom_xpos[ids] for d in worlds]),
            np.stack([d.geom_xmat[ids] for d in worlds]).reshape(len(worlds), -1, 3, 3))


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


def ray(model: mujoco.MjModel, data: mujoco.MjData, pnt, vec, geomgroup=None, flg_static: bool = True,
        bodyexclude: int = -1, *, precision: str = "float32", device: str = "cpu") -> RayHits:
    """Vectorised ``mj_ray``: cast rays ``pnt + x * vec`` against the model's geoms.

    ``pnt``: (3,) shared origin or (N, 3); ``vec``: (N, 3), any non-zero length. Distances are in
    units of |vec|. Filters follow mj_ray. For repeated casts, build a :class:`Scene` once instead.
    """
    scene = Scene(model, geomgroup, flg_static, bodyexclude, precision=precision, device=device)
    scene.update(data)
    return scene.cast(pnt, vec)
