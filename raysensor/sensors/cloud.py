"""Point clouds with the fields of a ROS ``sensor_msgs/PointCloud2`` from a Velodyne or Ouster driver,
and per-return labels (body, material, geom group) derived on the host from the geom id."""

from __future__ import annotations

import mujoco
import numpy as np

LABELS = ("geomid", "bodyid", "matid", "group")
FRAMES = ("sensor", "world")
MISSES = ("drop", "nan")
# x, y, z, intensity, ring, time as velodyne_pointcloud's PointXYZIRT (time: seconds from the scan's start)
POINT_FIELDS = [("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("intensity", "<f4"), ("ring", "<u2"), ("time", "<f4")]


def label(model: mujoco.MjModel, geomid: np.ndarray, name: str) -> np.ndarray:
    """int32 ``name`` ("bodyid", "matid" or "group": MuJoCo's geom_bodyid, geom_matid, geom_group) of
    each return's geom, -1 where ``geomid`` is -1 (matid is also -1 for a geom without material)."""
    table = {"bodyid": model.geom_bodyid, "matid": model.geom_matid, "group": model.geom_group}[name]
    hit = geomid >= 0
    return np.where(hit, table[np.where(hit, geomid, 0)], -1).astype(np.int32)


class Labels:
    """A result's per-return labels from its ``geomid`` (shaped like it) and ``model``."""

    model: mujoco.MjModel
    geomid: np.ndarray

    @property
    def bodyid(self) -> np.ndarray:
        """int32 body id (``geom_bodyid``) of each return's geom, -1 where there is no return."""
        return label(self.model, self.geomid, "bodyid")

    @property
    def matid(self) -> np.ndarray:
        """int32 material id (``geom_matid``) of each return's geom, -1 where there is none."""
        return label(self.model, self.geomid, "matid")

    @property
    def group(self) -> np.ndarray:
        """int32 geom group (``geom_group``) of each return's geom, -1 where there is no return."""
        return label(self.model, self.geomid, "group")


def check_options(frame: str, misses: str, labels) -> tuple[str, ...]:
    """Refuse a bad ``frame`` ("sensor" or "world"), ``misses`` ("drop" or "nan") or ``labels``; return
    ``labels`` as a tuple of distinct label names."""
    if frame not in FRAMES:
        raise ValueError(f"frame must be one of {list(FRAMES)}, got {frame!r}")
    if misses not in MISSES:
        raise ValueError(f"misses must be one of {list(MISSES)}, got {misses!r}")
    if isinstance(labels, str):
        labels = (labels,)
    labels = tuple(labels)
    bad = [n for n in labels if n not in LABELS]
    if bad or len(set(labels)) < len(labels):
        raise ValueError(f"labels must be distinct names among {list(LABELS)}, got {labels!r}")
    return labels


def structured(xyz: np.ndarray, intensity: np.ndarray | None, ring: np.ndarray, time: np.ndarray | None,
               hit: np.ndarray, labels: dict[str, np.ndarray], misses: str) -> np.ndarray:
    """The (M,) structured array of one cloud from per-ray arrays of one shape S (xyz: (*S, 3));
    missing intensity or time read 0; ``misses="drop"`` keeps the rays where ``hit``."""
    shape = hit.shape
    keep = hit.ravel() if misses == "drop" else np.ones(hit.size, bool)

    def flat(a):
        return np.broadcast_to(a, shape).ravel()[keep]

    out = np.empty(int(keep.sum()), POINT_FIELDS + [(n, "<i4") for n in labels])
    xyz = xyz.reshape(-1, 3)[keep]
    for k, axis in enumerate("xyz"):
        out[axis] = xyz[:, k]
    out["intensity"] = 0.0 if intensity is None else flat(intensity)
    out["ring"] = flat(ring)
    out["time"] = 0.0 if time is None else flat(time)
    for n, values in labels.items():
        out[n] = flat(values)
    return out
