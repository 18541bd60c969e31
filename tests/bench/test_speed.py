"""raysensor bench speed runs end to end and reports what it measured."""

import re

from raysensor.bench.models import capsule_mesh, mesh_xml, star_prism_mesh
from raysensor.cli import main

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
    terrain = dict(re.findall(r"^\| (raysensor|mj_multiRay|Embree) +\| ([\d.]+) +\|", out.split("Height-field terrain alone")[1], re.M))
    assert float(terrain["raysensor"]) > 0 and float(terrain["mj_multiRay"]) > 0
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


def test_bench_speed_bad_model_arguments(tmp_path, capsys):
    path = tmp_path / "robot.xml"
    path.write_text(MESH_MODEL)
    assert main(["bench", "speed", "--model", str(path), "--camera", "nope"]) == 2
    assert "camera 'nope'" in capsys.readouterr().err
    assert main(["bench", "speed", "--model", str(tmp_path / "missing.xml")]) == 2
    assert "cannot load model" in capsys.readouterr().err
    assert main(["bench", "speed", "--camera", "front"]) == 2
    assert "--camera needs --model" in capsys.readouterr().err


def test_bench_speed_has_mujocos_camera_rangefinder(capsys):
    from raysensor.bench.speed import camera_rangefinder_model

    model = camera_rangefinder_model(10, 32, 24)
    assert model.sensor_dim[0] == 32 * 24  # one distance per pixel
