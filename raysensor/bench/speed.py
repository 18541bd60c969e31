"""``raysensor bench speed``: Mrays/s of the sensors against mj_multiRay (and Open3D, MuJoCo's camera
rangefinder) on sphere scenes, then the robot table; ``--model`` and ``--mesh`` pick other tables."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import mujoco
import numpy as np

from ..sensors.camera import DepthCamera
from ..sensors.rays import world_pixel_rays as pixel_rays
from .common import format_table, geom_tests_per_ray, multiray, rates, round_times
from .meshes import mesh_table, terrain_line
from .models import spheres_model, spheres_xml
from .robots import RobotScene, robot_scenes, robot_table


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


def camera_rangefinder_model(nsphere: int, width: int, height: int) -> mujoco.MjModel:
    """:func:`~raysensor.bench.models.spheres_model` with MuJoCo's own rangefinder on its camera: one ray per
    pixel of a ``width`` x ``height`` image (distances only), computed by ``mj_sensorPos``."""
    spec = mujoco.MjSpec.from_string(spheres_xml(nsphere))
    spec.camera("cam").resolution = [width, height]
    spec.add_sensor(name="depth", type=mujoco.mjtSensor.mjSENS_RANGEFINDER, objtype=mujoco.mjtObj.mjOBJ_CAMERA,
                    objname="cam", intprm=[1, 0, 0])  # 1: distance
    return spec.compile()


def speed(args: argparse.Namespace) -> int:
    """Mrays/s of the public sensors (``DepthCamera.render``, ``Lidar.scan``) against mj_multiRay on the
    same rays, alternating in one process; best / median of the rounds. Sphere scenes, then robot
    scenes (capsules, a height field, meshes; meshes also against Warp's ``mesh_query_ray``); with
    ``--model FILE`` only that model's camera."""
    from ..sensors.lidar import Lidar
    from ..sensors.patterns import spinning

    repeat = 3 if args.quick else args.repeat
    counts = (10, 100) if args.quick else (10, 100, 1000)
    width, height = (160, 120) if args.quick else (640, 480)
    if args.mesh:
        mesh_table(args.mesh, width, height, repeat, args.mesh_groups)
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
        rows.append([str(n), rates(len(vec), times["raysensor"]), rates(len(vec), times["mj_multiRay"]),
                     f"{ratio:.1f}x", f"{geom_tests_per_ray(model, data, pnt, vec, width):.2f}", f"{same:.4%}",
                     rates(len(vec), times["rangefinder"]),
                     *([rates(len(vec), times["Open3D"])] if open3d is not None else [])])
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
          f"{rates(nworld * side * side, times['batch'])} Mrays/s (best / median)")
    print()
    robot_table(robot_scenes(args.quick), width, height, repeat)
    terrain_line(width, height, repeat)
    if not have_open3d:
        print("\nOpen3D is not installed: its column is left out (pip install open3d-cpu to add it).")
    print("Mitsuba and MuJoCo Warp are not run by this benchmark.")
    return 0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``raysensor bench speed``."""
    parser.add_argument("--repeat", type=int, default=7, help="rounds (default 7)")
    parser.add_argument("--quick", action="store_true", help="a tiny run: 160x120, 10 and 100 spheres, small robot scenes")
    parser.add_argument("--model", metavar="FILE", help="benchmark only this MJCF model's camera (a 640x480 DepthCamera "
                                                        "against mj_multiRay; meshes also against Warp's mesh_query_ray)")
    parser.add_argument("--camera", metavar="NAME", help="with --model: the camera, a name or id (default the model's first)")
    parser.add_argument("--mesh", metavar="FILE", action="append", help="a real mesh model (repeatable): a camera that sees "
                                                                         "its meshes, against Embree, mujoco.Renderer and mj_multiRay")
    parser.add_argument("--mesh-groups", metavar="G,G", type=_groups, default=(0, 1, 2),
                        help="with --mesh: the geom groups to cast and frame (default 0,1,2)")


def _groups(text: str) -> tuple[int, ...]:
    """``--mesh-groups``: comma-separated geom groups 0-5."""
    try:
        groups = tuple(int(g) for g in text.split(","))
    except ValueError:
        groups = ()
    if not groups or not all(0 <= g <= 5 for g in groups):
        raise argparse.ArgumentTypeError(f"expected comma-separated geom groups 0-5, got {text!r}")
    return groups


def _speed_of_file(args: argparse.Namespace, repeat: int, width: int, height: int) -> int:
    """``bench speed --model FILE [--camera NAME]``: the robot table's row for the user's model."""
    from ..checks import object_id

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
    robot_table([RobotScene(f"{Path(args.model).name} ({name})", model, camid)], width, height, repeat)
    return 0
