"""Tests of the README's generated parameter table."""

from pathlib import Path

from dr_stereo_ros.processing import parameter_docs
from dr_stereo_ros.processing.parameters import PARAMETERS, ParameterSpec
import pytest

README = Path(__file__).resolve().parents[2] / 'README.md'


def test_readme_parameter_table_is_current():
    """README.md holds the table generated from the code's parameter table."""
    text = README.read_text(encoding='utf-8')
    assert parameter_docs.replace_table(text, parameter_docs.parameter_table()) == text, (
        'README.md parameter table is stale: run '
        'python -m dr_stereo_ros.processing.parameter_docs')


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


def test_replace_table_rewrites_only_between_the_markers(tmp_path):
    """The text around the markers is kept; a second run changes nothing."""
    spec = ParameterSpec('gain', 2, 'a | b', minimum=1)
    text = (f'intro\n{parameter_docs.BEGIN_MARKER}\nold\n{parameter_docs.END_MARKER}\n'
            'outro\n')
    table = parameter_docs.parameter_table([spec])
    new = parameter_docs.replace_table(text, table)
    assert new.startswith('intro\n') and new.endswith('\noutro\n')
    assert '| `gain` | `2` | 1 – ∞ | live | a \\| b |' in new and 'old' not in new
    assert parameter_docs.replace_table(new, table) == new
    path = tmp_path / 'README.md'
    path.write_text(text, encoding='utf-8')
    assert parameter_docs.main([str(path), '--check']) == 1
    assert parameter_docs.main([str(path)]) == 0
    assert parameter_docs.main([str(path), '--check']) == 0


def test_missing_markers_are_an_error():
    """Without both markers the generator says what to add."""
    with pytest.raises(ValueError, match='add them'):
        parameter_docs.replace_table('no table here\n', '| x |')
