"""Trainer: the loss falls on tiny crops and resuming continues exactly."""

import json

from dr_stereo_ros.data.synthetic import SyntheticDomain
from dr_stereo_ros.model import DRStereoConfig
from dr_stereo_ros.model.checkpoint import load_checkpoint
from dr_stereo_ros.training import trainer as trainer_module
from dr_stereo_ros.training.parameter_groups import TrainedPart
from dr_stereo_ros.training.trainer import TrainConfig, Trainer, training_uses_bf16
import pytest
import torch
from torch.utils.data import Dataset


class ShiftedTextures(Dataset):
    """Random textures with a constant known disparity: item i is a pure function of i."""

    def __init__(self, length=64, height=64, width=96):
        self.length, self.height, self.width = length, height, width

    def __len__(self):
        return self.length

    def __getitem__(self, index):
        gen = torch.Generator().manual_seed(index % 4)
        shift = 4 + index % 4
        wide = torch.rand(3, self.height, self.width + shift, generator=gen) * 255
        left = wide[:, :, shift:]
        right = wide[:, :, :self.width]
        disparity = torch.full((1, self.height, self.width), float(shift))
        return {'left': left.contiguous(), 'right': right.contiguous(),
                'disparity': disparity, 'valid': torch.ones_like(disparity, dtype=torch.bool)}


def _config(**kw):
    base = {'preset': 'lite', 'steps': 40, 'batch_size': 1, 'crop': (64, 96), 'lr': 1e-3,
            'train_iters': 2, 'precision': 'fp32', 'validate_every': 0, 'num_workers': 0,
            'checkpoint_minutes': 1e6, 'bn_batches': 2}
    base.update(kw)
    return TrainConfig(**base)


def test_a_few_steps_lower_the_loss(tmp_path):
    torch.set_num_threads(2)
    trainer = Trainer(_config(), tmp_path, ShiftedTextures())
    losses = []
    trainer.train(max_steps=24, progress=False,
                  on_step=lambda step, m: losses.append(m['total']))
    assert len(losses) == 24
    first, last = sum(losses[:4]) / 4, sum(losses[-4:]) / 4
    assert last < 0.8 * first, (first, last)
    assert (tmp_path / 'last.pt').is_file()
    model, meta = load_checkpoint(tmp_path / 'last.pt')
    assert meta['steps'] == 24


def test_resume_continues_exactly(tmp_path):
    data = ShiftedTextures()
    straight = Trainer(_config(), tmp_path / 'a', data)
    straight.train(max_steps=4, progress=False)

    first = Trainer(_config(), tmp_path / 'b', data)
    first.train(max_steps=2, progress=False)
    resumed = Trainer(_config(), tmp_path / 'b', data)
    assert resumed.resume()
    assert resumed.state.step == 2
    resumed.train(max_steps=2, progress=False)

    a, b = straight.model.state_dict(), resumed.model.state_dict()
    assert a.keys() == b.keys()
    for key in a:
        assert torch.equal(a[key], b[key]), key
    assert resumed.scheduler.get_last_lr() == straight.scheduler.get_last_lr()


def test_resume_drops_metrics_logged_after_the_checkpoint(tmp_path):
    data = ShiftedTextures()
    Trainer(_config(), tmp_path, data).train(max_steps=10, progress=False)
    metrics = tmp_path / 'metrics.jsonl'
    logged = metrics.read_text()
    assert [json.loads(line)['step'] for line in logged.splitlines()] == [10]
    # A run killed after logging step 20 and before its next checkpoint, mid-line.
    metrics.write_text(logged + json.dumps({'step': 20, 'total': 1.0}) + '\n{"step": 3')
    resumed = Trainer(_config(), tmp_path, data)
    assert resumed.resume() and resumed.state.step == 10
    assert metrics.read_text() == logged
    assert 'dropped 2 metrics rows' in (tmp_path / 'train.log').read_text()
    resumed.train(max_steps=10, progress=False)
    steps = [json.loads(line)['step'] for line in metrics.read_text().splitlines()]
    assert steps == [10, 20]


def test_resume_refuses_a_run_with_other_settings(tmp_path):
    data = ShiftedTextures()
    Trainer(_config(), tmp_path, data).train(max_steps=1, progress=False)
    other = Trainer(_config(lr=5e-4), tmp_path, data)
    with pytest.raises(ValueError, match=r'different settings \(lr 0.001 -> 0.0005\)'):
        other.resume()
    # Worker count and checkpoint/validation intervals do not change the trajectory.
    same = Trainer(_config(num_workers=1, checkpoint_minutes=3.0, validate_every=5),
                   tmp_path, data)
    assert same.resume() and same.state.step == 1


def test_best_score_restarts_when_the_validation_set_changes(tmp_path):
    data = ShiftedTextures(length=8)
    first = Trainer(_config(validate_every=1, val_samples=2), tmp_path, data, val_set=data)
    first.train(max_steps=1, progress=False)
    assert first.state.best_val <= 1.0 and (tmp_path / 'best.pt').is_file()
    same = Trainer(_config(validate_every=1, val_samples=2), tmp_path, data, val_set=data)
    assert same.resume() and same.state.best_val == first.state.best_val
    more = Trainer(_config(validate_every=1, val_samples=3), tmp_path, data, val_set=data)
    assert more.resume() and more.state.best_val == float('inf')
    other_bn = Trainer(_config(validate_every=1, val_samples=2, bn_batches=0), tmp_path,
                       data, val_set=data)
    assert other_bn.resume() and other_bn.state.best_val == float('inf')
    assert 'BatchNorm statistics over 2 -> 0 batches' in (tmp_path / 'train.log').read_text()
    other_iters = Trainer(_config(validate_every=1, val_samples=2, valid_iters=1), tmp_path,
                          data, val_set=data)
    assert other_iters.resume() and other_iters.state.best_val == float('inf')
    assert 'None -> 1 updates' in (tmp_path / 'train.log').read_text()
    with pytest.raises(ValueError, match='val_samples must be >= 1'):
        _config(val_samples=0)


def test_validation_uses_batch_norm_statistics_of_the_first_training_batches(tmp_path):
    data = ShiftedTextures(length=8)
    trainer = Trainer(_config(validate_every=1, val_samples=1, bn_batches=3), tmp_path,
                      data, val_set=data)
    trainer.train(max_steps=1, progress=False)
    stats = {k: v.clone() for k, v in trainer.model.state_dict().items() if 'running' in k}
    assert stats
    # The same items again (a resumed run, or an export) give the same statistics,
    # whatever the moving averages had drifted to since.
    trainer.model.train()
    with torch.no_grad():
        trainer.model(data[5]['left'][None], data[5]['right'][None])
    drifted = trainer.model.state_dict()
    assert any(not torch.equal(drifted[k], v) for k, v in stats.items())
    assert trainer.recompute_batch_norm() == 3
    for key, value in trainer.model.state_dict().items():
        if key in stats:
            torch.testing.assert_close(value, stats[key], rtol=0, atol=0)
    best, _ = load_checkpoint(tmp_path / 'best.pt')
    for key, value in best.state_dict().items():
        if key in stats:
            torch.testing.assert_close(value, stats[key], rtol=0, atol=0)
    with pytest.raises(ValueError, match='bn_batches must be >= 0'):
        _config(bn_batches=-1)


def test_validation_does_not_change_the_training_trajectory(tmp_path):
    """The recompute before each validation touches only the running statistics."""
    data = ShiftedTextures(length=16)
    plain = Trainer(_config(batch_size=2), tmp_path / 'a', data)
    plain.train(max_steps=3, progress=False)
    validated = Trainer(_config(batch_size=2, validate_every=1, val_samples=1), tmp_path / 'b',
                        data, val_set=data)
    validated.train(max_steps=3, progress=False)
    for (key, a), b in zip(plain.model.named_parameters(), validated.model.parameters()):
        assert torch.equal(a, b), key
    short = Trainer(_config(batch_size=2, bn_batches=4), tmp_path / 'c', ShiftedTextures(1))
    assert short.recompute_batch_norm() == 0  # no full batch: statistics kept


def test_udr_step_overrides_the_preset_and_is_part_of_the_run(tmp_path):
    assert _config().model_config().udr_step == DRStereoConfig.lite().udr_step
    assert _config(udr_step=1.5).model_config().udr_step == 1.5
    with pytest.raises(ValueError, match='udr_step must be >= 0'):
        _config(udr_step=-0.5)
    data = ShiftedTextures(length=8)
    Trainer(_config(udr_step=1.5), tmp_path, data).train(max_steps=1, progress=False)
    with pytest.raises(ValueError, match='udr_step 1.5 -> None'):
        Trainer(_config(), tmp_path, data).resume()


def test_auto_precision_trains_bf16_only_where_the_cpu_has_bf16_units(tmp_path, monkeypatch):
    """'auto' is fp32 on an AVX2-only CPU, bf16 with AMX; 'bf16' forces autocast on."""
    cpu = torch.device('cpu')
    monkeypatch.setattr(trainer_module, 'cpu_has_fast_bf16', lambda: False)
    assert not training_uses_bf16('auto', cpu)
    assert training_uses_bf16('bf16', cpu) and not training_uses_bf16('fp32', cpu)
    data = ShiftedTextures(length=4)
    assert not Trainer(_config(precision='auto'), tmp_path / 'a', data).autocast_bf16
    monkeypatch.setattr(trainer_module, 'cpu_has_fast_bf16', lambda: True)
    assert training_uses_bf16('auto', cpu)
    trainer = Trainer(_config(precision='auto'), tmp_path / 'b', data)
    assert trainer.autocast_bf16
    trainer.train(max_steps=1, progress=False)
    assert "(bf16 autocast, precision 'auto')" in (tmp_path / 'b' / 'train.log').read_text()
    # The precision only changes rounding: a run resumes under another one.
    resumed = Trainer(_config(precision='fp32'), tmp_path / 'b', data)
    assert resumed.resume() and resumed.state.step == 1 and not resumed.autocast_bf16
    assert TrainConfig().precision == 'auto'
    for bad in ('fp16', 'half'):
        with pytest.raises(ValueError, match='precision must be one of'):
            _config(precision=bad)
        with pytest.raises(ValueError, match='precision must be one of'):
            training_uses_bf16(bad, cpu)


def test_channels_last_follows_inference_and_only_changes_rounding(tmp_path):
    data = ShiftedTextures(length=4)
    auto = Trainer(_config(precision='bf16'), tmp_path / 'auto', data)
    assert auto.channels_last  # on the CPU, as at inference, in bf16 and fp32
    assert Trainer(_config(), tmp_path / 'fp32', data).channels_last
    conv3d = next(m for m in auto.model.modules() if isinstance(m, torch.nn.Conv3d))
    assert conv3d.weight.is_contiguous(memory_format=torch.channels_last_3d)

    losses = {}
    for layout in (False, True):
        trainer = Trainer(_config(channels_last=layout), tmp_path / str(layout), data)
        assert trainer.channels_last is layout
        trainer.train(max_steps=2, progress=False,
                      on_step=lambda step, m, k=layout: losses.setdefault(k, []).append(
                          m['total']))
    assert losses[True] == pytest.approx(losses[False], rel=1e-4)

    # The checkpoint loads into a contiguous network with the same values, and the run
    # resumes in the other layout (it is not one of the settings that must match).
    model, _ = load_checkpoint(tmp_path / 'True' / 'last.pt')
    trained = trainer.model.state_dict()
    for key, value in model.state_dict().items():
        assert torch.equal(value, trained[key]), key
    other = Trainer(_config(channels_last=False), tmp_path / 'True', data)
    assert other.resume() and other.state.step == 2


def test_a_lite_imagenet_run_warm_starts_from_lite_weights(tmp_path):
    from dr_stereo_ros.model import DRStereo
    from dr_stereo_ros.model.checkpoint import save_checkpoint
    from dr_stereo_ros.model.efficientnet_lite import (EfficientNetLite0,
                                                       EfficientNetLite0Trunk,
                                                       load_imagenet_weights)
    torch.manual_seed(0)
    source = DRStereo(DRStereoConfig.lite())
    path = save_checkpoint(tmp_path / 'lite.pt', source, metadata={'steps': 7})
    trainer = Trainer(_config(preset='lite-imagenet', steps=2), tmp_path / 'run',
                      ShiftedTextures(length=8))
    trainer.init_from_checkpoint(path, adapter_batches=2)
    imagenet = EfficientNetLite0Trunk(load_imagenet_weights(EfficientNetLite0())).state_dict()
    encoder = trainer.model.feature.encoder.state_dict()
    assert all(torch.equal(imagenet[k], encoder[k]) for k in imagenet)
    record = trainer.metadata['initialised_from']
    assert record['steps'] == 7 and len(record['adapter_r_squared']) == 4
    assert record['kept_tensors'] > 400
    own = trainer.model.state_dict()
    assert torch.equal(own['cnet.conv1.weight'], source.state_dict()['cnet.conv1.weight'])
    trainer.train(progress=False)
    after = trainer.model.feature.encoder.state_dict()
    assert all(torch.equal(imagenet[k], after[k]) for k in imagenet)


def test_an_uncertainty_run_changes_only_the_head_and_keeps_best_by_the_auc(tmp_path):
    torch.set_num_threads(2)
    data = ShiftedTextures(length=16)
    whole = Trainer(_config(), tmp_path / 'whole', data)
    whole.save()
    run = _config(trained_part='uncertainty', validate_every=2, val_samples=2, bn_batches=2,
                  valid_iters=1)
    assert run.trained_part is TrainedPart.UNCERTAINTY and run.model_config().valid_iters == 1
    trainer = Trainer(run, tmp_path / 'head', data, val_set=data)
    trainer.model.load_state_dict(whole.model.state_dict())
    start = {k: v.clone() for k, v in trainer.model.state_dict().items()}
    trainer.train(max_steps=4, progress=False)
    state = trainer.model.state_dict()
    changed = {key.split('.')[0] for key in start if not torch.equal(start[key], state[key])}
    assert changed == {'uec'}  # weights and BatchNorm statistics of the body are kept
    rows = [r for r in trainer.state.history if 'val_auc' in r]
    assert len(rows) == 2 and all(0.0 <= r['val_auc'] <= 1.0 for r in rows)
    assert trainer.selection_metric == 'val_auc'
    assert trainer.state.best_val == min(r['val_auc'] for r in rows)
    assert whole.selection_metric == 'val_bad2'
    best, meta = load_checkpoint(tmp_path / 'head' / 'best.pt')
    assert meta['train_config']['trained_part'] == 'uncertainty'
    assert meta['validation']['val_auc'] == trainer.state.best_val
    # A run of the other part cannot resume it.
    with pytest.raises(ValueError, match="trained_part 'uncertainty' -> 'whole'"):
        Trainer(_config(validate_every=2, val_samples=2, valid_iters=1),
                tmp_path / 'head', data).resume()


def test_the_trained_part_and_iterations_are_checked():
    with pytest.raises(ValueError, match='trained_part must be one of whole, uncertainty'):
        _config(trained_part='head')
    with pytest.raises(ValueError, match='must leave it at 0'):
        _config(preset='lite-imagenet', trained_part='uncertainty', encoder_lr_scale=0.2)
    with pytest.raises(ValueError, match='valid_iters must be >= 1'):
        _config(valid_iters=0)


def test_the_training_domains_are_read_checked_and_stored_as_names():
    assert _config().train_domains == (SyntheticDomain.STANDARD,)
    config = _config(train_domains='standard, camera')
    assert config.train_domains == (SyntheticDomain.STANDARD, SyntheticDomain.CAMERA)
    assert _config(train_domains=['photometric']).train_domains == (SyntheticDomain.PHOTOMETRIC,)
    assert trainer_module._config_dict(config)['train_domains'] == ['standard', 'camera']
    with pytest.raises(ValueError, match='held-out proxy'):
        _config(train_domains='standard,shifted')
    with pytest.raises(ValueError, match='among standard, photometric, camera'):
        _config(train_domains='indoor')
    with pytest.raises(ValueError, match='each once'):
        _config(train_domains='camera,camera')


def test_the_uncertainty_loss_weight_reaches_the_loss_and_must_be_positive(tmp_path):
    trainer = Trainer(_config(uncertainty_loss_weight=4.0), tmp_path, ShiftedTextures(length=4))
    assert trainer.loss_config.uncertainty_weight == 4.0
    for bad in (0.0, -1.0, float('nan')):
        with pytest.raises(ValueError, match='uncertainty_loss_weight must be a positive'):
            _config(uncertainty_loss_weight=bad)


def test_the_image_cue_setting_reaches_the_network_and_must_not_be_negative():
    assert _config().model_config().uec_image_channels == 0
    assert _config(uec_image_channels=8).model_config().uec_image_channels == 8
    with pytest.raises(ValueError, match='uec_image_channels must be >= 0'):
        _config(uec_image_channels=-2)


def test_validation_scores_every_update_count_and_the_small_disparity_pairs(tmp_path):
    data = ShiftedTextures(length=8)
    trainer = Trainer(_config(validate_every=1, val_samples=2, val_small_samples=1,
                              valid_iters=3, trained_part='refinement'),
                      tmp_path, data, val_set=data, small_val_set=ShiftedTextures(length=2))
    result = trainer.validate()
    assert trainer.selection_metric == 'val_bad1'
    assert {f'val_bad1_it{k}' for k in (1, 2, 3)} <= set(result)
    assert result['val_bad1_it3'] == result['val_bad1']
    assert {'val_median', 'val_init_median', 'val_udr_median', 'val_small_bad1'} <= set(result)
    assert 0.0 <= result['val_small_bad1'] <= 1.0
    log = (tmp_path / 'train.log').read_text()
    assert 'bad-1 by updates 1:' in log and '3:' in log
    again = Trainer(_config(validate_every=1, val_samples=2, val_small_samples=0,
                            valid_iters=3, trained_part='refinement'),
                    tmp_path, data, val_set=data)
    trainer.save()
    assert again.resume() and again.state.best_val == float('inf')


def test_a_fast_run_distils_from_a_teacher_on_every_nth_step(tmp_path):
    from dr_stereo_ros.model import build_network
    from dr_stereo_ros.model.checkpoint import save_checkpoint
    torch.manual_seed(0)
    teacher = save_checkpoint(tmp_path / 'teacher.pt',
                              build_network(DRStereoConfig.fast()).eval())
    config = _config(preset='fast', train_iters=1, teacher=str(teacher), distill_every=2)
    trainer = Trainer(config, tmp_path / 'run', ShiftedTextures())
    steps = []
    trainer.train(max_steps=4, progress=False, on_step=lambda step, m: steps.append(m))
    assert [('distill' in m) for m in steps] == [True, False, True, False]
    assert all(m['distill'] > 0 for m in steps[::2])
    assert not any(p.requires_grad for p in trainer.teacher.parameters())
    with pytest.raises(ValueError, match='trains as a whole'):
        _config(preset='fast', trained_part=TrainedPart.UNCERTAINTY)
    with pytest.raises(ValueError, match='distill_every'):
        _config(distill_every=0)


def test_the_trainer_detaches_the_upsampling_mask_only_when_asked(tmp_path):
    data = ShiftedTextures()
    assert not Trainer(_config(), tmp_path / 'a', data).model.update_block.detach_mask_state
    trainer = Trainer(_config(detach_upsampling_mask=True, state_noise=0.5), tmp_path / 'b',
                      data)
    assert trainer.model.update_block.detach_mask_state
    assert trainer.model.state_noise == 0.5
