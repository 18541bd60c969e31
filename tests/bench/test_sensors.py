"""raysensor bench sensors prints the cost per step of declared sensors."""

import re

from raysensor.cli import main


def test_bench_sensors_quick(capsys):
    """bench sensors prints mj_step alone, with the sensors by hand and attached, for both variants (no timing
    is judged: the machine is shared)."""
    assert main(["bench", "sensors", "--quick", "--repeat", "1"]) == 0
    out = capsys.readouterr().out
    rows = re.findall(r"^\| (no effects|RangeNoise \+ Dropout) +\| (mj_step[^|]*?) +\| ([\d.]+) +\| ([+-]\d+) us", out, re.M)
    assert [(v, n) for v, n, *_ in rows] == [(v, n) for v in ("no effects", "RangeNoise + Dropout") for n in (
        "mj_step alone", "mj_step + the sensors by hand", "mj_step, sensors attached")]
    assert all(float(ms) > 0 for *_, ms, _ in rows)
