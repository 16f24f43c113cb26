"""Checkpoint save/load, error reporting and IGEV-Stereo key compatibility."""

from dr_stereo_ros.model import DRStereo, DRStereoConfig
from dr_stereo_ros.model.checkpoint import (CheckpointError, load_checkpoint,
                                            load_igev_checkpoint, save_checkpoint)
import pytest
import torch


@pytest.fixture(scope='module')
def lite_model():
    torch.manual_seed(3)
    return DRStereo(DRStereoConfig.lite()).eval()


def test_round_trip_keeps_weights_config_and_metadata(tmp_path, lite_model):
    path = save_checkpoint(tmp_path / 'a.pt', lite_model, metadata={'steps': 7})
    model, meta = load_checkpoint(path)
    assert model.config == lite_model.config
    assert meta == {'steps': 7}
    for (k, a), (_, b) in zip(lite_model.state_dict().items(), model.state_dict().items()):
        assert torch.equal(a, b), k
    assert not model.training


def test_override_of_run_settings_only(tmp_path, lite_model):
    path = save_checkpoint(tmp_path / 'a.pt', lite_model)
    model, _ = load_checkpoint(path, config=DRStereoConfig.lite().with_overrides(
        valid_iters=3, udr_step=0.5))
    assert model.config.valid_iters == 3 and model.config.udr_step == 0.5
    with pytest.raises(CheckpointError, match=r"\['uec_dims'\]"):
        load_checkpoint(path, config=DRStereoConfig.lite().with_overrides(uec_dims=(32, 16)))
    with pytest.raises(CheckpointError, match='hidden_dims'):
        load_checkpoint(path, config=DRStereoConfig.paper())


def test_missing_truncated_and_foreign_files_give_clear_errors(tmp_path, lite_model):
    with pytest.raises(CheckpointError, match='does not exist'):
        load_checkpoint(tmp_path / 'nope.pt')
    good = save_checkpoint(tmp_path / 'good.pt', lite_model)
    truncated = tmp_path / 'truncated.pt'
    truncated.write_bytes(good.read_bytes()[:1000])
    with pytest.raises(CheckpointError, match='unreadable'):
        load_checkpoint(truncated)
    garbage = tmp_path / 'garbage.pt'
    garbage.write_bytes(b'not a checkpoint at all')
    with pytest.raises(CheckpointError, match='unreadable'):
        load_checkpoint(garbage)
    foreign = tmp_path / 'foreign.pt'
    torch.save({'weights': torch.zeros(3)}, foreign)
    with pytest.raises(CheckpointError, match='not a dr_stereo_ros checkpoint'):
        load_checkpoint(foreign)


def test_mismatched_weights_are_reported(tmp_path, lite_model):
    path = save_checkpoint(tmp_path / 'a.pt', lite_model)
    payload = torch.load(path, weights_only=True)
    del payload['state_dict']['uec.head.weight']
    payload['state_dict']['extra.weight'] = torch.zeros(1)
    torch.save(payload, path)
    with pytest.raises(CheckpointError, match=r'missing: uec\.head\.weight.*unexpected: '
                                              r'extra\.weight'):
        load_checkpoint(path)


def test_igev_state_dict_with_module_prefix_loads_all_but_uec(tmp_path):
    torch.manual_seed(0)
    paper = DRStereo(DRStereoConfig.paper())
    igev_state = {'module.' + k: v.clone() for k, v in paper.state_dict().items()
                  if not k.startswith('uec.')}
    path = tmp_path / 'igev.pth'
    torch.save(igev_state, path)
    model, report = load_igev_checkpoint(path)
    assert report.unexpected == ()
    assert report.missing and all(k.startswith('uec.') for k in report.missing)
    assert torch.equal(model.state_dict()['update_block.gru04.convz.weight'],
                       paper.state_dict()['update_block.gru04.convz.weight'])
    # IGEV keys that a real checkpoint has, by name.
    keys = set(model.state_dict())
    for key in ('feature.conv_stem.weight', 'feature.block0.0.0.conv_dw.weight',
                'feature.block3.1.2.conv_pwl.weight', 'cnet.outputs04.0.0.conv1.weight',
                'cnet.layer1.0.norm1.running_mean', 'context_zqr_convs.2.weight',
                'update_block.encoder.convc1.weight', 'cost_agg.feature_att_up_8.feat_att.1'
                '.weight', 'spx_2_gru.conv2.bn.weight', 'stem_4.0.conv.weight'):
        assert key in keys, key


def test_igev_state_dict_that_does_not_fit_is_refused(tmp_path):
    lite = DRStereo(DRStereoConfig.lite())
    path = tmp_path / 'wrong.pth'
    torch.save(lite.state_dict(), path)
    with pytest.raises(CheckpointError, match='do not fit'):
        load_igev_checkpoint(path)


def test_half_precision_checkpoint_is_smaller_and_loads_as_float32(tmp_path, lite_model):
    full = save_checkpoint(tmp_path / 'full.pt', lite_model)
    half = save_checkpoint(tmp_path / 'half.pt', lite_model, half_precision=True)
    assert half.stat().st_size < 0.6 * full.stat().st_size
    model, _ = load_checkpoint(half)
    weight = model.state_dict()['uec.head.weight']
    assert weight.dtype == torch.float32
    assert torch.allclose(weight, lite_model.state_dict()['uec.head.weight'], atol=1e-3)


def test_warm_start_copies_what_fits_and_names_the_rest():
    from dr_stereo_ros.model.checkpoint import warm_start_state_dict
    torch.manual_seed(0)
    source = DRStereo(DRStereoConfig.lite())
    target = DRStereo(DRStereoConfig.preset('lite-imagenet'))
    report = warm_start_state_dict(target, source.state_dict())
    own, theirs = target.state_dict(), source.state_dict()
    assert torch.equal(own['update_block.gru04.convz.weight'],
                       theirs['update_block.gru04.convz.weight'])
    assert torch.equal(own['feature.deconv8_4.conv1.conv.weight'],
                       theirs['feature.deconv8_4.conv1.conv.weight'])
    assert all(k.startswith('feature.') for k in report.missing)
    assert 'feature.adapters.0.weight' in report.missing
    assert 'feature.block1.0.0.conv_pw.weight' in report.unexpected
    with pytest.raises(CheckpointError, match='nothing to warm-start'):
        warm_start_state_dict(target, {'bogus': torch.zeros(1)})
