"""Tests of the synthetic domain-shift generator."""

from dr_stereo_ros.data.formats import read_image, read_pfm
from dr_stereo_ros.data.synthetic import render_pair, SyntheticConfig
from dr_stereo_ros.data.synthetic.domain_shift import (apply_camera, DomainShift,
                                                       render_shifted, shift_sample,
                                                       TextureFamily, write_shifted_folder)
import numpy as np
import pytest


def test_gain_and_gamma_are_applied_as_specified():
    image = np.full((4, 5, 3), 128, np.uint8)
    out = apply_camera(image, (1.1, 1.0, 0.5), 2.0, 0.0, 0.0, np.random.default_rng(0))
    expected = np.rint(255 * (128 / 255) ** 2 * np.array([1.1, 1.0, 0.5]))
    assert np.array_equal(out[0, 0], expected.astype(np.uint8))  # [71, 64, 32]
    assert np.array_equal(out, np.broadcast_to(out[0, 0], out.shape))


def test_gain_clips_at_white():
    image = np.full((2, 2, 3), 250, np.uint8)
    out = apply_camera(image, (2.0, 2.0, 2.0), 1.0, 0.0, 0.0, np.random.default_rng(0))
    assert (out == 255).all()


def test_noise_has_the_requested_sigma():
    image = np.full((64, 64, 3), 128, np.uint8)
    out = apply_camera(image, (1.0, 1.0, 1.0), 1.0, 0.0, 6.0, np.random.default_rng(1))
    assert abs(float(out.astype(np.float64).std()) - 6.0) < 0.3
    assert abs(float(out.mean()) - 128) < 0.5


def test_identity_shift_keeps_the_clean_views():
    sample = render_pair(np.random.default_rng(3),
                         SyntheticConfig(height=32, width=48, max_disparity=16.0,
                                         typical_max_disparity=12.0))
    shifted = shift_sample(sample, DomainShift.none(), seed=0)
    assert np.array_equal(shifted.left, sample.left_clean)
    assert np.array_equal(shifted.right, sample.right_clean)


def test_same_seed_same_pair_and_ground_truth_untouched():
    shift = DomainShift()
    a = render_shifted(shift, 7, 2, height=32, width=64, max_disparity=16.0)
    b = render_shifted(shift, 7, 2, height=32, width=64, max_disparity=16.0)
    c = render_shifted(shift, 8, 2, height=32, width=64, max_disparity=16.0)
    assert np.array_equal(a.left, b.left) and np.array_equal(a.right, b.right)
    assert np.array_equal(a.disparity, b.disparity)
    assert not np.array_equal(a.left, c.left)
    # The left camera is darker (gamma 1.35, gain 0.9) than the right one.
    assert a.left.mean() < a.right.mean() - 20
    assert float(a.disparity.max()) <= 16.0


def test_texture_families_change_the_generator():
    config = DomainShift(textures=TextureFamily.NOISE).generator_config(32, 64)
    assert config.photo_texture_prob == 0 and config.augment is False
    default = DomainShift(textures=TextureFamily.DEFAULT).generator_config(32, 64)
    assert default.photo_texture_prob == SyntheticConfig.photo_texture_prob


@pytest.mark.parametrize('kwargs', [{'blur_sigma': -1.0}, {'right_gain': (1.0, 0.0, 1.0)},
                                    {'left_gamma': 0.0}, {'left_gain': (1.0, 1.0)}])
def test_bad_shift_is_refused(kwargs):
    with pytest.raises(ValueError):
        DomainShift(**kwargs)


def test_folder_round_trip(tmp_path):
    written = write_shifted_folder(tmp_path, DomainShift(), 2, seed=5, height=32, width=64,
                                   max_disparity=16.0)
    assert [p.name for p in written] == ['0000.png', '0001.png']
    sample = render_shifted(DomainShift(), 5, 1, height=32, width=64, max_disparity=16.0)
    assert np.array_equal(read_image(tmp_path / 'left' / '0001.png'), sample.left)
    assert np.array_equal(read_image(tmp_path / 'right' / '0001.png'), sample.right)
    assert np.array_equal(read_pfm(tmp_path / 'disparity' / '0001.pfm'), sample.disparity)
    with pytest.raises(ValueError):
        write_shifted_folder(tmp_path, DomainShift(), 0, seed=5)
