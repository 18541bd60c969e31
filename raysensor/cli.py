"""Command line: ``raysensor demo | render | scan | check | bench``."""

from __future__ import annotations

import argparse
import os
import sys
import time

import mujoco
import numpy as np
import warp as wp

from . import bench, patterns
from .camera import DepthCamera
from .check import check, compare, mj_ray_reference, spheres_and_planes_only
from .io import save_depth_png, save_depth_preview, save_ply, save_scan_topview
from .lidar import Lidar
from .rangefinder import camera_rays
from .models import demo_model
from .scene import RayHits, Scene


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
    theirs = _rays_per_second(bench.multiray(model, data, pnt, vec)[0], len(vec))
    print(f"raysensor demo: {len(vec)} rays in a 32 x 720 fan from the 'lidar' site of the built-in scene")
    print(f"  hit {np.mean(hits.geomid >= 0):.1%} of rays; geoms hit: "
          + ", ".join(f"{model.geom(g).name} {np.sum(hits.geomid == g)}" for g in np.unique(hits.geomid[hits.geomid >= 0])))
    print(f"  cross-check against mj_ray: {result.summary()}")
    print(f"  speed: raysensor {ours / 1e6:.1f} Mrays/s, mj_multiRay {theirs / 1e6:.1f} Mrays/s (best of 5)")
    return 0 if result.ok and _demo_files(model, data, args.out) else 1


def _demo_files(model: mujoco.MjModel, data: mujoco.MjData, out: str) -> bool:
    """The demo's pictures: the 'depth' camera at 640 x 480 (its pixel rays cross-checked against
    mj_ray on a 1-in-8 grid) and a VLP-16 scan from the 'lidar' site. True if the check passes."""
    os.makedirs(out, exist_ok=True)
    cam = DepthCamera(model, "depth", 640, 480)
    frame = cam.render(data)
    seconds = 1 / _rays_per_second(lambda: cam.render(data).depth, 1)  # the frame's fields are made on access
    depth_png, preview_png = os.path.join(out, "depth.png"), os.path.join(out, "depth_preview.png")
    save_depth_png(depth_png, frame.depth)
    save_depth_preview(preview_png, frame.depth)
    pnt = data.cam_xpos[cam.camid]
    vec = cam.directions[::8, ::8].reshape(-1, 3) @ data.cam_xmat[cam.camid].reshape(3, 3).T
    sub = frame.geomid[::8, ::8].ravel(), frame.range[::8, ::8].ravel(), frame.normal[::8, ::8].reshape(-1, 3)
    hits = RayHits(np.where(sub[0] >= 0, sub[1], -1), sub[0], sub[2])
    result = compare(model, data, pnt, vec, hits, mj_ray_reference(model, data, pnt, vec, bodyexclude=cam.excluded_body(data)))
    hit = np.isfinite(frame.depth)
    print(f"  depth camera 'depth' 640 x 480: {seconds * 1e3:.1f} ms per image (best of 5), {hit.mean():.1%} of pixels "
          f"hit, depth {frame.depth[hit].min():.2f} to {frame.depth[hit].max():.2f}; wrote {depth_png} (16-bit mm) "
          f"and {preview_png}")
    print(f"  depth pixels on a 1-in-8 grid against mj_ray: {result.summary()}")
    lidar = Lidar(model, "lidar", patterns.vlp16())
    scan = lidar.scan(data)
    ok = scan.hit
    scan_ply, topview_png = os.path.join(out, "scan.ply"), os.path.join(out, "scan_topview.png")
    save_ply(scan_ply, scan.points[ok], range=scan.range[ok].astype(np.float32), ring=scan.ring[ok].astype(np.uint16),
             geomid=scan.geomid[ok].astype(np.int32))
    save_scan_topview(topview_png, scan.points_world[ok], origin=data.site_xpos[model.site("lidar").id][:2], extent=6.0)
    print(f"  lidar VLP-16 on 'lidar': {lidar.nray} rays, {int(ok.sum())} returns; wrote {scan_ply} (site frame) "
          f"and {topview_png}")
    return result.ok


def render(args: argparse.Namespace) -> int:
    """``raysensor render MODEL --camera NAME [-W W -H H] [-o depth.png]``: one depth image after
    mj_forward, as a 16-bit millimetre PNG and a colour preview ``*_preview.png`` beside it."""
    model, data = _load(args.model)
    try:
        camera = int(args.camera) if args.camera.isdigit() else args.camera
        cam = DepthCamera(model, camera, args.width, args.height)
    except (ValueError, TypeError) as err:
        raise _UserError(str(err)) from None
    frame = cam.render(data)
    preview = os.path.splitext(args.output)[0] + "_preview.png"
    try:
        save_depth_png(args.output, frame.depth)
        save_depth_preview(preview, frame.depth)
    except OSError as err:
        raise _UserError(f"cannot write {args.output!r}: {err.strerror or err}") from None
    hit = np.isfinite(frame.depth)
    span = f"depth {frame.depth[hit].min():.3f} to {frame.depth[hit].max():.3f}" if hit.any() else "nothing hit"
    print(f"raysensor render: camera {args.camera!r} {cam.width} x {cam.height}, {hit.mean():.1%} of pixels hit, "
          f"{span}; wrote {args.output} (16-bit, millimetres) and {preview}")
    return 0


PATTERNS = {"vlp16": patterns.vlp16, "hdl32e": patterns.hdl32e, "os1-64": lambda: patterns.os1(64),
            "os1-128": lambda: patterns.os1(128)}


class _UserError(Exception):
    """Bad input from the command line: one line on stderr, exit code 2."""


def _load(path: str) -> tuple[mujoco.MjModel, mujoco.MjData]:
    try:
        model = mujoco.MjModel.from_xml_path(path)
    except (ValueError, OSError) as err:
        raise _UserError(f"cannot load model {path!r}: {str(err).splitlines()[0] if str(err) else err}") from None
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def scan(args: argparse.Namespace) -> int:
    """``raysensor scan MODEL --site NAME --pattern P -o scan.ply``: one scan after mj_forward, as a PLY
    of the returns in the site frame (x y z range intensity ring geomid; intensity is a zeros slot)."""
    model, data = _load(args.model)
    try:
        lidar = Lidar(model, args.site, PATTERNS[args.pattern]())
    except ValueError as err:
        raise _UserError(str(err)) from None
    result = lidar.scan(data)
    hit = result.hit
    try:
        save_ply(args.output, result.points[hit], range=result.range[hit].astype(np.float32),
                 intensity=np.zeros(int(hit.sum()), np.float32), ring=result.ring[hit].astype(np.uint16),
                 geomid=result.geomid[hit].astype(np.int32))
    except OSError as err:
        raise _UserError(f"cannot write {args.output!r}: {err.strerror or err}") from None
    print(f"raysensor scan: {args.pattern} ({lidar.nray} rays) from site {args.site!r}: {int(hit.sum())} returns "
          f"({hit.mean():.1%}), nearest {np.min(result.range, initial=np.inf):.3f}; wrote {args.output}")
    return 0


def check_model(args: argparse.Namespace) -> int:
    """``raysensor check MODEL``: random rays, every camera's pixel rays and every site rangefinder,
    cast by raysensor and by mj_ray, judged by :func:`raysensor.check.compare`; exit 1 on a failure."""
    if args.rays < 1:
        raise _UserError(f"--rays must be >= 1, got {args.rays}")
    model, data = _load(args.model)
    hidden = spheres_and_planes_only(model)
    mujoco.mj_forward(model, data)
    rng = np.random.default_rng(args.seed)
    # the bounding region: geom centres (non-planes padded by their bounding radius), sites and cameras
    solid = model.geom_type != mujoco.mjtGeom.mjGEOM_PLANE
    pad = np.where(solid, model.geom_rbound, 0.0)[:, None]
    corners = np.concatenate([data.geom_xpos - pad, data.geom_xpos + pad, data.site_xpos, data.cam_xpos])
    lo, hi = corners.min(axis=0) - 0.5, corners.max(axis=0) + 0.5
    groups = [("random rays", rng.uniform(lo, hi, (args.rays, 3)), rng.normal(size=(args.rays, 3)), -1)]
    for cam in range(model.ncam):
        width, height = (int(x) for x in model.cam_resolution[cam])
        small = (max(1, min(width, 32)), max(1, round(min(width, 32) * height / max(width, 1))))
        origins, dirs = camera_rays(model, cam, small)
        R = data.cam_xmat[cam].reshape(3, 3)
        groups.append((f"camera {model.camera(cam).name or cam!r} ({small[0]}x{small[1]} pixel rays)",
                       data.cam_xpos[cam] + origins @ R.T, dirs @ R.T, int(model.cam_bodyid[cam])))
    sites = [int(model.sensor_objid[s]) for s in range(model.nsensor)
             if model.sensor_type[s] == mujoco.mjtSensor.mjSENS_RANGEFINDER
             and model.sensor_objtype[s] == mujoco.mjtObj.mjOBJ_SITE]
    for site in sites:
        groups.append((f"site rangefinder on {model.site(site).name or site!r}", data.site_xpos[site][None],
                       data.site_xmat[site].reshape(3, 3)[:, 2][None], int(model.site_bodyid[site])))
    print(f"raysensor check: {args.model}")
    if hidden:
        print(f"  raysensor casts against spheres and planes only: {hidden} other geom(s) made invisible "
              "in a copy of the model, so mj_ray answers the same question")
    ok = True
    for name, pnt, vec, body in groups:
        result = check(model, data, pnt, vec, bodyexclude=body)
        ok &= result.ok
        print(f"  {name}: {result.summary()}")
    print("  OK: every ray agrees with mj_ray within rounding" if ok else "  FAILED: disagreements beyond rounding")
    return 0 if ok else 1


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="raysensor", description="Ray-cast sensors for MuJoCo models, on Warp.")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("demo", help="cast rays at a built-in scene, cross-check them against mj_ray, write pictures")
    p.add_argument("--out", default="raysensor-demo", help="directory for the files (default ./raysensor-demo)")
    p = sub.add_parser("render", help="render a depth image from a model's camera and write 16-bit and preview PNGs")
    p.add_argument("model", help="MJCF model file")
    p.add_argument("--camera", required=True, help="camera name (or id)")
    p.add_argument("-W", "--width", type=int, default=None, help="image width (default: the camera's resolution)")
    p.add_argument("-H", "--height", type=int, default=None, help="image height (default: the camera's resolution)")
    p.add_argument("-o", "--output", default="depth.png", help="16-bit PNG to write (default depth.png)")
    p = sub.add_parser("scan", help="scan a model from a site with a lidar preset and write a PLY point cloud")
    p.add_argument("model", help="MJCF model file")
    p.add_argument("--site", required=True, help="site name the lidar sits on")
    p.add_argument("--pattern", default="vlp16", choices=sorted(PATTERNS), help="scan pattern preset")
    p.add_argument("-o", "--output", default="scan.ply", help="PLY file to write (default scan.ply)")
    p = sub.add_parser("check", help="cross-check raysensor against mj_ray on a model; exit 1 on a disagreement")
    p.add_argument("model", help="MJCF model file")
    p.add_argument("--rays", type=int, default=10000, help="random rays (default 10000)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    bench.add_parser(sub)
    args = parser.parse_args(argv)
    wp.config.log_level = wp.LOG_WARNING
    try:
        commands = {"demo": demo, "render": render, "scan": scan, "check": check_model, "bench": bench.run}
        return commands[args.command](args)
    except _UserError as err:
        print(f"raysensor {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
