"""
``dr-stereo-bench``: DR-Stereo variants and OpenCV SGBM timed side by side.

Examples::

    dr-stereo-bench                                   # full run, table on stdout
    dr-stereo-bench --markdown --json bench.json      # docs table + machine record
    dr-stereo-bench --quick                           # smoke run (seconds)
    dr-stereo-bench --presets lite --variants default,bf16+ds0.5 --node

Variants are tokens joined by '+': default, fp32|bf16|fp16|auto, itN (GRU updates),
dsX (downscale), cl / nocl (channels-last), fuse / nofuse (fused oneDNN graphs),
compile (torch.compile), ort / ov (ONNX Runtime / OpenVINO; ov+int8).
``--malloc default`` keeps the C allocator's defaults for the whole process.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys
import time
from typing import Any, Dict, List, Optional, Sequence

import cv2
import torch

from .. import ranges
from ..benchmark.bench_core import BenchSettings, ModelPlan, run_benchmark
from ..benchmark.bench_report import format_markdown, format_node, format_table
from ..benchmark.bench_variants import (BACKEND_VARIANTS, checkpoint_preset,
                                        COMPILE_VARIANTS, DEFAULT_VARIANTS, ModelSource,
                                        PAPER_VARIANTS, parse_variant, parse_variants)
from ..data.motorcycle import load_motorcycle
from ..evaluation.sgbm import disparities_for, SGBMConfig
from ..help_text import doc_description, plain_text
from ..inference import BUNDLED_WEIGHTS, memory, Weights

#: What --quick changes, unless the option is given explicitly.
QUICK = {'repeats': 1, 'paper_repeats': 1, 'warmup': 0, 'sizes': '128x96',
         'gemm_size': 512, 'node_seconds': 3.0}
DEFAULTS = {'repeats': 10, 'paper_repeats': 3, 'warmup': 1, 'sizes': 'motorcycle,640x480',
            'gemm_size': 2048, 'node_seconds': 20.0}


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of ``dr-stereo-bench``."""
    parser = argparse.ArgumentParser(
        prog='dr-stereo-bench', description=doc_description(__doc__),
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=plain_text(__doc__.split('\n\n', 1)[1]))
    parser.add_argument('--presets', default='lite,paper',
                        help='networks: lite (bundled weights), fast (the shipped fast '
                        'weights) and/or paper (random init, speed only)')
    parser.add_argument('--variants', default=','.join(DEFAULT_VARIANTS),
                        help='variants of the lite and fast networks (default: %(default)s)')
    parser.add_argument('--paper-variants', default=','.join(PAPER_VARIANTS),
                        help='variants of the paper network (default: %(default)s)')
    parser.add_argument('--compile', action='store_true',
                        help=f"add {', '.join(COMPILE_VARIANTS)} to the lite variants "
                        '(each compiles for minutes; failures are reported as unavailable)')
    parser.add_argument('--backends', action='store_true',
                        help=f"add {', '.join(BACKEND_VARIANTS)} to the lite variants (the "
                        'warm-up exports, and quantizes int8, on a cache miss: minutes)')
    parser.add_argument('--sizes', default=None,
                        help="'motorcycle' (741x500) and/or WxH crops of it "
                        f"(default: {DEFAULTS['sizes']})")
    parser.add_argument('--repeats', type=int, default=None,
                        help=f"timed calls per row (default {DEFAULTS['repeats']})")
    parser.add_argument('--paper-repeats', type=int, default=None,
                        help='timed calls per paper row, spread over the rounds '
                        f"(default {DEFAULTS['paper_repeats']})")
    parser.add_argument('--warmup', type=int, default=None,
                        help=f"untimed calls per row first (default {DEFAULTS['warmup']})")
    parser.add_argument('--threads', type=ranges.argument(ranges.THREADS), default=None,
                        help='torch and OpenCV threads, and those of the ort/ov backends '
                        '(default: their own defaults)')
    parser.add_argument('--device', default=None, help="'cpu', 'cuda[:N]' (default: auto)")
    parser.add_argument('--malloc', choices=('reuse', 'default'), default='reuse',
                        help="'reuse': malloc keeps freed memory, as every CPU estimator "
                        "sets up; 'default': leave the C allocator as it is (default: "
                        '%(default)s)')
    weights = parser.add_mutually_exclusive_group()
    weights.add_argument('--checkpoint', type=Path,
                         help='lite checkpoint instead of the bundled weights')
    weights.add_argument('--random-init', action='store_true',
                         help='random-init lite network (timing only, accuracy N/A)')
    parser.add_argument('--baseline', type=Path, default=None,
                        help='a second checkpoint (of another preset, e.g. the previous '
                        'weights) run with the same variants, side by side')
    parser.add_argument('--sgbm-disparities', type=int, default=None,
                        help='SGBM search range (default: enough for the Motorcycle GT)')
    parser.add_argument('--gemm-size', type=int, default=None,
                        help='matmul side of the peak measurement (default '
                        f"{DEFAULTS['gemm_size']})")
    parser.add_argument('--no-flops', action='store_true', help='skip the FLOP counts')
    parser.add_argument('--node', action='store_true',
                        help='also measure an in-process dr_stereo_node at --node-rate')
    parser.add_argument('--node-seconds', type=float, default=None,
                        help=f"publishing time (default {DEFAULTS['node_seconds']:g})")
    parser.add_argument('--node-rate', type=float, default=10.0, help='input rate (Hz)')
    parser.add_argument('--node-size', default=None,
                        help='image size for the node (default: the first of --sizes)')
    parser.add_argument('--node-variant', default='default',
                        help='precision/itN/dsX given to the node as parameters')
    parser.add_argument('--quick', action='store_true',
                        help='smoke run: ' + ', '.join(f'{k}={v}' for k, v in QUICK.items())
                        + ' unless given')
    parser.add_argument('--json', type=Path, metavar='FILE', help='write the result as JSON')
    parser.add_argument('--markdown', action='store_true',
                        help='print a Markdown table (docs/performance.md), not the plain one')
    return parser


def resolve_options(args: argparse.Namespace) -> Dict[str, Any]:
    """Return the parsed ``args`` with what --quick and the defaults fill in (explicit wins)."""
    base = QUICK if args.quick else DEFAULTS
    resolved = {}
    for key, default in DEFAULTS.items():
        value = getattr(args, key)
        resolved[key] = value if value is not None else base.get(key, default)
    return resolved


def build_settings(args: argparse.Namespace) -> BenchSettings:
    """Return the :class:`BenchSettings` of ``args``; raise ValueError for bad options."""
    options = resolve_options(args)
    presets = [p.strip() for p in args.presets.split(',') if p.strip()]
    unknown = sorted(set(presets) - {'lite', 'fast', 'paper'})
    if unknown or not presets:
        msg = f'--presets takes lite, fast and/or paper, got {args.presets!r}'
        raise ValueError(msg)
    plans: List[ModelPlan] = []
    variants = parse_variants(args.variants)
    extra = (list(COMPILE_VARIANTS) if args.compile else []) + (
        list(BACKEND_VARIANTS) if args.backends else [])
    if extra:
        variants = parse_variants(','.join([v.name for v in variants] + extra))
    for preset in dict.fromkeys(presets):
        if preset == 'fast':
            plans.append(ModelPlan(ModelSource('fast', checkpoint=Weights.FAST.info.path),
                                   variants))
        elif preset == 'lite':
            if args.checkpoint is not None:
                source = ModelSource(checkpoint_preset(args.checkpoint),
                                     checkpoint=args.checkpoint)
            elif args.random_init:
                source = ModelSource('lite')
            else:
                source = ModelSource(checkpoint_preset(BUNDLED_WEIGHTS), bundled=True)
            plans.append(ModelPlan(source, variants))
            if args.baseline is not None:
                baseline = ModelSource(checkpoint_preset(args.baseline),
                                       checkpoint=args.baseline)
                if baseline.preset == source.preset:
                    msg = (f'--baseline {args.baseline} is a {baseline.preset!r} network '
                           'like the one it is compared with; rows are told apart by '
                           'their preset, so compare networks of different presets')
                    raise ValueError(msg)
                plans.append(ModelPlan(baseline, variants))
        else:
            plans.append(ModelPlan(ModelSource('paper'), parse_variants(args.paper_variants),
                                   repeats=options['paper_repeats']))
    sizes = tuple(s.strip() for s in options['sizes'].split(',') if s.strip())
    disparities = args.sgbm_disparities or disparities_for(load_motorcycle().disparity)
    return BenchSettings(plans=tuple(plans), sizes=sizes, repeats=options['repeats'],
                         warmup=options['warmup'], device=args.device,
                         sgbm=SGBMConfig(num_disparities=disparities),
                         gemm_size=options['gemm_size'], count_flops=not args.no_flops)


def _logger(start: float):
    def log(line: str) -> None:
        print(f'[{time.monotonic() - start:7.1f} s] {line}', file=sys.stderr, flush=True)
    return log


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the benchmark, print its table; return 0, 2 for bad options, 1 without weights."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.threads is not None:
        torch.set_num_threads(args.threads)
        cv2.setNumThreads(args.threads)
    if args.malloc == 'default':
        try:
            memory.keep_default_malloc()
        except RuntimeError as exc:  # only in a process that ran an estimator already
            parser.error(f'--malloc default: {exc}')
    try:
        settings = build_settings(args)
        node_settings = _node_settings(args, settings) if args.node else None
    except ValueError as exc:
        parser.error(str(exc))
    log = _logger(time.monotonic())
    try:
        result = run_benchmark(settings, log)
        if node_settings is not None:
            # Imported only here: it brings in rclpy and the node.
            from ..benchmark.bench_node import run_node_benchmark
            log(f'node: {node_settings.seconds:g} s at {node_settings.rate_hz:g} Hz ...')
            result['node'] = run_node_benchmark(node_settings)
    except FileNotFoundError as exc:
        print(f'dr-stereo-bench: {exc}', file=sys.stderr)
        return 1
    text = format_markdown(result) if args.markdown else format_table(result)
    print(text)
    if result.get('node') is not None:
        print()
        print(format_node(result['node']))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2) + '\n', encoding='utf-8')
        log(f'wrote {args.json}')
    return 0


def _node_settings(args: argparse.Namespace, settings: BenchSettings):
    from ..benchmark.bench_node import NodeBenchSettings
    options = resolve_options(args)
    checkpoint = '' if args.checkpoint is None else str(args.checkpoint)
    return NodeBenchSettings(seconds=options['node_seconds'], rate_hz=args.node_rate,
                             size=args.node_size or settings.sizes[0],
                             variant=parse_variant(args.node_variant),
                             checkpoint=checkpoint, device=args.device or 'auto')


if __name__ == '__main__':
    sys.exit(main())
