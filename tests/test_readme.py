"""The README's Python blocks, then those of docs/ in the README's order, run as shown, in order as
one script, on the demo scene the README names (blocks marked ``py`` instead of ``python`` need
what a test cannot assume: a ROS node, an OpenGL context)."""

import re
from pathlib import Path

ROOT = Path(__file__).parent.parent
PAGES = ["README.md", *(f"docs/{name}.md" for name in
                        ("scene", "sensors", "effects", "loop", "mjcf", "cli", "semantics", "numerics", "benchmarks"))]


def test_python_blocks_run_in_order(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the files the blocks write
    namespace = {}
    blocks = [(page, text, block) for page in PAGES for text in [(ROOT / page).read_text()]
              for block in re.finditer(r"```python\n(.*?)```", text, re.S)]
    assert len(blocks) >= 9
    for k, (page, text, block) in enumerate(blocks):
        line = text[:block.start()].count("\n") + 2
        exec(compile(block.group(1), f"{page}:{line}", "exec"), namespace)
        if k == 0:  # the tour
            ranges = namespace["data"].sensor("front_lidar").data
            assert ranges.shape == (5760,) and (ranges > 0).any() and not namespace["sensors"].attached


def test_the_readme_lists_every_page():
    readme = (ROOT / "README.md").read_text()
    assert all(f"({page})" in readme for page in PAGES[1:])
    assert sorted(p.name for p in (ROOT / "docs").glob("*.md")) == sorted(Path(p).name for p in PAGES[1:])
