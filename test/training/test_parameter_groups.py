"""Parameter groups: a pretrained encoder frozen or fine-tuned slower; a head-only run."""

from dr_stereo_ros.model import DRStereo, DRStereoConfig
from dr_stereo_ros.model.layers import FrozenBatchNorm2d
from dr_stereo_ros.training.parameter_groups import (parameter_groups,
                                                     pretrained_encoder_weights,
                                                     set_training_mode, trained_modules,
                                                     TrainedPart)
from dr_stereo_ros.training.trainer import TrainConfig
import pytest
import torch


def _model(preset):
    torch.manual_seed(0)
    return DRStereo(DRStereoConfig.preset(preset).with_overrides(train_iters=1))


def _encoder_batch_norms(model):
    return [p for m in model.feature.encoder.modules() if isinstance(m, FrozenBatchNorm2d)
            for p in [*m.parameters(recurse=False), *m.buffers(recurse=False)]]


def test_a_frozen_encoder_is_left_out_of_the_optimiser():
    model = _model('lite-imagenet')
    groups = parameter_groups(model, 1e-4, 0.0)
    assert len(groups) == 1 and groups[0]['lr'] == 1e-4
    encoder = {id(p) for p in model.feature.encoder.parameters()}
    assert not encoder & {id(p) for p in groups[0]['params']}
    assert not any(p.requires_grad for p in model.feature.encoder.parameters())
    # Every other parameter trains.
    trained = {id(p) for p in groups[0]['params']}
    assert trained == {id(p) for p in model.parameters() if id(p) not in encoder}


def test_a_fine_tuned_encoder_trains_its_convolutions_slower_and_keeps_its_batch_norms():
    model = _model('lite-imagenet')
    groups = parameter_groups(model, 1e-4, 0.1)
    assert [g['lr'] for g in groups] == [1e-4, pytest.approx(1e-5)]
    encoder = pretrained_encoder_weights(model)
    assert {id(p) for p in groups[1]['params']} == {id(p) for p in encoder}
    # The stem, every block's three convolutions (the expansion is absent in stage 0).
    blocks = len(model.feature.encoder.blocks)
    assert len(encoder) == 1 + 3 * blocks - 1
    assert all(p.requires_grad and p.dim() == 4 for p in encoder)
    frozen = _encoder_batch_norms(model)
    before = [t.clone() for t in frozen]
    weights = [p.clone() for p in encoder]
    optimizer = torch.optim.AdamW(groups)
    model.train()
    left = torch.rand(1, 3, 64, 96) * 255
    out = model(left, torch.roll(left, -4, dims=3))
    out.disparity.abs().mean().backward()
    optimizer.step()
    assert all(not torch.equal(a, p) for a, p in zip(weights, encoder))
    assert all(torch.equal(a, t) for a, t in zip(before, frozen))
    assert not any(t.requires_grad for t in frozen)


def test_the_scale_needs_a_pretrained_encoder():
    with pytest.raises(ValueError, match='needs a pretrained encoder'):
        parameter_groups(_model('lite'), 1e-4, 0.1)
    assert len(parameter_groups(_model('lite'), 1e-4, 0.0)) == 1
    with pytest.raises(ValueError, match="preset 'lite' has none"):
        TrainConfig(preset='lite', encoder_lr_scale=0.1)
    with pytest.raises(ValueError, match=r'must be in \[0, 1\]'):
        TrainConfig(preset='lite-imagenet', encoder_lr_scale=2.0)


def test_an_uncertainty_run_trains_only_the_head_and_runs_the_rest_as_at_inference():
    model = _model('lite')
    groups = parameter_groups(model, 1e-4, 0.0, TrainedPart.UNCERTAINTY)
    assert len(groups) == 1 and groups[0]['lr'] == 1e-4
    head = {id(p) for p in model.uec.parameters()}
    assert {id(p) for p in groups[0]['params']} == head
    assert all(p.requires_grad == (id(p) in head) for p in model.parameters())
    set_training_mode(model, TrainedPart.UNCERTAINTY)
    assert model.training and model.uec.training
    others = [m for name, m in model.named_modules() if name and not name.startswith('uec')]
    assert others and not any(m.training for m in others)
    body = {k: v.clone() for k, v in model.state_dict().items() if not k.startswith('uec.')}
    head_stats = model.uec.res1.norm1.running_mean.clone()
    optimizer = torch.optim.AdamW(groups)
    left = torch.rand(1, 3, 64, 96) * 255
    out = model(left, torch.roll(left, -4, dims=3))
    assert out.disparity_init is not None  # the network's flag says training
    (out.disparity.abs().mean() + out.uncertainty.mean()).backward()
    optimizer.step()
    # The body's weights and BatchNorm statistics stay; the head's statistics move.
    for key, value in model.state_dict().items():
        if key in body:
            assert torch.equal(value, body[key]), key
    assert not torch.equal(model.uec.res1.norm1.running_mean, head_stats)
    assert trained_modules(model, TrainedPart.WHOLE) is model
    set_training_mode(model, TrainedPart.WHOLE)
    assert all(m.training for m in model.modules())


def test_an_uncertainty_run_does_not_train_the_encoder():
    with pytest.raises(ValueError, match='trains only the uncertainty part'):
        parameter_groups(_model('lite-imagenet'), 1e-4, 0.2, TrainedPart.UNCERTAINTY)


def test_an_uncertainty_run_trains_the_image_cue_with_the_head():
    torch.manual_seed(0)
    model = DRStereo(DRStereoConfig.lite().with_overrides(train_iters=1, uec_image_channels=8))
    groups = parameter_groups(model, 1e-4, 0.0, TrainedPart.UNCERTAINTY)
    head = {id(p) for m in (model.uec, model.uec_image) for p in m.parameters()}
    assert {id(p) for p in groups[0]['params']} == head
    set_training_mode(model, TrainedPart.UNCERTAINTY)
    assert model.uec.training and model.uec_image.training
    assert not model.update_block.training and not model.feature.training
    assert [id(m) for m in trained_modules(model, TrainedPart.UNCERTAINTY).children()] == [
        id(model.uec), id(model.uec_image)]
    torch.nn.init.normal_(model.uec_image.expand.weight, std=0.1)  # as after some steps
    body = {k: v.clone() for k, v in model.state_dict().items() if not k.startswith('uec')}
    cue = {k: v.clone() for k, v in model.uec_image.state_dict().items()}
    optimizer = torch.optim.AdamW(groups)
    left = torch.rand(1, 3, 64, 96) * 255
    out = model(left, torch.roll(left, -4, dims=3))
    (out.disparity.abs().mean() + out.uncertainty.mean()).backward()
    optimizer.step()
    assert all(torch.equal(v, body[k]) for k, v in model.state_dict().items() if k in body)
    assert all(not torch.equal(v, cue[k]) for k, v in model.uec_image.state_dict().items())


def test_a_refinement_run_trains_the_updates_and_uec_and_freezes_the_cost_volume():
    model = _model('lite')
    groups = parameter_groups(model, 1e-4, part=TrainedPart.REFINEMENT)
    trained = {id(p) for p in groups[0]['params']}
    for name in ('uec', 'cnet', 'update_block', 'spx_gru', 'context_zqr_convs'):
        assert {id(p) for p in getattr(model, name).parameters()} <= trained
    for name in ('feature', 'cost_agg', 'classifier', 'corr_stem', 'spx'):
        params = list(getattr(model, name).parameters())
        assert params and not any(p.requires_grad for p in params)
    set_training_mode(model, TrainedPart.REFINEMENT)
    assert model.training and model.update_block.training and model.uec.training
    assert not model.cost_agg.training and not model.feature.training
    left = torch.rand(1, 3, 64, 96) * 255
    out = model(left, torch.roll(left, -4, dims=3))
    # The initial disparity comes from frozen modules alone: no graph behind it.
    assert not out.disparity_init.requires_grad
    assert out.disparity.requires_grad


def test_a_refinement_run_can_train_the_disparity_head_and_motion_encoder_faster():
    model = _model('lite')
    groups = parameter_groups(model, 1e-4, part=TrainedPart.REFINEMENT, update_lr_scale=4.0)
    assert [g['lr'] for g in groups] == [1e-4, pytest.approx(4e-4)]
    fast = {id(p) for p in groups[1]['params']}
    block = model.update_block
    assert fast == {id(p) for m in (block.disp_head, block.encoder) for p in m.parameters()}
    slow = {id(p) for p in groups[0]['params']}
    assert not slow & fast
    assert {id(p) for p in block.gru04.parameters()} <= slow
    assert {id(p) for p in model.uec.parameters()} <= slow
    with pytest.raises(ValueError, match='refinement runs'):
        parameter_groups(model, 1e-4, part=TrainedPart.UNCERTAINTY, update_lr_scale=4.0)
    with pytest.raises(ValueError, match='> 0'):
        parameter_groups(model, 1e-4, part=TrainedPart.REFINEMENT, update_lr_scale=0.0)
    with pytest.raises(ValueError, match='refinement runs'):
        TrainConfig(preset='lite', update_lr_scale=2.0)
    TrainConfig(preset='lite', restart_disparity_head=True, motion_feature_scale=0.5)
    with pytest.raises(ValueError, match='does not train'):
        TrainConfig(preset='lite', trained_part='uncertainty', restart_disparity_head=True)
    with pytest.raises(ValueError, match='does not train'):
        TrainConfig(preset='fast', motion_feature_scale=0.5)
    with pytest.raises(ValueError, match='does not train'):
        TrainConfig(preset='lite', trained_part='uncertainty', detach_upsampling_mask=True)
    with pytest.raises(ValueError, match='does not train'):
        TrainConfig(preset='fast', state_noise=1.0)
    with pytest.raises(ValueError, match='state_noise must be >= 0'):
        TrainConfig(preset='lite', state_noise=-1.0)
    with pytest.raises(ValueError, match='motion_feature_scale must be > 0'):
        TrainConfig(preset='lite', trained_part='refinement', motion_feature_scale=0.0)
