"""Tests of the plain-text --help built from reStructuredText docstrings."""

from dr_stereo_ros.commands import bench, calibrate
from dr_stereo_ros.commands import evaluate as eval_cli
from dr_stereo_ros.commands import export as export_cli
from dr_stereo_ros.commands import train as train_cli
from dr_stereo_ros.help_text import doc_description, plain_text
import pytest

DOC = """
``dr-tool``: does :class:`~pkg.Thing` things with
`interpreted` text.

Examples::

    dr-tool --flag ``quoted``

A list follows.

::

    indented literal
"""


def test_markup_is_removed_and_layout_kept():
    """Literals, roles and interpreted text keep their text; '::' reads ':'."""
    text = plain_text(DOC)
    assert '`' not in text and '::' not in text
    assert 'dr-tool: does Thing things with\ninterpreted text.' in text
    assert 'Examples:\n\n    dr-tool --flag quoted\n' in text
    assert 'A list follows.\n\n\n    indented literal\n' in text


def test_description_is_the_first_paragraph_on_one_line():
    """The summary joins its lines; no docstring gives no description."""
    assert doc_description(DOC) == 'dr-tool: does Thing things with interpreted text.'
    assert doc_description(None) is None
    assert doc_description('  \n ') is None
    assert doc_description('Plain words.') == 'Plain words.'


@pytest.mark.parametrize('module, prog', [
    (eval_cli, 'dr-stereo-eval'), (train_cli, 'dr-stereo-train'), (bench, 'dr-stereo-bench'),
    (export_cli, 'dr-stereo-export'), (calibrate, 'dr-stereo-calibrate')])
def test_cli_descriptions_have_no_markup(module, prog):
    """The tools' --help starts with their name and a clean summary."""
    parser = module.build_parser()
    assert parser.description.startswith(f'{prog}: ')
    assert '`' not in parser.format_help()
