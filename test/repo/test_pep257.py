"""Docstring style check with ament_pep257, as ROS packages do."""

from pathlib import Path

from ament_pep257.main import main
import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    """The package's docstrings follow ament's pep257 settings."""
    rc = main(argv=[str(ROOT / 'dr_stereo_ros'), str(ROOT / 'test')])
    assert rc == 0, 'Found code style errors / warnings'
