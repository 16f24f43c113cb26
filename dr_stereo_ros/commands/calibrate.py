"""
``dr-stereo-calibrate``: fit the uncertainty calibration and store it in a checkpoint.

Rerun it whenever the weights change (docs/uncertainty.md).
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
from pathlib import Path
import sys
import time
from typing import Any, Callable, Dict, Optional, Sequence, Tuple

from .options import add_device_option
from ..evaluation.calibrate import (collect_samples, compare_quantiles, DEFAULT_BINS,
                                    DEFAULT_QUANTILE, fit_calibration, leave_one_domain_out,
                                    LODO_QUANTILES, LODO_TARGET, score_map)
from ..evaluation.calibration_data import (CALIBRATION_PAIRS, FIT_DOMAINS, HELD_OUT_SEEDS,
                                           PROXY_DOMAIN, PROXY_PAIRS, SyntheticDomain)
from ..help_text import doc_description
from ..inference.devices import PRECISIONS


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of ``dr-stereo-calibrate``."""
    parser = argparse.ArgumentParser(prog='dr-stereo-calibrate',
                                     description=doc_description(__doc__))
    parser.add_argument('--checkpoint', required=True, help='dr_stereo_ros checkpoint')
    parser.add_argument('--output', help='write the calibrated checkpoint here '
                        '(default: replace --checkpoint)')
    parser.add_argument('--dry-run', action='store_true', help='fit and report; write nothing')
    parser.add_argument('--pairs-scale', type=float, default=1.0, metavar='F',
                        help='use F times the default pairs per domain (48, 48, 32, 48; '
                        f'proxy {PROXY_PAIRS}; default: %(default)s)')
    parser.add_argument('--fit-domains', type=_domain_list, default=FIT_DOMAINS,
                        metavar='D[,D...]',
                        help='synthetic domains to fit on, of '
                        f"{', '.join(d.value for d in SyntheticDomain)} (default: "
                        f"{','.join(d.value for d in FIT_DOMAINS)}; with shifted, the "
                        'proxy is no longer a family the fit never saw)')
    parser.add_argument('--quantile', type=float, default=DEFAULT_QUANTILE,
                        help='bootstrap quantile of the fit: 0.5 = the pooled rate, higher '
                        'is more conservative on unseen scenes (default: %(default)s)')
    parser.add_argument('--bins', type=int, default=DEFAULT_BINS,
                        help='equal-mass U bins of the fit (default: %(default)s)')
    parser.add_argument('--precision', choices=PRECISIONS, default='fp32',
                        help='network precision while fitting (default: %(default)s)')
    add_device_option(parser)
    parser.add_argument('--no-proxy', action='store_true',
                        help='skip scoring the map on the real-scene proxy (the shifted '
                        "domain's held-out pairs)")
    parser.add_argument('--compare-quantiles', action='store_true',
                        help=f'also score the fit at each quantile of {LODO_QUANTILES} on '
                        'the proxy (how --quantile was chosen)')
    parser.add_argument('--leave-one-domain-out', action='store_true',
                        help='also fit on all domains but one and check on that one, for '
                        f'each quantile of {LODO_QUANTILES}')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    return parser


def _domain_list(text: str) -> Tuple[SyntheticDomain, ...]:
    """Parse ``--fit-domains``: comma-separated domain names, each once."""
    try:
        domains = tuple(SyntheticDomain(name.strip()) for name in text.split(','))
    except ValueError:
        msg = (f'unknown domain in {text!r}; choose from '
               f"{', '.join(d.value for d in SyntheticDomain)}")
        raise argparse.ArgumentTypeError(msg) from None
    if len(set(domains)) != len(domains):
        msg = f'a domain is named twice in {text!r}'
        raise argparse.ArgumentTypeError(msg)
    return domains


def run(args: argparse.Namespace, progress: Callable[[str], None] = print
        ) -> Tuple[Any, Dict[str, Any]]:
    """
    Fit as the options say; write the checkpoint unless ``--dry-run``.

    :return: the calibration and the report.
    :raises ValueError: on bad options or an unreadable checkpoint.
    :raises FileNotFoundError: when the checkpoint does not exist.
    """
    from ..inference import StereoEstimator
    from ..inference.uncertainty_map import METADATA_KEY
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
    domains = {d: max(1, int(round(CALIBRATION_PAIRS[d] * args.pairs_scale)))
               for d in args.fit_domains}
    samples = collect_samples(estimator, domains, progress=progress)
    source = (f'{Path(args.checkpoint).name}, {estimator.device} {estimator.precision}, '
              f'{estimator.iterations} GRU updates')
    calibration, report = fit_calibration(samples, quantile=args.quantile, bins=args.bins,
                                          source=source)
    if not args.no_proxy:
        proxy = collect_samples(
            estimator, {PROXY_DOMAIN: max(1, int(round(PROXY_PAIRS * args.pairs_scale)))},
            held_out=True, progress=progress)[PROXY_DOMAIN]
        report['proxy'] = score_map(calibration.u, calibration.p, proxy)
        scored = {
            'data': f'{PROXY_DOMAIN.value} seed {HELD_OUT_SEEDS[PROXY_DOMAIN]} x{len(proxy)}',
            'ece': round(report['proxy']['ece'], 4),
            'gate': [[t, round(a, 4), round(k, 4)] for t, a, k in report['proxy']['gate']]}
        calibration = dataclasses.replace(
            calibration, fitted_on={**calibration.fitted_on, 'proxy': scored})
        if args.compare_quantiles:
            report['compare_quantiles'] = compare_quantiles(samples, proxy, bins=args.bins)
    elif args.compare_quantiles:
        msg = '--compare-quantiles needs the proxy (drop --no-proxy)'
        raise ValueError(msg)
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
    """Run ``dr-stereo-calibrate`` on ``argv`` (default ``sys.argv[1:]``); return the exit code."""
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
                          'proxy': report.get('proxy'),
                          'compare_quantiles': report.get('compare_quantiles'),
                          'leave_one_domain_out': report.get('leave_one_domain_out'),
                          'seconds': report['seconds'], 'written': report['written']},
                         indent=2))
        return 0
    for row in report.get('leave_one_domain_out') or ():
        cells = ', '.join(f'{d} ECE {e:.3f} gate {a:.1%}/{k:.0%} kept'
                          for d, (e, a, k) in row['per_domain'].items())
        print(f"leave one domain out, q{row['quantile']:g}: mean ECE {row['ece']:.3f}, "
              f"{LODO_TARGET:.0%} gate overshoot x{row['overshoot']:.2f} ({cells})")
    for row in report.get('compare_quantiles') or ():
        print(f"proxy, fit at q{row['quantile']:g}: {_score_line(row)}")
    print(f'map: {calibration.describe()}')
    if report.get('proxy'):
        print(f"  on the proxy ({calibration.fitted_on['proxy']['data']}): "
              f"{_score_line(report['proxy'])}")
    for domain, (raw, calibrated) in report['ece'].items():
        print(f'  {domain}: ECE on the fit pairs {raw:.3f} raw -> {calibrated:.3f}')
    print('  U -> P: ' + ', '.join(f'{u:.2f}->{p:.3f}' for u, p in
                                   zip(calibration.u[::8], calibration.p[::8])))
    written = report['written'] or 'nothing (--dry-run)'
    print(f"wrote {written} in {report['seconds']:.0f} s")
    return 0


def _score_line(score: Dict[str, Any]) -> str:
    """One line of a :func:`score_map` result: ECE, then achieved/kept per target."""
    gates = ', '.join(f'{t:.0%} gate {a:.1%}/{k:.0%} kept' for t, a, k in score['gate'])
    return f"ECE {score['ece']:.3f}, {gates}"


if __name__ == '__main__':
    sys.exit(main())
