"""Where a sensor sits: a site, camera or body of the model, with an optional offset in its frame."""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from .checks import check_pose, check_vector as _vector
from .guards import warn
from .inside import auto_candidates, auto_geoms, exclusion
from .checks import object_id

# kind -> (object type, MjData position field, MjData orientation field)
KINDS = {"site": (mujoco.mjtObj.mjOBJ_SITE, "site_xpos", "site_xmat"),
         "camera": (mujoco.mjtObj.mjOBJ_CAMERA, "cam_xpos", "cam_xmat"),
         "body": (mujoco.mjtObj.mjOBJ_BODY, "xpos", "xmat")}


class Mount:
    """A sensor's frame: the frame of a site, camera or body (the body frame, ``xpos``/``xmat``, as
    MJCF places a body's children; not its inertial frame), moved by ``pos`` (metres) and turned by
    ``quat`` (MuJoCo's w, x, y, z; normalised here) given in that frame, as MJCF places a child site.

    ``pose(data)`` is ``(xpos + xmat @ pos, xmat @ R(quat))``; without an offset, the object's own
    pose, read as is.
    """

    def __init__(self, model: mujoco.MjModel, kind: str, obj: str | int, pos=None, quat=None) -> None:
        if kind not in KINDS:
            raise ValueError(f"a sensor mounts on one of {list(KINDS)}, got {kind!r}")
        objtype, self._xpos, self._xmat = KINDS[kind]
        self.kind = kind
        self.id = object_id(model, objtype, obj, kind)
        self.name = mujoco.mj_id2name(model, objtype, self.id) or str(self.id)
        self.pos = None if pos is None else _vector("pos", pos, 3)
        self.rot = None
        if quat is not None:
            q = _vector("quat", quat, 4)
            norm = np.sqrt(q @ q)
            if not norm > 1e-12:
                raise ValueError(f"quat must be a non-zero quaternion (w, x, y, z), got {quat!r}")
            self.rot = np.empty(9)
            mujoco.mju_quat2Mat(self.rot, q / norm)
            self.rot = self.rot.reshape(3, 3)

    def __repr__(self) -> str:
        offset = "" if self.pos is None and self.rot is None else " with an offset"
        return f"{self.kind} {self.name!r}{offset}"

    def pose(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """The sensor's world-frame position (3,) and orientation (3, 3) (columns: the sensor's axes)."""
        xpos, xmat = getattr(data, self._xpos)[self.id], getattr(data, self._xmat)[self.id].reshape(3, 3)
        if self.pos is not None:
            xpos = xpos + xmat @ self.pos
        if self.rot is not None:
            xmat = xmat @ self.rot
        return xpos, xmat

    def poses(self, worlds: Sequence[mujoco.MjData]) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`pose` of each world, (W, 3) and (W, 3, 3), refusing worlds where the object's pose
        is not finite (see :func:`raysensor.checks.check_pose`)."""
        if len(worlds) == 1:
            xpos = getattr(worlds[0], self._xpos)[self.id][None]
            xmat = getattr(worlds[0], self._xmat)[self.id].reshape(1, 3, 3)
        else:
            xpos = np.stack([getattr(d, self._xpos)[self.id] for d in worlds])
            xmat = np.stack([getattr(d, self._xmat)[self.id] for d in worlds]).reshape(-1, 3, 3)
        check_pose(self.kind, self.name, xpos, xmat)
        if self.pos is not None:
            xpos = xpos + xmat @ self.pos
        if self.rot is not None:
            xmat = xmat @ self.rot
        return xpos, xmat


class MountedSensor:
    """What a Lidar and a DepthCamera share about where they sit: their ``mount``, the ``scene`` they
    cast with, and what their rays skip (:meth:`excluded_geoms`): the geoms of ``_static`` always,
    and with ``bodyexclude="auto"`` those among ``_auto_geoms`` that contain the sensor."""

    model: mujoco.MjModel
    mount: Mount
    name: str
    _static: tuple[int, ...]
    _auto_geoms: np.ndarray | None

    def _exclusion(self, bodyexclude, subtree, geomexclude) -> None:
        """Set the exclusion from the constructor's arguments (see :func:`raysensor.inside.exclusion`),
        once ``scene`` is built."""
        auto, static = exclusion(self.model, bodyexclude, subtree, geomexclude)
        self.bodyexclude = bodyexclude
        self._static = tuple(int(g) for g in static)
        self._auto_geoms = auto_candidates(self.scene) if auto else None
        self._warned: set[int] = set()

    def excluded_geoms(self, data: mujoco.MjData) -> np.ndarray:
        """The geom ids (ascending) this sensor's rays skip in ``data``: those the exclusion names, and
        with ``bodyexclude="auto"`` the geoms whose solid contains the sensor's position."""
        pos, _ = self._check_worlds([data])
        return np.array(self._excluded([data], pos)[0], dtype=np.int64)

    def _check_worlds(self, worlds: list[mujoco.MjData]) -> tuple[np.ndarray, np.ndarray]:
        """MjData of this sensor's model, with a mount pose that mj_forward filled: the mount's poses,
        (W, 3) and (W, 3, 3)."""
        if not worlds:
            raise ValueError("data must hold at least one MjData")
        for d in worlds:
            self.scene.check_data(d)
        return self.mount.poses(worlds)

    def _excluded(self, worlds: list[mujoco.MjData], pos: np.ndarray) -> list[tuple[int, ...]]:
        """Each world's geoms to skip for the sensor at ``pos`` (W, 3); the first time "auto" skips a
        geom, a warning names it."""
        if self._auto_geoms is None:
            return [self._static] * len(worlds)
        out = []
        for found in auto_geoms(self.model, worlds, pos, self._auto_geoms):
            new = [int(g) for g in found if int(g) not in self._warned]
            if new:
                self._warned.update(new)
                names = [mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom {g}" for g in new]
                warn(f"{type(self).__name__} {self.name!r} sits inside geom(s) {names}: bodyexclude='auto' skips "
                     "them (pass bodyexclude=-1 to see them)")
            out.append(tuple(sorted({*self._static, *map(int, found)})) if len(found) else self._static)
        return out
