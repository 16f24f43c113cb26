"""Measure adaptation on synthetic domain-shifted pairs with ground truth."""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any, Dict, List, Optional, Sequence

import numpy as np
import torch

from .frames import StereoFrame
from .loop import AdaptConfig
from .losses import LossWeights, Photometric
from .parameters import AdaptedParameters
from .run import run_adaptation
from ..data.synthetic import SyntheticSample
from ..data.synthetic.domain_shift import DomainShift, render_shifted, TextureFamily
from ..evaluation.metrics import disparity_metrics, uncertainty_metrics
from ..inference import BUNDLED_WEIGHTS, ToneCorrection
from ..model.checkpoint import load_checkpoint
from ..model.dr_stereo import DRStereo


def shifted_recording(shift: DomainShift, seed: int, count: int, height: int,
                      width: int) -> List[SyntheticSample]:
    """Render ``count`` consecutive pairs of the shifted recording ``seed``."""
    return [render_shifted(shift, seed, i, height=height, width=width) for i in range(count)]


@torch.no_grad()
def score_with_ground_truth(model: DRStereo, samples: Sequence[SyntheticSample],
                            tone: Optional[ToneCorrection] = None) -> Dict[str, float]:
    """Return mean bad-2 / EPE / AUC of ``model`` on ``samples`` (through ``tone`` first)."""
    from .frames import padded, to_tensor

    model.eval()
    rows = []
    for s in samples:
        left, right = (s.left, s.right) if tone is None else tone.apply(s.left, s.right)
        left, right = to_tensor(left), to_tensor(right)
        out = model(padded(left), padded(right))
        h, w = s.disparity.shape
        disp = out.disparity[0, 0, :h, :w].numpy()
        unc = out.uncertainty[0, 0, :h, :w].numpy()
        row = disparity_metrics(disp, s.disparity)
        row.update(uncertainty_metrics(disp, s.disparity, unc))
        rows.append(row)
    return {k: float(np.mean([r[k] for r in rows])) for k in ('bad2', 'epe', 'auc')}


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser."""
    parser = argparse.ArgumentParser(
        prog='python -m dr_stereo_ros.adaptation.shift_benchmark',
        description=__doc__.strip().splitlines()[0])
    defaults = AdaptConfig()
    parser.add_argument('--frames', type=int, default=5, help='pairs adapted on (5)')
    parser.add_argument('--held-back', type=int, default=6,
                        help='further pairs scored with ground truth (6)')
    parser.add_argument('--size', type=int, nargs=2, default=(256, 320),
                        metavar=('H', 'W'), help='rendered size (256 320)')
    parser.add_argument('--seed', type=int, default=1000, help='recording seed')
    parser.add_argument('--steps', type=int, default=defaults.steps)
    parser.add_argument('--minutes', type=float, default=defaults.minutes)
    parser.add_argument('--crop', type=int, nargs=2, default=defaults.crop,
                        metavar=('H', 'W'))
    parser.add_argument('--lr', type=float, default=defaults.lr)
    parser.add_argument('--parameters', choices=[p.value for p in AdaptedParameters],
                        default=defaults.parameters.value)
    parser.add_argument('--photometric', choices=[p.value for p in Photometric],
                        default=defaults.photometric.value)
    parser.add_argument('--loss', default='{}',
                        help='JSON of LossWeights fields to override, e.g. '
                             '\'{"distillation": 0.2}\'')
    parser.add_argument('--check-every', type=int, default=defaults.check_every)
    parser.add_argument('--no-shift', action='store_true',
                        help='the identity shift (a control: no domain gap)')
    parser.add_argument('--shift', default='{}',
                        help='JSON of DomainShift fields to override (textures by value)')
    parser.add_argument('--refresh-batch-norm', action='store_true',
                        help='recompute the BatchNorm statistics on the frames first (AdaBN)')
    parser.add_argument('--tone-correction', action=argparse.BooleanOptionalAction,
                        default=defaults.tone_correction,
                        help='first fit a tone correction of both views (default: on)')
    parser.add_argument('--init', default=str(BUNDLED_WEIGHTS), help='initial weights')
    return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the benchmark and print a JSON report."""
    args = build_parser().parse_args(argv)
    torch.set_num_threads(1)
    overrides = json.loads(args.shift)
    if 'textures' in overrides:
        overrides['textures'] = TextureFamily(overrides['textures'])
    for key in ('left_gain', 'right_gain'):
        if key in overrides:
            overrides[key] = tuple(overrides[key])
    shift = DomainShift.none() if args.no_shift else DomainShift(**overrides)
    samples = shifted_recording(shift, args.seed, args.frames + args.held_back,
                                *args.size)
    adapt_on, scored = samples[:args.frames], samples[args.frames:]
    config = AdaptConfig(steps=args.steps, minutes=args.minutes, crop=tuple(args.crop),
                         lr=args.lr, parameters=AdaptedParameters(args.parameters),
                         photometric=Photometric(args.photometric),
                         weights=LossWeights(**json.loads(args.loss)),
                         check_every=args.check_every,
                         refresh_batch_norm=args.refresh_batch_norm,
                         tone_correction=args.tone_correction)
    initial, metadata = load_checkpoint(args.init)
    start_tone = ToneCorrection.from_metadata(metadata)
    before = score_with_ground_truth(initial, scored, start_tone)
    frames = [StereoFrame(s.left, s.right, 'synthetic', f'{i:04d}')
              for i, s in enumerate(adapt_on)]
    started = time.monotonic()
    run = run_adaptation(args.init, frames, config, progress=True)
    report: Dict[str, Any] = {
        'config': config.to_dict(), 'shift': repr(shift), 'frames': args.frames,
        'held_back': args.held_back,
        'seconds': time.monotonic() - started, 'before': before,
        'steps': run.result.steps, 'seconds_per_step': run.result.seconds_per_step,
        'losses': run.result.losses,
        'checks': [(step, v.to_dict()) for step, v in run.result.checks],
        'accepted_step': run.result.best.step if run.result.best else None,
    }
    if run.tone_fit is not None:
        report['tone_correction_alone'] = score_with_ground_truth(
            initial, scored, run.tone_fit.correction)
        report['tone_largest_change'] = run.tone_fit.correction.largest_change()
    report['after_last'] = score_with_ground_truth(run.model, scored, run.tone)
    if run.result.best is not None:
        run.model.load_state_dict(run.result.best.state)
        report['after'] = score_with_ground_truth(run.model, scored, run.result.best.tone)
    else:
        report['after'] = before
    print(json.dumps(report, indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
