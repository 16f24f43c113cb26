"""Tests of the README's generated tables (parameters and results): scripts/readme_tables.py."""

from pathlib import Path

from dr_stereo_ros.processing.parameters import PARAMETERS, ParameterSpec
import pytest
import readme_tables  # scripts/ is on pytest's path (setup.cfg)

README = Path(__file__).resolve().parent.parent / 'README.md'


def test_readme_tables_are_current():
    """README.md holds the tables generated from the parameter table and the registry."""
    text = README.read_text(encoding='utf-8')
    assert readme_tables.render_readme(text) == text, (
        'a generated table in README.md is stale: run python scripts/readme_tables.py')


def test_parameter_table_has_one_row_per_parameter_with_its_values():
    """Every parameter is a row: default, range or choices, live or read-only."""
    rows = readme_tables.parameter_table().splitlines()[2:]
    assert [row.split('`')[1] for row in rows] == [spec.name for spec in PARAMETERS]
    by_name = {row.split('`')[1]: row for row in rows}
    assert by_name['downscale'].startswith('| `downscale` | `1.0` | 0.05 – 1 | live |')
    assert '| `raw`, `compressed` | read-only |' in by_name['image_transport']
    assert by_name['checkpoint'].startswith("| `checkpoint` | `''` | string | read-only |")
    assert by_name['publish_points'].startswith('| `publish_points` | `false` | bool | live |')
    assert '| 0 – 1000000 |' in by_name['max_depth']


def test_replace_section_rewrites_only_between_the_markers(tmp_path):
    """The text around the markers is kept; a second run changes nothing."""
    table = readme_tables.GeneratedTable(
        'parameters',
        lambda: readme_tables.parameter_table([ParameterSpec('gain', 2, 'a | b', minimum=1)]))
    text = f'intro\n{table.begin_marker}\nold\n{table.end_marker}\noutro\n'
    new = readme_tables.replace_section(text, table)
    assert new.startswith('intro\n') and new.endswith('\noutro\n')
    assert '| `gain` | `2` | 1 – ∞ | live | a \\| b |' in new and 'old' not in new
    assert readme_tables.replace_section(new, table) == new


def test_main_checks_and_rewrites_a_copy(tmp_path):
    """--check exits 1 on a stale copy, a plain run fixes it, then --check passes."""
    text = README.read_text(encoding='utf-8')
    results = readme_tables.TABLES[1]
    start = text.index(results.begin_marker) + len(results.begin_marker)
    stale = text[:start] + '\n| stale |\n' + text[text.index(results.end_marker):]
    path = tmp_path / 'README.md'
    path.write_text(stale, encoding='utf-8')
    assert readme_tables.main([str(path), '--check']) == 1
    assert readme_tables.main([str(path)]) == 0
    assert readme_tables.main([str(path), '--check']) == 0
    assert path.read_text(encoding='utf-8') == text


def test_missing_markers_are_an_error():
    """Without both markers the generator says what to add."""
    with pytest.raises(ValueError, match='add them around the results table'):
        readme_tables.replace_section('no table here\n', readme_tables.TABLES[1])
