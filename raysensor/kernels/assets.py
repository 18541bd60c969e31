"""Mesh and height-field assets, in their geom's frame, built on the host: a mesh's triangles with a
BVH, a height field's samples with a min/max pyramid, and the ``Assets`` struct that carries them to
the kernel (walked by :mod:`.bvh`).

One set per mesh asset (shared by every geom that uses it) and one per height field, built on first
use. MuJoCo keeps a mesh geom's vertices in the geom's own frame (recentred at compile time), so rays
are moved into that frame and the set is never refitted as the geom moves. A height field's set is
its top surface, two triangles per cell as mj_ray splits them; its base box and sides are analytic
(:func:`.geoms.ray_hfield`). A height field whose samples or size the user changes at
run time is rebuilt on the next update.
"""

import functools

import mujoco
import numpy as np
import warp as wp

from .primitives import BOX_PAD
from .types import GEOM_HFIELD, GEOM_MESH, LEAF_TRIANGLES


@functools.cache
def assets_struct(scalar: type) -> type:
    """The kernel's ``Assets`` struct for one scalar type (``wp.float32`` or ``wp.float64``)."""
    vec3, vec4 = wp.types.vector(3, scalar), wp.types.vector(4, scalar)

    @wp.struct
    class Assets:
        """Triangle sets (one per mesh asset, one per height field), in their geom's local frame."""

        bvh_nleaf: wp.array(dtype=wp.int32)  # per set: leaves of its BVH (see triangle_bvh)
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
        hfield_pyramid: wp.array(dtype=wp.vec2i)  # per set (height fields): first node, levels K (hfield_pyramid)
        hfield_zmin: wp.array(dtype=scalar)  # per node: its cells' lowest and highest sample (local z)
        hfield_zmax: wp.array(dtype=scalar)

    return Assets


def mesh_triangles(model: mujoco.MjModel, mesh: int) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (V, 3) float32, faces (F, 3) int32) of a mesh asset, in its geom's frame."""
    v0, nv = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
    f0, nf = model.mesh_faceadr[mesh], model.mesh_facenum[mesh]
    return model.mesh_vert[v0:v0 + nv].copy(), model.mesh_face[f0:f0 + nf].astype(np.int32)


def hfield_pyramid(z: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """The min/max pyramid of a height field's cells: ``z`` (nrow, ncol) the samples' heights (local z).
    The cells, padded to a square of 2^K per side, are the leaves of a quadtree; level k holds
    4^k nodes (row-major, i 2^k + j), level k's first node at (4^k - 1) / 3. Returns each node's lowest
    and highest sample (inf and -inf for an empty one) and K."""
    cells = np.stack([z[:-1, :-1], z[:-1, 1:], z[1:, :-1], z[1:, 1:]])
    levels = max(0, int(np.ceil(np.log2(max(cells.shape[1:])))))
    side = 1 << levels
    low = np.full((side, side), np.inf)
    high = np.full((side, side), -np.inf)
    low[:cells.shape[1], :cells.shape[2]] = cells.min(axis=0)
    high[:cells.shape[1], :cells.shape[2]] = cells.max(axis=0)
    lows, highs = [low], [high]
    while side > 1:
        side //= 2
        lows.append(lows[-1].reshape(side, 2, side, 2).min(axis=(1, 3)))
        highs.append(highs[-1].reshape(side, 2, side, 2).max(axis=(1, 3)))
    return np.concatenate([a.ravel() for a in lows[::-1]]), np.concatenate([a.ravel() for a in highs[::-1]]), levels




def triangle_bvh(vert: np.ndarray, face: np.ndarray) -> dict:
    """A BVH over one triangle set (in its geom's frame): the triangles sorted along a Morton curve of
    their centroids into leaves of ``LEAF_TRIANGLES``, a complete binary tree over the leaves in heap
    order (node k has children 2k and 2k + 1; leaf j is node L + j of L leaves, a power of two).

    Returns node boxes ``lower``/``upper`` (2L, 3) (node 0 unused; an empty node has lower > upper),
    the sorted triangles' vertices ``tri`` (L LEAF_TRIANGLES, 3, 3) and their face ids ``tri_face``
    (-1: an empty slot) and ``nleaf``.
    """
    tri = vert[face].astype(np.float64)  # (F, 3, 3)
    nface = len(face)
    centre = tri.mean(axis=1)
    lo, hi = centre.min(axis=0, initial=np.inf), centre.max(axis=0, initial=-np.inf)
    # one scale for all axes, so that the top splits cut a long mesh across its length
    cells = ((centre - lo) / max(float((hi - lo).max(initial=0.0)), 1e-300) * 1023).astype(np.uint64)
    order = np.argsort(spread_bits(cells[:, 0]) | spread_bits(cells[:, 1]) << np.uint64(1)
                       | spread_bits(cells[:, 2]) << np.uint64(2), kind="stable")
    nleaf = 1 << max(0, int(np.ceil(np.log2(max(1, -(-nface // LEAF_TRIANGLES))))))
    slots = nleaf * LEAF_TRIANGLES
    tri_face = np.full(slots, -1, np.int32)
    tri_face[:nface] = order
    sorted_tri = np.zeros((slots, 3, 3))
    sorted_tri[:nface] = tri[order]
    pad = BOX_PAD * max(float(np.abs(tri).max(initial=0.0)), 1e-30)
    low = np.full((slots, 3), np.inf)
    high = np.full((slots, 3), -np.inf)
    low[:nface], high[:nface] = sorted_tri[:nface].min(axis=1) - pad, sorted_tri[:nface].max(axis=1) + pad
    lower, upper = np.zeros((2 * nleaf, 3)), np.zeros((2 * nleaf, 3))
    low, high = low.reshape(nleaf, LEAF_TRIANGLES, 3).min(axis=1), high.reshape(nleaf, LEAF_TRIANGLES, 3).max(axis=1)
    level = nleaf
    while level >= 1:
        lower[level:2 * level], upper[level:2 * level] = low, high
        level //= 2
        if level:
            low, high = low.reshape(level, 2, 3).min(axis=1), high.reshape(level, 2, 3).max(axis=1)
    empty = ~(lower <= upper).all(axis=1)
    lower[empty] = upper[empty] = 1e30  # a point no ray reaches
    return {"lower": lower, "upper": upper, "tri": sorted_tri, "tri_face": tri_face, "nleaf": nleaf}


def spread_bits(x: np.ndarray) -> np.ndarray:
    """Put two zero bits between each of the low 10 bits of x (for 3-D Morton codes)."""
    x = x & np.uint64(0x3FF)
    for shift, mask in ((16, 0xFF0000FF), (8, 0x0300F00F), (4, 0x030C30C3), (2, 0x09249249)):
        x = (x | (x << np.uint64(shift))) & np.uint64(mask)
    return x


class TriangleSets:
    """The triangle sets of one Scene's meshes and height fields, and the ``Assets`` struct the kernel
    reads. ``slot(geom)`` gives a mesh or height-field geom's set index, building it on first use."""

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

    def slot(self, geom: int) -> int:
        """The set index of mesh or height-field geom ``geom`` (a model geom id), building its set on first
        use."""
        key = (int(self.model.geom_type[geom]), int(self.model.geom_dataid[geom]))
        if key not in self._keys:
            if key[0] == GEOM_HFIELD:
                self._hfields.append(len(self._keys))
            self._keys.append(key)
            self._sets.append(self._build(key))
            self._struct = None
        return self._keys.index(key)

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
            if not (np.array_equal(built["size"], m.hfield_size[asset])
                    and np.array_equal(built["samples"], m.hfield_data[adr:adr + len(built["samples"])])):
                self._sets[k] = self._build((geom_type, asset))
                self._struct = None

    def _build(self, key: tuple[int, int]) -> dict:
        geom_type, asset = key
        m = self.model
        if geom_type == GEOM_MESH:
            vert, face = mesh_triangles(m, asset)
            entry = {"radius": float(np.linalg.norm(vert, axis=1).max(initial=0.0)), "size": np.zeros(4),
                     "shape": (0, 0), "samples": np.zeros(0), "zmin": np.zeros(0), "zmax": np.zeros(0), "levels": 0}
        else:
            nrow, ncol = int(m.hfield_nrow[asset]), int(m.hfield_ncol[asset])
            if nrow < 2 or ncol < 2:
                raise ValueError(f"height field {asset} has {nrow} x {ncol} samples; raysensor needs at least 2 x 2")
            if max(nrow, ncol) > 8193:
                raise ValueError(f"height field {asset} has {nrow} x {ncol} samples; raysensor casts up to 8193 a side")
            size = m.hfield_size[asset].astype(np.float64)
            adr = m.hfield_adr[asset]
            samples = m.hfield_data[adr:adr + nrow * ncol].astype(np.float64)
            zmin, zmax, levels = hfield_pyramid(samples.reshape(nrow, ncol) * size[2])
            vert, face = np.zeros((0, 3)), np.zeros((0, 3), np.int32)  # its triangles are made from the samples
            entry = {"radius": float(np.linalg.norm([size[0], size[1], max(size[2], size[3])])), "size": size,
                     "shape": (nrow, ncol), "samples": samples, "zmin": zmin, "zmax": zmax, "levels": levels}
        entry["vert"], entry["face"] = np.asarray(vert, np.float64), face
        entry["bvh"] = triangle_bvh(entry["vert"], face)
        return entry

    def assets(self):
        """The kernel's ``Assets`` struct for the sets built so far (a new one after any change)."""
        if self._struct is None:
            self._struct = self._pack()
        return self._struct

    def _pack(self):
        scalar_vec3, scalar_vec4 = wp.types.vector(3, self._scalar), wp.types.vector(4, self._scalar)
        dev, dt = self._device, self._dtype
        vert_adr = np.cumsum([0] + [len(s["vert"]) for s in self._sets])
        face_adr = np.cumsum([0] + [len(s["face"]) for s in self._sets])
        sample_adr = np.cumsum([0] + [len(s["samples"]) for s in self._sets])
        verts = [s["vert"] for s in self._sets] or [np.zeros((0, 3))]
        faces = [s["face"] + vert_adr[k] for k, s in enumerate(self._sets)] or [np.zeros((0, 3), np.int32)]
        samples = [s["samples"] for s in self._sets] or [np.zeros(0)]
        bvhs = [s["bvh"] for s in self._sets] or [triangle_bvh(np.zeros((0, 3)), np.zeros((0, 3), np.int32))]
        node_adr = np.cumsum([0] + [len(b["lower"]) for b in bvhs])
        slot_adr = np.cumsum([0] + [len(b["tri_face"]) for b in bvhs])
        a = self._assets_type()
        a.bvh_nleaf = wp.array(np.array([b["nleaf"] for b in bvhs], np.int32), dtype=wp.int32, device=dev)
        a.bvh_node_adr = wp.array(node_adr[:-1].astype(np.int32), dtype=wp.int32, device=dev)
        a.bvh_tri_adr = wp.array(slot_adr[:-1].astype(np.int32), dtype=wp.int32, device=dev)
        a.bvh_lower = wp.array(np.concatenate([b["lower"] for b in bvhs]).astype(dt), dtype=scalar_vec3, device=dev)
        a.bvh_upper = wp.array(np.concatenate([b["upper"] for b in bvhs]).astype(dt), dtype=scalar_vec3, device=dev)
        a.bvh_tri = wp.array(np.concatenate([b["tri"] for b in bvhs]).reshape(-1, 3).astype(dt), dtype=scalar_vec3, device=dev)
        a.bvh_tri_face = wp.array(np.concatenate([b["tri_face"] for b in bvhs]), dtype=wp.int32, device=dev)
        a.face_adr = wp.array(face_adr[:-1].astype(np.int32) if self._sets else np.zeros(1, np.int32),
                              dtype=wp.int32, device=dev)
        a.vert = wp.array(np.concatenate(verts).astype(dt), dtype=scalar_vec3, device=dev)
        a.face = wp.array(np.concatenate(faces).astype(np.int32), dtype=wp.vec3i, device=dev)
        a.hfield_size = wp.array(np.array([s["size"] for s in self._sets] or [np.zeros(4)], dt), dtype=scalar_vec4,
                                 device=dev)
        a.hfield_shape = wp.array(np.array([(*s["shape"], sample_adr[k]) for k, s in enumerate(self._sets)]
                                           or [(0, 0, 0)], np.int32), dtype=wp.vec3i, device=dev)
        a.hfield_data = wp.array(np.concatenate(samples).astype(dt), dtype=self._scalar, device=dev)
        pyramid_adr = np.cumsum([0] + [len(s["zmin"]) for s in self._sets])
        a.hfield_pyramid = wp.array(np.array([(pyramid_adr[k], s["levels"]) for k, s in enumerate(self._sets)] or [(0, 0)],
                                             np.int32), dtype=wp.vec2i, device=dev)
        a.hfield_zmin = wp.array(np.concatenate([s["zmin"] for s in self._sets] or [np.zeros(0)]).astype(dt),
                                 dtype=self._scalar, device=dev)
        a.hfield_zmax = wp.array(np.concatenate([s["zmax"] for s in self._sets] or [np.zeros(0)]).astype(dt),
                                 dtype=self._scalar, device=dev)
        return a
