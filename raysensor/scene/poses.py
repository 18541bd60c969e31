"""The data side of a scene: the geoms' poses read from MjData, one state per update (or per call),
with the culling tree fitted to them."""

from __future__ import annotations

import math
from typing import NamedTuple

import mujoco
import numpy as np

from ..kernels.bvh import morton_order, refit_tree
from ..guards import warn
from .tables import Geometry, GeomTable, Shape, unchanged


class Poses(NamedTuple):
    """The geoms' state for casting, made by :meth:`Scene.posed` (or :meth:`Scene.update`) from one
    MjData or a batch; immutable, so that several threads can cast with their own."""

    table: GeomTable
    nworld: int
    batched: bool
    xpos: np.ndarray  # (W, n, 3) float64 world-frame centres, table order
    xpos_end: np.ndarray | None  # with two states: (W, n, 3)
    clipped: bool  # some geom has mj_ray's bounding-sphere test (see Geometry.shape)
    spheres: tuple | None  # the spheres' centres (W, k, 3), radii (k,), squared radii (k,) or (W, k): -inf moving
    model: object  # the kernel's Model struct (kernels.cast.cast_structs) for the model's sizes then
    data: dict  # the kernel's Data fields (numpy arrays): poses and culling tree


class Posing:
    """Makes a Scene's states: reads each world's geom poses, keeps each table's culling tree (its leaf
    order made once, refitted to each state) and warns once per geom whose pose is not finite."""

    def __init__(self, geometry: Geometry) -> None:
        self.geometry = geometry
        self._trees: dict = {}  # table -> (leaf order, key, tree): its culling tree and the poses it fits
        self._warned: set[int] = set()

    def posed(self, worlds: list[mujoco.MjData], ends: list[mujoco.MjData] | None, batched: bool,
              table: GeomTable) -> Poses:
        """The state of ``worlds`` (checked MjData of the model; ``ends``: the same worlds later, or
        None) for the geoms of ``table``."""
        shape = self.geometry.shape(table)
        ids = table.ids
        xpos, xmat = read_poses(worlds, ids)
        finite = finite_poses(xpos, xmat)
        xpos_end = quat = quat_end = None
        if ends is not None:
            xpos_end, xmat_end = read_poses(ends, ids)
            finite_end = finite_poses(xpos_end, xmat_end)
            finite = finite_end if finite is None else finite if finite_end is None else finite & finite_end
            quat, quat_end = warp_quats(xmat), warp_quats(xmat_end)
        if finite is not None:
            self._warn_nonfinite(ids[~finite.all(axis=0)])
        tree_geom, tree_pos, tree_radius, node_pos, node_half = self.tree(table, shape, xpos, xmat, xpos_end, finite)
        state = dict(geom_xpos=xpos, geom_rot=np.ascontiguousarray(np.swapaxes(xmat, -1, -2)), tree_geom=tree_geom,
                     tree_pos=tree_pos, tree_radius=tree_radius, node_pos=node_pos, node_half=node_half)
        if ends is not None:
            state.update(geom_xpos_end=xpos_end, geom_xquat=quat, geom_xquat_end=quat_end)
        for a in state.values():
            a.setflags(write=False)  # a state's arrays never change: casts bind each once (kernels.launch._Slot)
        return Poses(table, len(worlds), batched, xpos, xpos_end, shape.clipped,
                     self.spheres(table, shape, xpos, xpos_end), shape.model, state)

    def spheres(self, table: GeomTable, shape: Shape, xpos: np.ndarray, xpos_end: np.ndarray | None) -> tuple | None:
        """What :func:`~raysensor.scene.casting.sphere_gaps` reads of a state: None where it needs nothing (no spheres, or the
        textbook method, kept as it is to show its cost)."""
        if not len(table.spheres) or self.geometry.method != "stable":
            return None
        centre = xpos[:, table.spheres]
        radius = shape.sphere_radius
        radius2 = radius * radius
        if xpos_end is not None:
            radius2 = np.where(np.all(xpos_end[:, table.spheres] == centre, axis=-1), radius2, -np.inf)
        return centre, radius, radius2

    def _warn_nonfinite(self, geoms: np.ndarray) -> None:
        new = [int(g) for g in geoms if int(g) not in self._warned]
        if new:
            self._warned.update(new)
            names = [mujoco.mj_id2name(self.geometry.model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"#{g}" for g in new]
            warn(f"geom(s) {', '.join(names)} have a non-finite pose (geom_xpos / geom_xmat); rays pass through "
                 "them, as in mj_ray")

    def tree(self, table: GeomTable, shape: Shape, xpos, xmat, xpos_end, finite) -> tuple:
        """The bounded geoms' culling tree, as the kernel's Data holds it: (tree_geom (W, nb) table
        indices in tree order, their bounding spheres' centres (W, nb, 3) and radii (W, nb), the
        nodes' boxes' centres and half-sizes (W, 2L, 3)); a trivial one without culling. The leaf
        order is made once per table and world count (along a Morton curve of the first poses) and
        the tree refitted to each state: kept while the geoms stand still."""
        nw, k0 = len(xpos), table.nplane
        if not table.cull:
            return table.flat_tree(nw)
        pos, rot = xpos[:, k0:], xmat[:, k0:]
        move = None if xpos_end is None else xpos_end[:, k0:] - pos
        rbound = shape.own
        key = (rbound, pos, rot, move, finite)  # rbound: Geometry.shape's array, the same object while sizes are
        cached = self._trees.get(table)
        fresh = cached is None or len(cached[0]) != nw
        if not fresh and cached[1][0] is rbound and all(
                (a is None and b is None) or (a is not None and b is not None and unchanged(a, b))
                for a, b in zip(cached[1][1:], key[1:])):
            return cached[2]
        # a moving geom's path stays inside its bounding sphere at the midpoint, grown by half the move
        # (and its box, which turns on the way, is left to the sphere); a geom with a non-finite pose is
        # left out of the tree (radius -inf)
        radius = rbound[k0:][None]  # (1, nb): the same for every world
        centre, box = pos, shape.box[k0:]
        if move is not None:
            radius, centre = radius + np.linalg.norm(move, axis=-1) / 2, pos + move / 2
            box = np.inf
        if finite is not None:
            ok = finite[:, k0:]
            radius, centre = np.where(ok, radius, -np.inf), np.where(ok[..., None], centre, 0.0)
        if fresh:
            order = morton_order(centre)
            tree_geom = order + np.int32(k0)
            for a in (order, tree_geom):
                a.setflags(write=False)  # kept: launches bind them once (kernels.launch._Slot)
        else:
            order, tree_geom = cached[0], cached[2][0]
        tree = (tree_geom, *refit_tree(order, centre, radius, rot, box))
        self._trees[table] = (order, key, tree)
        return tree


def read_poses(worlds: list[mujoco.MjData], ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(geom_xpos (W, n, 3), geom_xmat (W, n, 3, 3)) of the geoms ``ids`` in each world."""
    if len(worlds) == 1:
        return worlds[0].geom_xpos[ids][None], worlds[0].geom_xmat[ids].reshape(1, -1, 3, 3)
    return (np.stack([d.geom_xpos[ids] for d in worlds]),
            np.stack([d.geom_xmat[ids] for d in worlds]).reshape(len(worlds), -1, 3, 3))


def finite_poses(xpos: np.ndarray, xmat: np.ndarray) -> np.ndarray | None:
    """(W, n) which geoms have a finite pose, or None if all have (the common case, told by two sums)."""
    if math.isfinite(xpos.sum() + xmat.sum()):
        return None
    return np.isfinite(xpos).all(axis=2) & np.isfinite(xmat).all(axis=(2, 3))


def warp_quats(xmat: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) -> unit quaternions (..., 4) in Warp's (x, y, z, w) order."""
    flat = xmat.reshape(-1, 9)
    out = np.empty((len(flat), 4))
    for k, m in enumerate(flat):
        mujoco.mju_mat2Quat(out[k], m)  # (w, x, y, z)
    return np.roll(out, -1, axis=1).reshape(*xmat.shape[:-2], 4)
