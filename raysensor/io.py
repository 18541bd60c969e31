"""Writers for sensor outputs: 16-bit depth PNGs, lossless float32 depth ``.npy``, colour previews,
PLY and PCD point clouds, scan top views.

PNGs are written with zlib and struct only (no image library needed).
"""

from __future__ import annotations

import struct
import zlib
from os import PathLike

import numpy as np

from .guards import warn

# anchor colours of the preview colour map, from 0 (near) to 1 (far)
_COLOURS = np.array([[255, 240, 120], [250, 150, 40], [215, 50, 90], [120, 30, 150], [30, 30, 110]], np.float64)
NO_HIT_RGB = (0, 0, 0)
BACKGROUND_RGB = (24, 24, 28)

_PLY_TYPES = {np.dtype(np.float32): "float", np.dtype(np.float64): "double", np.dtype(np.int8): "char",
              np.dtype(np.uint8): "uchar", np.dtype(np.int16): "short", np.dtype(np.uint16): "ushort",
              np.dtype(np.int32): "int", np.dtype(np.uint32): "uint"}


def _write_png(path: str | PathLike, image: np.ndarray) -> None:
    """(H, W) uint16 greyscale or (H, W, 3) uint8 RGB -> PNG file, rows from the top."""
    if image.dtype == np.uint16 and image.ndim == 2:
        bit_depth, colour_type, rows = 16, 0, image.astype(">u2").view(np.uint8)
    elif image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] == 3:
        bit_depth, colour_type, rows = 8, 2, image.reshape(image.shape[0], -1)
    else:
        raise ValueError(f"image must be (H, W) uint16 or (H, W, 3) uint8, got {image.shape} {image.dtype}")
    height, width = image.shape[:2]
    if height == 0 or width == 0:
        raise ValueError(f"image must not be empty, got shape {image.shape}")
    raw = np.hstack([np.zeros((height, 1), np.uint8), rows.reshape(height, -1)])  # filter type 0 per row

    def chunk(tag: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + tag + body + struct.pack(">I", zlib.crc32(tag + body))

    header = struct.pack(">IIBBBBB", width, height, bit_depth, colour_type, 0, 0, 0)
    with open(path, "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(raw.tobytes(), 6))
                + chunk(b"IEND", b""))


def save_image(path: str | PathLike, image) -> None:
    """Write an (H, W, 3) uint8 RGB image (rows from the top) as a PNG."""
    _write_png(path, np.asarray(image))


def _as_image(name: str, depth) -> np.ndarray:
    try:
        arr = np.asarray(depth, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise TypeError(f"{name} must be a numeric (H, W) array, got {type(depth).__name__}") from err
    if arr.ndim != 2 or arr.size == 0:
        raise ValueError(f"{name} must be a non-empty (H, W) array, got shape {arr.shape}")
    return arr


def save_depth_png(path: str | PathLike, depth, *, unit: float = 0.001) -> None:
    """Write ``depth`` (H, W) as a 16-bit greyscale PNG of ``round(depth / unit)``.

    unit: the depth one count stands for, in the model's length units (default 0.001: millimetres for a
    model in metres, so at most 65.535 m; 0.01: centimetres, up to 655.35 m). 0 means no data: no-hit
    pixels (not finite, or depth <= 0) and depths under half a unit are stored as 0, and so are depths
    beyond ``65535 * unit``, with a warning saying how many (a clipped value would read as a valid
    depth). For every depth without loss use :func:`save_depth_npy`.
    """
    arr = _as_image("depth", depth)
    if isinstance(unit, (bool, np.bool_)) or not isinstance(unit, (int, float, np.integer, np.floating)):
        raise TypeError(f"unit must be a positive number (length units per count), got {type(unit).__name__}")
    if not (np.isfinite(unit) and unit > 0):
        raise ValueError(f"unit must be a positive finite number (length units per count), got {unit}")
    valid = np.isfinite(arr) & (arr > 0)
    counts = np.rint(np.where(valid, arr, 0) / unit)
    beyond = counts > 65535
    if beyond.any():
        warn(f"save_depth_png: {int(beyond.sum())} pixel(s) deeper than {65535 * unit:g} (65535 x unit {unit:g}) "
             f"written as 0 (no data); pass a larger unit or use save_depth_npy")
        counts[beyond] = 0
    _write_png(path, counts.astype(np.uint16))


def save_depth_npy(path: str | PathLike, depth) -> None:
    """Write ``depth`` (any shape, e.g. (H, W) or a batch) losslessly as a float32 ``.npy`` file
    (``numpy.load`` reads it), in the model's length units; no-hit values (inf, 0, NaN) are kept as
    they are. float64 depth is rounded to float32."""
    try:
        arr = np.asarray(depth, dtype=np.float32)
    except (TypeError, ValueError) as err:
        raise TypeError(f"depth must be a numeric array, got {type(depth).__name__}") from err
    with open(path, "wb") as f:  # np.save would append .npy to a path without it
        np.save(f, arr)


def colourise(t: np.ndarray) -> np.ndarray:
    """(...,) values in [0, 1] (clipped) -> (..., 3) uint8 colours: light yellow at 0 (near) to dark blue at 1."""
    t = np.clip(t, 0, 1)
    x = np.linspace(0, 1, len(_COLOURS))
    return np.stack([np.interp(t, x, _COLOURS[:, c]) for c in range(3)], -1).round().astype(np.uint8)


def save_depth_preview(path: str | PathLike, depth, *, vmin: float | None = None, vmax: float | None = None) -> None:
    """Write ``depth`` (H, W) as an 8-bit RGB PNG for people: no-hit pixels (not finite, or <= 0) are
    black; the others are coloured by inverse depth from light yellow at ``vmin`` to dark blue at
    ``vmax`` (default: the nearest and farthest hit), so near detail shows and a distant horizon does
    not flatten the picture."""
    arr = _as_image("depth", depth)
    valid = np.isfinite(arr) & (arr > 0)
    lo = float(vmin) if vmin is not None else float(np.min(arr[valid])) if valid.any() else 1.0
    hi = float(vmax) if vmax is not None else float(np.max(arr[valid])) if valid.any() else 1.0
    if not 0 < lo <= hi:
        raise ValueError(f"vmin and vmax must satisfy 0 < vmin <= vmax, got {lo}, {hi}")
    inv = 1 / np.where(valid, arr, lo)
    rgb = colourise((1 / lo - inv) / (1 / lo - 1 / hi) if hi > lo else np.zeros_like(arr))
    rgb[~valid] = NO_HIT_RGB
    _write_png(path, rgb)


def save_ply(path: str | PathLike, points, **fields) -> None:
    """Write a binary little-endian PLY point cloud: ``x y z`` float32 from ``points`` (N, 3), then one
    scalar property per keyword, each N values whose dtype picks the PLY type (float32, float64,
    int8/16/32, uint8/16/32), e.g. ``range=r.astype(np.float32), ring=ring.astype(np.uint16)``.

    Points are written as given (drop NaN no-hit points first if the reader should not see them).
    """
    pts = np.asarray(points)
    if pts.ndim < 1 or pts.shape[-1] != 3 or not np.issubdtype(pts.dtype, np.number):
        raise ValueError(f"points must be a numeric (N, 3) array, got shape {pts.shape} dtype {pts.dtype}")
    pts = pts.reshape(-1, 3)
    columns = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    values = {}
    for name, value in fields.items():
        arr = np.asarray(value)
        if name in ("x", "y", "z") or not name.isidentifier():
            raise ValueError(f"field name {name!r} must be an identifier other than x, y, z")
        if arr.dtype not in _PLY_TYPES:
            raise TypeError(f"field {name!r} has dtype {arr.dtype}; use one of {[str(t) for t in _PLY_TYPES]}")
        if arr.size != len(pts):
            raise ValueError(f"field {name!r} has {arr.size} values for {len(pts)} points")
        columns.append((name, arr.dtype.newbyteorder("<")))
        values[name] = arr.reshape(-1)
    table = np.empty(len(pts), dtype=columns)
    table["x"], table["y"], table["z"] = pts[:, 0], pts[:, 1], pts[:, 2]
    for name, arr in values.items():
        table[name] = arr
    header = ["ply", "format binary_little_endian 1.0", f"element vertex {len(pts)}",
              "property float x", "property float y", "property float z"]
    header += [f"property {_PLY_TYPES[np.dtype(values[n].dtype)]} {n}" for n in values]
    with open(path, "wb") as f:
        f.write(("\n".join(header + ["end_header"]) + "\n").encode("ascii"))
        f.write(table.tobytes())


_PCD_TYPES = {"f": "F", "u": "U", "i": "I"}


def save_pcd(path: str | PathLike, cloud, *, binary: bool = True) -> None:
    """Write a PCD v0.7 point cloud (PCL's format): ``cloud`` is a structured array (as
    :meth:`raysensor.Scan.cloud` returns; every field a float, int or unsigned scalar) or an
    (N, 3) array of x, y, z. ``binary=True`` writes the packed little-endian records (``DATA binary``),
    else one text line per point (``DATA ascii``; NaN as ``nan``). WIDTH is N and HEIGHT 1."""
    arr = np.asarray(cloud)
    if arr.dtype.names is None:
        if arr.ndim != 2 or arr.shape[1] != 3 or not np.issubdtype(arr.dtype, np.number):
            raise ValueError(f"cloud must be a structured array or a numeric (N, 3) array, got shape {arr.shape} "
                             f"dtype {arr.dtype}")
        xyz = arr.astype("<f4")
        arr = np.empty(len(xyz), [("x", "<f4"), ("y", "<f4"), ("z", "<f4")])
        arr["x"], arr["y"], arr["z"] = xyz.T
    if arr.ndim != 1:
        raise ValueError(f"cloud must be one-dimensional (N,), got shape {arr.shape}")
    fields = [(n, arr.dtype[n]) for n in arr.dtype.names]
    for name, dt in fields:
        if dt.kind not in _PCD_TYPES or dt.shape or not name.isidentifier():
            raise TypeError(f"cloud field {name!r} must be a named float, int or unsigned scalar, got {dt}")
    header = ["# .PCD v0.7 - Point Cloud Data file format", "VERSION 0.7",
              "FIELDS " + " ".join(n for n, _ in fields), "SIZE " + " ".join(str(dt.itemsize) for _, dt in fields),
              "TYPE " + " ".join(_PCD_TYPES[dt.kind] for _, dt in fields), "COUNT " + " ".join("1" for _ in fields),
              f"WIDTH {len(arr)}", "HEIGHT 1", "VIEWPOINT 0 0 0 1 0 0 0", f"POINTS {len(arr)}",
              f"DATA {'binary' if binary else 'ascii'}"]
    with open(path, "wb") as f:
        f.write(("\n".join(header) + "\n").encode("ascii"))
        if binary:
            packed = np.empty(len(arr), [(n, dt.newbyteorder("<")) for n, dt in fields])  # no padding
            for n, _ in fields:
                packed[n] = arr[n]
            f.write(packed.tobytes())
        else:
            formats = ["%.9g" if dt.kind == "f" else "%d" for _, dt in fields]
            columns = [arr[n].astype(np.float64 if dt.kind == "f" else np.int64) for n, dt in fields]
            lines = (" ".join(fmt % v for fmt, v in zip(formats, row)) for row in zip(*columns))
            f.write(("\n".join(lines) + "\n").encode("ascii"))


def save_scan_topview(path: str | PathLike, points_xy, *, values=None, origin=(0.0, 0.0),
                      extent: float | None = None, size: int = 512) -> None:
    """Write a scan seen from above as a ``size`` x ``size`` RGB PNG.

    points_xy: (N, 2) or (N, 3) world points (only x and y are used; NaN points are skipped).
    values: (N,) numbers to colour by (default: distance from ``origin`` in the xy plane), light
      yellow for the smallest to dark blue for the largest in view.
    origin: the view's centre, drawn as a white cross (e.g. the lidar's position).
    extent: half the width of the view in model length units; default fits every point.
    The image's +x is world +x (to the right) and its top is world +y.
    """
    pts = np.asarray(points_xy, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] not in (2, 3):
        raise ValueError(f"points_xy must have shape (N, 2) or (N, 3), got {pts.shape}")
    if isinstance(size, (bool, np.bool_)) or not isinstance(size, (int, np.integer)) or size < 8:
        raise ValueError(f"size must be an int >= 8, got {size!r}")
    centre = np.asarray(origin, dtype=np.float64)[:2]
    xy = pts[:, :2] - centre
    vals = np.hypot(xy[:, 0], xy[:, 1]) if values is None else np.asarray(values, dtype=np.float64).reshape(-1)
    if len(vals) != len(xy):
        raise ValueError(f"values has {len(vals)} entries for {len(xy)} points")
    keep = np.all(np.isfinite(xy), axis=1) & np.isfinite(vals)
    if extent is None:
        extent = 1.05 * float(np.max(np.abs(xy[keep]), initial=0.0)) or 1.0
    elif not extent > 0:
        raise ValueError(f"extent must be > 0, got {extent}")
    keep &= np.all(np.abs(xy) <= extent, axis=1)  # the points in view set the colour range
    xy, vals = xy[keep], vals[keep]
    image = np.empty((size, size, 3), np.uint8)
    image[:] = BACKGROUND_RGB
    col = np.floor((xy[:, 0] / extent + 1) * size / 2).astype(np.int64)
    row = np.floor((1 - xy[:, 1] / extent) * size / 2).astype(np.int64)
    lo, hi = (vals.min(), vals.max()) if len(vals) else (0.0, 0.0)
    rgb = colourise((vals - lo) / ((hi - lo) or 1.0))
    for dr in (-1, 0, 1):  # 3 x 3 pixel dots
        for dc in (-1, 0, 1):
            r, c = row + dr, col + dc
            inside = (r >= 0) & (r < size) & (c >= 0) & (c < size)
            image[r[inside], c[inside]] = rgb[inside]
    mid, arm = size // 2, max(size // 64, 2)
    image[mid, mid - arm:mid + arm + 1] = 255
    image[mid - arm:mid + arm + 1, mid] = 255
    _write_png(path, image)
