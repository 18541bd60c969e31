"""Triangle sets: meshes and height fields as Warp BVHs, watertight at every vertex and edge."""

import mujoco
import numpy as np
import pytest
import warp as wp

import raysensor as rs
from raysensor.kernels import assets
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


def _first_hits(model, mesh: int, start, direction, precision: str) -> tuple[float, float]:
    """The nearest hit of one ray (in the mesh's frame) by a triangle set's BVH: walked by one ray
    (with mj_ray's geom_size box test), and by a whole tile of lanes holding that ray."""
    from raysensor.kernels.bvh import triangles_tile
    from raysensor.kernels.geoms import ray_mesh as one_ray
    from raysensor.kernels.types import GEOM_MESH, TILE_COLS, TILE_ROWS_CPU

    TILE = TILE_COLS * TILE_ROWS_CPU
    tile = triangles_tile(TILE)

    scalar = wp.float64 if precision == "float64" else wp.float32
    vec3, mat33, Assets = wp.types.vector(3, scalar), wp.types.matrix((3, 3), scalar), assets.assets_struct(scalar)
    sets = assets.TriangleSets(model, Assets, scalar, wp.get_device("cpu"))
    geom = int(np.flatnonzero((model.geom_type == GEOM_MESH) & (model.geom_dataid == mesh))[0])
    slot = sets.slots([geom])[0]
    lanes = wp.types.vector(TILE, scalar)

    @wp.kernel(module="unique", enable_backward=False)
    def query(o: vec3, u: vec3, size: vec3, slot: int, a: Assets, t: wp.array(dtype=scalar)):
        rot = mat33(scalar(1.0), scalar(0.0), scalar(0.0), scalar(0.0), scalar(1.0), scalar(0.0), scalar(0.0),
                       scalar(0.0), scalar(1.0))
        d, face = one_ray(o, u, scalar(1.0), scalar(wp.inf), vec3(), rot, size, slot, a)
        t[0] = d
        inf = lanes()
        for l in range(TILE):
            inf[l] = scalar(wp.inf)
        ts, faces = tile(lanes(o[0]), lanes(o[1]), lanes(o[2]), lanes(u[0]), lanes(u[1]), lanes(u[2]), inf, slot, a)
        t[1] = ts[TILE - 1]

    t = wp.zeros(2, dtype=scalar)
    wp.launch(query, 1, inputs=[vec3(*start), vec3(*direction), vec3(*model.geom_size[geom]), slot, sets.assets(), t])
    return tuple(float(x) for x in t.numpy())


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_a_ray_through_a_vertex_on_a_box_corner_hits_the_near_face(precision):
    """A ray (in the mesh's frame) through a vertex of the walker scene's head mesh, where a BVH of
    boxes not grown (Warp's own wp.Mesh, as raysensor used before) culls the leaf holding the vertex's
    triangles and reports the far side. Both traversals find the near face, as mj_ray does."""
    from geom_scenes import walker_scene

    model, _ = walker_scene(2)
    start = [float.fromhex(x) for x in ("0x1.0510440000000p+2", "-0x1.81f2420000000p+1", "-0x1.65c0da0000000p+1")]
    direction = [float.fromhex(x) for x in ("-0x1.87320c0000000p-1", "0x1.c9d6f80000000p-2", "0x1.dc426e0000000p-2")]
    for t in _first_hits(model, int(model.geom_dataid[3]), start, direction, precision):
        assert t == pytest.approx(4.9343405, rel=1e-6)  # the face mj_ray hits at that vertex


def _open_cap() -> tuple[mujoco.MjModel, mujoco.MjData]:
    """An open mesh: a square pyramid without its base (its four base edges each on one face only),
    on a turned free body."""
    xml = """<mujoco><asset><mesh name="cap" inertia="shell" vertex="0 0 0  1 0 0  1 1 0  0 1 0  0.5 0.5 0.3"
      face="0 1 4  1 2 4  2 3 4  3 0 4"/></asset>
      <worldbody><body pos="0.2 0.1 0.3" euler="10 20 30"><freejoint/><geom type="mesh" mesh="cap"/></body>
      </worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def test_float64_hits_just_inside_an_open_edge_far_away():
    """dm_control's Jaco hand has open meshes; mj_ray hit its link_6_insert 2.5e-9 m inside a
    boundary edge from 7 m away, where float32 cannot resolve the edge, and raysensor's float64 missed
    too (a float32 BVH chose its faces). Rays 1e-9 m inside each open edge, from 7 m: float64 hits as
    mj_ray does; in float32 either answer is rounding, and check() says so."""
    model, data = _open_cap()
    vert = model.mesh_vert[:model.mesh_vertnum[0]].astype(np.float64)
    face = model.mesh_face[:model.mesh_facenum[0]]
    rng = np.random.default_rng(5)
    inside = []
    for a, b, apex in face:  # along the base edge (a, b) of each face, 1e-9 m towards its apex
        on = vert[a] + rng.uniform(0.05, 0.95, (100, 1)) * (vert[b] - vert[a])
        inside.append(on + (vert[apex] - on) / np.linalg.norm(vert[apex] - on, axis=1, keepdims=True) * 1e-9)
    R = data.geom_xmat[0].reshape(3, 3)
    target = data.geom_xpos[0] + np.concatenate(inside) @ R.T
    outward = target - data.geom_xpos[0]
    pnt = target + (outward / np.linalg.norm(outward, axis=1, keepdims=True) + rng.normal(size=target.shape) * 0.3) * 7
    ref = mj_ray_reference(model, data, pnt, target - pnt)
    assert np.all(ref.geomid == 0)
    hits = rs.ray(model, data, pnt, target - pnt, precision="float64")
    np.testing.assert_array_equal(hits.geomid, ref.geomid)
    np.testing.assert_allclose(hits.dist, ref.dist, rtol=1e-12)
    # float32 slips through some of these edges to the cap's far side: rounding there, and in float64
    # (whose face is now found in float64) a wrong answer
    hits32 = rs.ray(model, data, pnt, target - pnt)
    assert compare(model, data, pnt, target - pnt, hits32, ref, "float32").ok
    slipped = np.flatnonzero(np.abs(hits32.dist - ref.dist) > 1e-3 * ref.dist)
    assert len(slipped) > 0
    far = rs.RayHits(*(np.asarray(a[slipped], dtype=np.float64 if a.dtype.kind == "f" else a.dtype) for a in hits32))
    cmp = compare(model, data, pnt[slipped], (target - pnt)[slipped], far,
                  rs.RayHits(*(a[slipped] for a in ref)), "float64")
    assert not cmp.ok


def test_mesh_clipped_by_a_shrunk_geom_size():
    """mj_ray tests a mesh against the box of half-sizes geom_size first: shrunk at run time, it cuts
    the mesh, and raysensor cuts it the same way."""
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
    assert (ref.geomid >= 0).mean() > 0.1


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_height_field_raised_past_its_top_as_mj_ray(precision):
    """Samples above 1 raise triangles past the field's top (size[2]); mj_ray then hits them only in
    the cells under the ray's segment inside the top box (dm_control's Escape terrain has such
    samples). Rays from all around at a spike above the top agree with mj_ray."""
    xml = """<mujoco><asset><hfield name="h" nrow="5" ncol="5" size="1 1 0.5 0.1"/></asset>
      <worldbody><geom type="hfield" hfield="h" euler="5 -8 20"/></worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    model.hfield_data[:] = 0.2
    model.hfield_data[12] = 1.6  # the centre sample at 0.8 m, above the top at 0.5 m
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    rng = np.random.default_rng(0)
    pnt = rng.uniform([-2, -2, -0.5], [2, 2, 1.5], (5000, 3))
    vec = rng.uniform([-0.5, -0.5, 0.3], [0.5, 0.5, 0.9], (5000, 3)) - pnt
    ref = mj_ray_reference(model, data, pnt, vec)
    cmp = compare(model, data, pnt, vec, rs.ray(model, data, pnt, vec, precision=precision), ref, precision)
    assert cmp.ok, cmp.summary()
    spike = ref.geomid == 0
    assert spike.mean() > 0.5


def test_height_field_edited_past_its_top_and_back_as_mj_ray():
    """A field whose samples lie in [0, 1] is cast by its BVH (first built by surface-area splits); one
    raised past its top at run time is swept instead (so that only the cells mj_ray tests are tested),
    and lowered again, by its BVH again (rebuilt as a grid tree): each state as mj_ray casts it."""
    xml = """<mujoco><asset><hfield name="h" nrow="12" ncol="10" size="1 1.2 0.5 0.1"/></asset>
      <worldbody><geom type="hfield" hfield="h" euler="5 -8 20"/></worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    model.hfield_data[:] = np.random.default_rng(0).uniform(0, 1, 120)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    rng = np.random.default_rng(1)
    pnt = rng.uniform([-2, -2, -0.5], [2, 2, 1.5], (4000, 3))
    vec = rng.uniform([-0.8, -0.8, 0.0], [0.8, 0.8, 0.6], (4000, 3)) - pnt
    scene = rs.Scene(model)
    for spike, swept in ((None, 0), (1.6, 1), (0.3, 0)):
        if spike is not None:
            model.hfield_data[55] = spike
        scene.update(data)
        hits = scene.cast(pnt, vec)
        assert scene.geometry.sets.assets().hfield_swept.numpy()[0] == swept
        ref = mj_ray_reference(model, data, pnt, vec)
        cmp = compare(model, data, pnt, vec, hits, ref)
        assert cmp.ok, cmp.summary()
        assert (ref.geomid == 0).mean() > 0.3


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_height_field_from_inside_its_solid_as_mj_ray(precision):
    """Origins under a field's surface (in its top box) and in its base box, rays every way: they
    leave through the triangles from below, the sides and the base, which the tile walk tests only
    for the lanes that may meet them nearer than their triangle (kernels.geoms.hfield_walls_near)."""
    xml = """<mujoco><asset><hfield name="h" nrow="10" ncol="13" size="1.5 1 0.6 0.2"/></asset>
      <worldbody><geom type="hfield" hfield="h" pos="0.3 -0.2 0.1" euler="4 -6 30"/></worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    samples = np.random.default_rng(0).uniform(0.3, 1, (10, 13))
    model.hfield_data[:] = samples.ravel()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    rng = np.random.default_rng(1)
    n = 3000
    local = rng.uniform([-1.45, -0.95, -0.19], [1.45, 0.95, 0.0], (n, 3))
    local[: n // 2, 2] = rng.uniform(0, 0.3 * 0.6, n // 2)  # in the top box, under every sample
    vec_local = rng.normal(size=(n, 3))
    R = data.geom_xmat[0].reshape(3, 3)
    pnt, vec = data.geom_xpos[0] + local @ R.T, vec_local @ R.T
    ref = mj_ray_reference(model, data, pnt, vec)
    cmp = compare(model, data, pnt, vec, rs.ray(model, data, pnt, vec, precision=precision), ref, precision)
    assert cmp.ok, cmp.summary()
    assert (ref.geomid == 0).all()  # from inside, every ray leaves through the field


def _meshes_model(n: int, seed: int = 0) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """n small non-convex meshes (a notched box each) at random poses, vertices not exact in float32."""
    rng = np.random.default_rng(seed)
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1],
                  [0.5, 0.5, 1.3]]) * 0.1 + 0.0123
    f = "0 2 1 0 3 2 0 1 5 0 5 4 1 2 6 1 6 5 2 3 7 2 7 6 3 0 4 3 4 7 4 5 8 5 6 8 6 7 8 7 4 8"
    bodies = "".join(f'<body pos="{x} {y} {z}" euler="{a} {b} {c}"><geom type="mesh" mesh="m"/></body>'
                     for x, y, z, a, b, c in np.column_stack([rng.uniform(-2, 2, (n, 3)), rng.uniform(0, 360, (n, 3))]))
    xml = f"""<mujoco><asset><mesh name="m" vertex="{' '.join(map(str, v.ravel()))}" face="{f}"/></asset>
      <worldbody>{bodies}</worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def test_a_vertex_out_of_the_size_box_by_a_rounding_as_mj_ray():
    """mj_ray tests a mesh only for rays that meet its geom_size box; mesh_vert is float32, so a
    vertex can stand out of that box (made in float64) by a rounding, and rays that touch only that
    sliver miss in mj_ray. raysensor tests the box for every mesh, at no kernel variant's cost (every
    dm_control Kinova mesh took a slower one), and agrees in float64 at the vertices."""
    model, data = _meshes_model(1)
    vert = model.mesh_vert[:model.mesh_vertnum[0]].astype(np.float64)
    out = np.abs(vert) > model.geom_size[0]
    assert out.any()  # the rounding this is about
    rng = np.random.default_rng(4)
    R = data.geom_xmat[0].reshape(3, 3)
    corner = vert[rng.choice(np.flatnonzero(out.any(axis=1)), 2000)]
    target = data.geom_xpos[0] + corner @ R.T
    pnt = target + rng.normal(size=(2000, 3))
    ref = mj_ray_reference(model, data, pnt, target - pnt)
    scene = rs.Scene(model, precision="float64")
    scene.update(data)
    cmp = compare(model, data, pnt, target - pnt, scene.cast(pnt, target - pnt), ref, "float64")
    assert cmp.ok, cmp.summary()
    assert not scene._poses.clipped


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_a_thousand_meshes_as_mj_ray(precision):
    model, data = _meshes_model(1000)
    rng = np.random.default_rng(1)
    pnt = rng.uniform(-3, 3, (3000, 3))
    vec = data.geom_xpos[rng.integers(0, model.ngeom, 3000)] + rng.normal(size=(3000, 3)) * 0.03 - pnt
    ref = mj_ray_reference(model, data, pnt, vec)
    cmp = compare(model, data, pnt, vec, rs.ray(model, data, pnt, vec, precision=precision), ref, precision)
    assert cmp.ok, cmp.summary()
    assert (ref.geomid >= 0).mean() > 0.5


def _one_mesh(vertex: str, face: str) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """A model of one mesh geom (``vertex``, ``face`` as MJCF writes them) on a turned body, posed."""
    xml = f"""<mujoco><asset><mesh name="m" inertia="shell" vertex="{vertex}" face="{face}"/></asset>
      <worldbody><body euler="10 20 30"><geom type="mesh" mesh="m"/></body></worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def test_degenerate_faces_as_mj_ray():
    """A mesh with a zero-area face (three collinear vertices) and a repeated face."""
    model, data = _one_mesh("0 0 0  1 0 0  0 1 0  0 0 1  0.5 0 0", "0 1 2  0 1 3  0 2 3  1 2 3  0 4 1  0 1 2")
    rng = np.random.default_rng(2)
    pnt = rng.normal(size=(3000, 3)) * 2
    vec = data.geom_xpos[0] + rng.normal(size=(3000, 3)) * 0.3 - pnt
    for precision in ("float32", "float64"):
        ref = mj_ray_reference(model, data, pnt, vec)
        cmp = compare(model, data, pnt, vec, rs.ray(model, data, pnt, vec, precision=precision), ref, precision)
        assert cmp.ok, cmp.summary()


def _tree_depth(child: np.ndarray) -> int:
    depth, level = 0, [0]
    while level:
        depth += 1
        level = [c + k for n in level if child[n] >= 0 for c in [child[n]] for k in (0, 1)]
    return depth


def _skewed_mesh(n: int = 300) -> tuple[np.ndarray, np.ndarray]:
    """Small triangles at geometrically spaced distances along x, and a bundle of coincident ones: the
    surface-area splits peel a few off per level, and the coincident ones cannot be cut at all."""
    x = 1.1 ** np.arange(n) - 1
    tri = np.stack([np.column_stack([x, np.zeros(n), np.zeros(n)]), np.column_stack([x + 0.1, np.zeros(n), np.zeros(n)]),
                    np.column_stack([x, np.full(n, 0.1), 0.05 + 0.05 * (np.arange(n) % 2)])], axis=1)
    tri = np.concatenate([tri, np.repeat(tri[:1], 40, axis=0)])
    return tri.reshape(-1, 3), np.arange(3 * len(tri), dtype=np.int32).reshape(-1, 3)


@pytest.mark.parametrize("mesh", ["ico", "soup", "skewed", "skewed, split at the middle from level 3",
                                  "height field of 7 x 12 samples", "height field of one cell"])
def test_bvh_holds_every_face_once_in_nested_boxes(mesh, monkeypatch):
    """Each face sits in exactly one leaf slot, inside its leaf's box; each child's box lies inside its
    parent's (a height field's tree: but for its empty padding nodes, a point far away); siblings are
    adjacent; the tree is no deeper than the walk's stack."""
    from raysensor.kernels.types import BVH_DEPTH, LEAF_TRIANGLES
    if "middle" in mesh:
        monkeypatch.setattr(assets, "SPLIT_LEVELS", 3)
    if "height field" in mesh:
        nrow, ncol = (7, 12) if "7" in mesh else (2, 2)
        samples = np.random.default_rng(2).uniform(0, 1, (nrow, ncol))
        vert, face = assets.hfield_triangles(samples, np.array([2.0, 1.5, 0.6, 0.1]))
        b = assets.grid_bvh(vert, face, nrow, ncol)
    elif mesh == "ico":
        model, _ = _ico_model()
        vert, face = assets.mesh_triangles(model, 0)
    elif mesh == "soup":
        rng = np.random.default_rng(5)
        vert, face = rng.normal(size=(3000, 3)) * rng.uniform(0.01, 3, (3000, 1)), rng.integers(0, 3000, (2000, 3)).astype(np.int32)
    else:
        vert, face = _skewed_mesh()
    if "height field" not in mesh:
        b = assets.triangle_bvh(vert, face)
    if "middle" in mesh:
        assert _tree_depth(b["child"]) <= 3 + int(np.ceil(np.log2(len(face) / LEAF_TRIANGLES)))
    child, lower, upper, slots = b["child"], b["lower"], b["upper"], b["tri_face"]
    assert sorted(slots[slots >= 0]) == list(range(len(face)))
    inner = np.flatnonzero(child >= 0)
    for c in (child[inner], child[inner] + 1):
        live = lower[c, 0] < 1e30
        assert (lower[c[live]] >= lower[inner[live]]).all() and (upper[c[live]] <= upper[inner[live]]).all()
    assert sorted(np.concatenate([child[inner], child[inner] + 1])) == list(range(1, len(child)))
    tri = np.asarray(vert, np.float64)[face]
    for leaf in np.flatnonzero(child < 0):
        k = (-1 - child[leaf]) * LEAF_TRIANGLES
        f = slots[k:k + LEAF_TRIANGLES]
        assert (tri[f[f >= 0]] >= lower[leaf]).all() and (tri[f[f >= 0]] <= upper[leaf]).all()
    assert _tree_depth(child) <= BVH_DEPTH


def test_skewed_mesh_as_mj_ray():
    """The skewed mesh's deep tree, cast as mj_ray casts it."""
    vert, face = _skewed_mesh(60)
    model, data = _one_mesh(" ".join(map(str, vert.ravel())), " ".join(map(str, face.ravel())))
    rng = np.random.default_rng(4)
    target = data.geom_xpos[0] + (model.mesh_vert[rng.integers(0, model.mesh_vertnum[0], 3000)]
                                  + rng.normal(size=(3000, 3)) * 0.05) @ data.geom_xmat[0].reshape(3, 3).T
    pnt = target + rng.normal(size=(3000, 3)) * 3
    ref = mj_ray_reference(model, data, pnt, target - pnt)
    for precision in ("float32", "float64"):
        cmp = compare(model, data, pnt, target - pnt, rs.ray(model, data, pnt, target - pnt, precision=precision), ref,
                      precision)
        assert cmp.ok, cmp.summary()
    assert (ref.geomid >= 0).mean() > 0.1


@pytest.mark.parametrize("precision", ["float32", "float64"])
@pytest.mark.parametrize("nrow, ncol", [(9, 9), (21, 30)])
def test_height_field_rays_along_its_grid_lines_as_mj_ray(precision, nrow, ncol):
    """The sweep over a height field's cells (in blocks of 8 x 8: one, or several with partial ones):
    rays straight down through every sample and every edge's midpoint (where cells tie), rays that run
    along the grid lines in x and in y just above the samples, grazing rays, and rays from all around,
    against mj_ray."""
    xml = f"""<mujoco><asset><hfield name="h" nrow="{nrow}" ncol="{ncol}" size="2 1.5 0.6 0.1"/></asset>
      <worldbody><geom type="hfield" hfield="h" pos="0.2 -0.1 0.05" euler="0 0 30"/></worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    model.hfield_data[:] = np.random.default_rng(0).uniform(0.1, 0.9, nrow * ncol)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    cx, cy = np.meshgrid(np.linspace(-2, 2, 2 * ncol - 1), np.linspace(-1.5, 1.5, 2 * nrow - 1))  # samples, midpoints
    local = np.column_stack([cx.ravel(), cy.ravel(), np.full(cx.size, 1.0)])
    down = np.tile([0.0, 0.0, -1.0], (len(local), 1))
    along_x = np.column_stack([np.full(nrow, -3.0), np.linspace(-1.5, 1.5, nrow), np.full(nrow, 0.5)])  # y = const
    along_y = np.column_stack([np.linspace(-2, 2, ncol), np.full(ncol, -3.0), np.full(ncol, 0.5)])  # x = const
    rng = np.random.default_rng(1)
    grazing = np.column_stack([rng.uniform(-3, 3, (1000, 2)), rng.uniform(0.55, 0.7, 1000)])
    around = rng.uniform([-3, -3, -0.5], [3, 3, 1.5], (2000, 3))
    pnt_local = np.concatenate([local, along_x, along_y, grazing, around])
    vec_local = np.concatenate([down, np.tile([1.0, 0.0, -0.05], (nrow, 1)), np.tile([0.0, 1.0, -0.05], (ncol, 1)),
                                np.column_stack([-grazing[:, :2] + rng.normal(size=(1000, 2)), rng.uniform(-0.1, -0.01, 1000)]),
                                rng.uniform([-1, -1, -0.5], [1, 1, 0.3], (2000, 3)) - around * [0.2, 0.2, 0.5]])
    R = data.geom_xmat[0].reshape(3, 3)
    pnt, vec = data.geom_xpos[0] + pnt_local @ R.T, vec_local @ R.T
    ref = mj_ray_reference(model, data, pnt, vec)
    hits = rs.ray(model, data, pnt, vec, precision=precision)
    cmp = compare(model, data, pnt, vec, hits, ref, precision)
    assert cmp.ok, cmp.summary()
    # watertight where cells meet (mj_ray itself misses some of these rays, within its rounding band)
    assert (hits.geomid[:len(local)] == 0).all() and (ref.geomid >= 0).mean() > 0.3
    assert (ref.geomid[-3000:-2000] >= 0).mean() > 0.1  # grazing rays that hit


def test_a_2000_by_2000_height_field_as_mj_ray():
    """A height field of 4 million samples (8 million triangles) is cast as mj_ray casts it, rays from
    above at all angles, grazing ones included."""
    n = 2000
    xml = f"""<mujoco><asset><hfield name="h" nrow="{n}" ncol="{n}" size="50 40 2 0.5"/></asset>
      <worldbody><geom type="hfield" hfield="h" euler="3 -2 10"/></worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    model.hfield_data[:] = np.random.default_rng(0).uniform(0, 1, n * n)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    rng = np.random.default_rng(1)
    pnt = rng.uniform([-60, -50, 1], [60, 50, 10], (400, 3))
    vec = rng.uniform([-1, -1, -1], [1, 1, -0.02], (400, 3))
    ref = mj_ray_reference(model, data, pnt, vec)
    cmp = compare(model, data, pnt, vec, rs.ray(model, data, pnt, vec), ref)
    assert cmp.ok, cmp.summary()
    assert (ref.geomid == 0).mean() > 0.5


def _laid_out_depth_first(child: np.ndarray) -> bool:
    """Below each inner node come its two children, then the first child's subtree, then the second's;
    leaves are numbered in the order of their nodes."""
    def below(k: int, start: int) -> int:  # the nodes below k, which must fill [start, start + that)
        c = int(child[k])
        if c < 0:
            return 0
        assert c == start, (k, c, start)
        first = below(c, start + 2)
        return 2 + first + below(c + 1, start + 2 + first)

    return below(0, 1) == len(child) - 1 and list(-1 - child[child < 0]) == list(range(int((child < 0).sum())))


def test_bvhs_are_laid_out_depth_first():
    """Each set's tree, built together with others, is laid out so that a walk down a subtree reads its
    nodes and triangles close together, and is the tree the set alone gets."""
    model, _ = _ico_model()
    rng = np.random.default_rng(5)
    soup = rng.normal(size=(3000, 3)), rng.integers(0, 3000, (2000, 3)).astype(np.int32)
    sets = [assets.mesh_triangles(model, 0), _skewed_mesh(), soup, (np.zeros((3, 3)), np.zeros((0, 3), np.int32))]
    for together, (vert, face) in zip(assets.triangle_bvhs(sets), sets):
        assert _laid_out_depth_first(together["child"])
        alone = assets.triangle_bvh(vert, face)
        for name in ("lower", "upper", "child", "tri", "tri_face"):
            np.testing.assert_array_equal(together[name], alone[name])


def _plates() -> tuple[np.ndarray, np.ndarray]:
    """Three thin plates drawn along the file's axes, placed so that the principal axes of their
    inertia lie askew to them (vertices (24, 3), faces (36, 3))."""
    corners = np.array(list(np.ndindex(2, 2, 2)), float)  # the unit cube's, x slowest
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]  # outward
    cube = np.array([f for a, b, c, d in quads for f in ((a, b, c), (a, c, d))])
    boxes = [((0.0, 0.0, 0.0), (1.0, 0.1, 0.02)), ((0.5, 0.4, 0.0), (0.1, 0.6, 0.02)), ((-0.3, 0.2, 0.3), (0.05, 0.05, 0.5))]
    vert = np.concatenate([np.array(lo) + corners * np.array(size) for lo, size in boxes])
    return vert, np.concatenate([cube + 8 * k for k in range(len(boxes))]).astype(np.int32)


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_a_mesh_set_keeps_the_frame_its_faces_are_drawn_in(precision):
    """MuJoCo turns a mesh to its principal axes of inertia (mesh_quat turns it back), where parts drawn
    along their own axes lie askew and every box of a BVH over them grows. A float32 set is kept in the
    mesh file's frame, where its BVH's boxes have less area; float64 keeps the geom's frame (mj_ray's
    arithmetic); casts agree with mj_ray either way, normals included."""
    vert, face = _plates()
    model, data = _one_mesh(" ".join(map(str, vert.ravel())), " ".join(map(str, face.ravel())))
    assert not np.allclose(np.abs(model.mesh_quat[0]), [1, 0, 0, 0], atol=1e-3)  # MuJoCo turned it
    scene = rs.Scene(model, precision=precision)
    scene.update(data)
    kept = scene.geometry.sets._sets[0]
    turn = np.empty(9)
    mujoco.mju_quat2Mat(turn, model.mesh_quat[0])
    expect = turn.reshape(3, 3) if precision == "float32" else np.eye(3)
    np.testing.assert_allclose(kept["rot"], expect, atol=1e-12)
    local = model.mesh_vert[:model.mesh_vertnum[0]].astype(np.float64)
    np.testing.assert_allclose(kept["vert"], local @ expect.T, atol=1e-6)
    leaf_area = {}
    for frame, rot in (("geom", np.eye(3)), ("file", turn.reshape(3, 3))):
        bvh = assets.triangle_bvh(local @ rot.T, model.mesh_face[:model.mesh_facenum[0]])
        leaf_area[frame] = assets.box_area(bvh["lower"], bvh["upper"])[bvh["child"] < 0].sum()
    assert leaf_area["file"] < 0.5 * leaf_area["geom"]
    rng = np.random.default_rng(8)
    R = data.geom_xmat[0].reshape(3, 3)
    target = data.geom_xpos[0] + (local[rng.integers(0, len(local), 3000)] + rng.normal(size=(3000, 3)) * 0.05) @ R.T
    pnt = target + rng.normal(size=(3000, 3)) * 2
    ref = mj_ray_reference(model, data, pnt, target - pnt)
    hits = scene.cast(pnt, target - pnt)
    cmp = compare(model, data, pnt, target - pnt, hits, ref, precision)
    assert cmp.ok, cmp.summary()
    both = (hits.geomid >= 0) & (ref.geomid >= 0) & (cmp.status == 0)
    assert both.mean() > 0.2
    assert np.all(np.einsum("ij,ij->i", hits.normal[both], ref.normal[both]) > 1 - 1e-4)
