"""``raysensor bench latency``: the fixed cost per call of small casts against MuJoCo's, and a
camera on two threads against one."""

from __future__ import annotations

import argparse
import functools

import mujoco
import numpy as np

from ..sensors.camera import DepthCamera
from ..scene import Scene
from .common import best_times, format_table, multiray, round_times
from .models import capsule_robots_model, spheres_model, spheres_xml


def rangefinder_model(nsensor: int = 8, nsphere: int = 13) -> mujoco.MjModel:
    """:func:`~raysensor.bench.models.spheres_model` with ``nsensor`` site rangefinders on the lidar's mount,
    fanned out over a half circle, looking slightly down."""
    spec = mujoco.MjSpec.from_string(spheres_xml(nsphere))
    for k in range(nsensor):
        yaw = np.pi * (k / max(nsensor - 1, 1) - 0.5)
        zaxis = np.array([np.cos(yaw), np.sin(yaw), -0.1])  # the rangefinder looks along the site's +z
        quat = np.empty(4)
        mujoco.mju_quatZ2Vec(quat, zaxis / np.linalg.norm(zaxis))
        spec.worldbody.add_site(name=f"rf{k}", pos=[0, 0, 1.5], quat=quat)
        spec.add_sensor(name=f"range{k}", type=mujoco.mjtSensor.mjSENS_RANGEFINDER,
                        objtype=mujoco.mjtObj.mjOBJ_SITE, objname=f"rf{k}", intprm=[1, 0, 0])  # 1: distance
    return spec.compile()


def _median_us(times: np.ndarray) -> str:
    return f"{np.median(times) * 1e6:.2f}"


def latency(args: argparse.Namespace) -> int:
    """Fixed cost per call: small casts through the public API against MuJoCo computing the same rays
    (medians of alternating calls on a floor and 13 spheres), then how a 640x480 camera scales from one
    thread to two."""
    from .. import Lidar, Rangefinders, ray
    from ..sensors.patterns import spinning

    repeat = 50 if args.quick else args.repeat
    model = rangefinder_model()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    scene = Scene(model)
    scene.update(data)
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "lidar")
    pnt = data.site_xpos[site].copy()
    one = np.array([[1.0, 0.1, -0.1]])
    lidar = Lidar(model, "lidar", spinning(1, (0.0, 0.0), 360))
    ring = lidar.pattern.directions @ data.site_xmat[site].reshape(3, 3).T
    rangefinders = Rangefinders(model)
    mj_one, _ = multiray(model, data, pnt, one)
    mj_ring, _ = multiray(model, data, pnt, ring)
    rows = [  # (what, raysensor call, MuJoCo's call, target: raysensor time / MuJoCo's time at most)
        ("Scene.cast, 1 ray (pose update not included)", lambda: scene.cast(pnt, one), "mj_multiRay, 1 ray", mj_one, 5.0),
        ("Lidar.scan, 360 rays (pose update included)", lambda: lidar.scan(data), "mj_multiRay, 360 rays", mj_ring, 0.5),
        ("rs.ray, 1 ray", lambda: ray(model, data, pnt, one), "mj_multiRay, 1 ray", mj_one, None),
        ("rs.ray, 360 rays", lambda: ray(model, data, pnt, ring), "mj_multiRay, 360 rays", mj_ring, 1.0),
        ("Rangefinders, 8 sensors", lambda: rangefinders(data), "mj_sensorPos, 8 rangefinders",
         lambda: mujoco.mj_sensorPos(model, data), 1.0),
    ]
    np.testing.assert_allclose(rangefinders(data), data.sensordata, rtol=1e-5)  # they compute the same thing
    print(f"raysensor bench latency: float32, a floor and 13 spheres (bench.latency.rangefinder_model); microseconds, "
          f"median of {repeat} rounds, each round calling every function once in turn\n")
    table = []
    for what, ours, peer_name, peer, target in rows:
        times = round_times({"ours": ours, "peer": peer}, repeat, warmup=5)
        ratio = np.median(times["ours"]) / np.median(times["peer"])
        table.append([what, _median_us(times["ours"]), peer_name, _median_us(times["peer"]), f"{ratio:.2f}x",
                      "-" if target is None else f"<= {target:g}x: {'met' if ratio <= target else 'not met'}"])
    print(format_table(["raysensor", "us", "MuJoCo", "us", "raysensor / MuJoCo", "target"], table))

    counts = (10, 100) if args.quick else (10, 100, 1000)
    width, height = (160, 120) if args.quick else (640, 480)
    scenes = [(f"{n} spheres", spheres_model(n), "cam") for n in counts]
    scenes.append(("capsule robots", capsule_robots_model(), "cam"))
    print(f"\n{width}x{height} DepthCamera.render with threads=1 and threads=2: ms, best of {max(3, repeat // 10)} "
          "alternating rounds (target: at least 1.8x)\n")
    table = []
    for name, m, camera in scenes:
        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
        cam = DepthCamera(m, camera, width, height)
        times = best_times({k: functools.partial(cam.render, d, threads=k) for k in (1, 2)}, max(3, repeat // 10))
        table.append([name, f"{times[1] * 1e3:.2f}", f"{times[2] * 1e3:.2f}", f"{times[1] / times[2]:.2f}x"])
    print(format_table(["scene", "threads=1", "threads=2", "speed-up"], table))
    return 0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``raysensor bench latency``."""
    parser.add_argument("--repeat", type=int, default=300, help="rounds (default 300)")
    parser.add_argument("--quick", action="store_true", help="a tiny run: 50 rounds, 160x120, 10 and 100 spheres")
