"""Tests of the evaluation pair sources."""

from dr_stereo_ros.data import sources
from dr_stereo_ros.data.synthetic import SyntheticConfig, SyntheticStereo
import numpy as np
import pytest

TINY = SyntheticConfig(height=32, width=48, max_disparity=12.0)


def test_default_source_is_the_motorcycle_pair():
    pairs, count = sources.open_pairs()
    pairs = list(pairs)
    assert count == 1 and pairs[0].name == 'motorcycle' and pairs[0].size == (500, 741)


def test_synthetic_validation_set_uses_its_own_seed():
    pairs, count = sources.open_pairs(dataset='synthetic', limit=2, synthetic_config=TINY)
    pairs = list(pairs)
    assert count == 2 and [p.name for p in pairs] == ['synthetic_0000', 'synthetic_0001']
    assert pairs[0].metadata['seed'] == sources.SYNTHETIC_VALIDATION_SEED != 0
    training = SyntheticStereo(TINY, length=2, seed=0).sample(0)
    assert not np.array_equal(training.left, pairs[0].left)
    again = next(sources.synthetic_pairs(1, config=TINY))
    np.testing.assert_array_equal(again.left, pairs[0].left)
    assert bool(pairs[0].valid.all())


def test_option_errors():
    with pytest.raises(ValueError, match='not both'):
        sources.open_pairs(pair='motorcycle', dataset='synthetic')
    with pytest.raises(ValueError, match='needs --root'):
        sources.open_pairs(dataset='eth3d')
    with pytest.raises(ValueError, match='unknown dataset'):
        sources.open_pairs(dataset='kitti')
    with pytest.raises(ValueError, match='unknown pair'):
        sources.open_pairs(pair='teddy')
