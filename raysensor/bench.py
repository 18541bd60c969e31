"""Benchmarks behind ``raysensor bench``: what accuracy costs in time.

Each benchmark is a function ``name(args) -> int`` (exit status) registered in :data:`BENCHMARKS`
with a function that adds its arguments; they share the small helpers here (interleaved best-of
timing, Markdown tables).
The hard-case families that ``bench accuracy`` reports live in :mod:`raysensor.hard_cases`.
"""

from __future__ import annotations

import argparse
import functools
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import warp as wp

from .sensors.camera import DepthCamera
from .sensors.rays import world_pixel_rays as pixel_rays
from .check import IN_BAND, compare, mj_ray_reference, without_geoms
from .hard_cases import hard_cases
from .models import capsule_robots_model, mesh_robots_model, spheres_model, spheres_xml, terrain_model
from .scene import Scene

# ---------------------------------------------------------------- shared helpers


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


# ---------------------------------------------------------------- raysensor bench accuracy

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


def _accuracy_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("model", nargs="?", help="MJCF file with a camera (default: spheres_model(30), camera 'cam')")
    parser.add_argument("--out", help="folder for the plot accuracy.png (needs matplotlib)")
    parser.add_argument("--quick", action="store_true", help="a tiny run: 64x48 pixels, 200 rays per family")


# name -> (function(args) -> exit status, function adding its arguments to a parser, help)
# ---------------------------------------------------------------- speed: side by side with mj_multiRay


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
    from .cast import tile_count

    scene = Scene(model)
    # room for either tiling (the scene picks runs or blocks); unused entries stay 0
    scene._tests = wp.zeros(max(tile_count(1, len(vec), image_width or 0), tile_count(1, len(vec))), dtype=wp.int32)
    scene.update(data)
    scene.cast_frame(pnt, np.eye(3), vec, image_width=image_width)
    return float(scene._tests.numpy().sum()) / len(vec)


def _open3d(model: mujoco.MjModel, data: mujoco.MjData, pnt: np.ndarray, vec: np.ndarray):
    """Open3D's Embree RaycastingScene over tessellated copies of the scene (each sphere a UV sphere of
    resolution 20; each plane a 2 km square): cast(), or None when Open3D is not installed."""
    try:
        import open3d as o3d
    except ImportError:
        return None
    scene = o3d.t.geometry.RaycastingScene()
    for g in range(model.ngeom):
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE:
            mesh = o3d.geometry.TriangleMesh.create_sphere(float(model.geom_size[g, 0]), resolution=20)
        elif model.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE:
            mesh = o3d.geometry.TriangleMesh.create_box(2000.0, 2000.0, 1e-3).translate([-1000.0, -1000.0, -1e-3])
        else:
            continue
        mesh.rotate(data.geom_xmat[g].reshape(3, 3), center=(0, 0, 0)).translate(data.geom_xpos[g])
        scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
    rays = o3d.core.Tensor(np.hstack([np.broadcast_to(pnt, vec.shape), vec]).astype(np.float32))

    def cast() -> None:
        scene.cast_rays(rays)

    return cast


def _rates(nray: int, times: np.ndarray) -> str:
    rate = nray / times / 1e6
    return f"{rate.max():.1f} / {np.median(rate):.1f}"


def speed(args: argparse.Namespace) -> int:
    """Mrays/s of the public sensors (``DepthCamera.render``, ``Lidar.scan``) against mj_multiRay on the
    same rays, alternating in one process; best / median of the rounds. Sphere scenes, then robot
    scenes (capsules, a height field, meshes; meshes also against Warp's ``mesh_query_ray``); with
    ``--model FILE`` only that model's camera."""
    from .sensors.lidar import Lidar
    from .sensors.patterns import spinning

    repeat = 3 if args.quick else args.repeat
    counts = (10, 100) if args.quick else (10, 100, 1000)
    width, height = (160, 120) if args.quick else (640, 480)
    if args.mesh:
        mesh_table(args.mesh, width, height, repeat)
        return 0
    if args.model:
        return _speed_of_file(args, repeat, width, height)
    if args.camera is not None:
        print("raysensor bench speed: error: --camera needs --model", file=sys.stderr)
        return 2
    print(f"raysensor bench speed: float32, {width}x{height} depth camera, a floor plane + N spheres "
          f"(models.spheres_model); Mrays/s best / median of {repeat} alternating rounds")
    rows, have_open3d = [], False
    for n in counts:
        model = spheres_model(n)
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        cam = DepthCamera(model, "cam", width, height)
        pnt, vec = pixel_rays(model, data, "cam", width, height)
        pnt = pnt[0]  # a perspective camera: one origin
        peer, peer_geomid = multiray(model, data, pnt, vec)
        rf_model = camera_rangefinder_model(n, width, height)
        rf_data = mujoco.MjData(rf_model)
        mujoco.mj_forward(rf_model, rf_data)
        times = round_times({"raysensor": lambda: cam.render(data).depth, "mj_multiRay": peer,
                             "rangefinder": lambda: mujoco.mj_sensorPos(rf_model, rf_data)}, repeat)
        open3d = _open3d(model, data, pnt, vec)
        if open3d is not None:  # in rounds of its own: its worker threads keep spinning after a cast
            times["Open3D"], have_open3d = round_times({"Open3D": open3d}, repeat)["Open3D"], True
        ratio = times["mj_multiRay"].min() / times["raysensor"].min()
        same = np.mean(cam.render(data).geomid.ravel() == peer_geomid)
        rows.append([str(n), _rates(len(vec), times["raysensor"]), _rates(len(vec), times["mj_multiRay"]),
                     f"{ratio:.1f}x", f"{geom_tests_per_ray(model, data, pnt, vec, width):.2f}", f"{same:.4%}",
                     _rates(len(vec), times["rangefinder"]),
                     *([_rates(len(vec), times["Open3D"])] if open3d is not None else [])])
    print(format_table(["spheres", "DepthCamera.render", "mj_multiRay", "ratio (best)", "geom tests per ray",
                        "same geom as mj_multiRay", "MuJoCo camera rangefinder (mj_sensorPos)",
                        *(["Open3D (tessellated)"] if open3d is not None else [])], rows))

    model = spheres_model(100)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    samples = 180 if args.quick else 1800
    lidar = Lidar(model, "lidar", spinning(channels=16, vertical_fov=(-15, 15), horizontal_samples=samples))
    site = model.site("lidar").id
    world = lidar.pattern.directions @ data.site_xmat[site].reshape(3, 3).T
    peer, _ = multiray(model, data, data.site_xpos[site].copy(), world)
    times = round_times({"scan": lambda: lidar.scan(data).range, "mj_multiRay": peer}, repeat * 3)
    print(f"\nLidar 16 x {samples} on 100 spheres: {1 / times['scan'].min():.0f} scans/s best, "
          f"{1 / np.median(times['scan']):.0f} median; mj_multiRay {1 / times['mj_multiRay'].min():.0f} scans/s best")

    nworld, side = (16, 32) if args.quick else (256, 64)
    worlds = []
    for k in range(nworld):
        d = mujoco.MjData(model)
        d.qpos[:] = 0
        mujoco.mj_forward(model, d)
        worlds.append(d)
    batch_cam = DepthCamera(model, "cam", side, side)
    times = round_times({"batch": lambda: batch_cam.render(worlds).depth}, repeat)
    print(f"Batch of {nworld} worlds, {side}x{side} camera, 100 spheres: "
          f"{_rates(nworld * side * side, times['batch'])} Mrays/s (best / median)")
    print()
    _robot_table(_robot_scenes(args.quick), width, height, repeat)
    if not have_open3d:
        print("\nOpen3D is not installed: its column is left out (pip install open3d-cpu to add it).")
    print("Mitsuba and MuJoCo Warp are not run by this benchmark.")
    return 0


def _speed_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--repeat", type=int, default=7, help="rounds (default 7)")
    parser.add_argument("--quick", action="store_true", help="a tiny run: 160x120, 10 and 100 spheres, small robot scenes")
    parser.add_argument("--model", metavar="FILE", help="benchmark only this MJCF model's camera (a 640x480 DepthCamera "
                                                        "against mj_multiRay; meshes also against Warp's mesh_query_ray)")
    parser.add_argument("--camera", metavar="NAME", help="with --model: the camera, a name or id (default the model's first)")
    parser.add_argument("--mesh", metavar="FILE", action="append", help="a real mesh model (repeatable): a camera that sees "
                                                                         "its meshes, against Embree, mujoco.Renderer and mj_multiRay")


# ---------------------------------------------------------------- speed on robot models


PEER_RUN = 32  # rays per Warp thread in the peer: a run of consecutive pixels, as raysensor's tiles


@wp.kernel
def _warp_mesh_rays(mesh: wp.uint64, pnt: wp.vec3, vec: wp.array(dtype=wp.vec3), dist: wp.array(dtype=wp.float32),
                    face: wp.array(dtype=wp.int32), normal: wp.array(dtype=wp.vec3), start: int, stride: int):
    """The Warp peer: each thread casts a run of PEER_RUN rays, each the nearest hit of one BVH
    (distance, face, face normal; -1, -1, zeros on a miss)."""
    first = (wp.tid() * stride + start) * PEER_RUN
    for i in range(first, wp.min(first + PEER_RUN, vec.shape[0])):
        q = wp.mesh_query_ray(mesh, pnt, vec[i], 1.0e10)
        if q.result:
            dist[i] = q.t
            face[i] = q.face
            normal[i] = q.normal
        else:
            dist[i] = -1.0
            face[i] = -1
            normal[i] = wp.vec3(0.0)


def world_triangles(model: mujoco.MjModel, data: mujoco.MjData, plane_half: float = 1000.0,
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Every mesh geom's triangles moved into the world frame (as posed by ``data``) and each plane as
    two triangles of a ``plane_half``-wide square: (vertices (V, 3), faces (F, 3), geom id per face),
    or None if the model has geoms of other types (the Warp peer would not see them)."""
    from .assets import mesh_triangles

    verts, faces, owner, n = [], [], [], 0
    for g in range(model.ngeom):
        kind = model.geom_type[g]
        if kind == mujoco.mjtGeom.mjGEOM_MESH:
            v, f = mesh_triangles(model, int(model.geom_dataid[g]))
        elif kind == mujoco.mjtGeom.mjGEOM_PLANE:
            sx, sy = (s if s > 0 else plane_half for s in model.geom_size[g, :2])
            v = np.array([[-sx, -sy, 0], [sx, -sy, 0], [sx, sy, 0], [-sx, sy, 0]])
            f = np.array([[0, 1, 2], [0, 2, 3]])
        else:
            return None
        verts.append(data.geom_xpos[g] + v.astype(np.float64) @ data.geom_xmat[g].reshape(3, 3).T)
        faces.append(f + n)
        owner.append(np.full(len(f), g))
        n += len(v)
    return np.concatenate(verts), np.concatenate(faces).astype(np.int32), np.concatenate(owner)


def warp_mesh_peer(model: mujoco.MjModel, data: mujoco.MjData, pnt: np.ndarray, vec: np.ndarray, threads: int,
                   ) -> tuple[Callable[[], None], Callable[[], np.ndarray]] | None:
    """Warp's own ``mesh_query_ray`` over the same rays: one ``wp.Mesh`` of :func:`world_triangles`,
    a minimal kernel (a run of 32 rays per thread; distance, face and normal out), launched as one launch on
    one CPU thread (``threads=1``) or split over ``threads`` threads as raysensor splits its launches.
    (cast(), geomid()) or None when the model has geoms other than meshes and planes."""
    from .launch import launch_sliced

    tris = world_triangles(model, data)
    if tris is None:
        return None
    vert, face, owner = tris
    cpu = wp.get_device("cpu")
    mesh = wp.Mesh(points=wp.array(vert.astype(np.float32), dtype=wp.vec3, device=cpu),
                   indices=wp.array(face.ravel(), dtype=wp.int32, device=cpu))
    rays = wp.array(np.ascontiguousarray(vec, np.float32), dtype=wp.vec3, device=cpu)
    outs = [wp.empty(len(vec), dtype=t, device=cpu) for t in (wp.float32, wp.int32, wp.vec3)]
    inputs = [mesh.id, wp.vec3(*np.asarray(pnt, np.float32)), rays]

    def cast() -> None:
        launch_sliced(_warp_mesh_rays, -(-len(vec) // PEER_RUN), inputs, outs, cpu, threads)

    def geomid() -> np.ndarray:
        f = outs[1].numpy()
        return np.where(f >= 0, owner[np.maximum(f, 0)], -1)

    cast.mesh = mesh  # keep the BVH alive as long as the closure
    return cast, geomid


@dataclass
class RobotScene:
    """One row of the robot table: a model, its camera and how to describe it."""

    name: str
    model: mujoco.MjModel
    camera: int | str = "cam"


def _robot_scenes(quick: bool) -> list[RobotScene]:
    if quick:
        return [RobotScene("capsule robots", capsule_robots_model(nwalker=3, nsnake=1, ncrate=1)),
                RobotScene("height-field terrain + robots", terrain_model(n=32, nwalker=1, nrock=1)),
                RobotScene("mesh robots", mesh_robots_model(nwalker=2))]
    return [RobotScene("capsule robots", capsule_robots_model()), RobotScene("height-field terrain + robots", terrain_model()),
            RobotScene("mesh robots", mesh_robots_model())]


def describe(model: mujoco.MjModel) -> str:
    """The geoms of a model by type, with mesh triangles and height-field samples: '160 capsule, ...'."""
    counts = np.bincount(model.geom_type[model.geom_type >= 0], minlength=8)
    parts = [f"{n} {mujoco.mjtGeom(t).name[7:].lower()}" for t, n in enumerate(counts) if n and t < 8]
    meshes = model.geom_dataid[model.geom_type == mujoco.mjtGeom.mjGEOM_MESH]
    if len(meshes):
        parts.append(f"{int(model.mesh_facenum[meshes].sum())} triangles")
    for h in range(model.nhfield):
        parts.append(f"{model.hfield_nrow[h]}x{model.hfield_ncol[h]} samples")
    return ", ".join(parts)


def _robot_table(scenes: list[RobotScene], width: int, height: int, repeat: int) -> None:
    """Time each scene's camera (``DepthCamera.render`` against mj_multiRay on the same rays, and where
    the scene is all meshes and planes against Warp's mesh_query_ray) and print the table."""
    import os

    threads = os.cpu_count() or 1
    print(f"Robot models: float32, {width}x{height} DepthCamera (bodyexclude='auto'; mj_multiRay skips the same geoms); "
          f"raysensor uses {threads} threads, mj_multiRay 1; Warp's mesh_query_ray (one wp.Mesh of every "
          f"triangle in the world frame, planes as 2 triangles) as one launch on 1 thread and split over "
          f"{threads}; Mrays/s best / median of {repeat} alternating rounds")
    rows, notes = [], []
    for sc in scenes:
        model = sc.model
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        cam = DepthCamera(model, sc.camera, width, height)
        pnt, vec = pixel_rays(model, data, sc.camera, width, height)
        single_origin = np.allclose(pnt, pnt[0])
        fns = {"raysensor": lambda: cam.render(data).depth}
        peer, peer_geomid = multiray(without_geoms(model, cam.excluded_geoms(data)), data, pnt[0], vec) \
            if single_origin else (None, None)
        if peer is not None:
            fns["mj_multiRay"] = peer
        warp1 = warp_mesh_peer(model, data, pnt[0], vec, 1) if single_origin else None
        if warp1 is not None:
            fns["Warp, 1 thread"] = warp1[0]
            fns[f"Warp, {threads} threads"] = warp_mesh_peer(model, data, pnt[0], vec, threads)[0]
        times = round_times(fns, repeat)
        frame = cam.render(data)
        cells = [sc.name, describe(model), _rates(len(vec), times["raysensor"])]
        if peer is not None:
            same = np.mean(frame.geomid.ravel() == peer_geomid)
            cells += [_rates(len(vec), times["mj_multiRay"]), f"{times['mj_multiRay'].min() / times['raysensor'].min():.1f}x",
                      f"{geom_tests_per_ray(model, data, pnt[0], vec, width):.2f}", f"{same:.4%}"]
        else:
            cells += ["-"] * 4
            notes.append(f"{sc.name}: an orthographic camera (one origin per pixel): no mj_multiRay column")
        if warp1 is not None:
            many = times[f"Warp, {threads} threads"]
            warp1[0]()
            agree = np.mean(warp1[1]() == frame.geomid.ravel())
            cells += [_rates(len(vec), times["Warp, 1 thread"]), _rates(len(vec), many),
                      f"{many.min() / times['raysensor'].min():.2f}x"]
            notes.append(f"{sc.name}: Warp's mesh_query_ray hits the same geom as raysensor on {agree:.4%} of pixels")
        else:
            cells += ["-"] * 3
            notes.append(f"{sc.name}: no Warp mesh_query_ray column (it runs only where every geom is a mesh or a plane)")
        rows.append(cells)
    print(format_table(["model", "geoms", "DepthCamera.render", "mj_multiRay", "ratio (best)", "geom tests per ray",
                        "same geom as mj_multiRay", "Warp mesh_query_ray, 1 thread", f"Warp, {threads} threads",
                        f"raysensor vs Warp ({threads} threads, best)"], rows))
    for note in notes:
        print(note)


def _speed_of_file(args: argparse.Namespace, repeat: int, width: int, height: int) -> int:
    """``bench speed --model FILE [--camera NAME]``: the robot table's row for the user's model."""
    from .scene import object_id

    try:
        try:
            model = mujoco.MjModel.from_xml_path(args.model)
        except (ValueError, OSError) as err:  # ValueError: what mujoco raises for a file that does not load
            raise ValueError(f"cannot load model {args.model!r}: {str(err).splitlines()[0] if str(err) else err}") from None
        if model.ncam == 0:
            raise ValueError(f"{args.model!r} has no camera to benchmark")
        camera = 0 if args.camera is None else int(args.camera) if args.camera.isdigit() else args.camera
        camid = object_id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera, "camera")
    except ValueError as err:
        print(f"raysensor bench speed: error: {' '.join(str(err).split())}", file=sys.stderr)
        return 2
    name = model.camera(camid).name or f"camera {camid}"
    print(f"raysensor bench speed: {args.model}, camera {name!r}")
    _robot_table([RobotScene(f"{Path(args.model).name} ({name})", model, camid)], width, height, repeat)
    return 0


def framing_camera(path: str, fovy: float = 45.0) -> mujoco.MjModel:
    """The model at ``path`` with a camera ``raysensor_bench`` added to the world body that sees every
    mesh geom (their bounding spheres), from the front-right and above; every geom but the meshes and
    planes in groups 0-2 made invisible, so that each peer casts the same triangles."""
    spec = mujoco.MjSpec.from_file(path)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    meshes = model.geom_type == mujoco.mjtGeom.mjGEOM_MESH
    if not meshes.any():
        raise ValueError(f"{path!r} has no mesh geom")
    r = model.geom_rbound[meshes, None]
    lo, hi = (data.geom_xpos[meshes] - r).min(axis=0), (data.geom_xpos[meshes] + r).max(axis=0)
    back = np.array([1.0, -0.6, 0.5]) / np.linalg.norm([1.0, -0.6, 0.5])
    right = np.cross([0.0, 0.0, 1.0], back)
    right /= np.linalg.norm(right)
    pos = (lo + hi) / 2 + back * np.linalg.norm(hi - lo) / 2 / np.tan(np.radians(fovy / 2)) * 0.9
    spec.worldbody.add_camera(name="raysensor_bench", pos=pos, xyaxes=[*right, *np.cross(back, right)], fovy=fovy)
    model = spec.compile()
    keep = np.isin(model.geom_type, [mujoco.mjtGeom.mjGEOM_MESH, mujoco.mjtGeom.mjGEOM_PLANE]) & (model.geom_group <= 2)
    model.geom_rgba[~keep, 3] = 0
    model.geom_matid[~keep] = -1
    return model


def _open3d_triangles(model: mujoco.MjModel, data: mujoco.MjData, pnt: np.ndarray, vec: np.ndarray):
    """Open3D's Embree RaycastingScene over the visible meshes' and planes' triangles in the world
    frame (as posed by ``data``; a plane as a 2 km square): cast(), or None without Open3D."""
    try:
        import open3d as o3d
    except ImportError:
        return None
    from .assets import mesh_triangles
    from .scene import geom_mask

    verts, faces, n = [], [], 0
    for g in np.flatnonzero(geom_mask(model)):
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH:
            v, f = mesh_triangles(model, int(model.geom_dataid[g]))
        elif model.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE:
            v, f = np.array([[-1e3, -1e3, 0], [1e3, -1e3, 0], [1e3, 1e3, 0], [-1e3, 1e3, 0]]), np.array([[0, 1, 2], [0, 2, 3]])
        else:
            continue
        verts.append(data.geom_xpos[g] + v.astype(np.float64) @ data.geom_xmat[g].reshape(3, 3).T)
        faces.append(f + n)
        n += len(v)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.concatenate(verts).astype(np.float32)),
                        o3d.core.Tensor(np.concatenate(faces).astype(np.uint32)))
    rays = o3d.core.Tensor(np.hstack([np.broadcast_to(pnt, vec.shape), vec]).astype(np.float32))
    return lambda: scene.cast_rays(rays)


def _renderer_depth(model: mujoco.MjModel, data: mujoco.MjData, width: int, height: int):
    """mujoco.Renderer's depth image from the camera raysensor_bench (sites, tendons and skins off):
    (render(), None) or (None, why not)."""
    try:
        renderer = mujoco.Renderer(model, height, width)
    except Exception as err:  # no OpenGL here: EGL missing, MUJOCO_GL unset, no offscreen buffer
        return None, f"{type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''}"
    renderer.enable_depth_rendering()
    option = mujoco.MjvOption()
    option.sitegroup[:] = 0
    option.flags[mujoco.mjtVisFlag.mjVIS_SKIN] = 0
    option.flags[mujoco.mjtVisFlag.mjVIS_TENDON] = 0

    def render() -> np.ndarray:
        renderer.update_scene(data, "raysensor_bench", option)
        return renderer.render()

    return render, None


def mesh_table(paths: list[str], width: int, height: int, repeat: int) -> None:
    """Real mesh models (``bench speed --mesh FILE``): a depth image from a camera that sees every mesh,
    raysensor on every core and on one, against Embree (Open3D) on the same triangles, MuJoCo's renderer
    and mj_multiRay, alternating in one process. Optional peers missing here get a note."""
    import os

    threads = os.cpu_count() or 1
    print(f"Real mesh models: float32, {width}x{height} depth image from a camera that sees every mesh (meshes and "
          f"planes in groups 0-2, the rest made invisible); ms best of {repeat} alternating rounds")
    rows, notes = [], []
    for path in paths:
        model = framing_camera(path)
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        cam = DepthCamera(model, "raysensor_bench", width, height, geomgroup=(1, 1, 1, 0, 0, 0), bodyexclude=-1)
        pnt, vec = pixel_rays(model, data, "raysensor_bench", width, height)
        fns = {f"raysensor, {threads} threads": lambda: cam.render(data),
               "raysensor, 1 thread": lambda: cam.render(data, threads=1)}
        embree = _open3d_triangles(model, data, pnt[0], vec)
        if embree is not None:
            fns["Embree (Open3D)"] = embree
        render, why = _renderer_depth(model, data, width, height)
        if render is not None:
            fns["mujoco.Renderer depth"] = render
        elif why not in notes:
            notes.append(f"mujoco.Renderer left out ({why}); MUJOCO_GL=egl runs it headless")
        fns["mj_multiRay"] = multiray(model, data, pnt[0], vec)[0]
        times = {k: v.min() * 1e3 for k, v in round_times(fns, repeat).items()}
        meshes = model.geom_type == mujoco.mjtGeom.mjGEOM_MESH
        visible = meshes & (model.geom_rgba[:, 3] > 0)
        faces = int(model.mesh_facenum[model.geom_dataid[visible]].sum())
        mine = times[f"raysensor, {threads} threads"]
        cells = [Path(path).name, f"{int(visible.sum())} meshes, {faces} faces",
                 *(f"{times[k]:.1f}" for k in fns), *(f"{times[k] / mine:.2f}x" for k in fns if not k.startswith("raysensor"))]
        rows.append((list(fns), cells))
    header_keys = max((k for k, _ in rows), key=len)
    peers = [k for k in header_keys if not k.startswith("raysensor")]
    print(format_table(["model", "geometry", *(f"{k} (ms)" for k in header_keys), *(f"{k} / raysensor" for k in peers)],
                       [c for _, c in rows]))
    if "Embree (Open3D)" not in header_keys:
        notes.append("Open3D is not installed: no Embree column (pip install open3d-cpu)")
    for note in notes:
        print(note)
    _moving_table(paths, repeat)


def _moving_table(paths: list[str], repeat: int) -> None:
    """Per-frame cost on a moving robot: Lidar.scan (its pose update included) from the framing camera
    of a 360-ray ring and of a 32 x 1250 (40k-ray) pattern, the robot still or moved (every joint a
    little, then mj_kinematics, untimed) before each scan."""
    from .sensors.lidar import Lidar
    from .sensors.patterns import spinning

    print(f"\nPer frame on a moving robot: Lidar.scan from the same camera, pose update included, all geom groups; "
          f"microseconds, median of {repeat * 10} scans")
    rows = []
    for path in paths:
        model = framing_camera(path)
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        qpos0 = data.qpos.copy()
        rng = np.random.default_rng(0)
        cells = [Path(path).name]
        # the lidar's x (forward) along the camera's view (-z), its z (up) along the camera's y
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, np.array([[0.0, -1, 0], [0, 0, 1], [-1, 0, 0]]).ravel())
        for pattern in (spinning(1, (0.0, 0.0), 360), spinning(32, (-30.0, 10.0), 1250)):
            lidar = Lidar(model, camera="raysensor_bench", pattern=pattern, quat=quat, bodyexclude=-1)
            for moving in (False, True):
                times = []
                for _ in range(repeat * 10 + 3):
                    if moving:
                        data.qpos[:] = qpos0 + rng.normal(scale=1e-3, size=model.nq)
                        mujoco.mj_kinematics(model, data)
                    start = time.perf_counter()
                    lidar.scan(data)
                    times.append(time.perf_counter() - start)
                cells.append(f"{np.median(times[3:]) * 1e6:.0f}")
            data.qpos[:] = qpos0
            mujoco.mj_kinematics(model, data)
        cells.insert(3, f"{float(cells[2]) / float(cells[1]):.2f}x")
        rows.append(cells)
    print(format_table(["model", "360 rays, still", "360 rays, moving", "moving / still", "40k rays, still",
                        "40k rays, moving"], rows))


# ---------------------------------------------------------------- what each effect costs


def effect_variants() -> dict[str, list]:
    """The effects benchmarked one at a time (typical parameters), and the per-ray ones together."""
    from . import effects as fx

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
    from .effects import MotionDistortion, StereoDepth
    from .sensors.lidar import Lidar
    from .sensors.patterns import rosette, spinning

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


def _effects_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--repeat", type=int, default=None, help="rounds (default 15; 3 with --quick)")
    parser.add_argument("--quick", action="store_true", help="a tiny run: 16x256 lidar, 64x48 camera")


# ---------------------------------------------------------------- fixed cost per call


def rangefinder_model(nsensor: int = 8, nsphere: int = 13) -> mujoco.MjModel:
    """:func:`~raysensor.models.spheres_model` with ``nsensor`` site rangefinders on the lidar's mount,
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


def camera_rangefinder_model(nsphere: int, width: int, height: int) -> mujoco.MjModel:
    """:func:`~raysensor.models.spheres_model` with MuJoCo's own rangefinder on its camera: one ray per
    pixel of a ``width`` x ``height`` image (distances only), computed by ``mj_sensorPos``."""
    spec = mujoco.MjSpec.from_string(spheres_xml(nsphere))
    spec.camera("cam").resolution = [width, height]
    spec.add_sensor(name="depth", type=mujoco.mjtSensor.mjSENS_RANGEFINDER, objtype=mujoco.mjtObj.mjOBJ_CAMERA,
                    objname="cam", intprm=[1, 0, 0])  # 1: distance
    return spec.compile()


def _median_us(times: np.ndarray) -> str:
    return f"{np.median(times) * 1e6:.2f}"


def latency(args: argparse.Namespace) -> int:
    """Fixed cost per call: small casts through the public API against MuJoCo computing the same rays
    (medians of alternating calls on a floor and 13 spheres), then how a 640x480 camera scales from one
    thread to two."""
    from . import Lidar, Rangefinders, ray
    from .sensors.patterns import spinning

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
    print(f"raysensor bench latency: float32, a floor and 13 spheres (bench.rangefinder_model); microseconds, "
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


def _latency_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--repeat", type=int, default=300, help="rounds (default 300)")
    parser.add_argument("--quick", action="store_true", help="a tiny run: 50 rounds, 160x120, 10 and 100 spheres")
# ---------------------------------------------------------------- declared sensors in mj_step


def sensors(args: argparse.Namespace) -> int:
    """Cost per step of sensors declared in the model (:func:`raysensor.attach`): ``mj_step`` with them
    attached against ``mj_step`` of an identical model without them plus the same sensors called by hand
    (writing the same sensordata), and ``mj_step`` alone; the demo scene's robot drives, so every step
    casts against a new pose."""
    from . import effects as fx
    from . import mjcf
    from .models import DEMO_XML

    repeat, steps = (3, 5) if args.quick else (args.repeat, 20)
    samples, (width, height) = (360, (64, 48)) if args.quick else (1800, (160, 120))
    rows = []
    for variant, effects in (("no effects", []), ("RangeNoise + Dropout", [fx.RangeNoise(0.01), fx.Dropout(0.02)])):
        spec = mujoco.MjSpec.from_string(DEMO_XML)
        mjcf.add_lidar(spec, "lidar", body="robot", pos=(0, 0, 0.3), pattern="vlp16", horizontal_samples=samples,
                       effects=effects)
        mjcf.add_depth_camera(spec, "depth", camera="depth", width=width, height=height, effects=effects)
        attached_model, hand_model = spec.compile(), spec.compile()
        declared = mjcf.declarations(hand_model)
        by_hand = {name: d.make(hand_model) for name, d in declared.items()}
        worlds = {}
        for name, m in (("attached", attached_model), ("hand", hand_model)):
            worlds[name] = mujoco.MjData(m)
            worlds[name].qvel[0] = 0.5  # the robot's slide joint

        def stepped(kind: str, fill: bool = False) -> Callable[[], None]:
            m, d = (attached_model if kind == "attached" else hand_model), worlds[kind]

            def run() -> None:
                for _ in range(steps):
                    mujoco.mj_step(m, d)
                    if fill:  # what the callback does, by hand after the step (the poses are the same)
                        for name, decl in declared.items():
                            sensor = by_hand[name]
                            sensor.frame = mjcf.step_of(m, d)
                            result = sensor.scan(d) if decl.kind == "lidar" else sensor.render(d)
                            d.sensordata[decl.adr:decl.adr + decl.dim] = mjcf.values(decl, result)
            return run

        with mjcf.attach(attached_model):
            times = best_times({"mj_step alone": stepped("hand"),
                                "mj_step + the sensors by hand": stepped("hand", True),
                                "mj_step, sensors attached": stepped("attached")}, repeat)
        by_hand_time = times["mj_step + the sensors by hand"]
        bare_by_hand = by_hand_time if not effects else bare_by_hand
        for name, t in times.items():
            rows.append([variant, name, f"{t / steps * 1e3:.3f}",
                         f"{(t - by_hand_time) / steps * 1e6:+.0f} us ({(t / by_hand_time - 1) * 100:+.1f}%)"])
    rows += _rated(samples, width, height, repeat, bare_by_hand / steps)
    print(f"raysensor bench sensors: the demo scene with a declared VLP-16 lidar (16 x {samples} rays, on the robot "
          f"body) and a {width} x {height} depth camera; {steps} mj_step per timing, best of {repeat} interleaved "
          "rounds; with interval=0.1 (10 Hz), mj_step over whole periods and mj_forward between ticks\n")
    print(format_table(["sensors", "per step", "ms", "vs by hand"], rows))
    return 0


def _rated(samples: int, width: int, height: int, repeat: int, by_hand: float) -> list[list[str]]:
    """Rows of :func:`sensors` for the same sensors (no effects) at ``interval=0.1``: ``mj_step`` per
    step over whole periods (one cast each), and ``mj_forward`` between ticks (none), against
    ``by_hand`` (seconds per step of mj_step + the sensors without effects, every step); and
    ``mj_forward`` of the model without sensors."""
    from . import mjcf
    from .models import DEMO_XML

    spec = mujoco.MjSpec.from_string(DEMO_XML)
    mjcf.add_lidar(spec, "lidar", body="robot", pos=(0, 0, 0.3), pattern="vlp16", horizontal_samples=samples,
                   interval=(0.1, 0))
    mjcf.add_depth_camera(spec, "depth", camera="depth", width=width, height=height, interval=(0.1, 0))
    model = spec.compile()
    data = mujoco.MjData(model)
    data.qvel[0] = 0.5
    period = max(1, round(0.1 / model.opt.timestep))

    def step() -> None:
        for _ in range(period):
            mujoco.mj_step(model, data)

    def forward() -> None:
        for _ in range(period):
            mujoco.mj_forward(model, data)

    with mjcf.attach(model):
        stepped = best_times({"mj_step": step}, repeat)["mj_step"] / period
        mujoco.mj_forward(model, data)  # the tick that is due now, if any
        forwarded = best_times({"mj_forward": forward}, repeat)["mj_forward"] / period
    bare = mujoco.MjModel.from_xml_string(DEMO_XML)
    bare_data = mujoco.MjData(bare)
    alone = best_times({"mj_forward": lambda: [mujoco.mj_forward(bare, bare_data) for _ in range(period)]},
                       repeat)["mj_forward"] / period
    named = ((f"mj_step, sensors attached (per step over {period} steps)", stepped),
             ("mj_forward between ticks, sensors attached", forwarded), ("mj_forward alone", alone))
    return [["interval 0.1 s", name, f"{t * 1e3:.3f}", f"{(t - by_hand) * 1e6:+.0f} us ({(t / by_hand - 1) * 100:+.1f}%)"]
            for name, t in named]


def _sensors_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--repeat", type=int, default=15, help="rounds (default 15)")
    parser.add_argument("--quick", action="store_true", help="a tiny run: 16x360 lidar, 64x48 camera, 5 steps")


BENCHMARKS = {
    "accuracy": (accuracy, _accuracy_args, "every accuracy choice: error against mj_ray, wrong hits, speed"),
    "speed": (speed, _speed_args, "Mrays/s of the sensors against mj_multiRay on the same rays"),
    "effects": (effects, _effects_args, "cost of each sensor effect against the bare cast"),
    "latency": (latency, _latency_args, "fixed cost per call of small casts against MuJoCo's, and two threads against one"),
    "sensors": (sensors, _sensors_args, "cost per step of sensors declared in the model against calling them by hand"),
}


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Add ``bench <benchmark>`` to the ``raysensor`` command line."""
    parser = sub.add_parser("bench", help="benchmarks: what accuracy costs in time")
    benchmarks = parser.add_subparsers(dest="benchmark", required=True)
    for name, (_, add_arguments, help_text) in BENCHMARKS.items():
        add_arguments(benchmarks.add_parser(name, help=help_text))


def run(args: argparse.Namespace) -> int:
    """Run the benchmark ``args.benchmark``."""
    return BENCHMARKS[args.benchmark][0](args)
