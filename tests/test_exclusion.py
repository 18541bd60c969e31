"""What a sensor's rays skip (issue 17): per geom, never a whole body because one geom holds the
sensor, judged against mujoco.Renderer's depth (which culls back faces) and mj_ray."""

import json
import subprocess
import sys
import warnings

import mujoco
import numpy as np
import pytest

import raysensor as rs
from raysensor.check import compare, mj_ray_reference
from raysensor.inside import geoms_containing

W, H = 80, 60
VISUAL = f'<visual><global offwidth="{W}" offheight="{H}"/><map znear="0.001" zfar="50"/></visual>'


def box_mesh(boxes) -> tuple[str, str]:
    """MJCF ``vertex`` and ``face`` of closed boxes (lo, hi) in one mesh, faces wound outward."""
    verts, faces = [], []
    quads = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    for (x0, y0, z0), (x1, y1, z1) in boxes:
        k = len(verts)
        verts += [(x, y, z) for z in (z0, z1) for y in (y0, y1) for x in (x0, x1)]
        faces += [(k + q[0], k + q[i], k + q[i + 1]) for q in quads for i in (1, 2)]
    return " ".join(f"{c:g}" for v in verts for c in v), " ".join(str(i) for f in faces for i in f)


# ALOHA's overhead camera: on the world body, inside a closed camera-housing mesh of the world body
_v, _f = box_mesh([((-0.05, -0.05, -0.05), (0.05, 0.05, 0.05))])
HOUSING = f"""<mujoco>{VISUAL}<asset><mesh name="housing" vertex="{_v}" face="{_f}"/></asset>
<worldbody><geom name="floor" type="plane" size="5 5 0.1"/>
  <geom name="crate" type="box" size="0.3 0.3 0.3" pos="1.5 0 0.3"/>
  <geom name="housing" type="mesh" mesh="housing" pos="0 0 1.5"/>
  <camera name="overhead" pos="0 0 1.5" xyaxes="0 -1 0 0.6 0 0.8" resolution="{W} {H}"/>
  <body name="block" pos="1 0.8 0.4"><freejoint/><geom type="box" size="0.2 0.1 0.15" euler="0 0 30"/></body>
</worldbody></mujoco>"""

# a head camera in the recess of the face: outside the head mesh, inside its hull; the chest is on the
# same body
_v, _f = box_mesh([((-0.1, -0.1, -0.1), (0.0, 0.1, 0.1)), ((0.0, -0.1, -0.1), (0.1, -0.04, 0.1)),
                   ((0.0, 0.04, -0.1), (0.1, 0.1, 0.1))])
RECESS = f"""<mujoco>{VISUAL}<asset><mesh name="head" vertex="{_v}" face="{_f}"/></asset>
<worldbody><geom name="floor" type="plane" size="5 5 0.1"/>
  <body name="torso" pos="0 0 1"><freejoint/>
    <geom name="chest" type="box" size="0.15 0.2 0.25" pos="0.25 0 -0.4"/>
    <geom name="head" type="mesh" mesh="head"/>
    <camera name="face" pos="0.05 0 0" xyaxes="0 -1 0 0.5 0 0.866" resolution="{W} {H}"/>
  </body></worldbody></mujoco>"""

RENDER = r"""
import json, os, sys
os.environ.setdefault("MUJOCO_GL", "egl")
import mujoco
model = mujoco.MjModel.from_xml_string(sys.stdin.read())
data = mujoco.MjData(model)
mujoco.mj_forward(model, data)
try:
    renderer = mujoco.Renderer(model, model.cam_resolution[0][1], model.cam_resolution[0][0])
except Exception as err:
    print(json.dumps({"no_gl": repr(err)}))
    sys.exit(0)
renderer.enable_depth_rendering()
renderer.update_scene(data, 0)
print(json.dumps({"depth": renderer.render().tolist()}))
"""


def posed(xml: str) -> tuple[mujoco.MjModel, mujoco.MjData]:
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def renderer_depth(xml: str) -> np.ndarray:
    run = subprocess.run([sys.executable, "-c", RENDER], input=xml, capture_output=True, text=True, timeout=120)
    if run.returncode != 0 or "no_gl" in run.stdout:
        pytest.skip(f"no OpenGL context for mujoco.Renderer (EGL): {(run.stdout + run.stderr)[-300:]}")
    return np.array(json.loads(run.stdout.splitlines()[-1])["depth"])


def agreement(model: mujoco.MjModel, depth: np.ndarray, gl: np.ndarray) -> float:
    """The share of pixels where the depths agree (both empty: the renderer's far plane)."""
    empty = gl > 0.99 * model.vis.map.zfar * model.stat.extent
    return float(np.mean(np.where(empty, np.isinf(depth), np.abs(depth - gl) <= 1e-3 * gl + 1e-4)))


@pytest.mark.parametrize("xml, skipped", [(HOUSING, ["housing"]), (RECESS, [])], ids=["housing", "recess"])
def test_auto_agrees_with_mujoco_renderer(xml, skipped):
    """The housing camera once skipped the world body (floor and crate gone: 8% of pixels agreed),
    the recess camera the torso body (its chest gone: 35%)."""
    gl = renderer_depth(xml)
    model, data = posed(xml)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        cam = rs.DepthCamera(model, 0)
        depth = cam.render(data).depth
        cam.render(data)
    assert [model.geom(g).name for g in cam.excluded_geoms(data)] == skipped
    assert len(caught) == len(skipped) and all(name in str(w.message) for w in caught for name in skipped)
    assert agreement(model, depth, gl) >= 0.99
    if skipped:  # without exclusion the camera sees the inside of its housing
        assert agreement(model, rs.DepthCamera(model, 0, bodyexclude=-1).render(data).depth, gl) < 0.01


def test_auto_is_mj_ray_without_the_geoms_holding_the_sensor():
    model, data = posed(HOUSING)
    lidar = rs.Lidar(model, camera="overhead", pattern=rs.patterns.spinning(8, (-60, 10), 90))
    scan = lidar.scan(data)
    pos, rot = data.cam_xpos[0], data.cam_xmat[0].reshape(3, 3)
    vec = lidar.pattern.directions @ rot.T
    ref = mj_ray_reference(model, data, pos, vec, geomexclude=lidar.excluded_geoms(data))
    hits = rs.RayHits(np.where(scan.hit, scan.range, -1), scan.geomid, scan.normal)
    assert compare(model, data, pos, vec, hits, ref).ok
    assert np.any(scan.geomid == model.geom("floor").id) and not np.any(scan.geomid == model.geom("housing").id)


def test_mesh_inside_by_its_triangles_not_its_hull():
    model, data = posed(RECESS)
    head = model.geom("head").id
    body = data.xpos[model.body("torso").id]  # the mesh's own coordinates about it
    inside = [body + p for p in ([-0.05, 0, 0], [0.05, -0.07, 0], [0.05, 0.07, 0.09], [-0.01, 0, 0])]
    outside = [body + p for p in ([0.05, 0, 0], [0.09, 0, 0.05], [0.11, -0.07, 0], [0.05, 0.02, -0.09])]
    assert all(head in geoms_containing(model, data, p) for p in inside)
    assert not any(head in geoms_containing(model, data, p) for p in outside)
    # mj_ray agrees: from inside, every way out meets the mesh; the recess opens forward
    for p in outside[:2]:
        assert mujoco.mj_rayMesh(model, data, head, p, np.array([1.0, 0, 0]), None) < 0


def test_height_field_inside_by_its_cells():
    """Below the cell's two triangles as mj_ray casts them (not a bilinear patch): an upward ray from
    a point in the footprint between base and top meets the surface exactly when the point is inside."""
    model, data = posed("""<mujoco><asset><hfield name="h" nrow="4" ncol="5" size="1 1.5 0.5 0.1"
        elevation="0 0 0 0 0  0 1 .5 0 .2  0 .3 0 .9 0  1 0 0 .4 0"/></asset>
        <worldbody><geom name="terrain" type="hfield" hfield="h" pos="0.3 0.2 0.1" euler="0 0 20"/></worldbody></mujoco>""")
    rng = np.random.default_rng(0)
    up = np.array([0.0, 0, 1])
    rot, centre = data.geom_xmat[0].reshape(3, 3), data.geom_xpos[0]
    flips = 0
    for _ in range(2000):
        local = rng.uniform([-0.99, -1.49, 0.0], [0.99, 1.49, 0.5])
        point = centre + rot @ local
        below = mujoco.mj_rayHfield(model, data, 0, point, up, None) >= 0
        flips += (0 in geoms_containing(model, data, point)) != below
    assert flips == 0


def test_body_lists_subtree_and_geoms():
    model, data = posed("""<mujoco><worldbody><geom name="floor" type="plane" size="0 0 1"/>
      <body name="robot" pos="0 0 0.5"><freejoint/><geom name="base" type="box" size="0.3 0.3 0.1"/>
        <site name="lidar" pos="0 0 0.35"/>
        <body name="arm" pos="0.3 0 0.2"><geom name="arm" type="capsule" size="0.04 0.2" euler="0 60 0"/>
          <body name="hand" pos="0.2 0 0.1"><geom name="hand" type="sphere" size="0.08"/></body></body>
        <geom name="mast" type="cylinder" size="0.02 0.2" pos="0 0 0.1"/></body>
      <geom name="wall" type="box" size="0.1 2 1" pos="2 0 1"/></worldbody></mujoco>""")
    pattern = rs.patterns.spinning(16, (-85, 30), 180)
    ids = {n: model.geom(n).id for n in ("floor", "base", "arm", "hand", "mast", "wall")}

    def seen(**kw):
        return set(np.unique(rs.Lidar(model, "lidar", pattern, **kw).scan(data).geomid)) - {-1}

    assert seen(bodyexclude=-1) >= {ids["arm"], ids["hand"], ids["mast"], ids["floor"], ids["wall"]}
    assert ids["mast"] in seen()  # the site sits above the mast: "auto" skips nothing
    assert not seen(subtree="robot") & {ids["base"], ids["arm"], ids["hand"], ids["mast"]}
    assert ids["arm"] not in seen(bodyexclude=["arm", "hand"]) and ids["hand"] not in seen(bodyexclude=["arm", "hand"])
    assert ids["mast"] in seen(bodyexclude="arm")
    only = seen(bodyexclude=-1, geomexclude=["mast", ids["arm"]])
    assert ids["mast"] not in only and ids["arm"] not in only and ids["hand"] in only
    lidar = rs.Lidar(model, "lidar", pattern, subtree="robot", geomexclude=["wall"])
    assert list(lidar.excluded_geoms(data)) == sorted(ids[n] for n in ("base", "arm", "hand", "mast", "wall"))
    scan = lidar.scan(data)
    pos, vec = data.site_xpos[0], pattern.directions @ data.site_xmat[0].reshape(3, 3).T
    ref = mj_ray_reference(model, data, pos, vec, geomexclude=lidar.excluded_geoms(data))
    assert compare(model, data, pos, vec, rs.RayHits(np.where(scan.hit, scan.range, -1), scan.geomid, scan.normal),
                   ref).ok


def test_min_range_drops_near_hits():
    model, data = posed(RECESS)
    cam = rs.DepthCamera(model, 0, 16, 12)
    near = rs.DepthCamera(model, 0, 16, 12, min_range=0.5)
    full, cut = cam.render(data), near.render(data)
    close = np.isfinite(full.range) & (full.range < 0.5)
    assert close.any() and (~close & np.isfinite(full.range)).any()
    assert np.all(np.isinf(cut.range[close])) and np.all(cut.geomid[close] == -1)
    np.testing.assert_array_equal(cut.range[~close], full.range[~close])


@pytest.mark.parametrize("kw, error, words", [
    (dict(bodyexclude="nobody"), ValueError, "bodyexclude: the model has no body named 'nobody'"),
    (dict(bodyexclude=[0, 99]), ValueError, "bodyexclude: body id 99"),
    (dict(bodyexclude=1.5), TypeError, "bodyexclude"),
    (dict(subtree=[1]), TypeError, "subtree"),
    (dict(subtree="nobody"), ValueError, "subtree: the model has no body"),
    (dict(geomexclude=["lens"]), ValueError, "geomexclude: the model has no geom named 'lens'"),
    (dict(geomexclude=5), ValueError, "geomexclude: geom id 5"),
    (dict(min_range=-1.0), ValueError, "min_range"),
])
def test_bad_exclusions_are_refused(kw, error, words):
    model, _ = posed(RECESS)
    with pytest.raises(error, match=words):
        rs.DepthCamera(model, 0, 8, 6, **kw)
