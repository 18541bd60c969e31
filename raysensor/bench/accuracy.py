"""``raysensor bench accuracy``: every accuracy choice against float64 mj_ray, on a typical scene's
camera rays and the hard-case families (:mod:`raysensor.bench.hard_cases`), with its speed."""

from __future__ import annotations

import argparse
import functools
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from ..sensors.camera import DepthCamera
from ..sensors.rays import world_pixel_rays as pixel_rays
from ..check import IN_BAND, compare, mj_ray_reference
from ..scene import Scene
from .common import best_times, format_table
from .hard_cases import hard_cases
from .models import spheres_model


CHOICES = {  # name -> Scene keyword arguments
    "float32 stable (default)": dict(precision="float32", method="stable"),
    "float64 stable": dict(precision="float64", method="stable"),
    "float32 textbook": dict(precision="float32", method="textbook"),
}


@dataclass
class Row:
    """One line of the accuracy table; ``None`` where not measured."""

    choice: str
    typical_err: np.ndarray | None  # |dt| (model length units) where raysensor and mj_ray hit the same geom
    typical_wrong: int | None
    hard_err: np.ndarray | None  # |dt| / S (relative) over hard-case rays where both hit the same geom
    hard_wrong: int | None
    run: Callable[[], object]  # one cast (or render) of the typical scene's frame, for timing
    nray: int  # rays cast per frame
    seconds: float = np.nan  # best time of ``run``


def _typical(path: str | None) -> tuple[mujoco.MjModel, mujoco.MjData, int]:
    """The typical scene (a model file, or spheres_model(30)) posed by mj_forward, and its camera id."""
    model = mujoco.MjModel.from_xml_path(path) if path else spheres_model(30)
    if model.ncam == 0:
        raise ValueError(f"{path}: the model has no camera to cast pixel rays from")
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    cam = model.camera("cam").id if "cam" in [model.camera(i).name for i in range(model.ncam)] else 0
    return model, data, cam


def _judge(model, data, pnt, vec, ref, kw: dict) -> tuple:
    """(comparison, rays whose error counts, Scene, hits) for one Scene choice."""
    scene = Scene(model, **kw)
    scene.update(data)
    hits = scene.cast(pnt, vec)
    cmp = compare(model, data, pnt, vec, hits, ref, kw["precision"])
    # both hit the same geom; left out: origins on a surface within rounding, where either root is right
    same = (hits.geomid == ref.geomid) & (ref.geomid >= 0) & (cmp.status != IN_BAND)
    return cmp, same, scene, hits


def _type_name(t: int) -> str:
    """'sphere', 'hfield', ... for a mjtGeom value."""
    return mujoco.mjtGeom(t).name[len("mjGEOM_"):].lower()


def _stats(err: np.ndarray | None) -> tuple[str, str]:
    if err is None:
        return "-", "-"
    return (f"{np.max(err, initial=0):.2g}", f"{np.percentile(err, 99):.2g}") if err.size else ("0", "0")


def _supersample_rows(model, data, cam, width, height) -> list[Row]:
    """DepthCamera rows: depth error against the nearest of mj_ray's k x k sub-pixel rays per pixel."""
    rows = []
    for k in (1, 2, 3):
        camera = DepthCamera(model, cam, width, height, supersample=k)
        frame = camera.render(data)
        # the fine grid's rays, reordered so that a pixel's k * k sub-rays are contiguous
        pnt, vec = (a.reshape(height, k, width, k, 3).transpose(0, 2, 1, 3, 4).reshape(-1, 3)
                    for a in pixel_rays(model, data, cam, width * k, height * k))
        ref = mj_ray_reference(model, data, pnt, vec, geomexclude=camera.excluded_geoms(data))
        cos = vec @ -data.cam_xmat[camera.camid].reshape(3, 3)[:, 2]  # depth = range * cos
        depth = np.where(ref.geomid >= 0, ref.dist * cos, np.inf).reshape(-1, k * k).min(axis=1)
        ours = frame.depth.ravel()
        both = np.isfinite(depth) & np.isfinite(ours)
        rows.append(Row(f"DepthCamera supersample={k}", np.abs(ours[both] - depth[both]), None, None, None,
                        lambda camera=camera: camera.render(data).depth, k * k * width * height))
    return rows


def accuracy(args: argparse.Namespace) -> int:
    """Every accuracy choice over the hard-case families and a typical scene's 640x480 camera rays:
    error against float64 mj_ray, wrong hits, speed; optionally a plot (error vs time)."""
    try:
        model, data, cam = _typical(args.model)
    except (ValueError, OSError) as err:  # ValueError: also what mujoco raises for a file that does not load
        print(f"raysensor bench accuracy: error: {' '.join(str(err).split()) or type(err).__name__}", file=sys.stderr)
        return 2
    quick = args.quick
    width, height = (64, 48) if quick else (640, 480)
    repeat = 2 if quick else 40
    cases = hard_cases(n=200 if quick else 2000)
    hard_refs = [mj_ray_reference(c.model, c.data, c.pnt, c.vec) for c in cases]
    pnt, vec = pixel_rays(model, data, cam, width, height)
    pnt = pnt[0] if np.all(pnt == pnt[0]) else pnt  # a perspective camera: one shared origin
    ref = mj_ray_reference(model, data, pnt, vec)  # every pixel: ~2 us per ray here, no need to subsample

    rows, per_family, per_type = [], {}, {}
    for choice, kw in CHOICES.items():
        hard_err, hard_wrong = [], 0
        for case, case_ref in zip(cases, hard_refs):
            cmp, same, _, hits = _judge(case.model, case.data, case.pnt, case.vec, case_ref, kw)
            rel = cmp.error[same] / cmp.scale[same]
            per_family[case.name, choice] = f"{cmp.failures.size} wrong, max err/S {_stats(rel)[0]}"
            # per geom type: the type mj_ray hit (ours where mj_ray missed)
            gid = np.where(case_ref.geomid >= 0, case_ref.geomid, hits.geomid)
            kind = np.where(gid >= 0, case.model.geom_type[np.maximum(gid, 0)], -1)
            wrong = np.zeros(len(kind), bool)
            wrong[cmp.failures] = True
            for t in np.unique(kind[kind >= 0]):
                errs, nwrong, nrays = per_type.setdefault((int(t), choice), ([], [0], [0]))
                errs.append(cmp.error[same & (kind == t)] / cmp.scale[same & (kind == t)])
                nwrong[0] += int(wrong[kind == t].sum())
                nrays[0] += int((case_ref.geomid >= 0)[kind == t].sum())  # rays mj_ray sees hit this type
            hard_err.append(rel)
            hard_wrong += cmp.failures.size
        cmp, same, scene, _ = _judge(model, data, pnt, vec, ref, kw)
        rows.append(Row(choice, cmp.error[same], cmp.failures.size, np.concatenate(hard_err), hard_wrong,
                        functools.partial(scene.cast, pnt, vec), len(vec)))
    rows += _supersample_rows(model, data, cam, width, height)
    for row, seconds in zip(rows, best_times({row.choice: row.run for row in rows}, repeat).values()):
        row.seconds = seconds

    name = args.model or "spheres_model(30)"
    print(f"raysensor bench accuracy: {width}x{height} pixel rays of camera {model.camera(cam).name or cam!r} "
          f"in {name}, and {sum(len(c.vec) for c in cases)} rays in {len(cases)} hard-case families")
    print("errors against float64 mj_ray (on every ray) over rays where both hit the same geom (but for origins on "
          "a surface within rounding, where either root is right); wrong: beyond the tolerance model "
          f"(check.compare); speed: best of {repeat} rounds of casts after a warm-up\n")
    table = [[row.choice, *_stats(row.typical_err), "-" if row.typical_wrong is None else str(row.typical_wrong),
              *_stats(row.hard_err), "-" if row.hard_wrong is None else str(row.hard_wrong),
              f"{row.nray / row.seconds / 1e6:.1f}", f"{row.seconds / rows[0].seconds:.2f}"] for row in rows]
    print(format_table(["choice", "typical max err (m)", "p99 (m)", "wrong", "hard max err/S", "p99", "wrong",
                        "Mrays/s", "frame time vs default"], table))
    print("\nS: the largest of |origin|, |centre|, radius and distance, measured from the first ray's origin "
          "(the cast's recentring point; err/S is a relative error). DepthCamera rows: depth error against the nearest of mj_ray's k x k sub-pixel rays; their speed "
          "counts every sub-ray and times a whole render.\n")
    print(format_table(["hard-case family", *CHOICES], [[c.name, *(per_family[c.name, ch] for ch in CHOICES)]
                                                        for c in cases]))
    print("\nPer geom type, over every hard-case ray whose hit (mj_ray's, or ours where mj_ray missed) is of "
          "that type: rays (mj_ray's hits of that type), wrong answers, max err/S\n")
    types = sorted({t for t, _ in per_type})
    print(format_table(["geom type", "rays", *CHOICES], [
        [_type_name(t), str(per_type[t, next(iter(CHOICES))][2][0]),
         *(f"{per_type[t, ch][1][0]} wrong, max err/S {_stats(np.concatenate(per_type[t, ch][0]))[0]}" for ch in CHOICES)]
        for t in types]))
    if args.out:
        _plot(rows, Path(args.out))
    return 0


def _plot(rows: list[Row], out: Path) -> None:
    """p99 error vs frame time, log axes, as ``out/accuracy.png`` (needs matplotlib: the ``viz`` extra)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        import matplotlib.ticker
    except ImportError:
        print("matplotlib is not installed: no plot (pip install 'raysensor[viz]')")
        return
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    for k, row in enumerate(rows):
        ms = row.seconds * 1e3
        colour = f"C{k}"
        for err, marker in ((row.typical_err, "o"), (row.hard_err, "s")):
            if err is not None and err.size:
                ax.scatter(ms, max(np.percentile(err, 99), 1e-17), marker=marker, color=colour, s=40)
        ax.scatter([], [], marker="o", color=colour, label=row.choice)
    ax.scatter([], [], marker="o", color="grey", label="typical scene: p99 |dt| (m)")
    ax.scatter([], [], marker="s", color="grey", label="hard cases: p99 |dt| / S")
    ax.set(xscale="log", yscale="log", xlabel=f"time per {rows[0].nray}-pixel frame (ms, best of several)",
           ylabel="p99 error against float64 mj_ray", title="raysensor: accuracy vs time")
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())  # decades only: no overlapping labels
    ax.legend(fontsize=8, loc="center left", bbox_to_anchor=(1.02, 0.5))
    out.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out / "accuracy.png", dpi=120)
    print(f"plot: {out / 'accuracy.png'}")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``raysensor bench accuracy``."""
    parser.add_argument("model", nargs="?", help="MJCF file with a camera (default: spheres_model(30), camera 'cam')")
    parser.add_argument("--out", help="folder for the plot accuracy.png (needs matplotlib)")
    parser.add_argument("--quick", action="store_true", help="a tiny run: 64x48 pixels, 200 rays per family")
