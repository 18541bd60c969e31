"""raysensor bench accuracy prints every choice, family and geom type, writes its plot, and refuses a
model it cannot use."""

import sys

import pytest

from bench.test_hard_cases import CASES
from raysensor.bench.accuracy import CHOICES


def test_bench_accuracy_quick_prints_every_row(capsys, monkeypatch, tmp_path):
    from raysensor.cli import main

    monkeypatch.setitem(sys.modules, "matplotlib", None)  # the plot is optional
    assert main(["bench", "accuracy", "--quick", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    rows = {line.split("|")[1].strip(): line.split("|")[2:-1] for line in out.splitlines() if line.startswith("| ")}
    for choice in [*CHOICES, *(f"DepthCamera supersample={k}" for k in (1, 2, 3))]:
        assert choice in rows, out
    assert all(name in rows for name in CASES)
    for kind in ("plane", "hfield", "sphere", "capsule", "ellipsoid", "cylinder", "box", "mesh"):  # per-type table
        assert rows[kind][1].strip().startswith("0 wrong"), out  # the default: no wrong hits on any type
    default, textbook = rows["float32 stable (default)"], rows["float32 textbook"]
    assert default[2].strip() == "0" and default[5].strip() == "0"  # no wrong hits in the default
    assert int(textbook[5]) > 0  # the textbook quadratic fails hard cases
    assert "matplotlib is not installed" in out and not (tmp_path / "accuracy.png").exists()


def test_bench_accuracy_writes_the_plot(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    from raysensor.cli import main

    assert main(["bench", "accuracy", "--quick", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "accuracy.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bench_accuracy_refuses_a_bad_model(capsys, tmp_path):
    from raysensor.cli import main

    assert main(["bench", "accuracy", "--quick", str(tmp_path / "missing.xml")]) == 2
    (tmp_path / "blind.xml").write_text('<mujoco><worldbody><geom size="1"/></worldbody></mujoco>')
    assert main(["bench", "accuracy", "--quick", str(tmp_path / "blind.xml")]) == 2
    assert "has no camera" in capsys.readouterr().err
