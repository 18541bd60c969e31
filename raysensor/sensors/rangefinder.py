"""MuJoCo's rangefinder sensors, computed with raysensor: the same numbers as ``data.sensordata``.

MuJoCo 4.0.1's rules (read from engine_sensor.c and checked by tests/test_rangefinder.py):

* a site rangefinder casts one ray from ``site_xpos`` along the site's +z axis, excluding the
  site's body (``site_bodyid``; a site on the world body excludes every world geom);
* a camera rangefinder casts one ray per pixel of ``cam_resolution``, row-major from the top-left,
  excluding the camera's body; perspective rays start at ``cam_xpos`` along the unit pixel direction
  ``cam_xmat @ ((col + .5 - cx) / fx, -(row + .5 - cy) / fy, -1)``; orthographic rays are parallel
  to the optical axis from origins offset by ``(px / fx, -py / fy) * fovy / 2`` in the image plane.
  Intrinsics: with ``sensorsize``, ``fx = focal / sensorsize * W`` and ``cx = principal / sensorsize * W``
  (the principal point measured from the image corner); otherwise ``fx = fy = H / (2 tan(fovy / 2))``,
  ``cx = W / 2``, ``cy = H / 2``; orthographic: ``fx = cx = W / 2``, ``fy = cy = H / 2``;
* no group filter, static geoms included (flg_static = 1);
* per ray, the fields selected by ``data=`` in the order dist, dir, origin, point, normal, depth:
  dist (metres, -1 on a miss), dir (unit, zeros on a miss), origin (always), point (zeros on a miss),
  normal (zeros on a miss), depth (site: dist; camera: distance along the optical axis; -1 on a miss);
* ``cutoff > 0`` clamps every value of the sensor to ``[-cutoff, cutoff]`` after casting (the
  sensor's datatype is real).

MuJoCo does not apply a sensor's ``noise`` (``sensor_noise``, a standard deviation). With
``noise=True`` raysensor applies it as Gaussian range noise along each ray that hits
(:class:`~raysensor.effects.RangeNoise` with ``s0 = noise``): dist, point and depth move along the
ray, dir, origin and normal do not, misses keep -1; then ``cutoff`` clamps. The draws are keyed by
(``seed``, world index, ray index, frame counter), as for the other sensors.

Every geom type mj_ray casts against is cast against (see :class:`raysensor.Scene`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import mujoco
import numpy as np

from ..effects import RangeNoise, Status, check_seed, prepare
from ..checks import check_device, check_pose, check_precision
from ..guards import RebuildOnLoad
from ..kernels.types import PRECISIONS
from ..scene import Scene
from .pipeline import batch
from .rays import pixel_rays

RANGEFINDER = int(mujoco.mjtSensor.mjSENS_RANGEFINDER)
FIELDS = ("dist", "dir", "origin", "point", "normal", "depth")
FIELD_DIM = {"dist": 1, "dir": 3, "origin": 3, "point": 3, "normal": 3, "depth": 1}


def _fields(dataspec: int) -> tuple[str, ...]:
    """The selected fields of a rangefinder, in MuJoCo's order (bit k of ``sensor_intprm[i, 0]``)."""
    return tuple(name for k, name in enumerate(FIELDS) if dataspec & (1 << k))


def camera_rays(model: mujoco.MjModel, cam: int, resolution: tuple[int, int] | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
    """A camera rangefinder's rays in the camera frame: (origins, unit directions), each (H * W, 3),
    row-major from the top-left pixel; ``resolution = (W, H)`` defaults to ``cam_resolution``.

    The rangefinder's intrinsics differ from the renderer's (:func:`raysensor.sensors.rays.intrinsics`): the
    principal point is measured from the top-left corner, computed in float32 as MuJoCo does, and an
    orthographic view spreads ``fovy`` over the width as well as the height."""
    width, height = (int(x) for x in (model.cam_resolution[cam] if resolution is None else resolution))
    if model.cam_projection[cam] == mujoco.mjtProjection.mjPROJ_PERSPECTIVE:
        if model.cam_sensorsize[cam, 0] and model.cam_sensorsize[cam, 1]:
            # MuJoCo computes these in float (its model stores them as float32)
            size, res = model.cam_sensorsize[cam], np.array([width, height], np.float32)
            fx, fy = (model.cam_intrinsic[cam, :2] / size * res).astype(np.float64)
            cx, cy = (model.cam_intrinsic[cam, 2:] / size * res).astype(np.float64)
        else:
            fx = fy = 0.5 / np.tan(np.radians(model.cam_fovy[cam]) / 2) * height
            cx, cy = width / 2, height / 2
        orthographic = False
    else:
        fx, fy = width / model.cam_fovy[cam], height / model.cam_fovy[cam]
        cx, cy = width / 2, height / 2
        orthographic = True
    origins, directions = pixel_rays((fx, fy, cx, cy), orthographic, np.arange(width) + 0.5, np.arange(height) + 0.5)
    return origins.reshape(-1, 3), directions.reshape(-1, 3)


class Rangefinders(RebuildOnLoad):
    """Every rangefinder sensor of a model, computed with raysensor; build once per model.

    Calling it with an MjData (after ``mj_forward``) returns the concatenation, in sensor order, of the
    rangefinders' slices of ``data.sensordata``: a float array of length :attr:`size` (``(W, size)``
    for a sequence of W MjData). ``data.sensordata[rf.sensordata_index]`` is MuJoCo's counterpart;
    ``rf.sensor_ids[k]``'s values are ``out[rf.adr[k]:rf.adr[k] + rf.dim[k]]``.

    ``noise=True`` applies each sensor's declared ``noise`` (see the module doc); :attr:`frame` counts
    calls (it advances by one per call; set it to replay a frame) and keys the draws with ``seed``.
    It pickles as its model and arguments (and :attr:`frame`) and is rebuilt on load.
    """

    _pickled_state = ("frame",)

    def __init__(self, model: mujoco.MjModel, *, noise: bool = False, seed: int = 0, precision: str = "float32",
                 device: str = "cpu") -> None:
        if not isinstance(model, mujoco.MjModel):
            raise TypeError(f"model must be a mujoco.MjModel, got {type(model).__name__}")
        self.model = model
        self._init_kwargs = dict(model=model, noise=noise, seed=seed, precision=precision, device=device)
        self._dtype = PRECISIONS[check_precision(precision)][1]
        check_device(device)
        self.sensor_ids = np.flatnonzero(model.sensor_type == RANGEFINDER).astype(np.int32)
        self.dim = model.sensor_dim[self.sensor_ids].astype(np.int64)
        self.adr = np.concatenate([[0], np.cumsum(self.dim)[:-1]]).astype(np.int64)
        self.size = int(self.dim.sum())
        self.sensordata_index = np.concatenate(
            [np.arange(model.sensor_adr[s], model.sensor_adr[s] + model.sensor_dim[s]) for s in self.sensor_ids]
            + [np.zeros(0, np.int64)]).astype(np.int64)
        self.fields = [_fields(int(model.sensor_intprm[s, 0])) for s in self.sensor_ids]

        # per ray: frame-local origin and direction, the body it excludes, and its sensor
        self._slices, origins, dirs, body = [], [], [], []
        start = 0
        for s in self.sensor_ids:
            obj = int(model.sensor_objid[s])
            if model.sensor_objtype[s] == mujoco.mjtObj.mjOBJ_SITE:
                o, d, b = np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0]]), model.site_bodyid[obj]
            elif model.sensor_objtype[s] == mujoco.mjtObj.mjOBJ_CAMERA:
                (o, d), b = camera_rays(model, obj), model.cam_bodyid[obj]
            else:
                raise ValueError(f"rangefinder sensor {s} is attached to object type {model.sensor_objtype[s]}, "
                                 "expected a site or a camera")
            origins.append(o)
            dirs.append(d)
            body.append(np.full(len(o), b))
            self._slices.append(slice(start, start + len(o)))
            start += len(o)
        self.nray = start
        self._origins = np.concatenate(origins) if origins else np.zeros((0, 3))
        self._dirs = np.concatenate(dirs) if dirs else np.zeros((0, 3))
        # each ray skips its sensor's body: one Scene, one cast with a per-ray bodyexclude
        self._body = np.concatenate(body).astype(np.int32) if body else np.zeros(0, np.int32)
        on_site = model.sensor_objtype[self.sensor_ids] == mujoco.mjtObj.mjOBJ_SITE
        self._sites = model.sensor_objid[self.sensor_ids[on_site]]
        self._cams = model.sensor_objid[self.sensor_ids[~on_site]]
        # the frames are gathered sites first, then cameras: each sensor's place in that order, per ray
        place = np.empty(len(self.sensor_ids), np.int64)
        place[on_site], place[~on_site] = np.arange(on_site.sum()), on_site.sum() + np.arange((~on_site).sum())
        self._ray_frame = np.repeat(place, [sl.stop - sl.start for sl in self._slices])
        self._ray_camera = np.repeat(~on_site, [sl.stop - sl.start for sl in self._slices])
        self._shifted = bool(np.any(self._origins))  # orthographic cameras: rays start off the frame's origin
        # every sensor's values, flattened, as indices into the (ray, 14) table of all fields (see _table)
        column = dict(zip(FIELDS, np.cumsum([0, *FIELD_DIM.values()])[:-1]))
        self._needed = sorted({f for fields in self.fields for f in fields}, key=FIELDS.index)
        take, cutoff = [], []
        for s, sl, fields in zip(self.sensor_ids, self._slices, self.fields):
            cols = np.concatenate([column[f] + np.arange(FIELD_DIM[f]) for f in fields])
            take.append((np.arange(sl.start, sl.stop)[:, None] * 14 + cols).ravel())
            cutoff.append(np.full(take[-1].size, model.sensor_cutoff[s]))
        self._take = np.concatenate(take) if take else np.zeros(0, np.int64)
        cutoff = np.concatenate(cutoff) if cutoff else np.zeros(0)
        self._cutoff = np.where(cutoff > 0, cutoff, np.inf)  # clamps to [-cutoff, cutoff] where cutoff > 0
        self.scene = Scene(model, precision=precision, device=device)
        if not isinstance(noise, (bool, np.bool_)):
            raise TypeError(f"noise must be a bool, got {type(noise).__name__}")
        check_seed(seed)
        sigma = model.sensor_noise[self.sensor_ids] if noise else np.zeros(len(self.sensor_ids))
        # one prepared RangeNoise per noisy sensor: (slice of its rays, Effects)
        self._noise = [(sl, prepare(model, [RangeNoise(s0=float(sd))], seed, precision=precision, device=device))
                       for sl, sd in zip(self._slices, sigma) if sd > 0]
        self.frame = 0

    def _frames(self, worlds: list[mujoco.MjData]) -> tuple[np.ndarray, np.ndarray]:
        """Every sensor's frame in every world, sites then cameras: positions (W, F, 3), rotations (W, F, 3, 3)."""
        pos = np.stack([np.concatenate([d.site_xpos[self._sites], d.cam_xpos[self._cams]]) for d in worlds])
        mat = np.stack([np.concatenate([d.site_xmat[self._sites], d.cam_xmat[self._cams]]) for d in worlds])
        return pos, mat.reshape(len(worlds), -1, 3, 3)

    def _check_frames(self, pos: np.ndarray, mat: np.ndarray) -> None:
        """A clear error naming the first sensor whose frame has no valid pose."""
        if math.isfinite(pos.sum() + mat.sum()) and mat.any(axis=(2, 3)).all():  # the usual case, in few passes
            return
        kinds = [("site", mujoco.mjtObj.mjOBJ_SITE, o) for o in self._sites] + \
                [("camera", mujoco.mjtObj.mjOBJ_CAMERA, o) for o in self._cams]
        for f, (kind, objtype, obj) in enumerate(kinds):
            check_pose(kind, mujoco.mj_id2name(self.model, objtype, int(obj)) or str(obj), pos[:, f],
                       mat[:, f].reshape(-1, 9))

    def __call__(self, data: mujoco.MjData | Sequence[mujoco.MjData], *, world=None,
                 worlds: Sequence[int] | None = None) -> np.ndarray:
        """The rangefinders' sensordata for one MjData, (size,), or a sequence, (W, size).
        ``world``: the noise's world keys, ``worlds``: the MjData to cast, as :meth:`raysensor.Lidar.scan`."""
        worlds, _, keys, batched = batch(data, world, worlds)
        W = len(worlds)
        frame, self.frame = self.frame, self.frame + 1
        state = self.scene.posed(worlds)  # checks the data, reads the geom poses (this call's own)
        if not self.size:
            out = np.empty((W, 0), self._dtype)
            return out if batched else out[0]
        pos, mat = self._frames(worlds)
        self._check_frames(pos, mat)
        # world-frame rays of every rangefinder in every world
        rot = mat[:, self._ray_frame]  # (W, R, 3, 3)
        vec = np.einsum("wrij,rj->wri", rot, self._dirs)
        pnt = pos[:, self._ray_frame]
        if self._shifted:
            pnt = pnt + np.einsum("wrij,rj->wri", rot, self._origins)
        dist, geomid, normal = self.scene.cast(pnt, vec, bodyexclude=self._body, poses=state)
        for sl, effects in self._noise:  # noisy hits move along their ray
            n = sl.stop - sl.start
            noisy, status, _ = effects.apply(np.ascontiguousarray(dist[:, sl]), np.ascontiguousarray(geomid[:, sl]),
                                             np.ascontiguousarray(normal[:, sl]), vec[:, sl], n, np.eye(3)[None], 0,
                                             keys, frame, ray_offset=sl.start)
            dist[:, sl] = np.where(status == Status.HIT, noisy, dist[:, sl])
        table = self._table(pos, rot, pnt, vec, dist.astype(np.float64), geomid >= 0, normal)
        out = np.clip(table.reshape(W, -1)[:, self._take], -self._cutoff, self._cutoff).astype(self._dtype)
        return out if batched else out[0]

    def _table(self, pos, rot, pnt, vec, dist, hit, normal) -> np.ndarray:
        """(W, R, 14) every field of every ray (dist, dir, origin, point, normal, depth; see the module
        doc), the ones no sensor reads left zero."""
        table = np.zeros((*dist.shape, 14))
        table[..., 0] = dist
        need = self._needed
        if "dir" in need:
            table[..., 1:4] = np.where(hit[..., None], vec, 0.0)
        if "origin" in need:
            table[..., 4:7] = pnt
        if "point" in need or "depth" in need:
            point = np.where(hit[..., None], pnt + dist[..., None] * vec, 0.0)
            table[..., 7:10] = point
        if "normal" in need:
            table[..., 10:13] = normal
        if "depth" in need:  # a camera's along its optical axis (-z), a site's the distance
            axial = -np.einsum("wri,wri->wr", point - pos[:, self._ray_frame], rot[..., 2])
            table[..., 13] = np.where(self._ray_camera, np.where(hit, axial, -1.0), dist)
        return table


def rangefinders(model: mujoco.MjModel, data: mujoco.MjData | Sequence[mujoco.MjData], *, noise: bool = False,
                 seed: int = 0, precision: str = "float32", device: str = "cpu") -> np.ndarray:
    """Every rangefinder sensor of ``model`` for ``data`` (see :class:`Rangefinders`; builds one each
    call, so keep a :class:`Rangefinders` for repeated use: here the noise's frame counter is always 0,
    so the same ``seed`` gives the same noise)."""
    return Rangefinders(model, noise=noise, seed=seed, precision=precision, device=device)(data)
