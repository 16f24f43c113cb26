"""Tests of the shared convolution building blocks (model/layers.py)."""

from dr_stereo_ros.model import layers
from dr_stereo_ros.model.layers import InstanceNorm2d
import torch
import torch.nn.functional as F


def test_instance_norm_equals_torch_instance_norm_with_gradients():
    """Values and input gradients equal F.instance_norm's (float64, batch 3)."""
    gen = torch.Generator().manual_seed(0)
    x = (torch.randn(3, 5, 7, 9, generator=gen, dtype=torch.float64) * 4 + 2)
    x.requires_grad_()
    weights = torch.randn(3, 5, 7, 9, generator=gen, dtype=torch.float64)
    ours = InstanceNorm2d(5)(x)
    reference = F.instance_norm(x, eps=1e-5)
    torch.testing.assert_close(ours, reference, rtol=1e-10, atol=1e-10)
    got = torch.autograd.grad((ours * weights).sum(), x)[0]
    want = torch.autograd.grad((reference * weights).sum(), x)[0]
    torch.testing.assert_close(got, want, rtol=1e-9, atol=1e-9)
    per_channel = ours.detach()
    torch.testing.assert_close(per_channel.mean(dim=(2, 3)), torch.zeros(3, 5, dtype=x.dtype),
                               rtol=0, atol=1e-10)


def test_instance_norm_keeps_channels_last_bf16_close_to_fp32():
    """A channels-last bf16 input stays so, within bf16 rounding of the fp32 result."""
    gen = torch.Generator().manual_seed(1)
    x = (torch.randn(2, 8, 16, 24, generator=gen) * 3 + 5).bfloat16()
    x = x.contiguous(memory_format=torch.channels_last)
    with torch.no_grad():
        y = InstanceNorm2d(8)(x)
    assert y.dtype == torch.bfloat16
    assert y.is_contiguous(memory_format=torch.channels_last)
    reference = F.instance_norm(x.float().contiguous(), eps=1e-5)
    assert float((y.float() - reference).abs().max()) < 0.02  # |y| < 4: 2**-8 of it


def test_instance_norm_with_statistics_or_affine_is_the_torch_module():
    """Settings GroupNorm does not cover fall back to nn.InstanceNorm2d itself."""
    norm = InstanceNorm2d(4, affine=True)
    with torch.no_grad():
        norm.weight.fill_(2.0)
        norm.bias.fill_(1.0)
    x = torch.randn(2, 4, 5, 6)
    expected = 2.0 * F.instance_norm(x, eps=1e-5) + 1.0
    torch.testing.assert_close(norm(x), expected, rtol=1e-5, atol=1e-5)


def test_instance_norm_keeps_the_input_dtype(monkeypatch):
    """A group_norm that answers in fp32 (as under CUDA autocast) is cast back."""
    real = F.group_norm
    monkeypatch.setattr(layers.F, 'group_norm', lambda *a, **k: real(*a, **k).float())
    x = torch.randn(1, 4, 6, 6).bfloat16()
    y = InstanceNorm2d(4)(x)
    assert y.dtype == torch.bfloat16
    torch.testing.assert_close(y.float(), F.instance_norm(x.float(), eps=1e-5),
                               rtol=0.02, atol=0.02)
