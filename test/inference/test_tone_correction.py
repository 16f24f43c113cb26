"""``ToneCorrection``: validation, lookup, composition, metadata, and the estimator applying it."""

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


def test_identity_changes_nothing_and_tables_are_rounded_and_clipped():
    image = np.random.default_rng(0).integers(0, 256, (5, 7, 3), dtype=np.uint8)
    identity = ToneCorrection.identity()
    assert identity.is_identity and identity.largest_change() == 0
    assert np.array_equal(identity.apply(image), image)
    tone = ToneCorrection.from_tables(gamma_tables())
    assert not tone.is_identity
    assert tone.lut[0][-1] == 255 and tone.lut[2][-1] == round(0.8 * 255)
    assert tone.lut[0][100] == round(255 * 1.2 * (100 / 255) ** 0.7)


def test_apply_maps_each_channel_and_mono_takes_the_mean_table():
    tone = ToneCorrection.from_tables(gamma_tables())
    image = np.array([[[10, 20, 30], [200, 100, 0]]], np.uint8)
    out = tone.apply(image)
    assert out.dtype == np.uint8 and out.shape == image.shape
    assert out[0, 0].tolist() == [tone.lut[0][10], tone.lut[1][20], tone.lut[2][30]]
    assert out[0, 1].tolist() == [tone.lut[0][200], tone.lut[1][100], tone.lut[2][0]]
    mono = np.array([[0, 128, 255]], np.uint8)
    expected = np.rint(np.mean([np.asarray(t)[[0, 128, 255]] for t in tone.lut], axis=0))
    assert tone.apply(mono).tolist() == [expected.astype(int).tolist()]
    assert tone.apply(mono[..., None]).shape == (1, 3, 1)  # the shape is kept
    with pytest.raises(ValueError, match='uint8'):
        tone.apply(image.astype(np.float32))


@pytest.mark.parametrize('tables, message', [
    ([LEVELS] * 2, '3 lookup tables of 256'),
    ([LEVELS[:100]] * 3, '3 lookup tables of 256'),
    ([LEVELS, LEVELS, LEVELS[::-1]], 'table B decreases'),
])
def test_malformed_tables_are_refused_with_the_reason(tables, message):
    with pytest.raises(ToneCorrectionError, match=message):
        ToneCorrection(tuple(tuple(int(v) for v in t) for t in tables))


def test_out_of_range_values_are_refused():
    with pytest.raises(ToneCorrectionError, match='integers in 0-255'):
        ToneCorrection(tuple(tuple(range(1, 257)) for _ in range(3)))


def test_then_is_the_two_lookups_in_turn():
    first = ToneCorrection.from_tables(gamma_tables())
    second = ToneCorrection.from_tables(gamma_tables((0.9, 1.0, 1.1), 1.3))
    image = np.random.default_rng(1).integers(0, 256, (4, 6, 3), dtype=np.uint8)
    assert np.array_equal(first.then(second).apply(image), second.apply(first.apply(image)))


def test_metadata_round_trip_and_bad_entries():
    tone = ToneCorrection.from_tables(gamma_tables(), {'frames': ['a']})
    entry = tone.to_metadata()
    assert ToneCorrection.from_metadata({METADATA_KEY: entry}) == tone
    assert ToneCorrection.from_metadata({}) is None
    with pytest.raises(ToneCorrectionError, match='version'):
        ToneCorrection.from_metadata({METADATA_KEY: {**entry, 'version': 9}})
    with pytest.raises(ToneCorrectionError, match='is not a'):
        ToneCorrection.from_metadata({METADATA_KEY: [1, 2]})
    with pytest.raises(ToneCorrectionError, match='three lists of ints'):
        ToneCorrection.from_metadata({METADATA_KEY: {**entry, 'lut': None}})


def test_the_estimator_corrects_every_right_image_of_a_checkpoint_that_carries_one(tmp_path):
    torch.manual_seed(3)
    model = DRStereo(DRStereoConfig.lite())
    tone = ToneCorrection.from_tables(gamma_tables())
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
    assert np.allclose(ours, without.estimate(left, tone.apply(right)).disparity, atol=1e-5)
    assert not np.allclose(ours, without.estimate(left, right).disparity, atol=1e-3)
    off = StereoEstimator(toned, device='cpu', precision='fp32', correct_tone=False)
    assert off.tone_correction is None


def test_a_malformed_stored_correction_is_a_checkpoint_error(tmp_path):
    model = DRStereo(DRStereoConfig.lite())
    path = save_checkpoint(tmp_path / 'bad.pt', model,
                           metadata={METADATA_KEY: {'format': 'something else'}})
    with pytest.raises(CheckpointError, match='bad.pt'):
        StereoEstimator(path, device='cpu', precision='fp32')
