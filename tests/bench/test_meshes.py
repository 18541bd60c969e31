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
