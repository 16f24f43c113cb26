"""Replay references: saved, loaded and compared within their tolerances."""

from dr_stereo_ros.replay.references import (compare_to_reference, load_reference, save_reference,
                                             TOLERANCES)
import numpy as np
import pytest
from replay_bags import PERIOD, STAMP0


def test_reference_round_trip_and_tolerances(tmp_path):
    """References store a sub-sampled grid; small float noise passes, a real change fails."""
    rng = np.random.default_rng(0)
    stamps = [STAMP0, STAMP0 + PERIOD]
    frames = {name: {s: rng.uniform(1, 50, (6, 8)).astype(np.float32) for s in stamps}
              for name in ('disparity', 'uncertainty', 'depth')}
    frames['depth'][STAMP0][0, 0] = np.nan
    path = save_reference(tmp_path / 'r.npz', frames, stamps[:1], stride=2,
                          metadata={'weights': 'w.pt'})
    reference = load_reference(path)
    assert reference.images['disparity'].shape == (1, 3, 4)
    assert reference.metadata == {'weights': 'w.pt'}
    scores = compare_to_reference(frames, reference)
    assert all(v == 1.0 for per in scores.values() for v in per.values())
    noisy = {n: {s: a + np.float32(1e-5) for s, a in f.items()} for n, f in frames.items()}
    assert compare_to_reference(noisy, reference)['disparity'][STAMP0] == 1.0
    shifted = {n: {s: a + np.float32(0.01) for s, a in f.items()} for n, f in frames.items()}
    assert compare_to_reference(shifted, reference)['disparity'][STAMP0] == 0.0
    assert TOLERANCES['depth'].agreement(np.zeros((2, 2)), np.full((2, 2), np.nan)) == 0.0
    with pytest.raises(FileNotFoundError, match='make_sample_bags.py --references'):
        load_reference(tmp_path / 'missing.npz')
