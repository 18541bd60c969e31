"""The robot table of ``raysensor bench speed``: a camera on capsule, height-field and mesh robots
against mj_multiRay and, where every geom is a mesh or a plane, Warp's own ``mesh_query_ray``."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np
import warp as wp

from ..sensors.camera import DepthCamera
from ..sensors.rays import world_pixel_rays as pixel_rays
from ..check import without_geoms
from .common import format_table, geom_tests_per_ray, multiray, rates, round_times
from .models import capsule_robots_model, mesh_robots_model, terrain_model


PEER_RUN = 32  # rays per Warp thread in the peer: a run of consecutive pixels, as raysensor's tiles


@wp.kernel
def _warp_mesh_rays(mesh: wp.uint64, pnt: wp.vec3, vec: wp.array(dtype=wp.vec3), dist: wp.array(dtype=wp.float32),
                    face: wp.array(dtype=wp.int32), normal: wp.array(dtype=wp.vec3), start: int):
    """The Warp peer: each thread casts a run of PEER_RUN rays, each the nearest hit of one BVH
    (distance, face, face normal; -1, -1, zeros on a miss)."""
    first = (wp.tid() + start) * PEER_RUN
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
    from ..kernels.assets import mesh_triangles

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
    from ..kernels.launch import launch_sliced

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


def robot_scenes(quick: bool) -> list[RobotScene]:
    """The robot table's scenes: capsule robots, height-field terrain, mesh robots (smaller with ``quick``)."""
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


def robot_table(scenes: list[RobotScene], width: int, height: int, repeat: int) -> None:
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
        cells = [sc.name, describe(model), rates(len(vec), times["raysensor"])]
        if peer is not None:
            same = np.mean(frame.geomid.ravel() == peer_geomid)
            cells += [rates(len(vec), times["mj_multiRay"]), f"{times['mj_multiRay'].min() / times['raysensor'].min():.1f}x",
                      f"{geom_tests_per_ray(model, data, pnt[0], vec, width):.2f}", f"{same:.4%}"]
        else:
            cells += ["-"] * 4
            notes.append(f"{sc.name}: an orthographic camera (one origin per pixel): no mj_multiRay column")
        if warp1 is not None:
            many = times[f"Warp, {threads} threads"]
            warp1[0]()
            agree = np.mean(warp1[1]() == frame.geomid.ravel())
            cells += [rates(len(vec), times["Warp, 1 thread"]), rates(len(vec), many),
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
