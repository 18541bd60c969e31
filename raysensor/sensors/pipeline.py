"""The one path of a sensor's frame: the mount's pose -> the rays -> the cast -> the returns -> the
effects -> the sensor's result.

A sensor (:class:`~raysensor.DepthCamera`, :class:`~raysensor.Lidar`) is a :class:`CastSensor`: it
makes its :class:`Rays` (in its own frame) and its result type from :class:`Returns`; the rest is
here. The cast takes one of four forms, by what the rays need: with MotionDistortion each ray from
the sensor's pose at its time (world-frame rays); rays with origins of their own (an orthographic
camera, a pattern with origins) in the world frame; rays from the sensor's origin turned in the
kernel, with the effects applied in the kernel as it writes each ray where nothing has to be picked
between the cast and the effects; else the same cast without them, the effects applied after.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cached_property

import mujoco
import numpy as np

from ..effects import Effects, MotionDistortion, select_worlds, world_indices
from ..kernels.types import PRECISIONS
from ..mount import MountedSensor
from ..scene import RayHits, Readings
from .rays import sweep_poses, sweep_rays


class Rays:
    """One frame's cast rays in the sensor's frame, made once (a ScanSequence's once per frame).

    origins, rays: (M, 3) float64 origins (length units) and unit directions, beam-major: the
      ``subrays`` cast rays of each beam (a pixel, a lidar ray) consecutive.
    directions: ``rays`` in the kernel's precision (``precision``), converted once: what is cast.
    subrays: cast rays per beam: supersampling's k x k or BeamDivergence's cone, else 1.
    axial: (M,) each ray's cosine to the optical axis, where supersampling keeps each pixel's sub-ray
      of least depth; None for a lidar.
    image_width: cast rays per image row (:meth:`Scene.cast_frame`'s ``image_width``); None: not an image.
    offsets, group: with MotionDistortion, the distinct ray times (K,) in seconds after the sweep
      starts, and each ray's index into them (M,); else None.
    runs: the rays of each time are one run of M / K consecutive rays (an image's rows): the sweep poses
      the sensor once per run (:attr:`Returns.pos` per run) rather than once per ray.
    pattern: a lidar's :class:`~raysensor.patterns.Pattern` of this frame; None for a camera.
    """

    def __init__(self, origins: np.ndarray, rays: np.ndarray, precision: str, *, subrays: int = 1,
                 axial: np.ndarray | None = None, image_width: int | None = None, offsets: np.ndarray | None = None,
                 group: np.ndarray | None = None, runs: bool = False, pattern=None) -> None:
        self.origins, self.rays = origins, rays
        self.directions = rays.astype(PRECISIONS[precision][1])
        self.subrays, self.axial, self.image_width = subrays, axial, image_width
        self.offsets, self.group, self.runs, self.pattern = offsets, group, runs, pattern

    def __len__(self) -> int:
        return len(self.rays)

    @cached_property
    def shared_origin(self) -> bool:
        """Every ray leaves the sensor's origin: the cast turns the directions in the kernel."""
        return not np.any(self.origins)

    def world(self, pos: np.ndarray, rot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World-frame (origins, directions), each (W, M, 3), from the sensor poses pos (W, 3), rot (W, 3, 3)."""
        rot_t = np.swapaxes(rot, -1, -2)
        return pos[:, None] + self.origins @ rot_t, self.rays @ rot_t


@dataclass(frozen=True, eq=False)
class Sweep:
    """A frame's rays under MotionDistortion (see :func:`~raysensor.sensors.rays.sweep_poses`).

    ends: the MjData at the end of the sweep, one per world. time: (M,) each ray's fraction of the
    sweep in [0, 1], the cast's ``time``. pnt, vec: (W, M, 3) world-frame rays. pos, rot: the sensor's
    poses, per run of rays or per ray (see :attr:`Rays.runs`). seconds: (W, beams) each beam's time (s).
    """

    ends: list[mujoco.MjData]
    time: np.ndarray
    pnt: np.ndarray
    vec: np.ndarray
    pos: np.ndarray
    rot: np.ndarray
    seconds: np.ndarray


@dataclass(frozen=True, eq=False)
class Returns:
    """A frame's returns in W worlds: one per beam, or with BeamDivergence(mode="all") a trailing axis of
    ``max_returns`` per beam.

    dist, geomid, normal: (W, beams[, returns]) (normal (..., 3), world frame): the cast's distance
      along the unit ray (length units), geom id (-1: no return) and normal (0 there); with effects
      the readings (the status's fill where it is not HIT). Fresh arrays: the result may keep them.
    status, intensity: the effects' status (uint8) and intensity; None without effects (intensity
      also without Intensity).
    ray: the flat index into ``rays`` of each return's cast ray, (W * beams[* returns],); None where
      each beam is its one ray.
    pos, rot: the sensor's world-frame poses (W, 3), (W, 3, 3); with MotionDistortion per run of rays
      or per ray, (W, K, 3) and (W, K, 3, 3).
    time: with MotionDistortion each beam's time in seconds, (W, beams); else None.
    rays: the frame's :class:`Rays`.
    """

    dist: np.ndarray
    geomid: np.ndarray
    normal: np.ndarray
    status: np.ndarray | None
    intensity: np.ndarray | None
    ray: np.ndarray | None
    pos: np.ndarray
    rot: np.ndarray
    time: np.ndarray | None
    rays: Rays


def batch(data, world, worlds: Sequence[int] | None, end=None
          ) -> tuple[list[mujoco.MjData], object, np.ndarray, bool]:
    """A sensor call's arguments as (the MjData to cast, a list; ``end`` cut alike; their effects' world
    keys (W,) int32; whether ``data`` was a batch): ``worlds`` picks MjData of a batch (see
    :func:`~raysensor.effects.select_worlds`), ``world`` keys them (see
    :func:`~raysensor.effects.world_indices`)."""
    if worlds is not None:
        data, world, end = select_worlds(data, worlds, world, end)
    batched = not isinstance(data, mujoco.MjData)
    if batched and not isinstance(data, Sequence):
        raise TypeError(f"data must be a mujoco.MjData or a sequence of them, got {type(data).__name__}")
    data = list(data) if batched else [data]
    return data, end, world_indices(world, len(data), batched), batched


class CastSensor(MountedSensor):
    """A mounted sensor's frame, cast in one place. A subclass sets ``scene``, ``mount`` (and the
    exclusion), ``effects`` (prepared, or None), ``motion`` (a MotionDistortion, or None),
    ``min_range``/``max_range`` (the bare cast's limits, length units, or None) and ``frame`` (the
    frame counter keying the effects' draws), and defines :meth:`_rays_at` and :meth:`_result`."""

    effects: Effects | None
    motion: MotionDistortion | None
    min_range: float | None
    max_range: float | None
    frame: int

    def _rays_at(self, frame: int) -> Rays:
        """The rays of frame number ``frame``."""
        raise NotImplementedError

    def _result(self, returns: Returns, batched: bool):
        """The sensor's result of a frame's returns; ``batched``: keep the leading world axis."""
        raise NotImplementedError

    def _aligned(self, rot: np.ndarray) -> np.ndarray:
        """The frames (W, 3, 3) the rays turn with, for the mount's orientations ``rot``: the mount's."""
        return rot

    def _sense(self, data, end, world, worlds: Sequence[int] | None, threads: int | None):
        """One frame of one MjData or a batch (the arguments of :meth:`DepthCamera.render`): the result."""
        data, end, keys, batched = batch(data, world, worlds, end)
        if self.motion is None and end is not None:
            raise ValueError(f"end is for a {type(self).__name__} with MotionDistortion among its effects")
        pos, rot = self._check_worlds(data)
        excluded = self._excluded(data, pos)
        rays = self._rays_at(self.frame)
        sweep = self._sweep(data, end, rays) if self.motion is not None else None
        rot = self._aligned(rot)
        frame, self.frame = self.frame, self.frame + 1
        hits = self.scene.cast_excluding(data, None if sweep is None else sweep.ends, batched, excluded,
                                         self._caster(rays, pos, rot, keys, frame, threads, sweep))
        return self._result(self._returns(hits, rays, pos, rot, keys, frame, threads, sweep), batched)

    def frame_cast(self, data: mujoco.MjData, world: int = 0) -> tuple | None:
        """This sensor's part of a cast of several sensors of one MjData in one launch
        (:meth:`Scene.cast_frames`): ``(frame, effects, finish, excluded)``: the cast's frame tuple, what
        the cast applies for it (or None), ``finish(hits)`` that makes the result from its hits (as one
        call would; the frame counter advances here) and the geoms it skips. None where this sensor
        casts on its own (MotionDistortion, or rays with origins of their own)."""
        rays = self._rays_at(self.frame)
        if self.motion is not None or not rays.shared_origin:
            return None
        keys = world_indices(world, 1, False)
        pos, rot = self._check_worlds([data])
        excluded = self._excluded([data], pos)[0]
        rot = self._aligned(rot)
        frame, self.frame = self.frame, self.frame + 1
        return ((pos[0], rot[0], rays.directions, -1, rays.image_width),
                (self.effects, keys[0], frame) if self._fused(rays) else None,
                lambda hits: self._result(self._returns(hits, rays, pos, rot, keys, frame, None, None), False),
                excluded)

    def _fused(self, rays: Rays) -> bool:
        """The effects apply in the cast kernel: one ray a beam, nothing to pick between cast and effects."""
        return rays.subrays == 1 and self.effects is not None and self.effects.divergence is None

    def _sweep(self, worlds: list[mujoco.MjData], end, rays: Rays) -> Sweep:
        """MotionDistortion's rays: each from the sensor's pose at its time, the geoms posed then too."""
        fraction, pos, rot, seconds = sweep_poses(worlds, end, rays.offsets, self.mount.pose)
        ends = [end] if isinstance(end, mujoco.MjData) else list(end)
        self._check_worlds(ends)
        group = rays.group
        if rays.runs:
            runs = len(rays.offsets)
            pnt, vec = (a.reshape(len(worlds), -1, 3) for a in sweep_rays(
                pos, rot, rays.origins.reshape(runs, -1, 3), rays.rays.reshape(runs, -1, 3)))
        else:  # a pose per ray
            pos, rot = pos[:, group], rot[:, group]
            pnt, vec = (a[:, :, 0] for a in sweep_rays(pos, rot, rays.origins[:, None], rays.rays[:, None]))
        return Sweep(ends, fraction[group], pnt, vec, pos, rot, seconds[:, group[::rays.subrays]])

    def _caster(self, rays: Rays, pos: np.ndarray, rot: np.ndarray, keys: np.ndarray, frame: int,
                threads: int | None, sweep: Sweep | None) -> Callable:
        """The cast of the worlds ``i`` against ``poses`` (see :meth:`raysensor.Scene.cast_excluding`)."""
        scene, width = self.scene, rays.image_width
        if sweep is not None:
            return lambda i, poses: scene.cast(sweep.pnt[i], sweep.vec[i], poses=poses, time=sweep.time,
                                               threads=threads)
        if not rays.shared_origin:
            pnt, vec = rays.world(pos, rot)
            return lambda i, poses: scene.cast(pnt[i], vec[i], poses=poses, threads=threads)
        if self._fused(rays):
            return lambda i, poses: scene.cast_frame_readings(pos[i], rot[i], rays.directions, self.effects, keys[i],
                                                              frame, poses=poses, image_width=width, threads=threads)
        return lambda i, poses: scene.cast_frame(pos[i], rot[i], rays.directions, poses=poses, image_width=width,
                                                 threads=threads)

    def _returns(self, hits: RayHits | Readings, rays: Rays, pos: np.ndarray, rot: np.ndarray, keys: np.ndarray,
                 frame: int, threads: int | None, sweep: Sweep | None) -> Returns:
        """The cast's hits of W worlds as returns: range limits, each beam's return(s) picked among its
        sub-rays, then the effects, where the cast did not apply them."""
        W, M = len(keys), len(rays)
        if sweep is not None:
            pos, rot = sweep.pos, sweep.rot
        time = None if sweep is None else sweep.seconds
        # the cast's fresh output arrays become the result's (edited in place); misses read geomid -1, normal 0
        dist, geomid, normal = hits[0].reshape(W, M), hits.geomid.reshape(W, M), hits.normal.reshape(W, M, 3)
        if isinstance(hits, Readings):  # the effects were applied in the cast
            intensity = hits.intensity.reshape(W, M) if self.effects.intensity else None
            return Returns(dist, geomid, normal, hits.status.reshape(W, M), intensity, None, pos, rot, time, rays)
        if self.min_range is not None or self.max_range is not None:
            lost = (dist < (self.min_range or 0.0)) | (dist > (np.inf if self.max_range is None else self.max_range))
            geomid[lost], normal[lost] = -1, 0
        div = None if self.effects is None else self.effects.divergence
        shape, pick = (W, M), None
        if div is not None or rays.subrays > 1:  # each beam's return(s) among its sub-rays
            pick, found = self._pick(dist, geomid, normal, rays, rot, threads)
            shape = (W, M // rays.subrays, *([] if div is None or div.returns is None else [div.returns]))
            dist, geomid = np.take(dist, pick), np.take(geomid, pick)
            normal = np.take(normal.reshape(-1, 3), pick, axis=0)
            if found is not None:
                geomid[~found], normal[~found] = -1, 0
        status = intensity = None
        if self.effects is not None:
            dist, status, intensity = self._effects(dist, geomid, normal, pick, rays, rot, keys, frame, threads, sweep)
        return Returns(dist.reshape(shape), geomid.reshape(shape), normal.reshape(*shape, 3),
                       None if status is None else status.reshape(shape),
                       None if intensity is None else intensity.reshape(shape),
                       None if pick is None else pick % M, pos, rot, time, rays)

    def _effects(self, dist: np.ndarray, geomid: np.ndarray, normal: np.ndarray, pick: np.ndarray | None, rays: Rays,
                 rot: np.ndarray, keys: np.ndarray, frame: int, threads: int | None, sweep: Sweep | None) -> tuple:
        """:meth:`Effects.apply` on the returns of W worlds (flat or (W, n)), each along its cast ray
        (``pick``: their flat indices into the (W, M) cast, None: one ray a beam)."""
        W = len(keys)
        if sweep is not None:  # world-frame directions: no rotation
            vec = sweep.vec.reshape(-1, 3) if pick is None else np.take(sweep.vec.reshape(-1, 3), pick, axis=0)
            vec, turn = vec.astype(rays.directions.dtype), (dist.size // W, np.eye(3)[None], 0)
        else:
            vec = rays.directions if pick is None else np.take(rays.directions, pick % len(rays), axis=0)
            turn = (0 if pick is None else dist.size // W, rot.reshape(-1, 3, 3), 1)
        return self.effects.apply(dist.reshape(W, -1), geomid.reshape(W, -1), normal.reshape(W, -1, 3), vec, *turn,
                                  keys, frame, threads=threads)

    def _pick(self, dist: np.ndarray, geomid: np.ndarray, normal: np.ndarray, rays: Rays, rot: np.ndarray,
              threads: int | None) -> tuple[np.ndarray, np.ndarray | None]:
        """The flat indices into the (W, M) cast of each beam's returns, and whether each exists (None:
        all): BeamDivergence's mode, or supersampling's sub-ray of least depth."""
        if self.effects is not None and self.effects.divergence is not None:
            pick, found = self.effects.pick_returns(dist, geomid, normal, rays.directions, rot.reshape(-1, 3, 3),
                                                    threads)
            return pick.ravel(), found.ravel()
        S = rays.subrays
        sub = np.argmin(np.where(geomid < 0, np.inf, dist * rays.axial).reshape(-1, S), axis=-1)
        return np.arange(len(sub)) * S + sub, None
