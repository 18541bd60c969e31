"""The Scene: the geoms of a model that rays can hit, posed by MjData, and its casts."""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable, Sequence

import mujoco
import numpy as np

from ..kernels.cast import tile_count
from ..kernels.geoms import METHODS
from ..kernels.types import tile_rows
from ..checks import (as_float_array, check_bodyexclude, check_device, check_geomgroup,
                      check_image_width, check_precision, check_ray_bodies, check_threads, check_time)
from ..guards import RebuildOnLoad, same_model, warn
from .casting import RayHits, Readings, image_blocks, launch, run
from .poses import Poses, Posing
from .tables import Geometry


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
            raise ValueError(f"method must be one of {list(METHODS)}, got {method!r} (benchmark-only methods such as "
                             "'textbook' are registered by importing raysensor.bench)")
        self.model = model
        self.precision = check_precision(precision)
        self.device = check_device(device)
        self._init_kwargs = dict(model=model, geomgroup=geomgroup, flg_static=flg_static, bodyexclude=bodyexclude,
                                 precision=precision, device=self.device.alias, method=method, strict=strict)
        self.method = method
        self.geomgroup = check_geomgroup(geomgroup)
        self.flg_static = bool(flg_static)
        self.bodyexclude = check_bodyexclude(model, bodyexclude)
        self.geometry = Geometry(model, self.geomgroup, self.flg_static, self.bodyexclude, self.precision, self.device,
                                 method)
        self._posing = Posing(self.geometry)
        table = self.geometry.table()
        if table.skipped:
            what = ", ".join(f"{n} {t}" for t, n in table.skipped.items())
            msg = f"raysensor does not cast against {what} geom(s) that mj_ray would hit; skipping them"
            if strict:
                raise ValueError(msg)
            warn(msg)
        table.kernel(self.geometry)
        self._poses: Poses | None = None

    @property
    def geom_ids(self) -> np.ndarray:
        """Model ids of the geoms cast against (for the model as it is now), planes first."""
        return self.geometry.table().ids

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
            self.check_data(d)
        return worlds, batched

    def check_data(self, data) -> None:
        """Refuse anything but an MjData of this Scene's model (or an equal copy of it)."""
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
        ends = None
        if end is not None:
            ends, end_batched = self._worlds(end, "end")
            if end_batched != batched or len(ends) != len(worlds):
                raise ValueError(f"end must match data: {'a sequence of ' + str(len(worlds)) if batched else 'one'} "
                                 f"MjData, got {'a sequence of ' + str(len(ends)) if end_batched else 'one'}")
        return self._posing.posed(worlds, ends, batched, self.geometry.table(geomexclude))

    def cast_excluding(self, worlds: list[mujoco.MjData], ends: list[mujoco.MjData] | None, batched: bool,
                       excluded: list[tuple[int, ...]], cast: Callable) -> "RayHits | Readings":
        """Pose the worlds (and their ``ends``) without each world's ``excluded`` geoms and cast them with
        ``cast(index, poses)``, where ``index`` picks the worlds' rows of per-world inputs (0 for one
        MjData). Worlds that skip different geoms are cast in separate calls (a pose's geom table is
        shared by its worlds). The poses are the call's own, not the last update, so that threads
        sharing a sensor do not see each other's."""
        groups = sorted(set(excluded))
        if len(groups) == 1:
            poses = self.posed(worlds if batched else worlds[0], None if ends is None else ends if batched else ends[0],
                               geomexclude=groups[0])
            return cast(slice(None) if batched else 0, poses)
        out = None
        for skip in groups:
            idx = np.array([w for w, e in enumerate(excluded) if e == skip])
            poses = self.posed([worlds[i] for i in idx], None if ends is None else [ends[i] for i in idx],
                               geomexclude=skip)
            hits = cast(idx, poses)
            if out is None:  # RayHits, or Readings
                out = type(hits)(*(np.empty((len(worlds), *a.shape[1:]), a.dtype) for a in hits))
            for whole, part in zip(out, hits):
                whole[idx] = part
        return out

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
        pnt, vec = as_float_array("pnt", pnt), as_float_array("vec", vec)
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
        if pnt.shape == (3,):  # one origin for every ray (the common case, without broadcasting)
            origins, per_ray, per_world = pnt.reshape(1, 1, 3), False, False
        else:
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
        return run(self.geometry, state, origins, per_world, per_ray, vec.reshape(-1, 3), vec_wstride, _IDENTITY, 0, N,
                   out_shape, threads, check_ray_bodies(self.model, bodyexclude, N),
                   check_time(state.xpos_end is not None, time, N))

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
        where that is faster (scenes large enough to cull: images under 320 rays wide, or scenes of more
        than 16 bounded geoms) the kernel takes them in blocks of 8 x 8 pixels (8 x 4 on CUDA) instead of
        runs; the results are the same.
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
        dt = self.geometry.np_dtype
        pos, rot, dirs, bodies, widths = [], [], [], [], []
        for k, frame in enumerate(frames):
            if len(frame) != 5:
                raise ValueError(f"frames[{k}] must be (pos, xmat, vec, bodyexclude, image_width), got {len(frame)} items")
            p, m, v, body, width = frame
            p, m, v = as_float_array("pos", p), as_float_array("xmat", m), as_float_array("vec", v)
            if p.shape != (3,) or m.shape not in ((9,), (3, 3)) or v.ndim != 2 or v.shape[1] != 3:
                raise ValueError(f"frames[{k}]: pos must be (3,), xmat (9,) or (3, 3) and vec (N, 3), got "
                                 f"{p.shape}, {m.shape} and {v.shape}")
            widths.append(image_blocks(state.table, check_image_width(width, len(v), f"frames[{k}]: image_width")))
            pos.append(p)
            rot.append(m.reshape(3, 3))
            dirs.append(v)
            bodies.append(-1 if body is None else check_bodyexclude(self.model, body))
        counts = np.array([len(v) for v in dirs])
        seg_ray = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
        rows = tile_rows(self.geometry.device)
        seg_tile = np.concatenate([[0], np.cumsum([tile_count(1, n, w, rows) if n else 0 for n, w in zip(counts, widths)])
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
        if R:
            launch(self.geometry, state, ref, np.zeros((len(ref), 3)), 1, 0, flat, 0, np.stack(rot), 1, ray_body, None,
                   0, 0, dist, geomid, normal, threads, effects if fused else None, status if fused else None,
                   intensity if len(intensity) else None, segments=(seg_tile, seg_ray, np.array(widths, np.int32)))
        out = []
        for (a, b), e in zip(zip(seg_ray[:-1], seg_ray[1:]), effects):
            hits = RayHits(dist[a:b], geomid[a:b], normal[a:b])
            out.append(hits if e is None else Readings(*hits, status[a:b], intensity[a:b] if e[0].intensity
                                                       else np.empty(0, dt)))
        return out

    def _cast_frame(self, pos, xmat, vec, bodyexclude, time, image_width, threads, poses, readings=None):
        state = self._state(poses)
        pos, vec = as_float_array("pos", pos), as_float_array("vec", vec)
        W = state.nworld
        if vec.ndim != 2 or vec.shape[1] != 3:
            raise ValueError(f"vec must have shape (N, 3), got {vec.shape}")
        lead = (W,) if state.batched else ()
        if pos.shape != (*lead, 3):
            raise ValueError(f"pos must have shape {(*lead, 3)}, got {pos.shape}")
        xmat = as_float_array("xmat", xmat)
        if xmat.shape not in ((*lead, 9), (*lead, 3, 3)):
            raise ValueError(f"xmat must have shape {(*lead, 9)} or {(*lead, 3, 3)}, got {xmat.shape}")
        N = vec.shape[0]
        blocks = image_blocks(state.table, check_image_width(image_width, N, "image_width"))
        return run(self.geometry, state, pos.reshape(-1, 1, 3), True, False, vec, 0, xmat.reshape(-1, 3, 3), 1, N,
                   (*lead, N), threads, check_ray_bodies(self.model, bodyexclude, N),
                   check_time(state.xpos_end is not None, time, N), blocks, readings)

    def _state(self, poses: Poses | None) -> Poses:
        state = self._poses if poses is None else poses
        if state is None:
            raise RuntimeError("call Scene.update(data) before casting")
        if not isinstance(state, Poses) or not self.geometry.owns(state.table):
            raise TypeError("poses must come from this Scene's posed()")
        return state


_IDENTITY = np.eye(3)[None]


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
    group = None if geomgroup is None else tuple(check_geomgroup(geomgroup).tolist())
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
