"""raysensor bench speed runs end to end and reports what it measured."""

import re

from raysensor.cli import main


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
