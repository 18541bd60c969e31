"""Real mesh models (``raysensor bench speed --mesh FILE``): a depth image against Embree (Open3D),
mujoco.Renderer and mj_multiRay, and the per-frame cost of a lidar on the moving robot."""

from __future__ import annotations

import time
from pathlib import Path

import mujoco
import numpy as np

from ..kernels.assets import hfield_triangles, mesh_triangles
from ..sensors.camera import DepthCamera
from ..sensors.rays import world_pixel_rays as pixel_rays
from .common import format_table, multiray, round_times


def framing_camera(path: str, fovy: float = 45.0, groups: tuple[int, ...] = (0, 1, 2)) -> mujoco.MjModel:
    """The model at ``path`` with a camera ``raysensor_bench`` added to the world body, from the
    front-right and above, that sees the sphere around the box of every vertex of the mesh geoms in
    ``groups``; every geom but the meshes and planes in those groups made invisible, so that each peer
    casts the same triangles."""
    spec = mujoco.MjSpec.from_file(path)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    meshes = (model.geom_type == mujoco.mjtGeom.mjGEOM_MESH) & np.isin(model.geom_group, groups)
    if not meshes.any():
        raise ValueError(f"{path!r} has no mesh geom in groups {list(groups)}")
    points = np.concatenate([data.geom_xpos[g] + mesh_triangles(model, int(model.geom_dataid[g]))[0]
                             @ data.geom_xmat[g].reshape(3, 3).T for g in np.flatnonzero(meshes)])
    lo, hi = points.min(axis=0), points.max(axis=0)
    back = np.array([1.0, -0.6, 0.5]) / np.linalg.norm([1.0, -0.6, 0.5])
    right = np.cross([0.0, 0.0, 1.0], back)
    right /= np.linalg.norm(right)
    pos = (lo + hi) / 2 + back * np.linalg.norm(hi - lo) / 2 / np.sin(np.radians(fovy / 2))
    spec.worldbody.add_camera(name="raysensor_bench", pos=pos, xyaxes=[*right, *np.cross(back, right)], fovy=fovy)
    model = spec.compile()
    keep = np.isin(model.geom_type, [mujoco.mjtGeom.mjGEOM_MESH, mujoco.mjtGeom.mjGEOM_PLANE]) & np.isin(model.geom_group, groups)
    model.geom_rgba[~keep, 3] = 0
    model.geom_matid[~keep] = -1
    return model


def _open3d_triangles(model: mujoco.MjModel, data: mujoco.MjData, pnt: np.ndarray, vec: np.ndarray):
    """Open3D's Embree RaycastingScene over the visible meshes', height fields' (their top surface, each
    cell split as mj_ray splits it) and planes' triangles in the world frame (as posed by ``data``; a
    plane as a 2 km square): cast(), or None without Open3D."""
    try:
        import open3d as o3d
    except ImportError:
        return None
    from ..scene import geom_mask

    verts, faces, n = [], [], 0
    for g in np.flatnonzero(geom_mask(model)):
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH:
            v, f = mesh_triangles(model, int(model.geom_dataid[g]))
        elif model.geom_type[g] == mujoco.mjtGeom.mjGEOM_HFIELD:
            v, f = _hfield_triangles(model, int(model.geom_dataid[g]))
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


def _hfield_triangles(model: mujoco.MjModel, hfield: int) -> tuple[np.ndarray, np.ndarray]:
    """(vertices, faces) of a height field's top surface in its geom's frame, two triangles a cell."""
    nrow, ncol = int(model.hfield_nrow[hfield]), int(model.hfield_ncol[hfield])
    adr = model.hfield_adr[hfield]
    return hfield_triangles(model.hfield_data[adr:adr + nrow * ncol].reshape(nrow, ncol), model.hfield_size[hfield])


def terrain_line(width: int, height: int, repeat: int) -> None:
    """The height-field terrain of the robot table alone (its walkers and rocks made invisible): a
    depth image by raysensor against mj_multiRay and Embree (Open3D) on the field's triangles."""
    import os

    from .models import terrain_model

    model = terrain_model()
    keep = model.geom_type == mujoco.mjtGeom.mjGEOM_HFIELD
    model.geom_rgba[~keep, 3] = 0
    model.geom_matid[~keep] = -1
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    cam = DepthCamera(model, "cam", width, height)
    pnt, vec = pixel_rays(model, data, "cam", width, height)
    times = round_times({"raysensor": lambda: cam.render(data), "mj_multiRay": multiray(model, data, pnt[0], vec)[0]},
                        repeat)
    embree = _open3d_triangles(model, data, pnt[0], vec)
    if embree is not None:  # in rounds of its own: its worker threads keep spinning after a cast
        times["Embree"] = round_times({"Embree": embree}, repeat)["Embree"]
    mrays = {k: len(vec) / v.min() / 1e6 for k, v in times.items()}
    rows = [[k, f"{v:.1f}", f"{mrays['raysensor'] / v:.2f}x"] for k, v in mrays.items()]
    print()
    print(f"Height-field terrain alone ({int(model.hfield_nrow[0])} x {int(model.hfield_ncol[0])} samples, walkers and "
          f"rocks made invisible), {width}x{height} camera, raysensor on {os.cpu_count() or 1} threads; Mrays/s, best "
          f"of {repeat} rounds (Embree on the field's top triangles, in rounds of its own)")
    print(format_table(["caster", "Mrays/s", "raysensor / it"], rows))


_renderer_failed: list[str] = []  # why mujoco.Renderer failed in this process: a second try aborts it


def _renderer_depth(model: mujoco.MjModel, data: mujoco.MjData, width: int, height: int, groups: tuple[int, ...]):
    """mujoco.Renderer's depth image from the camera raysensor_bench (sites, tendons and skins off):
    (render(), None) or (None, why not)."""
    if _renderer_failed:  # (libc++'s guard against recursive static initialisation ends the process)
        return None, _renderer_failed[0]
    try:
        renderer = mujoco.Renderer(model, height, width)
    except Exception as err:  # no OpenGL here: EGL missing, MUJOCO_GL unset, no offscreen buffer
        _renderer_failed.append(f"{type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''}")
        return None, _renderer_failed[0]
    renderer.enable_depth_rendering()
    option = mujoco.MjvOption()
    option.sitegroup[:] = 0
    option.geomgroup[:] = [g in groups for g in range(6)]
    option.flags[mujoco.mjtVisFlag.mjVIS_SKIN] = 0
    option.flags[mujoco.mjtVisFlag.mjVIS_TENDON] = 0

    def render() -> np.ndarray:
        renderer.update_scene(data, "raysensor_bench", option)
        return renderer.render()

    return render, None


def mesh_table(paths: list[str], width: int, height: int, repeat: int, groups: tuple[int, ...] = (0, 1, 2)) -> None:
    """Real mesh models (``bench speed --mesh FILE``): a depth image from a camera that sees every mesh,
    raysensor on every core and on one, against MuJoCo's renderer and mj_multiRay, alternating in one
    process, and Embree (Open3D) on the same triangles in rounds of its own (its worker threads keep
    spinning after a cast, which would slow the next caster). Optional peers missing here get a note."""
    import os

    threads = os.cpu_count() or 1
    print(f"Real mesh models: float32, {width}x{height} depth image from a camera that sees every mesh (meshes and "
          f"planes in groups {','.join(map(str, groups))}, the rest made invisible); ms best of {repeat} alternating rounds")
    rows, notes = [], []
    for path in paths:
        model = framing_camera(path, groups=groups)
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        cam = DepthCamera(model, "raysensor_bench", width, height, geomgroup=[int(g in groups) for g in range(6)],
                          bodyexclude=-1)
        pnt, vec = pixel_rays(model, data, "raysensor_bench", width, height)
        fns = {f"raysensor, {threads} threads": lambda: cam.render(data),
               "raysensor, 1 thread": lambda: cam.render(data, threads=1)}
        embree = _open3d_triangles(model, data, pnt[0], vec)  # before the renderer: Open3D aborts after a failed one
        render, why = _renderer_depth(model, data, width, height, groups)
        if render is not None:
            fns["mujoco.Renderer depth"] = render
        elif why not in notes:
            notes.append(f"mujoco.Renderer left out ({why}); MUJOCO_GL=egl runs it headless")
        fns["mj_multiRay"] = multiray(model, data, pnt[0], vec)[0]
        times = {k: v.min() * 1e3 for k, v in round_times(fns, repeat).items()}
        if embree is not None:  # in rounds of its own: its worker threads keep spinning after a cast
            times["Embree (Open3D)"] = round_times({"Embree": embree}, repeat)["Embree"].min() * 1e3
            fns["Embree (Open3D)"] = embree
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
    _moving_table(paths, repeat, groups)


def _moving_table(paths: list[str], repeat: int, groups: tuple[int, ...]) -> None:
    """Per-frame cost on a moving robot: Lidar.scan (its pose update included) from the framing camera
    of a 360-ray ring and of a 32 x 1250 (40k-ray) pattern, in rounds: the robot moved (every joint a
    little, then mj_kinematics, untimed) and scanned, then scanned again still."""
    from ..sensors.lidar import Lidar
    from ..sensors.patterns import spinning

    print(f"\nPer frame on a moving robot: Lidar.scan from the same camera, pose update included, the same geoms; "
          f"microseconds, median of {repeat * 10} rounds, each moving the robot, scanning, then scanning again still")
    rows = []
    for path in paths:
        model = framing_camera(path, groups=groups)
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
            times = {False: [], True: []}
            for _ in range(repeat * 10 + 3):  # in turn, so that both see the same load on a shared machine
                data.qpos[:] = qpos0 + rng.normal(scale=1e-3, size=model.nq)
                mujoco.mj_kinematics(model, data)
                for moving in (True, False):  # moved since the last scan, then the same scan again
                    start = time.perf_counter()
                    lidar.scan(data)
                    times[moving].append(time.perf_counter() - start)
            cells += [f"{np.median(times[moving][3:]) * 1e6:.0f}" for moving in (False, True)]
            data.qpos[:] = qpos0
            mujoco.mj_kinematics(model, data)
        cells.insert(3, f"{float(cells[2]) / float(cells[1]):.2f}x")
        rows.append(cells)
    print(format_table(["model", "360 rays, still", "360 rays, moving", "moving / still", "40k rays, still",
                        "40k rays, moving"], rows))
