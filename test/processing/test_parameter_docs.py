"""Tests of the rendered parameter table (the README's copy: test_readme_tables)."""

from dr_stereo_ros.processing import parameter_docs
from dr_stereo_ros.processing.parameters import PARAMETERS


def test_table_has_one_row_per_parameter_with_its_values():
    """Every parameter is a row: default, range or choices, live or read-only."""
    rows = parameter_docs.parameter_table().splitlines()[2:]
    assert [row.split('`')[1] for row in rows] == [spec.name for spec in PARAMETERS]
    by_name = {row.split('`')[1]: row for row in rows}
    assert by_name['downscale'].startswith('| `downscale` | `1.0` | 0.05 – 1 | live |')
    assert '| `raw`, `compressed` | read-only |' in by_name['image_transport']
    assert by_name['checkpoint'].startswith("| `checkpoint` | `''` | string | read-only |")
    assert by_name['publish_points'].startswith('| `publish_points` | `false` | bool | live |')
    assert '| 0 – 1000000 |' in by_name['max_depth']
