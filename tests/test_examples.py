"""Every example runs to completion as a script (`python examples/NAME.py`)."""

import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = sorted((Path(__file__).parent.parent / "examples").glob("*.py"))


def test_there_are_examples():
    assert {"mobile_base_lidar.py", "regression_vs_mj_ray.py"} <= {p.name for p in EXAMPLES}


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.name)
def test_example_runs(path, tmp_path):
    done = subprocess.run([sys.executable, str(path)], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, f"{path.name} exited {done.returncode}:\n{done.stdout[-2000:]}\n{done.stderr[-2000:]}"
    assert done.stdout.strip(), f"{path.name} printed nothing"


def test_regression_example_passes_on_a_humanoid(tmp_path):
    """The example judges the lidar with the tolerance model: it passes on a humanoid-like model whose
    turned sites made the exact comparison fail by one ulp."""
    from humanoid import HUMANOID_XML

    model = tmp_path / "humanoid.xml"
    model.write_text(HUMANOID_XML)
    path = Path(__file__).parent.parent / "examples" / "regression_vs_mj_ray.py"
    done = subprocess.run([sys.executable, str(path), str(model)], cwd=tmp_path, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-2000:]
    assert "3 passed, 0 failed" in done.stdout
