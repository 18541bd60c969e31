"""Lidar scan patterns: ray directions (and optional per-ray origins) in the sensor (site) frame.

The site frame is x forward, y left, z up. Angles are in degrees: azimuth is measured from +x toward
+y (counter-clockwise about +z), elevation from the xy plane toward +z.

Ray order of :func:`spinning` and its presets is channel-major: ray ``ring * samples + k`` is ring
``ring`` at the k-th azimuth, so ``scan.range.reshape(channels, samples)`` is a range image whose
row 0 is ring 0 (the lowest beam, as Velodyne's ROS driver numbers rings).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class Pattern:
    """Rays in the sensor frame.

    directions: (N, 3) unit vectors. origins: (N, 3) ray origins in metres (zeros for a spinning
    lidar, where every ray starts at the site). ring, azimuth, elevation: (N,) per ray — ring index
    (int32; row of the grid for :func:`grid`), azimuth and elevation of the direction in degrees.
    """

    directions: np.ndarray
    origins: np.ndarray
    ring: np.ndarray
    azimuth: np.ndarray
    elevation: np.ndarray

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


def as_pattern(pattern) -> Pattern:
    """A :class:`Pattern` as is; an (N, 3) array of directions via :func:`from_directions`."""
    return pattern if isinstance(pattern, Pattern) else from_directions(pattern)
