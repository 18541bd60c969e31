"""Hard cases stay stable: each family of raysensor.bench.hard_cases judged against float64 mj_ray with
the tolerance model (raysensor.check), in float32 and float64; property tests with hypothesis."""

from decimal import Decimal, localcontext

import mujoco
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import raysensor as rs
from raysensor.bench import hard_cases
from raysensor.check import AGREE, U32, U64, UNIT_ROUNDOFF, compare, distance_bound, mj_ray_reference, surface_residual

CASES = {case.name: case for case in hard_cases.hard_cases(n=1500, seed=1)}
PLANET = "planet-sized ground sphere from 1 cm above"
FLAT_ELLIPSOID = "flat ellipsoid (1 x 1 x 1e-3) edge-on and face-on"
AT_FEATURES = {"box edges, corners and rays along faces", "cylinder rims, caps and axis-parallel rays",
               "origins inside and on capsule, cylinder, box, ellipsoid, mesh",
               "mesh shared edges and vertices (convex and star)", "height-field cell edges, sides and base"}
NEW_TYPES = {"1 mm x 20 m capsule 200 m away, grazing", FLAT_ELLIPSOID, "mesh slivers (a rod's 1 m x 0.08 mm facets)",
             *AT_FEATURES}
EVERY_NEAR, EVERY_FAR = ("every type, scene and sensor near the origin",
                         "every type, scene and sensor 1e5 m from the origin")
PROPERTY = settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@pytest.fixture(scope="module")
def reference():
    return {name: mj_ray_reference(c.model, c.data, c.pnt, c.vec) for name, c in CASES.items()}


def cast(case, precision="float32", method="stable"):
    scene = rs.Scene(case.model, precision=precision, method=method)
    scene.update(case.data)
    return scene.cast(case.pnt, case.vec)


def impact(case, precision="float32"):
    """For a family with one sphere: the float64 distance from its centre to each ray line, its radius,
    and the silhouette band 4 (u + u64) S of the tolerance model (S = max(|o|, |c|, r, |o - c|))."""
    c, r = case.data.geom_xpos[0], case.model.geom_size[0, 0]
    u = case.vec / np.linalg.norm(case.vec, axis=1, keepdims=True)
    f = np.broadcast_to(case.pnt - c, u.shape)
    h = np.linalg.norm(f - np.sum(f * u, axis=1, keepdims=True) * u, axis=1)
    S = np.maximum.reduce([np.linalg.norm(f + c, axis=1), np.full(len(h), max(np.linalg.norm(c), r)),
                           np.linalg.norm(f, axis=1)])
    return h, r, 4 * (UNIT_ROUNDOFF[precision] + U64) * S


@pytest.mark.parametrize("name", CASES)
def test_float32_within_the_model(name, reference):
    case, ref = CASES[name], reference[name]
    cmp = compare(case.model, case.data, case.pnt, case.vec, cast(case), ref, "float32")
    assert cmp.ok, f"{cmp.summary()}; first failures {cmp.failures[:5]}"
    assert (ref.geomid >= 0).mean() > 0.3


@pytest.mark.parametrize("name", CASES)
def test_float64_within_the_model_and_1e9(name, reference):
    case, ref = CASES[name], reference[name]
    hits = cast(case, "float64")
    cmp = compare(case.model, case.data, case.pnt, case.vec, hits, ref, "float64")
    assert cmp.ok, cmp.summary()
    # rays aimed exactly at edges, corners, rims, vertices or surfaces fall on either side of them in
    # float64 too (within the rounding bands): there fewer rays agree outright
    assert (cmp.status == 0).mean() > (0.8 if name in AT_FEATURES else 0.99), cmp.summary()
    # 1e-9 relative wherever the problem allows it: where the model's float64 bound (with mj_ray's own
    # rounding) is below 1e-9 t. Not at exact tangency, at plane angles under ~4e-6 rad, nor anywhere
    # on the planet or the flat ellipsoid, where mj_ray's float64 quadratic alone is off by more
    # (test_planet_float64_against_exact, test_flat_ellipsoid_float64_against_exact)
    length = np.linalg.norm(case.vec, axis=1)
    t = np.maximum(ref.dist * length, 1e-3)
    agree = (cmp.status == 0) & (ref.geomid >= 0)
    conditioned = agree & (cmp.bound <= 1e-9 * t)
    assert conditioned.sum() > 0.6 * agree.sum() or name in (PLANET, FLAT_ELLIPSOID)
    rel = np.abs(hits.dist - ref.dist) * length / t
    assert np.all(rel[conditioned] < 1e-9)


def exact_sphere(o, v, c, r) -> float:
    """mj_ray's sphere rule in 60-digit decimal arithmetic on the float64 inputs (-1 on a miss)."""
    o, v, c, r = ([Decimal(float(x)) for x in a] for a in (o, v, c, [r]))
    f = [a - b for a, b in zip(o, c)]
    a, b = sum(x * x for x in v), sum(x * y for x, y in zip(f, v))
    disc = b * b - a * (sum(x * x for x in f) - r[0] * r[0])
    if disc < 0:
        return -1.0
    t0, t1 = (-b - disc.sqrt()) / a, (-b + disc.sqrt()) / a
    return float(t0 if t0 >= 0 else t1 if t1 >= 0 else -1)


def test_planet_float64_against_exact(reference):
    """Float64 gets hit/miss right everywhere, and the distance to first order in what computing
    f = o - c in float64 leaves: |f| - r (the 1 cm height) off by ~4 u |c| and b = f.u by ~4 u |f|,
    moving the root t of t^2 + 2 b t + c0 = 0 by dc0 / (2 sqrt(disc)) and db (1 + |b| / sqrt(disc))."""
    case, ref = CASES[PLANET], reference[PLANET]
    c, r = case.data.geom_xpos[0], case.model.geom_size[0, 0]
    hits = cast(case, "float64")
    with localcontext() as ctx:
        ctx.prec = 60
        exact = np.array([exact_sphere(o, v, c, r) for o, v in zip(case.pnt, case.vec)])
    np.testing.assert_array_equal(hits.geomid >= 0, exact >= 0)
    np.testing.assert_array_equal(ref.geomid >= 0, exact >= 0)
    f = case.pnt - c  # the directions are unit vectors
    b, c0 = np.sum(f * case.vec, axis=1), np.sum(f * f, axis=1) - r * r
    root = np.sqrt(np.maximum(b * b - c0, 1e-300))
    height = np.linalg.norm(f, axis=1) - r
    allowed = 4 * U64 * np.linalg.norm(c) / height * np.abs(c0) / (2 * root) \
        + 4 * U64 * np.linalg.norm(f, axis=1) * (1 + np.abs(b) / root)
    hit = exact >= 0
    for dist in (hits.dist, ref.dist):  # raysensor and mj_ray alike
        assert np.all(np.abs(dist - exact)[hit] <= allowed[hit])


def exact_ellipsoid(o, v, c, xmat, size) -> float:
    """mj_ray's ellipsoid (the ray in the geom frame, scaled to the unit sphere) in 60-digit decimal
    arithmetic on the float64 inputs; -1 on a miss."""
    R = [[Decimal(float(x)) for x in row] for row in np.reshape(xmat, (3, 3))]
    o, v, c, s = ([Decimal(float(x)) for x in a] for a in (o, v, c, size))
    f = [sum(R[k][i] * (o[k] - c[k]) for k in range(3)) / s[i] for i in range(3)]
    d = [sum(R[k][i] * v[k] for k in range(3)) / s[i] for i in range(3)]
    a, b = sum(x * x for x in d), sum(x * y for x, y in zip(f, d))
    disc = b * b - a * (sum(x * x for x in f) - 1)
    if disc < 0:
        return -1.0
    t0, t1 = (-b - disc.sqrt()) / a, (-b + disc.sqrt()) / a
    return float(t0 if t0 >= 0 else t1 if t1 >= 0 else -1)


def test_flat_ellipsoid_float64_against_exact(reference):
    """Seen face-on, the 1e-3-flat ellipsoid scaled to the unit sphere puts the origin ~6000 radii
    away: mj_ray's float64 quadratic is then off by ~1e-9 relative (hence the model's allowance for
    mj_ray), raysensor's stable float64 one stays within 1e-11 of a 60-digit reference."""
    case, ref = CASES[FLAT_ELLIPSOID], reference[FLAT_ELLIPSOID]
    hits = cast(case, "float64")
    c, xmat, size = case.data.geom_xpos[0], case.data.geom_xmat[0], case.model.geom_size[0]
    with localcontext() as ctx:
        ctx.prec = 60
        exact = np.array([exact_ellipsoid(o, v, c, xmat, size) for o, v in zip(case.pnt, case.vec)])
    both = (exact > 0) & (hits.geomid == 0) & (ref.geomid == 0)
    face_on = np.arange(len(exact)) >= len(exact) // 2  # the family's second half
    assert (both & face_on).sum() > 300
    rel = np.abs(hits.dist - exact) / np.where(both, exact, 1)
    assert np.all(rel[both] < 1e-11)
    assert np.max((np.abs(ref.dist - exact) / np.where(both, exact, 1))[both & face_on]) > 1e-11  # mj_ray's is not


def test_every_type_far_from_the_origin_as_near_it(reference):
    """The recentring: the same layout and rays 1e5 m from the world origin give float32 errors of
    the same size as at the origin (relative to the sensor, not to 1e5 m)."""
    near, far = CASES[EVERY_NEAR], CASES[EVERY_FAR]
    assert set(near.model.geom_type) == set(range(8))  # all eight types
    np.testing.assert_allclose(near.vec, far.vec, rtol=0, atol=1e-9)  # the same rays, but for rounding
    err = {}
    for name, case in ((EVERY_NEAR, near), (EVERY_FAR, far)):
        cmp = compare(case.model, case.data, case.pnt, case.vec, cast(case), reference[name], "float32")
        assert cmp.ok, cmp.summary()
        err[name] = cmp.error[cmp.status == 0]
    np.testing.assert_array_equal(reference[EVERY_NEAR].geomid, reference[EVERY_FAR].geomid)
    assert np.max(err[EVERY_FAR]) < 4 * max(np.max(err[EVERY_NEAR]), 1e-7)  # not ~1e5 u = 6e-3 m
    assert np.max(err[EVERY_FAR]) < 1e-4


@pytest.mark.parametrize("name", sorted(NEW_TYPES))
def test_new_type_families_hit_their_types(name, reference):
    """Each family of the other types is made of the types it names, and hits them often."""
    case, ref = CASES[name], reference[name]
    assert not np.isin(case.model.geom_type, [mujoco.mjtGeom.mjGEOM_SPHERE, mujoco.mjtGeom.mjGEOM_PLANE]).any()
    assert (ref.geomid >= 0).mean() > 0.5


@pytest.mark.parametrize("name", ["1 cm sphere 1 km away", "1 km sphere 10 km away, grazing",
                                  "coincident and nearly coincident spheres"])
def test_textbook_quadratic_fails_the_hard_sphere_families(name, reference):
    """The families have teeth: the textbook b^2 - ac in float32 is caught by the same model."""
    case = CASES[name]
    cmp = compare(case.model, case.data, case.pnt, case.vec, cast(case, method="textbook"), reference[name])
    assert cmp.failures.size > 0.01 * cmp.nray, cmp.summary()


@pytest.mark.parametrize("name", ["1 cm sphere 1 km away", "1 km sphere 10 km away, grazing",
                                  "tangent sweep across a unit sphere"])
@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_hit_or_miss_flips_only_inside_the_silhouette_band(name, precision, reference):
    case, ref = CASES[name], reference[name]
    h, r, band = impact(case, precision)
    outside_band = np.abs(h - r) > band
    assert outside_band.mean() > 0.5
    hits = cast(case, precision)
    np.testing.assert_array_equal((hits.geomid >= 0)[outside_band], (ref.geomid >= 0)[outside_band])
    np.testing.assert_array_equal((hits.geomid >= 0)[outside_band], (h <= r)[outside_band])


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_tangent_sweep_flips_exactly_once(precision):
    """Every sweep of the impact parameter across the silhouette goes hit ... hit, miss ... miss,
    and the first miss lies within the band."""
    case = CASES["tangent sweep across a unit sphere"]
    hits = cast(case, precision)
    h, _, band = impact(case, precision)
    h, band = h.reshape(8, -1), band.reshape(8, -1)
    hit = (hits.geomid >= 0).reshape(8, -1)
    for sweep, hs, bs in zip(hit, h, band):
        assert sweep[0] and not sweep[-1]
        assert np.count_nonzero(np.diff(sweep.astype(int))) == 1
        first_miss = np.argmin(sweep)
        assert abs(hs[first_miss] - 1) <= bs[first_miss] + (hs[1] - hs[0])


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_origins_exactly_on_the_surface_return_zero(precision, reference):
    case, ref = CASES["origins at the centre, inside, near and on the surface"], reference[
        "origins at the centre, inside, near and on the surface"]
    c, r = case.data.geom_xpos, case.model.geom_size[:, 0]
    on = np.zeros(len(case.vec), bool)
    for k in range(2):
        on |= np.linalg.norm(case.pnt - c[k], axis=1) == r[k]
    assert on.sum() > 100
    hits = cast(case, precision)
    assert np.all(ref.dist[on] == 0) and np.all(hits.dist[on] == 0)
    np.testing.assert_array_equal(hits.geomid[on], ref.geomid[on])


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_exact_ties_go_to_the_lowest_geom_id(precision, reference):
    name = "coincident and nearly coincident spheres"
    hits, ref = cast(CASES[name], precision), reference[name]
    twins = np.arange(1, hard_cases.COINCIDENT)  # identical to geom 0: never reported, by mj_ray or by us
    assert not np.isin(ref.geomid, twins).any() and not np.isin(hits.geomid, twins).any()
    assert (hits.geomid == 0).sum() > 50 and (ref.geomid == 0).sum() > 50


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_finite_plane_edges_are_sharp(precision):
    """Rays aimed at points 1e-5 or more (relative) inside or outside a finite plane's edges hit it
    exactly when the point is inside."""
    case = CASES["finite plane edges and parallel rays"]
    aimed = np.arange(len(case.vec) // 2)  # the first half aims at points on the plane
    p, half = case.data.geom_xpos[0], case.model.geom_size[0, :2]
    local = (case.pnt[aimed] + case.vec[aimed] - p) @ case.data.geom_xmat[0].reshape(3, 3)[:, :2]
    margin = np.abs(np.abs(local) - half) / half
    decisive = np.all(margin >= 1e-5, axis=1)
    inside = np.all(np.abs(local) <= half, axis=1)
    assert decisive.sum() > 300 and inside[decisive].any() and not inside[decisive].all()
    hits = cast(case, precision)
    np.testing.assert_array_equal(hits.geomid[aimed][decisive] == 0, inside[decisive])


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_rays_exactly_parallel_to_a_plane_miss_it(precision):
    case = CASES["finite plane edges and parallel rays"]
    floor = int(np.flatnonzero(case.model.geom_size[:, 0] == 0)[0])
    parallel = case.vec[:, 2] == 0
    assert parallel.sum() > 100
    hits = cast(case, precision)
    assert not np.any(hits.geomid[parallel] == floor)


# ---------------------------------------------------------------- properties (hypothesis)


@pytest.fixture(scope="module")
def layout():
    """One float32 Scene over the mocap layout (kernel compiled once), and a reusable MjData."""
    model, data = hard_cases.offset_model()
    return model, data, rs.Scene(model)


def posed(model, data, shift):
    data.mocap_pos[0] = shift
    mujoco.mj_forward(model, data)
    return data


def rays(model, data, seed, n=48):
    return hard_cases.layout_rays(model, data, np.random.default_rng(seed), n)


def cast_judged(model, data, scene, pnt, vec):
    """Cast and check against mj_ray; returns the hits."""
    scene.update(data)
    hits = scene.cast(pnt, vec)
    cmp = compare(model, data, pnt, vec, hits, mj_ray_reference(model, data, pnt, vec))
    assert cmp.ok, cmp.summary()
    return hits


seeds = st.integers(0, 2**32 - 1)
shifts = st.tuples(*[st.floats(-1e5, 1e5)] * 3).map(np.array)


@PROPERTY
@given(seed=seeds, log_k=st.floats(-3, 3))
def test_scaling_vec_by_k_divides_dist_by_k(layout, seed, log_k):
    model, data, scene = layout
    data = posed(model, data, np.zeros(3))
    pnt, vec = rays(model, data, seed)
    k = 10.0**log_k
    a = cast_judged(model, data, scene, pnt, vec)
    b = cast_judged(model, data, scene, pnt, vec * k)
    same = (a.geomid == b.geomid) & (a.geomid >= 0)
    assert same.mean() > 0.5
    allowed = distance_bound(model, data, pnt, vec, a) + k * distance_bound(model, data, pnt, vec * k, b)
    assert np.all(np.abs(b.dist * k - a.dist)[same] <= allowed[same])


@PROPERTY
@given(seed=seeds, shift=shifts)
def test_translating_scene_and_origins_together(layout, seed, shift):
    model, data, scene = layout
    pnt, vec = rays(model, posed(model, data, np.zeros(3)), seed)
    a = cast_judged(model, data, scene, pnt, vec)
    bound_a = distance_bound(model, data, pnt, vec, a)
    moved = posed(model, data, shift)
    b = cast_judged(model, moved, scene, pnt + moved.mocap_pos[0], vec)
    same = (a.geomid == b.geomid) & (a.geomid >= 0)
    assert same.mean() > 0.5
    allowed = bound_a + distance_bound(model, moved, pnt + moved.mocap_pos[0], vec, b)
    assert np.all(np.abs(b.dist - a.dist)[same] <= allowed[same])


@PROPERTY
@given(seed=seeds, shift=shifts)
def test_hit_points_lie_on_the_surface(layout, seed, shift):
    model, data, scene = layout
    data = posed(model, data, shift)
    pnt, vec = rays(model, data, seed)
    hits = cast_judged(model, data, scene, pnt, vec)
    residual, allowed = surface_residual(model, data, pnt, vec, hits)
    assert np.all(residual <= allowed)


@PROPERTY
@given(seed=seeds, shift=shifts)
def test_normals_are_unit_and_outward(layout, seed, shift):
    model, data, scene = layout
    data = posed(model, data, shift)
    pnt, vec = rays(model, data, seed)
    scene.update(data)
    hits = scene.cast(pnt, vec)
    ref = mj_ray_reference(model, data, pnt, vec)
    hit = hits.geomid >= 0
    n = hits.normal.astype(np.float64)
    assert np.all(n[~hit] == 0)
    assert np.all(np.abs(np.linalg.norm(n[hit], axis=1) - 1) <= 8 * U32)
    same = hit & (hits.geomid == ref.geomid)
    assert same.mean() > 0.5
    g = hits.geomid[same]
    sphere = model.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE
    # outward: the same side as MuJoCo's normal; planes: the plane's own +z
    assert np.all(np.sum(n[same] * ref.normal[same], axis=1) > 0)
    np.testing.assert_allclose(n[same][~sphere], ref.normal[same][~sphere], rtol=0, atol=U32)
    # a sphere's normal is (p - c) / r, p - c off by at most 4 u S + dt: ||a/|a| - b/|b||| <= 2 |a - b| / |b|
    t = (hits.dist * np.linalg.norm(vec, axis=1))[same][sphere]
    c, r = data.geom_xpos[g[sphere]], model.geom_size[g[sphere], 0]
    S = np.maximum.reduce([np.linalg.norm(np.broadcast_to(pnt, vec.shape)[same][sphere], axis=1),
                           np.linalg.norm(c, axis=1), r, t])
    dt = distance_bound(model, data, pnt, vec, hits)[same][sphere] * np.linalg.norm(vec[same][sphere], axis=1)
    err = np.linalg.norm(n[same][sphere] - ref.normal[same][sphere], axis=1)
    assert np.all(err <= 2 * (4 * U32 * S + dt) / r)


def test_planet_from_one_sensor_in_float32():
    """Each of the planet family's two sensors cast on its own (as a sensor casts, recentred on its
    origin): float32 keeps the centimetre between the sensor and the 6.4e6 m sphere (the sphere's
    gap to the surface comes from the host in float64), so no ray flips hit or miss. Cast together,
    the rays of the sensor far from the first one still flip (see docs/numerics.md, "Where float32 runs out")."""
    case = hard_cases.planet(np.random.default_rng(0), 2000)
    for origin in np.unique(case.pnt, axis=0):
        sel = np.all(case.pnt == origin, axis=1)
        scene = rs.Scene(case.model)
        scene.update(case.data)
        hits = scene.cast(origin, case.vec[sel])
        ref = mj_ray_reference(case.model, case.data, origin, case.vec[sel])
        assert np.array_equal(hits.geomid >= 0, ref.geomid >= 0)
        cmp = compare(case.model, case.data, origin, case.vec[sel], hits, ref)
        assert cmp.ok and (cmp.status == AGREE).all(), cmp.summary()
