"""The text's keys and effects (raysensor/mjcf/keys.py): the table in docs/mjcf.md is the module's."""

from raysensor import mjcf
from mjcf_scenes import no_callback_left  # noqa: F401 - autouse: each test leaves the sensor callback as it was


def test_readme_key_table_is_the_modules():
    from pathlib import Path

    readme = (Path(__file__).parent.parent / "docs" / "mjcf.md").read_text()
    assert mjcf.key_table() in readme
