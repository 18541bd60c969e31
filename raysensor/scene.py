"""MjModel -> geometry tables (which geoms a ray can hit); MjData -> poses; casting."""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import mujoco
import numpy as np
import warp as wp

from .guards import RebuildOnLoad, check_threads, warn
from .cast import BLOCKS_BELOW_WIDTH, CULL_ABOVE, METHODS, PRECISIONS, launch_sliced, sphere_tree, ray_kernel, tile_count

GEOM_SPHERE = int(mujoco.mjtGeom.mjGEOM_SPHERE)
GEOM_PLANE = int(mujoco.mjtGeom.mjGEOM_PLANE)
NGROUP = mujoco.mjNGROUP  # 6


class RayHits(NamedTuple):
    """Result of a cast, shaped like the rays (the last axis of ``vec`` dropped).

    dist: distance in units of |vec| (as mj_ray), -1 on a miss.
    geomid: int32 geom id, -1 on a miss.
    normal: unit world-frame normal at the hit (sphere: centre to hit point; plane: local +z),
      zeros on a miss.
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
    count = {mujoco.mjtObj.mjOBJ_CAMERA: model.ncam, mujoco.mjtObj.mjOBJ_SITE: model.nsite}[objtype]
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


class Scene(RebuildOnLoad):
    """The sphere and plane geoms of a model that rays can hit, with poses for one or many worlds.

    Build once per model and filter set; call :meth:`update` each step, then :meth:`cast` as often
    as needed. The filters (``geomgroup``, ``flg_static``, ``bodyexclude``) and the geoms' visibility
    (rgba / material alpha) are read from the model here, once, with mj_ray's rules.

    Geoms of other types are not cast against: a warning names how many of each type are skipped,
    and ``strict=True`` raises ``ValueError`` instead.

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

        mask = geom_mask(model, self.geomgroup, self.flg_static, self.bodyexclude)
        types = model.geom_type
        self.sphere_ids = np.flatnonzero(mask & (types == GEOM_SPHERE)).astype(np.int32)
        self.plane_ids = np.flatnonzero(mask & (types == GEOM_PLANE)).astype(np.int32)
        skipped = mask & (types != GEOM_SPHERE) & (types != GEOM_PLANE)
        self.skipped = {mujoco.mjtGeom(t).name.removeprefix("mjGEOM_").lower(): int(n)
                        for t, n in zip(*np.unique(types[skipped], return_counts=True))}
        if self.skipped:
            what = ", ".join(f"{n} {t}" for t, n in self.skipped.items())
            msg = f"raysensor casts against spheres and planes only; skipping {what} geom(s) that mj_ray would hit"
            if strict:
                raise ValueError(msg)
            warn(msg)

        self._scalar, self._np_dtype = PRECISIONS[self.precision]
        self._cull = self.nsphere > CULL_ABOVE
        self._kernel = ray_kernel(self.precision, self.nsphere > 0, self.nplane > 0, method, cull=self._cull)
        # load before any threaded launch, so it is built once (a CPU launch uses block_dim 1)
        self._kernel.module.load(self.device, 1 if self.device.is_cpu else None)

        dev, s = self.device, self._scalar
        self._plane_size = wp.array(model.geom_size[self.plane_ids, :2], dtype=wp.types.vector(2, s), device=dev)
        self._plane_geomid = wp.array(self.plane_ids, dtype=wp.int32, device=dev)
        self._plane_body = wp.array(model.geom_bodyid[self.plane_ids], dtype=wp.int32, device=dev)
        self._buffers: dict[str, tuple[np.ndarray, wp.array]] = {}  # per-step poses (see _put)
        self._tree_key = self._tree = None  # the culling tree and the sphere poses it was built for
        # placeholders for inputs a kernel variant does not read: the tree (without culling), the
        # per-ray bodies (without per-ray exclusion), the second state (still scenes), test counts
        self._node_pos = wp.zeros((1, 2), dtype=wp.types.vector(3, s), device=dev)
        self._node_radius = wp.zeros((1, 2), dtype=s, device=dev)
        self._no_body = wp.zeros(1, dtype=wp.int32, device=dev)
        self._no_quat = wp.zeros((1, 1), dtype=wp.types.quaternion(s), device=dev)
        self._no_time = wp.zeros(1, dtype=s, device=dev)
        self._tests = wp.empty(0, dtype=wp.int32, device=dev)
        self.nworld = 0
        self.batched = False
        self.moving = False

    def _put(self, name: str, values: np.ndarray, dtype) -> wp.array:
        """Device array ``name`` holding ``values``; on the CPU a persistent buffer is refilled in place."""
        if not self.device.is_cpu:
            return wp.array(values, dtype=dtype, device=self.device)
        host, arr = self._buffers.get(name, (None, None))
        if host is None or host.shape != values.shape:
            inner = len(getattr(dtype, "_shape_", ()))  # 1 for vectors, 2 for matrices
            arr = wp.empty(values.shape[: values.ndim - inner], dtype=dtype, device=self.device)
            host = arr.numpy()  # a view on the CPU
            self._buffers[name] = host, arr
        host[...] = values
        return arr

    @property
    def nsphere(self) -> int:
        return len(self.sphere_ids)

    @property
    def nplane(self) -> int:
        return len(self.plane_ids)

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
        """Read geom poses (``geom_xpos``, ``geom_xmat``) from one MjData or a sequence (a batch of worlds).

        The caller has run ``mj_forward`` or ``mj_kinematics`` on each. With ``end`` (the same worlds at
        a later time), casts take each ray's ``time`` in [0, 1] between the two states: geoms move
        linearly from ``data``'s pose to ``end``'s, planes turn by slerp (motion distortion).
        """
        worlds, batched = self._worlds(data, "data")
        xpos, xmat = _poses(worlds)
        if end is not None:
            ends, end_batched = self._worlds(end, "end")
            if end_batched != batched or len(ends) != len(worlds):
                raise ValueError(f"end must match data: {'a sequence of ' + str(len(worlds)) if batched else 'one'} "
                                 f"MjData, got {'a sequence of ' + str(len(ends)) if end_batched else 'one'}")
            xpos_end, xmat_end = _poses(ends)
        s = self._scalar
        vec3, mat33 = wp.types.vector(3, s), wp.types.matrix((3, 3), s)
        sp, pl = self.sphere_ids, self.plane_ids
        radius = self.model.geom_size[sp, 0]
        if self._cull:  # a moving sphere's path stays inside the sphere at its midpoint, grown by half the move
            move = xpos_end[:, sp] - xpos[:, sp] if end is not None else np.zeros((len(worlds), len(sp), 3))
            key = np.stack([xpos[:, sp], move])
            if self._tree_key is None or not np.array_equal(key, self._tree_key):  # else: nothing moved
                self._tree = sphere_tree(xpos[:, sp] + move / 2, radius + np.linalg.norm(move, axis=-1) / 2)
                self._tree_key = key
            order, node_pos, node_radius = self._tree
        else:  # the kernel loops over every sphere and reads no tree
            order, node_pos, node_radius = np.broadcast_to(np.arange(len(sp)), (len(worlds), len(sp))), None, None
        self._sphere_pos = self._put("sphere_pos", np.take_along_axis(xpos[:, sp], order[..., None], 1), vec3)
        self._sphere_radius = self._put("sphere_radius", radius[order], s)
        self._sphere_geomid = self._put("sphere_geomid", sp[order], wp.int32)
        self._sphere_body = self._put("sphere_body", self.model.geom_bodyid[sp][order], wp.int32)
        if self._cull:
            self._node_pos = self._put("node_pos", node_pos, vec3)
            self._node_radius = self._put("node_radius", node_radius, s)
        self._plane_pos = self._put("plane_pos", xpos[:, pl], vec3)
        # geom_xmat's columns are the local axes; store them as rows
        self._plane_axes = self._put("plane_axes", np.swapaxes(xmat[:, pl], -1, -2), mat33)
        self.moving = end is not None
        if self.moving:
            quat = wp.types.quaternion(s)
            self._sphere_pos_end = self._put("sphere_pos_end", np.take_along_axis(xpos_end[:, sp], order[..., None], 1),
                                             vec3)
            self._plane_pos_end = self._put("plane_pos_end", xpos_end[:, pl], vec3)
            self._plane_quat = self._put("plane_quat", _warp_quats(xmat[:, pl]), quat)
            self._plane_quat_end = self._put("plane_quat_end", _warp_quats(xmat_end[:, pl]), quat)
        self.nworld = len(worlds)
        self.batched = batched

    def cast(self, pnt, vec, *, bodyexclude=None, time=None, threads: int | None = None) -> RayHits:
        """Cast rays ``pnt + x * vec`` (x >= 0) in the world frame; see :class:`RayHits`.

        One world: ``pnt`` (3,) or (N, 3), ``vec`` (N, 3) or (3,) -> (N,) or ().
        A batch of W worlds: ``vec`` (W, N, 3) or (N, 3) shared by every world; ``pnt`` anything that
        broadcasts to (W, N, 3): (3,), (N, 3), (W, 1, 3) or (W, N, 3) -> (W, N).
        bodyexclude: None, or one body id per ray, (N,) ints (-1: none), shared by every world: each
        ray skips that body's geoms, as mj_ray's ``bodyexclude`` (on top of the Scene's own filter).
        time: after ``update(data, end)``, each ray's time between the two states, (N,) in [0, 1],
        shared by every world; required then, and refused otherwise.
        float32 and float64 inputs are read without a copy where the precision matches.
        """
        pnt, vec = self._check_rays(pnt, vec)
        W = self.nworld
        if self.batched:
            if vec.ndim not in (2, 3) or vec.shape[-1] != 3 or (vec.ndim == 3 and vec.shape[0] != W):
                raise ValueError(f"vec must have shape (N, 3) or ({W}, N, 3) for {W} worlds, got {vec.shape}")
            out_shape = (W, vec.shape[-2])
        else:
            if vec.ndim not in (1, 2) or vec.shape[-1] != 3:
                raise ValueError(f"vec must have shape (N, 3) or (3,), got {vec.shape}")
            out_shape = vec.shape[:-1]
        N = vec.shape[-2] if vec.ndim >= 2 else 1
        try:
            pnt_b = np.broadcast_to(pnt, (W, N, 3) if self.batched else (N, 3) if vec.ndim == 2 else (3,))
        except ValueError:
            raise ValueError(f"pnt of shape {pnt.shape} does not broadcast against vec of shape {vec.shape}") from None
        pnt_b = pnt_b.reshape(W, N, 3)
        # Keep only the distinct origins: one per world, one per ray, or one in all.
        per_ray = pnt_b.strides[1] != 0 and N > 1
        per_world = pnt_b.strides[0] != 0 and W > 1
        origins = pnt_b[: W if per_world else 1, : N if per_ray else 1]
        vec_wstride = N if (self.batched and vec.ndim == 3) else 0
        return self._run(origins.reshape(-1, 3), origins.shape[1] if per_world else 0, 1 if per_ray else 0,
                         vec.reshape(-1, 3), vec_wstride, _IDENTITY, 0, N, out_shape, threads,
                         self._check_ray_bodies(bodyexclude, N), self._check_time(time, N))

    def cast_frame(self, pos, xmat, vec, *, bodyexclude=None, time=None, image_width: int | None = None,
                   threads: int | None = None) -> RayHits:
        """Cast rays from a frame (a site or camera): origin ``pos``, rotation ``xmat`` (MuJoCo's
        row-major ``site_xmat``/``cam_xmat``: its columns are the frame's axes in the world frame), and
        directions ``vec`` (N, 3) in that frame. The rotation is applied in the kernel.

        One world: ``pos`` (3,), ``xmat`` (9,) or (3, 3) -> (N,).
        A batch of W worlds: ``pos`` (W, 3), ``xmat`` (W, 9) or (W, 3, 3) -> (W, N).
        bodyexclude, time: as in :meth:`cast`.
        image_width: the rays are an image's pixels, row-major, this many to a row (N a multiple of it):
        where that is faster (scenes large enough to cull, images under 320 rays wide) the kernel takes
        them in blocks of 8 x 4 pixels instead of runs of 32; the results are the same.
        """
        pos, vec = self._check_rays(pos, vec)
        W = self.nworld
        if vec.ndim != 2 or vec.shape[1] != 3:
            raise ValueError(f"vec must have shape (N, 3), got {vec.shape}")
        lead = (W,) if self.batched else ()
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
        blocks = int(image_width or 0) if self._cull and (image_width or 0) < BLOCKS_BELOW_WIDTH else 0
        return self._run(pos.reshape(-1, 3), 1, 0, vec, 0, xmat.reshape(-1, 3, 3), 1, N, (*lead, N), threads,
                         self._check_ray_bodies(bodyexclude, N), self._check_time(time, N), blocks)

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

    def _check_time(self, time, nray: int) -> np.ndarray | None:
        if time is None:
            if self.moving:
                raise ValueError("time is required after update(data, end): one value in [0, 1] per ray")
            return None
        if not self.moving:
            raise ValueError("time needs two states: call update(data, end) first")
        tau = np.asarray(time, dtype=np.float64)
        if tau.shape != (nray,):
            raise ValueError(f"time must have shape ({nray},), one per ray, got {tau.shape}")
        if not np.all((tau >= 0) & (tau <= 1)):
            raise ValueError("time must lie in [0, 1] (0: data's state, 1: end's)")
        return tau

    def _check_rays(self, pnt, vec) -> tuple[np.ndarray, np.ndarray]:
        if self.nworld == 0:
            raise RuntimeError("call Scene.update(data) before casting")
        return _as_float_array("pnt", pnt), _as_float_array("vec", vec)

    def _run(self, origins, pnt_wstride, pnt_nstride, dirs, vec_wstride, rot, rot_wstride, nray, out_shape,
             threads, ray_body=None, ray_time=None, image_width: int = 0) -> RayHits:
        """Launch the kernel; outputs are fresh host arrays shaped ``out_shape``."""
        check_threads(threads)
        if not np.all(np.isfinite(origins)):  # few: one per world, unless every ray has its own
            raise ValueError("pnt must be finite")
        R = self.nworld * nray
        dt = self._np_dtype
        dist, geomid, normal = np.empty(R, dt), np.empty(R, np.int32), np.empty((R, 3), dt)
        if R and self._launch(origins, pnt_wstride, pnt_nstride, dirs, vec_wstride, rot, rot_wstride, ray_body,
                              ray_time, nray, image_width, dist, geomid, normal, threads):
            # the kernel flagged a bad ray: find it on the host for the message
            _check_directions(dirs)
            raise ValueError(f"vec exceeds the {self.precision} range (|vec| must be below ~1e19 in float32); "
                             "use precision='float64'")
        return RayHits(dist.reshape(out_shape), geomid.reshape(out_shape), normal.reshape(*out_shape, 3))

    def _launch(self, origins, pnt_wstride, pnt_nstride, dirs, vec_wstride, rot, rot_wstride, ray_body, ray_time,
                nray, image_width, dist, geomid, normal, threads) -> bool:
        """Run the kernel into the given host arrays; True if it found a zero or non-finite ``vec``."""
        dev, s, dt = self.device, self._scalar, self._np_dtype
        vec3 = wp.types.vector(3, s)
        on_cpu = dev.is_cpu

        def out(a, dtype):
            return wp.array(a, dtype=dtype, device=dev, copy=False) if on_cpu else wp.empty(a.shape[0], dtype, device=dev)

        def arg(a, dtype):
            return wp.array(np.ascontiguousarray(a, dt), dtype=dtype, device=dev, copy=not on_cpu)

        bad = wp.zeros(1, dtype=wp.int32, device=dev)
        outs = [out(dist, s), out(geomid, wp.int32), out(normal, vec3), bad, self._tests]
        kernel = self._kernel
        if ray_body is not None or ray_time is not None:  # a variant, built once on first use
            kernel = ray_kernel(self.precision, self.nsphere > 0, self.nplane > 0, self.method, cull=self._cull,
                                exclude_per_ray=ray_body is not None, moving=ray_time is not None)
            kernel.module.load(dev, 1 if on_cpu else None)
        bodies = self._no_body if ray_body is None else wp.array(ray_body, dtype=wp.int32, device=dev)
        if ray_time is None:
            moving = [self._sphere_pos, self._plane_pos, self._no_quat, self._no_quat, self._no_time]
        else:
            moving = [self._sphere_pos_end, self._plane_pos_end, self._plane_quat, self._plane_quat_end,
                      arg(ray_time, s)]
        inputs = [self._sphere_pos, self._sphere_radius, self._sphere_geomid, self._sphere_body, self._node_pos,
                  self._node_radius, self._plane_pos, self._plane_axes, self._plane_size, self._plane_geomid,
                  self._plane_body, *moving, arg(origins, vec3), pnt_wstride, pnt_nstride, arg(dirs, vec3),
                  vec_wstride, arg(rot, wp.types.matrix((3, 3), s)), rot_wstride, bodies, nray, image_width]
        ntile = tile_count(1, nray, image_width)
        launch_sliced(kernel, self.nworld * ntile, [*inputs, ntile], outs, dev, threads)
        if not on_cpu:
            for host, arr in zip((dist, geomid, normal), outs):
                host[...] = arr.numpy()
        return bool(bad.numpy()[0])


_IDENTITY = np.eye(3)[None]


def _poses(worlds: list[mujoco.MjData]) -> tuple[np.ndarray, np.ndarray]:
    """(geom_xpos (W, ngeom, 3), geom_xmat (W, ngeom, 3, 3)) of each world."""
    return np.stack([d.geom_xpos for d in worlds]), np.stack([d.geom_xmat for d in worlds]).reshape(len(worlds), -1, 3, 3)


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
    """Vectorised ``mj_ray``: cast rays ``pnt + x * vec`` against the model's spheres and planes.

    ``pnt``: (3,) shared origin or (N, 3); ``vec``: (N, 3), any non-zero length. Distances are in
    units of |vec|. Filters follow mj_ray. For repeated casts, build a :class:`Scene` once instead.
    """
    scene = Scene(model, geomgroup, flg_static, bodyexclude, precision=precision, device=device)
    scene.update(data)
    return scene.cast(pnt, vec)
