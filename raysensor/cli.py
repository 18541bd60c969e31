"""Command line: ``raysensor demo``."""

from __future__ import annotations

import argparse
import sys
import time

import mujoco
import numpy as np
import warp as wp

from .check import compare, mj_ray_reference
from .models import demo_model
from .scene import Scene


def _rays_per_second(fn, nray: int, repeat: int = 5) -> float:
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return nray / best


def demo(args: argparse.Namespace) -> int:
    model = demo_model()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    site = model.site("lidar").id
    pnt = data.site_xpos[site].copy()
    az, el = np.meshgrid(np.linspace(-np.pi, np.pi, 720, endpoint=False), np.radians(np.linspace(-30, 10, 32)))
    vec = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], -1).reshape(-1, 3)
    scene = Scene(model)
    scene.update(data)
    hits = scene.cast(pnt, vec)
    ref = mj_ray_reference(model, data, pnt, vec)
    result = compare(model, data, pnt, vec, hits, ref)
    ours = _rays_per_second(lambda: scene.cast(pnt, vec), len(vec))
    geomid, dist = np.zeros(len(vec), np.int32), np.zeros(len(vec))
    theirs = _rays_per_second(lambda: mujoco.mj_multiRay(model, data, pnt, vec.ravel(), None, 1, -1, geomid, dist,
                                                         None, len(vec), mujoco.mjMAXVAL), len(vec))
    print(f"raysensor demo: {len(vec)} rays in a 32 x 720 fan from the 'lidar' site of the built-in scene")
    print(f"  hit {np.mean(hits.geomid >= 0):.1%} of rays; geoms hit: "
          + ", ".join(f"{model.geom(g).name} {np.sum(hits.geomid == g)}" for g in np.unique(hits.geomid[hits.geomid >= 0])))
    print(f"  cross-check against mj_ray: {result.summary()}")
    print(f"  speed: raysensor {ours / 1e6:.1f} Mrays/s, mj_multiRay {theirs / 1e6:.1f} Mrays/s (best of 5)")
    return 0 if result.ok else 1


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="raysensor", description="Ray-cast sensors for MuJoCo models, on Warp.")
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("demo", help="cast rays at a built-in scene and cross-check them against mj_ray")
    args = parser.parse_args(argv)
    wp.config.log_level = wp.LOG_WARNING
    return {"demo": demo}[args.command](args)


if __name__ == "__main__":
    sys.exit(main())
