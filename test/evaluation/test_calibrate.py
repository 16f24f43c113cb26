"""Fitting the uncertainty calibration, and dr-stereo-calibrate end to end."""

import json

from dr_stereo_ros.commands import calibrate as calibrate_cli
from dr_stereo_ros.data.sources import synthetic_pairs, SYNTHETIC_VALIDATION_SEED
from dr_stereo_ros.data.synthetic import SyntheticConfig
from dr_stereo_ros.evaluation import calibrate
from dr_stereo_ros.evaluation.calibration_data import (CALIBRATION_SEEDS, FIT_DOMAINS,
                                                       HELD_OUT_SEEDS, PROXY_DOMAIN,
                                                       SyntheticDomain)
from dr_stereo_ros.evaluation.calibration_fit import fit_curve, fit_knots, isotonic, PixelSample
from dr_stereo_ros.inference import StereoEstimator, UncertaintyCalibration
from dr_stereo_ros.inference.uncertainty_map import METADATA_KEY
from dr_stereo_ros.model import DRStereo, DRStereoConfig
from dr_stereo_ros.model.checkpoint import read_checkpoint, save_checkpoint
import numpy as np
import pytest
import torch


def test_isotonic_pools_adjacent_violators():
    np.testing.assert_allclose(isotonic(np.array([1.0, 3.0, 2.0, 4.0]), np.ones(4)),
                               [1.0, 2.5, 2.5, 4.0])
    np.testing.assert_allclose(isotonic(np.array([3.0, 1.0]), np.array([1.0, 3.0])),
                               [1.5, 1.5])
    flat = isotonic(np.array([5.0, 4.0, 3.0]), np.ones(3))
    np.testing.assert_allclose(flat, [4.0, 4.0, 4.0])


def simulated(pairs, scale, seed=0):
    """Return pairs whose pixels are bad with probability scale * U**2 (U uniform)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(pairs):
        u = rng.uniform(0, 1, 4000).astype(np.float32)
        out.append(PixelSample(u, rng.uniform(0, 1, u.size) < scale * u ** 2))
    return out


def test_fit_recovers_a_known_calibration_and_the_quantile_is_conservative():
    samples = simulated(12, 0.8)
    centres, rates = fit_curve(samples, bins=20)
    assert np.all(np.diff(rates) >= 0)
    np.testing.assert_allclose(rates, 0.8 * centres ** 2, atol=0.05)
    # Scenes differ: half of them twice as error-prone. A high quantile leans to them.
    mixed = simulated(6, 0.4, seed=1) + simulated(6, 0.8, seed=2)
    _, median = fit_curve(mixed, bins=20)
    _, upper = fit_curve(mixed, bins=20, quantile=0.9, bootstrap=50)
    assert np.all(upper >= median - 1e-9) and np.mean(upper - median) > 0.02
    u, p = fit_knots(mixed, bins=20, max_knots=16)
    assert len(u) <= 16 and np.all(np.diff(p) > 0)  # strictly: the ranking is kept
    UncertaintyCalibration(u, p)


def test_leave_one_domain_out_checks_each_domain_on_a_fit_without_it():
    samples = {SyntheticDomain.STANDARD: simulated(4, 0.4, seed=1),
               SyntheticDomain.PHOTOMETRIC: simulated(4, 0.4, seed=2),
               SyntheticDomain.CAMERA: simulated(4, 0.9, seed=3)}  # the odd one
    rows = calibrate.leave_one_domain_out(samples, quantiles=(0.5, 0.9), bins=10)
    assert [r['quantile'] for r in rows] == [0.5, 0.9]
    for row in rows:
        assert set(row['per_domain']) == {d.value for d in samples}
        ece, achieved, kept = row['per_domain']['camera']
        # Fitted on the easier domains, the camera domain's errors are under-predicted.
        assert achieved > calibrate.LODO_TARGET and ece > 0.05 and 0 < kept < 1
        assert row['overshoot'] == pytest.approx(achieved / calibrate.LODO_TARGET)


def test_score_map_reports_ece_and_the_gate_of_a_calibrated_map():
    samples = simulated(6, 0.8, seed=4)
    u = np.linspace(0, 1, 33)
    score = calibrate.score_map(u, 0.8 * u ** 2, samples, (0.05, 0.1))
    assert score['ece'] < 0.02
    for target, achieved, kept in score['gate']:
        assert achieved == pytest.approx(target, rel=0.25) and 0 < kept < 1
    # A map that doubles every probability is off by the mean predicted rate (0.8/3).
    assert calibrate.score_map(u, np.minimum(1.6 * u ** 2, 1), samples)['ece'] > 0.15


def test_compare_quantiles_scores_each_fit_on_the_proxy_and_higher_is_safer():
    samples = {SyntheticDomain.STANDARD: simulated(4, 0.4, seed=1),
               SyntheticDomain.SHIFTED: simulated(4, 0.8, seed=2)}
    rows = calibrate.compare_quantiles(samples, simulated(3, 0.6, seed=3),
                                       quantiles=(0.5, 0.9), bins=10)
    assert [r['quantile'] for r in rows] == [0.5, 0.9]
    (_, plain, plain_kept), (_, safe, safe_kept) = rows[0]['gate'][1], rows[1]['gate'][1]
    assert safe <= plain and safe_kept < plain_kept


def test_fit_domains_default_leaves_the_proxy_family_out():
    parser = calibrate_cli.build_parser()
    assert parser.parse_args(['--checkpoint', 'w.pt']).fit_domains == FIT_DOMAINS
    assert PROXY_DOMAIN not in FIT_DOMAINS
    both = parser.parse_args(['--checkpoint', 'w.pt', '--fit-domains', 'standard, shifted'])
    assert both.fit_domains == (SyntheticDomain.STANDARD, SyntheticDomain.SHIFTED)
    for bad in ('standard,moon', 'camera,camera'):
        with pytest.raises(SystemExit):
            parser.parse_args(['--checkpoint', 'w.pt', '--fit-domains', bad])


def test_seeds_are_disjoint_from_training_and_each_other():
    seeds = list(CALIBRATION_SEEDS.values()) + list(HELD_OUT_SEEDS.values())
    assert len(set(seeds)) == len(seeds) and not set(seeds) & set(range(8))
    assert HELD_OUT_SEEDS[SyntheticDomain.STANDARD] == SYNTHETIC_VALIDATION_SEED
    assert SYNTHETIC_VALIDATION_SEED not in CALIBRATION_SEEDS.values()


def test_cli_fits_writes_and_the_estimator_applies(tmp_path, capsys, monkeypatch):
    torch.manual_seed(0)
    torch.set_num_threads(1)
    tiny = SyntheticConfig(height=48, width=80, max_disparity=24.0,
                           typical_max_disparity=16.0, min_objects=2, max_objects=4)
    domains = []

    def tiny_pairs(domain, count, *, held_out):
        domains.append((domain, count, held_out))
        return synthetic_pairs(count, config=tiny, seed=CALIBRATION_SEEDS[domain])

    monkeypatch.setattr(calibrate, 'domain_pairs', tiny_pairs)  # what collect_samples runs
    path = save_checkpoint(tmp_path / 'w.pt', DRStereo(DRStereoConfig.lite()),
                           metadata={'steps': 1})
    out = tmp_path / 'calibrated.pt'
    args = ['--checkpoint', str(path), '--output', str(out), '--pairs-scale', '0.02',
            '--bins', '10', '--device', 'cpu', '--json']
    assert calibrate_cli.main(args) == 0
    printed = json.loads(capsys.readouterr().out)
    stored = read_checkpoint(out)['metadata']
    assert stored['steps'] == 1 and stored[METADATA_KEY] == printed['calibration']
    # Fitted on every domain's calibration pairs, scored on the proxy's held-out ones.
    assert domains == [(d, 1, False) for d in FIT_DOMAINS] + [(PROXY_DOMAIN, 1, True)]
    calibration = UncertaintyCalibration.from_dict(stored[METADATA_KEY])
    assert 'synthetic only' in calibration.fitted_on['data']
    assert calibration.fitted_on['method'] == 'isotonic, q0.9 pair bootstrap'
    proxy = calibration.fitted_on['proxy']
    assert proxy['data'] == f'shifted seed {HELD_OUT_SEEDS[PROXY_DOMAIN]} x1'
    assert [row[0] for row in proxy['gate']] == list(calibrate.PROXY_TARGETS)
    assert printed['proxy']['ece'] == pytest.approx(proxy['ece'], abs=1e-4)
    assert StereoEstimator(out, device='cpu').calibration == calibration
    assert METADATA_KEY not in read_checkpoint(path)['metadata']  # input untouched
    assert calibrate_cli.main(['--checkpoint', str(tmp_path / 'no.pt')]) == 2
    assert 'does not exist' in capsys.readouterr().err
    with pytest.raises(SystemExit):
        calibrate_cli.main([])
