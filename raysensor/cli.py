"""Command line: ``raysensor demo | render | scan | check | sensors | bench``."""

from __future__ import annotations

import argparse
import functools
import importlib.metadata
import os
import sys
import tempfile
import time
import warnings

import mujoco
import numpy as np
import warp as wp

from . import bench, mjcf
from .bench.common import multiray
from .bench.models import demo_model
from .check import check, compare, mj_ray_reference
from .effects import Intensity
from .io import save_depth_npy, save_depth_png, save_depth_preview, save_image, save_pcd, save_ply, save_scan_topview
from .sensors import patterns
from .sensors.camera import DepthCamera, image_size
from .sensors.lidar import Lidar
from .mount import KINDS as MOUNT_KINDS
from .checks import check_geomgroup, object_id
from .scene import RayHits, Scene

MAX_PIXELS = 1 << 26  # render's image size limit (8192 x 8192): its arrays take ~100 bytes per pixel


def _rays_per_second(fn, nray: int, repeat: int = 5) -> float:
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return nray / best


def demo(args: argparse.Namespace) -> int:
    """``raysensor demo [--out DIR]``: cast a lidar fan, a depth image and a VLP-16 scan of the built-in
    scene, cross-check them against mj_ray and write the pictures into DIR; exit status 1 on a failure."""
    try:
        os.makedirs(args.out, exist_ok=True)
    except OSError as err:
        raise _UserError(f"cannot create {args.out!r}: {err.strerror or err}") from None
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
    theirs = _rays_per_second(multiray(model, data, pnt, vec)[0], len(vec))
    print(f"raysensor demo: {len(vec)} rays in a 32 x 720 fan from the 'lidar' site of the built-in scene")
    print(f"  hit {np.mean(hits.geomid >= 0):.1%} of rays; geoms hit: "
          + ", ".join(f"{model.geom(g).name} {np.sum(hits.geomid == g)}" for g in np.unique(hits.geomid[hits.geomid >= 0])))
    print(f"  cross-check against mj_ray: {result.summary()}")
    print(f"  speed: raysensor {ours / 1e6:.1f} Mrays/s, mj_multiRay {theirs / 1e6:.1f} Mrays/s (best of 5)")
    return 0 if result.ok and _demo_files(model, data, args.out) else 1


def _demo_files(model: mujoco.MjModel, data: mujoco.MjData, out: str) -> bool:
    """The demo's pictures: the 'depth' camera at 640 x 480 (its pixel rays cross-checked against
    mj_ray on a 1-in-8 grid) and a VLP-16 scan from the 'lidar' site. True if the check passes."""
    cam = DepthCamera(model, "depth", 640, 480)
    frame = cam.render(data)
    seconds = 1 / _rays_per_second(lambda: cam.render(data).depth, 1)  # the frame's fields are made on access
    depth_npy, preview_png = os.path.join(out, "depth.npy"), os.path.join(out, "depth_preview.png")
    with _writing(out):
        save_depth_npy(depth_npy, frame.depth)
        save_depth_preview(preview_png, frame.depth)
    pnt = data.cam_xpos[cam.camid]
    vec = cam.directions[::8, ::8].reshape(-1, 3) @ data.cam_xmat[cam.camid].reshape(3, 3).T
    sub = frame.geomid[::8, ::8].ravel(), frame.range[::8, ::8].ravel(), frame.normal[::8, ::8].reshape(-1, 3)
    hits = RayHits(np.where(sub[0] >= 0, sub[1], -1), sub[0], sub[2])
    result = compare(model, data, pnt, vec, hits, mj_ray_reference(model, data, pnt, vec, geomexclude=cam.excluded_geoms(data)))
    hit = np.isfinite(frame.depth)
    print(f"  depth camera 'depth' 640 x 480: {seconds * 1e3:.1f} ms per image (best of 5), {hit.mean():.1%} of pixels "
          f"hit, depth {frame.depth[hit].min():.2f} to {frame.depth[hit].max():.2f}; wrote {depth_npy} (float32, "
          f"lossless) and {preview_png}")
    print(f"  depth pixels on a 1-in-8 grid against mj_ray: {result.summary()}")
    lidar = Lidar(model, "lidar", patterns.vlp16())
    scan = lidar.scan(data)
    ok = scan.hit
    scan_ply, topview_png = os.path.join(out, "scan.ply"), os.path.join(out, "scan_topview.png")
    with _writing(out):
        save_ply(scan_ply, scan.points[ok], range=scan.range[ok].astype(np.float32),
                 ring=scan.ring[ok].astype(np.uint16), geomid=scan.geomid[ok].astype(np.int32))
        save_scan_topview(topview_png, scan.points_world[ok], origin=data.site_xpos[model.site("lidar").id][:2],
                          extent=6.0)
    print(f"  lidar VLP-16 on 'lidar': {lidar.nray} rays, {int(ok.sum())} returns; wrote {scan_ply} (site frame) "
          f"and {topview_png}")
    return result.ok


def render(args: argparse.Namespace) -> int:
    """``raysensor render MODEL --camera NAME [-W W -H H] [-o depth.png | depth.npy]``: one depth image
    after mj_forward: a 16-bit PNG (counts of ``--unit``, 0: no data) or a lossless float32 ``.npy``,
    and a colour preview ``*_preview.png`` beside it. Without ``-W``/``-H`` the camera's resolution, or
    320 x 240 (mujoco.Renderer's default) where it declares none; one side given keeps the aspect ratio.
    With ``--overlay NAME``: :func:`_overlay` instead."""
    if args.overlay is not None:
        return _overlay(args)
    args.output = args.output or "depth.png"
    model, data = _load(args.model)
    try:
        if args.sensor is not None:
            _only_sensor(args, camera="--camera", width="-W", height="-H", geomgroup="--geomgroup",
                         no_static="--no-static")
            cam = _declared(model, args.sensor, "depth", "render")
        else:
            if args.camera is None:
                raise ValueError("give --camera NAME, or --sensor NAME for a depth sensor the model declares")
            camera = _name_or_id(args.camera)
            cam_id = object_id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera, "camera")
            width, height = image_size(model, cam_id, args.width, args.height)
            if width * height > MAX_PIXELS:
                raise ValueError(f"{width} x {height} is {width * height} pixels; render takes at most {MAX_PIXELS}")
            cam = DepthCamera(model, camera, width, height, **_filters(args))
        if not (np.isfinite(args.unit) and args.unit > 0):
            raise ValueError(f"--unit must be a positive number of length units, got {args.unit}")
        if os.path.splitext(args.output)[1].lower() not in (".png", ".npy"):
            raise ValueError(f"-o must name a .png (16-bit) or .npy (float32) file, got {args.output!r}")
    except (ValueError, TypeError) as err:
        raise _UserError(str(err)) from None
    frame = cam.render(data)
    preview = os.path.splitext(args.output)[0] + "_preview.png"
    lossless = args.output.endswith(".npy")
    with _writing(args.output):
        if lossless:
            save_depth_npy(args.output, frame.depth)
        else:
            save_depth_png(args.output, frame.depth, unit=args.unit)
        save_depth_preview(preview, frame.depth)
    hit = np.isfinite(frame.depth)
    span = f"depth {frame.depth[hit].min():.3f} to {frame.depth[hit].max():.3f}" if hit.any() else "nothing hit"
    declared = tuple(model.cam_resolution[cam.camid]) != (1, 1)
    size = f" (declared sensor {args.sensor!r})" if args.sensor else "" if args.width or args.height else \
        " (the camera's resolution)" if declared else " (mujoco.Renderer's default: the camera declares no resolution)"
    kind = "float32, lossless" if lossless else f"16-bit, 1 count = {args.unit:g} length units, 0 = no data"
    print(f"raysensor render: camera {cam.name!r} {cam.width} x {cam.height}{size}, {hit.mean():.1%} of pixels "
          f"hit, {span}; wrote {args.output} ({kind}) and {preview}")
    return 0


def _declared(model: mujoco.MjModel, name: str, kind: str, command: str) -> Lidar | DepthCamera:
    """The sensor ``model`` declares as ``name`` (see :mod:`raysensor.mjcf`), which must be a ``kind``; its
    frame counter is the step of t = 0, as :func:`raysensor.attach` keys it."""
    declared = mjcf.declarations(model)
    if name not in declared:
        raise ValueError(f"the model has no declared sensor {name!r}; it declares {list(declared)}")
    if declared[name].kind != kind:
        raise ValueError(f"{name!r} is a {declared[name].kind}; {command} takes a {kind} sensor")
    return declared[name].make(model)


def _name_or_id(text: str) -> str | int:
    """A --camera or --site: digits are an id, as MuJoCo numbers its objects; anything else a name."""
    return int(text) if text.isdigit() else text


def _only_sensor(args: argparse.Namespace, **options: str) -> None:
    """--sensor takes its configuration from the model: refuse the options (dest="--flag") that would set it."""
    given = [flag for dest, flag in options.items() if getattr(args, dest) not in (None, False)]
    if given:
        raise ValueError(f"--sensor takes its configuration from the model; drop {', '.join(given)}")


def _filters(args: argparse.Namespace) -> dict:
    """The sensors' geomgroup and flg_static from ``--geomgroup`` and ``--no-static``."""
    geomgroup = None
    if args.geomgroup is not None:
        try:
            groups = [int(g) for g in args.geomgroup.split(",") if g.strip()]
        except ValueError:
            raise ValueError(f"--geomgroup must be comma-separated group numbers 0-5, got {args.geomgroup!r}") from None
        if not groups or any(not 0 <= g <= 5 for g in groups):
            raise ValueError(f"--geomgroup must be comma-separated group numbers 0-5, got {args.geomgroup!r}")
        geomgroup = check_geomgroup([int(g in groups) for g in range(6)])
    return dict(geomgroup=geomgroup, flg_static=not args.no_static)


class _writing:
    """Turns an OSError while writing files at ``path`` into a one-line user error."""

    def __init__(self, path: str) -> None:
        self.path = path

    def __enter__(self) -> None:
        return None

    def __exit__(self, kind, err, tb) -> bool:
        if isinstance(err, OSError):
            raise _UserError(f"cannot write {err.filename or self.path!r}: {err.strerror or err}") from None
        return False


PATTERNS = {"vlp16": patterns.vlp16, "hdl32e": patterns.hdl32e, "os1-64": lambda: patterns.os1(64),
            "os1-128": lambda: patterns.os1(128),
            **{name: functools.partial(patterns.livox, name) for name in patterns.LIVOX}}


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


def _overlay(args: argparse.Namespace) -> int:
    """``raysensor render MODEL --camera VIEW --overlay NAME [--pattern P --frames K] -o overlay.png``:
    mujoco.Renderer's image from VIEW with NAME drawn over it (:func:`raysensor.overlay.overlay`): a
    declared sensor (a lidar's points, a depth sensor's frustum), else a site (a lidar there with
    ``--pattern``), else a camera (its frustum). A lidar casts ``--frames`` successive scans."""
    from .overlay import overlay  # mujoco.Renderer: only for this command

    args.output = args.output or "overlay.png"
    model, data = _load(args.model)
    name = args.overlay
    try:
        if args.camera is None:
            raise ValueError("give --camera NAME: the camera whose view the overlay is drawn on")
        if args.frames < 1:
            raise ValueError(f"--frames must be >= 1, got {args.frames}")
        view = object_id(model, mujoco.mjtObj.mjOBJ_CAMERA, int(args.camera) if args.camera.isdigit() else args.camera,
                         "camera")
        width, height = image_size(model, view, args.width, args.height)
        if name in mjcf.declarations(model):
            sensor = mjcf.declarations(model)[name].make(model)
        elif mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name) >= 0:
            sensor = Lidar(model, name, PATTERNS[args.pattern or "vlp16"](), **_filters(args))
        elif mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, name) >= 0:
            sensor = DepthCamera(model, name, **_filters(args))
        else:
            raise ValueError(f"--overlay {name!r} is no declared sensor, site or camera of the model")
        if isinstance(sensor, Lidar):
            scans = [sensor.scan(data) for _ in range(args.frames)]
            points = np.concatenate([s.points_world.reshape(-1, 3) for s in scans])
            drawn = dict(points=points)
            what = f"{int(np.isfinite(points[:, 0]).sum())} returns of {len(scans)} scan(s) of {sensor.mount!r}"
        else:
            drawn = dict(frustum=sensor, frustum_range=args.frustum_range)
            what = f"the frustum of camera {sensor.name!r} to {args.frustum_range:g}"
        image = overlay(model, data, view, width=width, height=height, **drawn)
    except (ValueError, TypeError) as err:
        raise _UserError(str(err)) from None
    except (mujoco.FatalError, RuntimeError, ImportError) as err:  # no OpenGL context
        raise _UserError(f"mujoco.Renderer failed ({err}); headless, set MUJOCO_GL=egl") from None
    with _writing(args.output):
        save_image(args.output, image)
    print(f"raysensor render: {what} over camera {args.camera!r} ({width} x {height}); wrote {args.output}")
    return 0


def scan(args: argparse.Namespace) -> int:
    """``raysensor scan MODEL --site NAME --pattern P -o scan.ply``: one scan after mj_forward, as a PLY
    of the returns (x y z range [intensity] ring geomid) in the site frame, or with ``--frame world`` in
    the world frame; ``--intensity`` turns on the Intensity effect and writes its column. An output
    ending in ``.pcd`` is a binary PCD of :meth:`Scan.cloud` (x y z intensity ring time geomid)."""
    model, data = _load(args.model)
    try:
        if args.sensor is not None:
            _only_sensor(args, site="--site", pattern="--pattern", intensity="--intensity", geomgroup="--geomgroup",
                         no_static="--no-static")
            lidar = _declared(model, args.sensor, "lidar", "scan")
            what = f"declared sensor {args.sensor!r} ({lidar.nray} rays) on {lidar.mount!r}"
        else:
            if args.site is None:
                raise ValueError("give --site NAME, or --sensor NAME for a lidar the model declares")
            pattern = args.pattern or "vlp16"
            lidar = Lidar(model, _name_or_id(args.site), PATTERNS[pattern](),
                          effects=[Intensity()] if args.intensity else (), **_filters(args))
            what = f"{pattern} ({lidar.nray} rays) from site {args.site!r}"
    except (ValueError, TypeError) as err:
        raise _UserError(str(err)) from None
    result = lidar.scan(data)
    hit = result.hit
    points = result.points_world if args.frame == "world" else result.points
    columns = {"range": result.range[hit].astype(np.float32)}
    if result.intensity is not None:
        columns["intensity"] = result.intensity[hit].astype(np.float32)
    with _writing(args.output):
        if args.output.lower().endswith(".pcd"):
            save_pcd(args.output, result.cloud("world" if args.frame == "world" else "sensor", labels=("geomid",)))
        else:
            save_ply(args.output, points[hit], **columns, ring=result.ring[hit].astype(np.uint16),
                     geomid=result.geomid[hit].astype(np.int32))
    print(f"raysensor scan: {what}: {int(hit.sum())} returns ({hit.mean():.1%}), nearest "
          f"{np.min(result.range[hit], initial=np.inf):.3f}; wrote {args.output} "
          f"({args.frame} frame{', with intensity' if result.intensity is not None else ''})")
    return 0


def sensors(args: argparse.Namespace) -> int:
    """``raysensor sensors MODEL``: the raysensor sensors the model declares (see :mod:`raysensor.mjcf`),
    each checked as :func:`raysensor.attach` checks it; a bad declaration is an error (exit 2)."""
    model, _ = _load(args.model)
    try:
        declared = mjcf.declarations(model)
        for d in declared.values():  # built as raysensor.attach builds them, so refused alike
            d.make(model)
    except (ValueError, TypeError) as err:
        raise _UserError(str(err)) from None
    if not declared:
        print(f"raysensor sensors: {args.model} declares no raysensor sensors (a <user> sensor and a "
              f"<text name='{mjcf.PREFIX}NAME'> each)")
        return 0
    rows = [["name", "kind", "on", "rays" if any(d.kind == "lidar" for d in declared.values()) else "pixels", "dim",
             "outputs", "effects"]]
    for d in declared.values():
        where, obj = d.mount
        offset = " + offset" if "pos" in d.options or "quat" in d.options else ""
        name = mujoco.mj_id2name(model, MOUNT_KINDS[where][0], obj) or str(obj)
        rows.append([d.name, d.kind, f"{where} {name!r}{offset}", str(d.nray * d.returns), str(d.dim),
                     ",".join(d.outputs), ", ".join(map(repr, d.effects)) or "-"])
    width = [max(len(r[k]) for r in rows) for k in range(len(rows[0]))]
    print(f"raysensor sensors: {args.model} declares {len(declared)}")
    for r in rows:
        print("  " + "  ".join(c.ljust(w) for c, w in zip(r, width)).rstrip())
    return 0


def check_model(args: argparse.Namespace) -> int:
    """``raysensor check MODEL``: random rays, every camera's pixel rays (as ``render`` casts them: its
    image size, scaled down to 32 columns, and its exclusion) and every site rangefinder, cast by
    raysensor and by mj_ray, judged by :func:`raysensor.check.compare`; exit 1 on a failure."""
    if args.rays < 1:
        raise _UserError(f"--rays must be >= 1, got {args.rays}")
    if args.seed < 0:
        raise _UserError(f"--seed must be >= 0, got {args.seed}")
    model, data = _load(args.model)
    try:
        filters = _filters(args)
    except ValueError as err:
        raise _UserError(str(err)) from None
    rng = np.random.default_rng(args.seed)
    # the bounding region: geom centres (non-planes padded by their bounding radius), sites and cameras
    solid = model.geom_type != mujoco.mjtGeom.mjGEOM_PLANE
    pad = np.where(solid, model.geom_rbound, 0.0)[:, None]
    corners = np.concatenate([data.geom_xpos - pad, data.geom_xpos + pad, data.site_xpos, data.cam_xpos])
    lo, hi = corners.min(axis=0) - 0.5, corners.max(axis=0) + 0.5
    print(f"raysensor check: {args.model}")
    results = [("random rays", check(model, data, rng.uniform(lo, hi, (args.rays, 3)), rng.normal(size=(args.rays, 3)),
                                     **filters))]
    for cam in range(model.ncam):
        width, height = image_size(model, cam)
        small = min(width, 32), max(1, round(min(width, 32) * height / width))
        camera = DepthCamera(model, cam, *small, **filters)
        rot = data.cam_xmat[cam].reshape(3, 3)
        pnt = data.cam_xpos[cam] + camera.origins.reshape(-1, 3) @ rot.T
        vec = camera.directions.reshape(-1, 3) @ rot.T
        frame = camera.render(data)
        hits = RayHits(np.where(frame.geomid >= 0, frame.range, -1).ravel(), frame.geomid.ravel(),
                       frame.normal.reshape(-1, 3))
        reference = mj_ray_reference(model, data, pnt, vec, geomexclude=camera.excluded_geoms(data), **filters)
        results.append((f"camera {model.camera(cam).name or cam!r} ({small[0]}x{small[1]} pixel rays)",
                        compare(model, data, pnt, vec, hits, reference)))
    for s in range(model.nsensor):
        if (model.sensor_type[s] == mujoco.mjtSensor.mjSENS_RANGEFINDER
                and model.sensor_objtype[s] == mujoco.mjtObj.mjOBJ_SITE):
            site = int(model.sensor_objid[s])
            axis = data.site_xmat[site].reshape(3, 3)[:, 2]
            results.append((f"site rangefinder on {model.site(site).name or site!r}",
                            check(model, data, data.site_xpos[site][None], axis[None],
                                  bodyexclude=int(model.site_bodyid[site]), **filters)))
    for name, result in results:
        print(f"  {name}: {result.summary()}")
    ok = all(result.ok for _, result in results)
    print("  OK: every ray agrees with mj_ray within rounding" if ok else "  FAILED: disagreements beyond rounding")
    return 0 if ok else 1


def _add_filters(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--geomgroup", default=None, metavar="G,G,...",
                        help="cast only against geoms in these groups (0-5), e.g. 0,1,2 for what mujoco.Renderer "
                             "draws by default (default: every group)")
    parser.add_argument("--no-static", action="store_true",
                        help="skip static geoms (those welded to the world body), as mj_ray's flg_static=0")


def _init_warp() -> None:
    """Initialise Warp without its banner (stdout) or its note that CUDA is missing (stderr, printed by
    its native library); any other line it writes to stderr is passed on."""
    wp.config.log_level = wp.LOG_WARNING
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile(mode="w+b") as captured:
        os.dup2(captured.fileno(), 2)
        try:
            wp.init()
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        captured.seek(0)
        for line in captured.read().decode(errors="replace").splitlines():
            if "Could not find or load the NVIDIA CUDA driver" not in line:
                print(line, file=sys.stderr)


def _versions() -> str:
    try:
        own = importlib.metadata.version("raysensor")
    except importlib.metadata.PackageNotFoundError:
        own = "(not installed)"
    return f"raysensor {own} (mujoco {mujoco.__version__}, warp-lang {wp.config.version}, numpy {np.__version__})"


def main(argv: list[str] | None = None) -> int:
    """The ``raysensor`` command: parse ``argv`` (default ``sys.argv[1:]``), run the subcommand, return its
    exit status."""
    parser = argparse.ArgumentParser(prog="raysensor", description="Ray-cast sensors for MuJoCo models, on Warp.")
    parser.add_argument("--version", action="version", version=_versions())
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("demo", help="cast rays at a built-in scene, cross-check them against mj_ray, write pictures")
    p.add_argument("--out", default="raysensor-demo", help="directory for the files (default ./raysensor-demo)")
    p = sub.add_parser("render", help="render a depth image from a model's camera: a 16-bit PNG or a float32 .npy, "
                                      "and a preview PNG")
    p.add_argument("model", help="MJCF model file")
    p.add_argument("--camera", default=None, help="camera name (or id)")
    p.add_argument("--sensor", default=None, help="a depth sensor the model declares (instead of --camera and the "
                                                  "size and filter options)")
    p.add_argument("-W", "--width", type=int, default=None,
                   help="image width (default: the camera's resolution, or 320 x 240 where it declares none; one "
                        "side alone keeps the aspect ratio)")
    p.add_argument("-H", "--height", type=int, default=None, help="image height (default: as for --width)")
    p.add_argument("-o", "--output", default=None,
                   help="depth file: .png (16-bit) or .npy (float32, lossless) (default depth.png; with --overlay a "
                        "PNG, default overlay.png)")
    p.add_argument("--overlay", default=None, metavar="NAME",
                   help="draw NAME over mujoco.Renderer's image from --camera instead: a declared sensor, a site (a "
                        "lidar with --pattern) or a camera (its frustum); headless, set MUJOCO_GL=egl")
    p.add_argument("--pattern", default=None, choices=sorted(PATTERNS), help="--overlay's lidar preset (default vlp16)")
    p.add_argument("--frames", type=int, default=1, help="--overlay's lidar scans drawn together (default 1)")
    p.add_argument("--frustum-range", type=float, default=1.0, help="--overlay's frustum depth in metres (default 1)")
    p.add_argument("--unit", type=float, default=0.001,
                   help="the PNG's length units per count (default 0.001: millimetres for a model in metres)")
    _add_filters(p)
    p = sub.add_parser("scan", help="scan a model from a site with a lidar preset and write a PLY or PCD point cloud")
    p.add_argument("model", help="MJCF model file")
    p.add_argument("--site", default=None, help="site name the lidar sits on")
    p.add_argument("--sensor", default=None, help="a lidar the model declares (instead of --site, --pattern, "
                                                  "--intensity and the filters)")
    p.add_argument("--pattern", default=None, choices=sorted(PATTERNS), help="scan pattern preset (default vlp16)")
    p.add_argument("--frame", default="site", choices=["site", "world"], help="frame of the points (default site)")
    p.add_argument("--intensity", action="store_true", help="turn on the Intensity effect and write its column")
    p.add_argument("-o", "--output", default="scan.ply",
                   help="point cloud to write: .ply, or .pcd (binary PCD with ring and time) (default scan.ply)")
    _add_filters(p)
    p = sub.add_parser("check", help="cross-check raysensor against mj_ray on a model; exit 1 on a disagreement")
    p.add_argument("model", help="MJCF model file")
    p.add_argument("--rays", type=int, default=10000, help="random rays (default 10000)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    _add_filters(p)
    p = sub.add_parser("sensors", help="list the raysensor sensors a model declares, checking each")
    p.add_argument("model", help="MJCF model file")
    bench.add_parser(sub)
    args = parser.parse_args(argv)
    _init_warp()
    commands = {"demo": demo, "render": render, "scan": scan, "check": check_model, "sensors": sensors, "bench": _bench}
    with warnings.catch_warnings():
        warnings.simplefilter("default")

        def one_line(message, category, filename, lineno, file=None, line=None) -> None:
            print(f"raysensor {args.command}: warning: {message}", file=sys.stderr)

        warnings.showwarning = one_line
        try:
            return commands[args.command](args)
        except _UserError as err:
            print(f"raysensor {args.command}: error: {err}", file=sys.stderr)
            return 2
        except MemoryError:
            print(f"raysensor {args.command}: error: out of memory (ask for fewer pixels or rays)", file=sys.stderr)
            return 2


def _bench(args: argparse.Namespace) -> int:
    if getattr(args, "repeat", None) is not None and args.repeat < 1:
        raise _UserError(f"--repeat must be >= 1, got {args.repeat}")
    return bench.run(args)


if __name__ == "__main__":
    sys.exit(main())
