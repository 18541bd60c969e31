"""What the benchmarks share: interleaved best-of timing, Markdown tables, and mj_multiRay, the peer
most of them time raysensor against."""

from __future__ import annotations

import time
from collections.abc import Callable

import mujoco
import numpy as np
import warp as wp

from ..scene import Scene


def round_times(fns: dict[str, Callable[[], object]], repeat: int = 5, warmup: int = 1) -> dict[str, np.ndarray]:
    """Wall times in seconds of each ``fn()`` in ``repeat`` rounds after ``warmup`` untimed ones.
    A round runs every function once, so a change in the machine's load hits them all alike."""
    for _ in range(warmup):
        for fn in fns.values():
            fn()
    times: dict[str, list[float]] = {name: [] for name in fns}
    for _ in range(repeat):
        for name, fn in fns.items():
            t = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t)
    return {name: np.array(t) for name, t in times.items()}


def best_times(fns: dict[str, Callable[[], object]], repeat: int = 5, warmup: int = 1) -> dict[str, float]:
    """Best wall time in seconds of each ``fn()`` over interleaved rounds (see :func:`round_times`)."""
    return {name: float(t.min()) for name, t in round_times(fns, repeat, warmup).items()}


def format_table(header: list[str], rows: list[list[str]]) -> str:
    """A Markdown table with columns padded to width."""
    width = [max(len(r[k]) for r in [header, *rows]) for k in range(len(header))]

    def line(cells: list[str]) -> str:
        return "| " + " | ".join(c.ljust(w) for c, w in zip(cells, width)) + " |"

    return "\n".join([line(header), "|" + "|".join("-" * (w + 2) for w in width) + "|", *map(line, rows)])


def multiray(model: mujoco.MjModel, data: mujoco.MjData, pnt: np.ndarray, vec: np.ndarray, bodyexclude: int = -1):
    """mj_multiRay over the same rays (MuJoCo's fast C path, one thread; every geom group, static geoms
    included, skipping body ``bodyexclude``): (cast(), its geomid output)."""
    flat = np.ascontiguousarray(vec, np.float64).ravel()
    geomid, dist = np.empty(len(vec), np.int32), np.empty(len(vec))

    def cast() -> None:
        mujoco.mj_multiRay(model, data, pnt, flat, None, 1, bodyexclude, geomid, dist, None, len(vec),
                           mujoco.mjMAXVAL)

    return cast, geomid


def geom_tests_per_ray(model: mujoco.MjModel, data: mujoco.MjData, pnt: np.ndarray, vec: np.ndarray,
                       image_width: int | None = None) -> float:
    """Ray-geom tests the kernel actually runs per ray (brute force would run one per geom), for rays
    from one origin, cast as the camera casts them (in blocks of pixels with ``image_width``)."""
    from ..kernels.cast import tile_count
    from ..kernels.types import tile_rows

    scene = Scene(model)
    # room for either tiling (the scene picks runs or blocks); unused entries stay 0
    rows = tile_rows(scene.geometry.device)
    scene.geometry.tests = wp.zeros(max(tile_count(1, len(vec), image_width or 0, rows), tile_count(1, len(vec), 0, rows)),
                                    dtype=wp.int32)
    scene.update(data)
    scene.cast_frame(pnt, np.eye(3), vec, image_width=image_width)
    return float(scene.geometry.tests.numpy().sum()) / len(vec)


def rates(nray: int, times: np.ndarray) -> str:
    """'best / median' Mrays/s of casts of ``nray`` rays that took ``times`` seconds."""
    rate = nray / times / 1e6
    return f"{rate.max():.1f} / {np.median(rate):.1f}"
