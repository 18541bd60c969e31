"""The math the geom functions share: quadric roots, box faces and slab tests, the frame change, the
watertight triangle test. Every function is generic over float32 and float64 (``typing.Any``
arguments; ``type(x)(c)`` is the constant c in x's precision); the constants that depend on the
precision come from the overloaded :func:`unit_roundoff` (:func:`is_float64` tells them apart).
"""

from typing import Any

import warp as wp

from .types import MJ_MINVAL

# Each box is grown by this fraction of its set's size, so that a ray through a vertex on a box's
# corner is never culled by the rounding of the slab test.
BOX_PAD = 1e-4
# A slab test's exit is grown by this many units of rounding (more than the 1 + 2 gamma(3) of Ize's
# robust traversal), so a ray through a box's corner is kept.
SLAB_GROW = 64
UNIT_ROUNDOFF_32, UNIT_ROUNDOFF_64 = 2.0**-24, 2.0**-53
TINY_32, TINY_64 = 1e-20, 1e-30


@wp.func
def unit_roundoff(x: wp.float32) -> wp.float32:
    """The unit of rounding of x's precision."""
    return wp.float32(UNIT_ROUNDOFF_32)


@wp.func
def unit_roundoff(x: wp.float64) -> wp.float64:  # noqa: F811 (the float64 overload)
    return wp.float64(UNIT_ROUNDOFF_64)


@wp.func
def roundoff(x: Any) -> Any:
    """A few units of rounding: two surface parts (faces, caps, a height field's sides and triangles)
    overlap by this times the coordinates at their seam, so that no ray slips between them; the
    tolerance model's band (check.py) is wider."""
    return type(x)(4.0) * unit_roundoff(x)


@wp.func
def is_float64(x: Any) -> bool:
    """True in float64 (whose unit of rounding is below float32's)."""
    return unit_roundoff(x) < type(x)(UNIT_ROUNDOFF_32)


@wp.func
def tiny(x: Any) -> Any:
    """A direction component taken for a zero one (slab tests): small, its inverse still finite."""
    return wp.where(is_float64(x), type(x)(TINY_64), type(x)(TINY_32))


@wp.func
def nearest_root(hit: bool, t0: Any, t1: Any) -> Any:
    """mj_ray's rule: the smaller root if it is >= 0, else the larger one if >= 0; inf if none or not hit."""
    zero = type(t0)(0.0)
    lo = wp.min(t0, t1)
    hi = wp.max(t0, t1)
    t = wp.where(lo >= zero, lo, hi)
    return wp.where(hit and t >= zero, t, type(t0)(wp.inf))


@wp.func
def sphere_root(b: Any, disc: Any, c_term: Any) -> Any:
    """The nearest root >= 0 of t^2 + 2 b t + c_term (a unit direction), from its discriminant disc /
    4, by the stable root (no cancellation between b and the root of disc); inf if none."""
    zero = type(b)(0.0)
    s = wp.sqrt(wp.max(disc, zero))
    q = wp.where(b > zero, -b - s, s - b)
    q_zero = q == zero  # origin at the tangent point: on the surface, distance 0
    t1 = wp.where(q_zero, zero, c_term / wp.where(q_zero, type(b)(1.0), q))
    # no epsilon: a tangent ray (disc == 0) hits, as in mj_ray
    return nearest_root(disc >= zero, q, t1)


@wp.func
def sphere_distance(o: Any, u: Any, c: Any, r: Any) -> Any:
    """Distance along the unit u from o to the sphere (centre c, radius r), inf on a miss."""
    f = o - c
    b = wp.dot(f, u)
    perp = f - b * u  # from the vector, not |f|^2 - b^2: keeps precision when |f| >> r
    return sphere_root(b, r * r - wp.dot(perp, perp), wp.dot(f, f) - r * r)


@wp.func
def sphere_gap_distance(o: Any, u: Any, c: Any, r: Any, gap: Any) -> Any:
    """:func:`sphere_distance` with gap = |c| - r, the distance from the cast's reference point (the
    coordinates' origin) to the surface, computed in float64 on the host, or NaN; then
    |f|^2 - r^2 = |o|^2 - 2 o.c + gap (2 r + gap) keeps the centimetre between a sensor and a
    planet-sized sphere that |f|^2 - r^2 rounds away."""
    two = type(r)(2.0)
    f = o - c
    b = wp.dot(f, u)
    perp = f - b * u
    pp = wp.dot(perp, perp)
    disc = r * r - pp
    c_term = wp.dot(f, f) - r * r
    # from the gap where that rounds less: for rays from the reference point (every sensor's) exactly
    # gap (2 r + gap); far from it |o|^2 and 2 o.c round more than |f|^2
    oo = wp.dot(o, o)
    oc = wp.dot(o, c)
    exact = gap == gap and oo + two * wp.abs(oc) < wp.dot(f, f)
    c_term = wp.where(exact, oo - two * oc + gap * (two * r + gap), c_term)
    # and the discriminant whose terms are smaller: b^2 - c for a huge near sphere (its r^2 and
    # |perp|^2 both round by metres; b^2 and c stay small)
    disc = wp.where(exact and b * b + wp.abs(c_term) < wp.max(r * r, pp), b * b - c_term, disc)
    return sphere_root(b, disc, c_term)


@wp.func
def within_rbound(o: Any, u: Any, c: Any, rbound: Any) -> bool:
    """mj_ray's (4.0.1) test of a geom's bounding sphere, read by experiment: the ray's line passes
    within rbound of the centre, at a point no more than rbound behind the origin."""
    f = c - o
    along = wp.dot(f, u)
    perp = f - along * u
    return wp.dot(perp, perp) <= rbound * rbound and along >= -rbound


@wp.func
def quadric_roots(f: Any, d: Any, r: Any, length: Any):
    """Roots of |f + t d| = r (d need not be unit), stably: (real, smaller, larger). Not real also
    where mj_ray's leading coefficient |d|^2 |vec|^2 is below mjMINVAL."""
    zero = type(r)(0.0)
    one = type(r)(1.0)
    a = wp.dot(d, d)
    b = wp.dot(f, d)
    perp = f - (b / wp.where(a > zero, a, one)) * d
    disc = r * r - wp.dot(perp, perp)
    s = wp.sqrt(wp.max(a * disc, zero))
    q = wp.where(b > zero, -b - s, s - b)
    q_zero = q == zero
    t0 = q / wp.where(a > zero, a, one)
    t1 = wp.where(q_zero, zero, (wp.dot(f, f) - r * r) / wp.where(q_zero, one, q))
    real = disc >= zero and a * length * length >= type(r)(MJ_MINVAL)
    return real, wp.min(t0, t1), wp.max(t0, t1)


@wp.func
def to_local(o: Any, u: Any, pos: Any, rot: Any):
    """The ray (o, u) in the frame of a geom at pos whose local axes are the rows of rot."""
    return rot * (o - pos), rot * u  # subtract first, then rotate


@wp.func
def to_world(rot: Any, n: Any) -> Any:
    """A local direction n in the world frame (rot: local axes as rows)."""
    return wp.transpose(rot) * n


@wp.func
def box_face(lo: Any, lu: Any, length: Any, half: Any, axis: int, side: Any, slack: Any) -> Any:
    """mj_ray's box face (axis, side) in the box's frame: distance to the face's plane if >= 0 and the
    point lies in the face (edges inclusive, widened by slack times the coordinates), else inf; a face
    parallel to the ray (|vec_axis| <= mjMINVAL) is never hit."""
    j = (axis + 1) % 3
    k = (axis + 2) % 3
    ua = lu[axis]
    ok = wp.abs(ua) * length > type(length)(MJ_MINVAL)
    sol = (side * half[axis] - lo[axis]) / wp.where(ok, ua, type(length)(1.0))
    seam = slack * wp.max(wp.max(wp.length(lo), wp.abs(sol)), wp.max(half[j], half[k]))
    inside = wp.abs(lo[j] + sol * lu[j]) <= half[j] + seam and wp.abs(lo[k] + sol * lu[k]) <= half[k] + seam
    return wp.where(ok and sol >= type(length)(0.0) and inside, sol, type(length)(wp.inf))


@wp.func
def ray_box_local(lo: Any, lu: Any, length: Any, half: Any, slack: Any):
    """(t, face) in the box's frame; face = 2 axis + (side + 1) / 2; the first nearest face in mj_ray's
    order (x-, x+, y-, y+, z-, z+) wins."""
    t = type(length)(wp.inf)
    face = int(-1)
    for f in range(6):
        sol = box_face(lo, lu, length, half, f // 2, type(length)(2 * (f % 2) - 1), slack)
        if sol < t:
            t = sol
            face = f
    return t, face


@wp.func
def box_face_normal(face: int, like: Any) -> Any:
    """The outward normal of box face ``face`` (as :func:`ray_box_local` numbers them), a vector of
    like's type."""
    n = type(like)()
    n[face // 2] = type(like[0])(2 * (face % 2) - 1)
    return n


@wp.func
def inverse(u: Any) -> Any:
    """1 / u, a zero taken as tiny (a slab test then never divides 0 by 0)."""
    return type(u)(1.0) / wp.where(u != type(u)(0.0), u, tiny(u))


@wp.func
def smaller(a: Any, b: Any) -> Any:
    """min(a, b) of two numbers neither of which is NaN: one instruction in a vectorised loop, where
    wp.min, which also answers a NaN, takes four."""
    return wp.where(a < b, a, b)


@wp.func
def larger(a: Any, b: Any) -> Any:
    """max(a, b) of two numbers neither of which is NaN (see :func:`smaller`)."""
    return wp.where(a > b, a, b)


@wp.func
def added(a: Any, b: Any) -> Any:
    """a + b (for :func:`.cast.lanes_fold`)."""
    return a + b


@wp.func
def slab_inverse(u: Any) -> Any:
    """1 / u per axis (see :func:`inverse`)."""
    return type(u)(inverse(u[0]), inverse(u[1]), inverse(u[2]))


@wp.func
def slab_entry(o: Any, inv: Any, lower: Any, upper: Any) -> Any:
    """Where the ray (o, 1 / inv) enters the box, >= 0; inf if it misses. Conservative: the exit is
    grown by a few units of rounding, so a ray through a corner is kept."""
    zero = type(o[0])(0.0)
    x0 = (lower[0] - o[0]) * inv[0]
    x1 = (upper[0] - o[0]) * inv[0]
    y0 = (lower[1] - o[1]) * inv[1]
    y1 = (upper[1] - o[1]) * inv[1]
    z0 = (lower[2] - o[2]) * inv[2]
    z1 = (upper[2] - o[2]) * inv[2]
    enter = wp.max(wp.max(wp.min(x0, x1), wp.min(y0, y1)), wp.max(wp.min(z0, z1), zero))
    leave = wp.min(wp.min(wp.max(x0, x1), wp.max(y0, y1)), wp.max(z0, z1))
    return wp.where(enter <= leave * slab_grow(zero), enter, type(zero)(wp.inf))


@wp.func
def slab_grow(x: Any) -> Any:
    """The factor a slab test's exit is grown by (see SLAB_GROW)."""
    return type(x)(1.0) + type(x)(SLAB_GROW) * unit_roundoff(x)


@wp.func
def ray_basis(u: Any):
    """Two unit vectors that make (e1, e2, u) an orthonormal basis (Duff et al.'s branchless one)."""
    one = type(u[0])(1.0)
    sign = wp.where(u[2] >= type(u[0])(0.0), one, -one)
    a = -one / (sign + u[2])
    b = u[0] * u[1] * a
    return type(u)(one + sign * u[0] * u[0] * a, sign * b, -sign * u[0]), type(u)(b, sign + u[1] * u[1] * a, -u[1])


@wp.func
def project(v: Any, ox: Any, oy: Any, oz: Any, ux: Any, uy: Any, uz: Any, e1x: Any, e1y: Any, e1z: Any, e2x: Any,
            e2y: Any, e2z: Any):
    """v - o in the ray's basis (e1, e2, u), in scalar components (vec3 code would not vectorise)."""
    dx = v[0] - ox
    dy = v[1] - oy
    dz = v[2] - oz
    return dx * e1x + dy * e1y + dz * e1z, dx * e2x + dy * e2y + dz * e2z, dx * ux + dy * uy + dz * uz


@wp.func
def triangle_distance(ox: Any, oy: Any, oz: Any, ux: Any, uy: Any, uz: Any, e1x: Any, e1y: Any, e1z: Any, e2x: Any,
                      e2y: Any, e2z: Any, v0: Any, v1: Any, v2: Any) -> Any:
    """Distance along the unit u from o to the triangle, two-sided, edges inclusive; inf on a miss.
    Watertight as Woop et al.'s test: each vertex is projected onto the plane across the ray (basis
    e1, e2 of :func:`ray_basis`) by the same arithmetic in every face that holds it, and each edge is
    tested by the 2-D cross product of its two projected vertices, which the faces sharing it compute
    with the same rounding up to sign, so no ray slips between faces."""
    zero = type(ox)(0.0)
    ax, ay, az = project(v0, ox, oy, oz, ux, uy, uz, e1x, e1y, e1z, e2x, e2y, e2z)
    bx, by, bz = project(v1, ox, oy, oz, ux, uy, uz, e1x, e1y, e1z, e2x, e2y, e2z)
    cx, cy, cz = project(v2, ox, oy, oz, ux, uy, uz, e1x, e1y, e1z, e2x, e2y, e2z)
    w0 = cx * by - cy * bx  # edge v1 v2
    w1 = ax * cy - ay * cx  # edge v2 v0
    w2 = bx * ay - by * ax  # edge v0 v1
    det = w0 + w1 + w2
    inside = (w0 >= zero and w1 >= zero and w2 >= zero) or (w0 <= zero and w1 <= zero and w2 <= zero)
    t = (w0 * az + w1 * bz + w2 * cz) / wp.where(det != zero, det, type(ox)(1.0))
    return wp.where(inside and det != zero and t >= zero, t, type(ox)(wp.inf))


@wp.func
def plane_distance(lo: Any, lu: Any, t: Any, v0: Any, v1: Any, v2: Any) -> Any:
    """The distance to the plane of the triangle hit at t (by :func:`triangle_distance`; t where the
    ray lies in the plane), which rounds less. The plane's normal is the cross product of the two
    edges at the triangle's largest angle (opposite its longest edge): at a sliver's sharp tip the
    two long edges cancel (a 1 m x 0.03 mm facet of a rod lost 1e-3 of its normal in float32), at its
    widest angle (60 degrees or more) they do not, and the distance then holds at grazing angles too."""
    a = v1 - v2
    b = v2 - v0
    c = v0 - v1
    la, lb, lc = wp.dot(a, a), wp.dot(b, b), wp.dot(c, c)
    at0 = la >= lb and la >= lc  # the longest edge is a (opposite v0), else b (opposite v1) if at1, else c
    at1 = lb >= lc
    apex = wp.where(at0, v0, wp.where(at1, v1, v2))
    n = wp.where(at0, wp.cross(c, b), wp.where(at1, wp.cross(a, c), wp.cross(b, a)))
    cos = wp.dot(n, lu)
    d = wp.dot(n, apex - lo) / cos
    return wp.where(cos != type(t)(0.0), wp.where(d >= type(t)(0.0), d, type(t)(0.0)), t)
