"""The README's tour runs as it stands (issue 17: its last block failed on models without sensors)."""

import re
from pathlib import Path

README = (Path(__file__).parent.parent / "README.md").read_text()


def block(after: str) -> str:
    """The first ```python block after the heading ``after``."""
    return re.search(r"```python\n(.*?)```", README[README.index(after):], re.S).group(1)


def test_tour_runs():
    namespace = {}
    exec(compile(block("## A short tour"), "README tour", "exec"), namespace)
    ranges = namespace["data"].sensor("front_lidar").data
    assert ranges.shape == (5760,) and (ranges > 0).any()
    assert not namespace["sensors"].attached


def test_loop_and_model_file_snippets_run():
    for heading in ("### Rates, exclusion and body-mounted cameras", "### Rates and mounts in the model file"):
        exec(compile(block(heading), heading, "exec"), {})
