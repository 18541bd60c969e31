"""Ray/sphere and ray/plane intersection: the numerics, in one place.

Each function is built per scalar type (float32 or float64) by :func:`intersect_funcs`. They take a
unit direction ``u`` and return the distance along it (unit length), or ``+inf`` on a miss; they are
branch-free so that the kernel's loop over a tile of rays vectorises. The formulations are the ones
that stay accurate in float32 (see README, "Numerics").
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
    vec2 = wp.types.vector(2, scalar)
    mat33 = wp.types.matrix((3, 3), scalar)
    zero = scalar(0.0)
    one = scalar(1.0)
    inf = scalar(wp.inf)
    minval = scalar(MJ_MINVAL)

    @wp.func
    def nearest_root(hit: bool, t0: scalar, t1: scalar) -> scalar:
        # mj_ray's rule: the smaller root if it is >= 0, else the larger one if >= 0
        lo = wp.min(t0, t1)
        hi = wp.max(t0, t1)
        t = wp.where(lo >= zero, lo, hi)
        return wp.where(hit and t >= zero, t, inf)

    @wp.func
    def ray_sphere(o: vec3, u: vec3, c: vec3, r: scalar) -> scalar:
        """Origin o, unit direction u, centre c, radius r."""
        f = o - c
        b = wp.dot(f, u)
        perp = f - b * u  # from the vector, not |f|^2 - b^2: keeps precision when |f| >> r
        disc = r * r - wp.dot(perp, perp)
        s = wp.sqrt(wp.max(disc, zero))
        q = wp.where(b > zero, -b - s, s - b)  # stable root: no cancellation between b and s
        q_zero = q == zero  # origin at the tangent point: on the surface, distance 0
        t1 = wp.where(q_zero, zero, (wp.dot(f, f) - r * r) / wp.where(q_zero, one, q))
        # no epsilon: a tangent ray (disc == 0) hits, as in mj_ray
        return nearest_root(disc >= zero, q, t1)

    @wp.func
    def ray_sphere_textbook(o: vec3, u: vec3, c: vec3, r: scalar) -> scalar:
        """The textbook quadratic (b^2 - ac): kept only to measure what it costs in accuracy."""
        f = o - c
        b = wp.dot(f, u)
        disc = b * b - (wp.dot(f, f) - r * r)
        s = wp.sqrt(wp.max(disc, zero))
        return nearest_root(disc >= zero, -b - s, -b + s)

    @wp.func
    def ray_plane(o: vec3, u: vec3, nv: scalar, p: vec3, axes: mat33, half_size: vec2) -> scalar:
        """Origin o, unit direction u, nv = normal . vec (the ray's unscaled direction), plane centre p,
        axes (rows: local x, y, z = normal). One-sided: only rays against the normal hit.
        half_size <= 0 is infinite on that axis; the edges are inclusive."""
        w = p - o  # subtract first: the Hesse form n.o - dist loses digits far from the origin
        t = wp.dot(axes[2], w) / wp.dot(axes[2], u)
        x = wp.abs(t * wp.dot(axes[0], u) - wp.dot(axes[0], w))
        y = wp.abs(t * wp.dot(axes[1], u) - wp.dot(axes[1], w))
        inside = (half_size[0] <= zero or x <= half_size[0]) and (half_size[1] <= zero or y <= half_size[1])
        return wp.where(nv <= -minval and t >= zero and t < inf and inside, t, inf)

    return IntersectFuncs(vec3, mat33, ray_sphere, ray_sphere_textbook, ray_plane)
