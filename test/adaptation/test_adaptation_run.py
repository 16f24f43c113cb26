"""``run_adaptation``: which frames judge the tone correction and which judge the steps."""

from dataclasses import replace

from dr_stereo_ros.adaptation import loop, run
from dr_stereo_ros.adaptation.frames import MULTIPLE, StereoFrame
from dr_stereo_ros.adaptation.guard import GuardScore, GuardVerdict, score_frames
from dr_stereo_ros.adaptation.loop import AdaptConfig, AdaptResult, Snapshot
from dr_stereo_ros.adaptation.reference import frame_tensors
from dr_stereo_ros.adaptation.run import run_adaptation, split_frames
from dr_stereo_ros.adaptation.tone import fit_tone_correction
from dr_stereo_ros.data.synthetic.domain_shift import DomainShift, render_shifted
from dr_stereo_ros.inference import BUNDLED_WEIGHTS
from dr_stereo_ros.model.checkpoint import load_checkpoint
import pytest

H, W = MULTIPLE, 2 * MULTIPLE


def shifted_frames(count):
    """Return ``count`` frames of a shifted recording (the cameras differ in tone)."""
    shift = DomainShift(blur_sigma=0.0, noise_sigma=0.0, right_gain=(1.3, 1.2, 1.1),
                        right_gamma=0.7)
    samples = [render_shifted(shift, 5, i, height=H, width=W, max_disparity=8.0)
               for i in range(count)]
    return [StereoFrame(s.left, s.right, 'test', f'{i:04d}') for i, s in enumerate(samples)]


@pytest.fixture(scope='module')
def frames():
    return shifted_frames(5)


def verdict_forced(monkeypatch, accepted):
    """Make the step-0 judge accept or refuse, keeping the scores it was given."""
    monkeypatch.setattr(run, 'judge', lambda initial, adapted, tolerance: GuardVerdict(
        accepted, initial, adapted, () if accepted else ('refused by the test',)))


CONFIG = AdaptConfig(steps=1, crop=(H, W), check_every=1, tone_correction=True)


@pytest.mark.parametrize('accepted', [True, False])
def test_the_tone_correction_is_judged_on_every_frame_and_the_steps_on_the_held_back_ones(
        frames, monkeypatch, accepted):
    verdict_forced(monkeypatch, accepted)
    result = run_adaptation(BUNDLED_WEIGHTS, frames, CONFIG)

    model, _ = load_checkpoint(BUNDLED_WEIGHTS)
    trained, held = split_frames(len(frames))
    assert (trained, held) == ([0, 1, 3, 4], [2])
    fit = fit_tone_correction(model, [frames[i] for i in trained])
    assert result.tone_fit.correction == fit.correction
    # Both states are scored on the corrected pairs of all five frames...
    start = [frame_tensors(model, f, None, fit.correction) for f in frames]
    toned = [frame_tensors(model, f, fit.correction, fit.correction) for f in frames]
    verdict = result.tone_verdict
    approx = pytest.approx
    assert verdict.initial.photometric == approx(score_frames(start).photometric, rel=1e-5)
    assert verdict.adapted.photometric == approx(score_frames(toned).photometric, rel=1e-5)
    assert verdict.initial.inconsistent == approx(score_frames(start).inconsistent, abs=1e-4)
    # ...and the steps against the start on the held-back frame only: on the
    # corrected pair when the correction was kept, else on the recorded one.
    scored = start if accepted else [frame_tensors(model, f) for f in frames]
    held_score = score_frames([scored[i] for i in held])
    assert result.result.initial.photometric == approx(held_score.photometric, rel=1e-5)
    assert result.result.initial.photometric != approx(verdict.initial.photometric, rel=1e-3)
    assert [step for step, _ in result.result.checks] == [0, 1]
    assert (result.tone is not None) is accepted
    if accepted:
        kept = result.result.best
        assert kept.step in (0, 1) and kept.tone == fit.correction
        if kept.step == 0:
            held_toned = score_frames([toned[i] for i in held]).photometric
            assert kept.ranking_score.photometric == approx(held_toned, rel=1e-5)


def test_a_refused_tone_correction_leaves_the_run_of_the_option_off(frames, monkeypatch):
    verdict_forced(monkeypatch, False)
    refused = run_adaptation(BUNDLED_WEIGHTS, frames, CONFIG)
    off = run_adaptation(BUNDLED_WEIGHTS, frames, replace(CONFIG, tone_correction=False))
    assert off.tone_fit is None and off.tone_verdict is None
    assert refused.result.initial == off.result.initial
    assert refused.result.checks[1:] == off.result.checks
    assert refused.result.losses == off.result.losses


def score(photometric, inconsistent=0.1):
    """Return a guard score with these errors and a perfect U ranking."""
    return GuardScore(photometric, inconsistent, 0.0)


@pytest.mark.parametrize('photometric, inconsistent, replaces',
                         [(0.35, 0.05, True), (0.35, 0.098, False), (0.45, 0.05, False)])
def test_a_step_must_be_clearly_better_than_the_tone_snapshot_on_the_held_back_frames(
        monkeypatch, photometric, inconsistent, replaces):
    """The tone snapshot's verdict is on every frame (0.30); held back it scored 0.40."""
    tone_only = Snapshot(0, {}, GuardVerdict(True, score(0.5), score(0.30), ()),
                         held_back_score=score(0.40))
    assert tone_only.ranking_score == score(0.40)
    step_verdict = GuardVerdict(True, score(0.5, 0.2), score(photometric, inconsistent), ())
    monkeypatch.setattr(loop, 'guard_check', lambda *args: step_verdict)
    monkeypatch.setattr(loop, 'state_copy', lambda model: {'step': 1})
    result = AdaptResult(steps=1, best=tone_only, initial=score(0.5, 0.2))
    loop._check(None, [], [], AdaptConfig(), result, None, refresh=False)
    assert (result.best.step == 1) is replaces
    assert result.checks == [(1, step_verdict)]


def test_a_later_step_replaces_an_earlier_one_on_a_lower_photometric_error(monkeypatch):
    earlier = Snapshot(50, {}, GuardVerdict(True, score(0.5), score(0.40), ()))
    step_verdict = GuardVerdict(True, score(0.5), score(0.399, 0.1), ())
    monkeypatch.setattr(loop, 'guard_check', lambda *args: step_verdict)
    monkeypatch.setattr(loop, 'state_copy', lambda model: {})
    result = AdaptResult(steps=100, best=earlier, initial=score(0.5))
    loop._check(None, [], [], AdaptConfig(), result, None, refresh=False)
    assert result.best.step == 100


def test_the_default_run_lowers_bad2_where_the_two_cameras_differ_in_tone():
    """Gain and gamma differ between the cameras, no blur or noise; 128x160."""
    from dr_stereo_ros.adaptation.shift_benchmark import score_with_ground_truth

    cameras = DomainShift(blur_sigma=0.0, noise_sigma=0.0, left_gain=(0.8, 0.8, 0.8),
                          left_gamma=1.5, right_gain=(1.3, 1.2, 1.1), right_gamma=0.7)
    samples = [render_shifted(cameras, 2, i, height=4 * MULTIPLE, width=5 * MULTIPLE,
                              max_disparity=32.0) for i in range(9)]
    frames = [StereoFrame(s.left, s.right, 'test', str(i)) for i, s in enumerate(samples[:5])]
    result = run_adaptation(BUNDLED_WEIGHTS, frames,
                            AdaptConfig(steps=1, crop=(4 * MULTIPLE, 5 * MULTIPLE)))
    assert result.tone_verdict.accepted and result.result.best is not None
    model, _ = load_checkpoint(BUNDLED_WEIGHTS)
    before = score_with_ground_truth(model, samples[5:])['bad2']
    model.load_state_dict(result.result.best.state)
    after = score_with_ground_truth(model, samples[5:], result.result.best.tone)['bad2']
    # Measured: 18.5 -> 16.0 % on the 4 held-back frames (census -6 % on every frame).
    assert after < before - 0.015
