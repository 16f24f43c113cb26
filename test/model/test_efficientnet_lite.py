"""EfficientNet-Lite0: the ImageNet file loads strictly and classifies real photographs."""

from dr_stereo_ros.model.efficientnet_lite import (EfficientNetLite0, EfficientNetLite0Trunk,
                                                   IMAGENET_MEAN, IMAGENET_STD,
                                                   imagenet_weights_path,
                                                   inline_same_padding, load_imagenet_weights,
                                                   same_padding,
                                                   SamePaddedConv2d)
import pytest
import skimage.data
import torch
import torch.nn.functional as F

# ImageNet-1k class indices (the standard synset order).
_CATS = {281, 282, 283, 284, 285, 286, 287}  # tabby, tiger cat, Persian, ..., lynx
_COFFEE = {967, 968}  # espresso, cup


@pytest.fixture(scope='module')
def imagenet_state():
    return torch.load(imagenet_weights_path(), map_location='cpu', weights_only=True)


@pytest.fixture(scope='module')
def classifier(imagenet_state):
    return load_imagenet_weights(EfficientNetLite0(), imagenet_state).eval()


def _normalised(image) -> torch.Tensor:
    x = torch.from_numpy(image).permute(2, 0, 1)[None].float() / 255.0
    x = F.interpolate(x, size=(224, 224), mode='bilinear', antialias=True,
                      align_corners=False)
    mean = torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1)
    std = torch.tensor(IMAGENET_STD).view(1, 3, 1, 1)
    return (x - mean) / std


@pytest.mark.parametrize(('photo', 'classes'), [('chelsea', _CATS), ('coffee', _COFFEE)])
def test_the_imagenet_weights_recognise_natural_photographs(classifier, photo, classes):
    with torch.no_grad():
        probabilities = classifier(_normalised(getattr(skimage.data, photo)())).softmax(1)[0]
    top5 = set(probabilities.topk(5).indices.tolist())
    assert top5 & classes, f'{photo}: top-5 {sorted(top5)} has none of {sorted(classes)}'
    assert int(probabilities.argmax()) in classes
    assert float(probabilities.max()) > 0.5


def test_the_file_is_used_whole(imagenet_state):
    assert len(imagenet_state) == 296
    assert len(EfficientNetLite0().state_dict()) == 296


def test_a_missing_an_unused_or_a_misshapen_tensor_is_refused(imagenet_state):
    missing = dict(imagenet_state)
    del missing['_fc.bias']
    with pytest.raises(ValueError, match='1 tensors missing'):
        load_imagenet_weights(EfficientNetLite0(), missing)
    extra = dict(imagenet_state, **{'_extra.weight': torch.zeros(1)})
    with pytest.raises(ValueError, match='1 unused'):
        load_imagenet_weights(EfficientNetLite0(), extra)
    wrong = dict(imagenet_state, **{'_fc.bias': torch.zeros(10)})
    with pytest.raises(ValueError, match='_fc.bias: shape'):
        load_imagenet_weights(EfficientNetLite0(), wrong)


def test_same_padding_is_tensorflow_style_for_even_sizes():
    assert same_padding(3, 2) == (0, 1)
    assert same_padding(5, 2) == (1, 2)
    assert same_padding(5, 1) == (2, 2)
    assert same_padding(3, 1) == (1, 1)


@pytest.mark.parametrize('kernel,stride', [(3, 1), (5, 1), (3, 2), (5, 2)])
@pytest.mark.parametrize('size', [(32, 64), (2, 4), (6, 2)])
def test_convolutions_pad_as_tensorflow_same(kernel, stride, size):
    """SamePaddedConv2d equals an explicit SAME pad and a plain convolution, edges included."""
    torch.manual_seed(kernel + stride)
    conv = SamePaddedConv2d(8, 8, kernel, stride=stride, groups=8)
    x = torch.randn(1, 8, *size)
    before, after = same_padding(kernel, stride)
    expected = F.conv2d(F.pad(x, (before, after, before, after)), conv.weight,
                        stride=stride, groups=8)
    with torch.no_grad():
        for memory_format in (torch.contiguous_format, torch.channels_last):
            actual = conv(x.contiguous(memory_format=memory_format))
            assert actual.shape == expected.shape == (1, 8, size[0] // stride,
                                                      size[1] // stride)
            assert torch.allclose(actual, expected, atol=1e-5)


def test_the_trunk_reuses_the_classifiers_blocks_and_returns_five_scales(classifier):
    trunk = EfficientNetLite0Trunk(classifier, depths=(1, 2, 2, 3, 3, 4)).eval()
    assert trunk.blocks[0] is classifier.blocks[0]
    x = torch.randn(1, 3, 64, 96)
    with torch.no_grad():
        features = trunk(x)
        # The full stage outputs equal the classifier's own activations.
        y = torch.clamp(classifier.bn0(classifier.conv_stem(classifier.stem_pad(x))), 0, 6)
        for block in classifier.blocks[:15]:
            y = block(y)
    assert [f.shape[1] for f in features] == [16, 24, 40, 112, 192]
    assert [f.shape[-1] for f in features] == [48, 24, 12, 6, 3]
    assert torch.equal(features[-1], y)


def test_the_trunk_refuses_impossible_depths():
    with pytest.raises(ValueError, match='depths'):
        EfficientNetLite0Trunk(depths=(1, 2, 2, 3, 3))
    with pytest.raises(ValueError, match='depths'):
        EfficientNetLite0Trunk(depths=(1, 3, 2, 3, 3, 4))


def test_inline_same_padding_gives_plain_convolutions_with_the_same_output():
    """The inference copy has fixed kernels (exportable) and computes the same values."""
    torch.manual_seed(3)
    trunk = EfficientNetLite0Trunk().eval()
    x = torch.randn(1, 3, 64, 96)
    with torch.no_grad():
        expected = trunk(x)
        replaced = inline_same_padding(trunk)
        actual = trunk(x)
    assert replaced == len(trunk.blocks)  # one depthwise convolution per block
    assert not any(isinstance(m, SamePaddedConv2d) for m in trunk.modules())
    assert trunk.blocks[1].depthwise_conv.kernel_size == (4, 4)  # stride 2, k 3
    for a, b in zip(actual, expected):
        assert torch.allclose(a, b, atol=1e-5)
