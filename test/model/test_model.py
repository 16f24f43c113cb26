"""Tests of the DR-Stereo network: presets, shapes, gradients, determinism."""

from dr_stereo_ros.model import DRStereo, DRStereoConfig, DRStereoOutput
from dr_stereo_ros.model.dr_stereo import perturb_disparity
from dr_stereo_ros.model.layers import cat_channels, compute_dtype
import pytest
import torch
from torch.utils.flop_counter import FlopCounterMode


def _pair(batch=1, height=64, width=96, shift=6, seed=0):
    gen = torch.Generator().manual_seed(seed)
    left = torch.rand(batch, 3, height, width, generator=gen) * 255
    right = torch.roll(left, -shift, dims=3)
    return left, right


def _count(module):
    return sum(p.numel() for p in module.parameters())


def test_paper_preset_parameter_counts():
    """IGEV-Stereo's 12,598,114 parameters plus the 171,137 of UEC (12.77 M)."""
    model = DRStereo(DRStereoConfig.paper())
    assert _count(model.uec) == 171_137
    assert _count(model) - _count(model.uec) == 12_598_114
    assert _count(model.feature) == pytest.approx(2.12e6, rel=0.01)
    assert _count(model.cnet) == pytest.approx(4.32e6, rel=0.01)
    assert _count(model.update_block) == pytest.approx(4.11e6, rel=0.01)
    assert _count(model.context_zqr_convs) == pytest.approx(1.33e6, rel=0.01)
    assert _count(model.cost_agg) == pytest.approx(0.43e6, rel=0.01)
    assert DRStereoConfig.paper().geo_channels == 162


def test_lite_preset_is_at_most_a_quarter_of_paper_flops():
    """Each preset at its own default updates, on the same input size."""
    left, right = _pair(height=64, width=128)
    flops = {}
    for name in ('paper', 'lite'):
        model = DRStereo(DRStereoConfig.preset(name)).eval()
        counter = FlopCounterMode(display=False)
        with torch.no_grad(), counter:
            model(left, right)
        flops[name] = counter.get_total_flops()
    assert flops['lite'] <= 0.25 * flops['paper']


def test_eval_output_shapes_and_ranges():
    torch.manual_seed(0)
    model = DRStereo(DRStereoConfig.lite()).eval()
    left, right = _pair(batch=2)
    with torch.no_grad():
        out = model(left, right, iters=3)
    assert isinstance(out, DRStereoOutput)
    assert out.disparity.shape == (2, 1, 64, 96)
    assert out.uncertainty.shape == (2, 1, 64, 96)
    assert float(out.uncertainty.min()) >= 0.0 and float(out.uncertainty.max()) <= 1.0
    assert out.disparity_init is None and out.disparity_udr is None
    assert len(out.disparity_iterations) == 1 and len(out.uncertainty_iterations) == 1
    assert torch.isfinite(out.disparity).all()


def test_stages_at_inference_keep_every_update_and_the_udr_probes():
    torch.manual_seed(0)
    model = DRStereo(DRStereoConfig.lite().with_overrides(udr_step=0.5)).eval()
    left, right = _pair()
    with torch.no_grad():
        plain = model(left, right, iters=3)
        staged = model(left, right, iters=3, stages=True)
    assert list(plain.stages()) == ['final']
    assert list(staged.stages()) == ['init', 'udr', 'update 1', 'update 2', 'update 3']
    assert torch.allclose(staged.disparity, plain.disparity, atol=1e-4)
    below, above = staged.uncertainty_probes
    assert below.shape == above.shape == (1, 1, 64, 96) and staged.probe_offset == 2.0
    # UDR moved d_0 by s * (U(d - s) - U(d + s)), s = 0.5 at 1/4 (2 px) resolution.
    moved = staged.disparity_udr - staged.disparity_init
    assert torch.allclose(moved, 2.0 * (below - above), atol=1e-3)


def test_training_output_has_every_intermediate_and_same_type():
    torch.manual_seed(0)
    model = DRStereo(DRStereoConfig.lite().with_overrides(train_iters=3)).train()
    out = model(*_pair())
    assert isinstance(out, DRStereoOutput)
    assert out.disparity_init.shape == out.disparity_udr.shape == (1, 1, 64, 96)
    assert len(out.disparity_iterations) == 3 == len(out.uncertainty_iterations)
    assert out.disparity is out.disparity_iterations[-1]
    assert out.uncertainty is out.uncertainty_iterations[-1]


def test_gradient_reaches_every_parameter():
    torch.manual_seed(0)
    model = DRStereo(DRStereoConfig.lite().with_overrides(train_iters=2)).train()
    out = model(*_pair())
    loss = out.disparity_init.mean() + out.disparity_udr.mean()
    for d, u in zip(out.disparity_iterations, out.uncertainty_iterations):
        loss = loss + d.mean() + u.mean()
    loss.backward()
    missing = [n for n, p in model.named_parameters()
               if p.grad is None or not torch.isfinite(p.grad).all() or
               float(p.grad.abs().sum()) == 0.0]
    # IGEV-Stereo's last hourglass deconvolution has a BatchNorm it never applies;
    # it is kept so that IGEV checkpoints load (and counted in its 12,598,114).
    assert missing == ['cost_agg.conv1_up.bn.weight', 'cost_agg.conv1_up.bn.bias']


def test_cpu_fp32_inference_is_deterministic():
    torch.manual_seed(1)
    model = DRStereo(DRStereoConfig.lite()).eval()
    left, right = _pair()
    with torch.no_grad():
        a = model(left, right, iters=2)
        b = model(left, right, iters=2)
    assert torch.equal(a.disparity, b.disparity)
    assert torch.equal(a.uncertainty, b.uncertainty)


@pytest.mark.parametrize('shape', [(1, 3, 60, 96), (1, 1, 64, 96)])
def test_network_rejects_unpadded_or_wrong_channel_input(shape):
    model = DRStereo(DRStereoConfig.lite()).eval()
    with pytest.raises(ValueError):
        model(torch.zeros(shape), torch.zeros(shape))


def test_network_rejects_mismatched_views():
    model = DRStereo(DRStereoConfig.lite()).eval()
    with pytest.raises(ValueError, match='differ'):
        model(torch.zeros(1, 3, 64, 96), torch.zeros(1, 3, 64, 128))


def test_config_validation_and_round_trip():
    cfg = DRStereoConfig.lite()
    assert DRStereoConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ValueError, match='max_disp'):
        DRStereoConfig(max_disp=100)
    with pytest.raises(ValueError, match='unknown preset'):
        DRStereoConfig.preset('huge')
    with pytest.raises(ValueError, match='unknown DRStereoConfig keys'):
        DRStereoConfig.from_dict({'bogus': 1})


def test_cat_channels_keeps_channels_last_and_casts():
    """A mixed-layout concatenation comes out channels-last, values and dtype as asked."""
    a = torch.randn(1, 3, 4, 5).contiguous(memory_format=torch.channels_last)
    b = torch.randn(1, 1, 4, 5)  # one channel: both layouts, contiguous strides
    c = torch.randn(1, 2, 4, 5)
    out = cat_channels((a, b, c), torch.bfloat16)
    assert out.dtype == torch.bfloat16 and out.stride(1) == 1
    assert torch.equal(out, torch.cat((a, b, c), dim=1).to(torch.bfloat16))
    plain = cat_channels((b, c), torch.float32)
    assert plain.is_contiguous() and torch.equal(plain, torch.cat((b, c), dim=1))
    # Gradients reach every input, in its own dtype, as through a plain cat.
    a, b = (t.clone().requires_grad_() for t in (a, b))
    cat_channels((a, b), torch.bfloat16).float().sum().backward()
    assert a.grad.dtype == b.grad.dtype == torch.float32
    assert torch.equal(a.grad, torch.ones_like(a)) and torch.equal(b.grad, torch.ones_like(b))


def test_compute_dtype_follows_autocast():
    """Activations are cast to autocast's dtype when it is on, else left alone."""
    x = torch.randn(2, 2)
    assert compute_dtype(x) == torch.float32
    with torch.autocast('cpu', dtype=torch.bfloat16):
        assert compute_dtype(x) == torch.bfloat16


def test_lookup_stores_are_bf16_at_inference_only(monkeypatch):
    """Under bf16 autocast without gradients: bf16 G_f stores in eval, fp32 in train."""
    from dr_stereo_ros.model import cost_volume, dr_stereo
    seen = []

    class Recording(cost_volume.GeometryLookup):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            seen.append(self.dtype)

    monkeypatch.setattr(dr_stereo, 'GeometryLookup', Recording)
    torch.manual_seed(0)
    model = DRStereo(DRStereoConfig.lite())
    images = torch.rand(2, 1, 3, 64, 96) * 255
    with torch.no_grad(), torch.autocast('cpu', dtype=torch.bfloat16):
        model.train()  # as in the BatchNorm recompute
        model(images[0], images[1], iters=1)
        model.eval()
        model(images[0], images[1], iters=1)
    assert seen == [torch.float32, torch.bfloat16]


def test_lite_imagenet_costs_no_more_flops_than_lite_at_motorcycle_size():
    """The shipped setting: 1 update on a Motorcycle-size (padded 512 x 768) pair."""
    left = torch.zeros(1, 3, 512, 768)
    flops = {}
    for name in ('lite', 'lite-imagenet'):
        cfg = DRStereoConfig.preset(name).with_overrides(valid_iters=1)
        model = DRStereo(cfg).eval()
        counter = FlopCounterMode(display=False)
        with torch.no_grad(), counter:
            model(left, left)
        flops[name] = counter.get_total_flops()
    assert flops['lite-imagenet'] <= flops['lite']


def test_lite_imagenet_freezes_its_encoder_and_trains_the_rest():
    torch.manual_seed(0)
    cfg = DRStereoConfig.preset('lite-imagenet').with_overrides(train_iters=1)
    model = DRStereo(cfg).train()
    encoder = model.feature.encoder
    assert not encoder.training
    assert not any(p.requires_grad for p in encoder.parameters())
    before = {k: v.clone() for k, v in encoder.state_dict().items()}
    out = model(*_pair())
    (out.disparity_iterations[-1].mean() + out.uncertainty.mean()).backward()
    assert all(torch.equal(before[k], v) for k, v in encoder.state_dict().items())
    assert all(p.grad is not None and float(p.grad.abs().sum()) > 0
               for p in model.feature.adapters.parameters())


def test_the_feature_encoder_is_stored_by_value_and_old_configs_keep_mobilenet():
    cfg = DRStereoConfig.preset('lite-imagenet')
    data = cfg.to_dict()
    assert data['feature_encoder'] == 'efficientnet_lite0'
    assert DRStereoConfig.from_dict(data) == cfg
    del data['feature_encoder']  # a checkpoint written before the field existed
    assert DRStereoConfig.from_dict(data) == DRStereoConfig.lite()
    with pytest.raises(ValueError, match='feature_encoder must be one of'):
        DRStereoConfig(feature_encoder='resnet')


def test_perturbing_the_disparity_adds_a_smooth_bounded_offset_and_clamps_at_zero():
    torch.manual_seed(0)
    disp = torch.full((2, 1, 16, 24), 5.0)
    moved = perturb_disparity(disp, 1.5)
    offset = moved - disp
    assert float(offset.abs().max()) <= 1.5
    assert float(offset.abs().mean()) > 0.2
    assert not torch.equal(offset[0], offset[1])  # one field per sample
    # Smooth: neighbouring pixels differ far less than the amplitude.
    assert float((offset[..., 1:] - offset[..., :-1]).abs().max()) < 0.75
    assert float(perturb_disparity(torch.zeros(1, 1, 8, 8), 3.0).min()) == 0.0


def test_state_noise_moves_the_updates_start_in_training_only():
    config = DRStereoConfig.lite().with_overrides(train_iters=1, valid_iters=1)
    torch.manual_seed(0)
    model = DRStereo(config)
    left, right = torch.rand(1, 3, 64, 96) * 255, torch.rand(1, 3, 64, 96) * 255
    outputs = {}
    model.eval()
    for noise in (0.0, 1.0):
        model.state_noise = noise
        with torch.no_grad():
            outputs['eval', noise] = model(left, right).disparity
    model.train()  # from here on BatchNorm's running statistics change
    for noise in (0.0, 1.0):
        model.state_noise = noise
        torch.manual_seed(1)
        out = model(left, right)
        outputs['udr', noise] = out.disparity_udr.detach()
        outputs['train', noise] = out.disparity.detach()
    assert torch.equal(outputs['eval', 0.0], outputs['eval', 1.0])
    assert torch.equal(outputs['udr', 0.0], outputs['udr', 1.0])
    assert float((outputs['train', 0.0] - outputs['train', 1.0]).abs().mean()) > 0.1
