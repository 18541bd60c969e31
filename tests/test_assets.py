"""Triangle sets: meshes and height fields as Warp BVHs, watertight at every vertex and edge."""

import mujoco
import numpy as np
import pytest
import warp as wp

import raysensor as rs
from raysensor import assets
from raysensor.check import compare, mj_ray_reference


def _ico_model():
    t = (1 + 5**0.5) / 2
    v = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t], [0, -1, -t], [0, 1, -t],
                  [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]], float)
    xml = f"""<mujoco><asset><mesh name="ico" vertex="{' '.join(map(str, v.ravel()))}"/></asset>
      <worldbody><body pos="0.3 -0.2 0.1" euler="17 29 41"><geom type="mesh" mesh="ico"/></body></worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def _entering(model, data, pnt, vec):
    """Rays that pass through the convex mesh's interior just past the vertex they are aimed at (not
    those that only touch the hull there)."""
    vert = model.mesh_vert[:model.mesh_vertnum[0]].astype(np.float64)
    face = model.mesh_face[:model.mesh_facenum[0]]
    a, b, c = (vert[face[:, k]] for k in range(3))
    normal = np.cross(b - a, c - a)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    normal *= np.sign(np.einsum("fi,fi->f", normal, a - vert.mean(axis=0)))[:, None]  # outward
    R = data.geom_xmat[0].reshape(3, 3)
    past = (pnt + vec * (1 + 1e-3) - data.geom_xpos[0]) @ R  # a little past the vertex, local frame
    return np.all(np.einsum("fi,nfi->nf", normal, past[:, None] - a[None]) < -1e-6, axis=1)


def _vertex_rays(model, data, n=4000, seed=0):
    """Rays from all around, each aimed exactly at a vertex of the mesh (world frame)."""
    rng = np.random.default_rng(seed)
    vert = model.mesh_vert[:model.mesh_vertnum[0]].astype(np.float64)
    R = data.geom_xmat[0].reshape(3, 3)
    target = data.geom_xpos[0] + vert[rng.integers(0, len(vert), n)] @ R.T
    outward = target - data.geom_xpos[0]
    pnt = target + (outward / np.linalg.norm(outward, axis=1, keepdims=True) + rng.normal(size=(n, 3)) * 0.5) * 5
    return pnt, target - pnt


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_rays_through_vertices_hit_as_mj_ray(precision):
    """Every ray through a vertex of a convex mesh from outside enters it: none slips through the
    BVH (Warp's own slab test can cull a vertex at a leaf box's corner)."""
    model, data = _ico_model()
    pnt, vec = _vertex_rays(model, data)
    hits = rs.ray(model, data, pnt, vec, precision=precision)
    ref = mj_ray_reference(model, data, pnt, vec)
    cmp = compare(model, data, pnt, vec, hits, ref, precision)
    assert cmp.ok, cmp.summary()
    entering = _entering(model, data, pnt, vec)
    assert entering.mean() > 0.3 and np.all(hits.geomid[entering] == 0) and np.all(ref.geomid[entering] == 0)


def test_the_ray_warp_culls_at_a_vertex_hits():
    """A ray (float32, in the mesh's frame) through a vertex of the walker scene's head mesh, where a
    wp.Mesh of the exact vertices culls the leaf holding the vertex's triangles and reports the far
    side: Warp's slab test rounds. The grown boxes find the near face, as mj_ray does."""
    from geom_scenes import walker_scene

    model, _ = walker_scene(2)
    mesh = int(model.geom_dataid[3])
    vert, face = assets.mesh_triangles(model, mesh)
    start = wp.vec3f(*(float.fromhex(x) for x in ("0x1.0510440000000p+2", "-0x1.81f2420000000p+1",
                                                    "-0x1.65c0da0000000p+1")))
    direction = wp.vec3f(*(float.fromhex(x) for x in ("-0x1.87320c0000000p-1", "0x1.c9d6f80000000p-2",
                                                        "0x1.dc426e0000000p-2")))

    @wp.kernel
    def query(mesh_id: wp.uint64, start: wp.vec3f, direction: wp.vec3f, t: wp.array(dtype=wp.float32)):
        q = wp.mesh_query_ray(mesh_id, start, direction, 1e30)
        t[0] = wp.where(q.result, q.t, -1.0)

    def first_hit(m):
        t = wp.zeros(1, dtype=wp.float32)
        wp.launch(query, 1, inputs=[m.id, start, direction, t])
        return float(t.numpy()[0])

    device = wp.get_device("cpu")
    plain = wp.Mesh(wp.array(vert, dtype=wp.vec3f, device=device), wp.array(face.reshape(-1), dtype=wp.int32,
                                                                            device=device))
    near = first_hit(assets._watertight_mesh(vert, face, device))
    assert near == pytest.approx(4.9343405, rel=1e-6)  # the face mj_ray hits at that vertex
    assert first_hit(plain) > near + 1  # Warp's own BVH: the far side (if this fails, Warp got robust)


def test_mesh_clipped_by_a_shrunk_geom_size():
    """mj_ray tests a mesh against the box of half-sizes geom_size first: shrunk at run time, it cuts
    the mesh, and raysensor cuts it the same way (with the test compiled in only then)."""
    model, data = _ico_model()
    rng = np.random.default_rng(3)
    pnt = data.geom_xpos[0] + rng.normal(size=(3000, 3)) * 4
    vec = data.geom_xpos[0] + rng.normal(size=(3000, 3)) * 1.2 - pnt
    scene = rs.Scene(model)
    for scale in (1.0, 0.5):
        model.geom_size[0] = model.mesh_vert[:model.mesh_vertnum[0]].max(axis=0) * scale
        scene.update(data)
        hits = scene.cast(pnt, vec)
        ref = mj_ray_reference(model, data, pnt, vec)
        cmp = compare(model, data, pnt, vec, hits, ref)
        assert cmp.ok, cmp.summary()
        assert scene._poses.clipped == (scale < 1)
    assert (ref.geomid >= 0).mean() > 0.2
