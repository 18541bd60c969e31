"""Sensor effects against their formulas, with the true ranges, normals and geoms from mj_ray;
reproducibility of the random draws; cost-free absence; bad parameters."""

import mujoco
import numpy as np
import pytest

import raysensor as rs
from raysensor import effects as fx
from raysensor import patterns
from raysensor.check import mj_ray_reference
from raysensor.effects import Status
from raysensor.sensors.rays import cone_rays

XML = """<mujoco>
  <asset><material name="m" rgba=".2 .4 .9 1"/></asset>
  <worldbody>
  <geom name="floor" type="plane" size="0 0 1" rgba=".9 .6 .3 1"/>
  <geom name="ball" type="sphere" size="1" pos="6 0 1.5" material="m"/>
  <geom name="near" type="sphere" size="0.2" pos="0.6 0.35 2" rgba="1 1 1 1"/>
  <site name="down" pos="0 0 2"/>
  <site name="ahead" pos="0 0 1.5"/>
  <camera name="eye" pos="0 0 2" xyaxes="0 -1 0 0.5 0 0.866" fovy="70" resolution="160 120"/>
  <camera name="ortho" pos="0 0 1.5" xyaxes="0 -1 0 0 0 1" projection="orthographic" fovy="3" resolution="30 20"/>
  <body name="cart" pos="0 0 0"><joint name="x" type="slide" axis="1 0 0"/>
    <geom name="box" type="sphere" size="0.1" pos="-3 0 0.5"/>
  </body>
</worldbody></mujoco>"""


@pytest.fixture(scope="module")
def model():
    return mujoco.MjModel.from_xml_string(XML)


def posed(model, x=0.0):
    data = mujoco.MjData(model)
    data.qpos[0] = x
    mujoco.mj_forward(model, data)
    return data


def truth(model, data, site, pattern):
    """mj_ray's answer for a lidar's rays (from a world-body site: nothing excluded), and their
    world-frame directions."""
    R = data.site_xmat[site].reshape(3, 3)
    vec = pattern.directions @ R.T
    return mj_ray_reference(model, data, data.site_xpos[site], vec), vec


def rings(elevations, samples):
    return patterns.spinning(elevations=elevations, horizontal_samples=samples)


# ---------------------------------------------------------------- no effects: the bare cast


def test_no_effects_is_the_bare_cast(model):
    data = posed(model)
    pattern = patterns.spinning(8, (-60, 20), 64)
    lidar = rs.Lidar(model, "down", pattern, effects=[], seed=5)
    assert lidar.effects is None
    scan = lidar.scan(data)
    assert scan.status is None and scan.intensity is None
    site = model.site("down").id
    lidar.scene.update(data)
    assert len(lidar.excluded_geoms(data)) == 0
    bare = lidar.scene.cast_frame(data.site_xpos[site], data.site_xmat[site], pattern.directions)
    hit = bare.geomid >= 0
    assert hit.any() and (~hit).any()
    np.testing.assert_array_equal(scan.range, np.where(hit, bare.dist, np.inf))
    np.testing.assert_array_equal(scan.geomid, bare.geomid)


# ---------------------------------------------------------------- range noise, quantisation


def test_range_noise_std_per_distance_band(model):
    data = posed(model)
    elevations = [-90, -45, -20, -10]  # the floor 2 m below: 2, 2.8, 5.8, 11.5 m
    n = 4000
    pattern = rings(elevations, n)
    noise = fx.RangeNoise(s0=0.01, s1=0.004, s2=0.001, bias=0.02)
    scan = rs.Lidar(model, "down", pattern, effects=[noise], seed=1).scan(data)
    ref, _ = truth(model, data, model.site("down").id, pattern)
    floor = ref.geomid == model.geom("floor").id
    err = (scan.range - ref.dist).reshape(len(elevations), n)
    for band, el in enumerate(elevations):
        on = floor.reshape(len(elevations), n)[band]
        assert on.sum() > 0.8 * n
        d = ref.dist.reshape(len(elevations), n)[band][on]
        sigma = np.mean(noise.s0 + noise.s1 * d + noise.s2 * d**2)
        e = err[band][on]
        assert abs(e.mean() - noise.bias) < 4 * sigma / np.sqrt(on.sum()), (el, e.mean())
        assert abs(e.std() / sigma - 1) < 4 / np.sqrt(2 * on.sum()), (el, e.std(), sigma)


def test_noisy_points_stay_on_their_ray_and_misses_get_no_noise(model):
    data = posed(model)
    pattern = patterns.spinning(6, (-50, 50), 60)
    scan = rs.Lidar(model, "down", pattern, effects=[fx.RangeNoise(s0=0.05)], seed=2).scan(data)
    hit = scan.status == Status.HIT
    assert hit.any() and (scan.status == Status.NO_RETURN).any()
    assert np.all(np.isinf(scan.range[~hit]) & (scan.range[~hit] > 0)) and np.all(scan.geomid[~hit] == -1)
    p, u = scan.points[hit].astype(np.float64), pattern.directions[hit]
    np.testing.assert_allclose(np.linalg.norm(np.cross(p, u), axis=1), 0, atol=1e-5)
    np.testing.assert_allclose(np.einsum("ij,ij->i", p, u), scan.range[hit], rtol=1e-6)


def test_quantization_step(model):
    data = posed(model)
    pattern = rings(np.linspace(-89, -5, 40), 50)
    step = 0.05
    scan = rs.Lidar(model, "down", pattern, effects=[fx.Quantization(step)]).scan(data)
    ref, _ = truth(model, data, model.site("down").id, pattern)
    hit = ref.geomid >= 0
    assert hit.sum() > 1500
    q = scan.range[hit].astype(np.float64)
    np.testing.assert_allclose(q / step, np.round(q / step), atol=1e-4)  # multiples of the step
    assert np.all(np.abs(q - ref.dist[hit]) <= step / 2 + 1e-5)  # the nearest one
    assert len(np.unique(np.round(q / step))) > 20


# ---------------------------------------------------------------- range limits and status


def test_range_limits_status_and_fills(model):
    data = posed(model)
    pattern = patterns.spinning(12, (-80, 60), 90)
    site = model.site("ahead").id
    ref, _ = truth(model, data, site, pattern)
    lo, hi = 1.0, 6.0
    d = ref.dist
    expect = np.select([ref.geomid < 0, d > hi, d < lo], [Status.NO_RETURN, Status.BEYOND_MAX, Status.TOO_NEAR],
                       Status.HIT)
    assert all((expect == s).sum() > 10 for s in (Status.HIT, Status.NO_RETURN, Status.BEYOND_MAX, Status.TOO_NEAR))
    default = rs.Lidar(model, "ahead", pattern, effects=[fx.RangeLimits(lo, hi)]).scan(data)
    np.testing.assert_array_equal(default.status, expect)
    fills = {Status.NO_RETURN: np.inf, Status.BEYOND_MAX: np.inf, Status.TOO_NEAR: -np.inf}
    for s, value in fills.items():
        assert np.all(default.range[expect == s] == value)
    ok = expect == Status.HIT
    np.testing.assert_allclose(default.range[ok], d[ok], rtol=1e-5)
    np.testing.assert_array_equal(default.geomid, np.where(ok, ref.geomid, -1))
    assert np.all(default.normal[~ok] == 0) and np.all(np.isnan(default.points[~ok]))
    custom = rs.Lidar(model, "ahead", pattern,
                      effects=[fx.RangeLimits(lo, hi, no_return=0.0, beyond_max=hi, too_near=-1.0)]).scan(data)
    np.testing.assert_array_equal(custom.range[~ok], np.choose(expect[~ok] - 1, [0.0, hi, -1.0]).astype(np.float32))
    np.testing.assert_array_equal(custom.hit, ok)
    dropped = rs.Lidar(model, "ahead", pattern, effects=[fx.Dropout(1.0)]).scan(data)
    lit = ref.geomid >= 0
    assert np.all(dropped.status[lit] == Status.DROPPED) and np.all(np.isnan(dropped.range[lit]))


# ---------------------------------------------------------------- dropout


def test_constant_dropout_rate(model):
    data = posed(model)
    pattern = rings(np.linspace(-80, -10, 20), 500)
    p = 0.3
    scan = rs.Lidar(model, "down", pattern, effects=[fx.Dropout(p)], seed=4).scan(data)
    bare = rs.Lidar(model, "down", pattern).scan(data)
    hit = np.isfinite(bare.range)
    rate = (scan.status[hit] == Status.DROPPED).mean()
    assert abs(rate - p) < 4 * np.sqrt(p * (1 - p) / hit.sum()), rate
    kept = scan.status == Status.HIT
    np.testing.assert_array_equal(scan.range[kept], bare.range[kept])  # dropout changes nothing else


def test_intensity_dropout_follows_the_linear_law(model):
    data = posed(model)
    pattern = rings(np.linspace(-89, -3, 60), 400)  # the floor at every incidence
    site = model.site("down").id
    ref, vec = truth(model, data, site, pattern)
    p0, limit = 0.8, 0.6
    scan = rs.Lidar(model, "down", pattern, effects=[fx.Intensity(), fx.IntensityDropout(p0, limit)], seed=6).scan(data)
    floor = ref.geomid == model.geom("floor").id
    intensity = np.mean([0.9, 0.6, 0.3]) * np.abs(np.einsum("ij,ij->i", ref.normal, vec))
    prob = p0 * np.maximum(0, 1 - intensity / limit)
    dropped = scan.status == Status.DROPPED
    assert not dropped[intensity > limit + 1e-3].any()
    for lo, hi in [(0, 0.15), (0.15, 0.3), (0.3, 0.45), (0.45, 0.6)]:
        band = floor & (intensity >= lo) & (intensity < hi)
        assert band.sum() > 500
        expect = prob[band].mean()
        sd = np.sqrt(np.sum(prob[band] * (1 - prob[band]))) / band.sum()
        assert abs(dropped[band].mean() - expect) < 4 * sd + 1e-3, (lo, dropped[band].mean(), expect)


# ---------------------------------------------------------------- intensity


def sphere_fan(model, data):
    """Rays from 'ahead' across the 1 m ball 5.5 m ahead (centre 6 m away), at known impact parameters."""
    site = model.site("ahead").id
    o, c, r = data.site_xpos[site], data.geom_xpos[model.geom("ball").id], 1.0
    h = np.linspace(0, 0.999, 400) * r
    phi = np.linspace(0, 2 * np.pi, 400)
    axis = (c - o) / np.linalg.norm(c - o)
    side = np.cos(phi)[:, None] * np.array([0, 1.0, 0]) + np.sin(phi)[:, None] * np.array([0, 0, 1.0])
    sin_b = h / np.linalg.norm(c - o)
    dirs = np.sqrt(1 - sin_b**2)[:, None] * axis + sin_b[:, None] * side
    return dirs, h, r


def test_intensity_is_cosine_times_reflectivity_on_a_sphere(model):
    data = posed(model)
    dirs, h, r = sphere_fan(model, data)
    site = model.site("ahead").id
    ref = mj_ray_reference(model, data, data.site_xpos[site], dirs)
    ball = model.geom("ball").id
    assert np.all(ref.geomid == ball)
    cos = np.sqrt(r**2 - h**2) / r  # incidence cosine from the geometry alone
    rho = np.mean([0.2, 0.4, 0.9])  # the material's rgb, not the geom's default rgba
    plain = rs.Lidar(model, "ahead", dirs, effects=[fx.Intensity()]).scan(data)
    np.testing.assert_allclose(plain.intensity, rho * cos, rtol=2e-4, atol=1e-5)
    a = 0.1
    full = rs.Lidar(model, "ahead", dirs, effects=[fx.Intensity({"ball": 0.5}, attenuation=a, falloff=True)]).scan(data)
    np.testing.assert_allclose(full.intensity, 0.5 * cos * np.exp(-a * ref.dist) / ref.dist**2, rtol=2e-4, atol=1e-6)
    assert full.intensity.dtype == np.float32


def test_intensity_only_when_on_and_zero_without_return(model):
    data = posed(model)
    pattern = patterns.spinning(4, (-80, 30), 40)
    assert rs.Lidar(model, "down", pattern, effects=[fx.RangeNoise(0.01)]).scan(data).intensity is None
    scan = rs.Lidar(model, "down", pattern, effects=[fx.Intensity({model.geom("floor").id: 2.0})]).scan(data)
    assert np.all(scan.intensity[scan.status != Status.HIT] == 0) and np.any(scan.intensity > 1)


# ---------------------------------------------------------------- reproducibility


ALL_RANDOM = [fx.Intensity(), fx.RangeNoise(0.02, 0.01), fx.Dropout(0.2), fx.IntensityDropout(0.5, 0.4)]


@pytest.mark.parametrize("grid", [False, True])
def test_batch_and_single_worlds_and_threads_give_identical_draws(model, grid):
    datas = [posed(model, x) for x in (0.0, 0.7, -1.2)]
    pattern = patterns.grid(0.05, (6.0, 6.0)) if grid else patterns.spinning(16, (-60, 10), 1024)
    assert len(pattern) >= 8192  # enough tiles that two threads really split the cast and the effects
    lidar = rs.Lidar(model, "down", pattern, effects=ALL_RANDOM, seed=11)
    lidar.frame = 7
    batch = lidar.scan(datas, threads=2)
    assert (batch.status == Status.DROPPED).any() and (batch.status == Status.HIT).any()
    for threads in (1, 2):
        for w, d in enumerate(datas):
            lidar.frame = 7
            alone = lidar.scan(d, world=w, threads=threads)
            for name in ("range", "status", "intensity", "geomid", "normal"):
                np.testing.assert_array_equal(getattr(alone, name), getattr(batch, name)[w], err_msg=name)
    lidar.frame = 7
    np.testing.assert_array_equal(lidar.scan(datas[::-1], world=[2, 1, 0]).range, batch.range[::-1])


def test_frame_counter_seed_and_independent_streams(model):
    data = posed(model)
    pattern = patterns.spinning(8, (-60, -10), 200)
    lidar = rs.Lidar(model, "down", pattern, effects=[fx.RangeNoise(0.05)], seed=3)
    first, second = lidar.scan(data), lidar.scan(data)
    assert lidar.frame == 2 and not np.array_equal(first.range, second.range)
    lidar.frame = 0
    np.testing.assert_array_equal(lidar.scan(data).range, first.range)
    other = rs.Lidar(model, "down", pattern, effects=[fx.RangeNoise(0.05)], seed=4).scan(data)
    assert not np.array_equal(other.range, first.range)
    # turning dropout on leaves the noise of the kept rays as it was
    with_drop = rs.Lidar(model, "down", pattern, effects=[fx.RangeNoise(0.05), fx.Dropout(0.5)], seed=3).scan(data)
    kept = with_drop.status == Status.HIT
    assert 0.3 < kept.mean() < 0.7
    np.testing.assert_array_equal(with_drop.range[kept], first.range[kept])


# ---------------------------------------------------------------- bad input


@pytest.mark.parametrize("make, match", [
    (lambda: fx.RangeNoise(s0=-0.1), "RangeNoise.s0 must be >= 0"),
    (lambda: fx.RangeNoise(s2=np.nan), "RangeNoise.s2 must not be NaN"),
    (lambda: fx.RangeNoise(bias=np.inf), "RangeNoise.bias must be finite"),
    (lambda: fx.Dropout(1.5), r"Dropout.probability must be <= 1"),
    (lambda: fx.Dropout(-0.1), r"Dropout.probability must be >= 0"),
    (lambda: fx.IntensityDropout(0.5, 0), "IntensityDropout.limit must be > 0"),
    (lambda: fx.IntensityDropout(2, 1), "IntensityDropout.zero_intensity must be <= 1"),
    (lambda: fx.Quantization(0), "Quantization.resolution must be > 0"),
    (lambda: fx.RangeLimits(5, 1), "min_range .* must not exceed max_range"),
    (lambda: fx.RangeLimits(-1), "RangeLimits.min_range must be >= 0"),
    (lambda: fx.Intensity(attenuation=-1), "Intensity.attenuation must be >= 0"),
    (lambda: fx.Intensity({"ball": -1}), r"Intensity.reflectivity\['ball'\] must be >= 0"),
])
def test_bad_parameters(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_bad_effect_lists(model):
    pattern = patterns.spinning(2, (-10, 10), 8)
    with pytest.raises(TypeError, match="effects must be a list"):
        rs.Lidar(model, "down", pattern, effects=fx.Dropout(0.1))
    with pytest.raises(TypeError, match="effects items must be one of"):
        rs.Lidar(model, "down", pattern, effects=["noise"])
    with pytest.raises(ValueError, match="Dropout twice"):
        rs.Lidar(model, "down", pattern, effects=[fx.Dropout(0.1), fx.Dropout(0.2)])
    with pytest.raises(ValueError, match="IntensityDropout needs the Intensity effect"):
        rs.Lidar(model, "down", pattern, effects=[fx.IntensityDropout(0.5, 0.5)])
    with pytest.raises(ValueError, match="no geom 'nope'"):
        rs.Lidar(model, "down", pattern, effects=[fx.Intensity({"nope": 1.0})])
    with pytest.raises(ValueError, match="seed must be in"):
        rs.Lidar(model, "down", pattern, seed=-1)
    with pytest.raises(TypeError, match="seed must be an int"):
        rs.Lidar(model, "down", pattern, seed=1.5)
    with pytest.raises(ValueError, match="give the limits as RangeLimits"):
        rs.Lidar(model, "down", pattern, max_range=3.0, effects=[fx.Dropout(0.1)])
    lidar = rs.Lidar(model, "down", pattern, effects=[fx.Dropout(0.1)])
    data = posed(model)
    with pytest.raises(ValueError, match="world must be one int per MjData"):
        lidar.scan([data, data], world=[0])
    with pytest.raises(ValueError, match="world must be an int"):
        lidar.scan(data, world=[0, 1])


# ---------------------------------------------------------------- MuJoCo-declared rangefinder noise

RF_XML = """<mujoco><worldbody>
  <geom name="floor" type="plane" size="0 0 1"/>
  <geom name="ball" type="sphere" size="0.5" pos="1 0 0.5"/>
  <body name="rig" pos="0 0 3">
    <site name="down" euler="0 180 0"/>
    <site name="sky"/>
    <camera name="cam" pos="0 0 1" xyaxes="0 -1 0 0.5 0 0.87" fovy="100" resolution="40 30"/>
  </body>
</worldbody>
<sensor>
  <rangefinder site="down" noise="0.05" data="dist point depth"/>
  <rangefinder site="sky" noise="0.05"/>
  <rangefinder camera="cam" noise="0.02" data="dist dir point depth"/>
  <rangefinder site="down" cutoff="2.9" noise="0.3"/>
</sensor></mujoco>"""


def test_rangefinder_noise_is_the_declared_std_around_mujocos_values():
    model = mujoco.MjModel.from_xml_string(RF_XML)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    truth = data.sensordata.copy()  # MuJoCo's own, noise-free
    W = 600
    rf = rs.Rangefinders(model, noise=True, seed=9)
    noisy = rf([data] * W)
    assert noisy.shape == (W, model.nsensordata) and rf.frame == 1
    clean = rs.Rangefinders(model)(data)
    np.testing.assert_allclose(clean, truth, atol=1e-5)  # noise=False: MuJoCo's numbers
    down = noisy[:, 0] - truth[0]  # site 'down' hits the floor 3 m below
    assert abs(down.std() / 0.05 - 1) < 4 / np.sqrt(2 * W) and abs(down.mean()) < 4 * 0.05 / np.sqrt(W)
    np.testing.assert_allclose(noisy[:, 3], 3 - noisy[:, 0], atol=1e-5)  # the point moves along the ray
    np.testing.assert_allclose(noisy[:, 4], noisy[:, 0], atol=1e-6)  # site depth = dist
    assert np.all(noisy[:, 5] == -1)  # 'sky' misses: no noise on a miss
    cam = model.sensor_adr[2] + 8 * np.arange(40 * 30)  # dist of each pixel (8 values per ray)
    dist = noisy[:, cam]
    hits = truth[cam] > 0
    assert 0.3 < hits.mean() < 0.95
    err = (dist[:, hits] - truth[cam][hits]).ravel()
    assert abs(err.std() / 0.02 - 1) < 0.02
    assert np.all(dist[:, ~hits] == -1)
    ratio = truth[cam + 7][hits] / truth[cam][hits]  # depth / dist: the pixel's cosine
    np.testing.assert_allclose(noisy[:, cam + 7][:, hits], dist[:, hits] * ratio, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(noisy[:, cam + 1], np.broadcast_to(clean[cam + 1], (W, len(cam))))  # dir as is
    cut = noisy[:, model.sensor_adr[3]]
    assert cut.max() == np.float32(2.9) and (cut < 2.9).any()  # cutoff clamps after the noise
    # reproducible: a fresh instance with the same seed and frame gives the same numbers; the frame moves them
    np.testing.assert_array_equal(rs.rangefinders(model, data, noise=True, seed=9), noisy[0])
    assert not np.array_equal(rf(data), noisy[0])
    assert not np.array_equal(rs.rangefinders(model, data, noise=True, seed=10), noisy[0])
    with pytest.raises(TypeError, match="noise must be a bool"):
        rs.Rangefinders(model, noise=0.1)


# ---------------------------------------------------------------- depth camera


def camera_truth(model, data, cam):
    """mj_ray's answer for every pixel-centre ray of a DepthCamera, and the world-frame directions."""
    R = data.cam_xmat[cam.camid].reshape(3, 3)
    vec = cam.directions.reshape(-1, 3) @ R.T
    return mj_ray_reference(model, data, data.cam_xpos[cam.camid], vec), vec


def test_camera_noise_limits_and_depth(model):
    data = posed(model)
    noise = fx.RangeNoise(s0=0.002, s2=0.001)  # stereo-like quadratic growth
    cam = rs.DepthCamera(model, "eye", effects=[noise, fx.RangeLimits(0.6, 12.0)], seed=8)
    frame = cam.render(data)
    ref, vec = camera_truth(model, data, cam)
    status = frame.status.ravel()
    d = ref.dist
    sigma = noise.s0 + noise.s2 * d**2
    lost = [ref.geomid < 0, d < 0.6 - 6 * sigma, d > 12 + 6 * sigma]  # beyond doubt at 6 sigma
    expect_lost = np.select(lost, [Status.NO_RETURN, Status.TOO_NEAR, Status.BEYOND_MAX], 99)
    for s in (Status.NO_RETURN, Status.TOO_NEAR, Status.BEYOND_MAX):
        assert (expect_lost == s).sum() > 20 and np.all(status[expect_lost == s] == s)
    assert np.all(frame.range.ravel()[status == Status.TOO_NEAR] == -np.inf)
    assert np.all(frame.depth.ravel()[status == Status.TOO_NEAR] == -np.inf)
    hit = status == Status.HIT
    cos = -cam.directions.reshape(-1, 3)[:, 2]
    np.testing.assert_allclose(frame.depth.ravel()[hit], frame.range.ravel()[hit] * cos[hit], rtol=1e-6)
    points = data.cam_xpos[cam.camid] + frame.range.ravel()[hit, None] * vec[hit]
    np.testing.assert_allclose(frame.points.reshape(-1, 3)[hit], points, atol=1e-5)
    assert np.all(np.isnan(frame.points.reshape(-1, 3)[~hit]))
    floor = hit & (ref.geomid == model.geom("floor").id)
    err = frame.range.ravel() - d
    for lo, hi in [(2, 3), (3, 5), (5, 8), (8, 11)]:
        band = floor & (d >= lo) & (d < hi)
        assert band.sum() > 500, (lo, band.sum())
        z = err[band] / sigma[band]  # standard normal if the noise follows sigma(d)
        assert abs(z.mean()) < 4 / np.sqrt(band.sum()) and abs(z.std() - 1) < 4 / np.sqrt(2 * band.sum()), (lo, z.std())


def test_camera_intensity_and_dropout(model):
    data = posed(model)
    cam = rs.DepthCamera(model, "eye", effects=[fx.Intensity({"near": 0.25}), fx.Dropout(0.25)], seed=1)
    frame = cam.render(data)
    ref, vec = camera_truth(model, data, cam)
    rgba = np.where((model.geom_matid >= 0)[:, None], model.mat_rgba[np.maximum(model.geom_matid, 0)], model.geom_rgba)
    rho = rgba[:, :3].mean(axis=1)  # the material's colour where the geom has one
    rho[model.geom("near").id] = 0.25
    hit = frame.status.ravel() == Status.HIT
    g = ref.geomid[hit]
    assert len(np.unique(g)) == 3  # floor, ball, near sphere
    expect = rho[g] * np.abs(np.einsum("ij,ij->i", ref.normal[hit], vec[hit]))
    np.testing.assert_allclose(frame.intensity.ravel()[hit], expect, rtol=1e-4, atol=1e-6)
    lit = ref.geomid >= 0
    rate = (frame.status.ravel()[lit] == Status.DROPPED).mean()
    assert abs(rate - 0.25) < 4 * np.sqrt(0.25 * 0.75 / lit.sum())
    assert np.all(np.isnan(frame.depth.ravel()[frame.status.ravel() == Status.DROPPED]))
    assert rs.DepthCamera(model, "eye").render(data).status is None


@pytest.mark.parametrize("supersample", [1, 2])
def test_camera_batch_and_single_worlds_and_threads_give_identical_draws(model, supersample):
    datas = [posed(model, x) for x in (0.0, 0.5, -0.8)]
    cam = rs.DepthCamera(model, "eye", supersample=supersample, effects=ALL_RANDOM, seed=2)
    cam.frame = 3
    batch = cam.render(datas, threads=2)
    assert (batch.status == Status.DROPPED).any()
    fields = [*rs.DepthFrame._fields, "status", "intensity"]
    for threads in (1, 2):
        for w, d in enumerate(datas):
            cam.frame = 3
            alone = cam.render(d, world=w, threads=threads)
            for name in fields:
                np.testing.assert_array_equal(getattr(alone, name), getattr(batch, name)[w], err_msg=name)
    assert cam.frame == 4 and not np.array_equal(cam.render(datas[0]).range, batch.range[0], equal_nan=True)


@pytest.mark.parametrize("camera, supersample", [("eye", 1), ("eye", 2), ("ortho", 1), ("ortho", 2)])
def test_camera_with_neutral_effects_equals_the_bare_camera(model, camera, supersample):
    datas = [posed(model, x) for x in (0.0, 0.6)]
    bare = rs.DepthCamera(model, camera, supersample=supersample).render(datas)
    frame = rs.DepthCamera(model, camera, supersample=supersample, effects=[fx.RangeLimits()]).render(datas)
    hit = bare.geomid >= 0
    assert hit.any() and (~hit).any()
    np.testing.assert_array_equal(frame.status, np.where(hit, Status.HIT, Status.NO_RETURN))
    for name in ("depth", "range", "geomid", "normal"):
        np.testing.assert_array_equal(getattr(frame, name), getattr(bare, name), err_msg=name)
    np.testing.assert_allclose(frame.points, bare.points, rtol=1e-6, atol=1e-6)


def test_camera_effects_refuse_max_range_and_no_hit(model):
    with pytest.raises(ValueError, match="give them as RangeLimits"):
        rs.DepthCamera(model, "eye", max_range=3.0, effects=[fx.RangeNoise(0.01)])
    with pytest.raises(ValueError, match="give them as RangeLimits"):
        rs.DepthCamera(model, "eye", no_hit=0.0, effects=[fx.RangeNoise(0.01)])


# ---------------------------------------------------------------- specialisation


def test_one_kernel_per_effect_combination(model):
    pattern = patterns.spinning(2, (-10, 10), 8)
    a = rs.Lidar(model, "down", pattern, effects=[fx.RangeNoise(0.1), fx.Dropout(0.2)])
    b = rs.Lidar(model, "down", pattern, effects=[fx.Dropout(0.7), fx.RangeNoise(0.3, bias=1.0)])  # other values, order
    c = rs.Lidar(model, "down", pattern, effects=[fx.RangeNoise(0.1)])
    assert a.effects.kernel is b.effects.kernel and a.effects.kernel is not c.effects.kernel
    assert rs.Lidar(model, "down", pattern).effects is None  # no effects: no effects kernel, the bare cast


def test_float64_effects(model):
    data = posed(model)
    pattern = patterns.spinning(8, (-60, 20), 64)
    effects = [fx.RangeLimits(0.5, 9.0), fx.RangeNoise(0.01), fx.Intensity(), fx.Dropout(0.1)]
    single = rs.Lidar(model, "down", pattern, effects=effects, seed=5).scan(data)
    double = rs.Lidar(model, "down", pattern, effects=effects, seed=5, precision="float64").scan(data)
    assert double.range.dtype == double.intensity.dtype == np.float64
    np.testing.assert_array_equal(double.status, single.status)  # the same draws in both precisions
    hit = double.status == Status.HIT
    assert hit.sum() > 100
    np.testing.assert_allclose(double.range[hit], single.range[hit], rtol=1e-5)
    cam = rs.DepthCamera(model, "eye", 32, 24, effects=effects, precision="float64").render(data)
    assert cam.depth.dtype == cam.range.dtype == cam.points.dtype == np.float64


# ---------------------------------------------------------------- beam divergence

EDGE_XML = """<mujoco><worldbody>
  <geom name="wall" type="plane" size="0 0 1" pos="9 0 0" zaxis="-1 0 0"/>
  <geom name="ball" type="sphere" size="0.5" pos="5 0 0"/>
  <site name="s" pos="0 0 0"/>
  <camera name="c" pos="0 0 0" xyaxes="0 -1 0 0 0 1" fovy="12" resolution="24 16"/>
</worldbody></mujoco>"""


def assert_picked(ref, vec, S, mode, rho, dist, geomid):
    """Each beam's return (dist, geomid) is a sub-ray hit that ``mode`` picks from mj_ray's answers
    for every sub-ray (world-frame vec), up to float32 rounding of the key (near-equal sub-rays may
    swap). Returns mj_ray's geom ids, (beams, S)."""
    d, g = ref.dist.reshape(-1, S), ref.geomid.reshape(-1, S)
    strength = rho[g] * np.abs(np.einsum("ij,ij->i", ref.normal, vec)).reshape(-1, S)
    key = np.where(g >= 0, {"first": d, "last": -d, "strongest": -strength}[mode], np.inf)
    best = key <= key.min(axis=1, keepdims=True) + 1e-5 * np.maximum(1, np.abs(key.min(axis=1, keepdims=True)))
    same = best & (g == geomid.ravel()[:, None]) & np.isclose(d, dist.ravel()[:, None], rtol=1e-5)
    assert same.any(axis=1).all(), np.flatnonzero(~same.any(axis=1))
    return g


@pytest.mark.parametrize("mode", ["first", "last", "strongest"])
def test_beam_grazing_a_sphere_edge_returns_sphere_first_and_wall_last(mode):
    model = mujoco.MjModel.from_xml_string(EDGE_XML)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    ball, wall = model.geom("ball").id, model.geom("wall").id
    rho = np.zeros(model.ngeom)
    rho[ball], rho[wall] = 0.05, 1.0  # a dark ball before a bright wall: the strongest return is the wall's
    effects = [fx.BeamDivergence(0.01, 2, mode), fx.Intensity({"ball": 0.05, "wall": 1.0})]
    div = effects[0]
    edge = np.arcsin(0.49 / 5)  # the beam's axis passes 1 cm inside the ball's edge (no sub-ray grazes it)
    beams = np.array([[np.cos(edge), np.sin(edge), 0.0], [1.0, 0, 0], [np.cos(0.3), np.sin(0.3), 0]])
    scan = rs.Lidar(model, "s", beams, effects=effects).scan(data)
    sub = cone_rays(beams, div)
    ref = mj_ray_reference(model, data, np.zeros(3), sub)
    g = assert_picked(ref, sub, div.subrays, mode, rho, scan.range, scan.geomid)
    assert set(g[0]) == {ball, wall}  # the cone straddles the edge
    assert scan.geomid[0] == (ball if mode == "first" else wall)
    np.testing.assert_allclose(scan.points, scan.range[:, None] * beams, rtol=1e-5)  # on the beam's axis
    cam = rs.DepthCamera(model, "c", effects=effects).render(data)
    pixels = rs.DepthCamera(model, "c").directions.reshape(-1, 3) @ data.cam_xmat[0].reshape(3, 3).T
    sub = cone_rays(pixels, div)
    ref = mj_ray_reference(model, data, np.zeros(3), sub)
    g = assert_picked(ref, sub, div.subrays, mode, rho, cam.range, cam.geomid)
    assert ((g == ball).any(1) & (g == wall).any(1)).sum() >= 4  # pixels straddling the ball's edge


def expected_returns(ref, S, K, separation):
    """Each beam's returns from mj_ray's answers for its sub-rays: sorted ranges, a new return at the
    first hit and wherever the range jumps by more than ``separation``; (range, geomid), (beams, K)."""
    d = np.where(ref.geomid >= 0, ref.dist, np.inf).reshape(-1, S)
    g = ref.geomid.reshape(-1, S)
    rng, geom = np.full((len(d), K), np.inf), np.full((len(d), K), -1)
    for b in range(len(d)):
        order = np.argsort(d[b], kind="stable")
        starts = [i for k, i in enumerate(order)
                  if np.isfinite(d[b, i]) and (k == 0 or d[b, i] - d[b, order[k - 1]] > separation)]
        for j, i in enumerate(starts[:K]):
            rng[b, j], geom[b, j] = d[b, i], g[b, i]
    return rng, geom


def test_all_returns_of_a_beam_grazing_a_sphere_edge():
    model = mujoco.MjModel.from_xml_string(EDGE_XML)
    datas = [mujoco.MjData(model) for _ in range(2)]
    for d in datas:
        mujoco.mj_forward(model, d)
    ball, wall = model.geom("ball").id, model.geom("wall").id
    div = fx.BeamDivergence(0.01, 2, "all", max_returns=3, separation=1.0)
    edge = np.arcsin(0.49 / 5)
    beams = np.array([[np.cos(edge), np.sin(edge), 0.0], [1.0, 0, 0], [np.cos(0.3), np.sin(0.3), 0]])
    lidar = rs.Lidar(model, "s", beams, effects=[div])
    scan = lidar.scan(datas[0])
    assert scan.range.shape == scan.status.shape == (3, 3) and scan.points.shape == (3, 3, 3)
    rng, geom = expected_returns(mj_ray_reference(model, datas[0], np.zeros(3), cone_rays(beams, div)),
                                 div.subrays, 3, 1.0)
    np.testing.assert_array_equal(scan.geomid, geom)
    np.testing.assert_allclose(scan.range, rng, rtol=1e-5)
    np.testing.assert_array_equal(scan.geomid[:, 0], [ball, ball, wall])
    np.testing.assert_array_equal(scan.geomid[0, :2], [ball, wall])  # two returns: the ball, the wall behind
    np.testing.assert_array_equal(scan.returns, [2, 1, 1])
    assert np.all(scan.status[geom < 0] == Status.NO_RETURN) and np.all(np.isinf(scan.range[geom < 0]))
    hit = geom >= 0
    axes = np.broadcast_to(beams[:, None], (3, 3, 3))[hit]  # each return on its beam's axis
    np.testing.assert_allclose(scan.points[hit], scan.range[hit][:, None] * axes, rtol=1e-5)
    np.testing.assert_allclose(scan.points_world[hit], scan.points[hit], atol=1e-6)  # the site is the world frame
    batch = lidar.scan(datas)
    assert batch.range.shape == (2, 3, 3) and batch.points_world.shape == (2, 3, 3, 3)
    np.testing.assert_array_equal(batch.range[1], scan.range)
    cam = rs.DepthCamera(model, "c", effects=[div]).render(datas[0])
    assert cam.depth.shape == (16, 24, 3) and cam.points.shape == (16, 24, 3, 3)
    pixels = rs.DepthCamera(model, "c").directions.reshape(-1, 3) @ datas[0].cam_xmat[0].reshape(3, 3).T
    rng, geom = expected_returns(mj_ray_reference(model, datas[0], np.zeros(3), cone_rays(pixels, div)),
                                 div.subrays, 3, 1.0)
    np.testing.assert_array_equal(cam.geomid.reshape(-1, 3), geom)
    np.testing.assert_allclose(cam.range.reshape(-1, 3), rng, rtol=1e-5)
    assert ((geom[:, 0] == ball) & (geom[:, 1] == wall)).sum() >= 4


@pytest.mark.parametrize("mode", ["last", "all"])
def test_divergence_bad_input_and_reproducibility(model, mode):
    for make, match in [(lambda: fx.BeamDivergence(0), "half_angle must be > 0"),
                        (lambda: fx.BeamDivergence(0.01, -1), "rings must be >= 0"),
                        (lambda: fx.BeamDivergence(0.01, 1, "brightest"), "mode must be one of"),
                        (lambda: fx.BeamDivergence(0.01, 0, "all"), r"max_returns must be in \[1, 1\]"),
                        (lambda: fx.BeamDivergence(0.01, 1, "all", separation=-1), "separation must be >= 0")]:
        with pytest.raises(ValueError, match=match):
            make()
    with pytest.raises(ValueError, match="'strongest'\\) needs the Intensity effect"):
        rs.Lidar(model, "down", [[1.0, 0, 0]], effects=[fx.BeamDivergence(0.01, 1, "strongest")])
    with pytest.raises(ValueError, match="supersample: with BeamDivergence"):
        rs.DepthCamera(model, "eye", supersample=2, effects=[fx.BeamDivergence(0.01)])
    datas = [posed(model, x) for x in (0.0, 0.7)]
    lidar = rs.Lidar(model, "down", patterns.spinning(8, (-60, 10), 256),
                     effects=[fx.BeamDivergence(0.02, 1, mode, separation=0.05), *ALL_RANDOM], seed=3)
    batch = lidar.scan(datas, threads=2)
    lidar.frame = 0
    alone = lidar.scan(datas[1], world=1, threads=1)
    np.testing.assert_array_equal(alone.range, batch.range[1])
    np.testing.assert_array_equal(alone.intensity, batch.intensity[1])


FUSED = [[fx.RangeLimits(0.5, 8.0, beyond_max=np.nan)], [fx.RangeNoise(0.01, 0.002, 0.0005, 0.001)],
         [fx.Dropout(0.3)], [fx.Intensity(attenuation=0.004, falloff=True)],
         [fx.Intensity(), fx.IntensityDropout(0.4, 0.2), fx.Quantization(0.01), fx.RangeLimits(1, 7)]]


@pytest.mark.parametrize("chosen", FUSED, ids=lambda e: "+".join(type(x).__name__ for x in e))
def test_effects_in_the_cast_kernel_equal_the_effects_pass(model, chosen):
    """Sensors apply their per-ray effects as the cast writes each ray: the readings must be bit for
    bit those of the bare cast followed by Effects.apply (the pass BeamDivergence still needs)."""
    worlds = [posed(model, x) for x in (0.0, 0.4, -0.3)]
    lidar = rs.Lidar(model, "ahead", patterns.spinning(8, (-20, 20), 90), effects=chosen, seed=4)
    cam = rs.DepthCamera(model, "eye", 40, 30, effects=chosen, seed=4)
    effects = fx.prepare(model, chosen, seed=4)
    for sensor, pos, rot, rays, width in (
            (lidar, [d.site_xpos[lidar.site] for d in worlds], [d.site_xmat[lidar.site] for d in worlds],
             lidar._fixed.directions, None),
            (cam, [d.cam_xpos[cam.camid] for d in worlds], [d.cam_xmat[cam.camid] for d in worlds],
             cam._cast_rays, 40)):
        sensor.frame = 5
        got = sensor.scan(worlds, world=[3, 1, 2]) if sensor is lidar else sensor.render(worlds, world=[3, 1, 2])
        scene = sensor.scene
        bare = scene.cast_frame(np.array(pos), np.array(rot), rays, poses=scene.posed(worlds), image_width=width)
        rng, status, intensity = effects.apply(bare.dist, bare.geomid, bare.normal, rays, 0,
                                               np.array(rot).reshape(-1, 3, 3), 1, np.array([3, 1, 2]), 5)
        shape = got.status.shape
        np.testing.assert_array_equal(got.status, status.reshape(shape))
        assert np.array_equal(got.range if sensor is lidar else got._range, rng.reshape(shape), equal_nan=True)
        np.testing.assert_array_equal(got.geomid, bare.geomid.reshape(shape))
        np.testing.assert_array_equal(got.normal, bare.normal.reshape(*shape, 3))
        assert (got.intensity is None) == (intensity is None)
        if intensity is not None:
            np.testing.assert_array_equal(got.intensity, intensity.reshape(shape))
        assert np.any(status != Status.HIT) and np.any(status == Status.HIT)


# ---------------------------------------------------------------- StereoDepth

STEREO_XML = """<mujoco><worldbody>
  <geom name="wall" type="plane" size="0 0 1" pos="0 0 -{z}"/>
  <geom name="box" type="box" size="0.2 0.2 0.2" pos="0 0 -1"/>
  <body name="probe" pos="0 0 0"><joint type="slide" axis="0 0 1"/><geom type="sphere" size="0.01" pos="9 9 9"/></body>
  <camera name="c" pos="0 0 0" fovy="58" resolution="320 240"/>
  <camera name="ortho" pos="0 0 0" fovy="1" projection="orthographic" resolution="8 6"/>
</worldbody></mujoco>"""


def stereo_scene(z, box=True):
    xml = STEREO_XML.format(z=z)
    if not box:
        xml = xml.replace('<geom name="box"', '<geom name="box" rgba="0 0 0 0"')
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


@pytest.mark.parametrize("z", [1.0, 2.5, 6.0])
def test_stereo_noise_std_follows_the_disparity_formula(z):
    """sigma_z = z^2 subpixel / (fx baseline) over 76800 pixels of a wall facing the camera: the sample
    std's relative standard error is 1/sqrt(2N) = 0.26%, so 2% is a ~8-sigma tolerance; the mean within
    5 standard errors; corners and centre alike (the noise is in depth, not along the ray)."""
    model, data = stereo_scene(z, box=False)
    stereo = fx.StereoDepth(baseline=0.05, subpixel=0.1)
    cam = rs.DepthCamera(model, "c", effects=[stereo], seed=3)
    frame = cam.render(data)
    fx_pixels = cam.intrinsics[0]
    sigma = z**2 * 0.1 / (fx_pixels * 0.05)
    depth = frame.depth.astype(np.float64)
    assert np.all(frame.status == Status.HIT)
    assert abs(depth.std() / sigma - 1) < 0.02, (depth.std(), sigma)
    assert abs(depth.mean() - z) < 5 * sigma / np.sqrt(depth.size)
    centre, corners = depth[80:160, 107:213], np.concatenate([depth[:60, :80].ravel(), depth[-60:, -80:].ravel()])
    for part in (centre, corners):
        assert abs(part.std() / sigma - 1) < 0.05
    # each point stays on its pixel's ray: range / depth is the ray's secant
    np.testing.assert_allclose(frame.range / frame.depth, 1 / -cam.directions[..., 2], rtol=1e-5)
    again = rs.DepthCamera(model, "c", effects=[stereo], seed=3).render(data)
    np.testing.assert_array_equal(again.depth, frame.depth)  # keyed by seed, world, pixel, frame


def test_stereo_limits_and_invalid_values():
    model, data = stereo_scene(2.0, box=False)
    near = rs.DepthCamera(model, "c", effects=[fx.StereoDepth.preset("d435")]).render(data)  # min 0.28 m
    assert np.all(near.status == Status.HIT) and np.all(near.depth > 1.5)
    too_near = rs.DepthCamera(model, "c", effects=[fx.StereoDepth.preset("d435", min_depth=3.0, invalid=np.nan)])
    frame = too_near.render(data)
    assert np.all(frame.status == Status.TOO_NEAR) and np.all(np.isnan(frame.depth)) and np.all(frame.geomid == -1)
    far = rs.DepthCamera(model, "c", effects=[fx.StereoDepth.preset("d455", max_depth=1.5, invalid=-1.0)]).render(data)
    assert np.all(far.status == Status.BEYOND_MAX) and np.all(far.depth == -1) and np.all(far.range == -1)
    # a miss reads the invalid value too: the wall moved behind the camera
    sky = mujoco.MjModel.from_xml_string(STEREO_XML.format(z=2.0).replace('pos="0 0 -2.0"', 'pos="0 0 5"'))
    sky_data = mujoco.MjData(sky)
    mujoco.mj_forward(sky, sky_data)
    empty = rs.DepthCamera(sky, "c", effects=[fx.StereoDepth(0.05)]).render(sky_data)
    miss = empty.status == Status.NO_RETURN
    assert miss.mean() > 0.8 and np.all(empty.depth[miss] == 0)  # all but the box
    assert fx.StereoDepth.preset("d415").baseline == 0.055 and fx.StereoDepth.preset("d455").min_depth == 0.52
    # dark surfaces drop out through Intensity + IntensityDropout and read the invalid value too
    dark = rs.DepthCamera(model, "c", effects=[fx.StereoDepth(0.05, invalid=-1.0), fx.Intensity({"wall": 0.0}),
                                               fx.IntensityDropout(1.0, 0.5)]).render(data)
    assert np.all(dark.status == Status.DROPPED) and np.all(dark.depth == -1)


def test_stereo_edge_dropout_is_the_second_imagers_occlusion_band():
    """The 0.4 m box 0.8 m away in front of a wall 2 m away: the band left of the box is as wide as the
    disparity step fx b (1/0.8 - 1/2) pixels; nothing else drops."""
    model, data = stereo_scene(2.0)
    stereo = fx.StereoDepth(0.05, subpixel=0.0, edge_dropout=True)
    cam = rs.DepthCamera(model, "c", effects=[stereo])
    frame = cam.render(data)
    box = model.geom("box").id
    step = cam.intrinsics[0] * 0.05 * (1 / 0.8 - 1 / 2.0)
    dropped = frame.status == Status.DROPPED
    rows = np.flatnonzero(np.any(frame.geomid == box, axis=1))
    for r in rows[2:-2]:
        box_cols = np.flatnonzero(frame.geomid[r] == box)
        band = np.flatnonzero(dropped[r])
        assert band.max() == box_cols[0] - 1 and abs(len(band) - step) <= 1.0, (r, len(band), step)
    assert not dropped[np.setdiff1d(np.arange(frame.geomid.shape[0]), rows)].any()
    assert np.all(frame.depth[dropped] == 0) and np.all(frame.geomid[dropped] == -1)
    plain = rs.DepthCamera(model, "c", effects=[fx.StereoDepth(0.05, subpixel=0.0)]).render(data)
    assert not np.any(plain.status == Status.DROPPED)


def test_stereo_in_the_cast_kernel_equals_the_effects_pass():
    model, data = stereo_scene(2.0)
    chosen = [fx.StereoDepth(0.05, 0.2, min_depth=0.9, max_depth=1.9), fx.Dropout(0.1), fx.Intensity()]
    cam = rs.DepthCamera(model, "c", 80, 60, effects=chosen, seed=2)
    cam.frame = 4
    got = cam.render(data)
    effects = fx.prepare(model, chosen, seed=2, camera=(*cam.intrinsics, 80))
    rot = data.cam_xmat[cam.camid].reshape(1, 3, 3)
    bare = cam.scene.cast_frame(data.cam_xpos[cam.camid], rot[0], cam._cast_rays, poses=cam.scene.posed(data),
                                image_width=80)
    rng, status, _ = effects.apply(bare.dist, bare.geomid, bare.normal, cam._cast_rays, 0, rot, 1, np.array([0]), 4)
    np.testing.assert_array_equal(got.range.ravel(), rng)
    np.testing.assert_array_equal(got.status.ravel(), status)
    assert {Status.HIT, Status.TOO_NEAR, Status.DROPPED} <= set(np.unique(status).tolist())


def test_stereo_bad_input():
    model, data = stereo_scene(2.0)
    with pytest.raises(ValueError, match="StereoDepth is for a perspective DepthCamera"):
        rs.DepthCamera(model, "ortho", effects=[fx.StereoDepth(0.05)])
    with pytest.raises(ValueError, match="StereoDepth is for a perspective DepthCamera"):
        rs.Lidar(model, body="probe", pattern=patterns.vlp16(), effects=[fx.StereoDepth(0.05)])
    with pytest.raises(ValueError, match="leave out RangeLimits"):
        rs.DepthCamera(model, "c", effects=[fx.StereoDepth(0.05), fx.RangeLimits()])
    with pytest.raises(ValueError, match="one depth per pixel"):
        rs.DepthCamera(model, "c", effects=[fx.StereoDepth(0.05), fx.BeamDivergence(0.01, mode="all")])
    with pytest.raises(ValueError, match="StereoDepth.baseline must be >"):
        fx.StereoDepth(0.0)
    with pytest.raises(ValueError, match="min_depth .* must not exceed"):
        fx.StereoDepth(0.05, min_depth=2.0, max_depth=1.0)
    with pytest.raises(ValueError, match="name must be one of"):
        fx.StereoDepth.preset("kinect")
    with pytest.raises(TypeError, match="edge_dropout must be a bool"):
        fx.StereoDepth(0.05, edge_dropout="yes")


def test_material_intensity_on_a_plane_at_known_angles():
    """I = rho * cos(incidence) * exp(-a d) on a floor seen from 2 m at elevations -5 to -85 degrees:
    cos(incidence) = sin|elevation|, d = 2 / sin|elevation|; rho the mean rgb of the floor's material
    (its own rgba ignored), of a plain geom's rgba, or the per-geom override."""
    xml = """<mujoco><asset><material name="paint" rgba=".2 .5 .8 1"/></asset><worldbody>
      <geom name="floor" type="plane" size="0 0 1" material="paint" rgba="1 1 1 1"/>
      <geom name="plain" type="plane" size="0 0 1" pos="0 0 4" zaxis="0 0 -1" rgba=".9 .3 .6 1"/>
      <site name="s" pos="0 0 2"/></worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    elevation = np.linspace(-85, -5, 33)
    pattern = patterns.spinning(elevations=list(elevation) + list(-elevation), horizontal_samples=4)
    el = np.radians(np.abs(pattern.elevation))
    d = 2 / np.sin(el)
    a = 0.05
    scan = rs.Lidar(model, "s", pattern, effects=[fx.Intensity(reflectivity="material", attenuation=a)]).scan(data)
    rho = np.where(pattern.elevation < 0, np.mean([0.2, 0.5, 0.8]), np.mean([0.9, 0.3, 0.6]))
    np.testing.assert_allclose(scan.range, d, rtol=1e-5)
    np.testing.assert_allclose(scan.intensity, rho * np.sin(el) * np.exp(-a * d), rtol=1e-5, atol=1e-7)
    override = rs.Lidar(model, "s", pattern, effects=[fx.Intensity(reflectivity={"plain": 0.25})]).scan(data)
    np.testing.assert_allclose(override.intensity, np.where(pattern.elevation < 0, rho, 0.25) * np.sin(el),
                               rtol=1e-5, atol=1e-7)
    with pytest.raises(TypeError, match='reflectivity must be "material" or a mapping'):
        fx.Intensity(reflectivity="rgba")
