"""Tests of evaluate_pairs and the dr-stereo-eval CLI on tiny synthetic pairs."""

from dataclasses import dataclass, field
import json
from typing import Dict

import cv2
from dr_stereo_ros.commands import evaluate as cli
from dr_stereo_ros.data.sources import synthetic_pairs
from dr_stereo_ros.data.synthetic import SyntheticConfig
from dr_stereo_ros.evaluation import metrics
from dr_stereo_ros.evaluation.evaluate import evaluate_pairs, METRIC_KEYS
from dr_stereo_ros.evaluation.sgbm import SGBMBaseline, SGBMConfig
from dr_stereo_ros.inference import weights as weights_module
import numpy as np
import pytest
import torch

TINY = SyntheticConfig(height=48, width=80, max_disparity=24.0, typical_max_disparity=16.0,
                       min_objects=2, max_objects=4)


@pytest.fixture
def one_thread():
    """Run torch on one thread (tiny tensors; avoids oversubscribing shared cores)."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@dataclass
class _Result:
    disparity: np.ndarray
    uncertainty: np.ndarray
    timings: Dict[str, float] = field(default_factory=lambda: {'total': 12.5})


class _FakeEstimator:
    """Return the GT from a lookup, perturbed: +0.5 px, a 5 px band and a hole."""

    def __init__(self, pairs):
        self.gt = {p.left.tobytes(): p.disparity for p in pairs}
        self.calls = 0

    def estimate(self, left, right):
        self.calls += 1
        disp = self.gt[left.tobytes()].copy() + 0.5
        disp[:5] += 5.0
        disp[-3:, :7] = np.nan
        unc = np.zeros_like(disp)
        unc[:5] = 0.9
        return _Result(disp, unc)

    def describe(self):
        return 'fake'


def test_evaluate_pairs_matches_metrics_module(tmp_path):
    pairs = list(synthetic_pairs(2, config=TINY))
    fake = _FakeEstimator(pairs)
    result = evaluate_pairs(fake, pairs, sgbm=SGBMConfig(num_disparities=32),
                            save_dir=tmp_path)
    assert fake.calls == 3  # one warm-up call
    assert result['count'] == 2 and result['model']['name'] == 'fake'
    for entry, pair in zip(result['pairs'], pairs):
        pred = fake.estimate(pair.left, pair.right)
        expected = metrics.disparity_metrics(pred.disparity, pair.disparity, pair.valid)
        expected.update(metrics.uncertainty_metrics(pred.disparity, pair.disparity,
                                                    pred.uncertainty, pair.valid))
        for key, value in expected.items():
            assert entry['model'][key] == pytest.approx(value), key
        assert entry['model']['runtime_ms'] == 12.5
        assert entry['model']['gating'] == metrics.gating_table(
            pred.disparity, pair.disparity, pred.uncertainty, pair.valid)
        sgbm = SGBMBaseline(SGBMConfig(num_disparities=32)).compute(pair.left, pair.right)
        sgbm_expected = metrics.disparity_metrics(sgbm, pair.disparity, pair.valid)
        for key, value in sgbm_expected.items():
            assert entry['sgbm'][key] == pytest.approx(value), key
        assert entry['sgbm']['auc'] is None and entry['sgbm']['runtime_ms'] > 0
        assert (tmp_path / f'{pair.name}_panel.png').is_file()
        assert (tmp_path / f'{pair.name}_sgbm_error.png').is_file()
    # The 5 px band and the hole are errors; uncertainty flags the band, so the AUC
    # beats a random ordering.
    model = result['model']
    assert 0.0 < model['oracle_auc'] <= model['auc'] < model['random_auc']
    assert model['density'] < 1.0
    for key in METRIC_KEYS:
        values = [e['model'][key] for e in result['pairs']]
        assert model[key] == pytest.approx(np.mean(values)), key
    for index, row in enumerate(model['gating']):
        for key in ('kept', 'bad', 'epe'):
            per_pair = [e['model']['gating'][index][key] for e in result['pairs']]
            assert row[key] == pytest.approx(np.mean(per_pair)), key
    # At the default threshold the flagged band goes; only the holes (uncertainty 0
    # here, so kept) remain errors among what is kept.
    default = model['gating'][metrics.GATING_THRESHOLDS.index(0.5)]
    assert default['kept'] < 1.0 and 0.0 < default['bad'] < model['bad2']
    with pytest.raises(ValueError, match='no pairs'):
        evaluate_pairs(fake, [], sgbm=None)


def test_cli_json_with_a_random_network(tmp_path, capsys, one_thread):
    args = ['--random-init', '--dataset', 'synthetic', '--limit', '1', '--synthetic-size',
            '48x80', '--iterations', '1', '--precision', 'fp32', '--device', 'cpu',
            '--sgbm-disparities', '32', '--no-warmup', '--json', '--save', str(tmp_path)]
    torch.manual_seed(0)
    assert cli.main(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out['count'] == 1 and len(out['pairs']) == 1
    assert set(METRIC_KEYS) <= set(out['model']) and set(METRIC_KEYS) <= set(out['sgbm'])
    assert out['settings']['iterations'] == 1 and out['settings']['device'] == 'cpu'
    assert 0.0 <= out['model']['bad2'] <= 1.0 and out['model']['density'] == 1.0
    assert out['model']['oracle_auc'] <= out['model']['random_auc'] + 1e-9
    # The same random network (same seed) and SGBM give the same numbers via metrics.py.
    pair = next(synthetic_pairs(1, config=cli._synthetic_config('48x80')))
    torch.manual_seed(0)
    args_ns = cli.build_parser().parse_args(args)
    result = cli.make_estimator(args_ns).estimate(pair.left, pair.right)
    expected = metrics.disparity_metrics(result.disparity, pair.disparity, pair.valid)
    assert out['model']['epe'] == pytest.approx(expected['epe'], rel=1e-4)
    assert out['model']['bad2'] == pytest.approx(expected['bad2'], abs=1e-3)
    sgbm = SGBMBaseline(SGBMConfig(num_disparities=32)).compute(pair.left, pair.right)
    assert out['sgbm']['bad2'] == pytest.approx(
        metrics.bad_pixel_rate(sgbm, pair.disparity, 2.0, pair.valid))
    assert out['pairs'][0]['sgbm']['num_disparities'] == 32
    assert sorted(p.name for p in tmp_path.iterdir())[0] == 'synthetic_0000_gt.png'


def test_table_output_and_option_errors(capsys, monkeypatch, tmp_path, one_thread):
    pairs = list(synthetic_pairs(1, config=TINY))
    result = evaluate_pairs(_FakeEstimator(pairs), pairs, sgbm='auto', warmup=False)
    table = cli.format_table(result)
    assert 'DR-Stereo' in table and 'SGBM' in table and 'bad-2' in table
    assert f"{result['model']['bad2']:.1%}" in table
    gating = table.split('depth_filtered: ')[1].splitlines()
    assert gating[1].split() == ['uncertainty_threshold'] + [
        f'{t:g}' for t in metrics.GATING_THRESHOLDS]
    kept = [f"{row['kept'] * 100:.1f}" for row in result['model']['gating']]
    assert gating[2].split() == ['kept', '%'] + kept
    assert result['pairs'][0]['sgbm']['num_disparities'] == 64
    assert cli.main(['--dataset', 'kitti2015', '--random-init']) == 2
    assert '--root' in capsys.readouterr().err
    monkeypatch.setattr(weights_module, 'WEIGHTS_DIR', tmp_path)
    assert cli.main(['--dataset', 'synthetic', '--limit', '1', '--synthetic-size', '32x48']) == 2
    err = capsys.readouterr().err
    assert '--checkpoint' in err and str(tmp_path) in err
    assert cli.to_json({'a': float('nan'), 'b': [1.0, float('inf')]}) == \
        '{\n  "a": null,\n  "b": [\n    1.0,\n    null\n  ]\n}'


def test_calibration_numbers_gate_and_plots(tmp_path):
    """ECE, the per-frame error-rate gate and the two PNGs of dr-stereo-eval."""
    pairs = list(synthetic_pairs(2, config=TINY))
    result = evaluate_pairs(_FakeEstimator(pairs), pairs, sgbm=None, warmup=False)
    calibration = result['model']['calibration']
    # Pixels with U 0.9 are all bad (+5 px), U 0 ones only in the hole (3x7 per pair).
    u = np.concatenate([np.where(np.arange(48)[:, None] < 5, 0.9, 0.0) * np.ones((1, 80))
                        for _ in pairs]).ravel()
    bad = (u > 0) | np.concatenate([np.pad(np.ones((3, 7)), ((45, 0), (0, 73)))
                                    for _ in pairs]).ravel().astype(bool)
    assert calibration['ece'] == pytest.approx(metrics.expected_calibration_error(u, bad))
    assert sum(r['count'] for r in calibration['reliability']) == u.size
    gate = {row['target']: row for row in calibration['gate']}
    # Every target below 0.9 keeps exactly the U = 0 rows (the hole is their only error).
    assert gate[0.05]['kept'] == pytest.approx(43 / 48)
    assert gate[0.05]['achieved'] == pytest.approx(21 / (43 * 80))
    table = cli.format_table(result)
    assert f"ECE {calibration['ece']:.3f}" in table and 'max_error_rate' in table
    files = cli.write_plots(result, str(tmp_path), 'synthetic')
    for kind in ('reliability', 'risk_coverage'):
        image = cv2.imread(files[kind])
        assert image.shape[0] > 400 and image.std() > 10  # drawn, not blank
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        'synthetic_reliability.png', 'synthetic_risk_coverage.png']


def test_a_baseline_checkpoint_is_scored_on_the_same_pairs(tmp_path, capsys, one_thread):
    from dr_stereo_ros.model import DRStereo, DRStereoConfig
    from dr_stereo_ros.model.checkpoint import save_checkpoint
    torch.manual_seed(0)
    paths = [save_checkpoint(tmp_path / f'{name}.pt', DRStereo(DRStereoConfig.preset(name)))
             for name in ('lite', 'lite-imagenet')]
    common = ['--dataset', 'synthetic', '--limit', '2', '--synthetic-size', '48x80',
              '--iterations', '1', '--precision', 'fp32', '--device', 'cpu', '--no-sgbm',
              '--no-warmup']
    assert cli.main(['--checkpoint', str(paths[1]), '--baseline', str(paths[0]), '--json']
                    + common) == 0
    both = json.loads(capsys.readouterr().out)
    assert cli.main(['--checkpoint', str(paths[0]), '--json'] + common) == 0
    alone = json.loads(capsys.readouterr().out)
    # The baseline's scores are what evaluating it alone gives, pair by pair.
    assert both['baseline']['bad2'] == pytest.approx(alone['model']['bad2'])
    assert [p['baseline']['epe'] for p in both['pairs']] == pytest.approx(
        [p['model']['epe'] for p in alone['pairs']])
    assert both['model']['epe'] != pytest.approx(both['baseline']['epe'])
    assert cli.main(['--checkpoint', str(paths[1]), '--baseline', str(paths[0])]
                    + common) == 0
    table = capsys.readouterr().out
    assert 'baseline: ' in table and '  baseline  ' in table


def test_stages_scores_every_stage_and_the_last_is_the_estimate(capsys, one_thread):
    args = ['--random-init', '--dataset', 'synthetic', '--limit', '2', '--synthetic-size',
            '48x80', '--iterations', '3', '--precision', 'fp32', '--device', 'cpu',
            '--stages']
    torch.manual_seed(0)
    assert cli.main(args + ['--json']) == 0
    out = json.loads(capsys.readouterr().out)
    assert list(out['stages']) == ['init', 'udr', 'update 1', 'update 2', 'update 3']
    assert out['count'] == 2
    torch.manual_seed(0)
    estimator = cli.make_estimator(cli.build_parser().parse_args(args))
    pairs = list(synthetic_pairs(2, config=cli._synthetic_config('48x80')))
    disparity = np.concatenate([estimator.estimate(p.left, p.right).disparity.ravel()
                                for p in pairs])
    gt = np.concatenate([p.disparity.ravel() for p in pairs])
    assert out['stages']['update 3']['epe'] == pytest.approx(np.abs(disparity - gt).mean(),
                                                             rel=1e-3)
    torch.manual_seed(0)
    assert cli.main(args) == 0
    table = capsys.readouterr().out
    assert '| stage | EPE (px) | bad-1 (%) | bad-2 (%) | median d - gt (px) |' in table
    assert '| update 3 |' in table
