"""raysensor.ray against mj_ray, ray by ray, for every geom type mj_ray casts against (plane,
sphere, capsule, ellipsoid, cylinder, box, mesh, hfield), every filter combination and both
precisions; Scene's strict mode; degenerate geoms. Rules read from MuJoCo 4.0.1 by experiment (docs/semantics.md).

Rays per family (float32 unless said): filters 13 scenes x 12 filter sets x 1500 = 234,000;
float64 4 x 12 x 500 = 24,000; per type 8 x 2 x 2000 = 32,000 (+ 8 x 1000 float64); stale rbound
and degenerate geoms a few hundred.
"""

import itertools
import subprocess
import sys
import textwrap
import warnings

import mujoco
import numpy as np
import pytest
from geom_scenes import (BOX, CAPSULE, CYLINDER, EDGE_KINDS, HFIELD, KINDS, MESH, TYPES, K, aimed_rays,
                         all_types_model, flex_model, random_geom_scene, sdf_model, walker_scene)

import raysensor as rs
from raysensor.check import AGREE, compare, mj_ray_reference

RAYS_PER_FILTER = 1500
SCENES = [("random", s) for s in range(10)] + [("walker", s) for s in range(3)]
NORMAL_TOL = {"float32": 1e-3, "float64": 1e-6}  # 1 - dot allowed (meshes keep float32 vertices)


def make_scene(family, seed):
    return random_geom_scene(seed) if family == "random" else walker_scene(seed)


def filter_sets(model, rng):
    """All 12 combinations: geomgroup None / a mask x flg_static True / False x bodyexclude -1 / a
    body / 0 (every world geom)."""
    mask = rng.integers(0, 2, 6).astype(np.uint8)
    mask[rng.integers(0, 6)] = 1
    body = int(rng.integers(1, model.nbody))
    for group, static, exclude in itertools.product([None, mask], [True, False], [-1, body, 0]):
        yield dict(geomgroup=group, flg_static=static, bodyexclude=exclude)


def _local(data, g, x):
    return (x - data.geom_xpos[g]) @ data.geom_xmat[g].reshape(3, 3)


def normal_ok(model, data, pnt, vec, hits, ref, kind, status, tol):
    """Rays where raysensor's normal is acceptable: it agrees with mj_ray's (1 - dot <= tol), or the
    hit lies within rounding of an edge (box edge/corner, cylinder rim) and the normal is one of the
    adjacent faces', or the ray was aimed exactly at a mesh/hfield edge or vertex (not judged), or
    the origin is on the surface (either root may be returned)."""
    ok = np.ones(len(vec), bool)
    same = (status == AGREE) & (ref.geomid >= 0) & (hits.geomid == ref.geomid)
    dot = np.einsum("ij,ij->i", hits.normal, ref.normal)
    for i in np.flatnonzero(same & (1 - dot > tol)):
        g = ref.geomid[i]
        t = model.geom_type[g]
        if kind[i] == K["surface"] or ref.dist[i] * np.linalg.norm(vec[i]) <= 1e-6:
            continue
        if t in (MESH, HFIELD) and (kind[i] in EDGE_KINDS or kind[i] in (K["face_parallel"], K["hf_side"])):
            continue
        n = hits.normal[i] @ data.geom_xmat[g].reshape(3, 3)
        s = model.geom_size[g]
        slack = 1e-5 * max(1.0, np.abs(pnt[i]).max(), np.abs(s).max(), ref.dist[i] * np.linalg.norm(vec[i]))
        # at either hit point (ours may lie at an edge or rim that mj_ray's does not: a ray grazing a
        # rim, or lying in a face's plane, meets the surface along a segment), the faces that meet
        # there; at an edge, any of them will do
        at_edge = False
        for dist in (ref.dist[i], hits.dist[i]):
            q = _local(data, g, pnt[i] + dist * vec[i])
            cands = []
            if t == BOX:
                cands = [np.eye(3)[a] * np.sign(q[a]) for a in range(3) if abs(abs(q[a]) - s[a]) <= slack]
            elif t in (CYLINDER, CAPSULE):
                rad = np.hypot(q[0], q[1])
                if t == CYLINDER and abs(abs(q[2]) - s[1]) <= slack:
                    cands.append(np.array([0, 0, np.sign(q[2])]))
                if abs(rad - s[0]) <= slack and rad > 0:
                    cands.append(np.array([q[0] / rad, q[1] / rad, 0]))
            at_edge |= len(cands) >= 2 and any(1 - n @ c <= tol for c in cands)
        ok[i] = at_edge
    return ok


def check_rays(model, data, pnt, vec, kind, precision, f):
    ref = mj_ray_reference(model, data, pnt, vec, **f)
    hits = rs.ray(model, data, pnt, vec, **f, precision=precision)
    assert hits.dist.dtype == np.dtype(precision)
    cmp = compare(model, data, pnt, vec, hits, ref, precision)
    assert cmp.ok, f"{f}: {cmp.summary()}; first failures {cmp.failures[:5]} kinds {[KINDS[k] for k in kind[cmp.failures[:5]]]}"
    # rays not aimed at edges, silhouettes or from surfaces agree outright
    clear = np.isin(kind, [K["random"], K["aim"], K["inside"]])
    assert (cmp.status[clear] == AGREE).mean() > 0.99, cmp.summary()
    good = normal_ok(model, data, pnt, vec, hits, ref, kind, cmp.status, NORMAL_TOL[precision])
    assert good.all(), f"{f}: normals differ for rays {np.flatnonzero(~good)[:5]} kinds {[KINDS[k] for k in kind[~good][:5]]}"
    assert np.all(hits.normal[hits.geomid < 0] == 0) and np.all(hits.dist[hits.geomid < 0] == -1)
    return ref


@pytest.mark.parametrize("family,seed", SCENES)
def test_every_type_every_filter_float32(family, seed):
    model, data = make_scene(family, seed)
    rng = np.random.default_rng(3000 + seed + (100 if family == "walker" else 0))
    for f in filter_sets(model, rng):
        pnt, vec, kind, target = aimed_rays(model, data, rng, RAYS_PER_FILTER)
        ref = check_rays(model, data, pnt, vec, kind, "float32", f)
        if f["geomgroup"] is None and f["bodyexclude"] == -1 and f["flg_static"]:
            assert (ref.geomid >= 0).mean() > 0.5  # the rays do hit things
            assert len(np.unique(model.geom_type[ref.geomid[ref.geomid >= 0]])) >= 4


@pytest.mark.parametrize("family,seed", SCENES[:3] + SCENES[-1:])
def test_every_type_every_filter_float64(family, seed):
    model, data = make_scene(family, seed)
    rng = np.random.default_rng(4000 + seed)
    for f in filter_sets(model, rng):
        pnt, vec, kind, target = aimed_rays(model, data, rng, 500)
        check_rays(model, data, pnt, vec, kind, "float64", f)


@pytest.mark.parametrize("seed", range(2))
@pytest.mark.parametrize("name", list(TYPES))
def test_per_type(name, seed):
    """Scenes of one type (plus a sphere where the type has no aim target), rays at its hard spots."""
    model, data = random_geom_scene(50 + seed, types=[name])
    code = TYPES[name]
    geoms = np.flatnonzero(model.geom_type == code)
    rng = np.random.default_rng(5000 + seed)
    pnt, vec, kind, target = aimed_rays(model, data, rng, 2000, geoms if name != "plane" else None)
    ref = check_rays(model, data, pnt, vec, kind, "float32", {})
    assert (model.geom_type[ref.geomid[ref.geomid >= 0]] == code).mean() > (0.1 if name == "plane" else 0.5)
    if seed == 0:
        sub = slice(0, 1000)
        check_rays(model, data, pnt[sub], vec[sub], kind[sub], "float64", {})


def test_aimed_rays_reach_their_features():
    """The generators are not vacuous: mj_ray (alone) hits the features they aim at."""
    model, data = random_geom_scene(7)
    rng = np.random.default_rng(7)
    pnt, vec, kind, target = aimed_rays(model, data, rng, 4000)
    model.geom_rgba[:, 3] = 1
    model.geom_matid[:] = -1
    ref = mj_ray_reference(model, data, pnt, vec)
    for name in ("aim", "inside", "box_edge", "cyl_rim", "capsule_seam", "mesh_edge", "hf_side"):
        sel = kind == K[name]
        if sel.sum() >= 10:
            assert (ref.geomid[sel] >= 0).mean() > 0.6, name
    inside = kind == K["inside"]
    assert (ref.geomid[inside] == target[inside]).mean() > 0.6


def test_scene_strict_accepts_all_eight_types():
    model = all_types_model()
    assert set(np.unique(model.geom_type)) == set(TYPES.values())
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        scene = rs.Scene(model, strict=True)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    scene.update(data)
    # straight down onto each geom
    pnt = np.array([[x, 0.01, 10.0] for x in range(6)])
    vec = np.tile([0.0, 0.0, -1.0], (6, 1))
    hits = scene.cast(pnt, vec)
    ref = mj_ray_reference(model, data, pnt, vec)
    assert compare(model, data, pnt, vec, hits, ref).ok


def test_scene_still_warns_for_sdf():
    """mj_ray hits an SDF geom (mesh-backed, no plugin) by ray marching; raysensor does not cast
    against SDFs and must say so."""
    model = sdf_model()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    assert mj_ray_reference(model, data, [3.0, 0, 0], [[-1.0, 0, 0]]).geomid[0] == 1  # mj_ray hits it
    with pytest.warns(UserWarning, match="sdf"):
        rs.Scene(model)
    with pytest.raises(ValueError, match="sdf"):
        rs.Scene(model, strict=True)


def test_flex_is_not_hit_by_mj_ray_and_not_warned():
    model = flex_model()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    ref = mj_ray_reference(model, data, [0.05, 0.05, 1.5], [[0.0, 0, -1]])
    assert ref.geomid[0] == -1  # the ray passes through the flex
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rs.Scene(model, strict=True)


def test_stale_rbound_after_size_change():
    """mj_ray 4.0.1 pre-tests geom_rbound: a geom enlarged at run time is clipped to its old
    bounding sphere; raysensor must give the same answers."""
    model, data = random_geom_scene(3)
    rng = np.random.default_rng(3)
    grow = np.flatnonzero(model.geom_type != mujoco.mjtGeom.mjGEOM_PLANE)[:6]
    model.geom_size[grow] *= 1.5
    pnt, vec, kind, target = aimed_rays(model, data, rng, 1500, grow)
    ref = check_rays(model, data, pnt, vec, kind, "float32", {})
    assert (ref.geomid >= 0).mean() > 0.3


DEGENERATE = textwrap.dedent("""
    import sys, numpy as np, mujoco
    sys.path.insert(0, "tests")
    from geom_scenes import all_types_model
    import raysensor as rs
    from raysensor.check import compare, mj_ray_reference
    cases = [("sphere", [0, 0, 0]), ("capsule", [0, None, None]), ("capsule", [None, 0, None]),
             ("capsule", [0, 0, 0]), ("ellipsoid", [0, 0, 0]), ("ellipsoid", [None, None, 0]),
             ("cylinder", [0, None, None]), ("cylinder", [None, 0, None]), ("box", [None, None, 0]),
             ("box", [0, 0, 0]), ("mesh", [0, 0, 0]), ("hfield", "hfield_size_0"), ("hfield", "hfield_z_0")]
    for name, how in cases:
        print("CASE", name, how, flush=True)
        model = all_types_model()
        gtype = getattr(mujoco.mjtGeom, "mjGEOM_" + name.upper())
        g = int(np.flatnonzero(model.geom_type == gtype)[0])
        others = np.arange(model.ngeom) != g  # only the degenerate geom is visible
        model.geom_rgba[others, 3] = 0
        model.geom_matid[others] = -1
        if how == "hfield_size_0":
            model.hfield_size[model.geom_dataid[g]] = 0
        elif how == "hfield_z_0":
            model.hfield_size[model.geom_dataid[g], 2:] = 0
        else:
            for k, v in enumerate(how):
                if v is not None:
                    model.geom_size[g, k] = v
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        rng = np.random.default_rng(0)
        c = data.geom_xpos[g]
        pnt = np.concatenate([c + [0, 0, 2.0] + rng.normal(size=(50, 3)) * [1e-3, 1e-3, 0], c + rng.normal(size=(50, 3)) * 2,
                              [c + [0, 0, 2.0], c + [2.0, 0, 0], c]])
        vec = np.concatenate([np.tile([0, 0, -1.0], (50, 1)), c - pnt[50:100], [[0, 0, -1.0], [-1.0, 0, 0], [0, 0, 1.0]]])
        ref = mj_ray_reference(model, data, pnt, vec)
        try:
            hits = rs.ray(model, data, pnt, vec)
        except ValueError as err:
            print("VALUEERROR", name, how, err, flush=True)
            continue
        cmp = compare(model, data, pnt, vec, hits, ref)
        print("OK" if cmp.ok else "MISMATCH", name, how, cmp.summary(), flush=True)
    print("DONE", flush=True)
""")


def test_degenerate_geoms_never_crash():
    """Zero sizes set at run time: raysensor gives mj_ray's answer or raises ValueError, and never
    crashes (run in a subprocess; mj_ray itself returns -1 or a point/flat hit, see the rules)."""
    out = subprocess.run([sys.executable, "-c", DEGENERATE], capture_output=True, text=True, timeout=300)
    lines = out.stdout.splitlines()
    assert out.returncode == 0, f"crashed after {lines[-1:]}: {out.stderr[-2000:]}"
    assert lines[-1] == "DONE"
    bad = [line for line in lines if line.startswith("MISMATCH")]
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("geom", ['type="sphere" size="0.3"', 'type="capsule" size="0.2 0.5"',
                                  'type="ellipsoid" size="0.2 0.4 0.6"', 'type="cylinder" size="0.3 0.4"',
                                  'type="box" size="0.1 0.5 0.3"', 'type="mesh" mesh="wedge"'])
def test_each_types_box_holds_what_mj_ray_hits(geom):
    """The box in a geom's frame that the culling tree turns into the world (kernels.types.GeomType.box,
    from geom_size; a mesh's is mj_ray's pre-test box) holds every point where mj_ray hits the geom,
    posed askew off the origin."""
    from raysensor.kernels.types import GEOM_TYPES

    model = mujoco.MjModel.from_xml_string(f"""<mujoco>
      <asset><mesh name="wedge" vertex="0 0 0  1 0 0  0 0.4 0  0 0 0.7  1 0 0.7  0 0.4 0.7  0.3 0.1 1"/></asset>
      <worldbody><body pos="0.4 -0.2 1" euler="30 50 -20"><geom {geom}/></body></worldbody></mujoco>""")
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    box = GEOM_TYPES[int(model.geom_type[0])].box(model.geom_size[:1])[0]
    if model.geom_type[0] == mujoco.mjtGeom.mjGEOM_SPHERE:
        assert np.isinf(box).all()  # a sphere is bounded by its sphere alone
        return
    rng = np.random.default_rng(0)
    hits = 0
    for _ in range(2000):
        pnt = data.geom_xpos[0] + 3.0 * rng.normal(size=3) / 1.7
        vec = data.geom_xpos[0] + rng.uniform(-0.6, 0.6, 3) - pnt
        t = mujoco.mj_ray(model, data, pnt, vec, None, 1, -1, np.zeros(1, np.int32))
        if t >= 0:
            hits += 1
            local = data.geom_xmat[0].reshape(3, 3).T @ (pnt + t * vec - data.geom_xpos[0])
            assert (np.abs(local) <= box + 1e-9).all(), (local, box)
    assert hits > 500
