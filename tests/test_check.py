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
