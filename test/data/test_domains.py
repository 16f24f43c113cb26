"""The named synthetic domains, and the training mixture drawn from them."""

from dr_stereo_ros.data.synthetic import (domain_config, DomainMixture, render_pair,
                                          SyntheticConfig, SyntheticDomain, SyntheticStereo)
from dr_stereo_ros.data.synthetic.domains import CAMERA_IMAGE_SIZE, TRAINABLE_DOMAINS
import numpy as np
import pytest

TINY = SyntheticConfig(height=40, width=64, min_objects=1, max_objects=3)


@pytest.mark.parametrize('domain', list(SyntheticDomain))
def test_every_domain_has_settings(domain):
    config = domain_config(domain)
    assert config.height >= 256
    if domain is SyntheticDomain.SMALL:  # 1-30 px, like distant outdoor and driving scenes
        assert config.max_disparity == 30.0 and config.large_disparity_prob == 0.0
    else:
        assert config.max_disparity >= 64


def test_the_small_domain_renders_small_disparities_only():
    config = domain_config(SyntheticDomain.SMALL, TINY, keep_size=True)
    pairs = SyntheticStereo(config, length=4, seed=3)
    for i in range(len(pairs)):
        disparity = pairs[i]['disparity'].numpy()
        finite = disparity[np.isfinite(disparity)]
        assert finite.size and 0.0 <= finite.min() and 1.0 < finite.max() <= 30.0


def test_the_camera_domain_has_its_own_size_unless_asked_to_keep_the_crop():
    assert (domain_config('camera').height, domain_config('camera').width) == CAMERA_IMAGE_SIZE
    kept = domain_config(SyntheticDomain.CAMERA, TINY, keep_size=True)
    assert (kept.height, kept.width) == (40, 64)
    assert kept.max_disparity == 96.0 and kept.typical_max_disparity == 64.0
    assert domain_config('standard', TINY) == TINY
    with pytest.raises(ValueError):
        domain_config('indoor')


def test_the_held_out_proxy_is_not_trainable():
    assert SyntheticDomain.SHIFTED not in TRAINABLE_DOMAINS
    assert len(TRAINABLE_DOMAINS) == len(SyntheticDomain) - 1


def test_a_standard_only_mixture_is_the_plain_dataset_bit_for_bit():
    plain = SyntheticStereo(TINY, length=4, seed=3)
    mixed = DomainMixture(['standard'], TINY, length=4, seed=3)
    for index in range(4):
        a, b = plain[index], mixed[index]
        assert all(np.array_equal(a[key].numpy(), b[key].numpy(), equal_nan=True)
                   for key in a)


def test_a_mixture_draws_each_item_from_its_domain_at_the_crop_size():
    domains = (SyntheticDomain.STANDARD, SyntheticDomain.PHOTOMETRIC, SyntheticDomain.CAMERA)
    mixed = DomainMixture(domains, TINY, length=6, seed=9)
    for index in range(6):
        config = domain_config(domains[index % 3], TINY, keep_size=True)
        expected = render_pair(np.random.default_rng([9, index]), config)
        sample = mixed.sample(index)
        assert sample.left.shape[:2] == (40, 64)
        assert np.array_equal(sample.left, expected.left)
        assert np.array_equal(sample.disparity, expected.disparity, equal_nan=True)
    # The photometric item differs from the same scene drawn as a standard one.
    standard = SyntheticStereo(TINY, length=6, seed=9).sample(1)
    assert not np.array_equal(mixed.sample(1).left, standard.left)


def test_a_mixture_refuses_the_proxy_no_domains_and_bad_indices():
    with pytest.raises(ValueError, match='held-out proxy'):
        DomainMixture(['standard', 'shifted'], TINY, length=2)
    with pytest.raises(ValueError, match='at least one domain'):
        DomainMixture([], TINY, length=2)
    with pytest.raises(IndexError):
        DomainMixture(['camera'], TINY, length=2).sample(2)
