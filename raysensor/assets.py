"""Mesh and height-field assets -> triangle sets: Warp meshes (a BVH each) in their geom's frame.

One set per mesh asset (shared by every geom that uses it) and one per height field, built on first
use. MuJoCo keeps a mesh geom's vertices in the geom's own frame (recentred at compile time), so rays
are moved into that frame and the set is never refitted as the geom moves. A height field's set is
its top surface, two triangles per cell as mj_ray splits them; its base box and sides are analytic
(:func:`raysensor.intersect.geom_funcs`). A height field whose samples or size the user changes at
run time is rebuilt on the next update.
"""

from __future__ import annotations

import mujoco
import numpy as np
import warp as wp

from .intersect import GEOM_HFIELD, GEOM_MESH


def mesh_triangles(model: mujoco.MjModel, mesh: int) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (V, 3) float32, faces (F, 3) int32) of a mesh asset, in its geom's frame."""
    v0, nv = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
    f0, nf = model.mesh_faceadr[mesh], model.mesh_facenum[mesh]
    return model.mesh_vert[v0:v0 + nv].copy(), model.mesh_face[f0:f0 + nf].astype(np.int32)


def hfield_triangles(model: mujoco.MjModel, hfield: int) -> tuple[np.ndarray, np.ndarray]:
    """(vertices, faces) of a height field's top surface: sample (row r, column c) at
    (c dx - x, r dy - y, data z), two triangles per cell split along its (c, r)-(c+1, r+1) diagonal,
    wound so that (v0 - v2) x (v1 - v2) points up (mj_ray's normal)."""
    nrow, ncol = int(model.hfield_nrow[hfield]), int(model.hfield_ncol[hfield])
    sx, sy, sz, _ = model.hfield_size[hfield]
    adr = model.hfield_adr[hfield]
    z = model.hfield_data[adr:adr + nrow * ncol].astype(np.float64) * sz
    cols, rows = np.meshgrid(np.arange(ncol), np.arange(nrow))
    vert = np.column_stack([cols.ravel() * (2 * sx / (ncol - 1)) - sx, rows.ravel() * (2 * sy / (nrow - 1)) - sy, z])
    c, r = np.meshgrid(np.arange(ncol - 1), np.arange(nrow - 1))
    a = (r * ncol + c).ravel()  # (c, r)
    b, d, e = a + 1, a + ncol + 1, a + ncol  # (c+1, r), (c+1, r+1), (c, r+1)
    faces = np.stack([np.column_stack([a, b, d]), np.column_stack([a, d, e])], axis=1).reshape(-1, 3)
    return vert, faces.astype(np.int32)


# The BVH's boxes are grown by this fraction of the set's size (see _watertight_mesh).
BOX_PAD = 1e-4


def _watertight_mesh(vert: np.ndarray, face: np.ndarray, device: wp.Device) -> wp.Mesh:
    """A wp.Mesh whose ray queries are watertight: Warp's ray/triangle test is (it has no cracks
    between triangles that share vertices), but its BVH's slab test rounds, so a ray through a vertex
    at the corner of a leaf's box can be culled with every triangle there. So the BVH is built over
    boxes grown by ``BOX_PAD`` of the set's size (each face's box stands in for it, as a degenerate
    triangle from its lower to its upper corner), and then the points are replaced by the faces' own
    vertices, without a refit: the BVH keeps its grown boxes and the triangle tests run on the exact
    triangles. Every face gets its own three points (the same values where faces share a vertex)."""
    tri = vert[face]  # (F, 3, 3)
    pad = np.float32(BOX_PAD * max(float(np.abs(vert).max(initial=0.0)), 1e-30))
    lower, upper = tri.min(axis=1) - pad, tri.max(axis=1) + pad
    boxes = np.stack([lower, upper, lower], axis=1).reshape(-1, 3)  # bounds: [lower, upper]
    points = wp.array(boxes, dtype=wp.vec3f, device=device)
    mesh = wp.Mesh(points, wp.array(np.arange(3 * len(face), dtype=np.int32), dtype=wp.int32, device=device),
                   bvh_constructor="sah")
    points.assign(wp.array(tri.reshape(-1, 3), dtype=wp.vec3f, device=device))  # in place, no refit
    return mesh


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
        self._sets: list[dict] = []
        self._struct = None

    def slot(self, geom: int) -> int:
        key = (int(self.model.geom_type[geom]), int(self.model.geom_dataid[geom]))
        if key not in self._keys:
            self._keys.append(key)
            self._sets.append(self._build(key))
            self._struct = None
        return self._keys.index(key)

    def radii(self, slots: np.ndarray) -> np.ndarray:
        """Bounding-sphere radius of each set about its geom's origin (0 where ``slots`` is -1)."""
        radius = np.array([s["radius"] for s in self._sets] + [0.0])
        return radius[np.where(slots >= 0, slots, -1)]

    def extents(self, slots: np.ndarray) -> np.ndarray:
        """(n, 3) largest |vertex coordinate| of each set per axis of its geom's frame (0 where -1)."""
        extent = np.array([np.abs(s["vert"]).max(axis=0, initial=0.0) for s in self._sets] + [np.zeros(3)])
        return extent[np.where(slots >= 0, slots, -1)]

    def refresh(self) -> None:
        """Rebuild every height field whose samples or size changed since it was built."""
        m = self.model
        for k, (geom_type, asset) in enumerate(self._keys):
            if geom_type != GEOM_HFIELD:
                continue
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
                     "shape": (0, 0), "samples": np.zeros(0)}
        else:
            nrow, ncol = int(m.hfield_nrow[asset]), int(m.hfield_ncol[asset])
            if nrow < 2 or ncol < 2:
                raise ValueError(f"height field {asset} has {nrow} x {ncol} samples; raysensor needs at least 2 x 2")
            vert, face = hfield_triangles(m, asset)
            size = m.hfield_size[asset].astype(np.float64)
            adr = m.hfield_adr[asset]
            entry = {"radius": float(np.linalg.norm([size[0], size[1], max(size[2], size[3])])), "size": size,
                     "shape": (nrow, ncol), "samples": m.hfield_data[adr:adr + nrow * ncol].astype(np.float64)}
        entry["vert"], entry["face"] = np.asarray(vert, np.float64), face
        entry["mesh"] = _watertight_mesh(np.asarray(vert, np.float32), face, self._device) if len(face) else None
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
        a = self._assets_type()
        # a set without faces (an empty mesh) gets id 0 and is never queried: its geom has no triangles
        a.mesh = wp.array(np.array([s["mesh"].id if s["mesh"] else 0 for s in self._sets] or [0], np.uint64),
                          dtype=wp.uint64, device=dev)
        a.face_adr = wp.array(face_adr[:-1].astype(np.int32) if self._sets else np.zeros(1, np.int32),
                              dtype=wp.int32, device=dev)
        a.vert = wp.array(np.concatenate(verts).astype(dt), dtype=scalar_vec3, device=dev)
        a.face = wp.array(np.concatenate(faces).astype(np.int32), dtype=wp.vec3i, device=dev)
        a.hfield_size = wp.array(np.array([s["size"] for s in self._sets] or [np.zeros(4)], dt), dtype=scalar_vec4,
                                 device=dev)
        a.hfield_shape = wp.array(np.array([(*s["shape"], sample_adr[k]) for k, s in enumerate(self._sets)]
                                           or [(0, 0, 0)], np.int32), dtype=wp.vec3i, device=dev)
        a.hfield_data = wp.array(np.concatenate(samples).astype(dt), dtype=self._scalar, device=dev)
        self._keep = [s["mesh"] for s in self._sets]  # the wp.Mesh objects must outlive their ids
        return a
