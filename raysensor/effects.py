"""Opt-in sensor effects: range limits with a per-ray status, range noise, quantisation, dropout and
intensity, applied after the cast by one Warp kernel built for exactly the effects a sensor uses;
beam divergence, which changes the rays a sensor casts.

A sensor given ``effects=[...]`` builds an :class:`Effects` once; each scan/render then runs the cast
and one launch of the effects kernel over its outputs. A sensor with no effects runs the bare cast.

Per ray, in this order (d: the cast's distance along the unit ray, metres; u: the world-frame unit
ray direction; n: the surface normal; g: the geom hit):

0. :class:`BeamDivergence` (done by the sensor, before the kernel): the ray is the sub-ray hit that
   the return mode picks among the beam's sub-rays;
1. no hit -> status ``NO_RETURN`` (no effect draws anything for it);
2. :class:`Intensity`: ``I = reflectivity[g] * |n . u| * exp(-attenuation * d) [/ d^2]`` (true d);
3. :class:`Dropout`, then :class:`IntensityDropout` -> status ``DROPPED``;
4. :class:`RangeNoise`: ``d += bias + sigma(d) * z``, ``sigma(d) = s0 + s1 d + s2 d^2``, z ~ N(0, 1):
   the point moves along its ray; :class:`StereoDepth`: the depth ``z = d cos`` (cos: the pixel ray's
   to the optical axis) gets ``z^2 subpixel / (f baseline) * z'``, z' ~ N(0, 1), along the ray;
5. :class:`Quantization`: ``d = resolution * round(d / resolution)`` (halves away from zero);
6. :class:`RangeLimits` on the measured d: ``d > max_range`` -> ``BEYOND_MAX``, ``d < min_range`` ->
   ``TOO_NEAR``; StereoDepth's on the measured depth ``d cos``;
7. the reading is d where the status is ``HIT``, else the status's fill (:class:`RangeLimits`; the
   defaults +inf / +inf / -inf / NaN are used when no RangeLimits is given; StereoDepth's invalid
   value for all); geomid -1, normal 0 and intensity 0 where the status is not ``HIT``;
8. StereoDepth's edge dropout (done by the camera, on the image): pixels the second imager cannot
   see -> ``DROPPED``.

Reproducibility: every draw is keyed by (seed, world index, ray index, frame counter) through
``wp.rand_init`` and a separate stream per effect, so the numbers do not depend on the batch size,
the thread count, the slicing or which other effects are on (tested on the CPU; the kernel is built
with ``fuse_fp=False`` as the cast is, so CUDA should give the same bits, untested here).
"""

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
import warp as wp

from .checks import check_threads
from .kernels.effects import Status, effects_kernel, params_struct
from .kernels.launch import launch_sliced
from .kernels.types import EFFECTS_TILE, PRECISIONS


def _real(name: str, value, *, low: float | None = None, high: float | None = None, strict_low: bool = False,
          allow_inf: bool = False, allow_nan: bool = False) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
    value = float(value)
    if math.isnan(value):
        if allow_nan:
            return value
        raise ValueError(f"{name} must not be NaN")
    if math.isinf(value) and not allow_inf:
        raise ValueError(f"{name} must be finite, got {value}")
    if low is not None and (value <= low if strict_low else value < low):
        raise ValueError(f"{name} must be {'>' if strict_low else '>='} {low}, got {value}")
    if high is not None and value > high:
        raise ValueError(f"{name} must be <= {high}, got {value}")
    return value


def _validate(obj, **rules) -> None:
    for name, kw in rules.items():
        object.__setattr__(obj, name, _real(f"{type(obj).__name__}.{name}", getattr(obj, name), **kw))


@dataclass(frozen=True)
class RangeLimits:
    """Readings outside ``[min_range, max_range]`` (metres, measured range) lose their return; fills
    (any float) are the range values written for each status other than HIT (REP 117 defaults)."""

    min_range: float = 0.0
    max_range: float = math.inf
    no_return: float = math.inf
    beyond_max: float = math.inf
    too_near: float = -math.inf
    dropped: float = math.nan

    def __post_init__(self) -> None:
        _validate(self, min_range=dict(low=0.0), max_range=dict(low=0.0, allow_inf=True),
                  **{f: dict(allow_inf=True, allow_nan=True)
                     for f in ("no_return", "beyond_max", "too_near", "dropped")})
        if self.min_range > self.max_range:
            raise ValueError(f"RangeLimits.min_range ({self.min_range}) must not exceed max_range ({self.max_range})")


@dataclass(frozen=True)
class RangeNoise:
    """Gaussian range noise along the ray: ``d + bias + (s0 + s1 d + s2 d^2) z``, z ~ N(0, 1).
    s0 and bias in metres, s1 dimensionless, s2 in 1/metre; sigma is taken at the true range."""

    s0: float = 0.0
    s1: float = 0.0
    s2: float = 0.0
    bias: float = 0.0

    def __post_init__(self) -> None:
        _validate(self, s0=dict(low=0.0), s1=dict(low=0.0), s2=dict(low=0.0), bias={})


@dataclass(frozen=True)
class Quantization:
    """Range resolution: readings snap to the nearest multiple of ``resolution`` (metres, > 0)."""

    resolution: float

    def __post_init__(self) -> None:
        _validate(self, resolution=dict(low=0.0, strict_low=True))


@dataclass(frozen=True)
class Dropout:
    """Each return is dropped with a constant ``probability`` in [0, 1]."""

    probability: float

    def __post_init__(self) -> None:
        _validate(self, probability=dict(low=0.0, high=1.0))


@dataclass(frozen=True)
class IntensityDropout:
    """Intensity-based drop-off (CARLA's ``dropoff_zero_intensity`` / ``dropoff_intensity_limit``): a
    return of intensity I is dropped with probability ``zero_intensity * max(0, 1 - I / limit)``.
    Needs the :class:`Intensity` effect."""

    zero_intensity: float
    limit: float

    def __post_init__(self) -> None:
        _validate(self, zero_intensity=dict(low=0.0, high=1.0), limit=dict(low=0.0, strict_low=True))


@dataclass(frozen=True)
class Intensity:
    """Return intensity ``reflectivity[g] * |n . u| * exp(-attenuation * d)``, times ``1 / d^2`` with
    ``falloff`` (d in metres; then d = 0 reads inf). Dimensionless without falloff (1/m^2 with it).

    reflectivity: ``"material"`` (the default): each geom's reflectivity is the mean of the r, g, b of
      its material's rgba if it has a material, else of its own rgba (the same choice mj_ray makes for
      visibility); or {geom name or id: value >= 0}: those geoms' values, the material's for the rest.
      attenuation: 1/metre, >= 0 (CARLA's atmosphere term).
    """

    reflectivity: str | Mapping[str | int, float] = "material"
    attenuation: float = 0.0
    falloff: bool = False

    def __post_init__(self) -> None:
        if isinstance(self.reflectivity, str) and self.reflectivity == "material":
            object.__setattr__(self, "reflectivity", {})
        if not isinstance(self.reflectivity, Mapping):
            raise TypeError(f"Intensity.reflectivity must be \"material\" or a mapping {{geom name or id: value}}, "
                            f"got {self.reflectivity!r}")
        values = {}
        for key, value in self.reflectivity.items():
            if isinstance(key, (bool, np.bool_)) or not isinstance(key, (str, int, np.integer)):
                raise TypeError(f"Intensity.reflectivity keys must be geom names or ids, got {key!r}")
            values[key] = _real(f"Intensity.reflectivity[{key!r}]", value, low=0.0)
        object.__setattr__(self, "reflectivity", tuple(values.items()))  # frozen and hashable
        _validate(self, attenuation=dict(low=0.0))
        if not isinstance(self.falloff, (bool, np.bool_)):
            raise TypeError(f"Intensity.falloff must be a bool, got {type(self.falloff).__name__}")


# Intel RealSense D400 Series datasheet (document 337029): stereo baseline (m) and Min-Z at the
# depth imagers' full resolution (m); max_depth: no hard limit is published (the error grows as z^2), 10 m used
STEREO_PRESETS = {
    "d415": dict(baseline=0.055, min_depth=0.45, max_depth=10.0),
    "d435": dict(baseline=0.050, min_depth=0.28, max_depth=10.0),
    "d455": dict(baseline=0.095, min_depth=0.52, max_depth=10.0),
}


@dataclass(frozen=True)
class StereoDepth:
    """A stereo depth camera's errors (DepthCamera only, perspective). Disparity-domain noise: the depth
    z (metres, along the optical axis) becomes ``z + sigma_z * n``, n ~ N(0, 1), with
    ``sigma_z = z^2 * subpixel / (f * baseline)``, f the camera's focal length fx in pixels (its
    resolution and fovy), baseline in metres, subpixel the RMS disparity error in pixels (0.08: Intel's
    figure for a well-textured scene); the point moves along its ray. Measured depths outside
    ``[min_depth, max_depth]`` (metres) and every pixel without a valid reading (no hit, dropped) read
    ``invalid`` in depth and range (0 as RealSense reports it, NaN or -1). ``edge_dropout``: pixels the
    second imager, ``baseline`` to the camera's right (+x), cannot see read invalid too: the band left of
    a nearer surface, as wide in pixels as the disparity step ``f * baseline * (1/z_near - 1/z_far)``.
    ``StereoDepth.preset("d435")`` takes a camera's figures (:data:`STEREO_PRESETS`)."""

    baseline: float
    subpixel: float = 0.08
    min_depth: float = 0.0
    max_depth: float = math.inf
    invalid: float = 0.0
    edge_dropout: bool = False

    def __post_init__(self) -> None:
        _validate(self, baseline=dict(low=0.0, strict_low=True), subpixel=dict(low=0.0), min_depth=dict(low=0.0),
                  max_depth=dict(low=0.0, allow_inf=True), invalid=dict(allow_inf=True, allow_nan=True))
        if self.min_depth > self.max_depth:
            raise ValueError(f"StereoDepth.min_depth ({self.min_depth}) must not exceed max_depth ({self.max_depth})")
        if not isinstance(self.edge_dropout, (bool, np.bool_)):
            raise TypeError(f"StereoDepth.edge_dropout must be a bool, got {type(self.edge_dropout).__name__}")

    @classmethod
    def preset(cls, name: str, **overrides) -> "StereoDepth":
        """A camera of :data:`STEREO_PRESETS` (d415, d435, d455), any field overridden by keyword."""
        if name not in STEREO_PRESETS:
            raise ValueError(f"StereoDepth.preset: name must be one of {list(STEREO_PRESETS)}, got {name!r}")
        return cls(**{**STEREO_PRESETS[name], **overrides})


def stereo_shadow(depth: np.ndarray, hit: np.ndarray, focal_baseline: float) -> np.ndarray:
    """(..., H, W) bool: the hit pixels a second imager ``focal_baseline / f`` metres to the camera's
    right cannot see: a pixel k columns to the right has a disparity (``focal_baseline / depth``,
    pixels) larger by k or more, so it hides this one from that imager."""
    disparity = np.where(hit, focal_baseline / np.where(hit, depth, 1.0), 0.0)
    shadow = np.zeros(hit.shape, bool)
    span = int(np.ceil(disparity.max() - disparity[hit].min())) if hit.any() else 0
    for k in range(1, min(span, hit.shape[-1] - 1) + 1):
        shadow[..., :-k] |= disparity[..., k:] - disparity[..., :-k] >= k
    return shadow & hit


RETURN_MODES = ("first", "last", "strongest", "all")


@dataclass(frozen=True)
class BeamDivergence:
    """Each beam (a lidar ray, a camera pixel) is sampled by sub-rays in rings within its divergence
    cone: the axis, then ring k = 1..rings of 6k sub-rays at ``k / rings * half_angle`` from the axis,
    evenly spaced around it (1, 7, 19, 37 sub-rays for rings = 0..3; HELIOS++'s layout). The beam's
    return is the sub-ray hit ``mode`` picks: ``"first"`` (nearest), ``"last"`` (farthest) or
    ``"strongest"`` (the highest :class:`Intensity`, which must be among the effects); its range is
    along that sub-ray. ``"all"``: up to ``max_returns`` returns per beam, near to far, a new one
    wherever the beam's sorted sub-ray ranges jump by more than ``separation`` (metres), each the
    nearest sub-ray of its group; the sensor's outputs gain a trailing axis of ``max_returns``
    (missing returns read NO_RETURN). half_angle in radians, in (0, pi/2). Costs one cast per sub-ray."""

    half_angle: float
    rings: int = 1
    mode: str = "first"
    max_returns: int = 2
    separation: float = 0.1

    def __post_init__(self) -> None:
        _validate(self, half_angle=dict(low=0.0, strict_low=True, high=math.pi / 2 - 1e-9))
        if isinstance(self.rings, (bool, np.bool_)) or not isinstance(self.rings, (int, np.integer)):
            raise TypeError(f"BeamDivergence.rings must be an int, got {type(self.rings).__name__}")
        if self.rings < 0:
            raise ValueError(f"BeamDivergence.rings must be >= 0, got {self.rings}")
        if self.mode not in RETURN_MODES:
            raise ValueError(f"BeamDivergence.mode must be one of {list(RETURN_MODES)}, got {self.mode!r}")
        if isinstance(self.max_returns, (bool, np.bool_)) or not isinstance(self.max_returns, (int, np.integer)):
            raise TypeError(f"BeamDivergence.max_returns must be an int, got {type(self.max_returns).__name__}")
        top = self.subrays if self.mode == "all" else np.inf  # "all": at most one return per sub-ray
        if not 1 <= self.max_returns <= top:
            raise ValueError(f"BeamDivergence.max_returns must be in [1, {top}], got {self.max_returns}")
        _validate(self, separation=dict(low=0.0))

    @property
    def returns(self) -> int | None:
        """Returns per beam for mode "all" (a trailing axis of the outputs), else None."""
        return self.max_returns if self.mode == "all" else None

    @property
    def subrays(self) -> int:
        """Sub-rays per beam: the centre and 6k on ring k of ``rings``."""
        return 1 + 3 * self.rings * (self.rings + 1)


@dataclass(frozen=True)
class MotionDistortion:
    """Each ray is cast at its own time within the sweep, from the sensor's pose at that time,
    against every geom posed at that time: both the sensor's and the targets' motion skew the scan.
    The sensor is given the states at the start and the end of the sweep (``scan(data, end=...)``);
    poses in between are interpolated (positions linearly, orientations by slerp).

    rotation_rate (Lidar, Hz > 0): the pattern spins counter-clockwise about the site's z at this rate,
    starting at its first ray's azimuth: a ray's time is its azimuth offset / (360 deg x rate).
    Neither (Lidar): each ray's time is the pattern's own (``Pattern.time``, as a
    :class:`~raysensor.patterns.ScanSequence`'s frames have).
    readout_time (DepthCamera, seconds >= 0): a rolling shutter reads the rows top to bottom over this
    time: row r's time is r / height x readout_time.
    """

    rotation_rate: float | None = None
    readout_time: float | None = None

    def __post_init__(self) -> None:
        if self.rotation_rate is not None and self.readout_time is not None:
            raise ValueError("MotionDistortion takes one of rotation_rate (a lidar) or readout_time (a camera), "
                             "or neither (a lidar whose pattern has per-ray time)")
        if self.rotation_rate is not None:
            _validate(self, rotation_rate=dict(low=0.0, strict_low=True))
        elif self.readout_time is not None:
            _validate(self, readout_time=dict(low=0.0))


def split_motion(effects) -> tuple[MotionDistortion | None, list]:
    """(the MotionDistortion among ``effects`` or None, the other effects)."""
    if isinstance(effects, MotionDistortion):
        raise TypeError("effects must be a list of effects, got MotionDistortion")
    if not isinstance(effects, Sequence) or isinstance(effects, str):
        return None, effects  # prepare() names the error
    motion = [e for e in effects if isinstance(e, MotionDistortion)]
    if len(motion) > 1:
        raise ValueError("effects holds MotionDistortion twice")
    return (motion[0] if motion else None), [e for e in effects if not isinstance(e, MotionDistortion)]


EFFECT_TYPES = (RangeLimits, RangeNoise, Quantization, Dropout, IntensityDropout, Intensity, BeamDivergence,
                StereoDepth)


def reflectivity(model: mujoco.MjModel, overrides=()) -> np.ndarray:
    """(ngeom,) per-geom reflectivity: mean rgb of the material's rgba where the geom has a material,
    else of the geom's rgba; ``overrides`` ((geom name or id, value) pairs) replace entries."""
    matid = model.geom_matid
    rgba = model.geom_rgba.copy()
    if model.nmat:
        rgba[matid >= 0] = model.mat_rgba[matid[matid >= 0]]
    refl = rgba[:, :3].mean(axis=1).astype(np.float64)
    for key, value in overrides:
        gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, key) if isinstance(key, str) else int(key)
        if not 0 <= gid < model.ngeom:
            raise ValueError(f"Intensity.reflectivity: no geom {key!r} in the model")
        refl[gid] = value
    return refl


def check_seed(seed) -> int:
    """``seed`` as an int in [0, 2**31); TypeError or ValueError otherwise."""
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"seed must be an int, got {type(seed).__name__}")
    if not 0 <= seed < 2**31:
        raise ValueError(f"seed must be in [0, 2**31), got {seed}")
    return int(seed)


def world_indices(world, nworld: int, batched: bool) -> np.ndarray:
    """The effects' world keys of a scan/render: ``world`` (an int, or one int >= 0 per world of a
    batch), by default 0..nworld-1."""
    if world is None:
        return np.arange(nworld, dtype=np.int32)
    keys = np.asarray(world if batched else [world])
    if keys.shape != (nworld,) or not np.issubdtype(keys.dtype, np.integer):
        raise ValueError(f"world must be {'one int per MjData' if batched else 'an int'}, got {world!r}")
    if np.any(keys < 0) or np.any(keys >= 2**31):
        raise ValueError(f"world indices must be in [0, 2**31), got {world!r}")
    return keys.astype(np.int32)


def select_worlds(data, worlds, world, end=None) -> tuple[list, np.ndarray, list | None]:
    """A batch call's ``worlds=``: the MjData of ``data`` (a sequence) at the indices ``worlds``, in
    that order, their effect keys (``world`` as given for the whole batch; default the indices
    themselves, so a world draws as it does in the whole batch) and ``end`` cut alike."""
    if not isinstance(data, Sequence) or isinstance(data, (str, bytes)):
        raise TypeError(f"worlds= picks worlds of a sequence of MjData; data is a {type(data).__name__}")
    idx = np.asarray(worlds)
    if idx.ndim != 1 or not (np.issubdtype(idx.dtype, np.integer) or idx.size == 0) or idx.dtype == bool:
        raise TypeError(f"worlds must be a sequence of int indices into data, got {worlds!r}")
    if np.any(idx < 0) or np.any(idx >= len(data)):
        raise ValueError(f"worlds must be indices in [0, {len(data) - 1}], got {worlds!r}")
    if not idx.size:
        raise ValueError("worlds must name at least one world")
    keys = world_indices(world, len(data), True)[idx]
    if end is not None:
        if not isinstance(end, Sequence) or len(end) != len(data):
            raise ValueError(f"end must be a sequence of {len(data)} MjData, as data, to pick worlds from")
        end = [end[i] for i in idx]
    return [data[i] for i in idx], keys, end


def _check_effects(effects) -> dict[type, object]:
    if isinstance(effects, EFFECT_TYPES) or not isinstance(effects, Sequence):
        raise TypeError(f"effects must be a list of effects, got {type(effects).__name__}")
    chosen = {}
    for e in effects:
        if not isinstance(e, EFFECT_TYPES):
            names = ", ".join(t.__name__ for t in EFFECT_TYPES)
            raise TypeError(f"effects items must be one of {names}; got {type(e).__name__}")
        if type(e) in chosen:
            raise ValueError(f"effects holds {type(e).__name__} twice")
        chosen[type(e)] = e
    if IntensityDropout in chosen and Intensity not in chosen:
        raise ValueError("effects: IntensityDropout needs the Intensity effect in the same list")
    if BeamDivergence in chosen and chosen[BeamDivergence].mode == "strongest" and Intensity not in chosen:
        raise ValueError("effects: BeamDivergence(mode='strongest') needs the Intensity effect in the same list")
    if StereoDepth in chosen and RangeLimits in chosen:
        raise ValueError("effects: StereoDepth sets its own depth limits and invalid value; leave out RangeLimits")
    if StereoDepth in chosen and BeamDivergence in chosen and chosen[BeamDivergence].mode == "all":
        raise ValueError("effects: StereoDepth reads one depth per pixel; BeamDivergence(mode='all') gives several")
    return chosen


def prepare(model: mujoco.MjModel, effects, seed: int = 0, *, precision: str = "float32",
            device: str = "cpu", camera: tuple | None = None) -> "Effects | None":
    """A sensor's :class:`Effects`, or None for an empty list (the sensor then runs the bare cast).
    camera: a perspective camera's ``(fx, fy, cx, cy, width)`` in pixels (for StereoDepth)."""
    _check_effects(effects)
    check_seed(seed)
    return Effects(model, effects, seed, precision=precision, device=device, camera=camera) if len(effects) else None


class Effects:
    """The effects of one sensor, prepared once: parameters, per-geom reflectivity and the kernel.

    ``apply`` turns a cast's fresh outputs into readings: it returns (range, status, intensity or
    None), shaped like ``dist``, and edits ``geomid`` and ``normal`` in place (see the module doc).
    """

    def __init__(self, model: mujoco.MjModel, effects, seed: int = 0, *, precision: str = "float32",
                 device: str = "cpu", camera: tuple | None = None) -> None:
        self.chosen = _check_effects(effects)
        self.seed = check_seed(seed)
        self.precision = precision
        self.device = wp.get_device(device)
        self._scalar, self._dtype = PRECISIONS[precision]
        c = self.chosen
        lim = c.get(RangeLimits, RangeLimits())
        noise = c.get(RangeNoise, RangeNoise())
        inten = c.get(Intensity)
        idrop = c.get(IntensityDropout, IntensityDropout(0.0, 1.0))
        self.reflectivity = reflectivity(model, inten.reflectivity) if inten else np.zeros(0)  # per geom
        self._refl = wp.array(self.reflectivity, dtype=self._scalar, device=self.device)
        p = self._params = params_struct(precision)()
        p.attenuation = inten.attenuation if inten else 0.0
        p.s0, p.s1, p.s2, p.bias = noise.s0, noise.s1, noise.s2, noise.bias
        p.resolution = c[Quantization].resolution if Quantization in c else 1.0
        p.p_drop = c[Dropout].probability if Dropout in c else 0.0
        p.p_zero_intensity, p.intensity_limit = idrop.zero_intensity, idrop.limit
        p.min_range, p.max_range = lim.min_range, lim.max_range
        p.fill_no_return, p.fill_beyond = lim.no_return, lim.beyond_max
        p.fill_near, p.fill_dropped = lim.too_near, lim.dropped
        self.stereo = c.get(StereoDepth)
        if self.stereo is not None:
            if camera is None:
                raise ValueError("StereoDepth is for a perspective DepthCamera (its focal length in pixels)")
            fx, fy, cx, cy, width = camera
            self._focal = fx
            st = self.stereo
            p.stereo_k, p.min_depth, p.max_depth = st.subpixel / (fx * st.baseline), st.min_depth, st.max_depth
            p.cam_width, p.cam_cx, p.cam_cy, p.cam_inv_fx, p.cam_inv_fy = int(width), cx, cy, 1.0 / fx, 1.0 / fy
            p.fill_no_return = p.fill_beyond = p.fill_near = p.fill_dropped = st.invalid
        p.seed = self.seed
        # which effects are compiled in (effects_func's flags)
        self.flags = (RangeLimits in c, RangeNoise in c, Quantization in c, Dropout in c, IntensityDropout in c,
                      inten is not None, bool(inten and inten.falloff), self.stereo is not None)
        p.mask = sum(1 << k for k, on in enumerate(self.flags) if on)
        self.kernel = effects_kernel(precision, *self.flags)
        self.kernel.module.load(self.device, 1 if self.device.is_cpu else None)
        div = self.divergence
        # the sub-rays' intensities, for the strongest return: the same Intensity, alone
        self._strength = (Effects(model, [inten], precision=precision, device=device)
                          if div is not None and div.mode == "strongest" else None)

    @property
    def intensity(self) -> bool:
        """True when the Intensity effect is on (readings carry an intensity)."""
        return Intensity in self.chosen

    def drop_shadow(self, rng: np.ndarray, status: np.ndarray, geomid: np.ndarray, normal: np.ndarray,
                    intensity: np.ndarray | None, cos: np.ndarray) -> None:
        """StereoDepth's edge dropout on a camera's readings (..., H, W), in place: the pixels
        :func:`stereo_shadow` finds read DROPPED, the invalid value, geomid -1, normal 0, intensity 0."""
        if self.stereo is None or not self.stereo.edge_dropout:
            return
        lost = stereo_shadow(rng * cos, status == Status.HIT, self._focal * self.stereo.baseline)
        rng[lost], status[lost], geomid[lost], normal[lost] = self.stereo.invalid, Status.DROPPED, -1, 0
        if intensity is not None:
            intensity[lost] = 0

    def readout(self, worlds: np.ndarray, frame: int) -> dict:
        """The cast kernel's Readout fields (see raysensor.kernels.cast.cast_structs) for a cast keyed by
        ``worlds`` (each world's key index) and ``frame``."""
        keys = np.asarray(worlds, np.int32)
        if not self.device.is_cpu:
            keys = wp.array(keys, dtype=wp.int32, device=self.device)
        return dict(params=self._params, world=keys, geom_reflectivity=self._refl, frame=int(frame) % 2**31)

    @property
    def divergence(self) -> BeamDivergence | None:
        """The sensor expands its rays into sub-rays and picks a return per beam before :meth:`apply`."""
        return self.chosen.get(BeamDivergence)

    def pick_returns(self, dist: np.ndarray, geomid: np.ndarray, normal: np.ndarray, vec: np.ndarray,
                     rot: np.ndarray, threads: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """:class:`BeamDivergence`: the flat indices into ``dist`` of each beam's returns, (beams, K)
        with K = ``max_returns`` for mode "all", else 1, and whether each return exists.

        dist, geomid: (W, M) cast outputs (normal (W, M, 3)) for M = beams x S sub-rays, beam-major;
        vec: (M, 3) the sub-rays' unit directions, turned into world w's frame by ``rot[w]``.
        """
        div = self.divergence
        W, S = len(dist), div.subrays
        hit = (geomid >= 0).reshape(-1, S)
        first = (np.arange(dist.size // S) * S)[:, None]  # each beam's first sub-ray
        if div.mode == "all":  # sorted ranges; a return starts at the first hit and at every gap
            order = np.argsort(np.where(hit, dist.reshape(-1, S), np.inf), axis=1, kind="stable")
            ranges = np.take_along_axis(np.where(hit, dist.reshape(-1, S), np.inf), order, 1)
            with np.errstate(invalid="ignore"):  # inf - inf between misses: NaN, no gap
                gap = np.diff(ranges, axis=1, prepend=-np.inf) > div.separation
            start = gap & np.isfinite(ranges)
            slots = np.argsort(~start, axis=1, kind="stable")[:, :div.max_returns]  # the first K starts
            return first + np.take_along_axis(order, slots, 1), np.take_along_axis(start, slots, 1)
        if self._strength is None:
            key = np.where(hit, (dist if div.mode == "first" else -dist).reshape(-1, S), np.inf)
        else:
            strength = self._strength.apply(dist, geomid, normal, vec, 0, rot, 1, np.zeros(W, np.int32), 0,
                                            threads=threads)[2]
            key = np.where(hit, -strength.reshape(-1, S), np.inf)
        sub = np.argmin(key, axis=1)[:, None]
        return first + sub, np.take_along_axis(hit, sub, 1)

    def apply(self, dist: np.ndarray, geomid: np.ndarray, normal: np.ndarray, vec: np.ndarray, vec_wstride: int,
              rot: np.ndarray, rot_wstride: int, worlds: np.ndarray, frame: int, *, ray_offset: int = 0,
              threads: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Effects on a cast of ``len(worlds)`` worlds x nray rays (``dist.size`` in all).

        vec: (nray or W * nray, 3) unit directions, ray i of world w at ``w * vec_wstride + i``;
        rot: (1 or W, 3, 3) their rotation into the world frame, world w's at ``w * rot_wstride``;
        worlds: the key's world index of each world; frame: the key's frame counter.
        """
        if not (geomid.flags.c_contiguous and normal.flags.c_contiguous):
            raise ValueError("geomid and normal must be C-contiguous (they are edited in place)")
        dev, s, dt = self.device, self._scalar, self._dtype
        vec3 = wp.types.vector(3, s)
        on_cpu = dev.is_cpu
        shape, R = dist.shape, dist.size
        nray = R // max(len(worlds), 1)
        rng = np.empty(R, dt)
        status = np.empty(R, np.uint8)
        inten = np.empty(R if self.intensity else 0, dt)

        def arr(a, dtype):  # the kernel reads and writes host memory on the CPU; a GPU gets a copy
            return a if on_cpu else wp.array(a, dtype=dtype, device=dev)

        outs = [arr(geomid.reshape(-1), wp.int32), arr(normal.reshape(-1, 3), vec3), arr(rng, s),
                arr(status, wp.uint8), arr(inten, s)]
        inputs = [self._params, dist.reshape(-1), vec.reshape(-1, 3), rot.reshape(-1, 3, 3),
                  np.asarray(worlds, np.int32), self._refl, R, nray, vec_wstride, rot_wstride, int(frame) % 2**31,
                  int(ray_offset)]
        if not on_cpu:
            inputs[1:5] = [wp.array(np.ascontiguousarray(a, dtype), dtype=t, device=dev) for a, dtype, t in
                           zip(inputs[1:5], (dt, dt, dt, np.int32), (s, vec3, wp.types.matrix((3, 3), s), wp.int32))]
        launch_sliced(self.kernel, -(-R // EFFECTS_TILE), inputs, outs, dev, check_threads(threads), owner=self)
        if not on_cpu:
            for host, out in zip((geomid.reshape(-1), normal.reshape(-1, 3), rng, status, inten), outs):
                host[...] = out.numpy()
        return rng.reshape(shape), status.reshape(shape), inten.reshape(shape) if self.intensity else None
