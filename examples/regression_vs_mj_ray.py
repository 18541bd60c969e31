"""A regression test of your own model against MuJoCo's mj_ray, to copy into your test suite.

Run directly:   python examples/regression_vs_mj_ray.py [MODEL.xml]
or with pytest: RAYSENSOR_MODEL=MODEL.xml python -m pytest -q examples/regression_vs_mj_ray.py

Without a model it uses raysensor's built-in demo scene (planes, spheres, capsules, boxes, a
cylinder and meshes). Each test casts with raysensor and with mj_ray and judges the difference with
raysensor's tolerance model (``raysensor.check.compare``): float32 rounding is allowed, nothing else.
"""

import os
import sys

import mujoco
import numpy as np

import raysensor as rs
from raysensor.bench.models import DEMO_XML
from raysensor.check import check, compare, mj_ray_reference


def load() -> tuple[mujoco.MjModel, mujoco.MjData]:
    """The model under test, posed with mj_forward."""
    path = os.environ.get("RAYSENSOR_MODEL")
    model = mujoco.MjModel.from_xml_path(path) if path else mujoco.MjModel.from_xml_string(DEMO_XML)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def test_random_rays_match_mj_ray():
    model, data = load()
    rng = np.random.default_rng(0)
    pnt = rng.uniform(-3, 3, (2000, 3)) + data.xpos.mean(axis=0)
    vec = rng.normal(size=(2000, 3))
    result = check(model, data, pnt, vec)
    assert result.ok, result.summary()


def test_every_site_lidar_matches_mj_ray():
    model, data = load()
    pattern = rs.patterns.spinning(channels=8, vertical_fov=(-30, 10), horizontal_samples=180)
    for site in range(model.nsite):
        lidar = rs.Lidar(model, site, pattern)
        scan = lidar.scan(data)
        vec = pattern.directions @ data.site_xmat[site].reshape(3, 3).T
        # the lidar's own ranges, judged against mj_ray with the tolerance model (the lidar rotates its
        # rays in float32 in the kernel, so they may differ from any host-side cast by rounding)
        hits = rs.RayHits(np.where(scan.hit, scan.range, -1), scan.geomid, scan.normal)
        reference = mj_ray_reference(model, data, data.site_xpos[site], vec, geomexclude=lidar.excluded_geoms(data))
        result = compare(model, data, data.site_xpos[site], vec, hits, reference)
        assert result.ok, f"site {model.site(site).name}: {result.summary()}"


def test_rangefinder_sensors_match_sensordata():
    model, data = load()
    rf = rs.Rangefinders(model)
    np.testing.assert_allclose(rf(data), data.sensordata[rf.sensordata_index], rtol=1e-5, atol=1e-5)


if __name__ == "__main__":
    if len(sys.argv) > 1:
        os.environ["RAYSENSOR_MODEL"] = sys.argv[1]
    tests = [(name, fn) for name, fn in list(globals().items()) if name.startswith("test_") and callable(fn)]
    failed = 0
    for name, fn in tests:
        try:
            fn()
            print(f"PASS {name}")
        except AssertionError as err:
            failed += 1
            print(f"FAIL {name}: {err}")
    print(f"{len(tests) - failed} passed, {failed} failed")
    sys.exit(1 if failed else 0)
