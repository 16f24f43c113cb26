"""
``dr-stereo-calibrate``: fit the uncertainty calibration and store it in a checkpoint.

Runs the network (its raw UEC output) on the calibration pairs of three synthetic
domains (:mod:`.calibration_data`; never on real pairs), fits the monotone map
from U to P(|e| > 2 px) (:mod:`.calibration_fit`) and writes it into the
checkpoint's metadata, where :class:`~dr_stereo_ros.inference.StereoEstimator`
applies it. Rerun it whenever the weights change.

Examples::

    dr-stereo-calibrate --checkpoint run/best.pt              # in place
    dr-stereo-calibrate --checkpoint run/best.pt --output run/calibrated.pt
    dr-stereo-calibrate --checkpoint run/best.pt --dry-run    # fit and print only
    dr-stereo-calibrate --checkpoint run/best.pt --dry-run --leave-one-domain-out
"""

from __future__ import annotations

import argparse
import functools
import json
from pathlib import Path
import sys
import time
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from .calibration_data import (CALIBRATION_PAIRS, CALIBRATION_SEEDS, domain_config,
                               domain_pairs, SyntheticDomain)
from .calibration_fit import fit_knots, PixelSample
from .metrics import _errors_and_uncertainty, expected_calibration_error
from ..help_text import doc_description
from ..inference.devices import PRECISIONS

#: The shipped fit: isotonic, each knot at this quantile of pair-bootstrapped curves.
DEFAULT_QUANTILE = 0.9
DEFAULT_BINS = 100
#: Quantiles compared by --leave-one-domain-out, and its gate target.
LODO_QUANTILES = (0.5, 0.7, 0.8, 0.9, 0.95)
LODO_TARGET = 0.03
ERROR_THRESHOLD_PX = 2.0


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of ``dr-stereo-calibrate``."""
    parser = argparse.ArgumentParser(prog='dr-stereo-calibrate',
                                     description=doc_description(__doc__))
    parser.add_argument('--checkpoint', required=True, help='dr_stereo_ros checkpoint')
    parser.add_argument('--output', help='write the calibrated checkpoint here '
                        '(default: replace --checkpoint)')
    parser.add_argument('--dry-run', action='store_true', help='fit and report; write nothing')
    parser.add_argument('--pairs-scale', type=float, default=1.0, metavar='F',
                        help='use F times the default pairs per domain (48, 48, 32; '
                        'default: %(default)s)')
    parser.add_argument('--quantile', type=float, default=DEFAULT_QUANTILE,
                        help='bootstrap quantile of the fit: 0.5 = the pooled rate, higher '
                        'is more conservative on unseen scenes (default: %(default)s)')
    parser.add_argument('--bins', type=int, default=DEFAULT_BINS,
                        help='equal-mass U bins of the fit (default: %(default)s)')
    parser.add_argument('--precision', choices=PRECISIONS, default='fp32',
                        help='network precision while fitting (default: %(default)s)')
    parser.add_argument('--device', default='auto',
                        help="'auto' (CUDA when available), 'cpu', 'cuda[:N]'")
    parser.add_argument('--leave-one-domain-out', action='store_true',
                        help='also fit on two domains and check on the third, for each '
                        f'quantile of {LODO_QUANTILES} (how --quantile was chosen)')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    return parser


def collect_samples(estimator: Any, domains: Dict[SyntheticDomain, int], *,
                    progress: Callable[[str], None] = lambda line: None
                    ) -> Dict[SyntheticDomain, List[PixelSample]]:
    """
    Run ``estimator`` on each domain's calibration pairs; return their pixels.

    :param estimator: an estimator publishing the raw UEC output (``calibrate=False``).
    :param domains: pairs per domain.
    :param progress: receives one line per domain.
    """
    samples: Dict[SyntheticDomain, List[PixelSample]] = {}
    for domain, count in domains.items():
        started = time.perf_counter()
        rows = []
        for pair in domain_pairs(domain, count, held_out=False):
            result = estimator.estimate(pair.left, pair.right)
            err, _, u = _errors_and_uncertainty(result.disparity, pair.disparity,
                                                result.uncertainty, pair.valid)
            finite = np.isfinite(u)
            rows.append(PixelSample(u[finite].astype(np.float32),
                                    err[finite] > ERROR_THRESHOLD_PX))
        samples[domain] = rows
        bad = np.concatenate([r.bad for r in rows]).mean()
        progress(f'{domain.value}: {count} pairs (seed {CALIBRATION_SEEDS[domain]}), '
                 f'bad-2 {bad:.1%}, {time.perf_counter() - started:.0f} s')
    return samples


def fit_calibration(samples: Dict[SyntheticDomain, List[PixelSample]], *,
                    quantile: float = DEFAULT_QUANTILE, bins: int = DEFAULT_BINS,
                    source: str = ''):
    """
    Fit the map on all domains' pixels together and describe how.

    :param samples: :func:`collect_samples` output.
    :param quantile: see :func:`~.calibration_fit.fit_curve`.
    :param bins: equal-mass bins of the fit.
    :param source: what was run (weights, settings), kept in ``fitted_on``.
    :return: the :class:`~dr_stereo_ros.inference.UncertaintyCalibration` and a
        report dict (ECE before/after on the calibration pixels, per domain).
    """
    from ..inference.calibration import UncertaintyCalibration

    pooled = [s for rows in samples.values() for s in rows]
    u, p = fit_knots(pooled, quantile=quantile, bins=bins)
    ece = {}
    for domain, rows in samples.items():
        raw = np.concatenate([r.uncertainty for r in rows])
        bad = np.concatenate([r.bad for r in rows])
        ece[domain.value] = (expected_calibration_error(raw, bad),
                             expected_calibration_error(np.interp(raw, u, p), bad))
    fitted_on = {
        'method': f'isotonic, q{quantile:g} pair bootstrap',
        'data': 'synthetic only: ' + ', '.join(
            f'{d.value} seed {CALIBRATION_SEEDS[d]} x{len(rows)} '
            f'({domain_config(d).height}x{domain_config(d).width})'
            for d, rows in samples.items()),
        'bins': int(bins), 'quantile': float(quantile), 'source': source,
        'ece_raw_calibrated_on_fit_data': {k: [round(a, 4), round(b, 4)]
                                           for k, (a, b) in ece.items()},
    }
    calibration = UncertaintyCalibration(u, p, ERROR_THRESHOLD_PX, fitted_on)
    return calibration, {'ece': ece, 'knots': len(u)}


def leave_one_domain_out(samples: Dict[SyntheticDomain, List[PixelSample]], *,
                         quantiles: Sequence[float] = LODO_QUANTILES,
                         target: float = LODO_TARGET, bins: int = DEFAULT_BINS
                         ) -> List[Dict[str, Any]]:
    """
    Fit on all domains but one, check on that one's pairs, for each quantile.

    The left-out domain stands for a camera the fit never saw. Rows: ``quantile``,
    ``ece`` (mean over left-out domains), ``overshoot`` (largest achieved/target of
    the per-frame error-rate gate at ``target`` over left-out domains) and
    ``per_domain`` (left-out domain -> (ECE, achieved, kept)).
    """
    from ..inference.gating import error_rate_gate

    rows = []
    for quantile in quantiles:
        per_domain = {}
        for held_out, test in samples.items():
            fit = [s for d, rows_ in samples.items() if d != held_out for s in rows_]
            u, p = fit_knots(fit, quantile=quantile, bins=bins)
            kept = bad = total = 0
            for sample in test:
                mask = error_rate_gate(np.interp(sample.uncertainty, u, p), target)
                kept += int(mask.sum())
                bad += int(sample.bad[mask].sum())
                total += mask.size
            raw = np.concatenate([r.uncertainty for r in test])
            is_bad = np.concatenate([r.bad for r in test])
            per_domain[held_out.value] = (
                expected_calibration_error(np.interp(raw, u, p), is_bad),
                bad / kept if kept else 0.0, kept / max(total, 1))
        rows.append({'quantile': quantile,
                     'ece': float(np.mean([v[0] for v in per_domain.values()])),
                     'overshoot': max(v[1] for v in per_domain.values()) / target,
                     'per_domain': per_domain})
    return rows


def run(args: argparse.Namespace, progress: Callable[[str], None] = print
        ) -> Tuple[Any, Dict[str, Any]]:
    """
    Fit as the options say, write the checkpoint unless ``--dry-run``.

    :return: the calibration and the report.
    :raises ValueError: on bad options or an unreadable checkpoint.
    :raises FileNotFoundError: when the checkpoint does not exist.
    """
    from ..inference import StereoEstimator
    from ..inference.calibration import METADATA_KEY
    from ..model.checkpoint import update_metadata

    if not 0.0 < args.quantile < 1.0:
        msg = f'--quantile must be in (0, 1), got {args.quantile}'
        raise ValueError(msg)
    if args.pairs_scale <= 0 or args.bins < 2:
        msg = '--pairs-scale must be > 0 and --bins >= 2'
        raise ValueError(msg)
    if not Path(args.checkpoint).is_file():
        msg = f'checkpoint {args.checkpoint} does not exist'
        raise FileNotFoundError(msg)
    started = time.perf_counter()
    estimator = StereoEstimator(args.checkpoint, device=args.device,
                                precision=args.precision, calibrate=False)
    domains = {d: max(1, int(round(n * args.pairs_scale)))
               for d, n in CALIBRATION_PAIRS.items()}
    samples = collect_samples(estimator, domains, progress=progress)
    source = (f'{Path(args.checkpoint).name}, {estimator.device} {estimator.precision}, '
              f'{estimator.iterations} GRU updates')
    calibration, report = fit_calibration(samples, quantile=args.quantile, bins=args.bins,
                                          source=source)
    if args.leave_one_domain_out:
        report['leave_one_domain_out'] = leave_one_domain_out(samples, bins=args.bins)
    report['seconds'] = time.perf_counter() - started
    report['written'] = None
    if not args.dry_run:
        target = update_metadata(args.checkpoint, {METADATA_KEY: calibration.to_dict()},
                                 output=args.output)
        report['written'] = str(target)
    return calibration, report


def main(argv: Optional[Sequence[str]] = None) -> int:
    """
    Run ``dr-stereo-calibrate``; return the process exit code.

    :param argv: arguments (default: ``sys.argv[1:]``).
    """
    args = build_parser().parse_args(argv)
    stream = sys.stderr if args.json else sys.stdout
    log = functools.partial(print, file=stream, flush=True)
    try:
        calibration, report = run(args, progress=log)
    except (FileNotFoundError, ValueError) as err:
        print(f'dr-stereo-calibrate: error: {err}', file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps({'calibration': calibration.to_dict(),
                          'leave_one_domain_out': report.get('leave_one_domain_out'),
                          'seconds': report['seconds'], 'written': report['written']},
                         indent=2))
        return 0
    for row in report.get('leave_one_domain_out') or ():
        cells = ', '.join(f'{d} ECE {e:.3f} gate {a:.1%}/{k:.0%} kept'
                          for d, (e, a, k) in row['per_domain'].items())
        print(f"leave one domain out, q{row['quantile']:g}: mean ECE {row['ece']:.3f}, "
              f"{LODO_TARGET:.0%} gate overshoot x{row['overshoot']:.2f} ({cells})")
    print(f'map: {calibration.describe()}')
    for domain, (raw, calibrated) in report['ece'].items():
        print(f'  {domain}: ECE on the fit pairs {raw:.3f} raw -> {calibrated:.3f}')
    print('  U -> P: ' + ', '.join(f'{u:.2f}->{p:.3f}' for u, p in
                                   zip(calibration.u[::8], calibration.p[::8])))
    written = report['written'] or 'nothing (--dry-run)'
    print(f"wrote {written} in {report['seconds']:.0f} s")
    return 0


if __name__ == '__main__':
    sys.exit(main())
