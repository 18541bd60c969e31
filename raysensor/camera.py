"""DepthCamera: MuJoCo camera intrinsics -> pixel rays -> depth, range, segmentation, normals, points."""

from __future__ import annotations

from collections.abc import Sequence
from functools import cached_property

import mujoco
import numpy as np

from . import cloud
from .launch import PRECISIONS
from .effects import Status, cone_rays, prepare, select_worlds, split_motion, sweep_poses, sweep_rays, world_indices
from .guards import RebuildOnLoad
from .inside import cast_excluding
from .mount import Mount, MountedSensor, _vector
from .scene import Readings, Scene, object_id

DEFAULT_SIZE = (320, 240)  # mujoco.Renderer's default (width, height)


class DepthFrame:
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
    def bodyid(self) -> np.ndarray:
        """(H, W) int32 body id (``geom_bodyid``) of each pixel's geom, -1 where nothing is hit."""
        return cloud.label(self.model, self.geomid, "bodyid")

    @property
    def matid(self) -> np.ndarray:
        """(H, W) int32 material id (``geom_matid``) of each pixel's geom, -1 where nothing is hit or it has
        none."""
        return cloud.label(self.model, self.geomid, "matid")

    @property
    def group(self) -> np.ndarray:
        """(H, W) int32 geom group (``geom_group``) of each pixel's geom, -1 where nothing is hit."""
        return cloud.label(self.model, self.geomid, "group")

    @property
    def hit(self) -> np.ndarray:
        """True where the pixel has a return."""
        return self._one(self._geomid >= 0 if self._status is None else self._status == Status.HIT)

    def cloud(self, frame: str = "sensor", misses: str = "drop", labels=(), world: int | None = None) -> np.ndarray:
        """The pixels as a (M,) structured array with a ROS PointCloud2's fields, rows from the top
        (see :meth:`raysensor.lidar.Scan.cloud`): x, y, z float32 in the camera frame of ``cam_xmat``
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


def intrinsics(model: mujoco.MjModel, camid: int, width: int, height: int) -> tuple[float, float, float, float]:
    """Pixel focal lengths and principal point ``(fx, fy, cx, cy)`` as MuJoCo's renderer draws the camera.

    ``fovy`` cameras: ``fx = fy = height / (2 tan(fovy / 2))``, ``(cx, cy) = (width / 2, height / 2)``.
    ``sensorsize``/``focal``/``principal`` cameras (``cam_intrinsic = [fx, fy, px, py]`` in length units):
    ``fx = focal_x / sensor_x * width``, ``fy = focal_y / sensor_y * height``,
    ``cx = width / 2 - px / sensor_x * width``, ``cy = height / 2 - py / sensor_y * height`` (rows from
    the top): the principal point is an offset from the image centre. MuJoCo's camera rangefinder
    sensor instead takes ``cx = px / sensor_x * width``, ``cy = py / sensor_y * height`` (from the
    top-left corner); a camera with ``principal = sensorsize / 2 - p`` here reproduces a rangefinder
    camera with ``principal = p``.
    Orthographic cameras (``fovy`` is the view's height in length units): ``fx = fy = height / fovy``
    pixels per length unit, ``(cx, cy) = (width / 2, height / 2)``. MuJoCo's camera rangefinder instead
    spreads the width over ``fovy`` too (``fx = width / fovy``); the two agree for square images.
    """
    if model.cam_projection[camid] == mujoco.mjtProjection.mjPROJ_ORTHOGRAPHIC:
        f = height / float(model.cam_fovy[camid])
        return f, f, width / 2, height / 2
    return lens_intrinsics(width, height, float(model.cam_fovy[camid]), model.cam_sensorsize[camid],
                           model.cam_intrinsic[camid][:2], model.cam_intrinsic[camid][2:])


def lens_intrinsics(width: int, height: int, fovy: float = 45.0, sensorsize=None, focal=None, principal=None
                    ) -> tuple[float, float, float, float]:
    """:func:`intrinsics` of a perspective camera given as MJCF gives one: ``fovy`` (degrees), or
    ``sensorsize`` (x, y) with ``focal`` (x, y) and ``principal`` (x, y; default 0, 0), all in length
    units (a non-zero ``sensorsize`` takes precedence over ``fovy``, as in MuJoCo)."""
    sensor = np.zeros(2) if sensorsize is None else np.asarray(sensorsize, dtype=np.float64)
    if sensor[0] and sensor[1]:
        focal_x, focal_y = np.asarray(focal, dtype=np.float64)
        px, py = np.zeros(2) if principal is None else np.asarray(principal, dtype=np.float64)
        return (focal_x / sensor[0] * width, focal_y / sensor[1] * height,
                width / 2 - px / sensor[0] * width, height / 2 - py / sensor[1] * height)
    f = 0.5 * height / np.tan(np.radians(fovy) / 2)
    return f, f, width / 2, height / 2


def pixel_rays(intrinsics: tuple[float, float, float, float], orthographic: bool, cols: np.ndarray,
               rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Camera-frame (origins, unit directions), each (len(rows), len(cols), 3), of the rays through the
    image points (col, row), in pixels from the top-left corner (a pixel's centre is at +0.5), for
    intrinsics (fx, fy, cx, cy). Perspective: from the origin along ``((col - cx)/fx, -(row - cy)/fy, -1)``;
    orthographic (fx, fy in pixels per length unit): from ``((col - cx)/fx, -(row - cy)/fy, 0)`` along -z."""
    fx, fy, cx, cy = intrinsics
    x, y = np.meshgrid((cols - cx) / fx, -(rows - cy) / fy)
    zero, one = np.zeros_like(x), np.ones_like(x)
    if orthographic:
        return np.stack([x, y, zero], -1), np.stack([zero, zero, -one], -1)
    d = np.stack([x, y, -one], -1)
    return np.stack([zero] * 3, -1), d / np.linalg.norm(d, axis=-1, keepdims=True)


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
    """A camera's own intrinsics (see :class:`DepthCamera`), checked: the arguments of :func:`lens_intrinsics`."""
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
    args = dict(sensorsize=_vector("sensorsize", sensorsize, 2), focal=_vector("focal", focal, 2),
                principal=_vector("principal", (0, 0) if principal is None else principal, 2))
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


class DepthCamera(MountedSensor, RebuildOnLoad):
    """A depth camera that casts one ray per pixel (or ``supersample**2``) from a MuJoCo camera.

    Pixel rays follow MuJoCo: rows from the top, pixel centres at +0.5, the camera looks along -z of
    ``data.cam_xmat`` whose columns are right, up and backward; intrinsics as :func:`intrinsics`.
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
        if body is not None and site is not None:
            raise ValueError("a DepthCamera mounts on a camera, body= or site=: give body= or site=, not both")
        frame = ("body", body) if body is not None else ("site", site) if site is not None else None
        lens = {k: v for k, v in (("fovy", fovy), ("sensorsize", sensorsize), ("focal", focal),
                                  ("principal", principal)) if v is not None}
        if camera is None:
            if frame is None:
                raise ValueError("a DepthCamera needs a model camera, or body= or site= with its own intrinsics "
                                 "(fovy=, or sensorsize= and focal=)")
            self.camid = None
            self.mount = Mount(model, *frame, pos, quat)
            self.name = self.mount.name
            self.orthographic = False
            self.width, self.height = resolution_size((1, 1), width, height)
            lens_args = _check_lens(**lens)
        else:
            if lens:
                raise ValueError(f"{', '.join(lens)}: a model camera has its own intrinsics; these are for a camera "
                                 "without one (camera=None, on body= or site=)")
            self.camid = object_id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera, "camera")
            self.name = model.camera(self.camid).name or str(self.camid)
            self.mount = Mount(model, *(frame or ("camera", self.camid)), pos, quat)
            self.orthographic = bool(model.cam_projection[self.camid] == mujoco.mjtProjection.mjPROJ_ORTHOGRAPHIC)
            self.width, self.height = image_size(model, self.camid, width, height)
        self.model = model
        self.scene = Scene(model, geomgroup, flg_static, precision=precision, device=device)
        self._exclusion(bodyexclude, subtree, geomexclude)
        self.min_range = _check_real("min_range", min_range, allow_none=True)
        self.max_range = _check_real("max_range", max_range, allow_none=True, positive=True)
        if self.min_range is not None and not self.min_range >= 0:
            raise ValueError(f"min_range must be >= 0, got {min_range}")
        self.no_hit = _check_real("no_hit", no_hit)
        if isinstance(supersample, (bool, np.bool_)) or not isinstance(supersample, (int, np.integer)):
            raise TypeError(f"supersample must be an int >= 1, got {type(supersample).__name__}")
        if supersample < 1:
            raise ValueError(f"supersample must be >= 1, got {supersample}")
        self.supersample = int(supersample)
        self.intrinsics = (intrinsics(model, self.camid, self.width, self.height) if self.camid is not None else
                           lens_intrinsics(self.width, self.height, **lens_args))
        self.motion, effects = split_motion(effects)
        self.effects = prepare(model, effects, seed, precision=precision, device=device,
                               camera=None if self.orthographic else (*self.intrinsics, self.width))
        if self.motion is not None:
            if self.motion.readout_time is None:
                raise ValueError("a DepthCamera's MotionDistortion takes readout_time (seconds), not rotation_rate")
            if self.effects is not None and self.effects.divergence is not None:
                raise ValueError("MotionDistortion works without BeamDivergence")
        if self.effects is not None and (self.min_range is not None or self.max_range is not None
                                         or self.no_hit != np.inf):
            raise ValueError("min_range/max_range/no_hit: with effects, give them as RangeLimits(min_range=..., "
                             "max_range=..., no_return=...) in effects")
        self.frame = 0

        k = self.supersample
        self.origins, self.directions = pixel_rays(self.intrinsics, self.orthographic, np.arange(self.width) + 0.5, np.arange(self.height) + 0.5)
        """(H, W, 3) camera-frame origins (zeros for a perspective camera) and unit directions of the
        pixel-centre rays."""
        sub = (np.arange(k) + 0.5) / k
        rays = pixel_rays(self.intrinsics, self.orthographic, (np.arange(self.width)[:, None] + sub).ravel(),
                                (np.arange(self.height)[:, None] + sub).ravel())
        # (H*k, W*k, 3) -> (H, W, k, k, 3): the cast rays, a pixel's sub-rays contiguous
        self._origins, self._rays = (
            a.reshape(self.height, k, self.width, k, 3).transpose(0, 2, 1, 3, 4).reshape(-1, 3) for a in rays)
        self._nsub = k * k  # cast rays per pixel
        div = None if self.effects is None else self.effects.divergence
        if div is not None:  # each pixel's sub-rays in its divergence cone
            if k > 1:
                raise ValueError("supersample: with BeamDivergence each pixel already casts its sub-rays; use 1")
            self._rays, self._origins = cone_rays(self._rays, div), np.repeat(self._origins, div.subrays, axis=0)
            self._nsub = div.subrays
        self._cos = -self._rays[:, 2]  # depth = range * cos
        # one ray per pixel: their cosines in the output precision (for depth)
        self._cos_image = (self._cos.reshape(self.height, self.width).astype(PRECISIONS[precision][1])
                           if self._nsub == 1 else None)
        self._cast_rays = self._rays.astype(PRECISIONS[precision][1])  # in the kernel's precision, converted once
        if self.motion is not None:  # a rolling shutter: the rows read top to bottom; each cast ray's row
            self._offsets = np.arange(self.height) / self.height * self.motion.readout_time
            self._row_of_ray = np.arange(len(self._rays)) // self._nsub // self.width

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
        if worlds is not None:
            data, world, end = select_worlds(data, worlds, world, end)
        batched = not isinstance(data, mujoco.MjData)
        worlds = list(data) if batched else [data]
        if self.motion is None and end is not None:
            raise ValueError("end is for a DepthCamera with MotionDistortion among its effects")
        keys = world_indices(world, len(worlds), batched)
        pos, rot = self._check_worlds(worlds)  # (B, 3), (B, 3, 3)
        excluded = self._excluded(worlds, pos)
        count, self.frame = self.frame, self.frame + 1
        times = world_dirs = None
        if self.motion is not None:  # each row cast from the camera's pose at its time, the geoms posed then
            fraction, pos, rot, times = sweep_poses(worlds, end, self._offsets, lambda d: self.mount.pose(d)[0],
                                                    lambda d: self.mount.pose(d)[1])  # per row
            ends = [end] if isinstance(end, mujoco.MjData) else list(end)
            self._check_worlds(ends)
            rows = (self.height, -1, 3)  # the cast rays by row: each row a group
            pnt, world_dirs = (a.reshape(len(worlds), -1, 3) for a in
                               sweep_rays(pos, rot, self._origins.reshape(rows), self._rays.reshape(rows)))
            hits = cast_excluding(self.scene, worlds, ends, batched, excluded, lambda i, poses: self.scene.cast(
                pnt[i], world_dirs[i], poses=poses, time=fraction[self._row_of_ray], threads=threads))
            times = np.repeat(times, self.width, axis=1)
        else:
            if self.orthographic:  # parallel rays from the image plane: one origin per ray
                pnt = pos[:, None] + self._origins @ rot.transpose(0, 2, 1)
                vec = np.broadcast_to(-rot[:, None, :, 2], pnt.shape)
                hits = cast_excluding(self.scene, worlds, None, batched, excluded, lambda i, poses: self.scene.cast(
                    pnt[i], vec[i], poses=poses, threads=threads))
            elif self._nsub == 1 and self.effects is not None and self.effects.divergence is None:
                # one ray a pixel: the effects applied in the cast kernel, as each ray is written
                hits = cast_excluding(self.scene, worlds, None, batched, excluded, lambda i, poses:
                                      self.scene.cast_frame_readings(
                                          pos[i], rot[i], self._cast_rays, self.effects, keys[i], count, poses=poses, image_width=self.width, threads=threads))
            else:
                hits = cast_excluding(self.scene, worlds, None, batched, excluded, lambda i, poses:
                                      self.scene.cast_frame(pos[i], rot[i], self._cast_rays, poses=poses,
                                                            image_width=self.width * self._nsub, threads=threads))
        return self._finish(hits, pos, rot, keys, count, batched, threads, world_dirs, times)

    def frame_cast(self, data: mujoco.MjData, world: int = 0):
        """This camera's part of a cast of several sensors of one MjData in one launch
        (:meth:`Scene.cast_frames`): ``(frame, effects, finish)``, where ``frame`` is the cast's frame tuple and
        ``finish(hits)`` makes the :class:`DepthFrame` from its hits (as :meth:`render` would, the
        frame counter advanced here), with ``effects`` between them: what the cast applies for it (or
        None); None where this camera casts on its own (MotionDistortion, or an orthographic
        projection)."""
        if self.motion is not None or self.orthographic:
            return None
        keys = world_indices(world, 1, False)
        pos, rot = self._check_worlds([data])
        excluded = self._excluded([data], pos)[0]
        count, self.frame = self.frame, self.frame + 1
        fused = self._nsub == 1 and self.effects is not None and self.effects.divergence is None
        return ((pos[0], rot[0], self._cast_rays, -1, self.width * self._nsub),
                (self.effects, keys[0], count) if fused else None,
                lambda hits: self._finish(hits, pos, rot, keys, count, False, None), excluded)

    def _finish(self, hits, pos: np.ndarray, rot: np.ndarray, keys: np.ndarray, count: int, batched: bool,
                threads: int | None, world_dirs: np.ndarray | None = None, times: np.ndarray | None = None
                ) -> DepthFrame:
        """The DepthFrame of a cast's hits of B worlds (RayHits, or Readings with the effects applied):
        sub-rays picked, and the effects applied where the cast did not."""
        B, P, k2 = len(pos), self.height * self.width, self._nsub
        # the cast's fresh output arrays become the frame's (edited in place); misses already read
        # geomid -1 and normal 0
        dist, geomid = hits[0].reshape(B, P, k2), hits.geomid.reshape(B, P, k2)  # RayHits.dist or Readings.range
        normal = hits.normal.reshape(B, P, k2, 3)
        if self.min_range is not None or self.max_range is not None:
            lost = (dist < (self.min_range or 0.0)) | (dist > (np.inf if self.max_range is None else self.max_range))
            geomid[lost], normal[lost] = -1, 0
        rays, starts = self._rays, self._origins if self.orthographic else None  # (P * k2, 3)
        shape = (B, self.height, self.width)
        if k2 > 1:  # each pixel's nearest hitting sub-ray (or the returns divergence picks), by flat index
            if self.effects is None or self.effects.divergence is None:
                sub = np.argmin(np.where(geomid < 0, np.inf, dist * self._cos.reshape(P, k2)), axis=-1)
                pick, found = np.arange(B * P) * k2 + sub.ravel(), None
            else:
                pick, found = self.effects.pick_returns(dist.reshape(B, -1), geomid.reshape(B, -1),
                                                        normal.reshape(B, -1, 3), self._cast_rays, rot, threads)
                if self.effects.divergence.returns is not None:  # a trailing axis of returns
                    shape = (*shape, self.effects.divergence.returns)
                pick = pick.ravel()
            dist, geomid = np.take(dist, pick), np.take(geomid, pick)
            normal = np.take(normal.reshape(-1, 3), pick, axis=0)
            if found is not None:
                geomid[~found.ravel()], normal[~found.ravel()] = -1, 0
            ray = pick % (P * k2)
            rays, starts = np.take(rays, ray, axis=0), None if starts is None else np.take(starts, ray, axis=0)
        status = intensity = None
        if isinstance(hits, Readings):  # the effects were applied in the cast
            status = hits.status.reshape(shape)
            intensity = hits.intensity.reshape(shape) if self.effects.intensity else None
        elif self.effects is not None and world_dirs is not None:  # world-frame directions: no rotation
            chosen = world_dirs.reshape(B, P, k2, 3)[:, :, 0] if k2 == 1 else \
                np.take(world_dirs.reshape(-1, 3), pick, axis=0)
            dist, status, intensity = self.effects.apply(
                dist.reshape(B, -1), geomid.reshape(B, -1), normal.reshape(B, -1, 3),
                chosen.reshape(-1, 3).astype(self._cast_rays.dtype), P, np.eye(3)[None], 0, keys, count,
                threads=threads)
        elif self.effects is not None:
            shared = k2 == 1  # one pixel ray each: the same in every world
            dist, status, intensity = self.effects.apply(
                dist.reshape(B, -1), geomid.reshape(B, -1), normal.reshape(B, -1, 3),
                self._cast_rays if shared else rays, 0 if shared else dist.size // B, rot, 1, keys, count,
                threads=threads)
        image = (self.height, self.width, 3) if k2 == 1 else (*shape, 3)
        cos = self._cos_image if k2 == 1 else (-rays[:, 2]).astype(dist.dtype).reshape(shape)
        if status is not None:
            self.effects.drop_shadow(dist.reshape(shape), status.reshape(shape), geomid.reshape(shape),
                                     normal.reshape(*shape, 3), None if intensity is None else intensity.reshape(shape),
                                     cos)
        return DepthFrame(dist.reshape(shape), geomid.reshape(shape), normal.reshape(*shape, 3), rays.reshape(image),
                          cos, None if starts is None else starts.reshape(image), pos, rot, self.no_hit, batched,
                          None if status is None else status.reshape(shape),
                          None if intensity is None else intensity.reshape(shape),
                          None if times is None else times.reshape(shape), model=self.model)


def world_pixel_rays(model: mujoco.MjModel, data: mujoco.MjData, camera: int | str, width: int, height: int,
                     ) -> tuple[np.ndarray, np.ndarray]:
    """(pnt, vec), each (height*width, 3): world-frame origins and unit directions of the pixel-centre
    rays of ``camera``, row-major from the top-left, as :class:`DepthCamera` casts them."""
    cam = DepthCamera(model, camera, width, height)
    rot = data.cam_xmat[cam.camid].reshape(3, 3)
    return data.cam_xpos[cam.camid] + cam.origins.reshape(-1, 3) @ rot.T, cam.directions.reshape(-1, 3) @ rot.T
