"""
The bundled weights' calibrated uncertainty on synthetic held-out pairs.

The map was fitted on other seeds (:mod:`~dr_stereo_ros.evaluation.calibration_data`);
these pairs are each domain's held-out ones. The per-frame error-rate gate must keep
its promise: at most 1.5x the target. The fit is deliberately conservative (an upper
bound for unseen scenes, docs/uncertainty.md), so on these synthetic domains the
achieved rate sits below the target, far below at 2 % (measured 0.46 %, 0.23x); the
lower bounds only check that the gate is not vacuous.
"""

from dr_stereo_ros.evaluation.calibration_data import domain_pairs, SyntheticDomain
from dr_stereo_ros.evaluation.metrics import valid_ground_truth
from dr_stereo_ros.inference import BUNDLED_WEIGHTS, error_rate_gate, StereoEstimator
import numpy as np
import pytest
import torch

#: Held-out pairs per domain (a few seconds of CPU in all).
PAIRS = {SyntheticDomain.STANDARD: 4, SyntheticDomain.PHOTOMETRIC: 3,
         SyntheticDomain.CAMERA: 2}
TARGETS = (0.02, 0.05, 0.1)


@pytest.fixture(scope='module')
def frames():
    """Return (calibrated U, bad-2 mask, GT mask) of each held-out pair."""
    if not BUNDLED_WEIGHTS.is_file():
        pytest.skip(f'no bundled weights at {BUNDLED_WEIGHTS}')
    torch.set_num_threads(1)
    estimator = StereoEstimator.from_pretrained(device='cpu', precision='fp32')
    if estimator.calibration is None:
        pytest.skip('the bundled weights carry no uncertainty calibration yet '
                    '(dr-stereo-calibrate)')
    out = []
    for domain, count in PAIRS.items():
        for pair in domain_pairs(domain, count, held_out=True):
            result = estimator.estimate(pair.left, pair.right)
            counted = valid_ground_truth(pair.disparity, pair.valid)
            with np.errstate(invalid='ignore'):
                bad = ~(np.abs(result.disparity - pair.disparity) <= 2.0)
            out.append((result.uncertainty, bad, counted))
    return out


@pytest.mark.parametrize('target', TARGETS)
def test_the_error_rate_gate_delivers_its_target_on_held_out_pairs(frames, target):
    kept = bad = 0
    for uncertainty, is_bad, counted in frames:
        mask = error_rate_gate(uncertainty, target) & counted
        kept += mask.sum()
        bad += (is_bad & mask).sum()
    achieved = bad / kept
    counted = sum(c.sum() for _, _, c in frames)
    assert target / 5 <= achieved <= 1.5 * target, (target, achieved)
    assert kept / counted >= 0.1, (target, kept / counted)
