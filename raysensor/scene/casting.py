"""One cast of a scene's state: the kernel's per-cast fields (rays, recentring, outputs), the launch,
and the results."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import warp as wp

from ..checks import check_directions, check_threads
from ..kernels.cast import tile_count
from ..kernels.effects import Status, params_struct
from ..kernels.launch import MIN_RAYS_PER_THREAD, launch_sliced
from ..kernels.types import BLOCKS_ABOVE, BLOCKS_BELOW_WIDTH, GEOM_MESH, TILE_COLS, tile_rows
from .poses import Poses
from .tables import Geometry, GeomTable


class RayHits(NamedTuple):
    """Result of a cast, shaped like the rays (the last axis of ``vec`` dropped).

    dist: distance in units of |vec| (as mj_ray), -1 on a miss.
    geomid: int32 geom id, -1 on a miss.
    normal: unit world-frame surface normal at the hit, as mj_ray reports it (a mesh or height-field
      triangle's by its winding, whichever side was hit), zeros on a miss.
    """

    dist: np.ndarray
    geomid: np.ndarray
    normal: np.ndarray


class Readings(NamedTuple):
    """A cast with a sensor's effects applied in the kernel (:meth:`Scene.cast_frame_readings`),
    shaped like :class:`RayHits`: range (metres along the ray; the effects' fill values where the
    status is not a hit), geomid and normal (-1 and zeros there), status (uint8
    :class:`raysensor.effects.Status`), intensity (a last axis of 0 without Intensity)."""

    range: np.ndarray
    geomid: np.ndarray
    normal: np.ndarray
    status: np.ndarray
    intensity: np.ndarray


def image_blocks(table: GeomTable, image_width: int) -> int:
    """The kernel's block width for rays that are an image ``image_width`` wide (0: not an image): the
    width where blocks help, only where the kernel culls, in narrow images or scenes of many geoms (see
    kernels.types.BLOCKS_BELOW_WIDTH), else 0 (runs of rays)."""
    blocks = GEOM_MESH in table.types or (table.cull and (image_width < BLOCKS_BELOW_WIDTH
                                                          or table.nbounded > BLOCKS_ABOVE))
    return image_width if blocks else 0


def run(geometry: Geometry, state: Poses, origins, per_world: bool, per_ray: bool, dirs, vec_wstride, rot, rot_wstride,
        nray, out_shape, threads, ray_body=None, ray_time=None, image_width: int = 0, readings=None
        ) -> "RayHits | Readings":
    """Launch the kernel; outputs are fresh host arrays shaped ``out_shape``. ``origins`` (Wo, No, 3):
    one per world (``per_world``) or one in all, one per ray (``per_ray``) or one per world.
    ``readings``: (Effects, world keys, frame) to apply in the kernel (then Readings are returned)."""
    check_threads(threads)
    if not math.isfinite(origins.sum()) and not np.isfinite(origins).all():  # few: one per world, unless per ray
        raise ValueError("pnt must be finite")
    W = state.nworld
    fx = None if readings is None else readings[0]
    if readings is not None and len(readings[1]) != W:
        raise ValueError(f"worlds must hold one key index per world ({W}), got {len(readings[1])}")
    if nray == 0:
        hits = RayHits(np.empty(out_shape, geometry.np_dtype), np.empty(out_shape, np.int32),
                       np.empty((*out_shape, 3), geometry.np_dtype))
        return hits if fx is None else Readings(*hits, np.empty(out_shape, np.uint8),
                                                np.empty(out_shape if fx.intensity else (*out_shape[:-1], 0)))
    ref = origins[:, 0] if per_world else origins[:1, 0]  # (W, 3) or (1, 3): each world's reference point
    # each world's origins about its first
    rel = (origins - origins[:, :1]).reshape(-1, 3) if per_ray else np.zeros((len(origins), 3))
    R = W * nray
    dt = geometry.np_dtype
    dist, geomid, normal = np.empty(R, dt), np.empty(R, np.int32), np.empty((R, 3), dt)
    status = None if fx is None else np.empty(R, np.uint8)
    intensity = None if fx is None or not fx.intensity else np.empty(R, dt)
    if R:
        launch(geometry, state, ref, rel, origins.shape[1] if per_world else 0, 1 if per_ray else 0, dirs, vec_wstride,
               rot, rot_wstride, ray_body, ray_time, nray, image_width, dist, geomid, normal, threads, readings, status,
               intensity)
    hits = RayHits(dist.reshape(out_shape), geomid.reshape(out_shape), normal.reshape(*out_shape, 3))
    if fx is None:
        return hits
    return Readings(*hits, status.reshape(out_shape), np.empty((*out_shape[:-1], 0), dt) if intensity is None
                    else intensity.reshape(out_shape))


def launch(geometry: Geometry, state: Poses, ref, origins, pnt_wstride, pnt_nstride, dirs, vec_wstride, rot,
           rot_wstride, ray_body, ray_time, nray, image_width, dist, geomid, normal, threads, readings=None,
           status=None, intensity=None, segments=None) -> None:
    """Run the kernel into the given host arrays; ValueError naming the first zero or non-finite
    ``vec`` (or one beyond the precision's range) if the kernel flagged one.
    ``segments``: (seg_tile, seg_ray, seg_width) of a segmented cast of one world's state (see
    :meth:`Scene.cast_frames`): the state's geometry is cast once per segment, about its ``ref``."""
    dev, s = geometry.device, geometry.scalar
    on_cpu = dev.is_cpu

    def put(a, dtype, miss=None):
        """The kernel's output for host array ``a``: ``a`` itself on the CPU, else a device array copied
        back after the launch; holding ``miss`` beforehand where given (what a ray that misses keeps)."""
        if not on_cpu:
            n = a.shape[0]
            return wp.empty(n, dtype, device=dev) if miss is None else wp.full(n, miss, dtype, device=dev)
        if miss is not None:
            a.fill(miss)
        return a

    # The kernel stores only the rays that hit (storing the misses cost it more), but in a segmented cast
    # with effects: what a miss reads (with effects: NO_RETURN and its fill value) is written here.
    miss = {}
    if readings is None or segments is None:
        no_return = -1 if readings is None else readings[0]._params.fill_no_return
        miss = dict(dist=no_return, geomid=-1, normal=0, status=int(Status.NO_RETURN), intensity=0)
    bad = np.zeros(1, np.int32)
    hosts = dict(dist=dist, geomid=geomid, normal=normal, bad_ray=bad, status=status, intensity=intensity)
    out = dict(dist=put(dist, s, miss.get("dist")), geomid=put(geomid, wp.int32, miss.get("geomid")),
               normal=put(normal, wp.types.vector(3, s), miss.get("normal")), bad_ray=put(bad, wp.int32, 0))
    if status is not None:
        out["status"] = put(status, wp.uint8, miss.get("status"))
    if intensity is not None:
        out["intensity"] = put(intensity, s, miss.get("intensity"))
    if geometry.tests is not None:
        out["tests"] = geometry.tests
    readout, flags = {}, None
    if readings is not None and segments is None:
        readout, flags = readings[0].readout(readings[1], readings[2]), readings[0].flags
    elif readings is not None:
        readout, flags = segment_effects(geometry, readings)
    gap = sphere_gaps(geometry.precision, state, ref)
    kernel = state.table.kernel(geometry, exclude_per_ray=ray_body is not None, moving=ray_time is not None,
                                clipped=state.clipped, sphere_gap=gap is not None,
                                effects=flags, segmented=segments is not None)
    rows = tile_rows(dev)
    ntile = tile_count(1, nray, image_width, rows)
    rays = dict(pnt=origins, pnt_wstride=pnt_wstride, pnt_nstride=pnt_nstride, vec=dirs,
                vec_wstride=vec_wstride, xmat=rot, xmat_wstride=rot_wstride, nray=nray, image_width=image_width,
                ntile=ntile)
    for name, value in (("bodyexclude", ray_body), ("time", ray_time), ("geom_gap", gap)):
        if value is not None:
            rays[name] = value
    if segments is not None:
        rays["seg_tile"], rays["seg_ray"], rays["seg_width"] = segments
    total = state.nworld * ntile if segments is None else int(segments[0][-1])
    launch_sliced(kernel, total, [state.model, recentred(state, ref, segments is not None), rays, readout], [out], dev,
                  threads, owner=geometry, min_tiles=MIN_RAYS_PER_THREAD // (TILE_COLS * rows))
    if not on_cpu:
        for name, arr in out.items():
            if hosts.get(name) is not None:
                hosts[name][...] = arr.numpy()
    if bad[0]:  # the kernel flagged a bad ray: find it on the host for the message
        check_directions(dirs)
        raise ValueError(f"vec exceeds the {geometry.precision} range (|vec| must be below ~1e19 in float32); "
                         "use precision='float64'")


def recentred(state: Poses, ref: np.ndarray, segmented: bool) -> dict:
    """The kernel's Data fields for a cast about each world's reference point ``ref`` (W, 3), or one
    for all (1, 3): the positions recentred in float64 (the kernel reads them rounded to its
    precision). A segmented cast's one world is cast once per row of ``ref``."""
    data, r = dict(state.data), ref[:, None]
    for name in ("geom_xpos", "geom_xpos_end", "tree_pos", "node_pos"):
        if name in data:
            data[name] = data[name] - r
    if segmented:  # the one world's other fields, for each segment
        for name in ("geom_rot", "tree_geom", "tree_radius", "node_half"):
            data[name] = np.broadcast_to(data[name], (len(ref), *data[name].shape[1:]))
    return data


def sphere_gaps(precision: str, state: Poses, ref: np.ndarray) -> np.ndarray | None:
    """Each sphere's gap from its world's reference point to its surface, in float64 (NaN for
    other geoms, and for a sphere that moves between the two states: its centre is then known only
    in the kernel), in the worlds that need them: where float32's rounding of |f|^2 would cost
    |f|^2 - r^2 more than 1e-3 of itself (a planet seen from near its surface); NaN rows for the
    other worlds (cast as they would be alone), or None if no world needs them."""
    if state.spheres is None:
        return None
    centre, radius, radius2 = state.spheres
    offset = centre - ref[:, None]
    reach2 = np.einsum("wki,wki->wk", offset, offset)
    eps = 2.0**-24 if precision == "float32" else 2.0**-53
    near = np.abs(reach2 - radius2) < (4e3 * eps) * reach2  # never for a moving sphere (radius2 -inf)
    if not np.count_nonzero(near):  # (a quarter of near.any()'s time)
        return None
    needed = near.any(axis=1)  # per world
    gap = np.sqrt(reach2) - radius
    gaps = np.full((len(reach2), state.xpos.shape[1]), np.nan)  # NaN: a world cast as without gaps
    gaps[:, state.table.spheres] = np.where(np.isfinite(radius2) & needed[:, None], gap, np.nan)
    return gaps


def segment_effects(geometry: Geometry, effects: list) -> tuple[dict, tuple]:
    """The cast kernel's Readout fields and compiled-in effects for the frames of a segmented cast,
    each frame's ``(Effects, key, frame)`` or None: the effects of all frames compiled in, each
    frame's own switched on by its mask."""
    present = [e for e in effects if e is not None]
    flags = tuple(any(e[0].flags[k] for e in present) for k in range(len(present[0][0].flags)))
    Params = params_struct(geometry.precision)
    off = Params()  # mask 0: the frame keeps its bare cast
    params = wp.array([off if e is None else e[0]._params for e in effects], dtype=Params, device=geometry.device)
    ngeom = geometry.model.ngeom
    refl = np.concatenate([e[0].reflectivity if e is not None and e[0].intensity else np.zeros(ngeom)
                           for e in effects])
    keys = np.array([0 if e is None else e[1] for e in effects], np.int32)
    frames = np.array([0 if e is None else int(e[2]) % 2**31 for e in effects], np.int32)
    return dict(world=keys, geom_reflectivity=refl, seg_params=params, seg_frame=frames), flags
