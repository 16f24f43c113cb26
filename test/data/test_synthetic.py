"""Tests of the procedural stereo generator (small images, exact ground truth)."""

import cv2
from dr_stereo_ros.data.synthetic import (PHOTO_TEXTURES, render_pair, SyntheticConfig,
                                          SyntheticStereo)
from dr_stereo_ros.data.synthetic.render import occlusion, render_view
from dr_stereo_ros.data.synthetic.scene import Layer, Plane, Shape
from dr_stereo_ros.data.synthetic.texture import Texture
import numpy as np
import pytest
import torch

SMALL = SyntheticConfig(height=64, width=96, max_disparity=24.0, typical_max_disparity=16.0,
                        min_objects=2, max_objects=6)


def _warp_right_to_left(right: np.ndarray, disparity: np.ndarray) -> np.ndarray:
    """Sample the right view at x - d (bilinear), giving a left-view image."""
    h, w = disparity.shape
    map_x = (np.arange(w, dtype=np.float32)[None, :] - disparity).astype(np.float32)
    map_y = np.repeat(np.arange(h, dtype=np.float32)[:, None], w, axis=1)
    return cv2.remap(right.astype(np.float32), map_x, map_y, cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_REPLICATE)


def test_items_are_deterministic_per_seed_and_index():
    a = SyntheticStereo(SMALL, length=10, seed=3)
    b = SyntheticStereo(SMALL, length=10, seed=3)
    first, again = a[4], b[4]
    for key in ('left', 'right', 'disparity', 'valid', 'occluded'):
        assert torch.equal(first[key], again[key]), key
    assert not torch.equal(a[5]['disparity'], first['disparity'])
    other_seed = SyntheticStereo(SMALL, length=10, seed=4)[4]
    assert not torch.equal(other_seed['left'], first['left'])


def test_item_shapes_dtypes_and_ranges():
    ds = SyntheticStereo(SMALL, length=4, seed=0)
    assert len(ds) == 4
    item = ds[1]
    assert set(item) == {'left', 'right', 'disparity', 'valid', 'occluded'}
    for key in ('left', 'right'):
        assert item[key].shape == (3, 64, 96) and item[key].dtype == torch.float32
        assert 0.0 <= float(item[key].min()) and float(item[key].max()) <= 255.0
        # Quantised like a camera image, and not a constant image.
        assert torch.equal(item[key], item[key].round())
        assert float(item[key].std()) > 5.0
    assert item['disparity'].shape == (1, 64, 96) and item['disparity'].dtype == torch.float32
    assert item['valid'].dtype == torch.bool and bool(item['valid'].all())
    assert item['occluded'].dtype == torch.bool and item['occluded'].shape == (1, 64, 96)
    assert float(item['disparity'].min()) >= 0.0
    with pytest.raises(IndexError):
        ds[4]


def test_batches_collate_with_a_dataloader():
    loader = torch.utils.data.DataLoader(SyntheticStereo(SMALL, length=4), batch_size=2)
    batch = next(iter(loader))
    assert batch['left'].shape == (2, 3, 64, 96)
    assert batch['valid'].shape == (2, 1, 64, 96)


def test_ground_truth_warps_right_view_onto_left_view():
    ds = SyntheticStereo(SMALL, length=12, seed=7)
    right_errors, wrong_errors = [], []
    for index in range(12):
        s = ds.sample(index)
        visible = ~s.occluded
        assert visible.mean() > 0.3
        left = s.left_clean.astype(np.float32)
        good = np.abs(_warp_right_to_left(s.right_clean, s.disparity) - left)[visible]
        bad = np.abs(_warp_right_to_left(s.right_clean, s.disparity + 3.0) - left)[visible]
        right_errors.append(good.mean())
        wrong_errors.append(bad.mean())
    assert np.mean(right_errors) < 3.0, right_errors
    assert max(right_errors) < 5.0, right_errors
    assert np.mean(wrong_errors) > 3.0 * np.mean(right_errors), (right_errors, wrong_errors)


def test_disparity_never_exceeds_the_configured_maximum():
    cfg = SyntheticConfig(height=48, width=64, max_disparity=20.0, typical_max_disparity=12.0,
                          large_disparity_prob=0.5)
    ds = SyntheticStereo(cfg, length=16, seed=1)
    maxima = []
    for index in range(16):
        s = ds.sample(index)
        assert s.max_disparity <= 20.0
        assert float(s.disparity.max()) <= s.max_disparity + 1e-3
        assert float(s.disparity.min()) >= 0.0
        maxima.append(float(s.disparity.max()))
    # The per-sample maximum varies and large disparities do occur.
    assert max(maxima) > 14.0 and min(maxima) < 12.0


def test_square_in_front_of_a_plane_occludes_exactly_its_left_band():
    h, w = 40, 60
    # Background at d = 2, a 10x10 px square (left x = 30..39, y = 15..24) at d = 10.
    flat = Texture(np.full((4, 4, 3), 128, np.uint8), np.eye(3), cv2.BORDER_REPLICATE,
                   np.ones(3, np.float32), np.full(3, 100.0, np.float32))
    square = np.array([[30.0, 15.0], [39.0, 15.0], [39.0, 24.0], [30.0, 24.0]])
    layers = [
        Layer(Plane(2.0, 0.0, 0.0), flat, None),
        Layer(Plane(10.0, 0.0, 0.0), flat, (Shape(square, 1, convex=True),)),
    ]
    _, disp_l, ids_l = render_view(layers, h, w, right_view=False)
    _, disp_r, ids_r = render_view(layers, h, w, right_view=True)
    assert np.all(disp_l[15:25, 30:40] == 10.0) and disp_l[14, 30] == 2.0
    assert disp_l[15, 29] == 2.0 and disp_l[15, 40] == 2.0
    # In the right view the square moved 10 px to the left.
    assert np.all(disp_r[15:25, 20:30] == 10.0) and np.all(disp_r[15:25, 30:40] == 2.0)
    occluded = occlusion(disp_l, ids_l, disp_r, ids_r)
    expected = np.zeros((h, w), bool)
    expected[:, :2] = True  # background leaves the right image (x - 2 < 0)
    expected[15:25, 22:30] = True  # background hidden by the square in the right view
    np.testing.assert_array_equal(occluded, expected)


def test_rendered_occlusions_are_not_visible_in_the_right_view():
    s = render_pair(np.random.default_rng(11), SMALL)
    occluded = s.occluded
    assert 0.0 < occluded.mean() < 0.7
    h, w = s.disparity.shape
    ys, xs = np.nonzero(occluded)
    x_r = np.rint(xs - s.disparity[ys, xs]).astype(int)
    inside = x_r >= 0
    # Every occluded pixel that stays inside the image is covered by a nearer surface.
    seen = s.disparity_right[ys[inside], x_r[inside]]
    assert np.all(seen > s.disparity[ys[inside], xs[inside]])


def test_augmentation_off_returns_the_clean_views():
    cfg = SyntheticConfig(height=32, width=48, max_disparity=12.0, augment=False)
    s = render_pair(np.random.default_rng(0), cfg)
    np.testing.assert_array_equal(s.left, s.left_clean)
    np.testing.assert_array_equal(s.right, s.right_clean)
    augmented = render_pair(np.random.default_rng(0), SyntheticConfig(
        height=32, width=48, max_disparity=12.0, max_noise_std=4.0))
    np.testing.assert_array_equal(augmented.disparity, s.disparity)
    assert np.abs(augmented.left.astype(int) - augmented.left_clean).mean() > 0.5


@pytest.mark.parametrize('kwargs', [
    {'height': 4}, {'max_disparity': 0.0}, {'min_objects': 5, 'max_objects': 2},
    {'max_slope': 0.6}, {'blur_prob': 1.5},
    {'photo_texture_prob': 0.9, 'textureless_prob': 0.2},
])
def test_invalid_configs_are_rejected(kwargs):
    with pytest.raises(ValueError):
        SyntheticConfig(**kwargs)


def test_photo_textures_never_include_the_held_out_pair():
    assert all('stereo' not in name and 'motorcycle' not in name
               for name in PHOTO_TEXTURES)
