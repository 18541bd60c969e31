"""raysensor bench effects prints every variant against the bare cast."""

import re


def test_bench_effects_quick_prints_every_variant(capsys):
    from raysensor.bench.effects import effect_variants
    from raysensor.cli import main

    assert main(["bench", "effects", "--quick"]) == 0
    out = capsys.readouterr().out
    assert "Lidar, 4096 rays" in out and "DepthCamera, 64x48" in out
    assert "bare cast, ms" in out  # each variant timed against the bare cast in rounds of its own
    for name, count in [("no effects", 2), *((name, 2) for name in effect_variants())]:
        assert len(re.findall(rf"\| {re.escape(name)} +\|", out)) == count, name
