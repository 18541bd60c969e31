"""The model side of a scene: which geoms rays can hit (a table per visibility mask), their sizes and
triangle sets as the model has them now, and the kernel variants compiled for them."""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import NamedTuple

import mujoco
import numpy as np
import warp as wp

from ..checks import NGROUP
from ..kernels.assets import TriangleSets, assets_struct
from ..kernels.cast import cast_structs, ray_kernel
from ..kernels.types import CULL_ABOVE, GEOM_HFIELD, GEOM_MESH, GEOM_PLANE, GEOM_SPHERE, GEOM_TYPES, PRECISIONS, geom_name, \
    tile_rows


def geom_mask(model: mujoco.MjModel, geomgroup=None, flg_static: bool = True, bodyexclude: int = -1) -> np.ndarray:
    """Boolean mask over geoms that mj_ray would test with these filters (any geom type)."""
    matid = model.geom_matid
    alpha = np.where(matid < 0, model.geom_rgba[:, 3], model.mat_rgba[np.maximum(matid, 0), 3] if model.nmat else 0)
    mask = alpha != 0
    if geomgroup is not None:
        group = np.clip(model.geom_group, 0, NGROUP - 1)
        mask &= geomgroup[group] != 0
    if not flg_static:
        mask &= model.body_weldid[model.geom_bodyid] != 0
    if bodyexclude >= 0:
        mask &= model.geom_bodyid != bodyexclude
    return mask


def unchanged(kept: np.ndarray, now: np.ndarray) -> bool:
    """Whether array ``now`` holds what ``kept`` (a copy of it, same dtype) held: their bytes compared,
    quicker than ``np.array_equal`` on small arrays, and a NaN equal to itself."""
    return kept.shape == now.shape and kept.tobytes() == now.tobytes()


class Shape(NamedTuple):
    """What a cast needs of the model's geom sizes, for one table (see :meth:`Geometry.shape`)."""

    assets: object  # the kernel's triangle sets
    geom_size: np.ndarray  # the model's, when this was made
    geom_rbound: np.ndarray
    own: np.ndarray  # (n,) each geom's bounding radius for its shape and size now
    box: np.ndarray  # (n, 3) the half-sizes of the box in its frame that holds it (GeomType.box)
    model: object  # the kernel's Model struct
    clipped: bool
    sphere_radius: np.ndarray  # (k,) the radii of the table's spheres (GeomTable.spheres)


class GeomTable:
    """The geoms a Scene casts against for one visibility mask: planes first, then the bounded geoms
    (ids ascending in each part), and the kernel specialised on the types present."""

    def __init__(self, geometry: "Geometry", mask: np.ndarray) -> None:
        model, types = geometry.model, geometry.model.geom_type
        supported = np.isin(types, list(GEOM_TYPES))
        unbounded = [t for t, g in GEOM_TYPES.items() if not g.bounded]
        first = mask & supported & np.isin(types, unbounded)
        rest = mask & supported & ~np.isin(types, unbounded)
        self.ids = np.concatenate([np.flatnonzero(first), np.flatnonzero(rest)]).astype(np.int32)
        self.nplane = int(first.sum())
        self.nbounded = int(rest.sum())
        self.types = tuple(sorted({int(t) for t in types[self.ids]}))
        self.skipped = {geom_name(t): int(n) for t, n in zip(*np.unique(types[mask & ~supported], return_counts=True))}
        tri = np.isin(types[self.ids], [GEOM_MESH, GEOM_HFIELD])
        self.dataid = np.full(len(self.ids), -1, np.int32)
        self.dataid[tri] = geometry.sets.slots(self.ids[tri])
        # a mesh or height field costs far more than a tile's cone test: cull them however few
        self.cull = self.nbounded > CULL_ABOVE or bool(np.isin(types[self.ids], [GEOM_MESH, GEOM_HFIELD]).any())
        dev = geometry.device
        self.geom_type_host = types[self.ids]
        self.spheres = np.flatnonzero(self.geom_type_host == GEOM_SPHERE)  # table indices
        self.geom_type = wp.array(self.geom_type_host.astype(np.int32), dtype=wp.int32, device=dev)
        self.geom_id = wp.array(self.ids, dtype=wp.int32, device=dev)
        index = np.zeros(max(model.ngeom, 1), np.int32)
        index[self.ids] = np.arange(len(self.ids))
        self.geom_table = wp.array(index, dtype=wp.int32, device=dev)
        self.geom_bodyid = wp.array(model.geom_bodyid[self.ids].astype(np.int32), dtype=wp.int32, device=dev)
        self.geom_dataid = wp.array(self.dataid, dtype=wp.int32, device=dev)
        self.device = dev
        self._kernels: dict[tuple, wp.Kernel] = {}  # loaded variants (see ray_kernel)

    @functools.lru_cache(maxsize=4)
    def flat_tree(self, nworld: int) -> tuple:
        """The tree of a table that does not cull, in :meth:`~raysensor.scene.poses.Posing.tree`'s form: every bounded geom in
        table order, no nodes."""
        k0, nb = self.nplane, self.nbounded
        return (np.ascontiguousarray(np.broadcast_to(np.arange(k0, k0 + nb, dtype=np.int32), (nworld, nb))),
                np.zeros((nworld, 0, 3)), np.zeros((nworld, 0)), np.zeros((nworld, 2, 3)), np.full((nworld, 2, 3), -np.inf))

    def kernel(self, geometry: "Geometry", exclude_per_ray: bool = False, moving: bool = False,
               clipped: bool = False, sphere_gap: bool = False, effects: tuple | None = None,
               segmented: bool = False) -> wp.Kernel:
        """The cast kernel for this table and these options (see :func:`raysensor.kernels.cast.ray_kernel`),
        compiled and loaded once."""
        key = (self.cull, geometry.tests is not None, exclude_per_ray, moving, clipped, sphere_gap, effects, segmented)
        kernel = self._kernels.get(key)
        if kernel is None:
            kernel = ray_kernel(geometry.precision, self.types or (GEOM_PLANE,), geometry.method, cull=self.cull,
                                count_tests=key[1], exclude_per_ray=exclude_per_ray, moving=moving, clipped=clipped,
                                sphere_gap=sphere_gap, effects=effects, segmented=segmented,
                                rows=tile_rows(geometry.device))
            # load before any threaded launch, so it is built once (a CPU launch uses block_dim 1)
            kernel.module.load(geometry.device, 1 if geometry.device.is_cpu else None)
            self._kernels[key] = kernel
        return kernel


class Geometry:
    """The model side of a Scene: the model and its filters (mj_ray's ``geomgroup``, ``flg_static``,
    ``bodyexclude``, checked by the Scene), the tables per visibility mask, the triangle sets, and
    the kernel's Model struct per table for the sizes as they are now."""

    def __init__(self, model: mujoco.MjModel, geomgroup, flg_static: bool, bodyexclude: int, precision: str,
                 device: wp.Device, method: str) -> None:
        self.model, self.geomgroup, self.flg_static, self.bodyexclude = model, geomgroup, flg_static, bodyexclude
        self.precision, self.device, self.method = precision, device, method
        self.scalar, self.np_dtype = PRECISIONS[precision]
        self.structs = cast_structs(precision)
        self.sets = TriangleSets(model, assets_struct(self.scalar), self.scalar, device)
        self.tests = None  # the benchmark's per-tile test counts (see bench.common.geom_tests_per_ray)
        self._tables: dict[bytes, GeomTable] = {}
        self._shapes: dict[GeomTable, Shape] = {}
        self._visible: tuple = ((), None)  # (what geom_mask read, its mask), so that an unchanged model is not read again

    def owns(self, table: GeomTable) -> bool:
        """Whether ``table`` is one of this geometry's (a state made by this Scene)."""
        return any(t is table for t in self._tables.values())

    def table(self, geomexclude: Sequence[int] = ()) -> GeomTable:
        """The table for the model's visibility and groups as they are now, without the geoms
        ``geomexclude`` (ids)."""
        m = self.model
        read = (m.geom_rgba.tobytes(), m.geom_matid.tobytes(), m.mat_rgba.tobytes(), m.geom_group.tobytes())
        seen, mask = self._visible
        if read != seen:
            mask = geom_mask(m, self.geomgroup, self.flg_static, self.bodyexclude)
            self._visible = (read, mask)
        if len(geomexclude):
            mask = mask.copy()
            mask[list(geomexclude)] = False
        key = mask.tobytes()
        table = self._tables.get(key)
        if table is None:
            table = self._tables[key] = GeomTable(self, mask)
        return table

    def shape(self, table: GeomTable) -> Shape:
        """What the cast needs of the model's geom sizes and triangle sets, rebuilt when they change."""
        self.sets.refresh()
        model, assets, cached = self.model, self.sets.assets(), self._shapes.get(table)
        if (cached is not None and cached.assets is assets and unchanged(cached.geom_size, model.geom_size)
                and unchanged(cached.geom_rbound, model.geom_rbound)):
            return cached
        ids = table.ids
        size = model.geom_size[ids]
        own = np.zeros(len(ids))  # the bounding radius of each geom's shape as it is now
        box = np.full((len(ids), 3), np.inf)
        set_radius = self.sets.radii(table.dataid)
        types = model.geom_type[ids]
        for t in table.types:
            of = np.flatnonzero(types == t)
            own[of] = GEOM_TYPES[t].rbound(size[of], set_radius[of])
            box[of] = GEOM_TYPES[t].box(size[of])
        # mj_ray skips a geom whose bounding sphere (geom_rbound, when > 0) the ray's line misses (see
        # kernels.primitives.within_rbound): a geom grown at run time without its rbound is clipped by it, so it
        # needs the test (cut); a geom inside its rbound passes it wherever it is hit
        rb = model.geom_rbound[ids]
        cut = np.where((rb > 0) & (rb < own), rb, -1.0)
        dev, s, dt = self.device, self.scalar, self.np_dtype
        tables = self.structs.Model()
        tables.nplane = table.nplane
        tables.geom_type, tables.geom_id, tables.geom_table = table.geom_type, table.geom_id, table.geom_table
        tables.geom_bodyid, tables.geom_dataid = table.geom_bodyid, table.geom_dataid
        tables.geom_size = wp.array(size.astype(dt), dtype=wp.types.vector(3, s), device=dev)
        tables.geom_rbound = wp.array(cut.astype(dt), dtype=s, device=dev)
        tables.assets = assets
        shape = self._shapes[table] = Shape(assets, model.geom_size.copy(), model.geom_rbound.copy(), own, box,
                                             tables, bool((cut >= 0).any()), size[table.spheres, 0])
        return shape
