"""Ray/sphere and ray/plane intersection: the numerics, in one place.

Each function is built per scalar type (float32 or float64) by :func:`intersect_funcs`.
Distances are in units of the ray's direction vector, as in ``mj_ray``; a miss is ``-1``.
The formulations are the ones that stay accurate in float32 (see README, "Numerics").
"""


import functools
from typing import NamedTuple

import warp as wp

# mj_ray rejects a plane unless the ray points against its normal by more than mjMINVAL.
MJ_MINVAL = 1e-15


class IntersectFuncs(NamedTuple):
    vec3: type
    mat33: type
    ray_sphere: wp.Function
    ray_sphere_textbook: wp.Function
    ray_plane: wp.Function


@functools.cache
def intersect_funcs(scalar: type) -> IntersectFuncs:
    """Warp functions for one scalar type (``wp.float32`` or ``wp.float64``)."""
    vec3 = wp.types.vector(3, scalar)
    mat33 = wp.types.matrix((3, 3), scalar)
    zero = scalar(0.0)
    miss = scalar(-1.0)
    minval = scalar(MJ_MINVAL)

    @wp.func
    def nearest_root(t0: scalar, t1: scalar) -> scalar:
        # mj_ray's rule: the smaller root if it is >= 0, else the larger one if >= 0.
        lo = wp.min(t0, t1)
        hi = wp.max(t0, t1)
        if lo >= zero:
            return lo
        if hi >= zero:
            return hi
        return miss

    @wp.func
    def ray_sphere(o: vec3, u: vec3, inv_len: scalar, c: vec3, r: scalar) -> scalar:
        """Origin o, unit direction u (= vec * inv_len), centre c, radius r -> distance in |vec| units."""
        f = o - c
        b = wp.dot(f, u)
        perp = f - b * u  # from the vector, not |f|^2 - b^2: keeps precision when |f| >> r
        disc = r * r - wp.dot(perp, perp)
        if disc < zero:  # no epsilon: a tangent ray (disc == 0) hits, as in mj_ray
            return miss
        s = wp.sqrt(disc)
        q = s - b  # stable root: no cancellation between b and s
        if b > zero:
            q = -b - s
        if q == zero:  # origin at the tangent point, on the surface
            return zero
        c0 = wp.dot(f, f) - r * r
        t = nearest_root(q, c0 / q)
        if t < zero:
            return miss
        return t * inv_len

    @wp.func
    def ray_sphere_textbook(o: vec3, u: vec3, inv_len: scalar, c: vec3, r: scalar) -> scalar:
        """The textbook quadratic (b^2 - ac): kept only to measure what it costs in accuracy."""
        f = o - c
        b = wp.dot(f, u)
        disc = b * b - (wp.dot(f, f) - r * r)
        if disc < zero:
            return miss
        s = wp.sqrt(disc)
        t = nearest_root(-b - s, -b + s)
        if t < zero:
            return miss
        return t * inv_len

    @wp.func
    def ray_plane(o: vec3, v: vec3, p: vec3, axes: mat33, half_size: wp.types.vector(2, scalar)) -> scalar:
        """Origin o, direction v (any length), plane centre p, axes (rows: local x, y, z=normal).

        One-sided: only rays that point against the normal hit. half_size <= 0 is infinite.
        """
        n = axes[2]
        nv = wp.dot(n, v)
        if nv > -minval:
            return miss
        w = p - o  # subtract first: the Hesse form n.o - dist loses digits far from the origin
        t = wp.dot(n, w) / nv
        if not (t >= zero) or not wp.isfinite(t):
            return miss
        if half_size[0] > zero:
            if wp.abs(t * wp.dot(axes[0], v) - wp.dot(axes[0], w)) > half_size[0]:
                return miss
        if half_size[1] > zero:
            if wp.abs(t * wp.dot(axes[1], v) - wp.dot(axes[1], w)) > half_size[1]:
                return miss
        return t

    return IntersectFuncs(vec3, mat33, ray_sphere, ray_sphere_textbook, ray_plane)
