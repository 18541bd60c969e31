"""raysensor bench speed runs end to end and reports what it measured."""

import re

import mujoco
import numpy as np

import raysensor as rs
from raysensor.cli import main
from raysensor.models import capsule_mesh, mesh_xml, star_prism_mesh

RATE = r"([\d.]+) / ([\d.]+)"
ROBOT_ROW = (rf"^\| ([a-z][^|]*?) +\| ([^|]+?) +\| {RATE} +\| {RATE} +\| ([\d.]+)x +\| ([\d.]+) +\| ([\d.]+)% +"
             rf"\| (?:{RATE}|-) +\| (?:{RATE}|-) +\| (?:([\d.]+)x|-) +\|")


def _robot_rows(out: str) -> list[tuple]:
    return re.findall(ROBOT_ROW, out, re.M)


def test_bench_speed_quick(capsys):
    assert main(["bench", "speed", "--quick"]) == 0
    out = capsys.readouterr().out
    rows = re.findall(r"^\| (\d+) +\| ([\d.]+) / ([\d.]+) +\| ([\d.]+) / ([\d.]+) +\| ([\d.]+)x +\| ([\d.]+) +\| ([\d.]+)%",
                      out, re.M)
    assert [r[0] for r in rows] == ["10", "100"]
    for _, best, median, peer_best, peer_median, ratio, tests, same in rows:
        assert float(best) >= float(median) > 0 and float(peer_best) >= float(peer_median) > 0
        assert float(same) > 99.9  # the same geoms as mj_multiRay but at silhouettes
    assert float(rows[0][6]) < 10  # culled: fewer tests than the 10 of brute force
    assert float(rows[1][6]) < 20  # and far fewer than the 100 of brute force
    assert "scans/s" in out and "worlds" in out

    robots = {r[0]: r for r in _robot_rows(out)}
    assert list(robots) == ["capsule robots", "height-field terrain + robots", "mesh robots"]
    assert "capsule" in robots["capsule robots"][1] and "box" in robots["capsule robots"][1]
    assert "hfield" in robots["height-field terrain + robots"][1]
    assert "triangles" in robots["mesh robots"][1]
    for name, geoms, best, median, peer_best, peer_median, ratio, tests, same, *warp in robots.values():
        assert float(best) >= float(median) > 0 and float(peer_best) >= float(peer_median) > 0
        assert float(same) > 99.9, name
        assert 0 < float(tests) < 5, name  # culled: a few geom tests per ray, not one per geom
        assert all(warp) == (name == "mesh robots"), name  # the Warp peer runs on the all-mesh scene only
    warp = robots["mesh robots"][9:]
    assert float(warp[0]) >= float(warp[1]) > 0 and float(warp[2]) >= float(warp[3]) > 0 and float(warp[4]) > 0
    assert re.search(r"mesh robots: Warp's mesh_query_ray hits the same geom as raysensor on (9\d|100)\.", out)


MESH_MODEL = f"""<mujoco><asset>{mesh_xml("link", capsule_mesh(0.1, 0.3))}{mesh_xml("star", star_prism_mesh(5, 0.4, 0.2, 0.1))}
  </asset><worldbody><geom type="plane" size="0 0 1"/>
  <body pos="2 0 0.5"><freejoint/><geom type="mesh" mesh="link"/><geom type="mesh" mesh="star" pos="0.5 0.5 0"/></body>
  <camera name="side" pos="0 -3 1" xyaxes="1 0 0 0 0 1"/>
  <camera name="front" pos="-1 0 0.8" xyaxes="0 -1 0 0 0 1"/></worldbody></mujoco>"""


def test_bench_speed_of_a_model_file(tmp_path, capsys):
    path = tmp_path / "robot.xml"
    path.write_text(MESH_MODEL)
    assert main(["bench", "speed", "--quick", "--model", str(path)]) == 0
    out = capsys.readouterr().out
    rows = _robot_rows(out)
    assert [r[0] for r in rows] == ["robot.xml (side)"]  # the first camera by default
    assert "1 plane, 2 mesh" in rows[0][1] and all(rows[0][9:])  # all meshes and planes: the Warp peer runs
    assert "sphere" not in out  # only the user's model
    assert main(["bench", "speed", "--quick", "--model", str(path), "--camera", "front"]) == 0
    assert [r[0] for r in _robot_rows(capsys.readouterr().out)] == ["robot.xml (front)"]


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
    from raysensor.bench import framing_camera

    model = framing_camera(str(path))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    hit = rs.DepthCamera(model, "raysensor_bench", 64, 48, bodyexclude=-1).render(data).geomid
    assert set(np.unique(hit[hit >= 0])) >= set(np.flatnonzero(model.geom_type == mujoco.mjtGeom.mjGEOM_MESH))


def test_bench_speed_bad_model_arguments(tmp_path, capsys):
    path = tmp_path / "robot.xml"
    path.write_text(MESH_MODEL)
    assert main(["bench", "speed", "--model", str(path), "--camera", "nope"]) == 2
    assert "camera 'nope'" in capsys.readouterr().err
    assert main(["bench", "speed", "--model", str(tmp_path / "missing.xml")]) == 2
    assert "cannot load model" in capsys.readouterr().err
    assert main(["bench", "speed", "--camera", "front"]) == 2
    assert "--camera needs --model" in capsys.readouterr().err


def test_bench_latency_quick(capsys):
    assert main(["bench", "latency", "--quick"]) == 0
    out = capsys.readouterr().out
    rows = re.findall(r"^\| ([A-Za-z][^|]*?) +\| ([\d.]+) +\| (m[^|]*?) +\| ([\d.]+) +\| ([\d.]+)x +\| ([^|]*?) +\|", out, re.M)
    assert [r[0].split(",")[0] for r in rows] == ["Scene.cast", "Lidar.scan", "rs.ray", "rs.ray", "Rangefinders"]
    for what, ours, peer, theirs, ratio, target in rows:
        assert float(ours) > 0 and float(theirs) > 0, what
        assert abs(float(ratio) - float(ours) / float(theirs)) < 0.05 * float(ratio) + 0.01, what
        assert target == "-" or target.endswith(("met", "not met")), what
    scaling = re.findall(r"^\| ([a-z0-9 ]+?) +\| ([\d.]+) +\| ([\d.]+) +\| ([\d.]+)x +\|", out, re.M)
    assert [s[0] for s in scaling] == ["10 spheres", "100 spheres", "capsule robots"]


def test_bench_speed_has_mujocos_camera_rangefinder(capsys):
    from raysensor.bench import camera_rangefinder_model

    model = camera_rangefinder_model(10, 32, 24)
    assert model.sensor_dim[0] == 32 * 24  # one distance per pixel
def test_bench_sensors_quick(capsys):
    """bench sensors prints mj_step alone, with the sensors by hand and attached, for both variants (no timing
    is judged: the machine is shared)."""
    assert main(["bench", "sensors", "--quick", "--repeat", "1"]) == 0
    out = capsys.readouterr().out
    rows = re.findall(r"^\| (no effects|RangeNoise \+ Dropout) +\| (mj_step[^|]*?) +\| ([\d.]+) +\| ([+-]\d+) us", out, re.M)
    assert [(v, n) for v, n, *_ in rows] == [(v, n) for v in ("no effects", "RangeNoise + Dropout") for n in (
        "mj_step alone", "mj_step + the sensors by hand", "mj_step, sensors attached")]
    assert all(float(ms) > 0 for *_, ms, _ in rows)
