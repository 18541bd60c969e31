"""Lidar scan patterns: ray directions (and optional per-ray origins) in the sensor (site) frame.

The site frame is x forward, y left, z up. Angles are in degrees: azimuth is measured from +x toward
+y (counter-clockwise about +z), elevation from the xy plane toward +z.

Ray order of :func:`spinning` and its presets is channel-major: ray ``ring * samples + k`` is ring
``ring`` at the k-th azimuth, so ``scan.range.reshape(channels, samples)`` is a range image whose
row 0 is ring 0 (the lowest beam, as Velodyne's ROS driver numbers rings).

Non-repetitive patterns (:func:`rosette`, :func:`mid360_style`, :func:`livox`, :func:`from_csv`) are
:class:`ScanSequence` objects: frame k is ``sequence.frame(k)``, a :class:`Pattern` whose rays continue
where frame k - 1 stopped, each with its time in seconds from the frame's start.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from fractions import Fraction
from os import PathLike

import numpy as np


@dataclass(frozen=True, eq=False)
class Pattern:
    """Rays in the sensor frame.

    directions: (N, 3) unit vectors. origins: (N, 3) ray origins in metres (zeros for a spinning
    lidar, where every ray starts at the site). ring, azimuth, elevation: (N,) per ray — ring index
    (int32; row of the grid for :func:`grid`, laser for a Livox pattern), azimuth and elevation of the
    direction in degrees. time: (N,) seconds from the frame's start (a :class:`ScanSequence`'s frames),
    else None.
    """

    directions: np.ndarray
    origins: np.ndarray
    ring: np.ndarray
    azimuth: np.ndarray
    elevation: np.ndarray
    time: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.directions)


def _directions(azimuth_deg: np.ndarray, elevation_deg: np.ndarray) -> np.ndarray:
    az, el = np.radians(azimuth_deg), np.radians(elevation_deg)
    return np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=-1)


def from_directions(directions) -> Pattern:
    """A custom pattern from (N, 3) site-frame directions (any non-zero length; normalised here),
    all starting at the site. ring is 0 for every ray."""
    try:
        d = np.asarray(directions, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise TypeError(f"pattern must be a Pattern or an (N, 3) numeric array, "
                        f"got {type(directions).__name__}") from err
    if d.ndim != 2 or d.shape[1] != 3 or len(d) == 0:
        raise ValueError(f"pattern must have shape (N, 3) with N >= 1, got {d.shape}")
    norm = np.linalg.norm(d, axis=1)
    bad = ~(np.isfinite(norm) & (norm > 1e-12))
    if bad.any():
        raise ValueError(f"pattern directions must be finite and non-zero: {int(bad.sum())} row(s) are not "
                         f"(first: row {int(np.flatnonzero(bad)[0])})")
    d = d / norm[:, None]
    return Pattern(d, np.zeros_like(d), np.zeros(len(d), np.int32), np.degrees(np.arctan2(d[:, 1], d[:, 0])),
                   np.degrees(np.arcsin(np.clip(d[:, 2], -1.0, 1.0))))


def _positive_int(name: str, value) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an int, got {type(value).__name__}")
    if value < 1:
        raise ValueError(f"{name} must be >= 1, got {value}")
    return int(value)


def spinning(channels: int = 16, vertical_fov: tuple[float, float] = (-15.0, 15.0), horizontal_samples: int = 1800,
             horizontal_fov: float = 360.0, *, elevations: Sequence[float] | None = None) -> Pattern:
    """A spinning multi-beam lidar: ``channels`` rings times ``horizontal_samples`` azimuths.

    Elevations (degrees) are evenly spaced over ``vertical_fov = (lowest, highest)``, both ends
    included (one channel: the middle), unless ``elevations`` gives each ring's angle explicitly
    (then ``channels`` and ``vertical_fov`` are ignored and ring i is ``elevations[i]``).
    Azimuths are centred on +x: for ``horizontal_fov == 360`` they are ``-180 + 360 k / samples``
    (no duplicate at +180); for a smaller fov they span ``[-fov/2, fov/2]`` with both ends included.
    Ray order: channel-major (see the module docstring).
    """
    samples = _positive_int("horizontal_samples", horizontal_samples)
    if elevations is not None:
        el = np.asarray(elevations, dtype=np.float64)
        if el.ndim != 1 or len(el) == 0 or not np.all(np.isfinite(el)) or np.any(np.abs(el) > 90):
            raise ValueError(f"elevations must be a non-empty list of finite angles in [-90, 90] degrees, "
                             f"got {elevations!r}")
    else:
        channels = _positive_int("channels", channels)
        lo, hi = (float(x) for x in vertical_fov)
        if not (-90 <= lo <= hi <= 90):
            raise ValueError(f"vertical_fov must be (lowest, highest) with -90 <= lowest <= highest <= 90 degrees, "
                             f"got {vertical_fov!r}")
        el = np.linspace(lo, hi, channels) if channels > 1 else np.array([(lo + hi) / 2])
    fov = float(horizontal_fov)
    if not 0 <= fov <= 360:
        raise ValueError(f"horizontal_fov must be in [0, 360] degrees, got {horizontal_fov!r}")
    if fov == 360:
        az = -180.0 + 360.0 * np.arange(samples) / samples
    else:
        az = np.linspace(-fov / 2, fov / 2, samples) if samples > 1 else np.zeros(1)
    ring = np.repeat(np.arange(len(el), dtype=np.int32), samples)
    azimuth = np.tile(az, len(el))
    elevation = np.repeat(el, samples)
    d = _directions(azimuth, elevation)
    return Pattern(d, np.zeros_like(d), ring, azimuth, elevation)


def vlp16(horizontal_samples: int = 1800) -> Pattern:
    """Velodyne VLP-16 (Puck): 16 rings from -15 to +15 degrees in 2-degree steps (VLP-16 datasheet /
    user manual: 30-degree vertical field of view, 2-degree vertical resolution). 1800 samples is its
    0.2-degree azimuth step at 600 rpm."""
    return spinning(16, (-15.0, 15.0), horizontal_samples)


def hdl32e(horizontal_samples: int = 1800) -> Pattern:
    """Velodyne HDL-32E: 32 rings from -30.67 to +10.67 degrees in 4/3-degree steps (HDL-32E user
    manual, vertical angle table: -30.67, -29.33, ..., +9.33, +10.67)."""
    return spinning(32, (-92.0 / 3.0, 32.0 / 3.0), horizontal_samples)


def os1(channels: int = 64, horizontal_samples: int = 1024) -> Pattern:
    """Ouster OS1-64 / OS1-128 with uniform beam spacing over its 45-degree vertical field of view,
    -22.5 to +22.5 degrees (OS1 datasheet). Real units report calibrated ``beam_altitude_angles``:
    pass those as ``spinning(elevations=...)`` for an exact copy. ``horizontal_samples``: 512, 1024
    or 2048 in the sensor's modes."""
    if channels not in (32, 64, 128):
        raise ValueError(f"channels must be 32, 64 or 128 for an OS1, got {channels!r}")
    return spinning(channels, (-22.5, 22.5), horizontal_samples)


def grid(resolution: float = 0.1, size: tuple[float, float] = (1.6, 1.0),
         direction: tuple[float, float, float] = (0.0, 0.0, -1.0)) -> Pattern:
    """A height-scan grid (as Isaac Lab's GridPattern): parallel rays along ``direction`` from origins
    on a ``size = (length_x, width_y)`` metre grid in the site's xy plane, centred on the site, with
    ``resolution`` metres spacing (``floor(size / resolution) + 1`` points per axis, ends included).

    Order: x-major (ray ``i * ny + j`` is the i-th x, j-th y; ring holds i). Each ray starts at its own
    origin; :class:`raysensor.Lidar` casts them all in one call with per-ray origins.
    """
    res = float(resolution)
    if not (np.isfinite(res) and res > 0):
        raise ValueError(f"resolution must be a positive number of metres, got {resolution!r}")
    lx, ly = (float(s) for s in size)
    if not (lx >= 0 and ly >= 0 and np.isfinite(lx) and np.isfinite(ly)):
        raise ValueError(f"size must be two non-negative lengths in metres, got {size!r}")
    nx, ny = int(np.floor(lx / res + 1e-9)) + 1, int(np.floor(ly / res + 1e-9)) + 1
    x = (np.arange(nx) - (nx - 1) / 2) * res
    y = (np.arange(ny) - (ny - 1) / 2) * res
    gx, gy = np.meshgrid(x, y, indexing="ij")
    origins = np.stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)], axis=-1)
    if np.shape(direction) != (3,):
        raise ValueError(f"direction must be a 3-vector, got shape {np.shape(direction)}")
    base = from_directions([direction])
    n = len(origins)
    return Pattern(np.repeat(base.directions, n, axis=0), origins, np.repeat(np.arange(nx, dtype=np.int32), ny),
                   np.repeat(base.azimuth, n), np.repeat(base.elevation, n))




# A scan's sampler: sample indices (int64, from 0 at the scan's start) -> (time s, azimuth deg, elevation deg, ring)
Sampler = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]


@dataclass(frozen=True, eq=False)
class ScanSequence:
    """A non-repetitive scan split into frames of ``rays_per_frame`` consecutive samples: frame k holds
    samples ``[k n, (k + 1) n)``, so each frame continues where the last stopped.

    frame_period: seconds per frame. period: seconds after which the whole scan repeats. A :class:`raysensor.Lidar` casts ``frame(lidar.frame)`` on each scan.
    recipe: (function, args) that builds this sequence again (it pickles as that, the sampler being a
    closure).
    """

    name: str
    rays_per_frame: int
    frame_period: float
    period: float
    sample: Sampler
    recipe: tuple

    def __len__(self) -> int:
        return self.rays_per_frame

    def __reduce__(self):
        return self.recipe

    def frame(self, k: int) -> Pattern:
        """Frame ``k`` (>= 0): its rays, each with its time in seconds from the frame's first ray."""
        if isinstance(k, (bool, np.bool_)) or not isinstance(k, (int, np.integer)):
            raise TypeError(f"frame must be an int, got {type(k).__name__}")
        if k < 0:
            raise ValueError(f"frame must be >= 0, got {k}")
        time, az, el, ring = self.sample(int(k) * self.rays_per_frame + np.arange(self.rays_per_frame, dtype=np.int64))
        az = np.mod(az + 180.0, 360.0) - 180.0
        d = _directions(az, el)
        return Pattern(d, np.zeros_like(d), ring.astype(np.int32), az, el, time - time[0])


def _positive_real(name: str, value) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a number, got {type(value).__name__}")
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a positive finite number, got {value}")
    return float(value)


def _rate(name: str, value) -> Fraction:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a number of revolutions per second, got {type(value).__name__}")
    if not (math.isfinite(value) and value != 0):
        raise ValueError(f"{name} must be finite and non-zero (Hz), got {value}")
    return Fraction(float(value)).limit_denominator(1000)


def _common_period(*rates: Fraction) -> float:
    """Seconds after which turns at all of ``rates`` (Hz, rationals) are whole again: 1 / gcd(rates)."""
    den = math.lcm(*(r.denominator for r in rates))
    return den / math.gcd(*(int(r * den) for r in rates))


def _frame_size(points_per_second: float, frame_rate: float) -> int:
    n = points_per_second / frame_rate
    if abs(n - round(n)) > 1e-6 * n or round(n) < 1:
        raise ValueError(f"points_per_second / frame_rate must be a whole number of rays per frame, got {n}")
    return int(round(n))


def rosette(fov: float | tuple[float, float] = 38.4, points_per_second: float = 100_000, frame_rate: float = 10.0,
            prism_rates: tuple[float, float] = (121.7, -75.2), name: str = "rosette") -> ScanSequence:
    """A two-prism (Risley) rosette scan, as in Livox Mid-40/Mid-70/Avia/Horizon/Tele-15, to first order:
    the beam's offset from the optical axis (+x) is the sum of two equal vectors turning at
    ``prism_rates = (f1, f2)`` (Hz; opposite signs counter-rotate), sample j at ``t = j / points_per_second``::

        azimuth   = h / 4 * (cos(2 pi f1 t) + cos(2 pi f2 t))
        elevation = v / 4 * (sin(2 pi f1 t) + sin(2 pi f2 t))

    degrees, ``fov = (h, v)`` full angles (one number: a circular field of view); frames of
    ``points_per_second / frame_rate`` rays. The pattern repeats after ``1 / gcd(f1, f2)`` seconds (the
    rates read as fractions with denominators up to 1000): ``period``. Livox does not publish its prism
    rates; the default rates repeat after 10 s. ring is 0 (one beam).
    """
    if np.shape(fov) not in ((), (2,)):
        raise ValueError(f"fov must be one angle or (horizontal, vertical) in degrees, got {fov!r}")
    h, v = (float(fov), float(fov)) if np.ndim(fov) == 0 else (float(fov[0]), float(fov[1]))
    if not (0 < h < 180 and 0 < v < 180):
        raise ValueError(f"fov must be one angle or (horizontal, vertical) in (0, 180) degrees, got {fov!r}")
    rate = _positive_real("points_per_second", points_per_second)
    frame_rate = _positive_real("frame_rate", frame_rate)
    if np.shape(prism_rates) != (2,):
        raise ValueError(f"prism_rates must be two rates in Hz, got {prism_rates!r}")
    f1, f2 = (_rate(f"prism_rates[{i}]", r) for i, r in enumerate(prism_rates))
    if f1 == f2:
        raise ValueError(f"prism_rates must differ, got {prism_rates!r}")

    def sample(j: np.ndarray):
        t = j / rate
        # the phases from whole turns of each rate's fraction: exact for any j (no float64 loss at long times)
        a1 = 2 * np.pi * np.mod(j * f1.numerator, f1.denominator * rate) / (f1.denominator * rate)
        a2 = 2 * np.pi * np.mod(j * f2.numerator, f2.denominator * rate) / (f2.denominator * rate)
        return t, h / 4 * (np.cos(a1) + np.cos(a2)), v / 4 * (np.sin(a1) + np.sin(a2)), np.zeros(len(j), np.int32)

    return ScanSequence(name, _frame_size(rate, frame_rate), 1 / frame_rate, _common_period(f1, f2), sample,
                        (rosette, ((h, v), rate, frame_rate, (float(f1), float(f2)), name)))


def mid360_style(points_per_second: float = 200_000, frame_rate: float = 10.0,
                 elevation_range: tuple[float, float] = (-7.0, 52.0), lasers: int = 4, spin_rate: float = 10.0,
                 nod_rate: float = 173.3, name: str = "mid360") -> ScanSequence:
    """A Mid-360-style 360-degree non-repetitive scan: ``lasers`` beams spaced evenly in azimuth on a
    head turning counter-clockwise about +z at ``spin_rate`` Hz, each beam's elevation swept over
    ``elevation_range`` (degrees) as a sine at ``nod_rate`` Hz, laser l a phase 2 pi l / lasers later.
    Sample j is laser ``j % lasers`` at ``t = j / points_per_second``::

        azimuth   = 360 (spin_rate t + l / lasers)
        elevation = mid + half * sin(2 pi nod_rate t + 2 pi l / lasers)

    ring is the laser. The scan repeats after ``1 / gcd(spin_rate, nod_rate)`` seconds (10 s by default).
    This is a model of the pattern's kind (Livox publishes its own Mid-360 file: use :func:`from_csv`).
    """
    rate = _positive_real("points_per_second", points_per_second)
    frame_rate = _positive_real("frame_rate", frame_rate)
    lo, hi = (float(x) for x in elevation_range)
    if not (-90 <= lo < hi <= 90):
        raise ValueError(f"elevation_range must be (lowest, highest) in [-90, 90] degrees, got {elevation_range!r}")
    lasers = _positive_int("lasers", lasers)
    spin, nod = _rate("spin_rate", spin_rate), _rate("nod_rate", nod_rate)

    def sample(j: np.ndarray):
        t, laser = j / rate, (j % lasers).astype(np.int32)
        turns_spin = np.mod(j * spin.numerator, spin.denominator * rate) / (spin.denominator * rate)
        turns_nod = np.mod(j * nod.numerator, nod.denominator * rate) / (nod.denominator * rate)
        az = 360.0 * (turns_spin + laser / lasers)
        el = (lo + hi) / 2 + (hi - lo) / 2 * np.sin(2 * np.pi * (turns_nod + laser / lasers))
        return t, az, el, laser

    return ScanSequence(name, _frame_size(rate, frame_rate), 1 / frame_rate, _common_period(spin, nod), sample,
                        (mid360_style, (rate, frame_rate, (lo, hi), lasers, float(spin), float(nod), name)))


# Livox's published field of view (degrees, horizontal x vertical) and point rate (points/s, first return);
# sources in docs/sensors.md (Livox-style non-repetitive patterns)
LIVOX = {
    "mid40": dict(fov=38.4, points_per_second=100_000),
    "mid70": dict(fov=70.4, points_per_second=100_000),
    "avia": dict(fov=(70.4, 77.2), points_per_second=240_000),
    "horizon": dict(fov=(81.7, 25.1), points_per_second=240_000),
    "tele15": dict(fov=(14.5, 16.2), points_per_second=240_000),
    "hap": dict(fov=(120.0, 25.0), points_per_second=452_000),
    "mid360": dict(points_per_second=200_000, elevation_range=(-7.0, 52.0)),
}


def livox(name: str = "mid360", frame_rate: float = 10.0) -> ScanSequence:
    """A Livox preset by name (``LIVOX``: mid40, mid70, avia, horizon, tele15, hap as :func:`rosette`, mid360 as
    :func:`mid360_style`) with its published field of view and point rate, in frames of ``frame_rate`` Hz."""
    if name not in LIVOX:
        raise ValueError(f"name must be one of {list(LIVOX)}, got {name!r}")
    make = mid360_style if name == "mid360" else rosette
    return make(**LIVOX[name], frame_rate=frame_rate, name=name)


def from_csv(path: str | PathLike, frame_rate: float = 10.0, rays_per_frame: int | None = None) -> ScanSequence:
    """A scan from a file of rows ``time, azimuth, zenith`` (seconds, degrees, degrees; a header line
    is skipped), as the scan-pattern files Livox publishes for its simulators: azimuth counter-clockwise
    about +z from +x, zenith from +z (elevation = 90 - zenith). Frames take the rows in order and wrap
    to the first row after the last, the times of a later pass shifted by the file's duration
    (its last time minus its first, plus one mean step). rays_per_frame: default the rows per
    ``1 / frame_rate`` seconds of the file."""
    frame_rate = _positive_real("frame_rate", frame_rate)
    try:
        rows = np.loadtxt(path, delimiter=",", ndmin=2, comments="#")
    except ValueError:  # a header line
        rows = np.loadtxt(path, delimiter=",", ndmin=2, skiprows=1, comments="#")
    if rows.shape[1] != 3 or len(rows) < 2:
        raise ValueError(f"{path}: expected at least 2 rows of 3 columns (time, azimuth, zenith), "
                         f"got shape {rows.shape}")
    time, az, zenith = rows.T
    if not np.all(np.isfinite(rows)):
        raise ValueError(f"{path}: every value must be finite")
    if np.any(np.diff(time) < 0) or time[-1] <= time[0]:
        raise ValueError(f"{path}: the time column must increase")
    m = len(rows)
    duration = (time[-1] - time[0]) * m / (m - 1)  # the last time minus the first, plus one mean step
    n = int(round(m / (duration * frame_rate))) if rays_per_frame is None else _positive_int("rays_per_frame",
                                                                                             rays_per_frame)
    if n < 1:
        raise ValueError(f"{path}: the file holds less than one ray per frame at {frame_rate} Hz")
    return _table(str(path), rows, n)


def _table(name: str, rows: np.ndarray, n: int) -> ScanSequence:
    """The sequence of a table of (time, azimuth, zenith) rows in frames of n rays (see :func:`from_csv`)."""
    time, az, zenith = rows.T
    m = len(rows)
    duration = (time[-1] - time[0]) * m / (m - 1)

    def sample(j: np.ndarray):
        row = j % m
        return time[row] + (j // m) * duration, az[row], 90.0 - zenith[row], np.zeros(len(j), np.int32)

    return ScanSequence(name, n, n * duration / m, duration, sample, (_table, (name, rows, n)))


def as_pattern(pattern) -> Pattern:
    """A :class:`Pattern` as is; a :class:`ScanSequence`'s first frame; an (N, 3) array of directions via
    :func:`from_directions`."""
    if isinstance(pattern, ScanSequence):
        return pattern.frame(0)
    return pattern if isinstance(pattern, Pattern) else from_directions(pattern)
