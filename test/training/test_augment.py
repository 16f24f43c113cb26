"""Tests of the training-crop wrapper."""

from dr_stereo_ros.training.augment import RandomCrop
import torch


def test_random_crop_is_deterministic_and_pads_small_items():
    class Tiny(torch.utils.data.Dataset):
        def __len__(self):
            return 2

        def __getitem__(self, index):
            h, w = (10, 12) if index == 0 else (4, 5)
            ramp = torch.arange(h * w, dtype=torch.float32).reshape(1, h, w)
            return {'left': ramp.repeat(3, 1, 1), 'right': ramp.repeat(3, 1, 1),
                    'disparity': ramp, 'valid': torch.ones(1, h, w, dtype=torch.bool)}

    crop = RandomCrop(Tiny(), (6, 8), seed=1, max_disparity=100.0)
    a, b = crop[0], crop[0]
    assert torch.equal(a['left'], b['left']) and a['left'].shape == (3, 6, 8)
    # The crop is a window of the ramp: rows differ by the width 12.
    assert torch.all(a['disparity'][0, 1:, 0] - a['disparity'][0, :-1, 0] == 12)
    assert torch.equal(a['valid'], a['disparity'] <= 100.0)
    corners = set()
    for epoch in range(12):
        crop.set_epoch(epoch)
        corners.add(float(crop[0]['disparity'][0, 0, 0]))
    assert len(corners) > 3  # new windows in other epochs (3 x 5 positions possible)
    small = crop[1]
    assert small['left'].shape == (3, 6, 8)
    assert not bool(small['valid'][0, 4:, :].any()) and not bool(small['valid'][0, :, 5:].any())
    assert bool(small['valid'][0, :4, :5].all())
