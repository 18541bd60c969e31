"""raysensor bench speed --mesh: real mesh models against the peers, and the moving robot's table."""

import re

import mujoco
import numpy as np

import raysensor as rs
from bench.test_speed import MESH_MODEL
from raysensor.cli import main


def test_bench_speed_of_real_mesh_models(tmp_path, capsys):
    """bench speed --mesh: the camera it adds sees the meshes, each peer that is installed gets a
    column (and one that is not a note), and the moving robot's per-frame table follows."""
    path = tmp_path / "robot.xml"
    path.write_text(MESH_MODEL)
    assert main(["bench", "speed", "--quick", "--repeat", "1", "--mesh", str(path)]) == 0
    out = capsys.readouterr().out
    header = next(line for line in out.splitlines() if line.startswith("| model"))
    row = next(line for line in out.splitlines() if line.startswith("| robot.xml"))
    cells = dict(zip([c.strip() for c in header.strip("|").split("|")], [c.strip() for c in row.strip("|").split("|")]))
    assert cells["geometry"] == "2 meshes, " + cells["geometry"].split(", ")[1]
    assert float(cells["raysensor, 2 threads (ms)"]) > 0 and float(cells["mj_multiRay (ms)"]) > 0
    for peer in ("Embree (Open3D)", "mujoco.Renderer depth"):
        assert f"{peer} (ms)" in cells or peer.split(" ")[0] in out.split(row)[1]  # a column, or a note
    moving = re.search(r"^\| robot\.xml +\| (\d+) +\| (\d+) +\| ([\d.]+)x +\| (\d+) +\| (\d+) +\|", out, re.M)
    assert moving and all(float(x) > 0 for x in moving.groups())
    from raysensor.bench.meshes import framing_camera

    model = framing_camera(str(path))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    hit = rs.DepthCamera(model, "raysensor_bench", 64, 48, bodyexclude=-1).render(data).geomid
    assert set(np.unique(hit[hit >= 0])) >= set(np.flatnonzero(model.geom_type == mujoco.mjtGeom.mjGEOM_MESH))


def test_mesh_groups_pick_what_is_framed_and_cast(tmp_path, capsys):
    """--mesh-groups: a mesh in group 5 (dm_control's dog keeps its bones there) is framed and cast only
    when its group is asked for; groups outside 0-5 are refused by name."""
    import pytest

    path = tmp_path / "robot.xml"
    path.write_text(MESH_MODEL.replace('mesh="star" pos', 'mesh="star" group="5" pos'))
    for flags, meshes in (([], 1), (["--mesh-groups", "0,5"], 2)):
        assert main(["bench", "speed", "--quick", "--repeat", "1", "--mesh", str(path), *flags]) == 0
        row = next(line for line in capsys.readouterr().out.splitlines() if line.startswith("| robot.xml"))
        assert f"| {meshes} meshes, " in row
    with pytest.raises(SystemExit):
        main(["bench", "speed", "--mesh", str(path), "--mesh-groups", "0,6"])
    assert "--mesh-groups" in capsys.readouterr().err


def test_the_height_field_triangles_given_to_embree_are_mj_rays():
    """The terrain line's Embree peer casts the field's top as these triangles: straight down onto any
    point, the triangle under it is at the height mj_ray hits."""
    from raysensor.bench.meshes import _hfield_triangles

    xml = """<mujoco><asset><hfield name="h" nrow="6" ncol="9" size="2 1.5 0.6 0.1"/></asset>
      <worldbody><geom type="hfield" hfield="h"/></worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    model.hfield_data[:] = np.random.default_rng(0).uniform(0, 1, 54)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    vert, face = _hfield_triangles(model, 0)
    assert len(face) == 2 * 5 * 8
    a, b, c = (vert[face[:, k]] for k in range(3))
    assert (np.cross(b - a, c - a)[:, 2] > 0).all()  # wound to face up, as mj_ray's
    rng = np.random.default_rng(1)
    xy = rng.uniform([-1.9, -1.4], [1.9, 1.4], (300, 2))
    geomid = np.zeros(1, np.int32)
    for x, y in xy:
        z = 2.0 - mujoco.mj_ray(model, data, np.array([x, y, 2.0]), np.array([0.0, 0, -1]), None, 1, -1, geomid)
        # the barycentric coordinates of (x, y) in each triangle's footprint: one holds it
        d = (b - a)[:, :2], (c - a)[:, :2]
        det = d[0][:, 0] * d[1][:, 1] - d[0][:, 1] * d[1][:, 0]
        p = np.array([x, y]) - a[:, :2]
        u = (p[:, 0] * d[1][:, 1] - p[:, 1] * d[1][:, 0]) / det
        v = (d[0][:, 0] * p[:, 1] - d[0][:, 1] * p[:, 0]) / det
        inside = (u >= -1e-12) & (v >= -1e-12) & (u + v <= 1 + 1e-12)
        k = np.flatnonzero(inside)[0]
        assert abs(a[k, 2] + u[k] * (b - a)[k, 2] + v[k] * (c - a)[k, 2] - z) < 1e-9
