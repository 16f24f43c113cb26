"""``dr-stereo-eval``: DR-Stereo and OpenCV SGBM side by side on pairs with ground truth."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
from pathlib import Path
import sys
from typing import Any, Dict, List, Optional, Sequence

from .options import add_device_option
from ..data.sources import (DATASET_NAMES, open_pairs, SYNTHETIC_VALIDATION_SEED,
                            SYNTHETIC_VALIDATION_SIZE)
from ..data.synthetic import SyntheticConfig
from ..evaluation.calibration_data import domain_pairs, SyntheticDomain
from ..evaluation.evaluate import evaluate_pairs
from ..evaluation.metrics import valid_ground_truth
from ..evaluation.plots import reliability_diagram, risk_coverage_plot
from ..evaluation.sgbm import SGBMConfig
from ..help_text import doc_description
from ..inference.backends import BACKENDS, EXPORTED_PRECISIONS
from ..inference.devices import PRECISIONS
from ..model.config import PRESETS
from ..visualization import write_png

_TABLE_COLUMNS = (
    ('EPE', 'epe', '{:.2f}'), ('bad-1', 'bad1', '{:.1%}'), ('bad-2', 'bad2', '{:.1%}'),
    ('bad-3', 'bad3', '{:.1%}'), ('D1', 'd1', '{:.1%}'), ('density', 'density', '{:.1%}'),
    ('AUC', 'auc', '{:.3f}'), ('oracle', 'oracle_auc', '{:.3f}'),
    ('random', 'random_auc', '{:.3f}'), ('PUE', 'pue', '{:.3f}'), ('ms', 'runtime_ms', '{:.0f}'),
)


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of ``dr-stereo-eval``."""
    parser = argparse.ArgumentParser(
        prog='dr-stereo-eval', description=doc_description(__doc__))
    weights = parser.add_mutually_exclusive_group()
    weights.add_argument('--checkpoint', help='dr_stereo_ros checkpoint (default: the '
                         'bundled weights)')
    weights.add_argument('--random-init', action='store_true',
                         help='randomly initialised network (tests and timing only)')
    parser.add_argument('--preset', choices=PRESETS, default='lite',
                        help='architecture for --random-init (default: %(default)s)')
    data = parser.add_mutually_exclusive_group()
    data.add_argument('--pair', choices=('motorcycle',),
                      help='built-in pair (default: motorcycle)')
    data.add_argument('--dataset', choices=DATASET_NAMES,
                      help=f'dataset reader; synthetic = generator seed '
                      f'{SYNTHETIC_VALIDATION_SEED}')
    parser.add_argument('--root', help='dataset directory')
    parser.add_argument('--split', choices=('train', 'test'), default=None,
                        help='SceneFlow split (default: test)')
    parser.add_argument('--limit', type=int, default=None, help='evaluate at most N pairs')
    parser.add_argument('--synthetic-size', default='256x320', metavar='HxW',
                        help='image size of the synthetic validation pairs '
                        '(default: %(default)s)')
    parser.add_argument('--synthetic-domain', choices=[d.value for d in SyntheticDomain],
                        default=SyntheticDomain.STANDARD.value,
                        help='synthetic held-out domain: standard (seed '
                        f'{SYNTHETIC_VALIDATION_SEED}), or a shifted one: photometric '
                        '(blur, noise, left/right differences), camera (384x512, small '
                        'disparities) (default: %(default)s)')
    parser.add_argument('--iterations', type=int, default=None,
                        help="GRU updates (default: the config's valid_iters)")
    parser.add_argument('--downscale', type=float, default=1.0,
                        help='run the network on images resized by this factor '
                        '(default: %(default)s)')
    parser.add_argument('--precision', choices=PRECISIONS + EXPORTED_PRECISIONS,
                        default='auto', help='auto: bf16 on CPUs with AMX/AVX512-BF16 and '
                        'on CUDA, else fp32 (int8: --backend openvino only)')
    parser.add_argument('--backend', choices=BACKENDS, default='torch',
                        help='torch, or onnxruntime / openvino (an ONNX export per size, '
                        'cached; default: %(default)s)')
    add_device_option(parser)
    parser.add_argument('--sgbm-disparities', default='auto', metavar='N|auto',
                        help='SGBM search range (auto: 64, or more if the GT needs it)')
    parser.add_argument('--no-sgbm', action='store_true', help='skip the SGBM baseline')
    parser.add_argument('--auc-threshold', type=float, default=2.0,
                        help='bad-pixel threshold (px) of the sparsification AUC '
                        '(default: %(default)s)')
    parser.add_argument('--no-warmup', action='store_true',
                        help='time the first network call too')
    parser.add_argument('--baseline', metavar='CHECKPOINT', default=None,
                        help='a second checkpoint (e.g. the previous weights) evaluated on '
                        'the same pairs with the same options, reported side by side')
    parser.add_argument('--stages', action='store_true',
                        help='instead of the comparison: EPE, bad-1, bad-2 and the median '
                        'signed error after each stage (init, UDR, each GRU update), over '
                        'all the pairs (torch backend)')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.add_argument('--save', metavar='DIR', help='write colourised PNGs here')
    parser.add_argument('--plots', metavar='DIR',
                        help='write the reliability diagram and the risk-coverage curve '
                        '(<data>_reliability.png, <data>_risk_coverage.png; _raw before '
                        '.png with --raw-uncertainty) here')
    parser.add_argument('--raw-uncertainty', action='store_true',
                        help="ignore the checkpoint's uncertainty calibration (the UEC's "
                        'raw output, as before dr-stereo-calibrate)')
    return parser


def make_estimator(args: argparse.Namespace, checkpoint: Optional[str] = None):
    """
    Build the estimator ``args`` ask for (``checkpoint`` overrides their weights).

    :raises FileNotFoundError: when the bundled weights are missing.
    """
    # Imported here so that --help and option errors do not pay torch's start-up.
    from ..inference import StereoEstimator
    from ..model import DRStereoConfig

    options = {'device': args.device, 'precision': args.precision,
               'iterations': args.iterations, 'downscale': args.downscale,
               'backend': args.backend,
               'calibrate': not getattr(args, 'raw_uncertainty', False)}
    if args.random_init:
        return StereoEstimator(config=DRStereoConfig.preset(args.preset), **options)
    if checkpoint or args.checkpoint:
        return StereoEstimator(checkpoint or args.checkpoint, **options)
    try:
        return StereoEstimator.from_pretrained(**options)
    except FileNotFoundError as err:
        msg = (f'{err}. No bundled DR-Stereo weights are installed yet: pass '
               '--checkpoint PATH, or --random-init for a test run.')
        raise FileNotFoundError(msg) from err


def run(args: argparse.Namespace) -> Dict[str, Any]:
    """
    Evaluate as ``args`` say; return :func:`evaluate_pairs`' result.

    :raises ValueError: on inconsistent options.
    :raises FileNotFoundError: on missing weights or dataset files.
    """
    if args.limit is not None and args.limit < 1:
        msg = f'--limit must be >= 1, got {args.limit}'
        raise ValueError(msg)
    reader_options = {}
    if args.dataset == 'sceneflow':
        reader_options['split'] = args.split or 'test'
    elif args.split is not None:
        msg = '--split applies to --dataset sceneflow only'
        raise ValueError(msg)
    domain = SyntheticDomain(getattr(args, 'synthetic_domain', 'standard'))
    if domain is not SyntheticDomain.STANDARD and args.dataset != 'synthetic':
        msg = '--synthetic-domain applies to --dataset synthetic only'
        raise ValueError(msg)

    def the_pairs():
        if domain is SyntheticDomain.STANDARD:
            return open_pairs(pair=args.pair, dataset=args.dataset, root=args.root,
                              limit=args.limit,
                              synthetic_config=_synthetic_config(args.synthetic_size),
                              **reader_options)
        count = args.limit or SYNTHETIC_VALIDATION_SIZE
        return domain_pairs(domain, count, held_out=True,
                            base=_synthetic_config(args.synthetic_size)), count

    pairs, count = the_pairs()
    if getattr(args, 'stages', False):
        return stage_errors(make_estimator(args), pairs)
    sgbm = None if args.no_sgbm else _sgbm_option(args.sgbm_disparities)
    estimator = make_estimator(args)
    result = evaluate_pairs(estimator, pairs, sgbm=sgbm, auc_threshold=args.auc_threshold,
                            warmup=not args.no_warmup, save_dir=args.save)
    if getattr(args, 'baseline', None):
        # The same pairs through the other weights, one after the other in this run.
        other = make_estimator(args, checkpoint=args.baseline)
        scored = evaluate_pairs(other, the_pairs()[0], sgbm=None,
                                auc_threshold=args.auc_threshold, warmup=not args.no_warmup)
        result['baseline'] = scored['model']
        for pair, theirs in zip(result['pairs'], scored['pairs']):
            pair['baseline'] = theirs['model']
    result['settings'].update({'pairs_requested': count, 'downscale': args.downscale,
                               'iterations': estimator.iterations,
                               'precision': estimator.precision,
                               'device': str(estimator.device)})
    if getattr(args, 'plots', None):
        result['plots'] = write_plots(result, args.plots, data_name(args))
    return result


def stage_errors(estimator: Any, pairs: Any) -> Dict[str, Any]:
    """
    Score every stage of a torch ``estimator`` over ``pairs`` with ground truth.

    :return: {'stages': {name: {epe, bad1, bad2, median_error}}, 'count', 'settings'}.
    """
    from ..stage_errors import StageErrors
    scores, names = StageErrors(), []
    for pair in pairs:
        mask = valid_ground_truth(pair.disparity, pair.valid)
        scores.add(estimator.estimate_stages(pair.left, pair.right), pair.disparity, mask)
        names.append(pair.name)
    return {'stages': {k: dataclasses.asdict(v) for k, v in scores.scores().items()},
            'count': len(names), 'pairs': names,
            'settings': {'weights': estimator.describe(), 'iterations': estimator.iterations}}


def data_name(args: argparse.Namespace) -> str:
    """Return the file-name stem of the evaluated data ('motorcycle', 'synthetic'...)."""
    name = args.dataset or args.pair or 'motorcycle'
    domain = getattr(args, 'synthetic_domain', 'standard')
    return name if domain == SyntheticDomain.STANDARD.value else f'{name}_{domain}'


def write_plots(result: Dict[str, Any], directory: str, name: str) -> Dict[str, str]:
    """Write ``result``'s reliability and risk-coverage plots; return kind -> path."""
    calibration = result['model']['calibration']
    kind = 'raw U' if 'raw (uncalibrated)' in result['model']['name'] else 'calibrated'
    title = f"{name} ({result['count']} pair{'s' if result['count'] != 1 else ''}, {kind})"
    threshold = calibration['bad_threshold']
    reliability = reliability_diagram(calibration['reliability'],
                                      f'{title}: P(|e| > {threshold:g} px)',
                                      ece=calibration['ece'])
    risk = risk_coverage_plot(calibration['risk_coverage'],
                              f'{title}: bad-{threshold:g} of kept pixels',
                              gate=calibration['gate'])
    out = Path(directory)
    suffix = '_raw' if kind == 'raw U' else ''
    return {'reliability': str(write_png(out / f'{name}_reliability{suffix}.png',
                                         reliability)),
            'risk_coverage': str(write_png(out / f'{name}_risk_coverage{suffix}.png', risk))}


def format_table(result: Dict[str, Any]) -> str:
    """Return the human-readable report of an :func:`evaluate_pairs` result."""
    lines = [f"model: {result['model']['name']}"]
    if result.get('baseline') is not None:
        lines.append(f"baseline: {result['baseline']['name']}")
    if result['sgbm'] is not None:
        lines.append(f"SGBM:  {result['sgbm']['name']}")
    names = ', '.join(p['name'] for p in result['pairs'][:5])
    more = '' if result['count'] <= 5 else f", ... ({result['count']} pairs)"
    lines.append(f'pairs: {names}{more}')
    threshold = result['settings']['auc_threshold']
    lines.append('(rates over every valid-GT pixel, holes count as errors; AUC of the '
                 f'bad-{threshold:g} rate)')
    lines.append('')
    rows = []
    if result['count'] > 1:
        for p in result['pairs'][:20]:
            rows.append((p['name'], 'DR-Stereo', p['model']))
            if p['sgbm'] is not None:
                rows.append((p['name'], 'SGBM', p['sgbm']))
    label = 'mean' if result['count'] > 1 else result['pairs'][0]['name']
    rows.append((label, 'DR-Stereo', result['model']))
    if result.get('baseline') is not None:
        rows.append((label, 'baseline', result['baseline']))
    if result['sgbm'] is not None:
        rows.append((label, 'SGBM', result['sgbm']))
    header = ['pair', 'method'] + [c[0] for c in _TABLE_COLUMNS]
    table: List[List[str]] = [header]
    for pair_name, method, scores in rows:
        table.append([pair_name, method] + [_cell(scores.get(key), fmt)
                                            for _, key, fmt in _TABLE_COLUMNS])
    aligned = _aligned(table, label_columns=2)
    lines += [aligned[0], '-' * len(aligned[0])] + aligned[1:]
    gating = result['model'].get('gating')
    if gating:
        lines += ['', f'depth_filtered: pixels kept at each uncertainty_threshold, and their '
                      f'bad-{threshold:g} rate and EPE (DR-Stereo, {label})']
        lines += _gating_lines(gating)
    calibration = result['model'].get('calibration')
    if calibration:
        lines += ['', f"uncertainty as P(|e| > {threshold:g} px): ECE {calibration['ece']:.3f} "
                      '(10 equal-mass bins, all pairs pooled); error-rate gate per frame:']
        lines += _aligned([['max_error_rate'] + [f"{r['target']:.0%}" for r in
                                                 calibration['gate']],
                           ['achieved bad %'] + [_cell(None if r['achieved'] is None else
                                                       r['achieved'] * 100, '{:.1f}')
                                                 for r in calibration['gate']],
                           ['kept %'] + [_cell(r['kept'] * 100, '{:.1f}')
                                         for r in calibration['gate']]], label_columns=1)
    for kind, path in result.get('plots', {}).items():
        lines.append(f'{kind}: {path}')
    return '\n'.join(lines)


def _gating_lines(rows: List[Dict[str, Any]]) -> List[str]:
    table = [['uncertainty_threshold'] + [f"{r['threshold']:g}" for r in rows],
             ['kept %'] + [_cell(r['kept'] * 100, '{:.1f}') for r in rows],
             ['bad %'] + [_cell(None if r['bad'] is None else r['bad'] * 100, '{:.1f}')
                          for r in rows],
             ['EPE'] + [_cell(r['epe'], '{:.2f}') for r in rows]]
    return _aligned(table, label_columns=1)


def _aligned(table: List[List[str]], label_columns: int) -> List[str]:
    """Return the rows as text: label columns left-aligned, the others right-aligned."""
    widths = [max(len(row[i]) for row in table) for i in range(len(table[0]))]
    return ['  '.join(cell.ljust(w) if i < label_columns else cell.rjust(w)
                      for i, (cell, w) in enumerate(zip(row, widths))) for row in table]


def to_json(result: Dict[str, Any]) -> str:
    """Return ``result`` as strict JSON (non-finite numbers become null)."""
    return json.dumps(_finite(result), indent=2, allow_nan=False)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run ``dr-stereo-eval`` on ``argv`` (default ``sys.argv[1:]``); return the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        result = run(args)
    except (FileNotFoundError, ValueError) as err:
        print(f'dr-stereo-eval: error: {err}', file=sys.stderr)
        return 2
    if args.json:
        print(to_json(result))
    elif 'stages' in result:
        print(format_stage_result(result))
    else:
        print(format_table(result))
    return 0


def format_stage_result(result: Dict[str, Any]) -> str:
    """Return the per-stage table of a ``--stages`` result, with what it is of."""
    from ..stage_errors import format_stage_table, StageScore
    scores = {k: StageScore(**v) for k, v in result['stages'].items()}
    names = ', '.join(result['pairs'][:5]) + (', ...' if result['count'] > 5 else '')
    return (f"model: {result['settings']['weights']}\npairs ({result['count']}): {names}\n"
            '(every valid-GT pixel of every pair pooled)\n\n' + format_stage_table(scores))


def _cell(value: Optional[float], fmt: str) -> str:
    if value is None or not math.isfinite(value):
        return '-'
    return fmt.format(value)


def _finite(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


def _synthetic_config(text: str) -> SyntheticConfig:
    try:
        height, width = (int(v) for v in text.lower().split('x'))
    except ValueError as err:
        msg = f'--synthetic-size must look like 256x320, got {text!r}'
        raise ValueError(msg) from err
    default = SyntheticConfig()
    # Disparity ranges scale with the width (the defaults are for 320 px).
    scale = min(1.0, width / default.width)
    return SyntheticConfig(height=height, width=width,
                           max_disparity=default.max_disparity * scale,
                           typical_max_disparity=default.typical_max_disparity * scale)


def _sgbm_option(text: str):
    if str(text) == 'auto':
        return 'auto'
    try:
        return SGBMConfig(num_disparities=int(text))
    except ValueError as err:
        msg = f"--sgbm-disparities must be 'auto' or a positive integer, got {text!r}"
        raise ValueError(msg) from err


if __name__ == '__main__':
    sys.exit(main())
