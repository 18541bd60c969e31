"""The acceleration structures the kernel walks: a triangle set's BVH (one ray, or a tile of rays in
lanes), a height field's cells (their bounds built in :mod:`.assets`), and the culling tree over a world's
bounded geoms (built here, refitted to each pose). Device functions are generic over float32 and
float64 (see :mod:`.primitives`); ``assets`` is an ``Assets`` struct of :func:`.assets.assets_struct`,
``data`` a set's index in it."""

import functools
import threading
from typing import Any

import numpy as np
import warp as wp

from .primitives import BOX_PAD, inverse, is_float64, larger, plane_distance, ray_basis, slab_entry, slab_grow, \
    slab_inverse, smaller, triangle_distance
from .types import BVH_DEPTH, HFIELD_BLOCK, LANE_GROUP, LEAF, LEAF_TRIANGLES

stack_t = wp.types.vector(BVH_DEPTH, wp.int32)  # as deep as any triangle set's BVH (assets.triangle_bvh)


@wp.func
def triangle(assets: Any, data: int, face: int):
    """The vertices of face ``face`` of mesh set ``data``, in its geom's frame."""
    idx = assets.face[assets.face_adr[data] + face]
    return assets.vert[idx[0]], assets.vert[idx[1]], assets.vert[idx[2]]


@wp.func
def triangle_normal(assets: Any, data: int, face: int) -> Any:
    """Unit normal of face ``face`` of set ``data`` by its winding (not turned toward the ray, as mj_ray)."""
    v0, v1, v2 = triangle(assets, data, face)
    return wp.normalize(wp.cross(v0 - v2, v1 - v2))  # mj_ray's: by winding, not toward the ray


@wp.func
def refined(assets: Any, data: int, face: int, x: Any) -> bool:
    """Whether a hit on face ``face`` of set ``data`` takes its distance from the face's plane
    (:func:`.primitives.plane_distance`), which rounds less than the watertight test's: in float64
    (the type of ``x``) every face, in float32 a sliver (``assets.face_sliver``), whose watertight
    distance rounds by as much as the face is long for its width (up to 12 times the tolerance
    model's bound, on ALOHA's 1 m x 0.03 mm rod facets)."""
    return is_float64(x) or assets.face_sliver[assets.face_adr[data] + face] != 0


@wp.func
def ray_triangles(lo: Any, lu: Any, limit: Any, data: int, assets: Any):
    """Nearest triangle of set ``data`` nearer than ``limit`` or tied with it (two-sided,
    watertight: :func:`.primitives.triangle_distance`), one ray (lo, unit lu, in the set's frame)
    walking the set's BVH nearer child first: (t, face); ties go to the lowest face, as mj_ray scans
    them."""
    t = type(limit)(wp.inf)
    face = int(-1)
    inv = slab_inverse(lu)
    e1, e2 = ray_basis(lu)
    base = assets.bvh_node_adr[data]
    stack = stack_t()
    depth = int(0)
    node = int(0)
    while node >= 0:
        reach = wp.min(t, limit)
        if slab_entry(lo, inv, assets.bvh_lower[base + node], assets.bvh_upper[base + node]) <= reach:
            near = assets.bvh_child[base + node]
            if near < 0:
                slot = assets.bvh_tri_adr[data] + (-1 - near) * wp.static(LEAF_TRIANGLES)
                for k in range(slot, slot + wp.static(LEAF_TRIANGLES)):
                    f = assets.bvh_tri_face[k]
                    if f >= 0:
                        d = triangle_distance(lo[0], lo[1], lo[2], lu[0], lu[1], lu[2], e1[0], e1[1], e1[2], e2[0],
                                              e2[1], e2[2], assets.bvh_tri[3 * k], assets.bvh_tri[3 * k + 1],
                                              assets.bvh_tri[3 * k + 2])
                        if d <= limit and (d < t or (d == t and f < face)):
                            t = d
                            face = f
            else:
                c0 = assets.bvh_lower[base + near] + assets.bvh_upper[base + near]
                c1 = assets.bvh_lower[base + near + 1] + assets.bvh_upper[base + near + 1]
                far = near + 1
                if wp.dot(c1 - c0, lu) < type(limit)(0.0):
                    far = near
                    near += 1
                stack[depth] = far
                depth += 1
                node = near
                continue
        node = -1
        if depth > 0:
            depth -= 1
            node = stack[depth]
    if face >= 0 and refined(assets, data, face, limit):
        v0, v1, v2 = triangle(assets, data, face)
        t = plane_distance(lo, lu, t, v0, v1, v2)
    return t, face


@wp.func
def nearer(d: Any, f: int, limit: Any, t: Any, face: int):
    """A lane's nearest triangle (t, face) after triangle ``f`` at distance ``d``: taken if nearer than
    ``limit`` or tied with it, ties to the lowest face (as mj_ray scans them); an empty slot (f < 0)
    changes nothing."""
    better = f >= 0 and d <= limit and (d < t or (d == t and f < face))
    return wp.where(better, d, t), wp.where(better, f, face)


assert LEAF_TRIANGLES == 4, "ray_triangles_tile writes out a leaf's four triangles"


@functools.cache
def triangles_tile(nlane: int):
    """The tile walk of :func:`ray_triangles` for tiles of ``nlane`` lanes (a multiple of LANE_GROUP): a
    function of lane vectors, made once per lane count."""
    assert nlane % LANE_GROUP == 0, nlane
    lanes_int = wp.types.vector(nlane, wp.int32)

    @wp.func
    def ray_triangles_tile(ox: Any, oy: Any, oz: Any, ux: Any, uy: Any, uz: Any, limit: Any, data: int, assets: Any):
        """:func:`ray_triangles` for the ``nlane`` rays of a tile at once (origins and unit directions per
        lane, in the set's frame, as lane vectors; a lane whose ``limit`` is below 0 takes no part): (t,
        face) per lane. The lanes walk the BVH together, in groups of LANE_GROUP: a group tests a node
        only if one of its rays met the node's parent, and the walk enters the node when one of them
        meets its box nearer than that ray's nearest hit; a group's box and triangle tests run in one
        loop, which the CPU vectorises."""
        zero = type(ox[0])(0.0)
        inf = type(ox[0])(wp.inf)
        grow = slab_grow(zero)
        t = type(ox)()
        face = lanes_int()
        ix = type(ox)()
        iy = type(ox)()
        iz = type(ox)()
        e1x = type(ox)()
        e1y = type(ox)()
        e1z = type(ox)()
        e2x = type(ox)()
        e2y = type(ox)()
        e2z = type(ox)()
        mx = zero
        my = zero
        mz = zero
        for l in range(nlane):
            t[l] = inf
            face[l] = -1
            e1, e2 = ray_basis(wp.vector(ux[l], uy[l], uz[l]))
            e1x[l] = e1[0]
            e1y[l] = e1[1]
            e1z[l] = e1[2]
            e2x[l] = e2[0]
            e2y[l] = e2[1]
            e2z[l] = e2[2]
            ix[l] = inverse(ux[l])
            iy[l] = inverse(uy[l])
            iz[l] = inverse(uz[l])
        for l in range(nlane):  # apart: a sum in order does not vectorise, and kept the loop above from it
            mx += ux[l]
            my += uy[l]
            mz += uz[l]
        base = assets.bvh_node_adr[data]
        slots = assets.bvh_tri_adr[data]
        stack = stack_t()
        stack_groups = stack_t()
        depth = int(0)
        node = int(0)
        groups = int(0)  # the lane groups that met the node's parent (at the root, that take part): only they test it
        for g in range(wp.static(nlane // LANE_GROUP)):
            taking = int(0)
            for c in range(wp.static(LANE_GROUP)):
                taking += wp.where(limit[g * wp.static(LANE_GROUP) + c] >= zero, 1, 0)
            if taking > 0:
                groups = groups | (1 << g)
        while node >= 0:
            lo = assets.bvh_lower[base + node]
            hi = assets.bvh_upper[base + node]
            met = int(0)
            for g in range(wp.static(nlane // LANE_GROUP)):
                if (groups >> g) & 1:
                    reached = int(0)
                    for c in range(wp.static(LANE_GROUP)):
                        l = g * wp.static(LANE_GROUP) + c
                        x0 = (lo[0] - ox[l]) * ix[l]
                        x1 = (hi[0] - ox[l]) * ix[l]
                        y0 = (lo[1] - oy[l]) * iy[l]
                        y1 = (hi[1] - oy[l]) * iy[l]
                        z0 = (lo[2] - oz[l]) * iz[l]
                        z1 = (hi[2] - oz[l]) * iz[l]
                        # smaller/larger: a NaN comes only from a diverged pose, whose rays no triangle test hits
                        enter = larger(larger(smaller(x0, x1), smaller(y0, y1)), larger(smaller(z0, z1), zero))
                        leave = smaller(smaller(larger(x0, x1), larger(y0, y1)), larger(z0, z1))
                        reached += wp.where(enter <= leave * grow and enter <= smaller(t[l], limit[l]), 1, 0)
                    if reached > 0:
                        met = met | (1 << g)
            if met != 0:
                near = assets.bvh_child[base + node]
                if near < 0:
                    # the leaf's triangles, written out, so that each lane's nearest stays in registers
                    # across them (a loop over them stored it back after each triangle)
                    k = slots + (-1 - near) * wp.static(LEAF_TRIANGLES)
                    f0 = assets.bvh_tri_face[k]
                    f1 = assets.bvh_tri_face[k + 1]
                    f2 = assets.bvh_tri_face[k + 2]
                    f3 = assets.bvh_tri_face[k + 3]
                    a0, b0, c0 = assets.bvh_tri[3 * k], assets.bvh_tri[3 * k + 1], assets.bvh_tri[3 * k + 2]
                    a1, b1, c1 = assets.bvh_tri[3 * k + 3], assets.bvh_tri[3 * k + 4], assets.bvh_tri[3 * k + 5]
                    a2, b2, c2 = assets.bvh_tri[3 * k + 6], assets.bvh_tri[3 * k + 7], assets.bvh_tri[3 * k + 8]
                    a3, b3, c3 = assets.bvh_tri[3 * k + 9], assets.bvh_tri[3 * k + 10], assets.bvh_tri[3 * k + 11]
                    for g in range(wp.static(nlane // LANE_GROUP)):
                        if (met >> g) & 1:
                            for c in range(wp.static(LANE_GROUP)):
                                l = g * wp.static(LANE_GROUP) + c
                                o0, o1, o2, u0, u1, u2 = ox[l], oy[l], oz[l], ux[l], uy[l], uz[l]
                                p0, p1, p2, q0, q1, q2 = e1x[l], e1y[l], e1z[l], e2x[l], e2y[l], e2z[l]
                                d0 = triangle_distance(o0, o1, o2, u0, u1, u2, p0, p1, p2, q0, q1, q2, a0, b0, c0)
                                d1 = triangle_distance(o0, o1, o2, u0, u1, u2, p0, p1, p2, q0, q1, q2, a1, b1, c1)
                                d2 = triangle_distance(o0, o1, o2, u0, u1, u2, p0, p1, p2, q0, q1, q2, a2, b2, c2)
                                d3 = triangle_distance(o0, o1, o2, u0, u1, u2, p0, p1, p2, q0, q1, q2, a3, b3, c3)
                                bt, bf = nearer(d0, f0, limit[l], t[l], face[l])
                                bt, bf = nearer(d1, f1, limit[l], bt, bf)
                                bt, bf = nearer(d2, f2, limit[l], bt, bf)
                                bt, bf = nearer(d3, f3, limit[l], bt, bf)
                                t[l] = bt
                                face[l] = bf
                else:
                    c0 = assets.bvh_lower[base + near] + assets.bvh_upper[base + near]
                    c1 = assets.bvh_lower[base + near + 1] + assets.bvh_upper[base + near + 1]
                    far = near + 1
                    if (c1[0] - c0[0]) * mx + (c1[1] - c0[1]) * my + (c1[2] - c0[2]) * mz < zero:
                        far = near
                        near += 1
                    stack[depth] = far
                    stack_groups[depth] = met
                    depth += 1
                    node = near
                    groups = met
                    continue
            node = -1
            if depth > 0:
                depth -= 1
                node = stack[depth]
                groups = stack_groups[depth]
        if is_float64(zero) or assets.set_slivers[data] > 0:
            for l in range(nlane):
                if face[l] >= 0 and refined(assets, data, face[l], zero):
                    v0, v1, v2 = triangle(assets, data, face[l])
                    o = wp.vector(ox[l], oy[l], oz[l])
                    t[l] = plane_distance(o, wp.vector(ux[l], uy[l], uz[l]), t[l], v0, v1, v2)
        return t, face

    return ray_triangles_tile


@wp.func
def hfield_vertex(assets: Any, data: int, r: int, c: int) -> Any:
    """Sample (row r, column c) of height field set ``data`` in its geom's frame."""
    hs = assets.hfield_size[data]
    shape = assets.hfield_shape[data]
    two = type(hs[0])(2.0)
    return wp.vector(type(hs[0])(c) * (two * hs[0] / type(hs[0])(shape[1] - 1)) - hs[0],
                     type(hs[0])(r) * (two * hs[1] / type(hs[0])(shape[0] - 1)) - hs[1],
                     assets.hfield_data[shape[2] + r * shape[1] + c] * hs[2])


@wp.func
def hfield_triangle(assets: Any, data: int, face: int):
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
def cell_triangles(lo: Any, lu: Any, e1: Any, e2: Any, limit: Any, t: Any, face: int, assets: Any, shape: wp.vec3i,
                   hs: Any, step_x: Any, step_y: Any, r: int, c: int):
    """The nearest (t, face) so far after the two triangles of a height field's cell (r, c), made from
    its four samples as :func:`hfield_vertex` computes them (``step_x``, ``step_y``: a cell's sides)
    and split as :func:`hfield_triangle` splits them."""
    cell = r * (shape[1] - 1) + c
    k = shape[2] + r * shape[1] + c
    x0 = type(t)(c) * step_x - hs[0]
    x1 = type(t)(c + 1) * step_x - hs[0]
    y0 = type(t)(r) * step_y - hs[1]
    y1 = type(t)(r + 1) * step_y - hs[1]
    v00 = wp.vector(x0, y0, assets.hfield_data[k] * hs[2])
    v11 = wp.vector(x1, y1, assets.hfield_data[k + shape[1] + 1] * hs[2])
    d = triangle_distance(lo[0], lo[1], lo[2], lu[0], lu[1], lu[2], e1[0], e1[1], e1[2], e2[0], e2[1], e2[2], v00,
                          wp.vector(x1, y0, assets.hfield_data[k + 1] * hs[2]), v11)
    t, face = nearer(d, 2 * cell, limit, t, face)
    d = triangle_distance(lo[0], lo[1], lo[2], lu[0], lu[1], lu[2], e1[0], e1[1], e1[2], e2[0], e2[1], e2[2], v00, v11,
                          wp.vector(x0, y1, assets.hfield_data[k + shape[1]] * hs[2]))
    return nearer(d, 2 * cell + 1, limit, t, face)


@wp.func
def column_span(first: int, end: int, lo: Any, lu: Any, a: int, b: int, sa: Any, sb: Any, step_a: Any, inv_a: Any,
                per_b: Any, pad: Any, t0: Any, t1: Any, lo_b: int, hi_b: int):
    """A height field's columns [first, end) along the sweep axis a, widened by pad, as a ray (lo, lu;
    sa, sb its origin from the field's corner along a and b) crosses them within [t0, t1]: (c0, c1)
    its span, (zlo, zhi) its height there widened by pad, (j0, j1) the cells along b it passes over
    (c0 > c1: it does not cross them)."""
    zero = type(pad)(0.0)
    enter = (type(pad)(first) * step_a - pad - sa) * inv_a
    leave = (type(pad)(end) * step_a + pad - sa) * inv_a
    c0 = wp.max(t0, wp.min(enter, leave))
    c1 = wp.min(t1, wp.max(enter, leave))
    q0 = sb + wp.where(lu[b] != zero, c0 * lu[b], zero)
    q1 = sb + wp.where(lu[b] != zero, c1 * lu[b], zero)
    z0 = lo[2] + c0 * lu[2]
    z1 = lo[2] + c1 * lu[2]
    j0 = wp.max(lo_b, int(wp.floor((wp.min(q0, q1) - pad) * per_b)))
    j1 = wp.min(hi_b - 1, int(wp.floor((wp.max(q0, q1) + pad) * per_b)))
    return c0, c1, wp.min(z0, z1) - pad, wp.max(z0, z1) + pad, j0, j1


@wp.func
def hfield_cells(lo: Any, lu: Any, limit: Any, data: int, assets: Any, cells: wp.vec4i):
    """Nearest triangle of height field set ``data`` among the cells [cells[0], cells[1]) x rows
    [cells[2], cells[3]) nearer than ``limit`` or tied with it (watertight: see
    :func:`.primitives.triangle_distance`): (t, face), ties to the lowest face. One ray (lo, unit lu,
    in the geom's frame) sweeps the columns of cells (or the rows, whichever it crosses faster) in its
    order, each column widened by a pad, a block of HFIELD_BLOCK columns at a time: it passes over a
    block column where its height misses its blocks' padded ranges of samples; in a column it tests
    the two triangles of each cell whose padded footprint it crosses while its height is within the
    cell's padded range, and it stops at the first column it enters beyond its nearest hit."""
    zero = type(limit)(0.0)
    t = type(limit)(wp.inf)
    face = int(-1)
    hs = assets.hfield_size[data]
    shape = assets.hfield_shape[data]
    ncol = shape[1] - 1  # cells per row
    first_cell = assets.hfield_cell_adr[data]
    pad = type(limit)(BOX_PAD) * wp.max(wp.max(hs[0], hs[1]), hs[2])
    e1, e2 = ray_basis(lu)
    # the sweep runs along axis a (0: x, over columns; 1: y, over rows), the other axis is b
    a = wp.where(wp.abs(lu[0]) >= wp.abs(lu[1]), 0, 1)
    b = 1 - a
    step_x = type(limit)(2.0) * hs[0] / type(limit)(shape[1] - 1)  # a cell's sides
    step_y = type(limit)(2.0) * hs[1] / type(limit)(shape[0] - 1)
    step_a = wp.where(a == 0, step_x, step_y)
    step_b = wp.where(a == 0, step_y, step_x)
    per_b = type(limit)(1.0) / step_b  # (the pad covers its rounding)
    sa = lo[a] + hs[a]  # the origin from the field's corner, along a and b
    sb = lo[b] + hs[b]
    lo_a, hi_a = cells[2 * a], cells[2 * a + 1]  # the cells' range along a and b
    lo_b, hi_b = cells[2 * b], cells[2 * b + 1]
    # the ray's span over the cells' padded rectangle, from 0 to limit (inverse takes a zero as tiny)
    inv_a = inverse(lu[a])
    inv_b = inverse(lu[b])
    a0 = (type(limit)(lo_a) * step_a - pad - sa) * inv_a
    a1 = (type(limit)(hi_a) * step_a + pad - sa) * inv_a
    b0 = (type(limit)(lo_b) * step_b - pad - sb) * inv_b
    b1 = (type(limit)(hi_b) * step_b + pad - sb) * inv_b
    t0 = wp.max(zero, wp.max(wp.min(a0, a1), wp.min(b0, b1)))
    t1 = wp.min(limit, wp.min(wp.max(a0, a1), wp.max(b0, b1)))
    if not (t0 <= t1) or hi_a <= lo_a or hi_b <= lo_b:
        return t, face
    # the columns from where the ray enters the rectangle to where it leaves (a vertical ray: its own),
    # in the rectangle, walked a block of HFIELD_BLOCK columns at a time
    s0 = sa + wp.where(lu[a] != zero, t0 * lu[a], zero)
    s1 = sa + wp.where(lu[a] != zero, t1 * lu[a], zero)
    first = wp.clamp(int(wp.floor((wp.min(s0, s1) - pad) / step_a)), lo_a, hi_a - 1)
    last = wp.clamp(int(wp.floor((wp.max(s0, s1) + pad) / step_a)), lo_a, hi_a - 1)
    direction = 1
    if lu[a] < zero:
        swap = first
        first = last
        last = swap
        direction = -1
    size = wp.static(HFIELD_BLOCK)
    nblock_x = (shape[1] - 2) // size + 1  # blocks per row of blocks
    first_block = assets.hfield_block_adr[data]
    block = first // size
    done = bool(False)
    while not done and (block - last // size) * direction <= 0:
        # the block column's cells along a (those of the walk), and the ray's span over it, padded
        i0 = wp.where(direction > 0, wp.max(first, block * size), wp.min(first, block * size + size - 1))
        i1 = wp.where(direction > 0, wp.min(last, block * size + size - 1), wp.max(last, block * size))
        c0, c1, zlo, zhi, j0, j1 = column_span(wp.min(i0, i1), wp.max(i0, i1) + 1, lo, lu, a, b, sa, sb, step_a, inv_a,
                                               per_b, pad, t0, t1, lo_b, hi_b)
        if c0 > wp.min(t, limit):
            break
        near = bool(False)  # does the ray's height come within a block's samples here?
        for jb in range(j0 // size, j1 // size + 1):
            k = first_block + wp.where(a == 0, jb * nblock_x + block, block * nblock_x + jb)
            if zhi >= assets.hfield_block_zmin[k] and zlo <= assets.hfield_block_zmax[k]:
                near = True
        if c0 > c1:
            near = False
        i = i0
        while near and (i - i1) * direction <= 0:
            # the ray's span over column i, widened by the pad
            c0, c1, zlo, zhi, j0, j1 = column_span(i, i + 1, lo, lu, a, b, sa, sb, step_a, inv_a, per_b, pad, t0, t1,
                                                   lo_b, hi_b)
            if c0 > wp.min(t, limit):
                done = True
                break
            if c0 > c1:  # the ray does not cross this column (a vertical ray's neighbour)
                j1 = j0 - 1
            for j in range(j0, j1 + 1):
                r = wp.where(a == 0, j, i)
                c = wp.where(a == 0, i, j)
                cell = r * ncol + c
                if zhi >= assets.hfield_zmin[first_cell + cell] and zlo <= assets.hfield_zmax[first_cell + cell]:
                    t, face = cell_triangles(lo, lu, e1, e2, limit, t, face, assets, shape, hs, step_x, step_y, r, c)
            i += direction
        block += direction
    if is_float64(limit) and face >= 0:  # the distance from the hit face's plane, which rounds less
        v0, v1, v2 = hfield_triangle(assets, data, face)
        t = plane_distance(lo, lu, t, v0, v1, v2)
    return t, face


def spread_bits(x: np.ndarray) -> np.ndarray:
    """Put two zero bits between each of the low 10 bits of x (for 3-D Morton codes)."""
    x = x & np.uint64(0x3FF)
    for shift, mask in ((16, 0xFF0000FF), (8, 0x0300F00F), (4, 0x030C30C3), (2, 0x09249249)):
        x = (x | (x << np.uint64(shift))) & np.uint64(mask)
    return x


def morton_order(pos: np.ndarray) -> np.ndarray:
    """(W, n) the order of each world's points ``pos`` (W, n, 3) along a Morton curve (for the culling
    tree's leaves: near geoms share a leaf)."""
    nworld, n = pos.shape[:2]
    if n <= LEAF:
        return np.ascontiguousarray(np.broadcast_to(np.arange(n), (nworld, n)), dtype=np.int32)
    lo, hi = pos.min(axis=1, keepdims=True), pos.max(axis=1, keepdims=True)
    cells = ((pos - lo) / np.maximum(hi - lo, 1e-300) * 1023).astype(np.uint64)  # 10 bits per axis
    order = np.argsort(spread_bits(cells[..., 0]) | spread_bits(cells[..., 1]) << np.uint64(1)
                       | spread_bits(cells[..., 2]) << np.uint64(2), axis=1, kind="stable")
    return order.astype(np.int32)


def tree_leaves(n: int) -> int:
    """Leaves of the culling tree over n geoms: a power of two, LEAF geoms each."""
    return 1 << (max(1, -(-n // LEAF)) - 1).bit_length()


@wp.kernel(enable_backward=False)
def _refit_tree(order: wp.array2d(dtype=wp.int32), pos: wp.array2d(dtype=wp.vec3d), radius: wp.array2d(dtype=wp.float64),
                rot: wp.array2d(dtype=wp.mat33d), box: wp.array2d(dtype=wp.vec3d), tree_pos: wp.array2d(dtype=wp.vec3d),
                tree_radius: wp.array2d(dtype=wp.float64), node_pos: wp.array2d(dtype=wp.vec3d),
                node_half: wp.array2d(dtype=wp.vec3d), start: int, stride: int):
    """One world's culling tree in its fixed leaf order: each geom's bounding sphere (pos, radius) in
    that order, and each node's box (centre, half-sizes), the union of its children's, a leaf's the
    union of its geoms' world boxes: each the box of half-sizes ``box`` in the geom's frame (``rot``:
    its axes as columns) turned into the world, cut to its sphere's cube. A sphere of radius -inf is
    left out; a node that holds none has half-sizes -inf (so that a union passes over it)."""
    w = wp.tid() * stride + start
    n = order.shape[1]
    nleaf = node_half.shape[1] // 2
    inf = wp.float64(wp.inf)
    for leaf in range(nleaf):
        lo = wp.vec3d(inf, inf, inf)
        hi = -lo
        for k in range(leaf * wp.static(LEAF), wp.min((leaf + 1) * wp.static(LEAF), n)):
            g = order[w, k]
            c = pos[w, g]
            r = radius[w, g]
            tree_pos[w, k] = c
            tree_radius[w, k] = r
            if r > -inf:
                half = wp.vec3d(r, r, r)
                h = box[w, g]
                if h[0] < inf:  # a box: turned into the world (|rot| h), and no larger than the sphere
                    m = rot[w, g]
                    for i in range(3):
                        half[i] = wp.min(r, wp.abs(m[i, 0]) * h[0] + wp.abs(m[i, 1]) * h[1] + wp.abs(m[i, 2]) * h[2])
                lo = wp.min(lo, c - half)
                hi = wp.max(hi, c + half)
        node_box(node_pos, node_half, w, nleaf + leaf, lo, hi)
    for node in range(nleaf - 1, 0, -1):
        a, b = node_half[w, 2 * node], node_half[w, 2 * node + 1]
        lo = wp.min(node_pos[w, 2 * node] - a, node_pos[w, 2 * node + 1] - b)
        hi = wp.max(node_pos[w, 2 * node] + a, node_pos[w, 2 * node + 1] + b)
        node_box(node_pos, node_half, w, node, lo, hi)


@wp.func
def node_box(node_pos: wp.array2d(dtype=wp.vec3d), node_half: wp.array2d(dtype=wp.vec3d), w: int, node: int,
             lo: wp.vec3d, hi: wp.vec3d):
    """Store the box [lo, hi] as node ``node``'s centre and half-sizes, rounded outward (half-sizes -inf
    where it is empty: lo above hi)."""
    if lo[0] > hi[0]:
        node_pos[w, node] = wp.vec3d()
        node_half[w, node] = -wp.vec3d(wp.float64(wp.inf), wp.float64(wp.inf), wp.float64(wp.inf))
    else:
        c = (lo + hi) * wp.float64(0.5)
        node_pos[w, node] = c
        node_half[w, node] = wp.max(hi - c, c - lo)


_refit_buffers = threading.local()  # per thread, as the recorded launches are (kernels.launch)
REFIT_SHAPES = 16  # tree shapes whose buffers a thread keeps; the oldest is dropped


def refit_tree(order: np.ndarray, pos: np.ndarray, radius: np.ndarray, rot: np.ndarray, box: np.ndarray) -> tuple:
    """The culling tree over each world's bounded geoms in the leaf order ``order`` (W, n) of
    :func:`morton_order`: their bounding spheres, centres ``pos`` (W, n, 3) and radii (W, n) or (1, n)
    for all (-inf leaves a geom out), and the boxes that hold them, half-sizes ``box`` (n, 3) or
    (W, n, 3) in their frames (inf: none but the sphere's cube), turned by ``rot`` (W, n, 3, 3), their
    geom_xmat. Returns (tree_pos (W, n, 3) and tree_radius (W, n), the spheres in that order; node_pos
    and node_half (W, 2L, 3), the nodes' boxes in heap order: node k has children 2k and 2k + 1, leaf j
    is node L + j and holds members [j LEAF, (j+1) LEAF); half-sizes -inf: empty), fresh arrays. Each
    shape has its buffers and a launch recorded over them, so that a refit costs its copies in and out
    and the replayed launch."""
    nworld, n = order.shape
    nleaf = tree_leaves(n)
    shapes = _refit_buffers.__dict__.setdefault("shapes", {})
    kept = shapes.pop((nworld, n), None)
    if kept is None:
        cpu = wp.get_device("cpu")
        arrays = [wp.empty((nworld, n), wp.int32, device=cpu), wp.empty((nworld, n), wp.vec3d, device=cpu),
                  wp.empty((nworld, n), wp.float64, device=cpu), wp.empty((nworld, n), wp.mat33d, device=cpu),
                  wp.empty((nworld, n), wp.vec3d, device=cpu), wp.empty((nworld, n), wp.vec3d, device=cpu),
                  wp.empty((nworld, n), wp.float64, device=cpu), wp.zeros((nworld, 2 * nleaf), wp.vec3d, device=cpu),
                  wp.full((nworld, 2 * nleaf), -np.inf, wp.vec3d, device=cpu)]
        cmd = wp.launch(_refit_tree, dim=nworld, inputs=[*arrays, 0, 1], device=cpu, record_cmd=True)
        kept = cmd, [a.numpy() for a in arrays]  # each array's host view (the CPU's memory)
        if len(shapes) >= REFIT_SHAPES:
            shapes.pop(next(iter(shapes)))
    shapes[(nworld, n)] = kept  # most recent last
    cmd, (order_view, pos_view, radius_view, rot_view, box_view, *outs) = kept
    order_view[...] = order
    pos_view[...] = pos
    radius_view[...] = radius  # (1, n) broadcasts to every world
    rot_view[...] = rot
    box_view[...] = box
    cmd.launch()
    return tuple(view.copy() for view in outs)  # node 0, unused, stays as allocated: empty
