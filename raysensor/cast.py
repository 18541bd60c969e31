"""Kernel factory and launching.

One thread handles a tile of ``TILE`` consecutive rays of one world, held in lanes, so that each
primitive test runs over the whole tile at once (the loop over lanes is what the CPU vectorises).
Before a sphere is tested against a tile, it is culled against the tile's bounding cone (a scalar
test, conservative: it never drops a sphere that a ray of the tile can hit, so results are identical
with and without it).

Kernels are specialised per (precision, method, which geometry types the scene has, culling):
code for a geometry type the scene lacks is not compiled in. Warp caches compiled kernels on disk.
"""

import functools
import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import warp as wp

from .intersect import intersect_funcs

PRECISIONS = {"float32": (wp.float32, np.float32), "float64": (wp.float64, np.float64)}
METHODS = ("stable", "textbook")
TILE = 16  # rays per thread: 16 float32 lanes fill an AVX-512 register
# Below this many tiles a launch is too short to be worth splitting across threads.
MIN_TILES_PER_THREAD = 256


@functools.cache
def ray_kernel(precision: str, has_spheres: bool, has_planes: bool, method: str = "stable",
               cull: bool = True) -> wp.Kernel:
    """The ray-cast kernel for one scene shape (see module docstring)."""
    scalar = PRECISIONS[precision][0]
    fn = intersect_funcs(scalar)
    vec3, mat33 = fn.vec3, fn.mat33
    vec2 = wp.types.vector(2, scalar)
    lanes = wp.types.vector(TILE, scalar)
    lanes_int = wp.types.vector(TILE, wp.int32)
    ray_sphere = fn.ray_sphere if method == "stable" else fn.ray_sphere_textbook
    ray_plane = fn.ray_plane
    zero, one, inf = scalar(0.0), scalar(1.0), scalar(wp.inf)
    inv_tile = scalar(1.0 / TILE)
    # Culling slack: cosines are compared with this margin and radii inflated by this factor, far
    # beyond the rounding of the cone test, so a sphere that can be hit is never culled.
    cos_slack = scalar(1e-5)
    grow = scalar(1.0 + 1e-4)

    @wp.func
    def cone_may_hit(axis: vec3, cos_b: scalar, sin_b: scalar, oc: vec3, rho: scalar, c: vec3, r: scalar) -> bool:
        """Can a ray from within rho of oc, within angle b of axis, touch the sphere (c, r)?"""
        d = c - oc
        dist2 = wp.dot(d, d)
        big_r = (r + rho) * grow
        if dist2 <= big_r * big_r:
            return True
        inv_dist = one / wp.sqrt(dist2)
        sin_a = big_r * inv_dist
        cos_a = wp.sqrt(one - sin_a * sin_a)
        if cos_b < -cos_a:  # the cone and the sphere's angular disc together exceed pi
            return True
        return wp.dot(d, axis) * inv_dist >= cos_b * cos_a - sin_b * sin_a - cos_slack

    @wp.kernel(module="unique", enable_backward=False)
    def cast(
        sphere_pos: wp.array2d(dtype=vec3),  # (world, sphere)
        sphere_radius: wp.array(dtype=scalar),
        sphere_geomid: wp.array(dtype=wp.int32),
        plane_pos: wp.array2d(dtype=vec3),  # (world, plane)
        plane_axes: wp.array2d(dtype=mat33),  # rows: local x, y, z axes in the world frame
        plane_size: wp.array(dtype=vec2),
        plane_geomid: wp.array(dtype=wp.int32),
        pnt: wp.array(dtype=vec3),
        pnt_wstride: int,
        pnt_nstride: int,
        vec: wp.array(dtype=vec3),
        vec_wstride: int,
        nray: int,
        start: int,
        dist: wp.array(dtype=scalar),
        geomid: wp.array(dtype=wp.int32),
        normal: wp.array(dtype=vec3),
    ):
        ntile = (nray + wp.static(TILE - 1)) // wp.static(TILE)
        tile = wp.tid() + start
        w = tile // ntile
        i0 = (tile - w * ntile) * wp.static(TILE)
        ox = lanes()
        oy = lanes()
        oz = lanes()
        ux = lanes()
        uy = lanes()
        uz = lanes()
        length = lanes()
        best = lanes()
        best_geom = lanes_int()
        best_slot = lanes_int()  # sphere index, or nsphere + plane index
        axis = vec3()
        for l in range(wp.static(TILE)):
            i = wp.min(i0 + l, nray - 1)  # a short last tile repeats its last ray
            o = pnt[w * pnt_wstride + i * pnt_nstride]
            v = vec[w * vec_wstride + i]
            n = wp.length(v)
            u = v / n
            ox[l] = o[0]
            oy[l] = o[1]
            oz[l] = o[2]
            ux[l] = u[0]
            uy[l] = u[1]
            uz[l] = u[2]
            length[l] = n
            best[l] = inf
            best_geom[l] = -1
            best_slot[l] = -1
            axis += u
        nsphere = sphere_radius.shape[0]

        if wp.static(has_spheres):
            # the tile's bounding cone: apex ball (oc, rho), axis, half-angle b
            oc = vec3()
            for l in range(wp.static(TILE)):
                oc += vec3(ox[l], oy[l], oz[l])
            oc = oc * inv_tile
            rho = zero
            axis_len = wp.length(axis)
            axis = wp.where(axis_len > zero, axis / axis_len, vec3(one, zero, zero))
            cos_b = wp.where(axis_len > zero, one, -one)
            for l in range(wp.static(TILE)):
                rho = wp.max(rho, wp.length(vec3(ox[l], oy[l], oz[l]) - oc))
                cos_b = wp.min(cos_b, ux[l] * axis[0] + uy[l] * axis[1] + uz[l] * axis[2])
            sin_b = wp.sqrt(wp.max(one - cos_b * cos_b, zero))
            for k in range(nsphere):
                c = sphere_pos[w, k]
                r = sphere_radius[k]
                if wp.static(cull):
                    if not cone_may_hit(axis, cos_b, sin_b, oc, rho, c, r):
                        continue
                for l in range(wp.static(TILE)):
                    t = ray_sphere(vec3(ox[l], oy[l], oz[l]), vec3(ux[l], uy[l], uz[l]), c, r)
                    better = t < best[l]  # strictly nearer: ties keep the lower geom id
                    best[l] = wp.where(better, t, best[l])
                    best_slot[l] = wp.where(better, k, best_slot[l])
            for l in range(wp.static(TILE)):
                best_geom[l] = wp.where(best_slot[l] >= 0, sphere_geomid[wp.max(best_slot[l], 0)], -1)

        if wp.static(has_planes):
            for k in range(plane_size.shape[0]):
                p = plane_pos[w, k]
                axes = plane_axes[w, k]
                half = plane_size[k]
                g = plane_geomid[k]
                for l in range(wp.static(TILE)):
                    u = vec3(ux[l], uy[l], uz[l])
                    t = ray_plane(vec3(ox[l], oy[l], oz[l]), u, wp.dot(axes[2], u) * length[l], p, axes, half)
                    # mj_ray keeps the lowest geom id on an exact tie; spheres were scanned first
                    better = t < best[l] or (t == best[l] and t < inf and g < best_geom[l])
                    best[l] = wp.where(better, t, best[l])
                    best_geom[l] = wp.where(better, g, best_geom[l])
                    best_slot[l] = wp.where(better, nsphere + k, best_slot[l])

        for l in range(wp.static(TILE)):
            i = i0 + l
            if i < nray:
                out = w * nray + i
                s = best_slot[l]
                o = vec3(ox[l], oy[l], oz[l])
                u = vec3(ux[l], uy[l], uz[l])
                nrm = vec3()
                if s >= nsphere:
                    nrm = plane_axes[w, s - nsphere][2]
                elif s >= 0:
                    nrm = wp.normalize((o - sphere_pos[w, s]) + best[l] * u)
                dist[out] = wp.where(s >= 0, best[l] / length[l], scalar(-1.0))
                geomid[out] = best_geom[l]
                normal[out] = nrm

    return cast


def tile_count(nworld: int, nray: int) -> int:
    return nworld * ((nray + TILE - 1) // TILE)


@functools.cache
def _pool(nthreads: int) -> ThreadPoolExecutor:
    return ThreadPoolExecutor(max_workers=nthreads, thread_name_prefix="raysensor")


def launch_sliced(kernel: wp.Kernel, total: int, inputs: list, outputs: list, device: wp.Device,
                  threads: int | None = None) -> None:
    """Launch ``kernel`` over ``total`` threads; on the CPU, split into slices run by a thread pool.

    The kernel takes its slice offset as the last input; each slice writes disjoint outputs.
    One Warp CPU launch runs on one core, and a launch releases the GIL, so slices run in parallel.
    """
    if total == 0:
        return
    nthreads = threads or os.cpu_count() or 1
    nslice = 1 if not device.is_cpu else max(1, min(nthreads, total // MIN_TILES_PER_THREAD))
    if nslice == 1:
        wp.launch(kernel, dim=total, inputs=[*inputs, 0], outputs=outputs, device=device)
        return
    bounds = np.linspace(0, total, nslice + 1).astype(int)

    def run(k: int) -> None:
        lo, hi = int(bounds[k]), int(bounds[k + 1])
        wp.launch(kernel, dim=hi - lo, inputs=[*inputs, lo], outputs=outputs, device=device)

    list(_pool(nthreads).map(run, range(nslice)))
