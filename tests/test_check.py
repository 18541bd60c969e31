"""The checker itself: it passes raysensor's answers and catches wrong ones."""

import mujoco
import numpy as np
import pytest
from scenes import random_rays, random_scene

import raysensor as rs
from raysensor.check import AGREE, WRONG_DIST, WRONG_GEOM, check, compare, mj_ray_reference


@pytest.fixture(scope="module")
def case():
    model, data = random_scene(5)
    pnt, vec, kind = random_rays(model, data, np.random.default_rng(5), 3000)
    return model, data, pnt, vec, kind, mj_ray_reference(model, data, pnt, vec)


def test_check_passes_raysensor(case):
    model, data, pnt, vec, *_ = case
    result = check(model, data, pnt, vec)
    assert result.ok, result.summary()
    assert "3000 rays" in result.summary()


def test_catches_wrong_distance_and_geom(case):
    model, data, pnt, vec, kind, ref = case
    hits = rs.ray(model, data, pnt, vec)
    clear = np.flatnonzero((compare(model, data, pnt, vec, hits, ref).status == AGREE) & (ref.geomid >= 0)
                           & (kind == 0))[:20]
    dist = hits.dist.copy()
    dist[clear[:10]] *= 1.001  # a 0.1% error is far outside float32 rounding
    geomid = hits.geomid.copy()
    geomid[clear[10:]] = -1  # dropped hits well inside a silhouette
    status = compare(model, data, pnt, vec, rs.RayHits(dist, geomid, hits.normal), ref).status
    assert np.all(status[clear[:10]] == WRONG_DIST)
    assert np.all(status[clear[10:]] == WRONG_GEOM)


def test_reference_refuses_zero_vector():
    model = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size="1"/></worldbody></mujoco>')
    data = mujoco.MjData(model)
    with pytest.raises(ValueError, match="vec must be finite"):
        mj_ray_reference(model, data, [0, 0, 5], [[0, 0, -1], [0, 0, 0]])


def test_a_long_capsules_seam_where_mj_ray_cracks_is_in_band():
    """Rays through the seam of a 143 m capsule's cap and side from 250 m away: mj_ray's b^2 - ac
    loses ~|f|^2 u / r there and misses some that raysensor (whose parts overlap by a rounding) hits.
    In float64 that is mj_ray's rounding, not a wrong geom; a miss well inside the capsule still is."""
    from geom_scenes import TYPES, aimed_rays, random_geom_scene

    from raysensor.check import without_geoms

    model, data = random_geom_scene(4)
    g = 6
    assert model.geom_type[g] == TYPES["capsule"] and model.geom_size[g, 1] > 70
    pnt, vec, _, _ = aimed_rays(model, data, np.random.default_rng(list(TYPES).index("capsule")), 400, geoms=[g])
    alone = without_geoms(model, np.setdiff1d(np.arange(model.ngeom), [g]))
    ref = mj_ray_reference(alone, data, pnt, vec)
    scene = rs.Scene(alone, precision="float64")
    scene.update(data)
    hits = scene.cast(pnt, vec)
    cracked = (hits.geomid == g) & (ref.geomid < 0)
    assert cracked.sum() >= 3  # the case has teeth: mj_ray misses where raysensor hits
    result = compare(alone, data, pnt, vec, hits, ref, "float64")
    assert result.ok, result.summary()
    facing = np.abs(np.einsum("ij,ij->i", hits.normal, vec / np.linalg.norm(vec, axis=1, keepdims=True))) > 0.5
    inside = np.flatnonzero((ref.geomid == g) & (hits.geomid == g) & facing)[:5]  # far from any silhouette
    assert len(inside) == 5
    geomid = hits.geomid.copy()
    geomid[inside] = -1
    dropped = compare(alone, data, pnt, vec, rs.RayHits(hits.dist, geomid, hits.normal), ref, "float64")
    assert np.all(dropped.status[inside] == WRONG_GEOM)
