"""raysensor.ray / Scene against mj_ray: random scenes, every filter, batches, bad input."""

import warnings

import mujoco
import numpy as np
import pytest
from scenes import random_rays, random_scene

import raysensor as rs
from raysensor.check import compare, mj_ray_reference

SEEDS = range(24)
RAYS_PER_FILTER = 1500  # 24 scenes x 3 filter sets x 1500 = 108k rays


def filters(model, rng):
    yield dict()
    yield dict(geomgroup=rng.integers(0, 2, 6).astype(np.uint8), flg_static=False)
    yield dict(geomgroup=[1, 0, 1, 0, 1, 1], bodyexclude=int(rng.integers(0, model.nbody)))


@pytest.mark.parametrize("seed", SEEDS)
def test_matches_mj_ray_float32(seed):
    model, data = random_scene(seed)
    rng = np.random.default_rng(1000 + seed)
    for f in filters(model, rng):
        pnt, vec, kind = random_rays(model, data, rng, RAYS_PER_FILTER)
        ref = mj_ray_reference(model, data, pnt, vec, **f)
        hits = rs.ray(model, data, pnt, vec, **f)
        cmp = compare(model, data, pnt, vec, hits, ref, "float32")
        if not f:
            assert (ref.geomid >= 0).mean() > 0.3  # the rays do hit things
        assert cmp.ok, f"{f}: {cmp.summary()}; first failures {cmp.failures[:5]}"
        # rays that neither start on a surface nor graze a silhouette agree outright
        clear = (kind != 2) & (kind != 3)
        assert (cmp.status[clear] == 0).mean() > 0.995, cmp.summary()
        agree = (cmp.status == 0) & (ref.geomid >= 0)
        np.testing.assert_allclose(hits.normal[agree], ref.normal[agree], atol=2e-3)
        assert np.all(hits.normal[hits.geomid < 0] == 0) and np.all(hits.dist[hits.geomid < 0] == -1)


@pytest.mark.parametrize("seed", SEEDS[:8])
def test_matches_mj_ray_float64(seed):
    model, data = random_scene(seed)
    rng = np.random.default_rng(2000 + seed)
    for f in filters(model, rng):
        pnt, vec, kind = random_rays(model, data, rng, RAYS_PER_FILTER)
        ref = mj_ray_reference(model, data, pnt, vec, **f)
        hits = rs.ray(model, data, pnt, vec, **f, precision="float64")
        assert hits.dist.dtype == np.float64
        cmp = compare(model, data, pnt, vec, hits, ref, "float64")
        assert cmp.ok, cmp.summary()
        clear = (kind != 2) & (kind != 3)
        assert (cmp.status[clear] == 0).mean() > 0.999, cmp.summary()
        agree = (cmp.status == 0) & (ref.geomid >= 0)
        rel = np.abs(hits.dist[agree] - ref.dist[agree]) / np.maximum(ref.dist[agree], 1e-3)
        assert rel.max() < 1e-9
        np.testing.assert_allclose(hits.normal[agree], ref.normal[agree], atol=1e-9)


ONE = """<mujoco><worldbody>
  <geom name="floor" type="plane" size="0 0 1"/>
  <geom name="a" type="sphere" size="1" pos="0 0 5"/>
  <geom name="b" type="sphere" size="1" pos="0 0 5"/>
  <geom name="edge" type="plane" size="1 2 1" pos="5 0 1"/>
  <body name="ball" pos="2 0 1"><freejoint/><geom name="c" size="0.5"/></body>
</worldbody></mujoco>"""


@pytest.fixture(scope="module")
def one():
    model = mujoco.MjModel.from_xml_string(ONE)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def cast_one(model, data, pnt, vec, **kw):
    h = rs.ray(model, data, np.asarray(pnt, float), np.asarray([vec], float), **kw)
    return float(h.dist[0]), int(h.geomid[0])


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_exact_rules(one, precision):
    model, data = one
    kw = dict(precision=precision)
    assert cast_one(model, data, [1, -3, 5], [0, 1, 0], **kw) == (3.0, 1)  # tangent hits; tie -> lower id
    assert cast_one(model, data, [0, 0, 4], [0, 0, 1], **kw) == (0.0, 1)  # origin on the surface
    assert cast_one(model, data, [0, 0, 4], [0, 0, -1], **kw) == (0.0, 1)
    assert cast_one(model, data, [0, 0, 5.5], [0, 0, 1], **kw) == (0.5, 1)  # inside: exit root
    assert cast_one(model, data, [0, 0, 10], [0, 0, -2], **kw) == (2.0, 1)  # units of |vec|
    assert cast_one(model, data, [20, 0, -1], [0, 0, 1], **kw) == (-1.0, -1)  # plane is one-sided
    assert cast_one(model, data, [6, 2, 3], [0, 0, -1], **kw) == (2.0, 3)  # finite plane edge is inclusive
    assert cast_one(model, data, [6, 2.0001, 3], [0, 0, -1], **kw) == (3.0, 0)
    assert cast_one(model, data, [0, 0, 10], [0, 0, -1], bodyexclude=0, **kw) == (-1.0, -1)
    assert cast_one(model, data, [2, 0, 10], [0, 0, -1], flg_static=False, **kw) == (8.5, 4)


def test_matches_mj_ray_exact_rules(one):
    model, data = one
    pnt = np.array([[1, -3, 5], [0, 0, 4], [0, 0, 5.5], [6, 2, 3], [6, 2.0001, 3], [20, 0, -1.0]])
    vec = np.array([[0, 1, 0], [0, 0, -1], [0, 0, 1], [0, 0, -1], [0, 0, -1], [0, 0, 1.0]])
    ref = mj_ray_reference(model, data, pnt, vec)
    for precision in ("float32", "float64"):
        hits = rs.ray(model, data, pnt, vec, precision=precision)
        np.testing.assert_array_equal(hits.geomid, ref.geomid)
        np.testing.assert_array_equal(hits.dist, ref.dist)


def test_batch_equals_one_world_at_a_time():
    model, data = random_scene(7)
    worlds = []
    for k in range(4):
        d = mujoco.MjData(model)
        d.qpos[:] = np.random.default_rng(k).normal(size=model.nq)
        mujoco.mj_forward(model, d)
        worlds.append(d)
    rng = np.random.default_rng(0)
    pnt, vec, _ = random_rays(model, data, rng, 20000)
    scene = rs.Scene(model)
    scene.update(worlds)
    shared = scene.cast(pnt, vec)  # (N, 3) shared by every world
    per_world = scene.cast(pnt[None].repeat(4, 0), vec[None].repeat(4, 0))
    assert shared.dist.shape == (4, 20000) and shared.normal.shape == (4, 20000, 3)
    for k, d in enumerate(worlds):
        single = rs.ray(model, d, pnt, vec)
        for a, b in zip(single, shared):
            np.testing.assert_array_equal(a, b[k])
        for a, b in zip(single, per_world):
            np.testing.assert_array_equal(a, b[k])
    # one origin per world, shape (W, 1, 3)
    origins = rng.uniform(-1, 1, (4, 1, 3))
    per_origin = scene.cast(origins, vec)
    for k, d in enumerate(worlds):
        np.testing.assert_array_equal(rs.ray(model, d, origins[k, 0], vec).dist, per_origin.dist[k])


def test_threads_do_not_change_results():
    model, data = random_scene(3)
    pnt, vec, _ = random_rays(model, data, np.random.default_rng(1), 50000)
    scene = rs.Scene(model)
    scene.update(data)
    a = scene.cast(pnt, vec, threads=1)
    for threads in (2, 3):  # (782 tiles in chunks of 64: the last one shorter)
        for x, y in zip(a, scene.cast(pnt, vec, threads=threads)):
            np.testing.assert_array_equal(x, y)


def test_scene_reuses_kernel_and_reads_new_poses(one):
    model, data = one
    scene = rs.Scene(model)
    scene.update(data)
    before = scene.cast([2, 0, 10], [[0, 0, -1]]).dist[0]
    d2 = mujoco.MjData(model)
    d2.qpos[:3] = [2, 0, 3]
    mujoco.mj_forward(model, d2)
    table = scene.geometry.table()
    scene.update(d2)
    assert scene.geometry.table() is table  # the same geom table and kernel
    assert before == 8.5 and scene.cast([2, 0, 10], [[0, 0, -1]]).dist[0] == 6.5


def test_empty_and_no_geoms(one):
    model, data = one
    hits = rs.ray(model, data, [0, 0, 0], np.zeros((0, 3)))
    assert hits.dist.shape == (0,) and hits.normal.shape == (0, 3)
    empty = mujoco.MjModel.from_xml_string('<mujoco><worldbody><site name="s"/></worldbody></mujoco>')
    ed = mujoco.MjData(empty)
    mujoco.mj_forward(empty, ed)
    hits = rs.ray(empty, ed, [0, 0, 5], [[0, 0, -1]])
    assert hits.geomid[0] == -1 and hits.dist[0] == -1


def test_sdf_geoms_warn_or_raise():
    """mj_ray hits SDF geoms (ray marching); raysensor does not, and says so."""
    xml = """<mujoco><asset><mesh name="m" vertex="-1 -1 -1 1 -1 -1 -1 1 -1 1 1 -1 -1 -1 1 1 -1 1 -1 1 1 1 1 1"/></asset>
      <worldbody><geom type="sdf" mesh="m"/><geom size=".1" pos="3 0 0"/></worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    with pytest.warns(UserWarning, match="1 sdf"):
        rs.Scene(model)
    with pytest.raises(ValueError, match="1 sdf"):
        rs.Scene(model, strict=True)


def test_invisible_geoms_do_not_warn():
    xml = '<mujoco><worldbody><geom type="box" size="1 1 1" rgba="1 1 1 0"/><geom size="1"/></worldbody></mujoco>'
    model = mujoco.MjModel.from_xml_string(xml)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rs.Scene(model)


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        (dict(vec=[[0, 0, 0]]), ValueError, "vec must be finite with length"),
        (dict(vec=[[np.nan, 0, 1]]), ValueError, "vec must be finite"),
        (dict(vec=[[np.inf, 0, 1]]), ValueError, "vec must be finite"),
        (dict(vec=[[1e-16, 0, 0]]), ValueError, "vec must be finite with length"),
        (dict(pnt=[np.nan, 0, 0]), ValueError, "pnt must be finite"),
        (dict(pnt=[0, np.inf, 0]), ValueError, "pnt must be finite"),
        (dict(vec=[[0, 0, 1, 0]]), ValueError, "vec must have shape"),
        (dict(vec=np.ones((2, 2, 3))), ValueError, "vec must have shape"),
        (dict(pnt=np.zeros((3, 3)), vec=np.ones((2, 3))), ValueError, "pnt of shape"),
        (dict(pnt=[0, 0]), ValueError, "pnt of shape"),
        (dict(vec="up"), TypeError, "vec must be a numeric array"),
        (dict(geomgroup=[1, 1, 1]), ValueError, "geomgroup must be"),
        (dict(geomgroup="abcdef"), ValueError, "geomgroup must be"),
        (dict(precision="float16"), ValueError, "precision must be one of"),
        (dict(device="tpu"), ValueError, "device must be one of"),
        (dict(bodyexclude=99), ValueError, "bodyexclude must be -1 or a body id"),
        (dict(bodyexclude=-2), ValueError, "bodyexclude must be -1 or a body id"),
        (dict(bodyexclude=1.5), TypeError, "bodyexclude must be an int"),
    ],
)
def test_bad_input(one, kwargs, exc, match):
    model, data = one
    args = dict(pnt=[0, 0, 10], vec=[[0, 0, -1]]) | kwargs
    with pytest.raises(exc, match=match):
        rs.ray(model, data, **args)


def test_bad_data(one):
    model, _ = one
    other = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size="1"/></worldbody></mujoco>')
    with pytest.raises(ValueError, match="data belongs to another model"):
        rs.ray(model, mujoco.MjData(other), [0, 0, 10], [[0, 0, -1]])
    with pytest.raises(TypeError, match="data must be a mujoco.MjData"):
        rs.ray(model, "data", [0, 0, 10], [[0, 0, -1]])
    with pytest.raises(TypeError, match="model must be a mujoco.MjModel"):
        rs.Scene("model")
    scene = rs.Scene(model)
    with pytest.raises(RuntimeError, match="update"):
        scene.cast([0, 0, 1], [[0, 0, 1]])
    with pytest.raises(ValueError, match="at least one MjData"):
        scene.update([])
    scene.update([mujoco.MjData(model)] * 2)
    with pytest.raises(ValueError, match=r"\(2, N, 3\)"):
        scene.cast([0, 0, 1], np.ones((3, 5, 3)))


@pytest.mark.parametrize("nsphere", [3, 40, 700])
def test_culling_changes_nothing(nsphere):
    """The culling tree only skips work: results equal the kernel that tests every sphere."""
    from raysensor.bench.models import spheres_model

    model = spheres_model(nsphere, seed=nsphere)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    rng = np.random.default_rng(nsphere)
    cam = data.cam_xpos[0]
    target = data.geom_xpos[rng.integers(1, model.ngeom, 20000)]
    r = model.geom_size[1:, 0].max()
    vec = target - cam + rng.normal(size=(20000, 3)) * r  # many rays near silhouettes
    vec = vec[np.argsort(np.arctan2(vec[:, 1], vec[:, 0]))]  # coherent tiles, as a camera's
    scene = rs.Scene(model)

    def use(cull):
        scene.geometry.table().cull = cull
        scene.update(data)

    use(True)
    culled = scene.cast(cam, vec)
    use(False)
    for a, b in zip(culled, scene.cast(cam, vec)):
        np.testing.assert_array_equal(a, b)
    sub = slice(0, 20000, 7)
    result = compare(model, data, cam, vec[sub], rs.RayHits(*(x[sub] for x in culled)),
                     mj_ray_reference(model, data, cam, vec[sub]))
    assert result.ok, result.summary()
    # and rays with their own origins inside the sphere field
    pnt = rng.uniform(data.geom_xpos[1:].min(0), data.geom_xpos[1:].max(0), (5000, 3))
    full = scene.cast(pnt, vec[:5000])
    use(True)
    for a, b in zip(full, scene.cast(pnt, vec[:5000])):
        np.testing.assert_array_equal(a, b)


def test_cast_frame_matches_mj_ray():
    model, data = random_scene(11)
    rng = np.random.default_rng(11)
    local = rng.normal(size=(4000, 3))
    xmats = [np.linalg.qr(rng.normal(size=(3, 3)))[0] for _ in range(3)]
    xmats = [q * np.sign(np.linalg.det(q)) for q in xmats]  # proper rotations
    pos = rng.uniform(-2, 2, (3, 3))
    scene = rs.Scene(model)
    scene.update(data)
    for p, q in zip(pos, xmats):
        hits = scene.cast_frame(p, q.ravel(), local)
        world = local @ q.T
        result = compare(model, data, p, world, hits, mj_ray_reference(model, data, p, world))
        assert result.ok, result.summary()
        assert (result.status == 0).mean() > 0.999
    batch = rs.Scene(model)
    batch.update([data] * 3)
    hits = batch.cast_frame(pos, np.stack(xmats), local.astype(np.float32))
    for k in range(3):
        single = scene.cast_frame(pos[k], xmats[k], local.astype(np.float32))
        for a, b in zip(single, hits):
            np.testing.assert_array_equal(a, b[k])
    with pytest.raises(ValueError, match="pos must have shape"):
        batch.cast_frame(pos[0], np.stack(xmats), local)
    with pytest.raises(ValueError, match="xmat must have shape"):
        scene.cast_frame(pos[0], np.eye(4), local)
    with pytest.raises(ValueError, match="vec must be finite"):
        scene.cast_frame(pos[0], np.eye(3), np.zeros((2, 3)))


def test_per_ray_bodyexclude_matches_mj_ray():
    model, data = random_scene(13)
    rng = np.random.default_rng(13)
    pnt, vec, _ = random_rays(model, data, rng, 3000)
    body = rng.integers(-1, model.nbody, 3000)
    hits = rs.Scene(model)
    hits.update(data)
    got = hits.cast(pnt, vec, bodyexclude=body)
    for b in np.unique(body):
        sel = body == b
        ref = mj_ray_reference(model, data, pnt[sel], vec[sel], bodyexclude=int(b))
        result = compare(model, data, pnt[sel], vec[sel], rs.RayHits(*(x[sel] for x in got)), ref)
        assert result.ok, result.summary()
        # the same as a Scene built with that bodyexclude, bit for bit (same rays: same recentring)
        alone = rs.ray(model, data, pnt, vec, bodyexclude=int(b))
        for a, c in zip(alone, got):
            np.testing.assert_array_equal(a[sel], c[sel])
    with pytest.raises(ValueError, match="one per ray"):
        hits.cast(pnt, vec, bodyexclude=body[:10])
    with pytest.raises(ValueError, match="body ids in"):
        hits.cast(pnt[:2], vec[:2], bodyexclude=[0, model.nbody])


MOVING = """<mujoco><worldbody>
  <geom type="plane" size="0 0 1"/>
  <body name="ball" mocap="true" pos="-2 3 1"><geom size="0.5"/></body>
  <body name="panel" mocap="true" pos="0 -3 1" euler="80 0 0"><geom type="plane" size="1.5 1 1"/></body>
  {extra}
</worldbody></mujoco>"""


@pytest.mark.parametrize("nextra", [0, 40])  # without and with the culling tree
def test_moving_geoms_are_where_they_were_at_each_rays_time(nextra):
    extra = "".join(f'<body mocap="true" pos="{x} {y} 2.5"><geom size="0.2"/></body>'
                    for x, y in np.random.default_rng(1).uniform(-4, 4, (nextra, 2)))
    model = mujoco.MjModel.from_xml_string(MOVING.format(extra=extra))
    start, end = mujoco.MjData(model), mujoco.MjData(model)
    mujoco.mj_forward(model, start)
    end.mocap_pos[:] = start.mocap_pos + np.random.default_rng(2).normal(size=start.mocap_pos.shape)
    end.mocap_pos[0] = [2, 3, 1]  # the ball crosses the view
    end.mocap_quat[1] = [np.cos(0.3), 0, 0, np.sin(0.3)]  # the panel turns
    mujoco.mj_forward(model, end)
    rng = np.random.default_rng(3)
    n = 4000
    tau = np.repeat(np.linspace(0, 1, 8), n // 8)
    vec = rng.normal(size=(n, 3))
    vec[: n // 2] = np.array([0, 3, 1]) - [0, 0, 4] + rng.normal(size=(n // 2, 3)) * [2, 0.5, 0.5]
    pnt = np.array([0.0, 0.0, 4.0])
    scene = rs.Scene(model)
    scene.update(start, end)
    hits = scene.cast(pnt, vec, time=tau)
    posed = mujoco.MjData(model)
    for t in np.unique(tau):  # the reference: mocap bodies posed at each time
        posed.mocap_pos[:] = (1 - t) * start.mocap_pos + t * end.mocap_pos
        for b in range(model.nmocap):  # slerp: turn from start's orientation by t of the way to end's
            turn = np.zeros(3)
            mujoco.mju_subQuat(turn, end.mocap_quat[b], start.mocap_quat[b])
            posed.mocap_quat[b] = start.mocap_quat[b]
            mujoco.mju_quatIntegrate(posed.mocap_quat[b], turn, t)
        mujoco.mj_forward(model, posed)
        sel = tau == t
        ref = mj_ray_reference(model, posed, pnt, vec[sel])
        result = compare(model, posed, pnt, vec[sel], rs.RayHits(*(x[sel] for x in hits)), ref)
        assert result.ok, f"t={t}: {result.summary()}"
        assert (result.status == 0).mean() > 0.99
        agree = (result.status == 0) & (ref.geomid >= 0)
        np.testing.assert_allclose(hits.normal[sel][agree], ref.normal[agree], atol=1e-4)
    assert len(set(hits.geomid[tau == 0]) ^ set(hits.geomid[tau == 1])) > 0  # the motion shows
    # two equal states: exactly the static cast
    scene.update(start, start)
    still = rs.Scene(model)
    still.update(start)
    for a, b in zip(scene.cast(pnt, vec, time=tau), still.cast(pnt, vec)):
        np.testing.assert_array_equal(a, b)


def test_time_needs_two_states():
    model = mujoco.MjModel.from_xml_string(MOVING.format(extra=""))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    scene = rs.Scene(model)
    scene.update(data)
    with pytest.raises(ValueError, match="two states"):
        scene.cast([0, 0, 1], [[0, 0, -1]], time=[0.5])
    scene.update(data, data)
    with pytest.raises(ValueError, match="time is required"):
        scene.cast([0, 0, 1], [[0, 0, -1]])
    with pytest.raises(ValueError, match=r"time must lie in \[0, 1\]"):
        scene.cast([0, 0, 1], [[0, 0, -1]], time=[1.5])
    with pytest.raises(ValueError, match="time must have shape"):
        scene.cast([0, 0, 1], [[0, 0, -1]], time=[0.5, 0.5])
    with pytest.raises(ValueError, match="end must match data"):
        scene.update([data, data], [data])


@pytest.mark.parametrize("nsphere, width, height", [(5, 13, 7), (300, 40, 30), (300, 37, 11), (300, 29, 3)])
def test_image_tiles_change_nothing(nsphere, width, height):
    """Casting an image's rays in pixel blocks gives exactly what casting them in runs gives."""
    from raysensor.bench.models import spheres_model

    model = spheres_model(nsphere, seed=1)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    cam = rs.DepthCamera(model, "cam", width, height)
    rays = cam.directions.reshape(-1, 3)
    scene = rs.Scene(model)
    scene.update([data, data])
    pos, xmat = np.stack([data.cam_xpos[0]] * 2), np.stack([data.cam_xmat[0]] * 2)
    runs = scene.cast_frame(pos, xmat, rays)
    blocks = scene.cast_frame(pos, xmat, rays, image_width=width)
    for a, b in zip(runs, blocks):
        np.testing.assert_array_equal(a, b)
    assert (runs.geomid > 0).any()
    with pytest.raises(ValueError, match="image_width must be"):
        scene.cast_frame(pos, xmat, rays, image_width=width + 1)


def test_a_refitted_tree_changes_nothing():
    """The culling tree's leaf order is made once, at the first pose, and only refitted as the
    geoms move: after the bodies are thrown far from where the order was made, casts equal those of a
    fresh Scene (whose order fits the new pose) bit for bit, meshes and spheres alike."""
    from raysensor.bench.models import mesh_robots_model

    model = mesh_robots_model(nwalker=3)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    rng = np.random.default_rng(7)
    pnt = data.cam_xpos[0]
    kept = rs.Scene(model)
    kept.update(data)
    for step in range(3):
        data.qpos[:] = rng.normal(size=model.nq) * (0.5 + step)  # free joints fly apart, hinges turn
        mujoco.mj_kinematics(model, data)
        vec = data.geom_xpos[rng.integers(0, model.ngeom, 4000)] - pnt + rng.normal(size=(4000, 3)) * 0.05
        vec = vec[np.argsort(np.arctan2(vec[:, 1], vec[:, 0]))]
        kept.update(data)
        fresh = rs.Scene(model)
        fresh.update(data)
        assert kept._poses.data["node_pos"].shape == fresh._poses.data["node_pos"].shape
        assert kept.geometry.table().cull
        for a, b in zip(kept.cast(pnt, vec), fresh.cast(pnt, vec)):
            np.testing.assert_array_equal(a, b)
    assert not np.array_equal(kept._poses.data["tree_geom"], fresh._poses.data["tree_geom"])  # the orders did part


def test_a_geom_turned_in_place_is_culled_by_its_turned_box():
    """The culling tree's boxes follow each geom's orientation, not only its position: a 2 m rod
    turned a quarter about its centre, which stays where it was, is hit where it lies now, as mj_ray
    hits it (a tree kept for the unmoved centres would cull it there)."""
    spheres = "".join(f'<geom type="sphere" size="0.1" pos="{4 + k} 0 0"/>' for k in range(7))
    model = mujoco.MjModel.from_xml_string(f"""<mujoco><worldbody>{spheres}
      <body><joint name="spin" type="hinge" axis="0 0 1"/><geom type="box" size="1 0.01 0.01"/></body>
      </worldbody></mujoco>""")
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    scene = rs.Scene(model)
    scene.update(data)
    assert scene.geometry.table().cull
    data.qpos[0] = np.pi / 2
    mujoco.mj_forward(model, data)
    scene.update(data)
    pnt, vec = np.array([0.0, 0.0, 5.0]), np.stack([np.zeros(9), np.linspace(0.6, 0.9, 9), -np.full(9, 5.0)], axis=1)
    dist, geomid, _ = scene.cast(pnt, vec)
    want = np.array([mujoco.mj_ray(model, data, pnt, v, None, 1, -1, np.zeros(1, np.int32)) for v in vec])
    assert (want > 0).all()
    np.testing.assert_allclose(dist, want, rtol=1e-5)
    assert (geomid == model.ngeom - 1).all()


@pytest.mark.parametrize("n", [3, 37, 300])
def test_culling_tree_nodes_hold_their_members(n):
    """Every node of the culling tree is the box around its members' world boxes: each member's box
    in its frame turned into the world and cut to its bounding sphere's cube (the cube alone where it
    has no box), and no larger; a geom left out (radius -inf) is in no node, and a node with no
    member is empty (half-sizes -inf). Two worlds, fitted again after a move in the same buffers."""
    from raysensor.kernels.bvh import morton_order, refit_tree, tree_leaves
    from raysensor.kernels.types import LEAF

    rng = np.random.default_rng(n)
    pos = rng.normal(size=(2, n, 3)) * rng.uniform(0.1, 100, (2, 1, 1))
    radius = rng.uniform(0, 2, (2, n))
    radius[:, ::7] = -np.inf
    box = np.abs(rng.normal(size=(n, 3))) * 0.7  # often larger than the sphere on some axis: cut to it
    box[::5] = np.inf
    order = morton_order(pos)
    for step in range(2):
        rot = np.stack([np.linalg.qr(rng.normal(size=(3, 3)))[0] for _ in range(2 * n)]).reshape(2, n, 3, 3)
        tree_pos, tree_radius, node_pos, node_half = refit_tree(order, pos, radius, rot, box)
        nleaf = tree_leaves(n)
        assert node_pos.shape == node_half.shape == (2, 2 * nleaf, 3) and (node_half[:, 0] == -np.inf).all()
        finite = np.isfinite(box).all(axis=1)
        turned = np.einsum("wnij,nj->wni", np.abs(rot), np.where(finite[:, None], box, 0.0))
        half = np.where(finite[:, None], np.minimum(turned, radius[..., None]), radius[..., None])
        for w in range(2):
            np.testing.assert_array_equal(tree_pos[w], pos[w, order[w]])
            lo, hi = (pos[w] - half[w])[order[w]], (pos[w] + half[w])[order[w]]
            for node in range(1, 2 * nleaf):
                level = 1 << (node.bit_length() - 1)  # the first node of its level
                size = LEAF * nleaf // level
                members = np.arange((node - level) * size, min((node - level + 1) * size, n))
                members = members[np.isfinite(tree_radius[w, members])]
                if not len(members):
                    assert (node_half[w, node] == -np.inf).all()
                    continue
                low, high = node_pos[w, node] - node_half[w, node], node_pos[w, node] + node_half[w, node]
                rounding = np.abs(pos[w]).max() * 1e-14  # (the kernel sums |rot| h in another order)
                np.testing.assert_allclose(low, lo[members].min(axis=0), rtol=0, atol=rounding)
                np.testing.assert_allclose(high, hi[members].max(axis=0), rtol=0, atol=rounding)
        pos = pos + rng.normal(size=pos.shape)


def test_a_tiles_cone_culls_a_box_only_when_no_ray_can_meet_it():
    """The tile's pre-test of a mesh or height field by its box (kernels.cast.cone_may_hit_box): a cone
    one of whose edge rays (from the apex ball's surface, at the cone's half-angle) meets the box
    nearer than ``far`` is never culled (checked in float64 on 64 rays a cone), and most cones that
    pass beside the box are culled."""
    import warp as wp

    from raysensor.kernels.cast import cone_may_hit_box

    @wp.kernel
    def culls(oc: wp.array(dtype=wp.vec3), axis: wp.array(dtype=wp.vec3), angle: wp.array(dtype=float),
              rho: wp.array(dtype=float), far: wp.array(dtype=float), pos: wp.array(dtype=wp.vec3),
              rot: wp.array(dtype=wp.mat33), half: wp.array(dtype=wp.vec3), out: wp.array(dtype=int)):
        i = wp.tid()
        out[i] = wp.where(cone_may_hit_box(axis[i], wp.cos(angle[i]), wp.sin(angle[i]), oc[i], rho[i], far[i], pos[i],
                                           rot[i], -half[i], half[i]), 1, 0)

    rng = np.random.default_rng(7)
    n, m = 3000, 64
    pos = rng.uniform(-2, 2, (n, 3))
    rot = np.stack([np.linalg.qr(rng.normal(size=(3, 3)))[0] for _ in range(n)])  # rows: the box's axes
    half = rng.uniform(0.01, 1.0, (n, 3)) * rng.uniform(0.2, 1.0, (n, 1)) ** 3  # thin rails to small cubes
    oc = pos + rng.normal(size=(n, 3)) * rng.uniform(0.5, 8, (n, 1))
    aim = pos + rng.normal(size=(n, 3)) * rng.uniform(0, 1.5, (n, 1)) - oc  # at, near or beside the box
    axis = aim / np.linalg.norm(aim, axis=1, keepdims=True)
    angle = rng.uniform(0, 0.2, n) * (rng.random(n) < 0.9)
    rho = rng.uniform(0, 0.2, n) * (rng.random(n) < 0.5)
    # m edge rays per cone: origins on the apex ball, directions at the half-angle
    side = np.cross(axis, rng.normal(size=(n, 3)))
    side /= np.linalg.norm(side, axis=1, keepdims=True)
    other = np.cross(axis, side)
    phi = rng.uniform(0, 2 * np.pi, (n, m, 1))
    ring = np.cos(phi) * side[:, None] + np.sin(phi) * other[:, None]
    u = np.cos(angle)[:, None, None] * axis[:, None] + np.sin(angle)[:, None, None] * ring
    ball = rng.normal(size=(n, m, 3))
    o = oc[:, None] + rho[:, None, None] * ball / np.linalg.norm(ball, axis=2, keepdims=True)
    lo, lu = np.einsum("nij,nmj->nmi", rot, o - pos[:, None]), np.einsum("nij,nmj->nmi", rot, u)
    with np.errstate(divide="ignore", invalid="ignore"):
        t0, t1 = (-half[:, None] - lo) / lu, (half[:, None] - lo) / lu
    enter = np.maximum(np.nanmax(np.minimum(t0, t1), axis=2), 0)
    leave = np.nanmin(np.maximum(t0, t1), axis=2)
    # far: none, a random one, or just past the nearest edge ray's entry (the bound along the axis)
    nearest = np.where(enter <= leave, enter, np.inf).min(axis=1)
    pick = rng.random(n)
    far = np.where(pick < 0.4, np.inf, np.where(pick < 0.7, rng.uniform(0.5, 10, n), nearest * 1.001 + 1e-6))
    met = ((enter <= leave) & (enter <= far[:, None])).any(axis=1)

    out = wp.zeros(n, dtype=int, device="cpu")
    arrays = [wp.array(a.astype(np.float32), dtype=t, device="cpu") for a, t in
              ((oc, wp.vec3), (axis, wp.vec3), (angle, float), (rho, float), (far, float), (pos, wp.vec3),
               (rot, wp.mat33), (half, wp.vec3))]
    wp.launch(culls, dim=n, inputs=[*arrays, out], device="cpu")
    kept = out.numpy() == 1
    assert 200 < met.sum() < n - 200  # both kinds are there
    assert kept[met].all(), np.flatnonzero(met & ~kept)[:10]
    assert (~kept[~met]).mean() > 0.5  # the cull is worth its test


def test_a_primitives_box_holds_it_tightly():
    """The box a tile's cone is tested against for a capsule, cylinder, box or ellipsoid
    (kernels.cast.primitive_box) holds every point of the geom's surface, and touches it on each axis;
    a sphere and a plane have none."""
    import warp as wp

    from raysensor.kernels.cast import primitive_box
    from raysensor.kernels.types import GEOM_BOX, GEOM_CAPSULE, GEOM_CYLINDER, GEOM_ELLIPSOID, GEOM_PLANE, GEOM_SPHERE

    @wp.kernel
    def boxes(gt: wp.array(dtype=int), size: wp.array(dtype=wp.vec3d), has: wp.array(dtype=int),
              half: wp.array(dtype=wp.vec3d)):
        i = wp.tid()
        ok, h = primitive_box(gt[i], size[i])
        has[i] = wp.where(ok, 1, 0)
        half[i] = h

    rng = np.random.default_rng(3)
    types = [GEOM_CAPSULE, GEOM_CYLINDER, GEOM_BOX, GEOM_ELLIPSOID, GEOM_SPHERE, GEOM_PLANE]
    size = rng.uniform(0.05, 2.0, (len(types), 3))
    has, half = wp.zeros(len(types), dtype=int, device="cpu"), wp.zeros(len(types), dtype=wp.vec3d, device="cpu")
    wp.launch(boxes, dim=len(types), inputs=[wp.array(types, dtype=int, device="cpu"),
                                             wp.array(size, dtype=wp.vec3d, device="cpu"), has, half], device="cpu")
    assert has.numpy().tolist() == [1, 1, 1, 1, 0, 0]
    u = rng.normal(size=(20000, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    u[:6] = np.vstack([np.eye(3), -np.eye(3)])  # the axes' extremes
    z = rng.uniform(-1, 1, (len(u), 1))
    for k, (gt, (r, h, _)) in enumerate(zip(types[:4], size[:4])):
        flat = u * [1, 1, 0] / np.maximum(np.linalg.norm(u[:, :2], axis=1, keepdims=True), 1e-12)
        surface = {
            GEOM_CAPSULE: np.vstack([r * flat + [0, 0, 1] * z * h, r * u + [0, 0, h] * np.sign(u[:, 2:])]),
            GEOM_CYLINDER: np.vstack([r * flat + [0, 0, 1] * z * h, r * flat * np.abs(z) + [0, 0, h] * np.sign(z)]),
            GEOM_BOX: u * size[k] / np.abs(u).max(axis=1, keepdims=True),
            GEOM_ELLIPSOID: u * size[k],
        }[gt]
        extent = np.abs(surface).max(axis=0)
        assert (extent <= half.numpy()[k] * (1 + 1e-9)).all(), (gt, extent, half.numpy()[k])
        np.testing.assert_allclose(extent, half.numpy()[k], rtol=2e-2)
