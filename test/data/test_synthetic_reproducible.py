"""
The generator's output for a seed is fixed, bit for bit.

The committed sample bags, their references, the validation numbers and the
uncertainty calibration were all made from these exact pixels; a change that alters
them (a reordered random draw, another interpolation) must be deliberate and come
with regenerated fixtures, so this test pins a digest of a few samples.
"""

import hashlib

from dr_stereo_ros.data.synthetic import render_pair, SyntheticConfig, SyntheticStereo
import numpy as np

SMALL = SyntheticConfig(height=64, width=96, max_disparity=32.0, typical_max_disparity=20.0)
# The configuration and seed of bags/synthetic (scripts/make_sample_bags.py).
BAG = SyntheticConfig(height=160, width=224, max_disparity=64.0, typical_max_disparity=40.0)
BAG_SEED = 20250101


def _digest(sample) -> str:
    h = hashlib.sha256()
    for array in (sample.left_clean, sample.right_clean, sample.left, sample.right,
                  sample.disparity, sample.disparity_right, sample.occluded):
        h.update(np.ascontiguousarray(array).tobytes())
    h.update(repr(sample.max_disparity).encode())
    return h.hexdigest()[:16]


def test_dataset_items_of_the_validation_seed_are_unchanged():
    dataset = SyntheticStereo(SMALL, length=10, seed=12345)
    assert [_digest(dataset.sample(i)) for i in range(4)] == [
        '42d149a10a85e55d', '9e37aca4e9bd517b', 'd7cb863f65dd1a1c', '18b1d78ba635c859']


def test_the_sample_bag_frames_are_unchanged():
    rng = np.random.default_rng(BAG_SEED)
    assert [_digest(render_pair(rng, BAG)) for _ in range(2)] == [
        'ff06293a5d56de55', '760e78e7b43c6db1']
