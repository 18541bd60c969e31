"""The constants every kernel module shares: MuJoCo's geom-type ids and the registry of the types
raysensor casts against, mj_ray's thresholds, the precisions and the tile sizes."""

from typing import Callable, NamedTuple

import mujoco
import numpy as np
import warp as wp

PRECISIONS = {"float32": (wp.float32, np.float32), "float64": (wp.float64, np.float64)}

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
    """What the kernel factory needs to know of a MuJoCo geom type."""

    name: str
    bounded: bool  # False: tested by every ray (planes); True: culled by the culling tree
    # host: bounding-sphere radius about geom_xpos from geom_size (n, 3) and each geom's triangle-set
    # radius (n,) (meshes and height fields; 0 for the others)
    rbound: Callable[[np.ndarray, np.ndarray], np.ndarray]
    # host: half-sizes (n, 3) of the box about geom_xpos, in the geom's frame, that holds it (a mesh's:
    # mj_ray's pre-test box), from geom_size; inf where the type has none
    box: Callable[[np.ndarray], np.ndarray] = lambda s: np.full(s.shape, np.inf)


GEOM_TYPES: dict[int, GeomType] = {
    GEOM_PLANE: GeomType("plane", False, lambda s, r: np.full(len(s), np.inf)),
    GEOM_SPHERE: GeomType("sphere", True, lambda s, r: s[:, 0]),
    GEOM_CAPSULE: GeomType("capsule", True, lambda s, r: s[:, 0] + s[:, 1],
                           lambda s: np.stack([s[:, 0], s[:, 0], s[:, 1] + s[:, 0]], axis=1)),
    GEOM_ELLIPSOID: GeomType("ellipsoid", True, lambda s, r: s.max(axis=1), lambda s: s),
    GEOM_CYLINDER: GeomType("cylinder", True, lambda s, r: np.hypot(s[:, 0], s[:, 1]),
                            lambda s: np.stack([s[:, 0], s[:, 0], s[:, 1]], axis=1)),
    GEOM_BOX: GeomType("box", True, lambda s, r: np.linalg.norm(s, axis=1), lambda s: s),
    GEOM_MESH: GeomType("mesh", True, lambda s, r: r, lambda s: np.maximum(s, 0.0)),
    GEOM_HFIELD: GeomType("hfield", True, lambda s, r: r),
}


def geom_name(geom_type: int) -> str:
    """MuJoCo's name of a geom type, lower case: "sphere", "hfield"."""
    return mujoco.mjtGeom(geom_type).name.removeprefix("mjGEOM_").lower()


# Tile sizes. The cast: a thread takes a tile of rays in lanes, TILE_COLS times a device's tile rows
# (tile_rows): 64 on the CPU, where 64 beat 32; 32 on CUDA, whose threads run no vector lanes (not
# measured there). An image's tile can be a block of TILE_COLS x rows pixels, whose rays make a narrower
# cone than a row's: it culls better in images narrower than BLOCKS_BELOW_WIDTH, and in wider ones of
# scenes of more than BLOCKS_ABOVE bounded geoms (in those of fewer, the rows' loads cost more than the
# cone saves). The measurements behind these constants: docs/benchmarks.md, "Tuning constants".
TILE_COLS = 8
TILE_ROWS_CPU, TILE_ROWS_CUDA = 8, 4
LANE_GROUP = 8  # lanes a mesh walk tests together, or skips when none of them met a node's parent (a block's row)
BLOCKS_BELOW_WIDTH = 320
BLOCKS_ABOVE = 16
EFFECTS_TILE = 16  # rays per thread of the effects kernel
LEAF = 4  # geoms per leaf of the culling tree
CULL_ABOVE = 6  # culling costs scalar cone tests per tile: below this many geoms testing all in lanes is faster
LEAF_TRIANGLES = 4  # triangles per leaf of a triangle set's BVH (assets.triangle_bvh)
BVH_DEPTH = 64  # the deepest a triangle set's BVH may be: the walk's stack
HFIELD_BLOCK = 8  # a height field's cells per side of a block, whose sample range the sweep tests first


def tile_rows(device: wp.Device) -> int:
    """The rows of a tile on ``device``: its lanes are TILE_COLS times as many."""
    return TILE_ROWS_CPU if device.is_cpu else TILE_ROWS_CUDA
