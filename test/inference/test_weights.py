"""Tests of the weights registry against the shipped files' own metadata."""

from dr_stereo_ros.inference import BUNDLED_WEIGHTS, StereoEstimator, Weights
from dr_stereo_ros.inference.weights import results_table
from dr_stereo_ros.model.checkpoint import preset_name, read_checkpoint
from dr_stereo_ros.model.config import DRStereoConfig
import pytest


@pytest.mark.parametrize('member', list(Weights), ids=lambda member: member.name)
def test_registry_matches_the_file_metadata(member):
    """Each entry's file exists, has its preset, and its scores are those recorded at export."""
    info = member.info
    assert info.path.is_file(), f'{info.path} is missing'
    checkpoint = read_checkpoint(info.path)
    metadata = checkpoint['metadata']
    config = DRStereoConfig(**checkpoint['config'])
    assert preset_name(config) == info.preset
    metrics, motorcycle = info.metrics, metadata['motorcycle']
    assert metrics.synthetic_bad2 == pytest.approx(metadata['validation']['val_bad2'], abs=1e-4)
    assert metrics.synthetic_epe == pytest.approx(metadata['validation']['val_epe'], abs=5e-3)
    for field, key, tolerance in (('motorcycle_bad2', 'bad2', 1e-4),
                                  ('motorcycle_epe', 'epe', 5e-3),
                                  ('motorcycle_density', 'density', 5e-3),
                                  ('motorcycle_auc', 'auc', 5e-4),
                                  ('motorcycle_oracle_auc', 'oracle_auc', 5e-4),
                                  ('motorcycle_random_auc', 'random_auc', 5e-4),
                                  ('sgbm_bad2', 'sgbm_bad2', 1e-4),
                                  ('sgbm_epe', 'sgbm_epe', 5e-3),
                                  ('sgbm_density', 'sgbm_density', 5e-4)):
        assert getattr(metrics, field) == pytest.approx(motorcycle[key], abs=tolerance), field
    assert any(info.file_name in step for step in info.recipe), 'the recipe writes the file'


def test_default_is_an_alias_and_what_from_pretrained_loads():
    """Weights.DEFAULT is one of the members, and the bundled path is its file."""
    assert Weights.DEFAULT in list(Weights)
    assert BUNDLED_WEIGHTS == Weights.DEFAULT.info.path
    estimator = StereoEstimator.from_pretrained(Weights.DEFAULT, precision='fp32')
    assert estimator.config == DRStereoConfig(**read_checkpoint(BUNDLED_WEIGHTS)['config'])


def test_parse_names_the_choices():
    """Names parse case-insensitively; a wrong one lists the valid names."""
    assert Weights.parse('default') is Weights.DEFAULT
    assert Weights.parse('lite-imagenet') is Weights.LITE_IMAGENET
    with pytest.raises(ValueError, match='lite_imagenet'):
        Weights.parse('nope')


def test_results_table_rows():
    """The table has one row per entry plus SGBM, with the values as percentages."""
    lines = results_table().splitlines()
    members = list(Weights)
    assert members[0] is Weights.DEFAULT and Weights.FAST in members
    assert len(lines) == 3 + len(members)
    for line, member in zip(lines[2:], members):
        assert line.startswith(f'| {member.info.title} |')
        assert f'**{100 * member.info.metrics.motorcycle_bad2:.1f} %**' in line
        assert f'| {member.info.timing.milliseconds:.0f} |' in line
    metrics = Weights.DEFAULT.info.metrics
    assert lines[-1].startswith('| OpenCV SGBM')
    assert f'{100 * metrics.sgbm_bad2:.1f} %' in lines[-1]
