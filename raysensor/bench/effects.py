"""``raysensor bench effects``: what each sensor effect costs against the bare cast."""

from __future__ import annotations

import argparse
import functools

import mujoco
import numpy as np

from ..sensors.camera import DepthCamera
from .common import best_times, format_table
from .models import spheres_model


def effect_variants() -> dict[str, list]:
    """The effects benchmarked one at a time (typical parameters), and the per-ray ones together."""
    from .. import effects as fx

    each = {"RangeLimits": [fx.RangeLimits(0.5, 8.0)], "RangeNoise": [fx.RangeNoise(0.01, 0.002, 0.0005, 0.001)],
            "Quantization": [fx.Quantization(0.004)], "Dropout": [fx.Dropout(0.05)],
            "Intensity": [fx.Intensity(attenuation=0.004)]}
    return {**each, "Intensity + IntensityDropout": [fx.Intensity(), fx.IntensityDropout(0.4, 0.2)],
            "all of the above": [*(e for group in each.values() for e in group), fx.IntensityDropout(0.4, 0.2)],
            **{f"BeamDivergence, {1 + 3 * n * (n + 1)} sub-rays": [fx.BeamDivergence(0.0015, n)] for n in (1, 2)},
            "BeamDivergence, 7 sub-rays, all returns": [fx.BeamDivergence(0.0015, 1, "all")]}


def effects(args: argparse.Namespace) -> int:
    """Cost of the sensor effects: the bare cast (``Scene.update`` + ``Scene.cast_frame``), the sensor
    without effects and with each effect alone, on the same rays, alternating in one process."""
    from ..effects import MotionDistortion, StereoDepth
    from ..sensors.lidar import Lidar
    from ..sensors.patterns import rosette, spinning

    repeat = args.repeat if args.repeat is not None else 3 if args.quick else 15
    model = spheres_model(30)
    data, end = mujoco.MjData(model), mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    end.time = data.time + 0.1  # the end of a 10 Hz sweep (the scene stands still: the cost is the path's)
    mujoco.mj_forward(model, end)
    pattern = spinning(16, (-15, 15), 256) if args.quick else spinning(64, (-22.5, 22.5), 2048)
    width, height = (64, 48) if args.quick else (640, 480)
    lidar, cam = Lidar(model, "lidar", pattern), DepthCamera(model, "cam", width, height)
    site, camid = lidar.site, cam.camid
    # the bare casts' rays in the kernel's precision, as the sensors keep theirs (no conversion per call)
    directions, pixels = pattern.directions.astype(np.float32), cam._rays.astype(np.float32)
    stereo, stereo_edges = (DepthCamera(model, "cam", width, height, effects=[StereoDepth.preset("d435", edge_dropout=e)])
                            for e in (False, True))
    sensors = {  # name: (bare cast, the sensor with these effects, more variants)
        f"Lidar, {len(pattern)} rays": (
            lambda: (lidar.scene.update(data),
                     lidar.scene.cast_frame(data.site_xpos[site], data.site_xmat[site], directions)),
            lambda e: functools.partial(Lidar(model, "lidar", pattern, effects=e).scan, data),
            {"no effects, reading scan.range": lambda: lidar.scan(data).range,  # range is made on first access
             "MotionDistortion (10 Hz sweep)": functools.partial(
                 Lidar(model, "lidar", pattern, effects=[MotionDistortion(rotation_rate=10.0)]).scan, data, end=end),
             "no effects, reading scan.cloud()": lambda: lidar.scan(data).cloud(),
             "no effects, reading scan.bodyid": lambda: lidar.scan(data).bodyid,
             # the same number of rays in a 38.4-degree rosette: another part of the scene
             "rosette, a new frame each scan": functools.partial(
                 Lidar(model, "lidar", rosette(points_per_second=10 * len(pattern))).scan, data)}),
        f"DepthCamera, {width}x{height}": (
            lambda: (cam.scene.update(data),
                     cam.scene.cast_frame(data.cam_xpos[camid], data.cam_xmat[camid], pixels, image_width=width)),
            lambda e: functools.partial(DepthCamera(model, "cam", width, height, effects=e).render, data),
            {"no effects, reading frame.depth": lambda: cam.render(data).depth,  # fields are made on access
             "MotionDistortion (rolling shutter)": functools.partial(DepthCamera(
                 model, "cam", width, height, effects=[MotionDistortion(readout_time=0.03)]).render, data, end=end),
             "no effects, reading frame.cloud()": lambda: cam.render(data).cloud(),
             "StereoDepth (D435), reading frame.depth": lambda: stereo.render(data).depth,
             "StereoDepth (D435) with edge dropout, reading frame.depth": lambda: stereo_edges.render(data).depth}),
    }
    # each variant is timed in rounds of its own against the bare cast (the two calls in turn), as a
    # sensor runs in a loop: many kernels taking turns would measure their caches going cold instead
    rows = []
    for sensor, (bare, make, more) in sensors.items():
        rows.append([sensor, "", "", "", ""])
        for name, fn in {"no effects": make([]), **more, **{n: make(e) for n, e in effect_variants().items()}}.items():
            times = best_times({"bare cast": bare, name: fn}, repeat)
            base, t = times["bare cast"], times[name]
            rows.append(["", name, f"{t * 1e3:.3f}", f"{base * 1e3:.3f}", f"{(t / base - 1) * 100:+.1f}%"])
    print(f"raysensor bench effects: float32, spheres_model(30) (a floor and 30 spheres); each variant against "
          f"the bare cast (Scene.update + Scene.cast_frame) in {repeat} rounds of their own, the two called in "
          "turn; best times\n")
    print(format_table(["sensor", "variant", "ms", "bare cast, ms", "cost vs bare cast"], rows))
    return 0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``raysensor bench effects``."""
    parser.add_argument("--repeat", type=int, default=None, help="rounds (default 15; 3 with --quick)")
    parser.add_argument("--quick", action="store_true", help="a tiny run: 16x256 lidar, 64x48 camera")
