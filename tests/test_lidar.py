"""Lidar against mj_ray and mj_multiRay; batches; frames; range limits; bad input; `raysensor scan`."""

from pathlib import Path

import mujoco
import numpy as np
import pytest

import raysensor as rs
from raysensor import cli, patterns
from raysensor.bench.models import demo_model
from raysensor.check import compare, mj_ray_reference
from raysensor.scene import RayHits

XML = """<mujoco><worldbody>
  <geom name="floor" type="plane" size="0 0 1"/>
  <geom name="wall" type="plane" size="3 2 1" pos="4 0 2" euler="0 -90 0"/>
  <geom name="s1" type="sphere" size="0.5" pos="2 1 0.5"/>
  <geom name="s2" type="sphere" size="0.3" pos="-1.5 -1 0.8"/>
  <geom name="s3" type="sphere" size="0.8" pos="0 3 1" contype="0" conaffinity="0"/>
  <site name="world_site" pos="0 0 3" euler="0 30 0"/>
  <body name="base" pos="0 0 0.3">
    <joint name="x" type="slide" axis="1 0 0"/><joint name="yaw" type="hinge" axis="0 0 1"/>
    <joint name="tilt" type="hinge" axis="0 1 0"/>
    <geom name="chassis" type="sphere" size="0.25"/>
    <site name="lidar" pos="0.1 0 0.4" euler="5 -10 20"/>
  </body>
</worldbody></mujoco>"""


@pytest.fixture(scope="module")
def model():
    return mujoco.MjModel.from_xml_string(XML)


def posed(model, qpos):
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_forward(model, data)
    return data


def world_rays(data, site, pattern):
    """World-frame rays of a pattern, built independently with numpy."""
    R = data.site_xmat[site].reshape(3, 3)
    return data.site_xpos[site] + pattern.origins @ R.T, pattern.directions @ R.T


def lidar_body(model):
    return model.body("base").id


def as_hits(scan):
    hit = np.isfinite(scan.range)
    return RayHits(np.where(hit, scan.range, -1), scan.geomid, scan.normal)


@pytest.mark.parametrize("qpos", [[0, 0, 0], [0.7, 1.1, 0.2], [-0.4, -2.5, -0.3]])
def test_spinning_scan_matches_mj_ray(model, qpos):
    data = posed(model, qpos)
    pattern = patterns.spinning(8, (-85, 20), 90)
    lidar = rs.Lidar(model, "lidar", pattern, bodyexclude=lidar_body(model))
    scan = lidar.scan(data)
    assert scan.range.shape == (720,) and scan.range.dtype == np.float32 and scan.points.shape == (720, 3)
    site, body = model.site("lidar").id, model.body("base").id
    assert lidar.bodyexclude == body
    pnt, vec = world_rays(data, site, pattern)
    ref = mj_ray_reference(model, data, pnt, vec, bodyexclude=body)
    assert (ref.geomid >= 0).mean() > 0.5 and len(np.unique(ref.geomid)) >= 4
    assert not np.any(ref.geomid == model.geom("chassis").id)
    unexcluded = mj_ray_reference(model, data, pnt, vec)
    assert np.any(unexcluded.geomid == model.geom("chassis").id)  # so the exclusion is tested
    result = compare(model, data, pnt, vec, as_hits(scan), ref)
    assert result.ok, result.summary()
    assert (result.status == 0).mean() > 0.99
    assert np.all(np.isinf(scan.range[ref.geomid < 0])) and np.all(np.isnan(scan.points[ref.geomid < 0]))


def test_scan_matches_mj_multiray(model):
    data = posed(model, [0.3, 0.5, 0.1])
    pattern = patterns.vlp16(horizontal_samples=360)
    scan = rs.Lidar(model, "lidar", pattern, precision="float64").scan(data)
    site = model.site("lidar").id
    pnt, vec = world_rays(data, site, pattern)
    n = len(vec)
    geomid, dist, normal = np.zeros(n, np.int32), np.zeros(n), np.zeros(n * 3)
    mujoco.mj_multiRay(model, data, pnt[0], vec.ravel(), None, 1, model.site_bodyid[site], geomid, dist, normal, n,
                       mujoco.mjMAXVAL)
    ref = RayHits(dist, geomid, normal.reshape(n, 3))
    result = compare(model, data, pnt, vec, as_hits(scan), ref, "float64")
    assert result.ok and (result.status == 0).mean() > 0.999, result.summary()
    assert (geomid >= 0).mean() > 0.5


def test_grid_pattern_casts_per_ray_origins(model):
    data = posed(model, [1.0, 0.4, 0.0])
    pattern = patterns.grid(resolution=0.25, size=(1.5, 1.0))
    lidar = rs.Lidar(model, "lidar", pattern, bodyexclude=-1)  # the chassis is below: not excluded
    scan = lidar.scan(data)
    pnt, vec = world_rays(data, model.site("lidar").id, pattern)
    assert len(np.unique(pnt.round(9), axis=0)) == len(pattern)
    ref = mj_ray_reference(model, data, pnt, vec)
    assert np.any(ref.geomid == model.geom("chassis").id) and np.any(ref.geomid == model.geom("floor").id)
    result = compare(model, data, pnt, vec, as_hits(scan), ref)
    assert result.ok and (result.status == 0).all(), result.summary()


def test_batch_equals_one_at_a_time(model):
    lidar = rs.Lidar(model, "lidar", patterns.spinning(4, (-20, 10), 60))
    worlds = [posed(model, q) for q in ([0, 0, 0], [0.5, 1, 0.1], [-1, 3, -0.2])]
    batch = lidar.scan(worlds)
    assert batch.range.shape == (3, 240) and batch.points_world.shape == (3, 240, 3)
    for w, data in enumerate(worlds):
        one = lidar.scan(data)
        for field in ("range", "geomid", "normal", "points", "points_world"):
            np.testing.assert_array_equal(getattr(batch, field)[w], getattr(one, field))
    assert not np.array_equal(batch.range[0], batch.range[1])


def test_points_world_is_site_pose_applied_to_points(model):
    data = posed(model, [0.2, -0.8, 0.15])
    scan = rs.Lidar(model, "lidar", patterns.spinning(6, (-40, 10), 50), bodyexclude=lidar_body(model)).scan(data)
    site = model.site("lidar").id
    hit = scan.hit
    assert hit.mean() > 0.5
    expect = data.site_xpos[site] + scan.points[hit].astype(np.float64) @ data.site_xmat[site].reshape(3, 3).T
    np.testing.assert_allclose(scan.points_world[hit], expect, atol=2e-5)
    # and they are where mj_ray's rays end
    pnt, vec = world_rays(data, site, scan.pattern)
    ref = mj_ray_reference(model, data, pnt, vec, bodyexclude=lidar_body(model))
    assert np.array_equal(ref.geomid >= 0, hit)
    np.testing.assert_allclose(scan.points_world[hit], (pnt + ref.dist[:, None] * vec)[hit], rtol=1e-5, atol=2e-5)
    # the site-frame points lie along the pattern's directions at the reported range
    np.testing.assert_allclose(scan.points[hit], scan.pattern.directions[hit] * scan.range[hit, None], atol=1e-5)
    assert np.array_equal(scan.ring, scan.pattern.ring) and scan.azimuth is scan.pattern.azimuth


def test_range_limits_read_inf(model):
    data = posed(model, [0, 0.3, 0])
    pattern = patterns.spinning(8, (-30, 20), 90)
    full = rs.Lidar(model, "lidar", pattern).scan(data)
    lim = rs.Lidar(model, "lidar", pattern, min_range=1.0, max_range=3.0).scan(data)
    inside = full.hit & (full.range >= 1) & (full.range <= 3)
    assert inside.any() and (full.hit & ~inside).any()
    assert np.array_equal(lim.hit, inside)
    np.testing.assert_array_equal(lim.range[inside], full.range[inside])
    assert np.all(np.isinf(lim.range[~inside])) and np.all(lim.geomid[~inside] == -1)
    assert np.all(lim.normal[~inside] == 0) and np.all(np.isnan(lim.points_world[~inside]))


@pytest.mark.parametrize("alignment", ["yaw", "world"])
def test_alignment(model, alignment):
    data = posed(model, [0.5, 0.8, 0.4])  # the base is yawed and tilted
    site = model.site("lidar").id
    pattern = patterns.grid(resolution=0.3, size=(1.2, 0.9))
    scan = rs.Lidar(model, "lidar", pattern, alignment=alignment, bodyexclude=lidar_body(model)).scan(data)
    R = data.site_xmat[site].reshape(3, 3)
    yaw = np.arctan2(R[1, 0], R[0, 0]) if alignment == "yaw" else 0.0
    frame = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    pnt, vec = data.site_xpos[site] + pattern.origins @ frame.T, pattern.directions @ frame.T
    assert np.allclose(vec, [0, 0, -1])  # straight down, whatever the tilt
    ref = mj_ray_reference(model, data, pnt, vec, bodyexclude=lidar_body(model))
    result = compare(model, data, pnt, vec, as_hits(scan), ref)
    assert result.ok and (result.status == 0).all() and (ref.geomid >= 0).all(), result.summary()
    np.testing.assert_allclose(scan.points_world, pnt + ref.dist[:, None] * vec, atol=1e-5)
    tilted = rs.Lidar(model, "lidar", pattern).scan(data)
    assert not np.allclose(tilted.range, scan.range)  # the site-aligned grid does tilt


def test_auto_bodyexclude_on_world_site_excludes_nothing(model):
    data = posed(model, [0, 0, 0])
    lidar = rs.Lidar(model, "world_site", [[0, 0, -1], [1, 0, -1]])
    assert len(lidar.excluded_geoms(data)) == 0
    scan = lidar.scan(data)
    assert np.all(scan.geomid >= 0)  # world geoms (the floor) are hit
    assert rs.Lidar(model, model.site("lidar").id, [[1, 0, 0]]).site == model.site("lidar").id


@pytest.mark.parametrize("kwargs, err, words", [
    (dict(site="nope"), ValueError, "site 'nope' is not in the model"),
    (dict(site=7), ValueError, "site id"),
    (dict(site=1.5), TypeError, "site"),
    (dict(pattern=np.zeros((3, 2))), ValueError, "shape"),
    (dict(pattern=np.zeros((0, 3))), ValueError, "N >= 1"),
    (dict(pattern=[[0, 0, 0]]), ValueError, "non-zero"),
    (dict(min_range=2, max_range=1), ValueError, "min_range"),
    (dict(min_range=-1), ValueError, "min_range"),
    (dict(max_range="far"), TypeError, "max_range"),
    (dict(bodyexclude="mine"), ValueError, "bodyexclude"),
    (dict(bodyexclude=99), ValueError, "bodyexclude"),
    (dict(precision="float16"), ValueError, "precision"),
    (dict(alignment="base"), ValueError, "alignment"),
])
def test_bad_input(model, kwargs, err, words):
    args = dict(site="lidar", pattern=[[1, 0, 0]]) | kwargs
    with pytest.raises(err, match=words):
        rs.Lidar(model, args.pop("site"), args.pop("pattern"), **args)


def test_bad_data(model):
    lidar = rs.Lidar(model, "lidar", [[1, 0, 0]])
    with pytest.raises(TypeError, match="data"):
        lidar.scan(3)
    with pytest.raises(ValueError, match="data"):
        lidar.scan([])
    with pytest.raises(ValueError, match="another model"):
        lidar.scan(mujoco.MjData(demo_model()))


# ---- the command line: raysensor scan / check ------------------------------------------------------

def read_ply(path):
    raw = Path(path).read_bytes()
    head, body = raw.split(b"end_header\n", 1)
    types = {"float": "<f4", "ushort": "<u2", "int": "<i4"}
    props = [line.split()[1:] for line in head.decode().splitlines() if line.startswith("property")]
    return np.frombuffer(body, dtype=[(name, types[t]) for t, name in props])


@pytest.fixture(scope="module")
def model_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("models") / "lidar.xml"
    extra = '<geom name="box" type="box" size=".2 .2 .2" pos="-2 2 0.2"/></worldbody>'
    sensors = '<sensor><rangefinder site="lidar"/><rangefinder site="world_site"/></sensor></mujoco>'
    path.write_text(XML.replace("</worldbody>", extra).replace("</mujoco>", sensors))
    return str(path)


def test_cli_scan_writes_the_scan(model_file, tmp_path, capsys):
    out = tmp_path / "scan.ply"
    assert cli.main(["scan", model_file, "--site", "lidar", "--pattern", "vlp16", "-o", str(out)]) == 0
    printed = capsys.readouterr()
    assert "returns" in printed.out
    assert printed.err == ""  # the box is scanned too: nothing to warn about
    cloud = read_ply(out)
    assert cloud.dtype.names == ("x", "y", "z", "range", "ring", "geomid")  # no intensity column unless asked
    model = mujoco.MjModel.from_xml_path(model_file)
    data = posed(model, np.zeros(model.nq))
    scan = rs.Lidar(model, "lidar", patterns.vlp16()).scan(data)
    assert (scan.geomid == model.geom("box").id).any()  # the box is scanned
    hit = scan.hit
    assert len(cloud) == hit.sum() > 1000
    np.testing.assert_array_equal(np.stack([cloud["x"], cloud["y"], cloud["z"]], -1), scan.points[hit])
    np.testing.assert_array_equal(cloud["range"], scan.range[hit])
    np.testing.assert_array_equal(cloud["ring"], scan.ring[hit])
    np.testing.assert_array_equal(cloud["geomid"], scan.geomid[hit])
    assert set(np.unique(cloud["ring"])) == set(range(16))


def test_cli_scan_world_frame_and_intensity(model_file, tmp_path, capsys):
    """--frame world writes points_world; --intensity fills the intensity column from the effect."""
    out = tmp_path / "world.ply"
    assert cli.main(["scan", model_file, "--site", "lidar", "--frame", "world", "--intensity", "-o", str(out)]) == 0
    assert "world frame, with intensity" in capsys.readouterr().out
    cloud = read_ply(out)
    assert cloud.dtype.names == ("x", "y", "z", "range", "intensity", "ring", "geomid")
    model = mujoco.MjModel.from_xml_path(model_file)
    data = posed(model, np.zeros(model.nq))
    scan = rs.Lidar(model, "lidar", patterns.vlp16(), effects=[rs.effects.Intensity()]).scan(data)
    hit = scan.hit
    np.testing.assert_array_equal(np.stack([cloud["x"], cloud["y"], cloud["z"]], -1), scan.points_world[hit])
    np.testing.assert_array_equal(cloud["intensity"], scan.intensity[hit])
    assert np.all(cloud["intensity"] > 0)


def test_cli_check_passes_on_a_good_model(model_file, capsys):
    assert cli.main(["check", model_file, "--rays", "3000", "--seed", "3"]) == 0
    out = capsys.readouterr().out
    assert "OK" in out
    assert "random rays: 3000 rays" in out and "site rangefinder on 'lidar'" in out
    assert "site rangefinder on 'world_site'" in out


def test_cli_check_fails_when_raysensor_is_wrong(model_file, monkeypatch, capsys):
    import raysensor.scene

    real = raysensor.scene.ray

    def off_by_a_millimetre(*args, **kwargs):
        hits = real(*args, **kwargs)
        return RayHits(np.where(hits.geomid >= 0, hits.dist + 1e-3, hits.dist), hits.geomid, hits.normal)

    monkeypatch.setattr(raysensor.scene, "ray", off_by_a_millimetre)
    assert cli.main(["check", model_file, "--rays", "500"]) == 1
    assert "FAILED" in capsys.readouterr().out


@pytest.mark.parametrize("argv, words", [
    (["scan", "/nonexistent/model.xml", "--site", "lidar"], "cannot load model"),
    (["scan", "MODEL", "--site", "nope"], "site 'nope' is not in the model"),
    (["check", "/nonexistent/model.xml"], "cannot load model"),
    (["check", "MODEL", "--rays", "0"], "--rays"),
    (["check", "BROKEN"], "cannot load model"),
])
def test_cli_bad_input_exits_2(model_file, tmp_path, capsys, argv, words):
    broken = tmp_path / "broken.xml"
    broken.write_text("<mujoco><worldbody><geom type='sphere'")
    argv = [model_file if a == "MODEL" else str(broken) if a == "BROKEN" else a for a in argv]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert words in err and len(err.strip().splitlines()) == 1


# ---------------------------------------------------------------- Livox sequences, clouds and labels


def test_a_sequence_lidar_casts_the_next_frame_on_each_scan(model):
    seq = patterns.rosette(fov=60.0, points_per_second=20_000, frame_rate=10.0)
    lidar = rs.Lidar(model, "lidar", seq)
    data = posed(model, [0.2, 0.3, 0.1])
    scans = [lidar.scan(data) for _ in range(3)]
    for k, scan in enumerate(scans):
        np.testing.assert_array_equal(scan.pattern.directions, seq.frame(k).directions)
        ref = mj_ray_reference(model, data, data.site_xpos[lidar.site],
                               seq.frame(k).directions @ data.site_xmat[lidar.site].reshape(3, 3).T)
        np.testing.assert_array_equal(scan.geomid, ref.geomid)
    lidar.frame = 1  # replay
    np.testing.assert_array_equal(lidar.scan(data).range, scans[1].range)


def test_motion_distortion_takes_a_sequences_per_ray_time(model):
    from raysensor import effects as fx
    seq = patterns.livox("mid360")
    lidar = rs.Lidar(model, "lidar", seq, effects=[fx.MotionDistortion()])
    start, end = posed(model, [0.0, 0.0, 0.0]), posed(model, [0.5, 0.0, 0.0])
    end.time = start.time + 0.1
    scan = lidar.scan(start, end=end)
    np.testing.assert_allclose(scan.time, start.time + seq.frame(0).time)
    # the site moves 0.5 m along x over the sweep: each ray leaves from where the site is at its time
    origin = scan.points_world - scan.range[:, None] * (scan.pattern.directions @ start.site_xmat[lidar.site]
                                                         .reshape(3, 3).T)
    hit = scan.hit
    expected_x = start.site_xpos[lidar.site][0] + 0.5 * seq.frame(0).time / 0.1
    assert np.all(np.abs(origin[hit, 0] - expected_x[hit]) <= 1e-5 * (1 + scan.range[hit]))  # float32 ranges
    with pytest.raises(ValueError, match="needs a pattern with per-ray time"):
        rs.Lidar(model, "lidar", patterns.vlp16(), effects=[fx.MotionDistortion()])
    cloud = scan.cloud()
    np.testing.assert_allclose(cloud["time"], seq.frame(0).time[hit], atol=1e-6)


def test_cloud_fields_and_values_against_the_scan(model):
    from raysensor import effects as fx
    lidar = rs.Lidar(model, "lidar", patterns.spinning(8, (-30, 10), 90), effects=[fx.Intensity()])
    data = posed(model, [0.2, 0.3, 0.1])
    scan = lidar.scan(data)
    cloud = scan.cloud(labels=("geomid", "bodyid", "matid", "group"))
    assert cloud.dtype.names == ("x", "y", "z", "intensity", "ring", "time", "geomid", "bodyid", "matid", "group")
    assert [cloud.dtype[n] for n in ("x", "intensity", "ring", "time", "geomid")] == \
        [np.dtype("<f4"), np.dtype("<f4"), np.dtype("<u2"), np.dtype("<f4"), np.dtype("<i4")]
    hit = scan.hit
    assert 0 < len(cloud) == hit.sum() < len(hit)
    xyz = np.stack([cloud["x"], cloud["y"], cloud["z"]], 1)
    # the sensor-frame points are range x direction
    np.testing.assert_allclose(xyz, scan.range[hit, None] * lidar.pattern.directions[hit], rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(cloud["ring"], scan.ring[hit])
    np.testing.assert_array_equal(cloud["intensity"], scan.intensity[hit])
    assert np.all(cloud["intensity"] > 0) and np.all(cloud["time"] == 0)
    np.testing.assert_array_equal(cloud["geomid"], scan.geomid[hit])
    np.testing.assert_array_equal(cloud["bodyid"], model.geom_bodyid[scan.geomid[hit]])
    np.testing.assert_array_equal(scan.bodyid[~hit], -1)
    np.testing.assert_array_equal(cloud["group"], model.geom_group[scan.geomid[hit]])
    world = scan.cloud(frame="world", misses="nan")
    assert len(world) == len(hit) and np.all(np.isnan(world["x"][~hit]))
    np.testing.assert_allclose(world["z"][hit], scan.points_world[hit, 2], rtol=1e-6)
    batch = lidar.scan([data, posed(model, [0.0, 0.0, 0.0])])
    np.testing.assert_array_equal(batch.cloud(world=0)["x"], cloud["x"])
    with pytest.raises(ValueError, match="world"):
        batch.cloud()
    with pytest.raises(ValueError, match="frame must be one of"):
        scan.cloud(frame="site")
    with pytest.raises(ValueError, match="labels must be"):
        scan.cloud(labels=("colour",))


def test_cli_scan_writes_a_pcd_with_ring_and_time(model_file, tmp_path, capsys):
    from test_io import read_pcd
    out = tmp_path / "scan.pcd"
    assert cli.main(["scan", model_file, "--site", "lidar", "--pattern", "avia", "-o", str(out)]) == 0
    cloud = read_pcd(out)
    assert cloud.dtype.names == ("x", "y", "z", "intensity", "ring", "time", "geomid")
    model = mujoco.MjModel.from_xml_path(model_file)
    scan = rs.Lidar(model, "lidar", patterns.livox("avia")).scan(posed(model, np.zeros(model.nq)))
    np.testing.assert_array_equal(cloud, scan.cloud(labels=("geomid",)))
    assert cloud["time"].max() > 0.09  # the pattern's per-ray time over its 0.1 s frame


def test_a_sequence_lidar_pickles_and_goes_on_where_it_was(model, tmp_path):
    import pickle
    path = tmp_path / "scan.csv"
    path.write_text("0,0,80\n0.001,90,95\n0.002,180,90\n0.003,-90,100\n")
    data = posed(model, [0.2, 0.3, 0.1])
    for seq in (patterns.livox("avia"), patterns.livox("mid360"), patterns.from_csv(path, rays_per_frame=3)):
        lidar = rs.Lidar(model, "lidar", seq)
        lidar.scan(data)
        blob = pickle.dumps(lidar)
        path.unlink(missing_ok=True)  # a csv's rows travel with its sequence, not its file
        copy = pickle.loads(blob)
        assert copy.frame == 1 and copy.sequence.name == seq.name
        mine = mujoco.MjData(copy.model)
        mine.qpos[:] = data.qpos
        mujoco.mj_forward(copy.model, mine)
        np.testing.assert_array_equal(copy.scan(mine).range, lidar.scan(data).range)
