"""The synthetic domains of the calibration, the shifted one (the real-scene proxy) above all."""

import dataclasses

from dr_stereo_ros.data.synthetic import domain_config, render_pair, SyntheticConfig
from dr_stereo_ros.data.synthetic.domain_shift import DomainShift, TextureFamily
from dr_stereo_ros.evaluation.calibration_data import (CameraPairShift, domain_pairs,
                                                       random_shift, SHIFT_SEVERITY,
                                                       SHIFT_TEXTURES, SyntheticDomain)
import numpy as np

TINY = SyntheticConfig(height=40, width=64, min_objects=1, max_objects=3)


def test_shifted_pairs_are_deterministic_with_real_rig_disparities():
    first = list(domain_pairs(SyntheticDomain.SHIFTED, 2, held_out=True, base=TINY))
    again = list(domain_pairs(SyntheticDomain.SHIFTED, 2, held_out=True, base=TINY))
    for a, b in zip(first, again):
        assert np.array_equal(a.left, b.left) and np.array_equal(a.right, b.right)
        assert np.array_equal(a.disparity, b.disparity) and a.valid.all()
        assert np.nanmax(a.disparity) <= domain_config(SyntheticDomain.SHIFTED).max_disparity
    held_out = next(domain_pairs(SyntheticDomain.SHIFTED, 1, held_out=True, base=TINY))
    fit = next(domain_pairs(SyntheticDomain.SHIFTED, 1, held_out=False, base=TINY))
    assert not np.array_equal(held_out.left, fit.left)
    assert first[0].name == 'shifted_synthetic_0000' and 'vertical_offset_px' in \
        first[0].metadata['shift']


def test_the_proxy_is_drawn_harsher_than_the_calibration_pairs():
    assert SHIFT_SEVERITY[True][1] > SHIFT_SEVERITY[False][1]
    assert TextureFamily.WEAK in SHIFT_TEXTURES[True]
    assert TextureFamily.WEAK not in SHIFT_TEXTURES[False]
    rng = np.random.default_rng(0)
    none = random_shift(rng, 0.0, (TextureFamily.NOISE,))
    assert none.cameras.blur_sigma == none.right_blur_sigma == none.vertical_offset_px == 0
    assert none.cameras.left_gain == none.cameras.right_gain == (1.0, 1.0, 1.0)
    harsh = [random_shift(rng, 1.0, (TextureFamily.NOISE,)) for _ in range(50)]
    assert max(abs(s.vertical_offset_px) for s in harsh) <= 1.0
    assert max(s.cameras.noise_sigma for s in harsh) <= 8.0
    assert max(s.right_blur_sigma for s in harsh) <= 2.0
    assert np.std([s.cameras.left_gamma / s.cameras.right_gamma for s in harsh]) > 0.1


def test_a_camera_pair_shift_keeps_the_ground_truth_and_moves_the_right_view_down():
    sample = render_pair(np.random.default_rng(3), dataclasses.replace(TINY, augment=False))
    identity = dataclasses.replace(DomainShift.none(), textures=TextureFamily.NOISE)
    moved = CameraPairShift(identity, 0.0, 1.0).apply(sample, seed=0)
    assert np.array_equal(moved.left, sample.left_clean)
    assert np.array_equal(moved.right[1:], sample.right_clean[:-1])
    assert np.array_equal(moved.disparity, sample.disparity)
    half = CameraPairShift(identity, 0.0, 0.5).apply(sample, seed=0).right.astype(float)
    between = (sample.right_clean[:-1].astype(float) + sample.right_clean[1:]) / 2
    assert np.abs(half[1:] - between).max() <= 1.0
