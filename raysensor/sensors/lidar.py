"""Lidar: a scan pattern attached to a MuJoCo site, cast against the scene in one call per scan."""

from __future__ import annotations

from collections.abc import Sequence
from functools import cached_property

import mujoco
import numpy as np

from ..effects import Status, prepare, split_motion
from ..guards import RebuildOnLoad
from ..mount import Mount
from ..scene import Scene
from . import cloud
from .patterns import Pattern, ScanSequence, as_pattern
from .pipeline import CastSensor, Returns, Rays
from .rays import cone_rays


ALIGNMENTS = ("site", "yaw", "world")


class Scan(cloud.Labels):
    """One scan, shaped (N,) for one MjData or (W, N) for a sequence of W.

    range: metres along each ray; ``+inf`` where there is no return (a miss, or a hit nearer than
      ``min_range`` or farther than ``max_range``).
    geomid: int32 geom id, -1 where there is no return.
    normal: (..., 3) unit world-frame surface normal, zeros where there is no return.
    points: (..., 3) hit points in the pattern's frame (metres; the site frame unless the lidar's
      ``alignment`` says otherwise), NaN where there is no return.
    points_world: (..., 3) the same points in the world frame: ``site_xpos + R @ points`` with R
      the pattern frame's rotation (``site_xmat`` for the default alignment).
    pattern: the :class:`~raysensor.patterns.Pattern` (ring, azimuth, elevation per ray).
    status: uint8 :class:`~raysensor.effects.Status` per ray, only for a lidar with effects (else None);
      then ``range`` holds the status's fill where there is no return (see :mod:`raysensor.effects`).
    intensity: per-ray return intensity with the Intensity effect (0 where there is no return), else None.
    returns: with BeamDivergence(mode="all") each beam's count of returns, else None; then every
      per-ray field has a trailing axis of ``max_returns`` returns, near to far.
    time: with MotionDistortion each ray's time in seconds (``data.time`` + its offset in the sweep),
      else None; then ``points`` are in the site frame at that time (as a spinning lidar reports
      them) and ``points_world`` use the site's pose at that time.
    bodyid, matid, group: int32 labels of each return's geom (MuJoCo's geom_bodyid, geom_matid,
      geom_group), -1 where there is no return.
    range (without effects), points and points_world are computed on first access.
    """

    def __init__(self, dist: np.ndarray, geomid: np.ndarray, normal: np.ndarray, pattern: Pattern,
                 site_xpos: np.ndarray, site_xmat: np.ndarray, status: np.ndarray | None = None,
                 intensity: np.ndarray | None = None, multi: bool = False, time: np.ndarray | None = None,
                 model: mujoco.MjModel | None = None) -> None:
        # dist: the effects' readings, or without effects (status None) the cast's own array, whose
        # entries where geomid is -1 become +inf (in place) on first access to range
        self._dist, self.geomid, self.normal, self.pattern = dist, geomid, normal, pattern
        self.status, self.intensity = status, intensity
        self._pos, self._rot = site_xpos, site_xmat  # (..., 3), (..., 3, 3) of the scanned poses
        self.time = time  # with motion, the poses are per ray: (..., N, 3), (..., N, 3, 3)
        self._multi = multi  # a trailing axis of returns per beam (BeamDivergence mode "all")
        self.model = model

    @cached_property
    def range(self) -> np.ndarray:
        """(N,) or (W, N) metres along each ray; where there is no return +inf without effects, the status's
        fill with them."""
        if self.status is None:
            np.copyto(self._dist, np.inf, where=self.geomid < 0)
        return self._dist

    @cached_property
    def points(self) -> np.ndarray:
        """(..., 3) hit points in the pattern's frame (metres), NaN where there is no return."""
        t = np.where(self.hit, self.range, np.nan)[..., None]
        origins, directions = self.pattern.origins, self.pattern.directions
        if self._multi:
            origins, directions = origins[:, None], directions[:, None]
        return (origins + t * directions).astype(self.range.dtype)

    @cached_property
    def points_world(self) -> np.ndarray:
        """(..., 3) hit points in the world frame (metres), NaN where there is no return."""
        if self.time is not None:  # each ray from the site's pose at its own time
            world = self._pos + np.einsum("...ij,...j->...i", self._rot, self.points.astype(np.float64))
            return world.astype(self.range.dtype)
        local = self.points.astype(np.float64).reshape(*self._pos.shape[:-1], -1, 3)  # (..., rays [x returns], 3)
        world = self._pos[..., None, :] + local @ np.swapaxes(self._rot, -1, -2)
        return world.astype(self.range.dtype).reshape(self.points.shape)

    @property
    def returns(self) -> np.ndarray | None:
        """With BeamDivergence mode "all": each beam's count of returns (status HIT), else None."""
        return self.hit.sum(axis=-1) if self._multi else None

    @property
    def hit(self) -> np.ndarray:
        """True where the ray has a return."""
        return self.geomid >= 0 if self.status is None else self.status == Status.HIT

    @property
    def ring(self) -> np.ndarray:
        """(N,) the pattern's ring (a Livox pattern's laser) of each ray."""
        return self.pattern.ring

    def cloud(self, frame: str = "sensor", misses: str = "drop", labels=(), world: int | None = None) -> np.ndarray:
        """The returns as a (M,) numpy structured array with a ROS PointCloud2's Velodyne/Ouster fields:
        x, y, z (float32, metres; ``frame`` "sensor": :attr:`points`, "world": :attr:`points_world`),
        intensity (float32; 0 without the Intensity effect), ring (uint16), time (float32, seconds from
        the scan's first ray: MotionDistortion's or the pattern's per-ray time, else 0), then the int32
        ``labels`` asked for (geomid, bodyid, matid, group). ``misses="drop"`` keeps returns only;
        ``"nan"`` keeps every ray, NaN x, y, z where there is none. A batch's scan needs ``world``."""
        labels = cloud.check_options(frame, misses, labels)
        batched = self.geomid.ndim == (3 if self._multi else 2)
        if batched == (world is None):
            raise ValueError("world: a batch's scan needs the world index of its cloud; a single scan takes none")

        def one(a):
            return a if a is None or not batched else a[world]

        extra = (lambda a: a[:, None]) if self._multi else (lambda a: a)  # per beam -> per return
        time = self.pattern.time
        if self.time is not None:
            time = one(self.time)
            time = time - time.min()
        ring = extra(self.pattern.ring)
        xyz = one(self.points if frame == "sensor" else self.points_world)
        return cloud.structured(xyz, one(self.intensity), ring, None if time is None else extra(time), one(self.hit),
                                {n: one(getattr(self, n)) for n in labels}, misses)

    @property
    def azimuth(self) -> np.ndarray:
        """Degrees, in the site frame."""
        return self.pattern.azimuth

    @property
    def elevation(self) -> np.ndarray:
        """Degrees, in the site frame."""
        return self.pattern.elevation


def _range_limit(name: str, value) -> float | None:
    if value is None:
        return None
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be None or a number of metres, got {type(value).__name__}")
    if not value >= 0:
        raise ValueError(f"{name} must be >= 0 metres, got {value}")
    return float(value)


class Lidar(CastSensor, RebuildOnLoad):
    """A scan pattern on a site: rays leave the site (or the pattern's per-ray origins, in the site
    frame) along the pattern's site-frame directions, rotated by ``site_xmat`` each scan.

    Mounting: ``site`` (a name or id), or instead ``body=`` or ``camera=`` (the body's frame, or the
    camera's); ``pos`` (metres) and ``quat`` (w, x, y, z) offset the lidar in that frame, as MJCF places
    a child site (see :class:`raysensor.mount.Mount`). "The site" below is this frame.

    ``geomgroup``, ``flg_static``: the :class:`Scene`'s filters (mj_ray's rules; default: every group,
    static geoms included). ``bodyexclude``, ``subtree``, ``geomexclude``: what the rays skip, as for
    :class:`DepthCamera` ("auto", the default: exactly the geoms whose solid contains the site, so a
    lidar mounted on top of its chassis sees the chassis). Readings outside
    ``[min_range, max_range]`` (metres) read as no return. The :class:`Scene` is built once, here.
    A Lidar pickles as its model and arguments (and :attr:`frame`) and is rebuilt on load.

    ``alignment`` (as Isaac Lab's ray alignment) is the frame the pattern turns with: ``"site"``
    (the site's full orientation), ``"yaw"`` (only its heading: the rotation about world z that
    takes +x to the site's x axis projected on the xy plane — a height scan that stays vertical
    while the body pitches and rolls) or ``"world"`` (the pattern stays in world axes). The rays
    always start at the site; ``Scan.points`` are in this pattern frame.

    ``effects``: a list of :mod:`raysensor.effects` (range limits, noise, quantisation, dropout,
    intensity, beam divergence) applied after each cast by one kernel built for exactly those effects; their random
    draws are keyed by (``seed``, world index, ray index, :attr:`frame`). With effects, range limits
    are :class:`~raysensor.effects.RangeLimits`, not ``min_range``/``max_range``. No effects: the bare cast.
    :attr:`frame` counts scans (it advances by one per :meth:`scan` call; set it to replay a frame).
    With :class:`~raysensor.effects.BeamDivergence` each beam casts its sub-rays and reads the range of
    the return its mode picks (along that sub-ray); ``Scan.points`` put it on the beam's axis, as a
    lidar reports range and beam angles.
    """

    _pickled_state = ("frame",)

    def __init__(self, model: mujoco.MjModel, site: str | int | None = None, pattern=None, *,
                 body: str | int | None = None, camera: str | int | None = None, pos=None, quat=None,
                 geomgroup=None, flg_static: bool = True,
                 bodyexclude="auto", subtree: str | int | None = None, geomexclude=(),
                 min_range: float | None = None, max_range: float | None = None,
                 alignment: str = "site", effects: Sequence = (), seed: int = 0, precision: str = "float32",
                 device: str = "cpu") -> None:
        if not isinstance(model, mujoco.MjModel):
            raise TypeError(f"model must be a mujoco.MjModel, got {type(model).__name__}")
        self._init_kwargs = dict(model=model, site=site, pattern=pattern, body=body, camera=camera, pos=pos, quat=quat,
                                 geomgroup=geomgroup, flg_static=flg_static,
                                 bodyexclude=bodyexclude, subtree=subtree, geomexclude=geomexclude,
                                 min_range=min_range, max_range=max_range,
                                 alignment=alignment, effects=effects, seed=seed, precision=precision,
                                 device=device)
        self.model = model
        if alignment not in ALIGNMENTS:
            raise ValueError(f"alignment must be one of {list(ALIGNMENTS)}, got {alignment!r}")
        self.alignment = alignment
        mounts = {k: v for k, v in (("site", site), ("body", body), ("camera", camera)) if v is not None}
        if len(mounts) != 1:
            raise ValueError(f"a Lidar mounts on one of site, body= or camera=, got {sorted(mounts) or 'none'}")
        (kind, obj), = mounts.items()
        self.mount = Mount(model, kind, obj, pos, quat)
        self.site = self.mount.id if kind == "site" else None
        if pattern is None:
            raise TypeError("Lidar needs a pattern: a raysensor.patterns.Pattern or an (N, 3) array of directions")
        self.sequence = pattern if isinstance(pattern, ScanSequence) else None  # a new pattern each frame
        self.pattern = as_pattern(pattern)
        self.min_range = _range_limit("min_range", min_range)
        self.max_range = _range_limit("max_range", max_range)
        if self.min_range is not None and self.max_range is not None and self.min_range > self.max_range:
            raise ValueError(f"min_range ({self.min_range}) must not exceed max_range ({self.max_range})")
        self.name = self.mount.name
        self.scene = Scene(model, geomgroup, flg_static, precision=precision, device=device)
        self._exclusion(bodyexclude, subtree, geomexclude)
        self.motion, effects = split_motion(effects)
        self.effects = prepare(model, effects, seed, precision=precision, device=device)
        self._check_effects()
        self.frame = 0
        self._precision = precision
        self._fixed = self._prepare_rays(self.pattern)

    def _check_effects(self) -> None:
        """Refuse effects this lidar cannot combine."""
        if self.motion is not None:
            if self.motion.readout_time is not None:
                raise ValueError("a Lidar's MotionDistortion takes rotation_rate (Hz) or the pattern's time, "
                                 "not readout_time")
            if self.motion.rotation_rate is None and self.pattern.time is None:
                raise ValueError("MotionDistortion() without rotation_rate needs a pattern with per-ray time "
                                 "(a raysensor.patterns.ScanSequence)")
            if self.alignment != "site" or (self.effects is not None and self.effects.divergence is not None):
                raise ValueError("MotionDistortion works with alignment='site' and without BeamDivergence")
        if self.effects is not None and (self.min_range is not None or self.max_range is not None):
            raise ValueError("min_range/max_range: with effects, give the limits as RangeLimits(...) in effects")

    def _prepare_rays(self, pattern: Pattern) -> Rays:
        """The cast rays of ``pattern``: its own, or with BeamDivergence each beam's sub-rays (beam-major)."""
        div = None if self.effects is None else self.effects.divergence
        rays = pattern.directions if div is None else cone_rays(pattern.directions, div)
        origins = pattern.origins if div is None else np.repeat(pattern.origins, div.subrays, axis=0)
        offsets = group = None
        if self.motion is not None:  # seconds after the sweep starts
            if self.motion.rotation_rate is None:
                time = pattern.time
            else:  # the azimuth turned from the first ray, counter-clockwise
                time = np.mod(pattern.azimuth - pattern.azimuth[0], 360.0) / 360.0 / self.motion.rotation_rate
            offsets, group = np.unique(time, return_inverse=True)
        return Rays(origins, rays, self._precision, subrays=1 if div is None else div.subrays, offsets=offsets,
                    group=group, pattern=pattern)

    def _rays_at(self, frame: int) -> Rays:
        """The rays of scan number ``frame``: a ScanSequence's frame, else the fixed pattern's."""
        return self._fixed if self.sequence is None else self._prepare_rays(self.sequence.frame(frame))

    @property
    def nray(self) -> int:
        """Rays per scan: the pattern's (a ScanSequence's frame's) ray count."""
        return len(self.pattern)

    def scan(self, data: mujoco.MjData | Sequence[mujoco.MjData], *, end=None, world=None,
             worlds: Sequence[int] | None = None, threads: int | None = None) -> Scan:
        """Cast the pattern from the site's pose in ``data`` (after ``mj_forward``/``mj_kinematics``);
        a sequence of MjData is one batched cast with a leading world axis.

        end: with MotionDistortion, the MjData (one per world) at the end of the sweep; required then.
        world: the world index (an int, or one per MjData) that keys the effects' random draws;
        default 0, or 0..W-1 for a batch. worlds: in a batch, the indices of the MjData to scan, in that
        order -> (len(worlds), N), each as in the whole batch. threads: as :meth:`Scene.cast`.
        """
        return self._sense(data, end, world, worlds, threads)

    def _aligned(self, rot: np.ndarray) -> np.ndarray:
        """The pattern's frames (W, 3, 3) for the mount's orientations ``rot`` (see ``alignment``)."""
        if self.alignment == "yaw":  # the rotation about world z that takes +x to the site's x axis
            yaw = np.arctan2(rot[:, 1, 0], rot[:, 0, 0])
            c, s, zero, one = np.cos(yaw), np.sin(yaw), np.zeros_like(yaw), np.ones_like(yaw)
            return np.stack([c, -s, zero, s, c, zero, zero, zero, one], -1).reshape(-1, 3, 3)
        if self.alignment == "world":
            return np.broadcast_to(np.eye(3), rot.shape)
        return rot

    def _result(self, returns: Returns, batched: bool) -> Scan:
        """The Scan of a scan's returns."""
        def one(a):
            return a if a is None or batched else a[0]

        r = returns
        return Scan(one(r.dist), one(r.geomid), one(r.normal), r.rays.pattern, one(r.pos), one(r.rot), one(r.status),
                    one(r.intensity), multi=r.dist.ndim == 3,  # (W, beams, returns)
                    time=one(r.time), model=self.model)
