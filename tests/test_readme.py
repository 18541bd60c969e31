"""The README's Python blocks run as shown, in order as one script, on the demo scene it names
(issue 17: the tour's last block failed on any model without declared sensors)."""

import re
from pathlib import Path

README = (Path(__file__).parent.parent / "README.md").read_text()


def test_python_blocks_run_in_order():
    namespace = {}
    blocks = list(re.finditer(r"```python\n(.*?)```", README, re.S))
    assert len(blocks) >= 9
    for k, block in enumerate(blocks):
        line = README[:block.start()].count("\n") + 2
        exec(compile(block.group(1), f"README.md:{line}", "exec"), namespace)
        if k == 0:  # the tour
            ranges = namespace["data"].sensor("front_lidar").data
            assert ranges.shape == (5760,) and (ranges > 0).any() and not namespace["sensors"].attached
