"""Fitting the right camera's tone to the left's: histograms, monotone medians, the fit."""

from types import SimpleNamespace

from dr_stereo_ros.adaptation.frames import MULTIPLE, StereoFrame
from dr_stereo_ros.adaptation.tone import (fit_tone_correction, histogram_tables,
                                           monotone_table)
from dr_stereo_ros.data.synthetic.domain_shift import DomainShift, render_shifted
from dr_stereo_ros.evaluation.calibration_fit import isotonic
import numpy as np
import pytest
import torch
import torch.nn.functional as F

LEVELS = np.arange(256, dtype=np.float64)
#: The right camera of these tests: gain (1.2, 1.1, 1.0), gamma 0.8; the left one is linear.
RIGHT_GAIN, RIGHT_GAMMA = (1.2, 1.1, 1.0), 0.8
SHIFT = DomainShift(blur_sigma=0.0, noise_sigma=0.0, left_gain=(1.0, 1.0, 1.0),
                    right_gain=RIGHT_GAIN, left_gamma=1.0, right_gamma=RIGHT_GAMMA)


def true_tables():
    """Return the right-to-left tables of SHIFT: the inverse of the right camera."""
    return [255.0 * (np.minimum(LEVELS / (255.0 * g), 1.0)) ** (1.0 / RIGHT_GAMMA)
            for g in RIGHT_GAIN]


def right_levels(channel):
    """Return the right values the right camera can record in ``channel`` (unclipped)."""
    return np.rint(255.0 * RIGHT_GAIN[channel] * (LEVELS / 255.0) ** RIGHT_GAMMA)


def test_isotonic_is_the_monotone_least_squares_fit_the_tables_use():
    assert isotonic(np.array([1.0, 3.0, 2.0, 4.0]),
                    np.ones(4)).tolist() == [1.0, 2.5, 2.5, 4.0]
    assert isotonic(np.array([1.0, 3.0, 2.0]),
                    np.array([1.0, 1.0, 3.0])).tolist() == [1.0, 2.25, 2.25]


def test_monotone_table_recovers_a_curve_from_noisy_correspondences():
    rng = np.random.default_rng(0)
    left = rng.uniform(0, 255, 200_000)
    right = 255.0 * 1.2 * (left / 255.0) ** 0.8
    keep = right <= 255.0
    noisy_left = left[keep] + rng.normal(0, 3.0, keep.sum())
    table = monotone_table(right[keep], noisy_left)
    expected = true_tables()[0]
    assert np.all(np.diff(table) >= 0)
    assert np.abs(table - expected)[20:250].max() <= 1.5
    assert monotone_table(np.array([10.0, 11.0]), np.array([1.0, 2.0])) is None


def test_monotone_table_continues_past_the_levels_seen_instead_of_going_flat():
    left = np.repeat(np.linspace(0, 200, 201), 30)  # nothing brighter than 200 seen
    right = 255.0 * (left / 255.0) ** 0.8
    table = monotone_table(right, left)
    expected = 255.0 * (LEVELS / 255.0) ** 1.25
    assert np.abs(table - expected)[230:].max() <= 3.0
    assert table[-1] > table[int(right.max()) + 1] + 20


def test_histogram_matching_inverts_a_pixelwise_camera_change():
    rng = np.random.default_rng(1)
    left = rng.integers(0, 256, (64, 64, 3)).astype(np.uint8)
    right = np.stack([np.clip(right_levels(c)[left[..., c]], 0, 255) for c in range(3)],
                     axis=-1).astype(np.uint8)
    tables = histogram_tables([(left, right)])
    for c, expected in enumerate(true_tables()):
        seen = np.unique(right[..., c])
        seen = seen[seen < 250]  # the clipped top holds many left levels
        assert np.abs(tables[c][seen] - expected[seen]).max() <= 2.5


class TrueDisparity:
    """A stand-in network that answers every pair with its ground truth (U = 0)."""

    def __init__(self, disparities):
        self.disparities = list(disparities)
        self.calls = 0

    def eval(self):  # noqa: A003 (the nn.Module method it stands in for)
        return self

    def __call__(self, left, right):
        truth = torch.from_numpy(self.disparities[self.calls % len(self.disparities)])
        self.calls += 1
        height, width = left.shape[-2:]
        d = F.pad(truth[None, None], (0, width - truth.shape[1], 0, height - truth.shape[0]))
        return SimpleNamespace(disparity=d, uncertainty=torch.zeros_like(d))


def test_fit_finds_the_camera_difference_from_confident_matches():
    samples = [render_shifted(SHIFT, 11, i, height=2 * MULTIPLE, width=3 * MULTIPLE,
                              max_disparity=16.0) for i in range(3)]
    frames = [StereoFrame(s.left, s.right, 'test', str(i)) for i, s in enumerate(samples)]
    model = TrueDisparity([np.nan_to_num(s.disparity) for s in samples])
    fit = fit_tone_correction(model, frames, rounds=1)
    assert fit.rounds == 1 and fit.pixels > 0.5 * 3 * 64 * 96
    assert model.calls == 3
    table = fit.right_to_left
    for c, expected in enumerate(true_tables()):
        values = np.concatenate([s.right[..., c].ravel() for s in samples])
        common = np.flatnonzero(np.bincount(values, minlength=256) >= 200)
        common = common[common < 250]
        assert np.abs(table[c][common] - expected[common]).max() <= 4.0
    assert fit.correction.fitted_on['rounds'] == 1
    # The views meet half-way along the fitted map.
    halfway = (np.arange(256) + table[1]) / 2
    assert np.abs(fit.correction.table('right')[1] - halfway).max() <= 0.5 + 1e-9
    histogram_only = fit_tone_correction(model, frames, rounds=0)
    assert histogram_only.rounds == 0 and histogram_only.pixels == 0


def test_fit_refuses_nothing_to_fit_on():
    with pytest.raises(ValueError, match='at least one frame'):
        fit_tone_correction(TrueDisparity([]), [])


def test_the_fitted_correction_lowers_bad2_on_held_back_frames_of_mismatched_cameras():
    """Bundled weights; four recordings whose cameras differ in gain and gamma only."""
    from dr_stereo_ros.adaptation.shift_benchmark import score_with_ground_truth
    from dr_stereo_ros.inference import BUNDLED_WEIGHTS
    from dr_stereo_ros.model.checkpoint import load_checkpoint

    model, _ = load_checkpoint(BUNDLED_WEIGHTS)
    cameras = DomainShift(blur_sigma=0.0, noise_sigma=0.0, left_gain=(0.8, 0.8, 0.8),
                          left_gamma=1.5, right_gain=(1.3, 1.2, 1.1), right_gamma=0.7)
    before, after = [], []
    for seed in range(1, 5):
        samples = [render_shifted(cameras, seed, i, height=4 * MULTIPLE, width=5 * MULTIPLE,
                                  max_disparity=32.0) for i in range(7)]
        fit = fit_tone_correction(model, [StereoFrame(s.left, s.right, 'test', str(i))
                                          for i, s in enumerate(samples[:3])])
        held_back = samples[3:]
        before.append(score_with_ground_truth(model, held_back)['bad2'])
        after.append(score_with_ground_truth(model, held_back, fit.correction)['bad2'])
    # Measured: 20.4 -> 19.3 % over the 16 held-back frames; no recording got worse.
    assert np.mean(after) < np.mean(before) - 0.005
    assert max(a - b for a, b in zip(after, before)) < 0.002


class Constant(TrueDisparity):
    """A stand-in network with the module interface ``frame_tensors`` needs."""

    training = False

    def train(self, mode=True):
        self.training = mode
        return self


def test_frame_tensors_score_the_network_input_unless_told_otherwise():
    from dr_stereo_ros.adaptation.reference import frame_tensors
    from dr_stereo_ros.inference import ToneCorrection

    sample = render_shifted(SHIFT, 12, 0, height=MULTIPLE, width=2 * MULTIPLE,
                            max_disparity=8.0)
    frame = StereoFrame(sample.left, sample.right, 'test', '0')
    tone = ToneCorrection.meeting_halfway(np.stack(true_tables()))
    model = Constant([np.zeros((MULTIPLE, 2 * MULTIPLE), np.float32)])
    corrected = [torch.from_numpy(v).permute(2, 0, 1)[None].float()
                 for v in tone.apply(sample.left, sample.right)]
    recorded = [torch.from_numpy(v).permute(2, 0, 1)[None].float()
                for v in (sample.left, sample.right)]

    def same(pair, expected):
        return all(torch.equal(a, b) for a, b in zip(pair, expected))

    as_input = frame_tensors(model, frame, tone)  # the default: what the network saw
    assert same((as_input.left, as_input.right), corrected)
    assert same(as_input.scored_pair, corrected) and as_input.guard_pair is None
    start = frame_tensors(model, frame, None, tone)  # the start, scored like the fit
    assert same((start.left, start.right), recorded) and same(start.scored_pair, corrected)
    raw = frame_tensors(model, frame, tone, None)
    assert same(raw.scored_pair, recorded)
