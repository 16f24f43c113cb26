"""``dr-stereo-train``: the export of the shipped-weights file, and the training options."""

from dr_stereo_ros.commands import train as cli
from dr_stereo_ros.model import DRStereo, DRStereoConfig
from dr_stereo_ros.model.checkpoint import read_checkpoint, save_checkpoint
import pytest
import torch


@pytest.fixture
def quick_record(monkeypatch):
    """
    Replace the export's Motorcycle record by the staged file's settings.

    The record is a full-size evaluation (with SGBM) that the first test checks; the
    tests of the other export options only need to know which file it was run on.
    """
    def record(staged):
        config = read_checkpoint(staged)['config']
        values = dict.fromkeys(('bad2', 'sgbm_bad2', 'epe', 'sgbm_epe', 'auc',
                                'oracle_auc', 'random_auc'), 0.5)
        return dict(values, settings=f"cpu fp32, {config['valid_iters']} updates")
    monkeypatch.setattr(cli, 'motorcycle_record', record)


def test_export_writes_half_precision_weights_with_motorcycle_record(tmp_path, capsys):
    torch.manual_seed(0)
    run = tmp_path / 'run'
    run.mkdir()
    save_checkpoint(run / 'best.pt', DRStereo(DRStereoConfig.lite()),
                    metadata={'steps': 7, 'validation': {'val_bad2': 0.5}})
    target = tmp_path / 'weights.pt'
    assert cli.main(['--run-dir', str(run), '--export', str(target)]) == 0
    payload = read_checkpoint(target)
    assert {v.dtype for v in payload['state_dict'].values() if v.is_floating_point()} == \
        {torch.float16}
    assert not list(tmp_path.glob('*.staged'))
    meta = payload['metadata']
    assert meta['steps'] == 7 and meta['exported_from'] == str(run / 'best.pt')
    record = meta['motorcycle']
    # SGBM's numbers do not depend on the network: the same run's baseline.
    assert record['sgbm_bad2'] == pytest.approx(0.187, abs=0.01)
    assert record['sgbm_density'] < 1.0 and record['density'] == 1.0
    assert 'fp32' in record['settings'] and 0.0 < record['random_auc'] <= 1.0
    assert 'Motorcycle (recorded, not used for selection)' in capsys.readouterr().out


def test_export_without_checkpoint_fails_with_message(tmp_path, capsys):
    assert cli.main(['--run-dir', str(tmp_path), '--export', str(tmp_path / 'w.pt')]) == 2
    assert 'no checkpoint' in capsys.readouterr().err


def test_export_can_set_the_inference_updates(tmp_path, quick_record):
    run = tmp_path / 'run'
    run.mkdir()
    save_checkpoint(run / 'last.pt', DRStereo(DRStereoConfig.lite()), metadata={'steps': 3})
    target = tmp_path / 'weights.pt'
    assert cli.main(['--run-dir', str(run), '--export', str(target), '--valid-iters', '6']) == 0
    payload = read_checkpoint(target)
    assert DRStereoConfig.lite().valid_iters != 6
    assert payload['config']['valid_iters'] == 6
    assert payload['config']['train_iters'] == DRStereoConfig.lite().train_iters
    assert '6 updates' in payload['metadata']['motorcycle']['settings']


def test_export_can_set_the_udr_step(tmp_path, quick_record, capsys):
    run = tmp_path / 'run'
    run.mkdir()
    save_checkpoint(run / 'last.pt', DRStereo(DRStereoConfig.lite()), metadata={'steps': 3})
    target = tmp_path / 'weights.pt'
    assert DRStereoConfig.lite().udr_step != 1.0
    assert cli.main(['--run-dir', str(run), '--export', str(target), '--udr-step', '1']) == 0
    assert read_checkpoint(target)['config']['udr_step'] == 1.0
    assert cli.main(['--run-dir', str(run), '--export', str(target), '--udr-step', '-1']) == 2
    assert '--udr-step must be >= 0' in capsys.readouterr().err


def test_export_rejects_zero_updates(tmp_path, capsys):
    run = tmp_path / 'run'
    run.mkdir()
    save_checkpoint(run / 'last.pt', DRStereo(DRStereoConfig.lite()))
    assert cli.main(['--run-dir', str(run), '--export', str(tmp_path / 'w.pt'),
                     '--valid-iters', '0']) == 2
    assert '--valid-iters must be >= 1' in capsys.readouterr().err


def test_export_can_recompute_batch_norm_statistics_on_the_runs_data(tmp_path, quick_record,
                                                                     capsys):
    torch.manual_seed(0)
    run = tmp_path / 'run'
    run.mkdir()
    model = DRStereo(DRStereoConfig.lite())
    train_config = {'preset': 'lite', 'crop': [64, 96], 'batch_size': 1, 'seed': 3,
                    'steps': 10, 'train_iters': 2, 'precision': 'fp32', 'no_such_key': 1}
    save_checkpoint(run / 'best.pt', model, metadata={'train_config': train_config,
                                                      'validation': {'val_bad2': 0.5}})
    target = tmp_path / 'weights.pt'
    assert cli.main(['--run-dir', str(run), '--export', str(target), '--bn-batches', '2']) == 0
    meta = read_checkpoint(target)['metadata']
    assert meta['batch_norm_statistics'] == \
        'recomputed over the first 2 training batches at export'
    assert 'validation' not in meta and meta['validation_before_recompute']['val_bad2'] == 0.5
    exported = read_checkpoint(target)['state_dict']
    key = 'uec.res1.norm1.running_mean'
    assert not torch.allclose(exported[key].float(), model.state_dict()[key])
    assert 'BatchNorm statistics recomputed over 2 training batches' in capsys.readouterr().out
    save_checkpoint(run / 'best.pt', model, metadata={'steps': 1})
    assert cli.main(['--run-dir', str(run), '--export', str(target), '--bn-batches', '2']) == 2
    assert 'records no train_config' in capsys.readouterr().err


def test_an_uncertainty_runs_export_recomputes_only_the_heads_statistics(tmp_path, quick_record):
    torch.manual_seed(0)
    run = tmp_path / 'run'
    run.mkdir()
    model = DRStereo(DRStereoConfig.lite())
    train_config = {'preset': 'lite', 'crop': [64, 96], 'batch_size': 1, 'seed': 3,
                    'steps': 10, 'train_iters': 1, 'precision': 'fp32',
                    'trained_part': 'uncertainty', 'bn_batches': 2}
    save_checkpoint(run / 'best.pt', model, metadata={'train_config': train_config,
                                                      'validation': {'val_auc': 0.1}})
    target = tmp_path / 'weights.pt'
    assert cli.main(['--run-dir', str(run), '--export', str(target), '--bn-batches', '2']) == 0
    payload = read_checkpoint(target)
    own = model.state_dict()
    moved = {key.split('.')[0] for key, value in payload['state_dict'].items()
             if 'running' in key and not torch.allclose(value.float(), own[key], atol=1e-3)}
    assert moved == {'uec'}
    assert payload['metadata']['validation']['val_auc'] == 0.1  # scored with these


def test_training_takes_the_trained_part_and_the_validation_updates(tmp_path, monkeypatch):
    seen = {}

    class Stop(Exception):
        pass

    def capture(config, *args, **kwargs):
        seen['config'] = config
        raise Stop

    monkeypatch.setattr(cli, 'Trainer', capture)
    with pytest.raises(Stop):
        cli.main(['--run-dir', str(tmp_path), '--trained-part', 'uncertainty',
                  '--valid-iters', '1', '--steps', '5'])
    assert seen['config'].trained_part.value == 'uncertainty'
    assert seen['config'].valid_iters == 1
    assert [d.value for d in seen['config'].train_domains] == ['standard']
    assert seen['config'].model_config().uec_image_channels == 0  # the preset's
    with pytest.raises(Stop):
        cli.main(['--run-dir', str(tmp_path), '--uec-image-channels', '16'])
    assert seen['config'].model_config().uec_image_channels == 16
    assert seen['config'].model_config().disp_head_leak == 0.0  # the preset's
    with pytest.raises(Stop):
        cli.main(['--run-dir', str(tmp_path), '--disp-head-leak', '0.1',
                  '--trained-part', 'refinement', '--restart-disparity-head',
                  '--update-lr-scale', '2', '--motion-feature-scale', '0.2',
                  '--detach-upsampling-mask', '--state-noise', '1.5'])
    assert seen['config'].model_config().disp_head_leak == 0.1
    assert seen['config'].restart_disparity_head
    assert seen['config'].update_lr_scale == 2.0
    assert seen['config'].motion_feature_scale == 0.2
    assert seen['config'].detach_upsampling_mask
    assert seen['config'].state_noise == 1.5
    with pytest.raises(SystemExit):
        cli.main(['--run-dir', str(tmp_path), '--trained-part', 'head'])


def test_training_draws_its_pairs_from_the_named_domains(tmp_path, monkeypatch):
    seen = {}

    class Stop(Exception):
        pass

    def capture(config, run_dir, train_set, val_set, metadata, **kwargs):
        seen.update(config=config, train_set=train_set, val_set=val_set, metadata=metadata)
        raise Stop

    monkeypatch.setattr(cli, 'Trainer', capture)
    with pytest.raises(Stop):
        cli.main(['--run-dir', str(tmp_path), '--steps', '5',
                  '--train-domains', 'standard,photometric'])
    assert [d.value for d in seen['train_set'].domains] == ['standard', 'photometric']
    assert seen['train_set'].configs[1].max_noise_std > seen['train_set'].configs[0].max_noise_std
    assert seen['val_set'].seed == 12345 and not hasattr(seen['val_set'], 'domains')
    assert 'domains standard, photometric' in seen['metadata']['training_data']
    with pytest.raises(SystemExit):
        cli.main(['--run-dir', str(tmp_path), '--train-domains', 'shifted'])
