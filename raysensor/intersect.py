"""Ray/geom intersection for every geom type mj_ray casts against: the numerics, in one place.

:data:`GEOM_TYPES` is the registry the kernel factory reads: per MuJoCo geom type, whether it is
bounded (culled by a bounding sphere) and its bounding radius. :func:`geom_funcs` builds, per scalar
type (float32 or float64), one intersection function and one normal function per geom type, all
with one signature:

    ray(o, u, length, limit, pos, rot, size, data, assets) -> (t, part)
    normal(o, u, t, pos, rot, size, part, data, assets) -> unit world-frame normal

``o`` is the ray's origin, ``u`` its unit direction and ``length`` = |vec| (mj_ray's thresholds are
on the unscaled direction), all in the cast's recentred world frame; ``pos`` the geom's centre in that
frame and ``rot`` its orientation with the local axes as rows (``geom_xmat`` transposed); ``size`` is
``geom_size``; ``data`` indexes the triangle sets in ``assets`` (meshes and height fields); ``limit``
is the nearest hit so far (triangle sets search no farther). ``t`` is the distance along ``u`` or
``+inf`` on a miss; ``part`` says which face, cap or triangle was hit, for the normal. The rules are
mj_ray's (MuJoCo 4.0.1); the formulations are the ones that stay accurate in float32 (README,
"Numerics"). Quadric roots use the geometric discriminant and the stable root; faces are tested as
mj_ray tests them, the strictly nearer one winning, in mj_ray's order.
"""

import functools
from typing import Callable, NamedTuple

import mujoco
import numpy as np
import warp as wp

LEAF_TRIANGLES = 4  # triangles per leaf of a triangle set's BVH (assets.triangle_bvh)
# Each box is grown by this fraction of its set's size, so that a ray through a vertex on a box's
# corner is never culled by the rounding of the slab test.
BOX_PAD = 1e-4
# A slab test's exit is grown by this many units of rounding (more than the 1 + 2 gamma(3) of Ize's
# robust traversal), so a ray through a box's corner is kept.
SLAB_GROW = 64
# mj_ray rejects a face (plane, box slab, cylinder cap) unless vec's component along its normal
# exceeds mjMINVAL, and a quadric whose leading coefficient is below it.
MJ_MINVAL = 1e-15

GEOM_PLANE = int(mujoco.mjtGeom.mjGEOM_PLANE)
GEOM_HFIELD = int(mujoco.mjtGeom.mjGEOM_HFIELD)
GEOM_SPHERE = int(mujoco.mjtGeom.mjGEOM_SPHERE)
GEOM_CAPSULE = int(mujoco.mjtGeom.mjGEOM_CAPSULE)
GEOM_ELLIPSOID = int(mujoco.mjtGeom.mjGEOM_ELLIPSOID)
GEOM_CYLINDER = int(mujoco.mjtGeom.mjGEOM_CYLINDER)
GEOM_BOX = int(mujoco.mjtGeom.mjGEOM_BOX)
GEOM_MESH = int(mujoco.mjtGeom.mjGEOM_MESH)


class GeomType(NamedTuple):
    name: str
    bounded: bool  # False: tested by every ray (planes); True: culled by a bounding sphere
    # host: bounding-sphere radius about geom_xpos from geom_size (n, 3) and each geom's triangle-set
    # radius (n,) (meshes and height fields; 0 for the others)
    rbound: Callable[[np.ndarray, np.ndarray], np.ndarray]


GEOM_TYPES: dict[int, GeomType] = {
    GEOM_PLANE: GeomType("plane", False, lambda s, r: np.full(len(s), np.inf)),
    GEOM_SPHERE: GeomType("sphere", True, lambda s, r: s[:, 0]),
    GEOM_CAPSULE: GeomType("capsule", True, lambda s, r: s[:, 0] + s[:, 1]),
    GEOM_ELLIPSOID: GeomType("ellipsoid", True, lambda s, r: s.max(axis=1)),
    GEOM_CYLINDER: GeomType("cylinder", True, lambda s, r: np.hypot(s[:, 0], s[:, 1])),
    GEOM_BOX: GeomType("box", True, lambda s, r: np.linalg.norm(s, axis=1)),
    GEOM_MESH: GeomType("mesh", True, lambda s, r: r),
    GEOM_HFIELD: GeomType("hfield", True, lambda s, r: r),
}


def geom_name(geom_type: int) -> str:
    return mujoco.mjtGeom(geom_type).name.removeprefix("mjGEOM_").lower()


class GeomFuncs(NamedTuple):
    vec3: type
    mat33: type
    assets: type  # the Warp struct of triangle sets
    ray: dict  # geom type -> intersection function
    normal: dict  # geom type -> normal function
    sphere_textbook: wp.Function  # the sphere by the textbook quadratic, to measure what it costs
    sphere_gap: wp.Function  # the sphere with its gap from the host (huge spheres near the rays)
    within_rbound: wp.Function  # (o, u, centre, rbound) -> bool: mj_ray's bounding-sphere test
    inverse: wp.Function  # u -> 1 / u, a zero taken as tiny (slab tests)
    slab_inverse: wp.Function  # u -> 1 / u per axis
    slab_entry: wp.Function  # (o, inv, lower, upper) -> where the ray enters the box, inf on a miss
    ray_basis: wp.Function  # u -> (e1, e2): the plane across a ray (triangle tests)
    triangle_distance: wp.Function  # watertight ray/triangle distance, in scalar components
    plane_distance: wp.Function  # the distance to a hit face's plane (float64)
    triangle: wp.Function  # (assets, set, face) -> a mesh face's vertices


@functools.cache
def geom_funcs(scalar: type) -> GeomFuncs:
    """Warp functions for one scalar type (``wp.float32`` or ``wp.float64``)."""
    vec3 = wp.types.vector(3, scalar)
    vec4 = wp.types.vector(4, scalar)
    mat33 = wp.types.matrix((3, 3), scalar)
    zero, one, half, inf = scalar(0.0), scalar(1.0), scalar(0.5), scalar(wp.inf)
    minval = scalar(MJ_MINVAL)
    f64 = scalar == wp.float64
    # a few units of rounding: two surface parts (faces, caps, a height field's sides and triangles)
    # overlap by this times the coordinates at their seam, so that no ray slips between them; the
    # tolerance model's band (check.py) is wider
    roundoff = scalar(4.0 * (2.0**-53 if f64 else 2.0**-24))
    slab_grow = one + scalar(SLAB_GROW * (2.0**-53 if f64 else 2.0**-24))
    tiny = scalar(1e-30 if f64 else 1e-20)
    grazing = scalar(1.0 / 16.0)  # cos^2 of the angle (76 degrees from the normal) past which a face grazes
    stack_t = wp.types.vector(32, wp.int32)  # deeper than any BVH of int32-indexed leaves
    hfield_stack_t = wp.types.vector(48, wp.int32)  # 3 per level of a pyramid up to 8192 cells a side, and one

    @wp.struct
    class Assets:
        """Triangle sets (one per mesh asset, one per height field), in their geom's local frame."""

        bvh_nleaf: wp.array(dtype=wp.int32)  # per set: leaves of its BVH (see assets.triangle_bvh)
        bvh_node_adr: wp.array(dtype=wp.int32)  # per set: its node 0 in bvh_lower / bvh_upper
        bvh_tri_adr: wp.array(dtype=wp.int32)  # per set: its first triangle slot in bvh_tri_face
        bvh_lower: wp.array(dtype=vec3)  # node boxes, heap order
        bvh_upper: wp.array(dtype=vec3)
        bvh_tri: wp.array(dtype=vec3)  # three vertices per triangle slot, in tree order
        bvh_tri_face: wp.array(dtype=wp.int32)  # the slot's face in its set, -1 empty
        face_adr: wp.array(dtype=wp.int32)  # per set: its first face in ``face``
        vert: wp.array(dtype=vec3)  # every set's vertices
        face: wp.array(dtype=wp.vec3i)  # every set's faces: indices into ``vert``, MuJoCo's winding
        hfield_size: wp.array(dtype=vec4)  # per set (height fields): hfield_size (x, y, top, base)
        hfield_shape: wp.array(dtype=wp.vec3i)  # per set (height fields): nrow, ncol, first sample
        hfield_data: wp.array(dtype=scalar)  # elevation samples in [0, 1], row-major
        hfield_pyramid: wp.array(dtype=wp.vec2i)  # per set (height fields): first node, levels K (assets.hfield_pyramid)
        hfield_zmin: wp.array(dtype=scalar)  # per node: its cells' lowest and highest sample (local z)
        hfield_zmax: wp.array(dtype=scalar)

    @wp.func
    def nearest_root(hit: bool, t0: scalar, t1: scalar) -> scalar:
        # mj_ray's rule: the smaller root if it is >= 0, else the larger one if >= 0
        lo = wp.min(t0, t1)
        hi = wp.max(t0, t1)
        t = wp.where(lo >= zero, lo, hi)
        return wp.where(hit and t >= zero, t, inf)

    def make_ray_sphere(with_gap: bool):
        @wp.func
        def ray_sphere(o: vec3, u: vec3, c: vec3, r: scalar, gap: scalar) -> scalar:
            """Origin o, unit direction u, centre c, radius r. ``with_gap`` (a kernel variant, for
            scenes that need it): gap = |c| - r, the distance from the cast's reference point (the
            coordinates' origin) to the surface, computed in float64 on the host, or NaN; then
            |f|^2 - r^2 = |o|^2 - 2 o.c + gap (2 r + gap) keeps the centimetre between a sensor and a
            planet-sized sphere that |f|^2 - r^2 rounds away."""
            f = o - c
            b = wp.dot(f, u)
            perp = f - b * u  # from the vector, not |f|^2 - b^2: keeps precision when |f| >> r
            pp = wp.dot(perp, perp)
            disc = r * r - pp
            c_term = wp.dot(f, f) - r * r
            if wp.static(with_gap):
                # from the gap where that rounds less: for rays from the reference point (every
                # sensor's) exactly gap (2 r + gap); far from it |o|^2 and 2 o.c round more than |f|^2
                oo = wp.dot(o, o)
                oc = wp.dot(o, c)
                exact = gap == gap and oo + scalar(2.0) * wp.abs(oc) < wp.dot(f, f)
                c_term = wp.where(exact, oo - scalar(2.0) * oc + gap * (scalar(2.0) * r + gap), c_term)
                # and the discriminant whose terms are smaller: b^2 - c for a huge near sphere (its
                # r^2 and |perp|^2 both round by metres; b^2 and c stay small)
                disc = wp.where(exact and b * b + wp.abs(c_term) < wp.max(r * r, pp), b * b - c_term, disc)
            s = wp.sqrt(wp.max(disc, zero))
            q = wp.where(b > zero, -b - s, s - b)  # stable root: no cancellation between b and s
            q_zero = q == zero  # origin at the tangent point: on the surface, distance 0
            t1 = wp.where(q_zero, zero, c_term / wp.where(q_zero, one, q))
            # no epsilon: a tangent ray (disc == 0) hits, as in mj_ray
            return nearest_root(disc >= zero, q, t1)
        return ray_sphere

    ray_sphere = make_ray_sphere(False)
    ray_sphere_gap = make_ray_sphere(True)


    @wp.func
    def within_rbound(o: vec3, u: vec3, c: vec3, rbound: scalar) -> bool:
        """mj_ray's (4.0.1) test of a geom's bounding sphere, read by experiment: the ray's line passes
        within rbound of the centre, at a point no more than rbound behind the origin."""
        f = c - o
        along = wp.dot(f, u)
        perp = f - along * u
        return wp.dot(perp, perp) <= rbound * rbound and along >= -rbound

    @wp.func
    def quadric_roots(f: vec3, d: vec3, r: scalar, length: scalar):
        """Roots of |f + t d| = r (d need not be unit), stably: (real, smaller, larger). Not real
        also where mj_ray's leading coefficient |d|^2 |vec|^2 is below mjMINVAL."""
        a = wp.dot(d, d)
        b = wp.dot(f, d)
        perp = f - (b / wp.where(a > zero, a, one)) * d
        disc = r * r - wp.dot(perp, perp)
        s = wp.sqrt(wp.max(a * disc, zero))
        q = wp.where(b > zero, -b - s, s - b)
        q_zero = q == zero
        t0 = q / wp.where(a > zero, a, one)
        t1 = wp.where(q_zero, zero, (wp.dot(f, f) - r * r) / wp.where(q_zero, one, q))
        real = disc >= zero and a * length * length >= minval
        return real, wp.min(t0, t1), wp.max(t0, t1)

    @wp.func
    def to_local(o: vec3, u: vec3, pos: vec3, rot: mat33):
        return rot * (o - pos), rot * u  # subtract first, then rotate

    @wp.func
    def to_world(rot: mat33, n: vec3) -> vec3:
        return wp.transpose(rot) * n

    @wp.func
    def box_face(lo: vec3, lu: vec3, length: scalar, half: vec3, axis: int, side: scalar, slack: scalar) -> scalar:
        """mj_ray's box face (axis, side): distance to the face's plane if >= 0 and the point lies in
        the face (edges inclusive), else inf; a face parallel to the ray (|vec_axis| <= mjMINVAL) is
        never hit."""
        j = (axis + 1) % 3
        k = (axis + 2) % 3
        ua = lu[axis]
        ok = wp.abs(ua) * length > minval
        sol = (side * half[axis] - lo[axis]) / wp.where(ok, ua, one)
        # the face's edges widened by slack times the coordinates (roundoff: see there)
        seam = slack * wp.max(wp.max(wp.length(lo), wp.abs(sol)), wp.max(half[j], half[k]))
        inside = wp.abs(lo[j] + sol * lu[j]) <= half[j] + seam and wp.abs(lo[k] + sol * lu[k]) <= half[k] + seam
        return wp.where(ok and sol >= zero and inside, sol, inf)

    @wp.func
    def ray_box_local(lo: vec3, lu: vec3, length: scalar, half: vec3, slack: scalar):
        """(t, face) in the box's frame; face = 2 axis + (side + 1) / 2; the first nearest face in
        mj_ray's order (x-, x+, y-, y+, z-, z+) wins."""
        t = inf
        face = int(-1)
        for f in range(6):
            sol = box_face(lo, lu, length, half, f // 2, scalar(2 * (f % 2) - 1), slack)
            if sol < t:
                t = sol
                face = f
        return t, face

    @wp.func
    def box_face_normal(face: int) -> vec3:
        n = vec3()
        n[face // 2] = scalar(2 * (face % 2) - 1)
        return n

    @wp.func
    def triangle(assets: Assets, data: int, face: int):
        idx = assets.face[assets.face_adr[data] + face]
        return assets.vert[idx[0]], assets.vert[idx[1]], assets.vert[idx[2]]

    @wp.func
    def ray_basis(u: vec3):
        """Two unit vectors that make (e1, e2, u) an orthonormal basis (Duff et al.'s branchless one)."""
        sign = wp.where(u[2] >= zero, one, -one)
        a = -one / (sign + u[2])
        b = u[0] * u[1] * a
        return vec3(one + sign * u[0] * u[0] * a, sign * b, -sign * u[0]), vec3(b, sign + u[1] * u[1] * a, -u[1])

    @wp.func
    def project(v: vec3, ox: scalar, oy: scalar, oz: scalar, ux: scalar, uy: scalar, uz: scalar, e1x: scalar,
                e1y: scalar, e1z: scalar, e2x: scalar, e2y: scalar, e2z: scalar):
        """v - o in the ray's basis (e1, e2, u), in scalar components (vec3 code would not vectorise)."""
        dx = v[0] - ox
        dy = v[1] - oy
        dz = v[2] - oz
        return dx * e1x + dy * e1y + dz * e1z, dx * e2x + dy * e2y + dz * e2z, dx * ux + dy * uy + dz * uz

    @wp.func
    def triangle_distance(ox: scalar, oy: scalar, oz: scalar, ux: scalar, uy: scalar, uz: scalar, e1x: scalar,
                          e1y: scalar, e1z: scalar, e2x: scalar, e2y: scalar, e2z: scalar, v0: vec3, v1: vec3,
                          v2: vec3) -> scalar:
        """Distance along the unit u from o to the triangle, two-sided, edges inclusive; inf on a miss.
        Watertight as Woop et al.'s test: each vertex is projected onto the plane across the ray (basis
        e1, e2 of :func:`ray_basis`) by the same arithmetic in every face that holds it, and each edge
        is tested by the 2-D cross product of its two projected vertices, which the faces sharing it
        compute with the same rounding up to sign, so no ray slips between faces."""
        ax, ay, az = project(v0, ox, oy, oz, ux, uy, uz, e1x, e1y, e1z, e2x, e2y, e2z)
        bx, by, bz = project(v1, ox, oy, oz, ux, uy, uz, e1x, e1y, e1z, e2x, e2y, e2z)
        cx, cy, cz = project(v2, ox, oy, oz, ux, uy, uz, e1x, e1y, e1z, e2x, e2y, e2z)
        w0 = cx * by - cy * bx  # edge v1 v2
        w1 = ax * cy - ay * cx  # edge v2 v0
        w2 = bx * ay - by * ax  # edge v0 v1
        det = w0 + w1 + w2
        inside = (w0 >= zero and w1 >= zero and w2 >= zero) or (w0 <= zero and w1 <= zero and w2 <= zero)
        t = (w0 * az + w1 * bz + w2 * cz) / wp.where(det != zero, det, one)
        return wp.where(inside and det != zero and t >= zero, t, inf)

    @wp.func
    def inverse(u: scalar) -> scalar:
        """1 / u, a zero taken as tiny (a slab test then never divides 0 by 0)."""
        return one / wp.where(u != zero, u, tiny)

    @wp.func
    def slab_inverse(u: vec3) -> vec3:
        """1 / u per axis (see :func:`inverse`)."""
        return vec3(inverse(u[0]), inverse(u[1]), inverse(u[2]))

    @wp.func
    def slab_entry(o: vec3, inv: vec3, lower: vec3, upper: vec3) -> scalar:
        """Where the ray (o, 1 / inv) enters the box, >= 0; inf if it misses. Conservative: the exit is
        grown by a few units of rounding, so a ray through a corner is kept."""
        x0 = (lower[0] - o[0]) * inv[0]
        x1 = (upper[0] - o[0]) * inv[0]
        y0 = (lower[1] - o[1]) * inv[1]
        y1 = (upper[1] - o[1]) * inv[1]
        z0 = (lower[2] - o[2]) * inv[2]
        z1 = (upper[2] - o[2]) * inv[2]
        enter = wp.max(wp.max(wp.min(x0, x1), wp.min(y0, y1)), wp.max(wp.min(z0, z1), zero))
        leave = wp.min(wp.min(wp.max(x0, x1), wp.max(y0, y1)), wp.max(z0, z1))
        return wp.where(enter <= leave * slab_grow, enter, inf)

    @wp.func
    def plane_distance(lo: vec3, lu: vec3, t: scalar, v0: vec3, v1: vec3, v2: vec3) -> scalar:
        """The distance to the plane of the triangle hit at t (by :func:`triangle_distance`), which
        rounds less (kept in float64, whose tolerance is tight), unless the face grazes the ray."""
        n = wp.cross(v0 - v2, v1 - v2)
        cos = wp.dot(n, lu)
        d = wp.dot(n, v2 - lo) / cos
        # a face at a grazing angle rounds more in its plane than in the watertight test's t
        return wp.where(cos * cos < grazing * wp.dot(n, n), t, wp.where(d >= zero, d, zero))

    @wp.func
    def ray_triangles(lo: vec3, lu: vec3, limit: scalar, data: int, assets: Assets):
        """Nearest triangle of mesh set ``data`` nearer than ``limit`` or tied with it (two-sided,
        watertight: :func:`triangle_distance`), one ray walking the set's BVH nearer child first:
        (t, face); ties go to the lowest face, as mj_ray scans them."""
        t = inf
        face = int(-1)
        inv = slab_inverse(lu)
        e1, e2 = ray_basis(lu)
        nleaf = assets.bvh_nleaf[data]
        base = assets.bvh_node_adr[data]
        stack = stack_t()
        depth = int(0)
        node = int(1)
        while node != 0:
            reach = wp.min(t, limit)
            if slab_entry(lo, inv, assets.bvh_lower[base + node], assets.bvh_upper[base + node]) <= reach:
                if node >= nleaf:
                    slot = assets.bvh_tri_adr[data] + (node - nleaf) * wp.static(LEAF_TRIANGLES)
                    for k in range(slot, slot + wp.static(LEAF_TRIANGLES)):
                        f = assets.bvh_tri_face[k]
                        if f >= 0:
                            d = triangle_distance(lo[0], lo[1], lo[2], lu[0], lu[1], lu[2], e1[0], e1[1], e1[2],
                                                  e2[0], e2[1], e2[2], assets.bvh_tri[3 * k],
                                                  assets.bvh_tri[3 * k + 1], assets.bvh_tri[3 * k + 2])
                            if d <= limit and (d < t or (d == t and f < face)):
                                t = d
                                face = f
                    node = 0
                else:
                    near = 2 * node
                    c0 = assets.bvh_lower[base + near] + assets.bvh_upper[base + near]
                    c1 = assets.bvh_lower[base + near + 1] + assets.bvh_upper[base + near + 1]
                    if wp.dot(c1 - c0, lu) < zero:
                        near += 1
                    stack[depth] = near ^ 1
                    depth += 1
                    node = near
                    continue
            else:
                node = 0
            if depth > 0:
                depth -= 1
                node = stack[depth]
        if wp.static(f64) and face >= 0:
            v0, v1, v2 = triangle(assets, data, face)
            t = plane_distance(lo, lu, t, v0, v1, v2)
        return t, face

    @wp.func
    def triangle_normal(assets: Assets, data: int, face: int) -> vec3:
        v0, v1, v2 = triangle(assets, data, face)
        return wp.normalize(wp.cross(v0 - v2, v1 - v2))  # mj_ray's: by winding, not toward the ray

    # -- one intersection and one normal function per geom type, all with the same signature --

    @wp.func
    def plane(o: vec3, u: vec3, length: scalar, limit: scalar, pos: vec3, rot: mat33, size: vec3, data: int,
              assets: Assets):
        """One-sided: only rays against local +z hit; size[0], size[1] > 0 bound it (edges inclusive)."""
        w = pos - o  # subtract first: the Hesse form n.o - dist loses digits far from the origin
        nu = wp.dot(rot[2], u)
        t = wp.dot(rot[2], w) / nu
        x = wp.abs(t * wp.dot(rot[0], u) - wp.dot(rot[0], w))
        y = wp.abs(t * wp.dot(rot[1], u) - wp.dot(rot[1], w))
        inside = (size[0] <= zero or x <= size[0]) and (size[1] <= zero or y <= size[1])
        return wp.where(nu * length <= -minval and t >= zero and t < inf and inside, t, inf), int(0)

    @wp.func
    def plane_normal(o: vec3, u: vec3, t: scalar, pos: vec3, rot: mat33, size: vec3, part: int, data: int,
                     assets: Assets) -> vec3:
        return rot[2]

    @wp.func
    def sphere(o: vec3, u: vec3, length: scalar, limit: scalar, pos: vec3, rot: mat33, size: vec3, data: int,
               assets: Assets):
        return ray_sphere(o, u, pos, size[0], zero), int(0)

    @wp.func
    def sphere_gap(o: vec3, u: vec3, length: scalar, limit: scalar, pos: vec3, rot: mat33, size: vec3, data: int,
                   assets: Assets):
        """The sphere with its gap (see ray_sphere), which the kernel passes in geom_size's unused
        second slot: size = (radius, gap, 0)."""
        return ray_sphere_gap(o, u, pos, size[0], size[1]), int(0)

    @wp.func
    def sphere_textbook(o: vec3, u: vec3, length: scalar, limit: scalar, pos: vec3, rot: mat33, size: vec3,
                        data: int, assets: Assets):
        """The textbook quadratic (b^2 - ac): kept only to measure what it costs in accuracy."""
        f = o - pos
        b = wp.dot(f, u)
        disc = b * b - (wp.dot(f, f) - size[0] * size[0])
        s = wp.sqrt(wp.max(disc, zero))
        return nearest_root(disc >= zero, -b - s, -b + s), int(0)

    @wp.func
    def sphere_normal(o: vec3, u: vec3, t: scalar, pos: vec3, rot: mat33, size: vec3, part: int, data: int,
                      assets: Assets) -> vec3:
        return wp.normalize((o - pos) + t * u)

    @wp.func
    def capsule(o: vec3, u: vec3, length: scalar, limit: scalar, pos: vec3, rot: mat33, size: vec3, data: int,
                assets: Assets):
        """The side's nearest root within |z| <= half-length, and each cap's roots beyond it."""
        lo, lu = to_local(o, u, pos, rot)
        r = size[0]
        h = size[1]
        real, s0, s1 = quadric_roots(vec3(lo[0], lo[1], zero), vec3(lu[0], lu[1], zero), r, length)
        side = nearest_root(real, s0, s1)
        seam = roundoff * wp.max(wp.length(lo), wp.max(r, h))  # the parts overlap by the rounding
        t = wp.where(wp.abs(lo[2] + side * lu[2]) <= h + seam, side, inf)
        for cap in range(2):
            z = scalar(2 * cap - 1) * h  # bottom, then top
            real, c0, c1 = quadric_roots(lo - vec3(zero, zero, z), lu, r, length)
            for root in range(2):
                c = wp.where(root == 0, c0, c1)
                z_hit = lo[2] + c * lu[2]
                beyond = wp.where(cap == 1, z_hit >= h - seam, z_hit <= -h + seam)
                if real and c >= zero and beyond and c < t:
                    t = c
        return t, int(0)

    @wp.func
    def capsule_normal(o: vec3, u: vec3, t: scalar, pos: vec3, rot: mat33, size: vec3, part: int, data: int,
                       assets: Assets) -> vec3:
        lo, lu = to_local(o, u, pos, rot)
        p = lo + t * lu
        return to_world(rot, wp.normalize(p - vec3(zero, zero, wp.clamp(p[2], -size[1], size[1]))))

    @wp.func
    def ellipsoid(o: vec3, u: vec3, length: scalar, limit: scalar, pos: vec3, rot: mat33, size: vec3, data: int,
                  assets: Assets):
        """Scaled to the unit sphere, per axis (exact in relative terms, however flat)."""
        lo, lu = to_local(o, u, pos, rot)
        f = wp.cw_div(lo, size)
        d = wp.cw_div(lu, size)
        real, t0, t1 = quadric_roots(f, d, one, length)
        return nearest_root(real, t0, t1), int(0)

    @wp.func
    def ellipsoid_normal(o: vec3, u: vec3, t: scalar, pos: vec3, rot: mat33, size: vec3, part: int, data: int,
                         assets: Assets) -> vec3:
        lo, lu = to_local(o, u, pos, rot)
        p = lo + t * lu
        return to_world(rot, wp.normalize(wp.cw_div(wp.cw_div(p, size), size)))

    @wp.func
    def cylinder(o: vec3, u: vec3, length: scalar, limit: scalar, pos: vec3, rot: mat33, size: vec3, data: int,
                 assets: Assets):
        """The caps (bottom, top; within the radius, inclusive), then the side's nearest root within
        |z| <= half-length. part: -1 bottom, 1 top, 0 side."""
        lo, lu = to_local(o, u, pos, rot)
        r = size[0]
        t = inf
        part = int(0)
        seam = roundoff * wp.max(wp.length(lo), wp.max(r, size[1]))  # the parts overlap by the rounding
        for cap in range(2):
            side = scalar(2 * cap - 1)
            sol = box_face(lo, lu, length, vec3(r, r, size[1]), 2, side, roundoff)  # the cap's plane, then its disc:
            x = lo[0] + sol * lu[0]
            y = lo[1] + sol * lu[1]
            if sol < t and wp.sqrt(x * x + y * y) <= r + seam:
                t = sol
                part = 2 * cap - 1
        real, s0, s1 = quadric_roots(vec3(lo[0], lo[1], zero), vec3(lu[0], lu[1], zero), r, length)
        sol = nearest_root(real, s0, s1)
        if sol < t and wp.abs(lo[2] + sol * lu[2]) <= size[1] + seam:
            t = sol
            part = 0
        return t, part

    @wp.func
    def cylinder_normal(o: vec3, u: vec3, t: scalar, pos: vec3, rot: mat33, size: vec3, part: int, data: int,
                        assets: Assets) -> vec3:
        lo, lu = to_local(o, u, pos, rot)
        p = lo + t * lu
        n = wp.where(part == 0, wp.normalize(vec3(p[0], p[1], zero)), vec3(zero, zero, scalar(part)))
        return to_world(rot, n)

    @wp.func
    def box(o: vec3, u: vec3, length: scalar, limit: scalar, pos: vec3, rot: mat33, size: vec3, data: int,
            assets: Assets):
        lo, lu = to_local(o, u, pos, rot)
        return ray_box_local(lo, lu, length, size, roundoff)

    @wp.func
    def box_normal(o: vec3, u: vec3, t: scalar, pos: vec3, rot: mat33, size: vec3, part: int, data: int,
                   assets: Assets) -> vec3:
        return to_world(rot, box_face_normal(part))

    @wp.func
    def mesh(o: vec3, u: vec3, length: scalar, limit: scalar, pos: vec3, rot: mat33, size: vec3, data: int,
             assets: Assets):
        """The mesh's own triangles, two-sided; part: the face. Only for a ray that meets the box of
        half-sizes ``geom_size``, as mj_ray tests first (a vertex may stand out of it by a rounding, or
        far where a size shrank at run time); a flat box holds no mesh."""
        lo, lu = to_local(o, u, pos, rot)
        if slab_entry(lo, slab_inverse(lu), -size, size) == inf or size[0] <= zero or size[1] <= zero or size[2] <= zero:
            return inf, int(-1)
        return ray_triangles(lo, lu, limit, data, assets)

    @wp.func
    def mesh_normal(o: vec3, u: vec3, t: scalar, pos: vec3, rot: mat33, size: vec3, part: int, data: int,
                    assets: Assets) -> vec3:
        return to_world(rot, triangle_normal(assets, data, part))

    @wp.func
    def hfield_vertex(assets: Assets, data: int, r: int, c: int) -> vec3:
        """Sample (row r, column c) of height field set ``data`` in its geom's frame."""
        hs = assets.hfield_size[data]
        shape = assets.hfield_shape[data]
        return vec3(scalar(c) * (scalar(2.0) * hs[0] / scalar(shape[1] - 1)) - hs[0],
                    scalar(r) * (scalar(2.0) * hs[1] / scalar(shape[0] - 1)) - hs[1],
                    assets.hfield_data[shape[2] + r * shape[1] + c] * hs[2])

    @wp.func
    def hfield_triangle(assets: Assets, data: int, face: int):
        """Triangle ``face`` of a height field: cell (r, c) = divmod(face // 2, ncol - 1) split as mj_ray
        splits it, (c, r) (c+1, r) (c+1, r+1) and (c, r) (c+1, r+1) (c, r+1), wound so the normal points up."""
        ncell = assets.hfield_shape[data][1] - 1
        r = (face // 2) // ncell
        c = (face // 2) % ncell
        a = hfield_vertex(assets, data, r, c)
        d = hfield_vertex(assets, data, r + 1, c + 1)
        if face % 2 == 0:
            return a, hfield_vertex(assets, data, r, c + 1), d
        return a, d, hfield_vertex(assets, data, r + 1, c)

    @wp.func
    def hfield_cells(lo: vec3, lu: vec3, limit: scalar, data: int, assets: Assets, cells: wp.vec4i):
        """Nearest triangle of height field set ``data`` among the cells [cells[0], cells[1]) x rows
        [cells[2], cells[3]) nearer than ``limit`` or tied with it (watertight: :func:`triangle_distance`):
        (t, face), ties to the lowest face. One ray walks the set's min/max pyramid, nearer quadrant
        first, entering a node when the ray meets its box (its cells, their lowest to highest sample)."""
        t = inf
        face = int(-1)
        hs = assets.hfield_size[data]
        shape = assets.hfield_shape[data]
        first, levels = assets.hfield_pyramid[data][0], assets.hfield_pyramid[data][1]
        dx = scalar(2.0) * hs[0] / scalar(shape[1] - 1)
        dy = scalar(2.0) * hs[1] / scalar(shape[0] - 1)
        pad = scalar(BOX_PAD) * wp.max(wp.max(hs[0], hs[1]), hs[2])
        inv = slab_inverse(lu)
        e1, e2 = ray_basis(lu)
        near_i = wp.where(lu[1] >= zero, 0, 1)  # the quadrant the ray meets first, by its direction
        near_j = wp.where(lu[0] >= zero, 0, 1)
        stack = hfield_stack_t()
        stack[0] = 0  # (level k, row i, column j) packed as k << 26 | i << 13 | j
        depth = int(1)
        while depth > 0:
            depth -= 1
            k = stack[depth] >> 26
            i = (stack[depth] >> 13) & 8191
            j = stack[depth] & 8191
            span = 1 << (levels - k)  # cells per side of the node
            c0 = wp.max(j * span, cells[0])
            c1 = wp.min((j + 1) * span, cells[1])
            r0 = wp.max(i * span, cells[2])
            r1 = wp.min((i + 1) * span, cells[3])
            if c0 >= c1 or r0 >= r1:
                continue
            node = first + ((1 << (2 * k)) - 1) // 3 + (i << k) + j
            lower = vec3(scalar(c0) * dx - hs[0] - pad, scalar(r0) * dy - hs[1] - pad, assets.hfield_zmin[node] - pad)
            upper = vec3(scalar(c1) * dx - hs[0] + pad, scalar(r1) * dy - hs[1] + pad, assets.hfield_zmax[node] + pad)
            if slab_entry(lo, inv, lower, upper) > wp.min(t, limit):
                continue
            if k == levels:  # a cell: its two triangles
                for half_cell in range(2):
                    f = 2 * (i * (shape[1] - 1) + j) + half_cell
                    v0, v1, v2 = hfield_triangle(assets, data, f)
                    d = triangle_distance(lo[0], lo[1], lo[2], lu[0], lu[1], lu[2], e1[0], e1[1], e1[2], e2[0], e2[1],
                                          e2[2], v0, v1, v2)
                    if d <= limit and (d < t or (d == t and f < face)):
                        t = d
                        face = f
                continue
            for q in range(4):  # farthest quadrant pushed first, the nearest popped first
                qi = wp.where(q < 2, 1 - near_i, near_i)
                qj = wp.where(q % 2 == 0, 1 - near_j, near_j)
                stack[depth] = ((k + 1) << 26) | ((2 * i + qi) << 13) | (2 * j + qj)
                depth += 1
        if wp.static(f64) and face >= 0:
            v0, v1, v2 = hfield_triangle(assets, data, face)
            t = plane_distance(lo, lu, t, v0, v1, v2)
        return t, face

    @wp.func
    def hfield_side_profile(assets: Assets, data: int, face: int, p: vec3) -> scalar:
        """Elevation (in [0, 1]) of the terrain's edge on box face ``face`` (x-, x+, y-, y+) above the
        point p, linear between the edge's samples."""
        hs = assets.hfield_size[data]
        shape = assets.hfield_shape[data]
        nrow = shape[0]
        ncol = shape[1]
        along_x = face >= 2  # faces y-, y+ run along x
        n = wp.where(along_x, ncol, nrow)
        s = wp.where(along_x, (p[0] + hs[0]) / (scalar(2.0) * hs[0] / scalar(ncol - 1)),
                     (p[1] + hs[1]) / (scalar(2.0) * hs[1] / scalar(nrow - 1)))
        k = wp.clamp(int(wp.floor(s)), 0, n - 2)
        edge = wp.where(face == 0, 0, wp.where(face == 1, ncol - 1, wp.where(face == 2, 0, (nrow - 1) * ncol)))
        step = wp.where(along_x, 1, ncol)
        z0 = assets.hfield_data[shape[2] + edge + k * step]
        z1 = assets.hfield_data[shape[2] + edge + (k + 1) * step]
        return z0 * (scalar(k + 1) - s) + z1 * (s - scalar(k))

    @wp.func
    def hfield(o: vec3, u: vec3, length: scalar, limit: scalar, pos: vec3, rot: mat33, size: vec3, data: int,
               assets: Assets):
        """mj_ray's height field: the base box (z in [-base, 0]), then, if the ray meets the top box
        (z in [0, top]), its triangles and the top box's sides where the point lies below the edge's
        profile. part: a triangle (>= 0), or -1 - box face (base box, or a side of the top box)."""
        lo, lu = to_local(o, u, pos, rot)
        hs = assets.hfield_size[data]
        base = half * hs[3]
        t, bface = ray_box_local(lo + vec3(zero, zero, base), lu, length, vec3(hs[0], hs[1], base), roundoff)
        part = -1 - bface
        top = half * hs[2]
        top_half = vec3(hs[0], hs[1], top)
        top_o = lo - vec3(zero, zero, top)
        t_top, top_face = ray_box_local(top_o, lu, length, top_half, roundoff)
        if t_top < inf:
            # mj_ray tests the cells under the ray's segment in the top box (a rectangle of them, one
            # cell wider): a triangle raised past the top (a sample above 1) is hit only there
            leave = t_top
            for f in range(6):
                sol = box_face(top_o, lu, length, top_half, f // 2, scalar(2 * (f % 2) - 1), roundoff)
                if sol < inf:
                    leave = wp.max(leave, sol)
            s0 = wp.where(leave > t_top, t_top, zero)
            s1 = wp.where(leave > t_top, leave, t_top)
            shape = assets.hfield_shape[data]
            dx = scalar(2.0) * hs[0] / scalar(shape[1] - 1)
            dy = scalar(2.0) * hs[1] / scalar(shape[0] - 1)
            x0 = (lo[0] + s0 * lu[0] + hs[0]) / dx
            x1 = (lo[0] + s1 * lu[0] + hs[0]) / dx
            y0 = (lo[1] + s0 * lu[1] + hs[1]) / dy
            y1 = (lo[1] + s1 * lu[1] + hs[1]) / dy
            cells = wp.vec4i(wp.max(0, int(wp.floor(wp.min(x0, x1))) - 1), wp.min(shape[1] - 1, int(wp.ceil(wp.max(x0, x1))) + 1),
                             wp.max(0, int(wp.floor(wp.min(y0, y1))) - 1), wp.min(shape[0] - 1, int(wp.ceil(wp.max(y0, y1))) + 1))
            tt, face = hfield_cells(lo, lu, wp.min(t, limit), data, assets, cells)
            if tt < t:
                t = tt
                part = face
            for f in range(4):
                sol = box_face(top_o, lu, length, top_half, f // 2, scalar(2 * (f % 2) - 1), roundoff)
                if sol < t:
                    p = lo + sol * lu
                    # strictly below the edge, as in mj_ray, up to the seam with the triangles (see roundoff)
                    seam = roundoff * wp.max(wp.max(wp.length(lo), sol), hs[2])
                    if p[2] < hs[2] * hfield_side_profile(assets, data, f, p) + seam:
                        t = sol
                        part = -1 - f
        return t, part

    @wp.func
    def hfield_normal(o: vec3, u: vec3, t: scalar, pos: vec3, rot: mat33, size: vec3, part: int, data: int,
                      assets: Assets) -> vec3:
        n = vec3()
        if part >= 0:
            v0, v1, v2 = hfield_triangle(assets, data, part)
            n = wp.normalize(wp.cross(v0 - v2, v1 - v2))
        else:
            n = box_face_normal(-1 - part)
        return to_world(rot, n)

    rays = {GEOM_PLANE: plane, GEOM_SPHERE: sphere, GEOM_CAPSULE: capsule, GEOM_ELLIPSOID: ellipsoid,
            GEOM_CYLINDER: cylinder, GEOM_BOX: box, GEOM_MESH: mesh, GEOM_HFIELD: hfield}
    normals = {GEOM_PLANE: plane_normal, GEOM_SPHERE: sphere_normal, GEOM_CAPSULE: capsule_normal,
               GEOM_ELLIPSOID: ellipsoid_normal, GEOM_CYLINDER: cylinder_normal, GEOM_BOX: box_normal,
               GEOM_MESH: mesh_normal, GEOM_HFIELD: hfield_normal}
    assert rays.keys() == normals.keys() == GEOM_TYPES.keys()
    return GeomFuncs(vec3, mat33, Assets, rays, normals, sphere_textbook, sphere_gap, within_rbound,
                     inverse, slab_inverse, slab_entry, ray_basis, triangle_distance, plane_distance,
                     triangle)


@functools.cache
def triangle_lanes(scalar: type, tile: int) -> wp.Function:
    """``lanes(ox, oy, oz, ux, uy, uz, limit, data, assets) -> (t, face)``: :func:`geom_funcs`'s
    ``ray_triangles`` for the ``tile`` rays of a tile at once (origins and unit directions per lane, in
    the set's frame, as lane vectors). The lanes walk the BVH together: a node is entered when any lane's
    ray meets its box nearer than that lane's nearest hit, and each box and triangle is tested for
    every lane in one loop, which the CPU vectorises."""
    fn = geom_funcs(scalar)
    vec3, Assets = fn.vec3, fn.assets
    lanes = wp.types.vector(tile, scalar)
    lanes_int = wp.types.vector(tile, wp.int32)
    stack_t = wp.types.vector(32, wp.int32)
    zero, one, inf = scalar(0.0), scalar(1.0), scalar(wp.inf)
    f64 = scalar == wp.float64
    grow = one + scalar(SLAB_GROW * (2.0**-53 if f64 else 2.0**-24))  # as fn.slab_entry's
    basis, distance, inverse = fn.ray_basis, fn.triangle_distance, fn.inverse

    @wp.func
    def lanes_triangles(ox: lanes, oy: lanes, oz: lanes, ux: lanes, uy: lanes, uz: lanes, limit: lanes, data: int,
                        assets: Assets):
        t = lanes()
        face = lanes_int()
        ix = lanes()
        iy = lanes()
        iz = lanes()
        e1x = lanes()
        e1y = lanes()
        e1z = lanes()
        e2x = lanes()
        e2y = lanes()
        e2z = lanes()
        mx = zero
        my = zero
        mz = zero
        for l in range(tile):
            t[l] = inf
            face[l] = -1
            e1, e2 = basis(vec3(ux[l], uy[l], uz[l]))
            e1x[l] = e1[0]
            e1y[l] = e1[1]
            e1z[l] = e1[2]
            e2x[l] = e2[0]
            e2y[l] = e2[1]
            e2z[l] = e2[2]
            ix[l] = inverse(ux[l])
            iy[l] = inverse(uy[l])
            iz[l] = inverse(uz[l])
            mx += ux[l]
            my += uy[l]
            mz += uz[l]
        nleaf = assets.bvh_nleaf[data]
        base = assets.bvh_node_adr[data]
        slots = assets.bvh_tri_adr[data] - nleaf * wp.static(LEAF_TRIANGLES)
        stack = stack_t()
        depth = int(0)
        node = int(1)
        while node != 0:
            lo = assets.bvh_lower[base + node]
            hi = assets.bvh_upper[base + node]
            reached = int(0)
            for l in range(tile):
                x0 = (lo[0] - ox[l]) * ix[l]
                x1 = (hi[0] - ox[l]) * ix[l]
                y0 = (lo[1] - oy[l]) * iy[l]
                y1 = (hi[1] - oy[l]) * iy[l]
                z0 = (lo[2] - oz[l]) * iz[l]
                z1 = (hi[2] - oz[l]) * iz[l]
                enter = wp.max(wp.max(wp.min(x0, x1), wp.min(y0, y1)), wp.max(wp.min(z0, z1), zero))
                leave = wp.min(wp.min(wp.max(x0, x1), wp.max(y0, y1)), wp.max(z0, z1))
                reached += wp.where(enter <= leave * grow and enter <= wp.min(t[l], limit[l]), 1, 0)
            if reached > 0:
                if node >= nleaf:
                    first = slots + node * wp.static(LEAF_TRIANGLES)
                    for k in range(first, first + wp.static(LEAF_TRIANGLES)):
                        f = assets.bvh_tri_face[k]
                        if f < 0:
                            continue
                        v0 = assets.bvh_tri[3 * k]
                        v1 = assets.bvh_tri[3 * k + 1]
                        v2 = assets.bvh_tri[3 * k + 2]
                        for l in range(tile):
                            d = distance(ox[l], oy[l], oz[l], ux[l], uy[l], uz[l], e1x[l], e1y[l], e1z[l], e2x[l],
                                         e2y[l], e2z[l], v0, v1, v2)
                            better = d <= limit[l] and (d < t[l] or (d == t[l] and f < face[l]))
                            t[l] = wp.where(better, d, t[l])
                            face[l] = wp.where(better, f, face[l])
                else:
                    near = 2 * node
                    c0 = assets.bvh_lower[base + near] + assets.bvh_upper[base + near]
                    c1 = assets.bvh_lower[base + near + 1] + assets.bvh_upper[base + near + 1]
                    if (c1[0] - c0[0]) * mx + (c1[1] - c0[1]) * my + (c1[2] - c0[2]) * mz < zero:
                        near += 1
                    stack[depth] = near ^ 1
                    depth += 1
                    node = near
                    continue
            node = 0
            if depth > 0:
                depth -= 1
                node = stack[depth]
        if wp.static(f64):
            for l in range(tile):
                if face[l] >= 0:
                    v0, v1, v2 = fn.triangle(assets, data, face[l])
                    t[l] = fn.plane_distance(vec3(ox[l], oy[l], oz[l]), vec3(ux[l], uy[l], uz[l]), t[l], v0, v1, v2)
        return t, face

    return lanes_triangles
