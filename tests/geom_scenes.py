"""Random MuJoCo scenes with every geom type mj_ray casts against, and rays aimed at each type's
hard spots (shared by tests/test_geoms.py). Everything is seeded and deterministic.

The rules these generators aim at were read from MuJoCo 4.0.1 by experiment (docs/semantics.md).
"""

from __future__ import annotations

import mujoco
import numpy as np

G = mujoco.mjtGeom
PLANE, HFIELD, SPHERE, CAPSULE, ELLIPSOID, CYLINDER, BOX, MESH, SDF = (
    int(G.mjGEOM_PLANE), int(G.mjGEOM_HFIELD), int(G.mjGEOM_SPHERE), int(G.mjGEOM_CAPSULE),
    int(G.mjGEOM_ELLIPSOID), int(G.mjGEOM_CYLINDER), int(G.mjGEOM_BOX), int(G.mjGEOM_MESH), int(G.mjGEOM_SDF))
TYPES = {"plane": PLANE, "sphere": SPHERE, "capsule": CAPSULE, "ellipsoid": ELLIPSOID, "cylinder": CYLINDER,
         "box": BOX, "mesh": MESH, "hfield": HFIELD}

# ray kinds (the third array returned by the ray generators)
KINDS = ["random", "aim", "inside", "surface", "graze", "box_edge", "box_corner", "cyl_rim", "cyl_cap",
         "capsule_seam", "axis_parallel", "face_parallel", "mesh_edge", "mesh_vertex", "hf_edge", "hf_side",
         "flat"]
K = {name: i for i, name in enumerate(KINDS)}
# kinds aimed exactly at an edge / vertex / seam, where the normal may be any adjacent face's and a
# hit/miss flip within rounding is allowed
EDGE_KINDS = [K[k] for k in ("box_edge", "box_corner", "cyl_rim", "mesh_edge", "mesh_vertex", "hf_edge")]


def _vec(a) -> str:
    return " ".join(f"{x:.17g}" for x in np.ravel(a))


# ---------------------------------------------------------------- meshes (vertices built in numpy)

def icosphere(subdiv: int = 1) -> np.ndarray:
    """Vertices of a subdivided icosahedron on the unit sphere (convex; MuJoCo builds the hull)."""
    t = (1 + 5 ** 0.5) / 2
    v = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t), (0, -1, -t), (0, 1, -t),
         (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
    f = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4), (11, 10, 2),
         (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8), (3, 8, 9), (4, 9, 5), (2, 4, 11),
         (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    verts = [np.array(p, float) / np.linalg.norm(p) for p in v]
    for _ in range(subdiv):
        cache, new_f = {}, []

        def mid(a, b):
            key = (min(a, b), max(a, b))
            if key not in cache:
                m = verts[a] + verts[b]
                verts.append(m / np.linalg.norm(m))
                cache[key] = len(verts) - 1
            return cache[key]
        for a, b, c in f:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            new_f += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        f = new_f
    return np.array(verts)


def l_shape() -> tuple[np.ndarray, np.ndarray]:
    """A NON-convex L-shaped prism (2 x 2 x 1 with a 1 x 1 notch), outward-wound triangles."""
    poly = np.array([(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)], float)
    v = np.concatenate([np.c_[poly, np.zeros(6)], np.c_[poly, np.ones(6)]]) - [0.8, 0.8, 0.5]
    f = []
    for k in range(1, 5):
        f += [(0, k + 1, k), (6, 6 + k, 7 + k)]
    for k in range(6):
        a, b = k, (k + 1) % 6
        f += [(a, b, b + 6), (a, b + 6, a + 6)]
    return v, np.array(f)


def ring(nu: int = 16, nv: int = 8, big: float = 1.0, small: float = 0.3) -> tuple[np.ndarray, np.ndarray]:
    """A torus (non-convex: rays through the hole must miss), outward-wound triangles."""
    u = np.arange(nu) * 2 * np.pi / nu
    w = np.arange(nv) * 2 * np.pi / nv
    U, W = np.meshgrid(u, w, indexing="ij")
    v = np.stack([(big + small * np.cos(W)) * np.cos(U), (big + small * np.cos(W)) * np.sin(U),
                  small * np.sin(W)], -1).reshape(-1, 3)
    f = []
    for i in range(nu):
        for j in range(nv):
            a, b = i * nv + j, ((i + 1) % nu) * nv + j
            c, d = ((i + 1) % nu) * nv + (j + 1) % nv, i * nv + (j + 1) % nv
            f += [(a, b, c), (a, c, d)]
    return v, np.array(f)


def terrain(rng: np.random.Generator, nrow: int = 20, ncol: int = 30) -> np.ndarray:
    """Smooth random terrain (nrow x ncol), values in [0, 1]."""
    y, x = np.meshgrid(np.linspace(0, 1, nrow), np.linspace(0, 1, ncol), indexing="ij")
    z = np.zeros((nrow, ncol))
    for _ in range(4):
        k = rng.uniform(1, 6, 2)
        z += rng.uniform(0.2, 1) * np.sin(2 * np.pi * (k[0] * x + rng.random())) * np.cos(2 * np.pi * (k[1] * y + rng.random()))
    z += 0.05 * rng.random((nrow, ncol))
    return (z - z.min()) / (z.max() - z.min())


def _assets(rng: np.random.Generator, hfield: tuple[int, int] = (20, 30)) -> str:
    lv, lf = l_shape()
    rv, rf = ring()
    hull = rng.normal(size=(30, 3)) * [1.0, 0.6, 0.3]
    nrow, ncol = hfield
    return f"""<asset><material name="clear" rgba="0 1 0 0"/><material name="red" rgba="1 0 0 1"/>
      <mesh name="ico" vertex="{_vec(icosphere(1))}"/>
      <mesh name="hull" vertex="{_vec(hull)}"/>
      <mesh name="hull_scaled" vertex="{_vec(hull)}" scale="0.5 2 1"/>
      <mesh name="ell" vertex="{_vec(lv)}" face="{_vec(lf.astype(int))}"/>
      <mesh name="ring" vertex="{_vec(rv)}" face="{_vec(rf.astype(int))}"/>
      <hfield name="terrain" nrow="{nrow}" ncol="{ncol}" size="{_vec(rng.uniform([2, 2, .3, .1], [4, 4, 1.2, .5]))}"
              elevation="{_vec(terrain(rng, nrow, ncol))}"/></asset>"""


MESHES = ["ico", "hull", "hull_scaled", "ell", "ring"]
CONVEX_MESHES = {"ico", "hull", "hull_scaled"}


def _size(rng: np.random.Generator, n: int) -> np.ndarray:
    """Sizes mostly 0.05-1, some very thin (1e-3) and some large (up to 1e2)."""
    s = 10 ** rng.uniform(-1.3, 0, n)
    r = rng.random(n)
    s[r < 0.12] = 10 ** rng.uniform(-3, -2, (r < 0.12).sum())
    s[r > 0.95] = 10 ** rng.uniform(0.5, 2, (r > 0.95).sum())
    return s


def _geom(rng: np.random.Generator, gtype: str, pos, axis_aligned: bool, thin_ok: bool = True) -> str:
    if gtype == "sphere":
        size = _size(rng, 1)
    elif gtype in ("capsule", "cylinder"):
        size = _size(rng, 2)
    elif gtype in ("ellipsoid", "box"):
        size = _size(rng, 3)
    else:
        size = None
    if size is not None:
        if not thin_ok:
            size = np.maximum(size, 0.05)
        big = size.max()
        if big > 3:  # push large geoms out so they are walls around the scene, not its container
            pos = np.asarray(pos) + rng.choice([-1, 1], 3) * big * [1, 1, 0.5]
    group = int(rng.integers(-1, 8))
    look = rng.choice(["", "", "", "", ' rgba="1 0 0 0"', ' material="clear"', ' material="red"',
                       ' material="clear" rgba="1 1 1 1"', ' material="red" rgba="1 1 1 0"'])
    euler = "" if axis_aligned else f' euler="{_vec(rng.uniform(-180, 180, 3))}"'
    if gtype == "mesh":
        return f'<geom type="mesh" mesh="{rng.choice(MESHES)}" pos="{_vec(pos)}"{euler} group="{group}"{look}/>'
    return f'<geom type="{gtype}" size="{_vec(size)}" pos="{_vec(pos)}"{euler} group="{group}"{look}/>'


PRIMS = ["sphere", "capsule", "ellipsoid", "cylinder", "box", "mesh"]


def random_geom_scene(seed: int, types=None) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """Every geom type (or only ``types``, names of TYPES) on world, static, free, mocap and hinged
    bodies; axis-aligned and rotated geoms; groups -1..7; alpha-0 geoms and invisible materials;
    convex meshes (icosphere, random hulls, a scaled hull), non-convex meshes (an L, a torus), meshes
    shared by several geoms; a 20 x 30 height field; sizes from 1e-3 to 1e2."""
    rng = np.random.default_rng(seed)
    types = list(TYPES) if types is None else list(types)
    prims = [t for t in PRIMS if t in types] or ["sphere"]
    pick = (lambda: rng.choice(prims))

    world = []
    if "plane" in types:
        world.append(f'<geom type="plane" size="0 0 1" pos="0 0 {rng.uniform(-4, -2):.6g}" group="{rng.integers(0, 6)}"/>')
        world.append(f'<geom type="plane" size="{rng.uniform(.5, 3):.4g} {rng.uniform(.5, 3):.4g} 1" '
                     f'pos="{_vec(rng.uniform(-4, 4, 3))}" euler="{_vec(rng.uniform(-60, 60, 3))}"/>')
    if "hfield" in types:
        hpos = rng.uniform(-2, 2, 3) * [1, 1, 0.5] - [0, 0, 1.5]
        euler = "" if rng.random() < 0.5 else f' euler="{_vec(rng.uniform(-25, 25, 3))}"'
        world.append(f'<geom type="hfield" hfield="terrain" pos="{_vec(hpos)}"{euler} group="{rng.integers(0, 3)}"/>')
    for _ in range(rng.integers(3, 7)):
        world.append(_geom(rng, pick(), rng.uniform(-4, 4, 3), rng.random() < 0.5))
    if "mesh" in types:  # the same mesh asset on two world geoms
        name = rng.choice(MESHES)
        for _ in range(2):
            world.append(f'<geom type="mesh" mesh="{name}" pos="{_vec(rng.uniform(-4, 4, 3))}" '
                         f'euler="{_vec(rng.uniform(-90, 90, 3))}"/>')

    bodies = []
    for _ in range(rng.integers(3, 6)):
        kind = rng.choice(["free", "static", "mocap", "hinge"])
        pos = rng.uniform(-4, 4, 3)
        aligned = rng.random() < 0.4
        inner = "".join(_geom(rng, pick(), rng.uniform(-0.6, 0.6, 3), aligned) for _ in range(rng.integers(1, 4)))
        euler = "0 0 0" if aligned else _vec(rng.uniform(-90, 90, 3))
        if kind == "free":
            bodies.append(f'<body pos="{_vec(pos)}" euler="{euler}"><freejoint/>{inner}</body>')
        elif kind == "static":
            bodies.append(f'<body pos="{_vec(pos)}" euler="{euler}">{inner}</body>')
        elif kind == "mocap":
            bodies.append(f'<body mocap="true" pos="{_vec(pos)}" euler="{euler}">{inner}</body>')
        else:
            child = _geom(rng, pick(), [0.3, 0, 0], False)
            bodies.append(f'<body pos="{_vec(pos)}" euler="{euler}"><joint type="hinge" axis="0 1 0"/>{inner}'
                          f'<body pos="0.7 0 0"><joint type="hinge" axis="0 0 1"/>{child}</body></body>')
    xml = f"""<mujoco><compiler boundmass="1e-3" boundinertia="1e-6"/>{_assets(rng)}
      <worldbody>{"".join(world)}{"".join(bodies)}</worldbody></mujoco>"""
    return _finish(xml, rng)


def walker_scene(seed: int) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """A robot-like model: a torso box with a mesh head, two capsule legs (thigh, shin, box foot) on
    hinges (dm_control walker-like), a capsule/cylinder arm, on a floor and a height field."""
    rng = np.random.default_rng(seed)

    def leg(side: float) -> str:
        t, s = rng.uniform(0.04, 0.07), rng.uniform(0.035, 0.05)
        return f"""<body pos="0 {side * 0.12:.3g} -0.3"><joint type="hinge" axis="0 1 0" range="-2 1"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.45" size="{t:.4g}"/>
          <body pos="0 0 -0.5"><joint type="hinge" axis="0 1 0" range="-2 0"/>
            <geom type="capsule" fromto="0 0 0 0 0 -0.45" size="{s:.4g}"/>
            <body pos="0.05 0 -0.5"><joint type="hinge" axis="0 1 0"/>
              <geom type="box" size="0.1 0.05 0.02" group="{rng.integers(0, 3)}"/></body></body></body>"""
    xml = f"""<mujoco><compiler boundmass="1e-3" boundinertia="1e-6"/>{_assets(rng, (12, 16))}
      <worldbody><geom type="plane" size="0 0 1" pos="0 0 -1.3"/>
        <geom type="hfield" hfield="terrain" pos="5 0 -1.3"/>
        <body name="torso" pos="{_vec(rng.uniform(-0.5, 0.5, 3))}"><freejoint/>
          <geom type="box" size="0.12 0.15 0.3"/>
          <geom type="mesh" mesh="ico" pos="0 0 0.45" group="1"/>
          <geom type="capsule" fromto="0 0.15 0.25 0 0.45 0.25" size="0.04" group="3"/>
          <body pos="0 0.5 0.25"><joint type="hinge" axis="1 0 0"/>
            <geom type="cylinder" fromto="0 0 0 0 0.3 0" size="0.035"/></body>
          {leg(-1)}{leg(1)}</body>
        <body mocap="true" pos="2 1 0"><geom type="mesh" mesh="ell" rgba="1 1 1 1"/></body>
      </worldbody></mujoco>"""
    return _finish(xml, rng)


def _finish(xml: str, rng: np.random.Generator) -> tuple[mujoco.MjModel, mujoco.MjData]:
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    # free joints keep identity orientation (axis-aligned geoms stay aligned) unless rotated below
    for j in range(model.njnt):
        adr = model.jnt_qposadr[j]
        if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
            data.qpos[adr:adr + 3] += rng.normal(size=3) * 0.3
            if rng.random() < 0.5:
                q = rng.normal(size=4)
                data.qpos[adr + 3:adr + 7] = q / np.linalg.norm(q)
        elif model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE:
            data.qpos[adr] = rng.uniform(-1, 1) if rng.random() < 0.8 else 0.0
    if model.nmocap:
        data.mocap_pos[:] += rng.normal(size=(model.nmocap, 3)) * 0.3
    mujoco.mj_forward(model, data)
    return model, data


def all_types_model() -> mujoco.MjModel:
    """One geom of each of the eight types mj_ray casts against."""
    rng = np.random.default_rng(0)
    xml = f"""<mujoco>{_assets(rng, (4, 5))}<worldbody>
      <geom type="plane" size="0 0 1"/><geom type="hfield" hfield="terrain" pos="0 0 1"/>
      <geom type="sphere" size=".2" pos="0 0 3"/><geom type="capsule" size=".1 .2" pos="1 0 3"/>
      <geom type="ellipsoid" size=".1 .2 .3" pos="2 0 3"/><geom type="cylinder" size=".1 .2" pos="3 0 3"/>
      <geom type="box" size=".1 .2 .3" pos="4 0 3"/><geom type="mesh" mesh="ell" pos="5 0 3"/>
      </worldbody></mujoco>"""
    return mujoco.MjModel.from_xml_string(xml)


def sdf_model() -> mujoco.MjModel:
    """A mesh-backed SDF geom (no plugin): mj_ray hits it by ray marching; raysensor cannot."""
    cube = _vec([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
    return mujoco.MjModel.from_xml_string(
        f'<mujoco><asset><mesh name="m" vertex="{cube}"/></asset><worldbody>'
        f'<geom type="sphere" size=".3" pos="0 0 3"/><geom type="sdf" mesh="m"/></worldbody></mujoco>')


def flex_model() -> mujoco.MjModel:
    """A small flexcomp (mj_ray does not hit flexes in 4.0.1) next to a sphere."""
    return mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><geom type="sphere" size=".3" pos="0 0 3"/>'
        '<flexcomp name="f" type="grid" count="3 3 1" spacing=".2 .2 .1" pos="0 0 1" radius=".01" dim="2"><edge equality="true"/></flexcomp>'
        '</worldbody></mujoco>')


# ---------------------------------------------------------------- per-geom local geometry

def _mesh_faces(model: mujoco.MjModel, g: int) -> np.ndarray:
    """(F, 3, 3) float64 triangles of mesh geom g in the geom frame (from the float32 mesh_vert)."""
    mid = model.geom_dataid[g]
    v = model.mesh_vert[model.mesh_vertadr[mid]:model.mesh_vertadr[mid] + model.mesh_vertnum[mid]].astype(np.float64)
    f = model.mesh_face[model.mesh_faceadr[mid]:model.mesh_faceadr[mid] + model.mesh_facenum[mid]]
    return v[f]


def hfield_grid(model: mujoco.MjModel, g: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(x (ncol,), y (nrow,), z (nrow, ncol), size (4,)) of hfield geom g in the geom frame."""
    h = model.geom_dataid[g]
    nrow, ncol = model.hfield_nrow[h], model.hfield_ncol[h]
    size = model.hfield_size[h]
    z = model.hfield_data[model.hfield_adr[h]:model.hfield_adr[h] + nrow * ncol].reshape(nrow, ncol) * size[2]
    return np.linspace(-size[0], size[0], ncol), np.linspace(-size[1], size[1], nrow), z.astype(np.float64), size


def _unit(rng, n):
    u = rng.normal(size=(n, 3))
    return u / np.linalg.norm(u, axis=1, keepdims=True)


def surface_point(model: mujoco.MjModel, g: int, rng: np.random.Generator, feature: str = "any"):
    """(p, n, kind) in geom g's frame: a surface point, an outward normal there and the kind of spot
    (a K value). ``feature``: "any", "edge" (an edge, rim, seam or mesh edge), "corner" (a corner or
    mesh vertex), "inside" (p strictly inside; n random)."""
    t = model.geom_type[g]
    s = model.geom_size[g]
    if t == SPHERE or t == ELLIPSOID:
        size = np.full(3, s[0]) if t == SPHERE else s
        u = _unit(rng, 1)[0]
        if feature == "inside":
            return u * size * rng.uniform(0, 0.98), _unit(rng, 1)[0], K["inside"]
        p = u * size
        n = p / size**2
        return p, n / np.linalg.norm(n), K["surface"]
    if t == CAPSULE or t == CYLINDER:
        r, h = s[0], s[1]
        ang = rng.uniform(0, 2 * np.pi)
        radial = np.array([np.cos(ang), np.sin(ang), 0.0])
        if feature == "inside":
            if t == CAPSULE:
                return np.array([0, 0, rng.uniform(-h, h)]) + _unit(rng, 1)[0] * r * rng.uniform(0, 0.98), _unit(rng, 1)[0], K["inside"]
            return radial * r * rng.uniform(0, 0.98) + [0, 0, h * rng.uniform(-0.98, 0.98)], _unit(rng, 1)[0], K["inside"]
        if feature in ("edge", "corner"):  # cylinder rim / capsule seam
            p = radial * r + [0, 0, h * rng.choice([-1, 1])]
            return p, radial, K["cyl_rim"] if t == CYLINDER else K["capsule_seam"]
        if t == CYLINDER and rng.random() < 0.4:  # a cap
            side = rng.choice([-1, 1])
            return radial * r * np.sqrt(rng.random()) + [0, 0, side * h], np.array([0, 0, side], float), K["cyl_cap"]
        if t == CAPSULE and rng.random() < 0.4:  # a hemisphere
            u = _unit(rng, 1)[0]
            u[2] = abs(u[2]) * rng.choice([-1, 1])
            return u * r + [0, 0, np.sign(u[2]) * h], u, K["surface"]
        return radial * r + [0, 0, rng.uniform(-h, h)], radial, K["surface"]
    if t == BOX:
        p = rng.uniform(-s, s)
        if feature == "inside":
            return p * 0.98, _unit(rng, 1)[0], K["inside"]
        axes = rng.permutation(3)
        nfix = {"any": 1, "edge": 2, "corner": 3}[feature]
        n = np.zeros(3)
        for a in axes[:nfix]:
            sign = rng.choice([-1, 1])
            p[a] = sign * s[a]
            n[a] = sign
        return p, n / np.linalg.norm(n), {1: K["surface"], 2: K["box_edge"], 3: K["box_corner"]}[nfix]
    if t == MESH:
        tri = _mesh_faces(model, g)
        f = tri[rng.integers(len(tri))]
        nrm = np.cross(f[0] - f[2], f[1] - f[2])
        nrm /= max(np.linalg.norm(nrm), 1e-300)
        if feature == "inside":  # a convex combination of vertices (inside for convex meshes)
            w = rng.dirichlet(np.ones(4))
            verts = tri.reshape(-1, 3)
            return w @ verts[rng.integers(len(verts), size=4)], _unit(rng, 1)[0], K["inside"]
        if feature == "edge":
            a, b = rng.permutation(3)[:2]
            return (f[a] + f[b]) / 2, nrm, K["mesh_edge"]
        if feature == "corner":
            return f[rng.integers(3)].copy(), nrm, K["mesh_vertex"]
        w = rng.dirichlet(np.ones(3))
        return w @ f, nrm, K["surface"]
    if t == HFIELD:
        x, y, z, size = hfield_grid(model, g)
        r, c = rng.integers(len(y) - 1), rng.integers(len(x) - 1)
        if feature == "inside":  # below the surface, above the base bottom
            top = min(z[r, c], z[r + 1, c], z[r, c + 1], z[r + 1, c + 1])
            px, py = rng.uniform(x[c], x[c + 1]), rng.uniform(y[r], y[r + 1])
            return np.array([px, py, rng.uniform(-size[3] * 0.98, top - 1e-3 * size[2])]), _unit(rng, 1)[0], K["inside"]
        if feature in ("edge", "corner"):  # a cell edge or vertex
            if feature == "corner":
                return np.array([x[c], y[r], z[r, c]]), np.array([0, 0, 1.0]), K["hf_edge"]
            w = rng.random()
            if rng.random() < 0.5:  # along x at row r
                return np.array([x[c] + w * (x[c + 1] - x[c]), y[r], (1 - w) * z[r, c] + w * z[r, c + 1]]), np.array([0, 0, 1.0]), K["hf_edge"]
            if rng.random() < 0.5:  # along y at col c
                return np.array([x[c], y[r] + w * (y[r + 1] - y[r]), (1 - w) * z[r, c] + w * z[r + 1, c]]), np.array([0, 0, 1.0]), K["hf_edge"]
            # the cell diagonal (c, r)-(c+1, r+1)
            return np.array([x[c] + w * (x[c + 1] - x[c]), y[r] + w * (y[r + 1] - y[r]),
                             (1 - w) * z[r, c] + w * z[r + 1, c + 1]]), np.array([0, 0, 1.0]), K["hf_edge"]
        # a point on one of the cell's two triangles
        a, b = rng.random(2)
        if a + b > 1:
            a, b = 1 - a, 1 - b
        v0 = np.array([x[c], y[r], z[r, c]])
        v2 = np.array([x[c + 1], y[r + 1], z[r + 1, c + 1]])
        v1 = np.array([x[c + 1], y[r], z[r, c + 1]]) if rng.random() < 0.5 else np.array([x[c], y[r + 1], z[r + 1, c]])
        p = v0 + a * (v1 - v0) + b * (v2 - v0)
        n = np.cross(v1 - v0, v2 - v0)
        n *= np.sign(n[2]) / np.linalg.norm(n)
        return p, n, K["surface"]
    raise ValueError(f"no surface sampler for geom type {t}")


# ---------------------------------------------------------------- rays

def _pose(data, g):
    return data.geom_xpos[g].copy(), data.geom_xmat[g].reshape(3, 3).copy()


def _scale_of(model, g):
    t = model.geom_type[g]
    if t == HFIELD:
        return float(np.max(model.hfield_size[model.geom_dataid[g], :2]))
    return float(max(model.geom_rbound[g], np.max(model.geom_size[g]), 1e-3))


def aimed_rays(model: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator, n: int, geoms=None):
    """(pnt, vec, kind, target): n rays, each at one geom of ``geoms`` (default: every non-plane
    geom), aimed at that type's hard spots, plus random rays (kind 0, target -1).
    |vec| from 1e-2 to 1e2; the distance to the aimed point is then 1/|vec| x |p - o|."""
    if geoms is None:
        geoms = np.flatnonzero(model.geom_type != PLANE)
    geoms = np.asarray(geoms)
    pnt = np.empty((n, 3))
    vec = np.empty((n, 3))
    kind = np.zeros(n, np.int32)
    target = np.full(n, -1, np.int32)
    center = data.geom_xpos[geoms].mean(0) if len(geoms) else np.zeros(3)
    for i in range(n):
        if len(geoms) == 0 or rng.random() < 0.08:
            pnt[i] = center + rng.uniform(-6, 6, 3)
            vec[i] = rng.normal(size=3)
            continue
        g = int(rng.choice(geoms))
        target[i] = g
        pos, mat = _pose(data, g)
        t = model.geom_type[g]
        L = _scale_of(model, g)
        roll = rng.random()
        convex_mesh = t == MESH and mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_MESH, model.geom_dataid[g]) in CONVEX_MESHES
        if roll < 0.25:
            choice = "aim"
        elif roll < 0.37:
            choice = "inside" if (t != MESH or convex_mesh) else "surface"
        elif roll < 0.47:
            choice = "surface"
        elif roll < 0.57:
            choice = "graze"
        elif roll < 0.77:
            choice = "edge" if rng.random() < 0.6 else "corner"
        elif roll < 0.90:
            choice = "parallel"
        else:
            choice = "hf_side" if t == HFIELD else ("flat" if t in (BOX, ELLIPSOID, CYLINDER) else "aim")
        if choice == "parallel" and t not in (BOX, CAPSULE, CYLINDER, HFIELD):
            choice = "aim"

        if choice == "inside":
            p, _, k = surface_point(model, g, rng, "inside")
            o_local, d_local = p, _unit(rng, 1)[0]
        elif choice == "surface":
            p, nrm, k = surface_point(model, g, rng, "any")
            o_local, d_local, k = p, _unit(rng, 1)[0], K["surface"]
        elif choice == "graze":  # tangent at a surface point, offset by 1 +- 1e-6 of the size
            p, nrm, _ = surface_point(model, g, rng, "any")
            tan = np.cross(nrm, rng.normal(size=3))
            tan /= np.linalg.norm(tan)
            off = nrm * L * 1e-6 * rng.normal()
            o_local, d_local, k = p + off - tan * L * rng.uniform(1, 4), tan, K["graze"]
        elif choice in ("edge", "corner", "aim"):
            p, nrm, k = surface_point(model, g, rng, "any" if choice == "aim" else choice)
            if choice == "aim":
                k = K["aim"]
            w = _unit(rng, 1)[0]
            if np.dot(w, nrm) < 0:
                w = -w
            o_local = p + (w + 0.2 * nrm) * L * rng.uniform(0.5, 4)
            d_local = p - o_local
        elif choice == "parallel":  # exactly zero local components (the geom frame's axes)
            s = model.geom_size[g]
            if t in (CAPSULE, CYLINDER):  # along the axis, at radius fractions incl. exactly r
                r, h = s[0], s[1]
                ang = rng.uniform(0, 2 * np.pi)
                rad = r * rng.choice([0.0, 0.5, 0.999, 1.0, 1.0 + 1e-9, rng.uniform(0, 1.1)])
                side = rng.choice([-1, 1])
                o_local = np.array([rad * np.cos(ang), rad * np.sin(ang), side * (h + r) * rng.uniform(1.1, 3)])
                if rng.random() < 0.3:  # from inside
                    o_local[2] = rng.uniform(-h, h)
                d_local, k = np.array([0, 0, -side], float), K["axis_parallel"]
            elif t == BOX:  # along a local axis; the other coordinates inside or exactly on a face
                a = rng.integers(3)
                o_local = rng.uniform(-s, s) * rng.choice([0.5, 1.0, 1.0])
                for b in range(3):
                    if b != a and rng.random() < 0.4:
                        o_local[b] = rng.choice([-1, 1]) * s[b]
                side = rng.choice([-1, 1])
                o_local[a] = side * s[a] * rng.uniform(1.5, 4)
                d_local = np.zeros(3)
                d_local[a] = -side
                k = K["face_parallel"]
            else:  # hfield: horizontal rays along x or y through the terrain box
                x, y, z, size = hfield_grid(model, g)
                a = rng.integers(2)
                o_local = np.array([rng.uniform(-size[0], size[0]), rng.uniform(-size[1], size[1]),
                                    rng.uniform(-size[3], size[2])])
                side = rng.choice([-1, 1])
                o_local[a] = side * size[a] * rng.uniform(1.1, 2)
                d_local = np.zeros(3)
                d_local[a] = -side
                k = K["face_parallel"]
        elif choice == "hf_side":  # from outside a side, horizontal-ish, below/at the edge profile
            x, y, z, size = hfield_grid(model, g)
            a, side = rng.integers(2), rng.choice([-1, 1])
            if a == 0:
                col = 0 if side < 0 else -1
                j = rng.integers(len(y))
                tgt = np.array([x[col], y[j] if rng.random() < 0.3 else rng.uniform(-size[1], size[1]), 0.0])
                prof = np.interp(tgt[1], y, z[:, col])
            else:
                row = 0 if side < 0 else -1
                tgt = np.array([rng.uniform(-size[0], size[0]), y[row], 0.0])
                prof = np.interp(tgt[0], x, z[row, :])
            tgt[2] = rng.choice([prof, prof * rng.uniform(0, 1), prof * (1 - 1e-9), rng.uniform(-size[3], 0)])
            out = np.zeros(3)
            out[a] = side
            o_local = tgt + (out + 0.1 * rng.normal(size=3) * [a == 1, a == 0, 1]) * size[a] * rng.uniform(0.2, 2)
            d_local, k = tgt - o_local, K["hf_side"]
        else:  # "flat": rays at a thin box / ellipsoid / cylinder across its thinnest axis
            p, nrm, _ = surface_point(model, g, rng, "any")
            o_local = p + nrm * L * rng.uniform(0.5, 3)
            d_local, k = p - o_local + rng.normal(size=3) * L * 1e-3, K["flat"]
        kind[i] = k
        pnt[i] = pos + mat @ o_local
        vec[i] = mat @ d_local
    norm = np.linalg.norm(vec, axis=1, keepdims=True)
    vec = np.where(norm > 0, vec, [0.0, 0.0, -1.0])
    vec *= 10.0 ** rng.uniform(-2, 2, (n, 1)) / np.maximum(norm, 1e-300)
    return pnt, vec, kind, target
