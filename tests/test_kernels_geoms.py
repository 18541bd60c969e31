"""Each geom type's ``ray_<type>`` / ``normal_<type>`` (raysensor.kernels.geoms) alone, in a one-geom
test kernel, against mj_ray on that geom alone, in both precisions: the rays of geom_scenes.aimed_rays
(aimed at the type's hard spots) at every geom of the type in two random scenes and the all-types
model; planes get rays of their own. The registry and the method hook too."""

import functools

import mujoco
import numpy as np
import pytest
import warp as wp
from geom_scenes import TYPES, aimed_rays, all_types_model, random_geom_scene

import raysensor as rs
from raysensor.check import compare, mj_ray_reference, without_geoms
from raysensor.kernels.assets import TriangleSets, assets_struct
from raysensor.kernels.geoms import METHODS, NORMALS, RAYS, ray_sphere, ray_sphere_gap, register_method
from raysensor.kernels.types import GEOM_PLANE, GEOM_SPHERE, GEOM_TYPES, PRECISIONS
from raysensor.scene import RayHits, geom_mask

RAYS_PER_GEOM = 300


@functools.cache
def probe(precision: str, ray_fn: wp.Function, normal_fn: wp.Function) -> wp.Kernel:
    """A kernel casting each ray at one geom by ``ray_fn`` alone: distance in units of |vec| (-1 on a
    miss) and ``normal_fn``'s normal. As the cast kernel does, coordinates are recentred on the ray's
    origin: ``pos[i]`` is the geom's centre from ray i's origin, ``rot`` its local axes as rows."""
    scalar = PRECISIONS[precision][0]
    vec3, mat33 = wp.types.vector(3, scalar), wp.types.matrix((3, 3), scalar)

    @wp.kernel(module="unique", enable_backward=False, module_options={"fuse_fp": False})
    def cast_one(pos: wp.array(dtype=vec3), vec: wp.array(dtype=vec3), rot: mat33, size: vec3, data: int,
                 assets: assets_struct(scalar), dist: wp.array(dtype=scalar), normal: wp.array(dtype=vec3)):
        i = wp.tid()
        length = wp.length(vec[i])
        u = vec[i] / length
        t, part = ray_fn(vec3(), u, length, scalar(wp.inf), pos[i], rot, size, data, assets)
        dist[i] = scalar(-1.0)
        normal[i] = vec3()
        if t < scalar(wp.inf):
            dist[i] = t / length
            normal[i] = normal_fn(vec3(), u, t, pos[i], rot, size, part, data, assets)

    return cast_one


def cast_geom(model, data, g: int, pnt, vec, precision: str, ray_fn=None) -> RayHits:
    """Geom g of ``model`` hit by its type's function alone (or ``ray_fn``), as a RayHits of that geom."""
    scalar, dtype = PRECISIONS[precision]
    vec3, mat33 = wp.types.vector(3, scalar), wp.types.matrix((3, 3), scalar)
    gt = int(model.geom_type[g])
    sets = TriangleSets(model, assets_struct(scalar), scalar, wp.get_device("cpu"))
    slot = sets.slots([g])[0] if model.geom_dataid[g] >= 0 else -1
    n = len(vec)
    dist, normal = wp.zeros(n, dtype=scalar), wp.zeros(n, dtype=vec3)
    rot = data.geom_xmat[g].reshape(3, 3).T  # rows: the local axes
    wp.launch(probe(precision, ray_fn or RAYS[gt], NORMALS[gt]), n,
              inputs=[wp.array((data.geom_xpos[g] - pnt).astype(dtype), dtype=vec3), wp.array(vec.astype(dtype), dtype=vec3),
                      mat33(*rot.ravel()), vec3(*model.geom_size[g]), slot, sets.assets(), dist, normal], device="cpu")
    d = dist.numpy().astype(np.float64)
    return RayHits(d, np.where(d >= 0, g, -1).astype(np.int32), normal.numpy().astype(np.float64))


def plane_rays(model, data, g: int, rng: np.random.Generator, n: int):
    """Rays from both sides of plane g at points on it, inside and past its size, and some parallel ones."""
    rot = data.geom_xmat[g].reshape(3, 3)
    half = np.where(model.geom_size[g, :2] > 0, model.geom_size[g, :2], 5.0)
    target = data.geom_xpos[g] + (rng.uniform(-1.3, 1.3, (n, 2)) * half) @ rot[:, :2].T
    pnt = target + rng.normal(size=(n, 3)) * 3
    vec = target - pnt
    vec[: n // 10] = np.cross(rot[:, 2], rng.normal(size=(n // 10, 3)))  # along the plane
    return pnt, vec


def scenes():
    for seed in (0, 1, 3, 4):
        yield random_geom_scene(seed)
    model = all_types_model()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    yield model, data


@pytest.mark.parametrize("precision", ["float32", "float64"])
@pytest.mark.parametrize("name", list(TYPES))
def test_each_geom_function_alone_agrees_with_mj_ray(name, precision):
    rng = np.random.default_rng(list(TYPES).index(name))
    tested = 0
    for model, data in scenes():
        for g in np.flatnonzero((model.geom_type == TYPES[name]) & geom_mask(model)):  # those mj_ray sees
            if name == "plane":
                pnt, vec = plane_rays(model, data, g, rng, RAYS_PER_GEOM)
            else:
                pnt, vec, _, _ = aimed_rays(model, data, rng, RAYS_PER_GEOM, geoms=[g])
            alone = without_geoms(model, np.setdiff1d(np.arange(model.ngeom), [g]))
            ref = mj_ray_reference(alone, data, pnt, vec)
            hits = cast_geom(model, data, int(g), pnt, vec, precision)
            cmp = compare(alone, data, pnt, vec, hits, ref, precision)
            assert cmp.ok, f"geom {g}: {cmp.summary()}"
            assert (hits.geomid >= 0).mean() > 0.2  # the rays have teeth
            tested += 1
    assert tested >= 2


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_the_sphere_with_no_gap_is_the_sphere(precision):
    """ray_sphere_gap with a NaN gap (size[1]) takes no other path than ray_sphere: the same bits."""
    model, data = random_geom_scene(5, types=["sphere"])
    g = int(np.flatnonzero(model.geom_type == GEOM_SPHERE)[0])
    pnt, vec, _, _ = aimed_rays(model, data, np.random.default_rng(0), RAYS_PER_GEOM, geoms=[g])
    plain = cast_geom(model, data, g, pnt, vec, precision, ray_sphere)
    size = model.geom_size.copy()
    model.geom_size[g, 1] = np.nan
    gap = cast_geom(model, data, g, pnt, vec, precision, ray_sphere_gap)
    model.geom_size[:] = size
    assert np.array_equal(plain.dist, gap.dist) and np.array_equal(plain.normal, gap.normal)


def test_the_registry_holds_every_type_once():
    assert RAYS.keys() == NORMALS.keys() == GEOM_TYPES.keys()
    assert len(set(RAYS.values())) == len(set(NORMALS.values())) == len(RAYS)


def test_methods_are_registered_by_name():
    import raysensor.bench  # noqa: F401 (registers "textbook")

    assert {"stable", "textbook"} <= METHODS.keys()
    model = all_types_model()
    rs.Scene(model, method="textbook")
    with pytest.raises(ValueError, match="method must be one of"):
        rs.Scene(model, method="nonesuch")
    with pytest.raises(ValueError, match="unknown geom types"):
        register_method("nonesuch", {-7: ray_sphere})
    with pytest.raises(ValueError, match="registered already"):
        register_method("textbook", {GEOM_PLANE: ray_sphere})
    assert "nonesuch" not in METHODS
