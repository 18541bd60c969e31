"""The cast kernel factory and the structs it takes.

One thread handles a tile of rays of one world (64 on the CPU, 32 on CUDA: kernels.types.tile_rows) —
consecutive ones, or a block of an image's pixels — held in lanes, so that each primitive test runs
over the whole tile at once (the loop over lanes is what the CPU vectorises; its arithmetic is kept
in scalar components where vec3 code would not vectorise).
Geoms of every type are read from one table (planes, unbounded, first; their tests and the normal go
through one function per type, :mod:`.geoms`). The bounded geoms are sorted per world along a
Morton curve (once, at the first pose) and grouped into leaves of ``LEAF``; a complete binary tree of
world boxes sits over the leaves (heap order: node k has children 2k and 2k+1; a leaf's box holds its
geoms' boxes turned into the world), refitted to each pose by :func:`.bvh.refit_tree`. A tile tests
the planes first, then walks the tree depth first, nearer child first, descending only into nodes
whose box its bounding cone may meet nearer than every lane's nearest hit so far
(:func:`cone_may_hit_aabb`); it tests each member geom of a reached leaf by its bounding sphere
(:func:`cone_may_hit`), then (a mesh, a height field, a capsule, cylinder, box or ellipsoid) by its
box in its frame (:func:`cone_may_hit_box`), and only then runs the lane test. A mesh's lane test is the second level: the tile's rays, moved into the mesh's frame (then its
triangle set's: :func:`.assets.set_frame`), walk its own BVH together (:func:`.bvh.ray_triangles_tile`);
so do a height field's over its top triangles (but a swept field's: see :mod:`.assets`), and then
only the lanes that may meet its base box or sides nearer test them. Culling is conservative — it
never drops a geom that a ray of the tile can touch — so results are identical with and without it,
and whatever pose the leaf order was made at (tested).
The hit's normal is computed once per ray, at the end.

Kernels are specialised per (precision, method, which geom types the scene has, culling, and the
opt-in per-ray body exclusion, two-state motion and test counting): code for what a scene or cast
does not use is not compiled in. Warp caches compiled kernels on disk.
"""

import functools
import typing
from typing import Any, NamedTuple

import warp as wp

from .assets import assets_struct
from .bvh import triangles_tile
from .effects import Status, draw_key, effects_func, params_struct
from .geoms import METHODS, NORMALS, RAYS, hfield_base, hfield_pad, hfield_surface, hfield_top_box, \
    hfield_walls_near, ray_sphere_gap
from .primitives import added, larger, roundoff, smaller, slab_entry, slab_inverse, within_rbound
from .types import GEOM_BOX, GEOM_CAPSULE, GEOM_CYLINDER, GEOM_ELLIPSOID, GEOM_HFIELD, GEOM_MESH, GEOM_SPHERE, \
    GEOM_TYPES, LANE_GROUP, LEAF, MJ_MINVAL, PRECISIONS, TILE_COLS, TILE_ROWS_CPU


# Culling slack: reach is widened by this fraction of the distance and radii grown by this factor,
# far beyond the rounding of the cone test, so a geom that can be hit is never culled.
CULL_SLACK = 1e-4
CULL_GROW = 1.0 + 1e-4


@wp.func
def turned(frame: Any, x: Any, y: Any, z: Any):
    """``frame * (x, y, z)`` in scalar components (vec3 code would not vectorise in a lane loop)."""
    return (frame[0, 0] * x + frame[0, 1] * y + frame[0, 2] * z, frame[1, 0] * x + frame[1, 1] * y + frame[1, 2] * z,
            frame[2, 0] * x + frame[2, 1] * y + frame[2, 2] * z)


@wp.func
def turned_unit(frame: Any, x: Any, y: Any, z: Any):
    """``frame * (x, y, z)`` made unit, and its length: (ux, uy, uz, length), in scalar components."""
    rx, ry, rz = turned(frame, x, y, z)
    n = wp.sqrt(rx * rx + ry * ry + rz * rz)
    return rx / n, ry / n, rz / n, n


@wp.func
def cone_may_hit(axis: Any, cos_b: Any, sin_b: Any, oc: Any, rho: Any, far: Any, c: Any, r: Any) -> bool:
    """Can a ray from within rho of oc, within angle b of axis, touch the sphere (c, r) nearer than far?

    Such a ray, moved to start at oc, touches the sphere (c, r + rho); that sphere must then reach
    the cone (apex oc, axis, half-angle b): its centre lies within r + rho of the cone's surface.
    False for a non-finite sphere (a diverged pose): such a geom is never hit, as in mj_ray."""
    zero = type(r)(0.0)
    grow = type(r)(CULL_GROW)
    d = c - oc
    p = wp.dot(d, axis)  # along the axis
    q = wp.length(d - p * axis)  # from the axis (from the vector: no cancellation)
    reach = (r + rho) * grow + type(r)(CULL_SLACK) * (wp.abs(p) + q)
    if not (wp.max(wp.abs(p), q) - reach <= far * grow):  # beyond every lane's nearest hit so far
        return False
    if cos_b <= zero:  # a cone wider than a half-space: no culling
        return True
    if p * cos_b + q * sin_b >= zero:  # nearest point of the cone is on its side
        return q * cos_b - p * sin_b <= reach
    return p * p + q * q <= reach * reach  # nearest point is the apex


@wp.func
def cone_may_hit_box(axis: Any, cos_b: Any, sin_b: Any, oc: Any, rho: Any, far: Any, pos: Any, rot: Any, lower: Any,
                     upper: Any) -> bool:
    """Can a ray from within rho of oc, within angle b of axis, meet the box [lower, upper] of the frame
    (pos, rot: its rows the frame's axes in the world) nearer than far? (:func:`cone_may_hit_aabb`
    in that frame.)"""
    half = (upper - lower) * type(rho)(0.5)
    return cone_may_hit_aabb(rot * (oc - pos) - (lower + half), slab_inverse(rot * axis), cos_b, sin_b, rho, far, half)


@wp.func
def cone_may_hit_aabb(o: Any, inv: Any, cos_b: Any, sin_b: Any, rho: Any, far: Any, half: Any) -> bool:
    """Can a ray from within rho of o, within angle b of the unit axis u (``inv``: its
    :func:`.primitives.slab_inverse`), meet the box of half-sizes ``half`` about the origin (of its
    frame's axes) nearer than far?

    A point of such a ray at distance s along it lies within rho + s sin(b) of the axis line, at
    (s cos(b) - rho) or more along it; in the box, s is at most S = rho + |o| + the box's reach r,
    taken as rho + sqrt(2 (|o|^2 + r^2)) (one square root). So the axis line meets the box grown by
    rho + S sin(b), between -rho and far + rho along it. Grown as cone_may_hit grows its spheres, so
    a box that can be hit is never culled; the box's inputs hold no NaN (see
    :func:`.primitives.smaller`)."""
    zero = type(rho)(0.0)
    if cos_b <= zero:  # a cone wider than a half-space: no culling
        return True
    s = rho + wp.sqrt(type(rho)(2.0) * (wp.dot(o, o) + wp.dot(half, half)))
    grow = (rho + s * sin_b) * type(rho)(CULL_GROW) + type(rho)(CULL_SLACK) * s
    x0 = (-half[0] - grow - o[0]) * inv[0]
    x1 = (half[0] + grow - o[0]) * inv[0]
    y0 = (-half[1] - grow - o[1]) * inv[1]
    y1 = (half[1] + grow - o[1]) * inv[1]
    z0 = (-half[2] - grow - o[2]) * inv[2]
    z1 = (half[2] + grow - o[2]) * inv[2]
    last = (far + rho) * type(rho)(CULL_GROW) + grow  # the farthest along the axis that can matter
    enter = larger(larger(smaller(x0, x1), smaller(y0, y1)), larger(smaller(z0, z1), -(rho + grow)))
    leave = smaller(smaller(larger(x0, x1), larger(y0, y1)), smaller(larger(z0, z1), last))
    return enter <= leave


@functools.cache
def lanes_fold(nlane: int, scalar: type, op: wp.Function) -> wp.Function:
    """A @wp.func folding a vector of ``nlane`` ``scalar`` lanes by ``op`` (one of
    :func:`.primitives.larger`, ``smaller``, ``added``: the lanes hold no NaN, or a sum carries it): in
    LANE_GROUP running partials, whose loop vectorises, and then across them — a chain of nlane /
    LANE_GROUP + LANE_GROUP steps where a fold in lane order takes nlane (and ordered float code
    does not vectorise)."""
    lanes = wp.types.vector(nlane, scalar)
    group = wp.types.vector(LANE_GROUP, scalar)

    @wp.func
    def fold(x: lanes) -> scalar:
        part = group()
        for c in range(wp.static(LANE_GROUP)):
            part[c] = x[c]
        for g in range(1, wp.static(nlane // LANE_GROUP)):
            for c in range(wp.static(LANE_GROUP)):
                part[c] = wp.static(op)(part[c], x[g * wp.static(LANE_GROUP) + c])
        folded = part[0]
        for c in range(1, wp.static(LANE_GROUP)):
            folded = wp.static(op)(folded, part[c])
        return folded

    return fold


BOXED = (GEOM_CAPSULE, GEOM_CYLINDER, GEOM_BOX, GEOM_ELLIPSOID)  # primitives a box bounds tighter than a sphere


@wp.func
def primitive_box(gt: int, size: Any):
    """(whether geom type gt is one of BOXED, the half-sizes of the box about its origin in its frame
    that holds it)."""
    if gt == GEOM_CAPSULE:
        return True, type(size)(size[0], size[0], size[1] + size[0])
    if gt == GEOM_CYLINDER:
        return True, type(size)(size[0], size[0], size[1])
    return gt == GEOM_BOX or gt == GEOM_ELLIPSOID, size


def _dispatch(funcs: dict, types: tuple):
    """One @wp.func ``f(gt, *args)`` that calls ``funcs[gt](*args)`` for geom type gt of ``types`` (the
    types present; each function takes the same nine arguments): code for other types is not
    compiled in, and a single type needs no test."""
    head = funcs[types[0]]
    if len(types) == 1:
        @wp.func
        def only(gt: int, a0: typing.Any, a1: typing.Any, a2: typing.Any, a3: typing.Any, a4: typing.Any,
                 a5: typing.Any, a6: typing.Any, a7: typing.Any, a8: typing.Any):
            return wp.static(head)(a0, a1, a2, a3, a4, a5, a6, a7, a8)
        return only

    tail = _dispatch(funcs, types[1:])
    first = types[0]

    @wp.func
    def either(gt: int, a0: typing.Any, a1: typing.Any, a2: typing.Any, a3: typing.Any, a4: typing.Any,
               a5: typing.Any, a6: typing.Any, a7: typing.Any, a8: typing.Any):
        if gt == wp.static(first):
            return wp.static(head)(a0, a1, a2, a3, a4, a5, a6, a7, a8)
        return wp.static(tail)(gt, a0, a1, a2, a3, a4, a5, a6, a7, a8)
    return either


class CastStructs(NamedTuple):
    """The cast kernel's argument structs in one precision (see :func:`cast_structs`)."""

    Model: type
    Data: type
    Rays: type
    Readout: type
    Out: type


@functools.cache
def cast_structs(precision: str) -> CastStructs:
    """The structs the cast kernel takes, in one precision, named like the MuJoCo fields they carry.
    Table order is the scene's: planes first, then the bounded geoms. Positions are in the world frame
    recentred on each world's reference point (on the host, in float64), so that float32 error grows
    with the distance from the rays, not from the world's origin."""
    scalar = PRECISIONS[precision][0]
    vec3, mat33, quat = wp.types.vector(3, scalar), wp.types.matrix((3, 3), scalar), wp.types.quaternion(scalar)
    Params = params_struct(precision)

    @wp.struct
    class Model:
        """The geoms a scene casts against, as the model has them now."""

        nplane: int
        geom_type: wp.array(dtype=wp.int32)
        geom_id: wp.array(dtype=wp.int32)  # per table index: the model's geom id
        geom_table: wp.array(dtype=wp.int32)  # per model geom id: its table index
        geom_bodyid: wp.array(dtype=wp.int32)
        geom_dataid: wp.array(dtype=wp.int32)  # triangle set of a mesh or height field, else -1
        geom_size: wp.array(dtype=vec3)
        geom_rbound: wp.array(dtype=scalar)  # >= 0 where mj_ray's bounding-sphere test can clip the geom, else -1
        assets: assets_struct(scalar)

    @wp.struct
    class Data:
        """The geoms' poses per (world, table index), about the world's reference point, and the culling
        tree over the bounded ones."""

        geom_xpos: wp.array2d(dtype=vec3)
        geom_rot: wp.array2d(dtype=mat33)  # rows: local x, y, z axes in the world frame (geom_xmat transposed)
        geom_xpos_end: wp.array2d(dtype=vec3)  # with two states (moving): the second
        geom_xquat: wp.array2d(dtype=quat)  # ... orientations at the first state
        geom_xquat_end: wp.array2d(dtype=quat)  # ... and at the second
        tree_geom: wp.array2d(dtype=wp.int32)  # (world, k): the bounded geoms' table indices in tree order
        tree_pos: wp.array2d(dtype=vec3)  # (world, k): their bounding spheres
        tree_radius: wp.array2d(dtype=scalar)
        node_pos: wp.array2d(dtype=vec3)  # (world, node): the tree's boxes, heap order: centres
        node_half: wp.array2d(dtype=vec3)  # ... and half-sizes, < 0: an empty node

    @wp.struct
    class Rays:
        """One cast's rays: ray i of world w starts at ``pnt[w pnt_wstride + i pnt_nstride]`` (about the
        world's reference point) and runs along ``xmat[w xmat_wstride] vec[w vec_wstride + i]``."""

        pnt: wp.array(dtype=vec3)
        pnt_wstride: int
        pnt_nstride: int
        vec: wp.array(dtype=vec3)
        vec_wstride: int
        xmat: wp.array(dtype=mat33)  # a sensor's frame (its xmat), per world
        xmat_wstride: int
        bodyexclude: wp.array(dtype=wp.int32)  # with exclude_per_ray: the body each ray skips, -1 none
        time: wp.array(dtype=scalar)  # with moving: each ray's time between the states, in [0, 1]
        geom_gap: wp.array2d(dtype=scalar)  # with sphere_gap: (world, table index) |centre| - radius, float64 on the host
        nray: int
        image_width: int  # > 0: the rays are an image's pixels, row-major, tiled in blocks; 0: in runs
        ntile: int  # tiles per world: tile_count(1, nray, image_width, rows)
        seg_tile: wp.array(dtype=wp.int32)  # with segmented: each world's first tile, and the total last
        seg_ray: wp.array(dtype=wp.int32)  # ... its first ray, and the total last
        seg_width: wp.array(dtype=wp.int32)  # ... its image width (0: runs)

    @wp.struct
    class Readout:
        """With effects: a sensor's effects, applied to each ray as it is written."""

        params: Params
        world: wp.array(dtype=wp.int32)  # the key's world index of each world
        geom_reflectivity: wp.array(dtype=scalar)  # per model geom (Intensity); segmented: a row per world
        frame: int  # the key's frame counter
        seg_params: wp.array(dtype=Params)  # with segmented: each world's parameters instead of params
        seg_frame: wp.array(dtype=wp.int32)  # ... and frame counter instead of frame

    @wp.struct
    class Out:
        """Per ray (world-major): distance in units of |vec| (with effects, the range), geom id, normal."""

        dist: wp.array(dtype=scalar)
        geomid: wp.array(dtype=wp.int32)
        normal: wp.array(dtype=vec3)
        bad_ray: wp.array(dtype=wp.int32)  # set to 1 if a ray has a zero or non-finite vec
        tests: wp.array(dtype=wp.int32)  # with count_tests: ray-geom tests per tile
        status: wp.array(dtype=wp.uint8)  # with effects
        intensity: wp.array(dtype=scalar)  # with effects that include Intensity

    return CastStructs(Model, Data, Rays, Readout, Out)


@functools.cache
def ray_kernel(precision: str, types: tuple, method: str = "stable", cull: bool = True, count_tests: bool = False,
               exclude_per_ray: bool = False, moving: bool = False, clipped: bool = False,
               sphere_gap: bool = False, effects: tuple | None = None, segmented: bool = False,
               rows: int = TILE_ROWS_CPU) -> wp.Kernel:
    """The ray-cast kernel ``cast(model, data, rays, readout, out, start)`` (structs of
    :func:`cast_structs`) for one scene shape (see module docstring): ``types`` are the geom types
    present (sorted); ``method`` names the ray functions' replacements in :data:`.geoms.METHODS`
    (``"stable"``: none). ``cull=False`` tests every geom (the reference for the culling);
    ``count_tests=True`` also writes the number of ray-geom tests each tile ran into
    ``out.tests[tile]`` (for the benchmark); ``exclude_per_ray=True`` skips, for each ray, the geoms of
    the body ``rays.bodyexclude[ray]`` (as mj_ray's bodyexclude, one per ray); ``moving=True`` poses
    every geom, for each ray, at its own time ``rays.time[ray]`` in [0, 1] between two states:
    positions interpolated linearly, orientations by slerp; ``clipped=True`` applies mj_ray's
    bounding-sphere test to the geoms with ``geom_rbound >= 0`` (geoms that outgrew their geom_rbound
    at run time); ``sphere_gap=True`` casts spheres with their float64 gap to the surface from the
    host (``rays.geom_gap``), for scenes with a sphere huge next to its distance from the rays;
    ``effects`` (the flags of :func:`.effects.effects_func`) applies a sensor's per-ray
    effects to each ray as it is written: ``dist`` then holds the range, ``status`` and ``intensity``
    are written too, and ``geomid`` / ``normal`` read -1 / zeros where the status is not a hit (as the
    effects kernel would after the cast, without a second pass); ``segmented=True`` casts worlds that
    each have rays of their own (a model's sensors cast in one launch, each a world of its own
    recentred geometry):
    world w's tiles start at ``seg_tile[w]``, its rays at ``seg_ray[w]`` (in ``vec``, ``bodyexclude``
    and the outputs), its image width is ``seg_width[w]`` and, with ``effects`` (the frames' effects
    together), its effects' parameters and frame counter are ``seg_params[w]`` and ``seg_frame[w]``
    (``mask`` 0: none); ``rows``: a tile's rows (kernels.types.tile_rows), TILE_COLS times as many lanes."""
    scalar = PRECISIONS[precision][0]
    nlane = TILE_COLS * rows
    fused_setup = precision == "float64"  # see the setup loop
    vec3 = wp.types.vector(3, scalar)
    S = cast_structs(precision)
    apply_effects = effects_func(precision, *(effects or (False,) * 7), masked=segmented)
    fx_intensity = bool(effects and effects[5])
    hit = wp.uint8(int(Status.HIT))
    rays = dict(RAYS)
    if method != "stable":
        rays.update(METHODS[method])
    elif sphere_gap:
        rays[GEOM_SPHERE] = ray_sphere_gap
    # meshes (and height fields, but swept ones) walk their BVH as a tile, outside the lane loop: meshes
    # are kept out of its dispatch, whose other branches then vectorise
    ray_geom = _dispatch(rays, tuple(t for t in types if t != GEOM_MESH) or types)
    walks = GEOM_MESH in types or GEOM_HFIELD in types
    geom_normal = _dispatch(NORMALS, types)
    has_bounded = any(GEOM_TYPES[t].bounded for t in types)
    boxed = any(t in BOXED for t in types)
    has_parts = any(t in (GEOM_CYLINDER, GEOM_BOX, GEOM_MESH, GEOM_HFIELD) for t in types)  # normals need the part
    lanes = wp.types.vector(nlane, scalar)
    lanes_int = wp.types.vector(nlane, wp.int32)
    ray_triangles_tile = triangles_tile(nlane)
    stack_t = wp.types.vector(32, wp.int32)  # deeper than any tree of int32-indexed leaves
    zero, one, inf = scalar(0.0), scalar(1.0), scalar(wp.inf)
    inv_tile = scalar(1.0 / nlane)
    minval = scalar(MJ_MINVAL)
    lanes_max, lanes_min, lanes_sum = (lanes_fold(nlane, scalar, op) for op in (larger, smaller, added))

    @wp.func
    def tile_block(tile: int, nray: int, image_width: int) -> wp.vec4i:
        """Where an image's tile lies, worked out once per tile: (first row, first column, last row, last
        column) of its block of pixels."""
        across = (image_width + wp.static(TILE_COLS - 1)) // wp.static(TILE_COLS)
        ty = tile // across
        return wp.vec4i(ty * wp.static(rows), (tile - ty * across) * wp.static(TILE_COLS), nray // image_width - 1,
                        image_width - 1)

    @wp.func
    def lane_ray(tile: int, block: wp.vec4i, l: int, nray: int, image_width: int) -> int:
        """The ray of lane l of a tile (an image's tile: ``block`` of :func:`tile_block`); lanes past the
        last ray (or the image's edge) repeat a ray inside."""
        if image_width > 0:
            return (wp.min(block[0] + l // wp.static(TILE_COLS), block[2]) * image_width
                    + wp.min(block[1] + l % wp.static(TILE_COLS), block[3]))
        return wp.min(tile * wp.static(nlane) + l, nray - 1)

    @wp.func
    def walks_tile(gt: int, data_id: int, assets: Any) -> bool:
        """Does a geom of type gt (triangle set data_id) walk its BVH as a tile: a mesh, or a height field
        that is not swept (see :mod:`.assets`)?"""
        if wp.static(GEOM_MESH in types):
            if gt == GEOM_MESH:
                return True
        if wp.static(GEOM_HFIELD in types):
            if gt == GEOM_HFIELD:
                return assets.hfield_swept[data_id] == 0
        return False

    @wp.func
    def geom_box(gt: int, size: vec3, data_id: int, assets: Any):
        """(has, flat, lower, upper): the box in the geom's frame that a tile's cone is tested against
        before its lanes are (has: where one bounds the geom tighter than its sphere). A mesh's is
        mj_ray's pre-test box, half-sizes geom_size (flat: one of them is not positive, and the mesh is
        never hit); a height field's (cast by its BVH) its base and top boxes, padded as its BVH's
        boxes are; a capsule's, cylinder's, box's or ellipsoid's the box that holds it."""
        if wp.static(GEOM_MESH in types):
            if gt == GEOM_MESH:
                return True, size[0] <= zero or size[1] <= zero or size[2] <= zero, -size, size
        if wp.static(GEOM_HFIELD in types):  # (only here: in every mesh kernel it cost ALOHA 1.07x)
            if gt == GEOM_HFIELD:
                hs = assets.hfield_size[data_id]
                pad = vec3(hfield_pad(hs))
                return (assets.hfield_swept[data_id] == 0, False, vec3(-hs[0], -hs[1], -hs[3]) - pad,
                        vec3(hs[0], hs[1], hs[2]) + pad)
        has, half = primitive_box(gt, size)
        return has, False, -half, half

    @wp.func
    def pose_at(data: S.Data, w: int, j: int, tau: scalar):
        """Geom j's pose at time tau between the two states: (centre, rows = local axes)."""
        p = data.geom_xpos[w, j]
        q = wp.quat_slerp(data.geom_xquat[w, j], data.geom_xquat_end[w, j], tau)
        return p + tau * (data.geom_xpos_end[w, j] - p), wp.transpose(wp.quat_to_matrix(q))

    @wp.func
    def settle(t: scalar, part: int, o: vec3, u: vec3, p: vec3, cut: scalar, skip: int, body: int, g: int,
               best: scalar, best_geom: int, best_part: int):
        """A lane's nearest hit after geom g's answer (t, part): mj_ray's bounding-sphere pre-test where a
        size changed at run time (see scene.py), the per-ray excluded body, and mj_ray's tie rule (the
        lowest geom id)."""
        if wp.static(clipped):
            if cut >= zero:
                t = wp.where(within_rbound(o, u, p, cut), t, inf)
        if wp.static(exclude_per_ray):
            t = wp.where(skip == body, inf, t)
        better = wp.where(t == best, g < best_geom, t < best)
        if wp.static(not has_parts):
            part = best_part
        return wp.where(better, t, best), wp.where(better, g, best_geom), wp.where(better, part, best_part)

    # max_unroll 1: the lane loops stay loops, which the CPU compiler vectorises; fuse_fp off: no FMA
    # contraction on CUDA either, so CPU and GPU round alike
    @wp.kernel(module="unique", enable_backward=False, module_options={"max_unroll": 1, "fuse_fp": False})
    def cast(model: S.Model, data: S.Data, rays: S.Rays, readout: S.Readout, out: S.Out,
             start: int):  # this launch's first tile (see launch_sliced)
        tile_id = wp.tid() + start
        if wp.static(segmented):
            w = int(0)
            while rays.seg_tile[w + 1] <= tile_id:
                w += 1
            tile = tile_id - rays.seg_tile[w]  # within the world
            first_ray = rays.seg_ray[w]  # the world's first ray in vec, bodyexclude and the outputs
            world_nray = rays.seg_ray[w + 1] - first_ray
            width = rays.seg_width[w]
            first_vec = first_ray
            first_body = first_ray
        else:
            w = tile_id // rays.ntile
            tile = tile_id - w * rays.ntile  # within the world
            first_ray = w * rays.nray
            world_nray = rays.nray
            width = rays.image_width
            first_vec = w * rays.vec_wstride
            first_body = int(0)  # shared by the worlds
        assets = model.assets
        ox = lanes()
        oy = lanes()
        oz = lanes()
        ux = lanes()
        uy = lanes()
        uz = lanes()
        length = lanes()
        best = lanes()
        best_geom = lanes_int()  # model geom id (ties go to the lowest)
        best_part = lanes_int()  # which face, cap or triangle (types with parts only)
        skip_body = lanes_int()
        tau = lanes()
        frame = rays.xmat[w * rays.xmat_wstride]
        block = wp.vec4i()
        if width > 0:
            block = tile_block(tile, world_nray, width)
        origin = rays.pnt[w * rays.pnt_wstride]  # the first ray's, and every ray's where pnt_nstride is 0
        per_ray_origin = rays.pnt_nstride != 0
        axis = vec3()
        length_sum = zero
        length_min = inf
        for l in range(nlane):
            best[l] = inf
            best_geom[l] = -1
        for l in range(nlane):
            i = lane_ray(tile, block, l, world_nray, width)
            o = origin
            if per_ray_origin:
                o = rays.pnt[w * rays.pnt_wstride + i * rays.pnt_nstride]
            v = rays.vec[first_vec + i]
            ox[l] = o[0]
            oy[l] = o[1]
            oz[l] = o[2]
            if wp.static(exclude_per_ray):
                skip_body[l] = rays.bodyexclude[first_body + i]
            if wp.static(moving):
                tau[l] = rays.time[i]
            if wp.static(fused_setup):  # float64: turned and made unit here (a loop of its own measured slower)
                x, y, z, n = turned_unit(frame, v[0], v[1], v[2])
                ux[l] = x
                uy[l] = y
                uz[l] = z
                length[l] = n
                length_sum += n
                length_min = wp.min(length_min, n)
                axis += vec3(x, y, z)
            else:  # float32: only the loads (gathers) here, so that the arithmetic below vectorises
                ux[l] = v[0]
                uy[l] = v[1]
                uz[l] = v[2]
        if wp.static(not fused_setup):
            for l in range(nlane):
                x, y, z, n = turned_unit(frame, ux[l], uy[l], uz[l])
                ux[l] = x
                uy[l] = y
                uz[l] = z
                length[l] = n
            axis = vec3(lanes_sum(ux), lanes_sum(uy), lanes_sum(uz))
            length_sum = lanes_sum(length)
            length_min = lanes_min(length)
        # length_sum is inf or NaN if any |vec| is (a NaN passes through a sum, not always through a min)
        if not (length_sum < inf) or length_min < minval:  # mj_ray needs |vec| >= mjMINVAL
            out.bad_ray[0] = 1
        nbounded = data.tree_geom.shape[1]
        nplane = model.nplane

        if wp.static(cull and has_bounded):
            # the tile's bounding cone: apex ball (oc, rho), axis, half-angle b
            oc = vec3(lanes_sum(ox), lanes_sum(oy), lanes_sum(oz)) * inv_tile
            axis_len = wp.length(axis)
            axis = wp.where(axis_len > zero, axis / axis_len, vec3(one, zero, zero))
            cos_b = wp.where(axis_len > zero, one, -one)
            apart = lanes()  # each lane's distance from oc and cosine to the axis, in a loop that vectorises
            cosine = lanes()
            for l in range(nlane):
                apart[l] = wp.length(vec3(ox[l], oy[l], oz[l]) - oc)
                cosine[l] = ux[l] * axis[0] + uy[l] * axis[1] + uz[l] * axis[2]
            rho = lanes_max(apart)
            cos_b = wp.min(cos_b, lanes_min(cosine))
            sin_b = wp.sqrt(wp.max(one - cos_b * cos_b, zero))
            inv_axis = slab_inverse(axis)
            nleaf = data.node_half.shape[1] // 2
            far = inf
        ntest = int(0)
        stack = stack_t()  # nodes still to visit: depth first, nearer child first
        depth = int(0)
        # node -1: the planes (unbounded, tested first so that they prune); then the tree from its root
        # (node 1), or without culling every bounded geom at once; 0: done
        node = wp.where(nplane > 0, -1, wp.where(nbounded > 0, 1, 0))
        while node != 0:
            first = int(0)
            last = nplane
            if node > 0:
                first = 0
                last = nbounded
                if wp.static(cull and has_bounded):
                    half = data.node_half[w, node]
                    visit = half[0] >= zero
                    if visit:
                        visit = cone_may_hit_aabb(oc - data.node_pos[w, node], inv_axis, cos_b, sin_b, rho, far, half)
                    if visit and node < nleaf:
                        near = 2 * node
                        if wp.dot(data.node_pos[w, near + 1] - data.node_pos[w, near], axis) < zero:
                            near += 1
                        stack[depth] = near ^ 1  # its sibling, for later
                        depth += 1
                        node = near
                        continue
                    first = wp.where(visit, (node - nleaf) * LEAF, 0)  # a leaf: its geoms
                    last = wp.where(visit, wp.min(first + LEAF, nbounded), 0)
            for k in range(first, last):
                j = k
                if node > 0:
                    # the geom's bounding sphere, in tree order (a moving geom's path stays inside it)
                    if wp.static(cull and has_bounded):
                        if not cone_may_hit(axis, cos_b, sin_b, oc, rho, far, data.tree_pos[w, k], data.tree_radius[w, k]):
                            continue
                    j = data.tree_geom[w, k]
                p = data.geom_xpos[w, j]
                gt = model.geom_type[j]
                g = model.geom_id[j]
                size = model.geom_size[j]
                if wp.static(sphere_gap and GEOM_SPHERE in types):
                    if gt == GEOM_SPHERE:  # a sphere's unused size[1] carries its gap (geoms.ray_sphere_gap)
                        size = vec3(size[0], rays.geom_gap[w, j], zero)
                data_id = model.geom_dataid[j]
                body = int(-2)
                if wp.static(exclude_per_ray):
                    body = model.geom_bodyid[j]
                r = data.geom_rot[w, j]
                cut = model.geom_rbound[j]
                if wp.static(walks or boxed):
                    has_box, flat, box_lo, box_hi = geom_box(gt, size, data_id, assets)
                    # the tile's cone against the box first (a moving geom's box moves per lane)
                    if wp.static(cull and not moving):
                        if has_box and node > 0 and (flat or not cone_may_hit_box(axis, cos_b, sin_b, oc, rho, far, p, r,
                                                                                  box_lo, box_hi)):
                            continue
                else:  # (Warp compiles the walk below even where it is never taken: it reads these)
                    flat, box_lo, box_hi = False, size, size
                if wp.static(count_tests):
                    ntest += nlane
                if wp.static(walks) and walks_tile(gt, data_id, assets):
                    # the tile's rays in the mesh's (or height field's) frame walk its BVH together; the lanes
                    # test the box first (a mesh's: mj_ray's pre-test, see geom_box)
                    if wp.static(GEOM_HFIELD in types):
                        field = gt == GEOM_HFIELD
                        hs = assets.hfield_size[data_id]
                    lx = lanes()
                    ly = lanes()
                    lz = lanes()
                    lux = lanes()
                    luy = lanes()
                    luz = lanes()
                    limit = lanes()
                    reached = int(0)
                    q = assets.set_rot[data_id]
                    for l in range(nlane):
                        if wp.static(moving):
                            p, r = pose_at(data, w, j, tau[l])
                        x, y, z = turned(r, ox[l] - p[0], oy[l] - p[1], oz[l] - p[2])
                        a, b, c = turned(r, ux[l], uy[l], uz[l])
                        # mj_ray's pre-test: a ray that misses the box of half-sizes geom_size (a flat one
                        # holds no mesh) misses the mesh, though a vertex may stand out of it by a rounding
                        entry = slab_entry(vec3(x, y, z), slab_inverse(vec3(a, b, c)), box_lo, box_hi)
                        limit[l] = wp.where(entry < inf and not flat, best[l], -inf)
                        reached += wp.where(entry <= best[l] and not flat, 1, 0)
                        # then into the frame of the set's triangles (assets.set_frame)
                        x, y, z = turned(q, x, y, z)
                        a, b, c = turned(q, a, b, c)
                        lx[l] = x
                        ly[l] = y
                        lz[l] = z
                        lux[l] = a
                        luy[l] = b
                        luz[l] = c
                    if reached == 0:  # no ray of the tile meets the box nearer than its nearest hit
                        continue
                    mesh_t, mesh_face = ray_triangles_tile(lx, ly, lz, lux, luy, luz, limit, data_id, assets)
                    if wp.static(GEOM_HFIELD in types):
                        if field:  # the triangles' answer with the base box and the top box's sides, per lane
                            walls = lanes_int()  # the lanes that may meet them nearer, in a loop that vectorises
                            for l in range(nlane):
                                walls[l] = wp.where(hfield_walls_near(vec3(lx[l], ly[l], lz[l]), vec3(lux[l], luy[l], luz[l]),
                                                                      hs, roundoff(length[l]), wp.min(mesh_t[l], best[l])), 1, 0)
                            for l in range(nlane):
                                if walls[l] == 0:
                                    continue
                                lo = vec3(lx[l], ly[l], lz[l])
                                lu = vec3(lux[l], luy[l], luz[l])
                                slack = roundoff(length[l])
                                bt, bp = hfield_base(lo, lu, length[l], hs, slack)
                                sides, t_top, leave = hfield_top_box(lo, lu, length[l], hs, slack)
                                bt, bp = hfield_surface(lo, lu, hs, slack, sides, bt, bp, mesh_t[l], mesh_face[l], data_id,
                                                        assets)
                                mesh_t[l] = bt
                                mesh_face[l] = bp
                    for l in range(nlane):
                        if wp.static(moving and clipped):  # settle reads the pose only for mj_ray's rbound test
                            p, r = pose_at(data, w, j, tau[l])
                        bt, bg, bp = settle(mesh_t[l], mesh_face[l], vec3(ox[l], oy[l], oz[l]), vec3(ux[l], uy[l], uz[l]),
                                            p, cut, skip_body[l], body, g, best[l], best_geom[l], best_part[l])
                        best[l] = bt
                        best_geom[l] = bg
                        best_part[l] = bp
                    continue
                # the answers go to new lanes: stored back over the lanes they select from, they were
                # compiled to masked stores, which cost sphere frames a few percent here
                new_best = lanes()
                new_geom = lanes_int()
                new_part = lanes_int()
                for l in range(nlane):
                    if wp.static(moving):  # this ray's geom pose
                        p, r = pose_at(data, w, j, tau[l])
                    t, part = ray_geom(gt, vec3(ox[l], oy[l], oz[l]), vec3(ux[l], uy[l], uz[l]), length[l], best[l],
                                       p, r, size, data_id, assets)
                    bt, bg, bp = settle(t, part, vec3(ox[l], oy[l], oz[l]), vec3(ux[l], uy[l], uz[l]), p, cut,
                                        skip_body[l], body, g, best[l], best_geom[l], best_part[l])
                    new_best[l] = bt
                    new_geom[l] = bg
                    new_part[l] = bp
                best = new_best
                best_geom = new_geom
                best_part = new_part
            if wp.static(cull and has_bounded):
                if last > first:
                    far = lanes_max(best)
            if node == -1:
                node = wp.where(nbounded > 0, 1, 0)
            elif wp.static(cull and has_bounded) and depth > 0:
                depth -= 1
                node = stack[depth]
            else:
                node = 0

        if wp.static(count_tests):
            out.tests[tile_id] = ntest
        if wp.static(effects is None or not segmented):
            top_geom = int(-1)
            for l in range(nlane):
                top_geom = wp.max(top_geom, best_geom[l])
            if top_geom < 0:  # no lane hit: the host wrote what misses read
                return

        if wp.static(effects is not None):
            world_key = int(0)
            refl_first = int(0)
            fxp = readout.params
            if wp.static(segmented):
                fxp = readout.seg_params[w]
                refl_first = w * (readout.geom_reflectivity.shape[0] // rays.seg_width.shape[0])  # each world's row
                world_key = draw_key(fxp.seed, readout.world[w], readout.seg_frame[w])
            else:
                world_key = draw_key(fxp.seed, readout.world[w], readout.frame)
        # Lanes past the last ray (or an image's edge) repeat a ray of their own tile: writing them too
        # stores the same values at the same place, from the same thread.
        for l in range(nlane):
            g = best_geom[l]
            if wp.static(effects is None or not segmented):
                if g < 0:  # a miss keeps what the host wrote (casting.launch): cheaper than storing it here
                    continue
            i = lane_ray(tile, block, l, world_nray, width)
            k = first_ray + i
            nrm = vec3()
            d = scalar(-1.0)
            if g >= 0:
                j = model.geom_table[g]
                p = data.geom_xpos[w, j]
                r = data.geom_rot[w, j]
                if wp.static(moving):
                    p, r = pose_at(data, w, j, tau[l])
                nrm = geom_normal(model.geom_type[j], vec3(ox[l], oy[l], oz[l]), vec3(ux[l], uy[l], uz[l]), best[l], p,
                                  r, model.geom_size[j], best_part[l], model.geom_dataid[j], assets)
                d = best[l] / length[l]
            if wp.static(effects is not None):
                applies = True
                if wp.static(segmented):
                    applies = fxp.mask != 0  # a segment without effects keeps its bare cast
                if applies:
                    u = vec3()
                    if wp.static(fx_intensity):  # as the effects kernel turns it (not normalised again)
                        u = frame * rays.vec[first_vec + i]
                    d, st, value = apply_effects(fxp, d, g, nrm, u, world_key, i, readout.geom_reflectivity, refl_first)
                    out.status[k] = st
                    if st != hit:
                        g = -1
                        nrm = vec3()
                    if wp.static(fx_intensity):
                        out.intensity[k] = value
            out.dist[k] = d
            out.geomid[k] = g
            out.normal[k] = nrm

    return cast


def tile_count(nworld: int, nray: int, image_width: int, rows: int) -> int:
    """Tiles of a launch of tiles of ``rows`` rows (kernels.types.tile_rows): runs of TILE_COLS x rows
    rays, or with ``image_width`` blocks of an image's pixels."""
    if image_width:
        return nworld * -(-image_width // TILE_COLS) * -(-(nray // image_width) // rows)
    return nworld * -(-nray // (TILE_COLS * rows))
