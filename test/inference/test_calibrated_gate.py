"""
The bundled weights' calibrated uncertainty on synthetic held-out pairs.

The map was fitted on other seeds (:mod:`~dr_stereo_ros.evaluation.calibration_data`);
these pairs are each domain's held-out ones, the shifted domain's being the
real-scene proxy. The per-frame error-rate gate must not overshoot its target by
more than 1.5x at 2 %, 5 % and 10 %.

The lower side depends on the fit. A pooled fit (quantile 0.5) must also deliver
at least the promise / 1.5, the promise being the mean calibrated probability of
the kept pixels: the target where the gate has to cut, less in a frame whose pixels
all fit under it (an easy frame cannot be made to reach 10 % bad-2). Measured with a
pooled fit on these pairs: 0.76x, 0.86x, 0.82x the target. A conservative fit
(quantile > 0.5, the bundled map: q 0.9) is an upper bound for unseen scenes by
design, so on synthetic pairs it delivers less than asked, far less at 2 %
(measured: 0.22x, 0.67x, 0.72x); its lower bound only checks that the gate is not
vacuous (target / 5). docs/uncertainty.md says why the bundled map is conservative.
"""

from dr_stereo_ros.evaluation.calibration_data import domain_pairs, SyntheticDomain
from dr_stereo_ros.evaluation.metrics import valid_ground_truth
from dr_stereo_ros.inference import BUNDLED_WEIGHTS, error_rate_gate, StereoEstimator
import numpy as np
import pytest
import torch

#: Held-out pairs per domain (a few seconds of CPU in all).
PAIRS = {SyntheticDomain.STANDARD: 4, SyntheticDomain.PHOTOMETRIC: 3,
         SyntheticDomain.CAMERA: 2, SyntheticDomain.SHIFTED: 4}
TARGETS = (0.02, 0.05, 0.1)
BAND = 1.5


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
    conservative = estimator.calibration.fitted_on.get('quantile', 0.5) > 0.5
    out = []
    for domain, count in PAIRS.items():
        for pair in domain_pairs(domain, count, held_out=True):
            result = estimator.estimate(pair.left, pair.right)
            counted = valid_ground_truth(pair.disparity, pair.valid)
            with np.errstate(invalid='ignore'):
                bad = ~(np.abs(result.disparity - pair.disparity) <= 2.0)
            out.append((result.uncertainty, bad, counted))
    return conservative, out


@pytest.mark.parametrize('target', TARGETS)
def test_the_error_rate_gate_delivers_its_target_on_held_out_pairs(frames, target):
    conservative, frames = frames
    kept = bad = promised = 0.0
    for uncertainty, is_bad, counted in frames:
        mask = error_rate_gate(uncertainty, target) & counted
        kept += mask.sum()
        bad += (is_bad & mask).sum()
        promised += uncertainty[mask].sum()
    achieved, promised = bad / kept, promised / kept
    counted = sum(c.sum() for _, _, c in frames)
    assert promised <= target * (1 + 1e-4), (target, promised)
    lower = target / 5 if conservative else promised / BAND
    assert lower <= achieved <= BAND * target, (target, achieved, promised)
    assert kept / counted >= 0.1, (target, kept / counted)
