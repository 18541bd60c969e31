"""What a sensor sees, drawn over MuJoCo's own rendering of the scene: a lidar's points or a depth
camera's frustum on ``mujoco.Renderer``'s offscreen image (needs an OpenGL context; headless:
``MUJOCO_GL=egl``)."""

from __future__ import annotations

import mujoco
import numpy as np

from .sensors.camera import DepthCamera
from .sensors.rays import intrinsics
from .io import colourise
from .checks import object_id

FRUSTUM_RGB = (255, 255, 255)


def _project(model: mujoco.MjModel, data: mujoco.MjData, camid: int, width: int, height: int,
             points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World points (N, 3) -> (row, col) int pixel indices of camera ``camid``'s image (MuJoCo's pixel
    convention) and their depth along its optical axis (<= 0: behind the camera)."""
    fx, fy, cx, cy = intrinsics(model, camid, width, height)
    local = (points - data.cam_xpos[camid]) @ data.cam_xmat[camid].reshape(3, 3)  # camera frame
    depth = -local[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        col = np.floor(cx + fx * local[:, 0] / depth)
        row = np.floor(cy - fy * local[:, 1] / depth)
    return row, col, depth


def _frustum_points(model: mujoco.MjModel, data: mujoco.MjData, camera: DepthCamera, far: float,
                    samples: int = 400) -> np.ndarray:
    """World points along the edges of ``camera``'s view pyramid, from its pose to depth ``far``."""
    fx, fy, cx, cy = camera.intrinsics
    corners = np.array([[(u - cx) / fx, -(v - cy) / fy, -1.0] for u, v in
                        ((0, 0), (camera.width, 0), (camera.width, camera.height), (0, camera.height))]) * far
    edges = [(np.zeros(3), c) for c in corners] + [(corners[k], corners[(k + 1) % 4]) for k in range(4)]
    s = np.linspace(0, 1, samples)[:, None]
    local = np.concatenate([a + s * (b - a) for a, b in edges])
    pos, rot = camera.mount.pose(data)
    return pos + local @ rot.T


def overlay(model: mujoco.MjModel, data: mujoco.MjData, camera: str | int, *, points=None, values=None,
            frustum: DepthCamera | None = None, frustum_range: float = 1.0, width: int = 640, height: int = 480,
            radius: int = 1, occlude: bool = True) -> np.ndarray:
    """(height, width, 3) uint8: ``mujoco.Renderer``'s image of ``data`` from ``camera`` (a name or id;
    at most the model's offscreen size, 640 x 480 by default) with, drawn over it:

    points: (N, 3) world points (e.g. ``scan.points_world``; NaN ones skipped) as squares of
      ``2 radius + 1`` pixels, coloured by ``values`` (N,) (default: distance from the view camera),
      light yellow to dark blue from the 2nd to the 98th percentile of all the points' values; with
      ``occlude`` a point the rendered scene hides (nearer than the point by more than 1% + 1 cm
      everywhere within a pixel of it) is left out.
    frustum: a :class:`DepthCamera` whose view pyramid, from its pose in ``data`` to ``frustum_range``
      metres along its optical axis, is drawn in white lines.
    """
    camid = object_id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera, "camera")
    if frustum is not None and not isinstance(frustum, DepthCamera):
        raise TypeError(f"frustum must be a raysensor.DepthCamera, got {type(frustum).__name__}")
    if not (np.isfinite(frustum_range) and frustum_range > 0):
        raise ValueError(f"frustum_range must be a positive number of metres, got {frustum_range!r}")
    with mujoco.Renderer(model, height, width) as renderer:
        renderer.update_scene(data, camera=camid)
        image = renderer.render().copy()
        renderer.enable_depth_rendering()
        renderer.update_scene(data, camera=camid)
        scene_depth = renderer.render()
    if points is not None:
        pts = np.asarray(points, np.float64).reshape(-1, 3)
        keep = np.all(np.isfinite(pts), axis=1)
        row, col, depth = _project(model, data, camid, width, height, pts)
        if values is None:
            vals = np.linalg.norm(pts - data.cam_xpos[camid], axis=1)
        else:
            vals = np.asarray(values, np.float64).reshape(-1)
            if vals.shape != (len(pts),):
                raise ValueError(f"values must hold one number per point ({len(pts)}), got shape {vals.shape}")
        finite = vals[keep & np.isfinite(vals)]
        # percentiles: a far horizon does not flatten the rest
        lo, hi = np.percentile(finite, (2, 98)) if len(finite) else (0.0, 1.0)
        keep &= (depth > 0) & (row >= 0) & (row < height) & (col >= 0) & (col < width) & np.isfinite(vals)
        r, c = row[keep].astype(int), col[keep].astype(int)
        if occlude:  # against the farthest rendered depth around the pixel: a surface seen at grazing
            # angles changes depth across one pixel
            padded = np.pad(scene_depth, 1, mode="edge")
            around = np.max([padded[1 + dr:height + 1 + dr, 1 + dc:width + 1 + dc]
                             for dr in (-1, 0, 1) for dc in (-1, 0, 1)], axis=0)
            seen = depth[keep] <= around[r, c] * 1.01 + 0.01
            keep[np.flatnonzero(keep)[~seen]] = False
            r, c = r[seen], c[seen]
        v = vals[keep]
        rgb = colourise((v - lo) / (hi - lo) if hi > lo else np.zeros_like(v))
        order = np.argsort(-depth[keep])  # far first, so nearer points are drawn on top
        for dr in range(-radius, radius + 1):
            for dc in range(-radius, radius + 1):
                rr, cc = np.clip(r[order] + dr, 0, height - 1), np.clip(c[order] + dc, 0, width - 1)
                image[rr, cc] = rgb[order]
    if frustum is not None:
        row, col, depth = _project(model, data, camid, width, height, _frustum_points(model, data, frustum,
                                                                                    frustum_range))
        on = (depth > 0) & (row >= 0) & (row < height) & (col >= 0) & (col < width)
        image[row[on].astype(int), col[on].astype(int)] = FRUSTUM_RGB
    return image
