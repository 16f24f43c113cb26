"""``ToneCorrection``: validation, lookup, meeting half-way, metadata, use by the estimator."""

from dr_stereo_ros.inference import StereoEstimator, ToneCorrection, ToneCorrectionError
from dr_stereo_ros.inference.tone_correction import METADATA_KEY
from dr_stereo_ros.model import DRStereo, DRStereoConfig
from dr_stereo_ros.model.checkpoint import CheckpointError, save_checkpoint
import numpy as np
import pytest
import torch

LEVELS = np.arange(256)


def gamma_tables(gains=(1.2, 1.0, 0.8), gamma=0.7):
    """Return three gain/gamma tables."""
    return [255.0 * g * (LEVELS / 255.0) ** gamma for g in gains]


def some_correction():
    """Return a correction with distinct left and right tables."""
    return ToneCorrection.from_tables(gamma_tables((0.9, 1.0, 1.1), 1.2), gamma_tables())


def test_identity_changes_nothing_and_tables_are_rounded_and_clipped():
    image = np.random.default_rng(0).integers(0, 256, (5, 7, 3), dtype=np.uint8)
    identity = ToneCorrection.identity()
    assert identity.is_identity and identity.largest_change() == 0
    left, right = identity.apply(image, image[::-1])
    assert np.array_equal(left, image) and np.array_equal(right, image[::-1])
    tone = some_correction()
    assert not tone.is_identity
    assert tone.right[0][-1] == 255 and tone.right[2][-1] == round(0.8 * 255)
    assert tone.right[0][100] == round(255 * 1.2 * (100 / 255) ** 0.7)


def test_apply_maps_each_view_and_channel_and_mono_takes_the_mean_table():
    tone = some_correction()
    image = np.array([[[10, 20, 30], [200, 100, 0]]], np.uint8)
    left, right = tone.apply(image, image)
    assert left.dtype == right.dtype == np.uint8 and right.shape == image.shape
    assert right[0, 0].tolist() == [tone.right[0][10], tone.right[1][20], tone.right[2][30]]
    assert left[0, 1].tolist() == [tone.left[0][200], tone.left[1][100], tone.left[2][0]]
    mono = np.array([[0, 128, 255]], np.uint8)
    expected = np.rint(np.mean([np.asarray(t)[[0, 128, 255]] for t in tone.right], axis=0))
    assert tone.apply(mono, mono)[1].tolist() == [expected.astype(int).tolist()]
    assert tone.apply(mono[..., None], mono[..., None])[0].shape == (1, 3, 1)
    with pytest.raises(ValueError, match='uint8'):
        tone.apply(image.astype(np.float32), image)


def test_meeting_halfway_gives_one_surface_one_value_in_both_views():
    # The right camera records a surface the left one sees as u as 255 * (u/255)**0.6.
    right_to_left = np.stack([255.0 * (LEVELS / 255.0) ** (1 / 0.6)] * 3)
    tone = ToneCorrection.meeting_halfway(right_to_left)
    surfaces = np.arange(20, 250)
    right_value = np.rint(255.0 * (surfaces / 255.0) ** 0.6).astype(int)
    left_view = np.asarray(tone.left[1])[surfaces]
    right_view = np.asarray(tone.right[1])[right_value]
    assert np.abs(left_view.astype(int) - right_view).max() <= 2
    # Each view moves half of the way: the right one is darkened, the left brightened.
    assert np.all(right_view <= right_value) and np.all(left_view >= surfaces)
    assert abs(int(tone.right[1][128]) - (128 + 255 * (128 / 255) ** (1 / 0.6)) / 2) <= 0.5
    assert ToneCorrection.meeting_halfway(np.stack([LEVELS] * 3)).is_identity
    with pytest.raises(ToneCorrectionError, match='3, 256'):
        ToneCorrection.meeting_halfway(np.zeros((2, 256)))


@pytest.mark.parametrize('tables, message', [
    ([LEVELS] * 2, '3 lookup tables of 256'),
    ([LEVELS[:100]] * 3, '3 lookup tables of 256'),
    ([LEVELS, LEVELS, LEVELS[::-1]], 'right tone lookup table B decreases'),
])
def test_malformed_tables_are_refused_with_the_reason(tables, message):
    good = tuple(tuple(int(v) for v in LEVELS) for _ in range(3))
    with pytest.raises(ToneCorrectionError, match=message):
        ToneCorrection(good, tuple(tuple(int(v) for v in t) for t in tables))


def test_out_of_range_values_are_refused():
    good = tuple(tuple(int(v) for v in LEVELS) for _ in range(3))
    with pytest.raises(ToneCorrectionError, match='left tone lookup values'):
        ToneCorrection(tuple(tuple(range(1, 257)) for _ in range(3)), good)


def test_metadata_round_trip_and_bad_entries():
    tone = ToneCorrection.from_tables(gamma_tables(), gamma_tables((1, 1, 1), 1.1),
                                      {'frames': ['a']})
    entry = tone.to_metadata()
    assert ToneCorrection.from_metadata({METADATA_KEY: entry}) == tone
    assert ToneCorrection.from_metadata({}) is None
    with pytest.raises(ToneCorrectionError, match='version'):
        ToneCorrection.from_metadata({METADATA_KEY: {**entry, 'version': 9}})
    with pytest.raises(ToneCorrectionError, match='is not a'):
        ToneCorrection.from_metadata({METADATA_KEY: [1, 2]})
    with pytest.raises(ToneCorrectionError, match='three lists of ints'):
        ToneCorrection.from_metadata({METADATA_KEY: {**entry, 'right': None}})


def test_the_estimator_corrects_every_pair_of_a_checkpoint_that_carries_one(tmp_path):
    torch.manual_seed(3)
    model = DRStereo(DRStereoConfig.lite())
    tone = some_correction()
    plain = save_checkpoint(tmp_path / 'plain.pt', model)
    toned = save_checkpoint(tmp_path / 'toned.pt', model,
                            metadata={METADATA_KEY: tone.to_metadata()})
    rng = np.random.default_rng(2)
    left = rng.integers(0, 256, (32, 64, 3), dtype=np.uint8)
    right = rng.integers(0, 256, (32, 64, 3), dtype=np.uint8)
    with_tone = StereoEstimator(toned, device='cpu', precision='fp32')
    without = StereoEstimator(plain, device='cpu', precision='fp32')
    assert with_tone.tone_correction == tone and without.tone_correction is None
    assert 'tone correction' in with_tone.describe()
    ours = with_tone.estimate(left, right).disparity
    assert np.allclose(ours, without.estimate(*tone.apply(left, right)).disparity, atol=1e-5)
    assert not np.allclose(ours, without.estimate(left, right).disparity, atol=1e-3)
    off = StereoEstimator(toned, device='cpu', precision='fp32', correct_tone=False)
    assert off.tone_correction is None


def test_a_malformed_stored_correction_is_a_checkpoint_error(tmp_path):
    model = DRStereo(DRStereoConfig.lite())
    path = save_checkpoint(tmp_path / 'bad.pt', model,
                           metadata={METADATA_KEY: {'format': 'something else'}})
    with pytest.raises(CheckpointError, match='bad.pt'):
        StereoEstimator(path, device='cpu', precision='fp32')


@pytest.mark.parametrize('field, value, message', [
    ('right', [[0.5] * 256] * 3, 'three lists of ints'),
    ('right', [['1'] * 256] * 3, 'three lists of ints'),
    ('fitted_on', [1, 2], "'fitted_on'"),
])
def test_stored_values_must_be_ints_and_fitted_on_a_dict(field, value, message):
    entry = some_correction().to_metadata()
    with pytest.raises(ToneCorrectionError, match=message):
        ToneCorrection.from_metadata({METADATA_KEY: {**entry, field: value}})
