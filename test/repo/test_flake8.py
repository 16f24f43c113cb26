"""Lint the package with ament_flake8 (ament's flake8 settings), as ROS packages do."""

from pathlib import Path

from ament_flake8.main import main_with_errors
import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    """No flake8 errors with ament's configuration."""
    paths = [str(ROOT / p) for p in ('dr_stereo_ros', 'test', 'setup.py', 'scripts')]
    rc, errors = main_with_errors(argv=paths)
    assert rc == 0, f'Found {len(errors)} code style errors / warnings:\n' + '\n'.join(errors)
