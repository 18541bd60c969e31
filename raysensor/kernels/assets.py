"""Mesh and height-field assets, in their geom's frame, built on the host: a mesh's triangles with a
BVH, a height field's samples with each cell's lowest and highest sample, and the ``Assets`` struct
that carries them to the kernel (walked by :mod:`.bvh`).

One set per mesh asset (shared by every geom that uses it) and one per height field, built on first
use. MuJoCo keeps a mesh geom's vertices in the geom's own frame (recentred at compile time), so rays
are moved into that frame and the set is never refitted as the geom moves. A height field's set is
its top surface, two triangles per cell as mj_ray splits them, under a BVH (the meshes' surface-area
build, or for a large or edited field one that follows its grid: :func:`grid_bvh`,
SAH_FIELD_TRIANGLES); its base box and sides are analytic (:func:`.geoms.ray_hfield`). A field with a
sample outside [0, 1] (set at run time: MuJoCo's compiler keeps them in [0, 1]) is swept instead, cell
by cell (:func:`.bvh.hfield_cells`), which tests only the cells mj_ray tests. A height field whose
samples or size the user changes at run time is rebuilt on the next update.
"""

import functools

import mujoco
import numpy as np
import warp as wp

from .bvh import spread_bits
from .primitives import BOX_PAD
from .types import BVH_DEPTH, GEOM_HFIELD, GEOM_MESH, HFIELD_BLOCK, LEAF_TRIANGLES

BINS = 16  # candidate split planes per axis of a node, in the binned surface-area build
# A face whose longest edge squared is this many times its doubled area (64: as long as 32 times its
# width) takes a hit's distance from its plane in float32 (bvh.refined); 5% of G1's faces, 21% of ALOHA's.
SLIVER = 64.0
SPLIT_LEVELS = 32  # below this depth a node is split at its middle triangle: depth stays under BVH_DEPTH
# A height field of up to this many triangles gets the surface-area build when first built (its casts
# took 0.92-0.94x the time of its grid BVH's, docs/benchmarks.md); a larger one, and one rebuilt after
# a run-time edit, its grid BVH, built 10-60x faster.
SAH_FIELD_TRIANGLES = 1 << 16


@functools.cache
def assets_struct(scalar: type) -> type:
    """The kernel's ``Assets`` struct for one scalar type (``wp.float32`` or ``wp.float64``)."""
    vec3, vec4, mat33 = wp.types.vector(3, scalar), wp.types.vector(4, scalar), wp.types.matrix((3, 3), scalar)

    @wp.struct
    class Assets:
        """Triangle sets (one per mesh asset, one per height field), each in its own frame: a turn of its
        geom's local frame (``set_rot``)."""

        bvh_node_adr: wp.array(dtype=wp.int32)  # per set: its root in bvh_lower / bvh_upper / bvh_child
        bvh_tri_adr: wp.array(dtype=wp.int32)  # per set: its first triangle slot in bvh_tri_face
        bvh_lower: wp.array(dtype=vec3)  # node boxes (see triangle_bvh)
        bvh_upper: wp.array(dtype=vec3)
        bvh_child: wp.array(dtype=wp.int32)  # an inner node's first child (in its set), a leaf's -1 - leaf
        bvh_tri: wp.array(dtype=vec3)  # three vertices per triangle slot, in tree order
        bvh_tri_face: wp.array(dtype=wp.int32)  # the slot's face in its set, -1 empty
        set_rot: wp.array(dtype=mat33)  # per set: rows its frame's axes in its geom's frame (see set_frame)
        face_adr: wp.array(dtype=wp.int32)  # per set: its first face in ``face``
        vert: wp.array(dtype=vec3)  # every set's vertices
        face: wp.array(dtype=wp.vec3i)  # every set's faces: indices into ``vert``, MuJoCo's winding
        face_sliver: wp.array(dtype=wp.uint8)  # per face: 1 a sliver (see slivers), whose hits take their plane's distance
        set_slivers: wp.array(dtype=wp.int32)  # per set: how many of its faces are slivers
        hfield_size: wp.array(dtype=vec4)  # per set (height fields): hfield_size (x, y, top, base)
        hfield_swept: wp.array(dtype=wp.int32)  # per set: 1 a height field cast by the sweep, else 0 (its BVH)
        hfield_shape: wp.array(dtype=wp.vec3i)  # per set (height fields): nrow, ncol, first sample
        hfield_data: wp.array(dtype=scalar)  # elevation samples in [0, 1], row-major
        hfield_cell_adr: wp.array(dtype=wp.int32)  # per set (height fields): its first cell in hfield_zmin / zmax
        hfield_zmin: wp.array(dtype=scalar)  # per cell: its lowest and highest sample (local z, hfield_cell_bounds)
        hfield_zmax: wp.array(dtype=scalar)
        hfield_block_adr: wp.array(dtype=wp.int32)  # per set (height fields): its first block in hfield_block_zmin / zmax
        hfield_block_zmin: wp.array(dtype=scalar)  # per block of cells: its lowest and highest sample (hfield_cell_bounds)
        hfield_block_zmax: wp.array(dtype=scalar)

    return Assets


def mesh_triangles(model: mujoco.MjModel, mesh: int) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (V, 3) float32, faces (F, 3) int32) of a mesh asset, in its geom's frame."""
    v0, nv = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
    f0, nf = model.mesh_faceadr[mesh], model.mesh_facenum[mesh]
    return model.mesh_vert[v0:v0 + nv].copy(), model.mesh_face[f0:f0 + nf].astype(np.int32)


def set_frame(model: mujoco.MjModel, mesh: int, tri: np.ndarray) -> np.ndarray:
    """The frame mesh ``mesh``'s triangles ``tri`` (F, 3, 3), in its geom's frame) and BVH are kept in,
    as a rotation whose rows are its axes in the geom's frame: the mesh file's own axes, where its
    triangles' boxes have less area in them than in the geom's frame, else the geom's (identity).
    MuJoCo turns a mesh to its principal axes of inertia (``mesh_quat`` turns it back), where the
    faces of a part drawn along its own axes lie askew and every box of its BVH grows
    (docs/benchmarks.md)."""
    turn = np.empty(9)
    mujoco.mju_quat2Mat(turn, model.mesh_quat[mesh])
    turn = turn.reshape(3, 3)

    def box_areas(rot):
        t = tri @ rot.T
        return box_area(t.min(axis=1), t.max(axis=1)).sum()

    return turn if box_areas(turn) < box_areas(np.eye(3)) else np.eye(3)


def slivers(tri: np.ndarray) -> np.ndarray:
    """Per triangle of ``tri`` (F, 3, 3), 1 (uint8) where its longest edge squared is at least SLIVER
    times its doubled area (a long thin face, or a degenerate one), else 0."""
    edges = tri[:, [1, 2, 0]] - tri[:, [2, 0, 1]]
    longest = np.einsum("fki,fki->fk", edges, edges).max(axis=1, initial=0.0)
    doubled_area = np.linalg.norm(np.cross(edges[:, 0], edges[:, 1]), axis=1)
    return (longest >= SLIVER * doubled_area).astype(np.uint8)


def hfield_cell_bounds(z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """For ``z`` (nrow, ncol) the samples' heights (local z): each cell's lowest and highest sample
    (row-major, (nrow - 1)(ncol - 1) cells), and each block's of HFIELD_BLOCK x HFIELD_BLOCK cells
    (row-major; the last in a row or column may hold fewer)."""
    cells = np.stack([z[:-1, :-1], z[:-1, 1:], z[1:, :-1], z[1:, 1:]])
    low, high = cells.min(axis=0), cells.max(axis=0)
    n = HFIELD_BLOCK
    rows, cols = -(-low.shape[0] // n) * n, -(-low.shape[1] // n) * n
    block_low = np.pad(low, ((0, rows - low.shape[0]), (0, cols - low.shape[1])), constant_values=np.inf)
    block_high = np.pad(high, ((0, rows - low.shape[0]), (0, cols - low.shape[1])), constant_values=-np.inf)
    block_low = block_low.reshape(rows // n, n, cols // n, n).min(axis=(1, 3))
    block_high = block_high.reshape(rows // n, n, cols // n, n).max(axis=(1, 3))
    return low.ravel(), high.ravel(), block_low.ravel(), block_high.ravel()


def hfield_triangles(samples: np.ndarray, size: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (nrow ncol, 3), faces (2 (nrow - 1)(ncol - 1), 3)) of a height field's top surface in its
    geom's frame, from ``samples`` (nrow, ncol) in [0, 1] and ``size`` (hfield_size): face 2k and 2k + 1
    split cell k (row-major) as mj_ray splits it (as :func:`.bvh.hfield_triangle` makes them)."""
    nrow, ncol = samples.shape
    y, x = np.meshgrid(np.linspace(-size[1], size[1], nrow), np.linspace(-size[0], size[0], ncol), indexing="ij")
    k = (np.arange(nrow - 1)[:, None] * ncol + np.arange(ncol - 1)).ravel()  # each cell's first sample
    face = np.stack([np.column_stack([k, k + 1, k + ncol + 1]), np.column_stack([k, k + ncol + 1, k + ncol])], axis=1)
    return np.column_stack([x.ravel(), y.ravel(), samples.ravel() * size[2]]), face.reshape(-1, 3).astype(np.int32)


def grid_bvh(vert: np.ndarray, face: np.ndarray, nrow: int, ncol: int) -> dict:
    """The BVH of a height field's top triangles (:func:`hfield_triangles`) in :func:`triangle_bvhs`'
    layout, following the grid instead of a surface-area build (which takes seconds on a large field):
    its cells in Morton order, LEAF_TRIANGLES / 2 cells to a leaf, a complete binary tree over the
    leaves in heap order (node k's children 2k + 1 and 2k + 2), whose padding leaves are empty."""
    per = LEAF_TRIANGLES // 2
    row, col = np.divmod(np.arange((nrow - 1) * (ncol - 1), dtype=np.uint64), np.uint64(ncol - 1))
    code = np.zeros_like(row)
    for shift in (0, 10):  # spread_bits takes 10 bits: sides of up to 2^20 cells, 10 bits at a time
        part = spread_bits(col >> np.uint64(shift)) | spread_bits(row >> np.uint64(shift)) << np.uint64(1)
        code |= part << np.uint64(3 * shift)
    cells = np.argsort(code, kind="stable")
    nleaf = -(-len(cells) // per)
    width = 1 << (nleaf - 1).bit_length()  # leaves of the complete tree
    slot_cell = np.full(width * per, -1, np.int64)
    slot_cell[:len(cells)] = cells
    tri_face = np.where(slot_cell[:, None] >= 0, 2 * slot_cell[:, None] + np.arange(2), -1).reshape(-1)
    tri = vert[face[np.maximum(tri_face, 0)]]
    tri[tri_face < 0] = 0.0
    # each cell's box from its four samples (on the grid, row-major), a leaf's from its cells'
    z = vert[:, 2].reshape(nrow, ncol)
    zlo = np.minimum(np.minimum(z[:-1, :-1], z[:-1, 1:]), np.minimum(z[1:, :-1], z[1:, 1:])).ravel()
    zhi = np.maximum(np.maximum(z[:-1, :-1], z[:-1, 1:]), np.maximum(z[1:, :-1], z[1:, 1:])).ravel()
    xs, ys = vert[:ncol, 0], vert[::ncol, 1]
    r, c = np.divmod(np.maximum(slot_cell, 0), ncol - 1)
    empty = slot_cell < 0
    cell_lower = np.where(empty[:, None], np.inf, np.column_stack([xs[c], ys[r], zlo[np.maximum(slot_cell, 0)]]))
    cell_upper = np.where(empty[:, None], -np.inf, np.column_stack([xs[c + 1], ys[r + 1], zhi[np.maximum(slot_cell, 0)]]))
    pad = BOX_PAD * max(np.abs(vert).max(initial=0.0), 1e-30)
    lower = [cell_lower.reshape(width, per, 3).min(axis=1) - pad]
    upper = [cell_upper.reshape(width, per, 3).max(axis=1) + pad]
    while len(lower[-1]) > 1:  # the levels above, bottom up
        lower.append(np.minimum(lower[-1][0::2], lower[-1][1::2]))
        upper.append(np.maximum(upper[-1][0::2], upper[-1][1::2]))
    lower, upper = np.concatenate(lower[::-1]), np.concatenate(upper[::-1])
    empty = ~(lower <= upper).all(axis=1)
    lower[empty], upper[empty] = 1e30, 1e30  # a point no ray reaches (as an empty set's root)
    child = np.concatenate([2 * np.arange(width - 1) + 1, -1 - np.arange(width)]).astype(np.int32)
    return {"lower": lower, "upper": upper, "child": child, "tri": tri, "tri_face": tri_face.astype(np.int32)}


def box_area(lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Surface area of boxes (..., 3); 0 for an empty one (lower > upper)."""
    d = np.maximum(upper - lower, 0.0)
    return 2.0 * (d[..., 0] * d[..., 1] + d[..., 1] * d[..., 2] + d[..., 2] * d[..., 0])


def sah_splits(centre: np.ndarray, low: np.ndarray, high: np.ndarray, seg: np.ndarray, nseg: int):
    """The binned surface-area split of each of ``nseg`` nodes, whose triangles (centroids ``centre``,
    boxes ``low``/``high``, node ``seg``, grouped by node) are cut by a plane between bins of their
    centroids: (per triangle, whether it goes to the first child; per node, whether a cut was found).
    A child's cost is its area times its leaves (of LEAF_TRIANGLES triangles, as the walk tests them)."""
    count = np.bincount(seg, minlength=nseg)
    first = np.cumsum(count) - count
    cmin, cmax = np.minimum.reduceat(centre, first), np.maximum.reduceat(centre, first)
    extent = cmax - cmin
    scale = np.where(extent > 0, BINS / np.where(extent > 0, extent, 1.0), 0.0)
    bins = np.minimum(((centre - cmin[seg]) * scale[seg]).astype(np.int64), BINS - 1)  # (n, 3)
    best_cost = np.full(nseg, np.inf)
    best_axis = np.zeros(nseg, np.int64)
    best_bin = np.zeros(nseg, np.int64)
    for axis in range(3):
        key = bins[:, axis] * nseg + seg  # bin-major, so that the sweeps below run along the first axis
        n = np.bincount(key, minlength=BINS * nseg).reshape(BINS, nseg)
        lo = np.full((BINS * nseg, 3), np.inf)
        hi = np.full((BINS * nseg, 3), -np.inf)
        for k in range(3):
            np.minimum.at(lo[:, k], key, low[:, k])
            np.maximum.at(hi[:, k], key, high[:, k])
        lo, hi = lo.reshape(BINS, nseg, 3), hi.reshape(BINS, nseg, 3)
        left = box_area(np.minimum.accumulate(lo, axis=0), np.maximum.accumulate(hi, axis=0))[:-1]
        right = box_area(np.minimum.accumulate(lo[::-1], axis=0), np.maximum.accumulate(hi[::-1], axis=0))[-2::-1]
        nleft = np.cumsum(n, axis=0)[:-1]
        nright = count - nleft
        cost = np.where((nleft > 0) & (nright > 0), left * -(-nleft // LEAF_TRIANGLES) + right * -(-nright // LEAF_TRIANGLES),
                        np.inf)
        split = np.argmin(cost, axis=0)
        c = cost[split, np.arange(nseg)]
        better = c < best_cost
        best_cost[better], best_axis[better], best_bin[better] = c[better], axis, split[better] + 1
    goes_first = bins[np.arange(len(seg)), best_axis[seg]] < best_bin[seg]
    return goes_first, np.isfinite(best_cost)


def triangle_bvh(vert: np.ndarray, face: np.ndarray) -> dict:
    """The BVH of one triangle set: :func:`triangle_bvhs` of it alone."""
    return triangle_bvhs([(vert, face)])[0]


def triangle_bvhs(sets: list[tuple[np.ndarray, np.ndarray]]) -> list[dict]:
    """A BVH over each triangle set (vertices (V, 3), faces (F, 3), in its geom's frame), built top down
    by binned surface-area splits (:func:`sah_splits`) until each leaf holds at most ``LEAF_TRIANGLES``
    triangles; all sets at once, a level of every tree per step. In each tree node 0 is the root; an
    inner node's children are nodes ``child`` and ``child + 1``; a leaf has ``child = -1 - j`` and its
    triangles in slots [j LEAF_TRIANGLES, (j + 1) LEAF_TRIANGLES).

    Returns per set: node boxes ``lower``/``upper`` (N, 3) (padded by BOX_PAD of the set's size; an
    empty set's root is a point no ray reaches), ``child`` (N,), the slots' triangle vertices ``tri``
    (S, 3, 3) and face ids ``tri_face`` (S,) (-1: an empty slot).
    """
    tri = np.concatenate([np.asarray(v, np.float64)[f].reshape(-1, 3, 3) for v, f in sets])  # every set's
    nface = np.array([len(f) for _, f in sets])
    face_adr = np.cumsum(nface) - nface
    low, high, centre = tri.min(axis=1), tri.max(axis=1), tri.mean(axis=1)
    pad = BOX_PAD * np.maximum(np.array([np.abs(tri[a:a + n]).max(initial=0.0) for a, n in zip(face_adr, nface)]), 1e-30)
    nmax = len(sets) + 2 * len(tri)
    lower, upper = np.full((nmax, 3), 1e30), np.full((nmax, 3), 1e30)
    child = np.full(nmax, -1, np.int64)
    node_owner = np.zeros(nmax, np.int64)
    node_owner[:len(sets)] = np.arange(len(sets))
    leaf_owner, slot_leaf, slot_rank, slot_face = [], [], [], []  # each leaf's set, and its triangles
    members = np.arange(len(tri))  # the triangles of the nodes being split, grouped by node
    nodes, count = np.arange(len(sets)), nface.copy()  # those nodes
    nnode, nleaf, depth = len(sets), 0, 0
    while len(nodes):
        depth += 1
        first = np.cumsum(count) - count
        seg = np.repeat(np.arange(len(nodes)), count)
        rank = np.arange(len(members)) - first[seg]
        full = count > 0
        node_pad = pad[node_owner[nodes[full]]][:, None]
        lower[nodes[full]] = np.minimum.reduceat(low[members], first[full]) - node_pad
        upper[nodes[full]] = np.maximum.reduceat(high[members], first[full]) + node_pad
        leaf = count <= LEAF_TRIANGLES
        leaf_id = nleaf + np.cumsum(leaf) - 1
        child[nodes[leaf]] = -1 - leaf_id[leaf]
        leaf_owner.append(node_owner[nodes[leaf]])
        in_leaf = leaf[seg]
        slot_leaf.append(leaf_id[seg[in_leaf]])
        slot_rank.append(rank[in_leaf])
        slot_face.append(members[in_leaf])
        nleaf += int(leaf.sum())
        inner = ~leaf
        keep = ~in_leaf
        members, seg, rank = members[keep], np.cumsum(inner)[seg[keep]] - 1, rank[keep]
        nodes, count = nodes[inner], count[inner]
        if not len(nodes):
            break
        if depth < SPLIT_LEVELS:
            goes_first, cut = sah_splits(centre[members], low[members], high[members], seg, len(nodes))
            goes_first = np.where(cut[seg], goes_first, rank < count[seg] // 2)
        else:
            goes_first = rank < count[seg] // 2
        nfirst = np.bincount(seg, weights=goes_first, minlength=len(nodes)).astype(np.int64)
        members = members[np.argsort(seg * 2 + ~goes_first, kind="stable")]
        child[nodes] = nnode + 2 * np.arange(len(nodes))
        children = np.stack([child[nodes], child[nodes] + 1], axis=1).ravel()
        node_owner[children] = np.repeat(node_owner[nodes], 2)
        nodes, count = children, np.stack([nfirst, count - nfirst], axis=1).ravel()
        nnode += len(nodes)
    assert depth <= BVH_DEPTH, depth
    return _split_by_set(sets, tri, face_adr, lower[:nnode], upper[:nnode], child[:nnode],
                         node_owner[:nnode], np.concatenate(leaf_owner), *map(np.concatenate, (slot_leaf, slot_rank, slot_face)))


def depth_first(child: np.ndarray, nroot: int) -> np.ndarray:
    """Each node's place in a depth-first layout of the forest whose roots are nodes 0 .. nroot - 1 and
    whose inner node k has children ``child[k]`` and ``child[k] + 1`` (a leaf: ``child < 0``): the trees
    one after the other, each a node's two children side by side and then the first child's subtree
    before the second's, so that a walk down a subtree reads memory close together."""
    levels = [np.arange(nroot)]
    while True:
        first = child[levels[-1]]
        first = first[first >= 0]
        if not len(first):
            break
        levels.append(np.concatenate([first, first + 1]))
    size = np.ones(len(child), np.int64)  # the nodes of each subtree
    for level in reversed(levels[:-1]):
        k = level[child[level] >= 0]
        size[k] += size[child[k]] + size[child[k] + 1]
    place = np.empty(len(child), np.int64)
    place[:nroot] = np.cumsum(size[:nroot]) - size[:nroot]
    after = place + 1  # where a node's subtree below it starts
    for level in levels[:-1]:
        k = level[child[level] >= 0]
        c = child[k]
        place[c], place[c + 1] = after[k], after[k] + 1
        after[c], after[c + 1] = after[k] + 2, after[k] + 1 + size[c]
    return place


def _split_by_set(sets, tri, face_adr, lower, upper, child, node_owner, leaf_owner, slot_leaf, slot_rank,
                  slot_face) -> list[dict]:
    """The trees of :func:`triangle_bvhs`, built interleaved, renumbered per set in the layout of
    :func:`depth_first` (docs/benchmarks.md: faster to walk than the level order they are built in),
    leaves in the order of their nodes."""
    place = depth_first(child, len(sets))
    node_order = np.argsort(place)
    node_start = np.searchsorted(node_owner[node_order], np.arange(len(sets)))
    local_node = np.empty(len(child), np.int64)
    local_node[node_order] = np.arange(len(child)) - node_start[node_owner[node_order]]
    leaf_node = np.empty(len(leaf_owner), np.int64)
    leaf_node[-1 - child[child < 0]] = np.flatnonzero(child < 0)
    leaf_order = np.argsort(place[leaf_node])
    leaf_start = np.searchsorted(leaf_owner[leaf_order], np.arange(len(sets)))
    local_leaf = np.empty(len(leaf_owner), np.int64)
    local_leaf[leaf_order] = np.arange(len(leaf_owner)) - leaf_start[leaf_owner[leaf_order]]
    local_child = np.where(child >= 0, local_node[np.maximum(child, 0)], -1 - local_leaf[np.maximum(-1 - child, 0)])
    tri_face = np.full(len(leaf_owner) * LEAF_TRIANGLES, -1, np.int64)  # every set's slots, set after set
    tri_face[leaf_start[leaf_owner[slot_leaf]] * LEAF_TRIANGLES + local_leaf[slot_leaf] * LEAF_TRIANGLES
             + slot_rank] = slot_face
    node_end, leaf_end = np.append(node_start[1:], len(child)), np.append(leaf_start[1:], len(leaf_owner))
    out = []
    for k in range(len(sets)):
        nodes = node_order[node_start[k]:node_end[k]]
        faces = tri_face[leaf_start[k] * LEAF_TRIANGLES:leaf_end[k] * LEAF_TRIANGLES]
        sorted_tri = np.zeros((len(faces), 3, 3))
        sorted_tri[faces >= 0] = tri[faces[faces >= 0]]
        out.append({"lower": lower[nodes], "upper": upper[nodes], "child": local_child[nodes].astype(np.int32),
                    "tri": sorted_tri, "tri_face": np.where(faces >= 0, faces - face_adr[k], -1).astype(np.int32)})
    return out


def _no_sweep() -> dict:
    """A set's empty cell bounds: a mesh's, or a height field cast by its BVH."""
    return {"zmin": np.zeros(0), "zmax": np.zeros(0), "block_zmin": np.zeros(0), "block_zmax": np.zeros(0)}


class TriangleSets:
    """The triangle sets of one Scene's meshes and height fields, and the ``Assets`` struct the kernel
    reads. ``slots(geoms)`` gives mesh and height-field geoms' set indices, building sets on first use."""

    def __init__(self, model: mujoco.MjModel, assets_type: type, scalar: type, device: wp.Device) -> None:
        self.model = model
        self._assets_type = assets_type
        self._scalar = scalar  # wp.float32 or wp.float64
        self._dtype = np.float64 if scalar == wp.float64 else np.float32
        self._device = device
        self._keys: list[tuple[int, int]] = []  # (geom type, asset id) of each set
        self._hfields: list[int] = []  # the sets that are height fields
        self._sets: list[dict] = []
        self._struct = None

    def slots(self, geoms) -> list[int]:
        """The set index of each mesh or height-field geom in ``geoms`` (model geom ids), building the sets
        not built yet (their BVHs in one :func:`triangle_bvhs`)."""
        keys = [(int(self.model.geom_type[g]), int(self.model.geom_dataid[g])) for g in geoms]
        new = list(dict.fromkeys(k for k in keys if k not in self._keys))
        if new:
            entries = [self._build(key) for key in new]
            batch = [e for e in entries if "bvh" not in e]  # the surface-area builds, all in one
            for entry, bvh in zip(batch, triangle_bvhs([(e["vert"], e["face"]) for e in batch]) if batch else ()):
                entry["bvh"] = bvh
            self._hfields += [len(self._keys) + k for k, key in enumerate(new) if key[0] == GEOM_HFIELD]
            self._keys += new
            self._sets += entries
            self._struct = None
        return [self._keys.index(key) for key in keys]

    def radii(self, slots: np.ndarray) -> np.ndarray:
        """Bounding-sphere radius of each set about its geom's origin (0 where ``slots`` is -1)."""
        radius = np.array([s["radius"] for s in self._sets] + [0.0])
        return radius[np.where(slots >= 0, slots, -1)]

    def refresh(self) -> None:
        """Rebuild every height field whose samples or size changed since it was built."""
        m = self.model
        for k in self._hfields:
            geom_type, asset = self._keys[k]
            built, adr = self._sets[k], m.hfield_adr[asset]
            # the samples kept as the model holds them (float32): comparing a float64 copy took 3x as long
            if not (built["size"].tobytes() == m.hfield_size[asset].tobytes()
                    and np.array_equal(built["samples"], m.hfield_data[adr:adr + len(built["samples"])])):
                self._sets[k] = self._build((geom_type, asset), rebuilt=True)
                self._struct = None

    def _build(self, key: tuple[int, int], rebuilt: bool = False) -> dict:
        """A set's entry; its "bvh" is left for :meth:`slots` to build (surface-area splits) but a height
        field's grid BVH (see SAH_FIELD_TRIANGLES) and a swept field's empty one."""
        geom_type, asset = key
        m = self.model
        rot = np.eye(3)
        if geom_type == GEOM_MESH:
            vert, face = mesh_triangles(m, asset)
            entry = {"radius": float(np.linalg.norm(vert, axis=1).max(initial=0.0)), "size": np.zeros(4),
                     "shape": (0, 0), "samples": np.zeros(0), "swept": 0, **_no_sweep()}
            tri = np.asarray(vert, np.float64)[face]
            entry["sliver"] = slivers(tri)
            if self._dtype == np.float32:  # float64 keeps mj_ray's frame and so its arithmetic
                rot = set_frame(m, asset, tri)
                vert = np.asarray(vert, np.float64) @ rot.T
        else:
            nrow, ncol = int(m.hfield_nrow[asset]), int(m.hfield_ncol[asset])
            if nrow < 2 or ncol < 2:
                raise ValueError(f"height field {asset} has {nrow} x {ncol} samples; raysensor needs at least 2 x 2")
            if 2 * (nrow - 1) * (ncol - 1) >= 2**31:
                raise ValueError(f"height field {asset} has {nrow} x {ncol} samples; raysensor casts up to 2^31 triangles")
            size = m.hfield_size[asset].astype(np.float64)
            adr = m.hfield_adr[asset]
            kept = m.hfield_data[adr:adr + nrow * ncol].copy()
            samples = kept.astype(np.float64)
            swept = not ((samples >= 0.0) & (samples <= 1.0)).all()
            entry = {"radius": float(np.linalg.norm([size[0], size[1], max(size[2], size[3])])), "size": size,
                     "shape": (nrow, ncol), "samples": kept, "swept": int(swept)}
            if swept:  # its cells are swept, their triangles made from the samples
                vert, face = np.zeros((0, 3)), np.zeros((0, 3), np.int32)
                bounds = hfield_cell_bounds(samples.reshape(nrow, ncol) * size[2])
                entry.update(zip(("zmin", "zmax", "block_zmin", "block_zmax"), bounds))
                entry["bvh"] = triangle_bvh(vert, face)
            else:
                vert, face = hfield_triangles(samples.reshape(nrow, ncol), size)
                entry.update(_no_sweep())
                if rebuilt or len(face) > SAH_FIELD_TRIANGLES:
                    entry["bvh"] = grid_bvh(vert, face, nrow, ncol)
        entry.setdefault("sliver", np.zeros(len(face), np.uint8))  # a height field's cells are not refined
        entry["vert"], entry["face"], entry["rot"] = np.asarray(vert, np.float64), face, rot
        return entry

    def assets(self):
        """The kernel's ``Assets`` struct for the sets built so far (a new one after any change)."""
        if self._struct is None:
            self._struct = self._pack()
        return self._struct

    def _pack(self):
        scalar_vec3, scalar_vec4 = wp.types.vector(3, self._scalar), wp.types.vector(4, self._scalar)
        scalar_mat33 = wp.types.matrix((3, 3), self._scalar)
        dev, dt = self._device, self._dtype

        def first_of(name):  # each set's first entry in the concatenation of its ``name`` arrays
            adr = np.cumsum([0] + [len(s[name]) for s in self._sets])[:-1] if self._sets else np.zeros(1)
            return wp.array(adr.astype(np.int32), dtype=wp.int32, device=dev)

        def scalars(name):  # the sets' ``name`` arrays, one after the other, in the kernel's precision
            return wp.array(np.concatenate([s[name] for s in self._sets] or [np.zeros(0)]).astype(dt), dtype=self._scalar,
                            device=dev)

        vert_adr = np.cumsum([0] + [len(s["vert"]) for s in self._sets])
        sample_adr = np.cumsum([0] + [len(s["samples"]) for s in self._sets])
        verts = [s["vert"] for s in self._sets] or [np.zeros((0, 3))]
        faces = [s["face"] + vert_adr[k] for k, s in enumerate(self._sets)] or [np.zeros((0, 3), np.int32)]
        bvhs = [s["bvh"] for s in self._sets] or [triangle_bvh(np.zeros((0, 3)), np.zeros((0, 3), np.int32))]
        node_adr = np.cumsum([0] + [len(b["lower"]) for b in bvhs])
        slot_adr = np.cumsum([0] + [len(b["tri_face"]) for b in bvhs])
        a = self._assets_type()
        a.bvh_node_adr = wp.array(node_adr[:-1].astype(np.int32), dtype=wp.int32, device=dev)
        a.bvh_tri_adr = wp.array(slot_adr[:-1].astype(np.int32), dtype=wp.int32, device=dev)
        a.bvh_lower = wp.array(np.concatenate([b["lower"] for b in bvhs]).astype(dt), dtype=scalar_vec3, device=dev)
        a.bvh_upper = wp.array(np.concatenate([b["upper"] for b in bvhs]).astype(dt), dtype=scalar_vec3, device=dev)
        a.bvh_child = wp.array(np.concatenate([b["child"] for b in bvhs]), dtype=wp.int32, device=dev)
        a.bvh_tri = wp.array(np.concatenate([b["tri"] for b in bvhs]).reshape(-1, 3).astype(dt), dtype=scalar_vec3, device=dev)
        a.bvh_tri_face = wp.array(np.concatenate([b["tri_face"] for b in bvhs]), dtype=wp.int32, device=dev)
        a.set_rot = wp.array(np.array([s["rot"] for s in self._sets] or [np.eye(3)]).astype(dt), dtype=scalar_mat33,
                             device=dev)
        a.face_adr = first_of("face")
        a.vert = wp.array(np.concatenate(verts).astype(dt), dtype=scalar_vec3, device=dev)
        a.face = wp.array(np.concatenate(faces).astype(np.int32), dtype=wp.vec3i, device=dev)
        a.face_sliver = wp.array(np.concatenate([s["sliver"] for s in self._sets] or [np.zeros(0, np.uint8)]),
                                 dtype=wp.uint8, device=dev)
        a.set_slivers = wp.array(np.array([s["sliver"].sum() for s in self._sets] or [0], np.int32), dtype=wp.int32,
                                 device=dev)
        a.hfield_size = wp.array(np.array([s["size"] for s in self._sets] or [np.zeros(4)], dt), dtype=scalar_vec4,
                                 device=dev)
        a.hfield_swept = wp.array(np.array([s["swept"] for s in self._sets] or [0], np.int32), dtype=wp.int32, device=dev)
        a.hfield_shape = wp.array(np.array([(*s["shape"], sample_adr[k]) for k, s in enumerate(self._sets)]
                                           or [(0, 0, 0)], np.int32), dtype=wp.vec3i, device=dev)
        a.hfield_data = scalars("samples")
        a.hfield_cell_adr, a.hfield_block_adr = first_of("zmin"), first_of("block_zmin")
        a.hfield_zmin, a.hfield_zmax = scalars("zmin"), scalars("zmax")
        a.hfield_block_zmin, a.hfield_block_zmax = scalars("block_zmin"), scalars("block_zmax")
        return a
