"""Ray generation: a camera's pixel rays from its intrinsics, a beam's divergence cone, and the rays of
a sweep (MotionDistortion) from the sensor's poses during it. Frames: a camera's is MuJoCo's
``cam_xmat`` (x right, y up, looking along -z); a sensor's rays are given in its frame, turned into
the world frame by its pose."""

from __future__ import annotations

from collections.abc import Callable

import mujoco
import numpy as np

from ..effects import BeamDivergence
from ..checks import object_id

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


def world_pixel_rays(model: mujoco.MjModel, data: mujoco.MjData, camera: int | str, width: int, height: int,
                     ) -> tuple[np.ndarray, np.ndarray]:
    """(pnt, vec), each (height*width, 3): world-frame origins and unit directions of the pixel-centre
    rays of ``camera``, row-major from the top-left, as :class:`~raysensor.DepthCamera` casts them."""
    camid = object_id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera, "camera")
    orthographic = model.cam_projection[camid] == mujoco.mjtProjection.mjPROJ_ORTHOGRAPHIC
    origins, directions = pixel_rays(intrinsics(model, camid, width, height), orthographic,
                                     np.arange(width) + 0.5, np.arange(height) + 0.5)
    rot = data.cam_xmat[camid].reshape(3, 3)
    return data.cam_xpos[camid] + origins.reshape(-1, 3) @ rot.T, directions.reshape(-1, 3) @ rot.T


def cone_rays(directions: np.ndarray, divergence: BeamDivergence) -> np.ndarray:
    """(N * S, 3) unit sub-ray directions of (N, 3) unit beams, beam-major (S = ``divergence.subrays``):
    each beam's axis first, then its rings from the inside out, azimuths from a perpendicular axis."""
    d = np.asarray(directions, np.float64)
    helper = np.where((np.abs(d[:, 0]) < 0.9)[:, None], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    e1 = np.cross(d, helper)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(d, e1)
    n = divergence.rings
    alpha = np.concatenate([[0.0], *(np.full(6 * k, k / n * divergence.half_angle) for k in range(1, n + 1))])
    phi = np.concatenate([[0.0], *(2 * np.pi * np.arange(6 * k) / (6 * k) for k in range(1, n + 1))])
    side = np.cos(phi)[:, None, None] * e1 + np.sin(phi)[:, None, None] * e2  # (S, N, 3)
    sub = np.cos(alpha)[:, None, None] * d + np.sin(alpha)[:, None, None] * side
    return np.ascontiguousarray(sub.transpose(1, 0, 2)).reshape(-1, 3)


def sweep_poses(start: list[mujoco.MjData], end, offsets: np.ndarray,
                pose_of: Callable[[mujoco.MjData], tuple[np.ndarray, np.ndarray]]
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The sensor's poses during a sweep, at each of ``offsets`` (seconds after the sweep starts; a
    sensor passes its distinct ray times): (fraction (K,) in [0, 1] of the way from ``start`` to
    ``end``, pos (W, K, 3), xmat (W, K, 3, 3), times (W, K) in seconds). ``pose_of(d)`` reads the
    sensor's world-frame pose (pos (3,), xmat (3, 3)) from an MjData; orientations are slerped,
    positions interpolated linearly."""
    if end is None:
        raise ValueError("end is required with MotionDistortion: the MjData at the end of the sweep")
    ends = [end] if isinstance(end, mujoco.MjData) else list(end)
    if len(ends) != len(start):
        raise ValueError(f"end must hold one MjData per world ({len(start)}), got {len(ends)}")
    span = np.array([e.time - d.time for d, e in zip(start, ends)])
    if not np.all(span > 0) or np.ptp(span) > 1e-9 * span.max():
        raise ValueError(f"end.time - data.time must be positive and the same in every world, got {span}")
    if offsets.max(initial=0.0) > span[0] * (1 + 1e-9):
        raise ValueError(f"the sweep lasts {offsets.max():.6g} s, longer than end.time - data.time = {span[0]:.6g} s")
    fraction = np.clip(offsets / span[0], 0.0, 1.0)
    pos0, rot0 = (np.stack(a) for a in zip(*map(pose_of, start)))
    pos1, rot1 = (np.stack(a) for a in zip(*map(pose_of, ends)))
    pos = pos0[:, None] + fraction[:, None] * (pos1 - pos0)[:, None]
    # slerp: turn from rot0 about the axis of rot0^T rot1 by the fraction of its angle
    rel = np.swapaxes(rot0, -1, -2) @ rot1
    turn = np.zeros((len(start), 3))
    for w, m in enumerate(rel):
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, m.ravel())
        mujoco.mju_quat2Vel(turn[w], quat, 1.0)  # axis * angle
    angle = np.linalg.norm(turn, axis=1, keepdims=True)  # (W, 1)
    axis = np.divide(turn, angle, out=np.zeros_like(turn), where=angle > 0)
    cross = np.zeros((len(start), 3, 3))  # the cross-product matrix of each axis
    cross[:, 0, 1], cross[:, 0, 2], cross[:, 1, 2] = -axis[:, 2], axis[:, 1], -axis[:, 0]
    cross -= np.swapaxes(cross, -1, -2)
    a = (fraction[None] * angle)[..., None, None]  # (W, K, 1, 1): Rodrigues' formula per time
    step = np.eye(3) + np.sin(a) * cross[:, None] + (1 - np.cos(a)) * (cross @ cross)[:, None]
    xmat = rot0[:, None] @ step
    return fraction, pos, xmat, np.stack([d.time for d in start])[:, None] + offsets


def sweep_rays(pos: np.ndarray, xmat: np.ndarray, origins: np.ndarray, directions: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """World-frame rays (pnt, vec), each (W, K, n, 3), of sensor-frame ``origins``/``directions``
    (K, n, 3) in K groups, group k leaving the pose ``pos[:, k]``, ``xmat[:, k]`` (:func:`sweep_poses`)."""
    rot_t = np.swapaxes(xmat, -1, -2)[:, :, None]  # (W, K, 1, 3, 3), broadcast over each group's rays
    vec = np.matmul(directions[..., None, :], rot_t)[..., 0, :]
    pnt = pos[:, :, None] + (np.matmul(origins[..., None, :], rot_t)[..., 0, :] if np.any(origins) else 0.0)
    return np.broadcast_to(pnt, vec.shape), vec
