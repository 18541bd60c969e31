"""Kernel factory and launching.

A kernel is built for one scene shape: scalar type, sphere count, plane count and method are
compile-time constants, so a scene without planes has no plane code and loops have fixed trip
counts. Kernels are cached per shape; Warp also caches the compiled code on disk.
"""


import functools
import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import warp as wp

from .intersect import intersect_funcs

PRECISIONS = {"float32": (wp.float32, np.float32), "float64": (wp.float64, np.float64)}
METHODS = ("stable", "textbook")
# Below this many rays a launch is too short to be worth splitting across threads.
MIN_RAYS_PER_THREAD = 8192


@functools.cache
def ray_kernel(precision: str, nsphere: int, nplane: int, method: str = "stable") -> wp.Kernel:
    """The ray-cast kernel for one scene shape (see module docstring)."""
    scalar = PRECISIONS[precision][0]
    fn = intersect_funcs(scalar)
    vec3, mat33 = fn.vec3, fn.mat33
    vec2 = wp.types.vector(2, scalar)
    ray_sphere = fn.ray_sphere if method == "stable" else fn.ray_sphere_textbook
    ray_plane = fn.ray_plane
    miss = scalar(-1.0)
    one = scalar(1.0)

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
        tid = wp.tid() + start
        w = tid // nray
        i = tid - w * nray
        o = pnt[w * pnt_wstride + i * pnt_nstride]
        v = vec[w * vec_wstride + i]
        inv_len = one / wp.length(v)
        u = v * inv_len

        best = miss
        best_geom = int(-1)
        best_slot = int(-1)  # sphere index, or nsphere + plane index
        if wp.static(nsphere > 0):
            for k in range(wp.static(nsphere)):
                t = ray_sphere(o, u, inv_len, sphere_pos[w, k], sphere_radius[k])
                if t >= scalar(0.0) and (best < scalar(0.0) or t < best):
                    best = t
                    best_geom = sphere_geomid[k]
                    best_slot = k
        if wp.static(nplane > 0):
            for k in range(wp.static(nplane)):
                t = ray_plane(o, v, plane_pos[w, k], plane_axes[w, k], plane_size[k])
                g = plane_geomid[k]
                # mj_ray keeps the lowest geom id on an exact tie; spheres were scanned first
                if t >= scalar(0.0) and (best < scalar(0.0) or t < best or (t == best and g < best_geom)):
                    best = t
                    best_geom = g
                    best_slot = wp.static(nsphere) + k

        nrm = vec3()
        if best_slot >= wp.static(nsphere):
            nrm = plane_axes[w, best_slot - wp.static(nsphere)][2]
        elif best_slot >= 0:
            nrm = wp.normalize((o - sphere_pos[w, best_slot]) + best * v)
        dist[tid] = best
        geomid[tid] = best_geom
        normal[tid] = nrm

    return cast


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
    nslice = 1 if not device.is_cpu else max(1, min(nthreads, total // MIN_RAYS_PER_THREAD))
    if nslice == 1:
        wp.launch(kernel, dim=total, inputs=[*inputs, 0], outputs=outputs, device=device)
        return
    bounds = np.linspace(0, total, nslice + 1).astype(int)

    def run(k: int) -> None:
        lo, hi = int(bounds[k]), int(bounds[k + 1])
        wp.launch(kernel, dim=hi - lo, inputs=[*inputs, lo], outputs=outputs, device=device)

    list(_pool(nthreads).map(run, range(nslice)))
