"""DepthCamera: MuJoCo camera intrinsics -> pixel rays -> depth, range, segmentation, normals, points."""

from __future__ import annotations

from collections.abc import Sequence
from functools import cached_property

import mujoco
import numpy as np

from ..effects import Status, prepare, split_motion
from ..guards import RebuildOnLoad
from ..kernels.types import PRECISIONS
from ..mount import Mount
from ..checks import check_vector, object_id
from ..scene import Scene
from . import cloud
from .pipeline import CastSensor, Returns, Rays
from .rays import cone_rays, intrinsics, lens_intrinsics, pixel_rays

DEFAULT_SIZE = (320, 240)  # mujoco.Renderer's default (width, height)


class DepthFrame(cloud.Labels):
    """One rendered image, (H, W) per field; a batch of worlds adds a leading world axis.

    depth: distance along the camera's optical axis (-z of ``cam_xmat``), as MuJoCo's renderer
      reports it, in model length units; ``no_hit`` where nothing is hit or beyond ``max_range``.
    range: distance from the camera along each pixel's ray (same no-hit rule).
    geomid: int32 id of the geom seen, -1 where nothing is hit.
    normal: (..., 3) unit world-frame surface normal, zeros where nothing is hit.
    points: (..., 3) world-frame hit points, NaN where nothing is hit.
    status: uint8 :class:`~raysensor.effects.Status` per pixel, only for a camera with effects (else
      None); then depth and range hold the status's fill where it is not HIT (see :mod:`raysensor.effects`).
    intensity: per-pixel return intensity with the Intensity effect (0 where not HIT), else None.
    time: with MotionDistortion (a rolling shutter) each pixel's time in seconds (``data.time`` + its
      row's offset), else None; points then use the camera's pose at that time.
    bodyid, matid, group: int32 labels of each pixel's geom (MuJoCo's geom_bodyid, geom_matid,
      geom_group), -1 where nothing is hit.

    With BeamDivergence(mode="all") every field has a trailing axis of ``max_returns`` returns.
    depth, range and points are computed on first access (range in place in the cast's own array);
    a frame iterates, unpacks and indexes like a tuple of its five ``_fields``.
    """

    _fields = ("depth", "range", "geomid", "normal", "points")

    def __init__(self, dist: np.ndarray, geomid: np.ndarray, normal: np.ndarray, rays: np.ndarray, cos: np.ndarray,
                 starts: np.ndarray | None, pos: np.ndarray, rot: np.ndarray, no_hit: float, batched: bool,
                 status: np.ndarray | None = None, intensity: np.ndarray | None = None,
                 time: np.ndarray | None = None, model: mujoco.MjModel | None = None) -> None:
        # Per world (B, H, W): dist (the cast's, -1 where geomid is -1; or with status the effects'
        # readings), geomid, normal (..., 3), status, intensity. rays/starts: camera-frame unit ray and
        # origin of each pixel's chosen ray, (H, W, 3) shared by the worlds or (B, H, W, 3); starts None
        # for a perspective camera; cos: the rays' cosine to the optical axis in dist's dtype, (H, W) or
        # (B, H, W). pos (B, 3), rot (B, 3, 3): the camera poses.
        self._dist, self._geomid, self._normal, self._status, self._intensity = dist, geomid, normal, status, intensity
        self._rays, self._cos, self._starts, self._pos, self._rot, self._no_hit = rays, cos, starts, pos, rot, no_hit
        self._one = (lambda a: a) if batched else (lambda a: None if a is None else a[0])
        self._time = time
        self._batched = batched
        self.model = model

    def __iter__(self):
        return (getattr(self, name) for name in self._fields)

    def __len__(self) -> int:
        return len(self._fields)

    def __getitem__(self, index: int) -> np.ndarray:
        return getattr(self, self._fields[index])

    @property
    def geomid(self) -> np.ndarray:
        """(H, W) int32 id of the geom each pixel sees, -1 where nothing is hit."""
        return self._one(self._geomid)

    @property
    def normal(self) -> np.ndarray:
        """(H, W, 3) unit world-frame surface normal per pixel, zeros where nothing is hit."""
        return self._one(self._normal)

    @property
    def status(self) -> np.ndarray | None:
        """(H, W) uint8 :class:`~raysensor.effects.Status` per pixel for a camera with effects, else None."""
        return self._one(self._status)

    @property
    def intensity(self) -> np.ndarray | None:
        """(H, W) return intensity per pixel with the Intensity effect (0 where not HIT), else None."""
        return self._one(self._intensity)

    @property
    def time(self) -> np.ndarray | None:
        """(H, W) each pixel's time in seconds with MotionDistortion (a rolling shutter), else None."""
        return self._one(self._time)

    @property
    def hit(self) -> np.ndarray:
        """True where the pixel has a return."""
        return self._one(self._geomid >= 0 if self._status is None else self._status == Status.HIT)

    def cloud(self, frame: str = "sensor", misses: str = "drop", labels=(), world: int | None = None) -> np.ndarray:
        """The pixels as a (M,) structured array with a ROS PointCloud2's fields, rows from the top
        (see :meth:`raysensor.Scan.cloud`): x, y, z float32 in the camera frame of ``cam_xmat``
        (x right, y up, looking along -z; ``frame="sensor"``) or the world frame; intensity; ring
        (uint16) the pixel's row; time (float32) the rolling shutter's row time from the first row, else
        0; the int32 ``labels`` asked for. ``misses``: "drop" or "nan". A batch's frame needs ``world``."""
        labels = cloud.check_options(frame, misses, labels)
        if self._batched == (world is None):
            raise ValueError("world: a batch's frame needs the world index of its cloud; a single frame takes none")
        b = 0 if world is None else world
        hit = (self._geomid >= 0 if self._status is None else self._status == Status.HIT)[b]
        rng = self._range[b]
        if frame == "world":
            xyz = self.points if world is None else self.points[b]
        else:
            rays = self._rays if self._rays.ndim == hit.ndim + 1 else self._rays[b]
            xyz = np.where(hit[..., None], rng[..., None], np.nan) * rays
            if self._starts is not None:
                xyz = xyz + (self._starts if self._starts.ndim == hit.ndim + 1 else self._starts[b])
        rows = np.arange(hit.shape[0], dtype=np.uint16).reshape(-1, *([1] * (hit.ndim - 1)))
        time = None if self._time is None else self._time[b] - self._time[b].min()
        intensity = None if self._intensity is None else self._intensity[b]
        return cloud.structured(xyz, intensity, rows, time, hit,
                                {n: cloud.label(self.model, self._geomid[b], n) if n != "geomid" else self._geomid[b]
                                 for n in labels}, misses)

    @cached_property
    def _range(self) -> np.ndarray:
        if self._status is None:
            np.copyto(self._dist, self._no_hit, where=self._geomid < 0)
        return self._dist

    @property
    def range(self) -> np.ndarray:
        """(H, W) distance from the camera along each pixel's ray (model length units); the no-hit fill where
        nothing is hit."""
        return self._one(self._range)

    @cached_property
    def depth(self) -> np.ndarray:
        """(H, W) distance along the optical axis (-z of ``cam_xmat``), as MuJoCo's renderer reports it; the
        no-hit fill where nothing is hit."""
        rng = self._range
        depth = rng * self._cos
        np.copyto(depth, rng, where=self._geomid < 0)  # the no-hit fills are the same in depth and range
        return self._one(depth)

    @cached_property
    def points(self) -> np.ndarray:
        """(H, W, 3) world-frame hit points, NaN where nothing is hit."""
        rng = self._range
        local = np.where(self._geomid >= 0, rng, np.nan)[..., None] * self._rays  # camera frame
        if self._starts is not None:
            local = local + self._starts
        if self._time is not None:  # a pose per row
            world = self._pos[:, :, None] + np.einsum("bhij,bhw...j->bhw...i", self._rot, local)
            return self._one(world.astype(rng.dtype))
        world = [self._pos[b] + local[b] @ self._rot[b].T for b in range(len(local))]  # 2-D products: BLAS
        return self._one(np.stack(world).astype(rng.dtype))


def _check_size(name: str, value) -> int | None:
    if value is None:
        return None
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be a positive int or None, got {type(value).__name__}")
    if value < 1:
        raise ValueError(f"{name} must be >= 1, got {value}")
    return int(value)


def image_size(model: mujoco.MjModel, camid: int, width: int | None = None, height: int | None = None
               ) -> tuple[int, int]:
    """The image (width, height) in pixels, as :class:`DepthCamera` picks it: the camera's
    ``resolution``, or mujoco.Renderer's default 320 x 240 where the camera declares none (MuJoCo stores
    1 x 1 then); given one side only, the other keeps that aspect ratio (rounded, at least 1)."""
    return resolution_size(model.cam_resolution[camid], width, height)


def resolution_size(resolution, width: int | None = None, height: int | None = None) -> tuple[int, int]:
    """:func:`image_size` for a camera of ``resolution`` (width, height), e.g. an ``MjSpec`` camera's."""
    width, height = _check_size("width", width), _check_size("height", height)
    res = tuple(int(x) for x in resolution)
    base_w, base_h = DEFAULT_SIZE if res == (1, 1) else res
    if width is None and height is None:
        return base_w, base_h
    if height is None:
        return width, max(1, round(width * base_h / base_w))
    if width is None:
        return max(1, round(height * base_w / base_h)), height
    return width, height


def _check_lens(fovy=None, sensorsize=None, focal=None, principal=None) -> dict:
    """A camera's own intrinsics (see :class:`DepthCamera`), checked: the arguments of
    :func:`~raysensor.sensors.rays.lens_intrinsics`."""
    if sensorsize is None:
        if focal is not None or principal is not None:
            raise ValueError("focal and principal need sensorsize (x, y in length units)")
        fovy = 45.0 if fovy is None else _check_real("fovy", fovy)
        if not 0 < fovy < 180:
            raise ValueError(f"fovy must be in (0, 180) degrees, got {fovy}")
        return dict(fovy=fovy)
    if fovy is not None:
        raise ValueError("give fovy, or sensorsize with focal: not both")
    if focal is None:
        raise ValueError("sensorsize needs focal (x, y in length units)")
    args = dict(sensorsize=check_vector("sensorsize", sensorsize, 2), focal=check_vector("focal", focal, 2),
                principal=check_vector("principal", (0, 0) if principal is None else principal, 2))
    if not np.all(args["sensorsize"] > 0) or not np.all(args["focal"] > 0):
        raise ValueError(f"sensorsize and focal must be positive, got {sensorsize} and {focal}")
    return args


def _check_real(name: str, value, *, allow_none: bool = False, positive: bool = False) -> float | None:
    if value is None and allow_none:
        return None
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a real number{' or None' if allow_none else ''}, got {type(value).__name__}")
    if positive and not value > 0:
        raise ValueError(f"{name} must be > 0, got {value}")
    return float(value)


def _check_limits(min_range, max_range, no_hit) -> tuple[float | None, float | None, float]:
    """The bare cast's (min_range, max_range, no_hit), checked (see :class:`DepthCamera`)."""
    min_range = _check_real("min_range", min_range, allow_none=True)
    max_range = _check_real("max_range", max_range, allow_none=True, positive=True)
    if min_range is not None and not min_range >= 0:
        raise ValueError(f"min_range must be >= 0, got {min_range}")
    return min_range, max_range, _check_real("no_hit", no_hit)


def _check_supersample(supersample) -> int:
    if isinstance(supersample, (bool, np.bool_)) or not isinstance(supersample, (int, np.integer)):
        raise TypeError(f"supersample must be an int >= 1, got {type(supersample).__name__}")
    if supersample < 1:
        raise ValueError(f"supersample must be >= 1, got {supersample}")
    return int(supersample)


class DepthCamera(CastSensor, RebuildOnLoad):
    """A depth camera that casts one ray per pixel (or ``supersample**2``) from a MuJoCo camera.

    Pixel rays follow MuJoCo: rows from the top, pixel centres at +0.5, the camera looks along -z of
    ``data.cam_xmat`` whose columns are right, up and backward; intrinsics as
    :func:`~raysensor.sensors.rays.intrinsics`.
    A perspective pixel's ray starts at the camera with camera-frame direction
    ``((col + 0.5 - cx) / fx, -(row + 0.5 - cy) / fy, -1)``, normalised; an orthographic pixel's ray
    starts at ``((col + 0.5 - cx) / fx, -(row + 0.5 - cy) / fy, 0)`` with direction ``(0, 0, -1)``.

    camera: a name or id. width, height: pixels (see :func:`image_size`): default the camera's
      ``resolution``, or 320 x 240 (mujoco.Renderer's default) where the camera declares none; given
      one side, the other keeps that aspect ratio.
    geomgroup, flg_static: the :class:`Scene`'s filters (mj_ray's rules; default: every group, static
      geoms included). ``geomgroup=(1, 1, 1, 0, 0, 0)`` sees what mujoco.Renderer draws by default.
    bodyexclude, subtree, geomexclude: what the rays skip (see :func:`raysensor.inside.exclusion`).
      ``bodyexclude="auto"`` (the default) skips, on each render, exactly the geoms whose solid contains
      the camera (:func:`raysensor.inside.geoms_containing`, a mesh by its triangles), as the renderer's
      back-face culling lets a camera see out of them; never the rest of their body. A warning names
      each such geom once. -1 skips nothing; a body or a list of bodies skips their geoms; ``subtree``
      a body and its descendants; ``geomexclude`` a list of geoms. MuJoCo's camera rangefinder skips
      ``cam_bodyid``: pass ``bodyexclude=int(model.cam_bodyid[cam])`` to reproduce that.
    min_range: hits nearer than this along the ray (model length units) read as no hit; None: none.
    max_range: hits farther than this along the ray (model length units) read as no hit; None: no limit.
    no_hit: the depth and range value where nothing is hit (default +inf).
    supersample: k >= 1 casts k x k sub-pixel rays on a regular grid inside each pixel; a pixel is hit
      if any sub-ray hits, and the sub-ray with the smallest depth supplies all of its fields (the
      nearest surface). k = 1 casts exactly MuJoCo's pixel-centre rays.
    effects: a list of :mod:`raysensor.effects` applied per pixel (after the supersampling pick) by one
      kernel built for exactly those effects, their draws keyed by (``seed``, world index, pixel index,
      :attr:`frame`); range limits and fills then come from :class:`~raysensor.effects.RangeLimits`,
      not ``max_range``/``no_hit``. Noise acts on the range along the pixel's ray; depth is that range
      times the ray's cosine to the optical axis (fills are the same in depth and range). No effects:
      the bare cast. :attr:`frame` counts renders (one per :meth:`render` call; set it to replay one).
      With :class:`~raysensor.effects.BeamDivergence` (``supersample`` must be 1) each pixel casts the
      sub-rays of its cone and keeps the return the mode picks: range, depth and point of that sub-ray.

    Mounting: the camera's own frame, or with ``body=`` or ``site=`` (a name or id) that frame; ``pos``
      (metres) and ``quat`` (w, x, y, z) offset the camera in that frame (see
      :class:`raysensor.mount.Mount`), as MJCF places a child camera. With a model camera the
      intrinsics and resolution are its own. Without one (``camera=None``, on a body or site) the camera
      has its own, as MJCF gives a camera's: ``fovy`` (degrees, default 45), or ``sensorsize`` and
      ``focal`` (x, y in length units) with ``principal`` (x, y; default 0, 0, an offset from the image
      centre); the image is 320 x 240 unless ``width``/``height`` say otherwise. It looks along -z of
      its frame, y up. "The camera's pose" below is the mounted frame.

    A camera pickles as its model and arguments (and :attr:`frame`) and is rebuilt on load; it renders
    MjData made from its own model or an equal copy of it (a pickled MjData's).
    """

    _pickled_state = ("frame",)

    def __init__(self, model: mujoco.MjModel, camera: str | int | None = None, width: int | None = None,
                 height: int | None = None, *, geomgroup=None, flg_static: bool = True,
                 bodyexclude="auto", subtree: str | int | None = None, geomexclude=(),
                 min_range: float | None = None, max_range: float | None = None,
                 no_hit: float = np.inf, supersample: int = 1, effects: Sequence = (), seed: int = 0,
                 precision: str = "float32", device: str = "cpu", body: str | int | None = None,
                 site: str | int | None = None, pos=None, quat=None, fovy: float | None = None, sensorsize=None,
                 focal=None, principal=None) -> None:
        if not isinstance(model, mujoco.MjModel):
            raise TypeError(f"model must be a mujoco.MjModel, got {type(model).__name__}")
        self._init_kwargs = dict(model=model, camera=camera, width=width, height=height, geomgroup=geomgroup,
                                 flg_static=flg_static, bodyexclude=bodyexclude, subtree=subtree,
                                 geomexclude=geomexclude, min_range=min_range, max_range=max_range, no_hit=no_hit,
                                 supersample=supersample, effects=effects, seed=seed, precision=precision,
                                 device=device, body=body, site=site, pos=pos, quat=quat, fovy=fovy,
                                 sensorsize=sensorsize, focal=focal, principal=principal)
        self.model = model
        lens = {k: v for k, v in (("fovy", fovy), ("sensorsize", sensorsize), ("focal", focal),
                                  ("principal", principal)) if v is not None}
        self._place(camera, body, site, pos, quat, width, height, lens)
        self.scene = Scene(model, geomgroup, flg_static, precision=precision, device=device)
        self._exclusion(bodyexclude, subtree, geomexclude)
        self.min_range, self.max_range, self.no_hit = _check_limits(min_range, max_range, no_hit)
        self.supersample = _check_supersample(supersample)
        self.motion, effects = split_motion(effects)
        self.effects = prepare(model, effects, seed, precision=precision, device=device,
                               camera=None if self.orthographic else (*self.intrinsics, self.width))
        self._check_effects()
        self.frame = 0
        self.origins, self.directions = pixel_rays(self.intrinsics, self.orthographic, np.arange(self.width) + 0.5,
                                                   np.arange(self.height) + 0.5)
        """(H, W, 3) camera-frame origins (zeros for a perspective camera) and unit directions of the
        pixel-centre rays."""
        self._fixed = self._pixel_rays(precision)
        # the cast rays, float64 and in the kernel's precision (the benchmarks cast them bare)
        self._rays, self._cast_rays = self._fixed.rays, self._fixed.directions

    def _place(self, camera, body, site, pos, quat, width, height, lens: dict) -> None:
        """The camera's mount, image size (pixels) and intrinsics: a model camera's, or its own ``lens``."""
        if body is not None and site is not None:
            raise ValueError("a DepthCamera mounts on a camera, body= or site=: give body= or site=, not both")
        frame = ("body", body) if body is not None else ("site", site) if site is not None else None
        if camera is None:
            if frame is None:
                raise ValueError("a DepthCamera needs a model camera, or body= or site= with its own intrinsics "
                                 "(fovy=, or sensorsize= and focal=)")
            self.camid = None
            self.mount = Mount(self.model, *frame, pos, quat)
            self.name = self.mount.name
            self.orthographic = False
            self.width, self.height = resolution_size((1, 1), width, height)
            self.intrinsics = lens_intrinsics(self.width, self.height, **_check_lens(**lens))
            return
        if lens:
            raise ValueError(f"{', '.join(lens)}: a model camera has its own intrinsics; these are for a camera "
                             "without one (camera=None, on body= or site=)")
        model = self.model
        self.camid = object_id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera, "camera")
        self.name = model.camera(self.camid).name or str(self.camid)
        self.mount = Mount(model, *(frame or ("camera", self.camid)), pos, quat)
        self.orthographic = bool(model.cam_projection[self.camid] == mujoco.mjtProjection.mjPROJ_ORTHOGRAPHIC)
        self.width, self.height = image_size(model, self.camid, width, height)
        self.intrinsics = intrinsics(model, self.camid, self.width, self.height)

    def _check_effects(self) -> None:
        """Refuse effects this camera cannot combine."""
        if self.motion is not None:
            if self.motion.readout_time is None:
                raise ValueError("a DepthCamera's MotionDistortion takes readout_time (seconds), not rotation_rate")
            if self.effects is not None and self.effects.divergence is not None:
                raise ValueError("MotionDistortion works without BeamDivergence")
        if self.effects is not None and (self.min_range is not None or self.max_range is not None
                                         or self.no_hit != np.inf):
            raise ValueError("min_range/max_range/no_hit: with effects, give them as RangeLimits(min_range=..., "
                             "max_range=..., no_return=...) in effects")

    def _pixel_rays(self, precision: str) -> Rays:
        """The cast rays, row-major by pixel, each pixel's sub-rays consecutive: its k x k supersampling
        grid, or with BeamDivergence its cone about the pixel-centre ray."""
        k, width, height = self.supersample, self.width, self.height
        sub = (np.arange(k) + 0.5) / k
        grid = pixel_rays(self.intrinsics, self.orthographic, (np.arange(width)[:, None] + sub).ravel(),
                          (np.arange(height)[:, None] + sub).ravel())
        # (H*k, W*k, 3) -> (H, W, k, k, 3): a pixel's sub-rays contiguous
        origins, rays = (a.reshape(height, k, width, k, 3).transpose(0, 2, 1, 3, 4).reshape(-1, 3) for a in grid)
        nsub = k * k  # cast rays per pixel
        div = None if self.effects is None else self.effects.divergence
        if div is not None:  # each pixel's sub-rays in its divergence cone
            if k > 1:
                raise ValueError("supersample: with BeamDivergence each pixel already casts its sub-rays; use 1")
            rays, origins, nsub = cone_rays(rays, div), np.repeat(origins, div.subrays, axis=0), div.subrays
        cos = -rays[:, 2]  # depth = range * cos
        # one ray per pixel: their cosines in the output precision (for depth)
        self._cos_image = cos.reshape(height, width).astype(PRECISIONS[precision][1]) if nsub == 1 else None
        offsets = group = None
        if self.motion is not None:  # a rolling shutter: the rows read top to bottom; each cast ray's row
            offsets = np.arange(height) / height * self.motion.readout_time
            group = np.arange(len(rays)) // nsub // width
        return Rays(origins, rays, precision, subrays=nsub, axial=cos, image_width=width * nsub, offsets=offsets,
                    group=group, runs=True)

    def _rays_at(self, frame: int) -> Rays:
        """The pixel rays, the same every frame."""
        return self._fixed

    def render(self, data: mujoco.MjData | Sequence[mujoco.MjData], *, end=None, world=None,
               worlds: Sequence[int] | None = None, threads: int | None = None) -> DepthFrame:
        """Render one MjData -> (H, W) fields, or a sequence of B MjData -> (B, H, W) fields.

        The caller has run ``mj_forward`` or ``mj_kinematics``; camera poses are read from
        ``data.cam_xpos`` / ``data.cam_xmat``. All worlds and pixels are cast in one call.
        end: with MotionDistortion, the MjData (one per world) when the last row is read; required then.
        world: the world index (an int, or one per MjData) keying the effects' draws; default 0, or
        0..B-1 for a batch. worlds: in a batch, the indices of the MjData to render (say, the
        environments that reset), in that order -> (len(worlds), H, W) fields, each as in the whole
        batch. threads: as :meth:`Scene.cast`.
        """
        return self._sense(data, end, world, worlds, threads)

    def _result(self, returns: Returns, batched: bool) -> DepthFrame:
        """The DepthFrame of a render's returns, StereoDepth's edge dropout applied on the image."""
        r, rays = returns, returns.rays
        shape = (len(r.dist), self.height, self.width, *r.dist.shape[2:])
        dist, geomid, normal = r.dist.reshape(shape), r.geomid.reshape(shape), r.normal.reshape(*shape, 3)
        status, intensity, time = (None if a is None else a.reshape(shape) for a in (r.status, r.intensity, r.time))
        if r.ray is None:  # one ray a pixel: the same in every world
            directions, origins, cos = rays.rays, rays.origins, self._cos_image
            image = (self.height, self.width, 3)
        else:
            directions, origins = np.take(rays.rays, r.ray, axis=0), np.take(rays.origins, r.ray, axis=0)
            cos, image = (-directions[:, 2]).astype(dist.dtype).reshape(shape), (*shape, 3)
        if status is not None:
            self.effects.drop_shadow(dist, status, geomid, normal, intensity, cos)
        return DepthFrame(dist, geomid, normal, directions.reshape(image), cos,
                          origins.reshape(image) if self.orthographic else None, r.pos, r.rot, self.no_hit, batched,
                          status, intensity, time, model=self.model)
