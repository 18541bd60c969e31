"""Recorded launches (kernels.launch.launch_sliced) and rs.ray's kept Scenes must never change a result: each
cast reads the arrays it is given now, whoever cast before it, on whichever thread."""

import threading

import mujoco
import numpy as np
import pytest

import raysensor as rs
from raysensor.kernels import launch
from raysensor.bench.models import spheres_model
from raysensor.check import mj_ray_reference


@pytest.fixture(scope="module")
def world():
    model = spheres_model(20, seed=3)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def _rays(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    vec = rng.normal(size=(n, 3))
    vec[:, 0] = np.abs(vec[:, 0]) + 0.5  # towards the spheres
    return vec


def test_an_array_edited_in_place_is_read_again(world):
    model, data = world
    scene = rs.Scene(model)
    scene.update(data)
    pnt, vec = np.array([0.0, 0.0, 1.5]), _rays(40, 0)
    first = scene.cast(pnt, vec)
    vec[:] = _rays(40, 1)  # the same object, new rays
    pnt[2] = 1.0
    second = scene.cast(pnt, vec)
    ref = mj_ray_reference(model, data, np.broadcast_to(pnt, vec.shape), vec)
    np.testing.assert_array_equal(second.geomid, ref.geomid)
    np.testing.assert_allclose(second.dist, ref.dist, rtol=1e-5, atol=1e-6)
    assert not np.array_equal(first.geomid, second.geomid)


def test_scenes_taking_turns_equal_each_alone(world):
    model, data = world
    kinds = [dict(), dict(geomgroup=[1, 0, 0, 0, 0, 0], bodyexclude=0)]
    pnt, vec = np.array([0.0, 0.0, 1.5]), _rays(100, 2)
    expected = []
    for kw in kinds:  # each cast by a Scene of its own, before the others exist
        alone = rs.Scene(model, **kw)
        alone.update(data)
        expected.append(alone.cast(pnt, vec))
    scenes = [rs.Scene(model, **kw) for kw in kinds]
    for s in scenes:
        s.update(data)
    for _ in range(3):
        for s, want in zip(scenes, expected):
            for got, ref in zip(s.cast(pnt, vec), want):
                np.testing.assert_array_equal(got, ref)


def test_staged_and_passed_arrays_agree(world):
    """Small arrays go through a launch's staging buffers, large ones by their own memory."""
    model, data = world
    scene = rs.Scene(model)
    scene.update(data)
    n = launch.STAGE_BYTES // 12 + 100  # float32 vec3: the whole cast passed, each half staged
    pnt, vec = np.array([0.0, 0.0, 1.5]), _rays(n, 4).astype(np.float32)
    whole = scene.cast(pnt, vec)
    halves = [scene.cast(pnt, part) for part in np.array_split(vec, 2)]
    for k in range(3):
        np.testing.assert_array_equal(whole[k], np.concatenate([h[k] for h in halves]))


def test_threads_casting_their_own_poses_get_their_own_results(world):
    model, _ = world
    scene = rs.Scene(model)
    states = []
    for k in range(4):  # four worlds, the spheres moved differently in each
        d = mujoco.MjData(model)
        mujoco.mj_forward(model, d)
        d.geom_xpos[1:] += 0.3 * k
        states.append(d)
    vec = [_rays(64, 10 + k) for k in range(4)]
    pnt = np.array([0.0, 0.0, 1.5])
    expected = [scene.cast(pnt, v, poses=scene.posed(d)) for v, d in zip(vec, states)]
    failures = []

    def work(k: int) -> None:
        poses = scene.posed(states[k])
        for _ in range(200):
            got = scene.cast(pnt, vec[k], poses=poses, threads=1)
            if not all(np.array_equal(x, y) for x, y in zip(got, expected[k])):
                failures.append(k)
                return

    workers = [threading.Thread(target=work, args=(k,)) for k in range(4)]
    for t in workers:
        t.start()
    for t in workers:
        t.join()
    assert not failures


def test_ray_follows_model_edits_between_calls(world):
    model, _ = world
    model = spheres_model(20, seed=3)  # its own copy: edited below
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    pnt, vec = np.array([0.0, 0.0, 1.5]), _rays(300, 5)

    def agrees() -> None:
        ours = rs.ray(model, data, pnt, vec)
        ref = mj_ray_reference(model, data, np.broadcast_to(pnt, vec.shape), vec)
        np.testing.assert_array_equal(ours.geomid, ref.geomid)
        np.testing.assert_allclose(ours.dist, ref.dist, rtol=1e-5, atol=1e-6)

    agrees()
    hit = np.unique(rs.ray(model, data, pnt, vec).geomid)
    sphere = int(hit[hit > 0][0])
    model.geom_rgba[sphere, 3] = 0  # hidden
    agrees()
    model.geom_rgba[sphere, 3] = 1
    model.geom_size[sphere, 0] *= 2  # grown (mj_ray then clips it to its geom_rbound)
    agrees()
    data.qpos[:] = data.qpos  # a new state of the same model
    mujoco.mj_forward(model, data)
    agrees()


def test_frames_cast_in_one_launch_equal_each_cast_alone():
    """Scene.cast_frames (a model's sensors in one launch) against each frame's own cast_frame and
    cast_frame_readings, bit for bit: per-frame bodies, image widths and effects (or none)."""
    from raysensor import effects as fx
    from raysensor.bench.models import demo_model

    model = demo_model()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    scene = rs.Scene(model)
    poses = scene.posed(data)
    rng = np.random.default_rng(0)
    frames = []
    for n, body, width in ((100, -1, None), (1, 1, None), (3072, -1, 64), (640, 2, 32)):
        pos = rng.normal(size=3) * 2 + [0, 0, 1]
        rot = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        vec = rng.normal(size=(n, 3))
        frames.append((pos, rot, (vec / np.linalg.norm(vec, axis=1, keepdims=True)).astype(np.float32), body, width))
    noisy = fx.prepare(model, [fx.Dropout(0.3), fx.RangeNoise(0.01)], seed=2)
    bright = fx.prepare(model, [fx.Intensity(falloff=True), fx.RangeLimits(0.5, 5)], seed=5)
    for effects in (None, [(noisy, 3, 7), None, (bright, 0, 9), (noisy, 1, 2)]):
        got = scene.cast_frames(frames, effects=effects, poses=poses)
        for k, ((pos, rot, vec, body, width), g) in enumerate(zip(frames, got)):
            kw = dict(poses=poses, image_width=width, bodyexclude=None if body < 0 else np.full(len(vec), body))
            e = None if effects is None else effects[k]
            alone = scene.cast_frame(pos, rot, vec, **kw) if e is None else \
                scene.cast_frame_readings(pos, rot, vec, e[0], [e[1]], e[2], **kw)
            assert type(g) is type(alone)
            for a, b in zip(g, alone):
                assert np.array_equal(a, b, equal_nan=True), k


def test_a_read_only_view_of_edited_rays_is_read_again(world):
    """Only arrays that own their memory and are read-only (a state's) are bound once: a read-only
    view of the caller's rays still sees the caller's edits."""
    model, data = world
    scene = rs.Scene(model)
    scene.update(data)
    pnt, rays = np.array([0.0, 0.0, 1.5]), _rays(40, 0)
    view = rays.view()
    view.flags.writeable = False
    xmat = np.eye(3)
    first = scene.cast_frame(pnt, xmat, view)
    rays[:] = _rays(40, 1)  # the same view object, new rays behind it
    second = scene.cast_frame(pnt, xmat, view)
    ref = mj_ray_reference(model, data, np.broadcast_to(pnt, rays.shape), rays)
    np.testing.assert_array_equal(second.geomid, ref.geomid)
    assert not np.array_equal(first.geomid, second.geomid)
