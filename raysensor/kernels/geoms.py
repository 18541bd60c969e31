"""Ray/geom intersection for every geom type mj_ray casts against: one intersection function and one
normal function per geom type, all with one signature, generic over float32 and float64:

    ray_<type>(o, u, length, limit, pos, rot, size, data, assets) -> (t, part)
    normal_<type>(o, u, t, pos, rot, size, part, data, assets) -> unit world-frame normal

``o`` is the ray's origin, ``u`` its unit direction and ``length`` = |vec| (mj_ray's thresholds are
on the unscaled direction), all in the cast's recentred world frame; ``pos`` the geom's centre in that
frame and ``rot`` its orientation with the local axes as rows (``geom_xmat`` transposed); ``size`` is
``geom_size``; ``data`` indexes the triangle sets in ``assets`` (meshes and height fields); ``limit``
is the nearest hit so far (triangle sets search no farther). ``t`` is the distance along ``u`` or
``+inf`` on a miss; ``part`` says which face, cap or triangle was hit, for the normal. The rules are
mj_ray's (MuJoCo 4.0.1); the formulations are the ones that stay accurate in float32 (README,
"Numerics"). Quadric roots use the geometric discriminant and the stable root; faces are tested as
mj_ray tests them, the strictly nearer one winning, in mj_ray's order.

:data:`RAYS` and :data:`NORMALS` map each geom type to its functions (the kernel factory dispatches on
them); :data:`METHODS` holds the intersection methods a Scene may name, each a set of replacements
for :data:`RAYS` (``"stable"``: none); :func:`register_method` adds one (the benchmark's textbook
sphere).
"""

from typing import Any

import warp as wp

from .bvh import hfield_cells, hfield_triangle, ray_triangles, triangle_normal
from .primitives import BOX_PAD, box_face, box_face_normal, nearest_root, quadric_roots, ray_box_local, roundoff, \
    slab_entry, slab_inverse, sphere_distance, sphere_gap_distance, to_local, to_world
from .types import GEOM_BOX, GEOM_CAPSULE, GEOM_CYLINDER, GEOM_ELLIPSOID, GEOM_HFIELD, GEOM_MESH, GEOM_PLANE, \
    GEOM_SPHERE, GEOM_TYPES, MJ_MINVAL


@wp.func
def ray_plane(o: Any, u: Any, length: Any, limit: Any, pos: Any, rot: Any, size: Any, data: int, assets: Any):
    """One-sided: only rays against local +z hit; size[0], size[1] > 0 bound it (edges inclusive)."""
    zero = type(length)(0.0)
    inf = type(length)(wp.inf)
    w = pos - o  # subtract first: the Hesse form n.o - dist loses digits far from the origin
    nu = wp.dot(rot[2], u)
    t = wp.dot(rot[2], w) / nu
    x = wp.abs(t * wp.dot(rot[0], u) - wp.dot(rot[0], w))
    y = wp.abs(t * wp.dot(rot[1], u) - wp.dot(rot[1], w))
    inside = (size[0] <= zero or x <= size[0]) and (size[1] <= zero or y <= size[1])
    return wp.where(nu * length <= -type(length)(MJ_MINVAL) and t >= zero and t < inf and inside, t, inf), int(0)


@wp.func
def normal_plane(o: Any, u: Any, t: Any, pos: Any, rot: Any, size: Any, part: int, data: int, assets: Any) -> Any:
    """The plane's local +z axis (only rays against it hit)."""
    return rot[2]


@wp.func
def ray_sphere(o: Any, u: Any, length: Any, limit: Any, pos: Any, rot: Any, size: Any, data: int, assets: Any):
    """The sphere of radius size[0] about pos: its nearest root by mj_ray's rule."""
    return sphere_distance(o, u, pos, size[0]), int(0)


@wp.func
def ray_sphere_gap(o: Any, u: Any, length: Any, limit: Any, pos: Any, rot: Any, size: Any, data: int, assets: Any):
    """The sphere with its gap (see :func:`.primitives.sphere_gap_distance`), which the kernel passes
    in geom_size's unused second slot: size = (radius, gap, 0)."""
    return sphere_gap_distance(o, u, pos, size[0], size[1]), int(0)


@wp.func
def normal_sphere(o: Any, u: Any, t: Any, pos: Any, rot: Any, size: Any, part: int, data: int, assets: Any) -> Any:
    """Outward, from the centre through the hit point."""
    return wp.normalize((o - pos) + t * u)


@wp.func
def ray_capsule(o: Any, u: Any, length: Any, limit: Any, pos: Any, rot: Any, size: Any, data: int, assets: Any):
    """The side's nearest root within |z| <= half-length, and each cap's roots beyond it."""
    zero = type(length)(0.0)
    lo, lu = to_local(o, u, pos, rot)
    r = size[0]
    h = size[1]
    real, s0, s1 = quadric_roots(wp.vector(lo[0], lo[1], zero), wp.vector(lu[0], lu[1], zero), r, length)
    side = nearest_root(real, s0, s1)
    seam = roundoff(r) * wp.max(wp.length(lo), wp.max(r, h))  # the parts overlap by the rounding
    t = wp.where(wp.abs(lo[2] + side * lu[2]) <= h + seam, side, type(length)(wp.inf))
    for cap in range(2):
        z = type(length)(2 * cap - 1) * h  # bottom, then top
        real, c0, c1 = quadric_roots(lo - wp.vector(zero, zero, z), lu, r, length)
        for root in range(2):
            c = wp.where(root == 0, c0, c1)
            z_hit = lo[2] + c * lu[2]
            beyond = wp.where(cap == 1, z_hit >= h - seam, z_hit <= -h + seam)
            if real and c >= zero and beyond and c < t:
                t = c
    return t, int(0)


@wp.func
def normal_capsule(o: Any, u: Any, t: Any, pos: Any, rot: Any, size: Any, part: int, data: int, assets: Any) -> Any:
    """Outward, from the nearest point of the axis segment through the hit point."""
    lo, lu = to_local(o, u, pos, rot)
    p = lo + t * lu
    return to_world(rot, wp.normalize(p - wp.vector(type(t)(0.0), type(t)(0.0), wp.clamp(p[2], -size[1], size[1]))))


@wp.func
def ray_ellipsoid(o: Any, u: Any, length: Any, limit: Any, pos: Any, rot: Any, size: Any, data: int, assets: Any):
    """Scaled to the unit sphere, per axis (exact in relative terms, however flat)."""
    lo, lu = to_local(o, u, pos, rot)
    f = wp.cw_div(lo, size)
    d = wp.cw_div(lu, size)
    real, t0, t1 = quadric_roots(f, d, type(length)(1.0), length)
    return nearest_root(real, t0, t1), int(0)


@wp.func
def normal_ellipsoid(o: Any, u: Any, t: Any, pos: Any, rot: Any, size: Any, part: int, data: int, assets: Any) -> Any:
    """The gradient of the ellipsoid's equation at the hit point, outward."""
    lo, lu = to_local(o, u, pos, rot)
    p = lo + t * lu
    return to_world(rot, wp.normalize(wp.cw_div(wp.cw_div(p, size), size)))


@wp.func
def ray_cylinder(o: Any, u: Any, length: Any, limit: Any, pos: Any, rot: Any, size: Any, data: int, assets: Any):
    """The caps (bottom, top; within the radius, inclusive), then the side's nearest root within
    |z| <= half-length. part: -1 bottom, 1 top, 0 side."""
    zero = type(length)(0.0)
    lo, lu = to_local(o, u, pos, rot)
    r = size[0]
    t = type(length)(wp.inf)
    part = int(0)
    slack = roundoff(r)
    seam = slack * wp.max(wp.length(lo), wp.max(r, size[1]))  # the parts overlap by the rounding
    for cap in range(2):
        side = type(length)(2 * cap - 1)
        sol = box_face(lo, lu, length, wp.vector(r, r, size[1]), 2, side, slack)  # the cap's plane, then its disc:
        x = lo[0] + sol * lu[0]
        y = lo[1] + sol * lu[1]
        if sol < t and wp.sqrt(x * x + y * y) <= r + seam:
            t = sol
            part = 2 * cap - 1
    real, s0, s1 = quadric_roots(wp.vector(lo[0], lo[1], zero), wp.vector(lu[0], lu[1], zero), r, length)
    sol = nearest_root(real, s0, s1)
    if sol < t and wp.abs(lo[2] + sol * lu[2]) <= size[1] + seam:
        t = sol
        part = 0
    return t, part


@wp.func
def normal_cylinder(o: Any, u: Any, t: Any, pos: Any, rot: Any, size: Any, part: int, data: int, assets: Any) -> Any:
    """The cap's axis (part -1, 1) or the side's radial direction (part 0)."""
    zero = type(t)(0.0)
    lo, lu = to_local(o, u, pos, rot)
    p = lo + t * lu
    n = wp.where(part == 0, wp.normalize(wp.vector(p[0], p[1], zero)), wp.vector(zero, zero, type(t)(part)))
    return to_world(rot, n)


@wp.func
def ray_box(o: Any, u: Any, length: Any, limit: Any, pos: Any, rot: Any, size: Any, data: int, assets: Any):
    """The box of half-sizes ``size``: its first nearest face in mj_ray's order; part: the face."""
    lo, lu = to_local(o, u, pos, rot)
    return ray_box_local(lo, lu, length, size, roundoff(length))


@wp.func
def normal_box(o: Any, u: Any, t: Any, pos: Any, rot: Any, size: Any, part: int, data: int, assets: Any) -> Any:
    """The hit face's outward normal."""
    return to_world(rot, box_face_normal(part, u))


@wp.func
def ray_mesh(o: Any, u: Any, length: Any, limit: Any, pos: Any, rot: Any, size: Any, data: int, assets: Any):
    """The mesh's own triangles, two-sided; part: the face. Only for a ray that meets the box of
    half-sizes ``geom_size``, as mj_ray tests first (a vertex may stand out of it by a rounding, or far
    where a size shrank at run time); a flat box holds no mesh."""
    zero = type(length)(0.0)
    lo, lu = to_local(o, u, pos, rot)
    if (slab_entry(lo, slab_inverse(lu), -size, size) == type(length)(wp.inf) or size[0] <= zero or size[1] <= zero
            or size[2] <= zero):
        return type(length)(wp.inf), int(-1)
    q = assets.set_rot[data]  # the frame of the set's triangles (assets.set_frame)
    return ray_triangles(q * lo, q * lu, limit, data, assets)


@wp.func
def normal_mesh(o: Any, u: Any, t: Any, pos: Any, rot: Any, size: Any, part: int, data: int, assets: Any) -> Any:
    """The hit triangle's normal by its winding, as mj_ray reports it."""
    return to_world(rot, wp.transpose(assets.set_rot[data]) * triangle_normal(assets, data, part))


@wp.func
def hfield_side_profile(assets: Any, data: int, face: int, p: Any) -> Any:
    """Elevation (in [0, 1]) of the terrain's edge on box face ``face`` (x-, x+, y-, y+) above the point
    p, linear between the edge's samples."""
    hs = assets.hfield_size[data]
    shape = assets.hfield_shape[data]
    nrow = shape[0]
    ncol = shape[1]
    two = type(p[0])(2.0)
    along_x = face >= 2  # faces y-, y+ run along x
    n = wp.where(along_x, ncol, nrow)
    s = wp.where(along_x, (p[0] + hs[0]) / (two * hs[0] / type(two)(ncol - 1)),
                 (p[1] + hs[1]) / (two * hs[1] / type(two)(nrow - 1)))
    k = wp.clamp(int(wp.floor(s)), 0, n - 2)
    edge = wp.where(face == 0, 0, wp.where(face == 1, ncol - 1, wp.where(face == 2, 0, (nrow - 1) * ncol)))
    step = wp.where(along_x, 1, ncol)
    z0 = assets.hfield_data[shape[2] + edge + k * step]
    z1 = assets.hfield_data[shape[2] + edge + (k + 1) * step]
    return z0 * (type(two)(k + 1) - s) + z1 * (s - type(two)(k))


@wp.func
def hfield_top_cells(lo: Any, lu: Any, t_top: Any, leave: Any, shape: wp.vec3i, hs: Any) -> wp.vec4i:
    """The cells mj_ray tests for a ray that enters the top box at t_top and leaves it at ``leave``
    (its farthest face hit): a rectangle of them under the ray's segment in the top box, one cell
    wider (columns [0], [1], rows [2], [3])."""
    zero = type(t_top)(0.0)
    s0 = wp.where(leave > t_top, t_top, zero)
    s1 = wp.where(leave > t_top, leave, t_top)
    dx = type(t_top)(2.0) * hs[0] / type(t_top)(shape[1] - 1)
    dy = type(t_top)(2.0) * hs[1] / type(t_top)(shape[0] - 1)
    x0 = (lo[0] + s0 * lu[0] + hs[0]) / dx
    x1 = (lo[0] + s1 * lu[0] + hs[0]) / dx
    y0 = (lo[1] + s0 * lu[1] + hs[1]) / dy
    y1 = (lo[1] + s1 * lu[1] + hs[1]) / dy
    return wp.vec4i(wp.max(0, int(wp.floor(wp.min(x0, x1))) - 1), wp.min(shape[1] - 1, int(wp.ceil(wp.max(x0, x1))) + 1),
                    wp.max(0, int(wp.floor(wp.min(y0, y1))) - 1), wp.min(shape[0] - 1, int(wp.ceil(wp.max(y0, y1))) + 1))


@wp.func
def hfield_base(lo: Any, lu: Any, length: Any, hs: Any, slack: Any):
    """mj_ray's base box of a height field (z in [-base, 0]; hs: hfield_size), in the geom's frame:
    (t, part = -1 - box face)."""
    zero = type(length)(0.0)
    base = type(length)(0.5) * hs[3]
    t, face = ray_box_local(lo + wp.vector(zero, zero, base), lu, length, wp.vector(hs[0], hs[1], base), slack)
    return t, -1 - face


@wp.func
def hfield_top_box(lo: Any, lu: Any, length: Any, hs: Any, slack: Any):
    """The top box of a height field (z in [0, top]) as the ray meets it, each face tested once: its
    sides (x-, x+, y-, y+; inf where missed), where the ray enters it (inf: it misses) and where it
    leaves it (its farthest face hit)."""
    zero = type(length)(0.0)
    one = type(length)(1.0)
    inf = type(length)(wp.inf)
    top = type(length)(0.5) * hs[2]
    half = wp.vector(hs[0], hs[1], top)
    o = lo - wp.vector(zero, zero, top)
    sides = wp.vector(box_face(o, lu, length, half, 0, -one, slack), box_face(o, lu, length, half, 0, one, slack),
                      box_face(o, lu, length, half, 1, -one, slack), box_face(o, lu, length, half, 1, one, slack))
    bottom = box_face(o, lu, length, half, 2, -one, slack)
    lid = box_face(o, lu, length, half, 2, one, slack)
    enter = wp.min(wp.min(wp.min(sides[0], sides[1]), wp.min(sides[2], sides[3])), wp.min(bottom, lid))
    leave = enter
    for f in range(4):
        leave = wp.where(sides[f] < inf, wp.max(leave, sides[f]), leave)
    leave = wp.where(bottom < inf, wp.max(leave, bottom), leave)
    leave = wp.where(lid < inf, wp.max(leave, lid), leave)
    return sides, enter, leave


@wp.func
def hfield_surface(lo: Any, lu: Any, hs: Any, slack: Any, sides: Any, t: Any, part: int, t_tri: Any, face: int,
                   data: int, assets: Any):
    """mj_ray's answer from the base box's (t, part), the nearest triangle's (t_tri, face) and the top
    box's ``sides`` (:func:`hfield_top_box`): the triangle if strictly nearer, then a side if strictly
    nearer and the point lies below the edge's profile."""
    if t_tri < t:
        t = t_tri
        part = face
    for f in range(4):
        sol = sides[f]
        if sol < t:
            p = lo + sol * lu
            # strictly below the edge, as in mj_ray, up to the seam with the triangles (see roundoff)
            seam = slack * wp.max(wp.max(wp.length(lo), sol), hs[2])
            if p[2] < hs[2] * hfield_side_profile(assets, data, f, p) + seam:
                t = sol
                part = -1 - f
    return t, part


@wp.func
def hfield_pad(hs: Any) -> Any:
    """1e-4 (BOX_PAD) of a height field's largest size (hs: hfield_size): the margin by which the tile
    walk widens the field's box and its tests of the base and sides."""
    return type(hs[0])(BOX_PAD) * wp.max(wp.max(hs[0], hs[1]), wp.max(hs[2], hs[3]))


@wp.func
def side_excess(o: Any, u: Any, t: Any, hb: Any, top: Any, pad: Any, slack: Any, reach: Any, b: int) -> Any:
    """How far the ray (o, u) at t lies outside a side of a height field's top box (half-width ``hb``
    along axis b, z in [0, top]) or outside [0, reach], widened by pad and the rounding at t: <= 0 where
    it crosses the side there (a max of differences, which vectorises where a chain of tests would not)."""
    grow = pad + type(reach)(4.0) * slack * wp.abs(t)
    z = o[2] + t * u[2]
    return wp.max(wp.max(wp.max(-t, t - reach), wp.abs(o[b] + t * u[b]) - hb), wp.max(-z, z - top)) - grow


@wp.func
def hfield_walls_near(lo: Any, lu: Any, hs: Any, slack: Any, reach: Any) -> bool:
    """Can the ray (in the field's frame) meet the base box or a side of the top box nearer than
    ``reach``? Conservative, by a margin far beyond the faces' seams: it meets the base box, or it
    crosses a side's plane within the side. Where it cannot, the triangles alone answer."""
    zero = type(reach)(0.0)
    pad = hfield_pad(hs) + type(reach)(4.0) * slack * wp.length(lo)
    inv = slab_inverse(lu)
    base = slab_entry(lo, inv, wp.vector(-hs[0] - pad, -hs[1] - pad, -hs[3] - pad), wp.vector(hs[0] + pad, hs[1] + pad, pad))
    x0 = side_excess(lo, lu, (-hs[0] - lo[0]) * inv[0], hs[1], hs[2], pad, slack, reach, 1)
    x1 = side_excess(lo, lu, (hs[0] - lo[0]) * inv[0], hs[1], hs[2], pad, slack, reach, 1)
    y0 = side_excess(lo, lu, (-hs[1] - lo[1]) * inv[1], hs[0], hs[2], pad, slack, reach, 0)
    y1 = side_excess(lo, lu, (hs[1] - lo[1]) * inv[1], hs[0], hs[2], pad, slack, reach, 0)
    return base <= reach and base < type(reach)(wp.inf) or wp.min(wp.min(x0, x1), wp.min(y0, y1)) <= zero


@wp.func
def ray_hfield(o: Any, u: Any, length: Any, limit: Any, pos: Any, rot: Any, size: Any, data: int, assets: Any):
    """mj_ray's height field: the base box (z in [-base, 0]), then, if the ray meets the top box (z in
    [0, top]), its triangles (by their BVH, or swept where a sample lies outside [0, 1]: see
    :mod:`.assets`) and the top box's sides where the point lies below the edge's profile.
    part: a triangle (>= 0), or -1 - box face (base box, or a side of the top box)."""
    slack = roundoff(length)
    lo, lu = to_local(o, u, pos, rot)
    hs = assets.hfield_size[data]
    t, part = hfield_base(lo, lu, length, hs, slack)
    sides, t_top, leave = hfield_top_box(lo, lu, length, hs, slack)
    t_tri = type(length)(wp.inf)
    face = int(-1)
    if t_top < t_tri:
        if assets.hfield_swept[data] != 0:
            # a triangle raised past the top (a sample above 1) is hit only in the cells mj_ray tests
            cells = hfield_top_cells(lo, lu, t_top, leave, assets.hfield_shape[data], hs)
            t_tri, face = hfield_cells(lo, lu, wp.min(t, limit), data, assets, cells)
        else:
            t_tri, face = ray_triangles(lo, lu, wp.min(t, limit), data, assets)
    return hfield_surface(lo, lu, hs, slack, sides, t, part, t_tri, face, data, assets)


@wp.func
def normal_hfield(o: Any, u: Any, t: Any, pos: Any, rot: Any, size: Any, part: int, data: int, assets: Any) -> Any:
    """The hit triangle's normal (up), or the hit box face's."""
    n = type(u)()
    if part >= 0:
        v0, v1, v2 = hfield_triangle(assets, data, part)
        n = wp.normalize(wp.cross(v0 - v2, v1 - v2))
    else:
        n = box_face_normal(-1 - part, u)
    return to_world(rot, n)


RAYS: dict[int, wp.Function] = {
    GEOM_PLANE: ray_plane, GEOM_SPHERE: ray_sphere, GEOM_CAPSULE: ray_capsule, GEOM_ELLIPSOID: ray_ellipsoid,
    GEOM_CYLINDER: ray_cylinder, GEOM_BOX: ray_box, GEOM_MESH: ray_mesh, GEOM_HFIELD: ray_hfield}
NORMALS: dict[int, wp.Function] = {
    GEOM_PLANE: normal_plane, GEOM_SPHERE: normal_sphere, GEOM_CAPSULE: normal_capsule,
    GEOM_ELLIPSOID: normal_ellipsoid, GEOM_CYLINDER: normal_cylinder, GEOM_BOX: normal_box, GEOM_MESH: normal_mesh,
    GEOM_HFIELD: normal_hfield}
assert RAYS.keys() == NORMALS.keys() == GEOM_TYPES.keys()

METHODS: dict[str, dict[int, wp.Function]] = {"stable": {}}


def register_method(name: str, rays: dict[int, wp.Function]) -> None:
    """Make ``Scene(method=name)`` cast with ``rays`` (geom type -> a function of ``ray_<type>``'s
    signature) in place of :data:`RAYS`' functions for those types."""
    if name in METHODS:
        raise ValueError(f"method {name!r} is registered already")
    unknown = set(rays) - set(RAYS)
    if unknown:
        raise ValueError(f"register_method: unknown geom types {sorted(unknown)}")
    METHODS[name] = rays
