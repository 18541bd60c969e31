"""raysensor bench latency prints each call against MuJoCo's and the camera's scaling to two threads."""

import re

from raysensor.cli import main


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
