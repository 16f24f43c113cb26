"""
``dr-stereo-adapt``: adapt DR-Stereo to your own unlabeled recordings.

Fine-tunes part of the network on bags or folders of pairs (left/ and right/ with the
same file names) without ground truth, and writes the checkpoint only if a guard on
held-back frames says it looks no worse (docs/adaptation.md):

    dr-stereo-adapt bags/my_robot --output my_robot.pt --minutes 12
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys
import time
from typing import Any, Dict, Optional, Sequence

from .options import add_topic_options, topic_choice
from ..adaptation.errors import AdaptInputError, ExitCode
from ..adaptation.loop import AdaptConfig, BudgetError
from ..adaptation.losses import Photometric
from ..adaptation.parameters import AdaptedParameters
from ..inference.threads import DEFAULT_THREADS, torch_threads

_DEFAULTS = AdaptConfig()


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of ``dr-stereo-adapt``."""
    parser = argparse.ArgumentParser(
        prog='dr-stereo-adapt', formatter_class=argparse.RawDescriptionHelpFormatter,
        description=__doc__.strip().split('\n\n', 1)[1],
        epilog='exit codes: ' + ', '.join(f'{c.value} {c.name.lower()}' for c in ExitCode))
    parser.add_argument('inputs', nargs='+', metavar='INPUT',
                        help='rosbag2 bag (directory, .mcap or .db3) or folder of pairs')
    parser.add_argument('--output', required=True, metavar='WEIGHTS.pt',
                        help='checkpoint to write')
    parser.add_argument('--overwrite', action='store_true',
                        help='replace an existing --output')
    parser.add_argument('--init', metavar='WEIGHTS',
                        help='checkpoint to start from (default: the bundled weights)')
    parser.add_argument('--minutes', type=float, default=_DEFAULTS.minutes,
                        help='wall-clock budget, guard checks included (default '
                             f'{_DEFAULTS.minutes:g})')
    parser.add_argument('--steps', type=int, default=_DEFAULTS.steps,
                        help=f'most optimiser steps (default {_DEFAULTS.steps})')
    parser.add_argument('--crop', type=int, nargs=2, default=_DEFAULTS.crop,
                        metavar=('H', 'W'), help='training crop, multiples of 32 '
                        f'(default {_DEFAULTS.crop[0]} {_DEFAULTS.crop[1]})')
    parser.add_argument('--max-frames', type=int, default=12,
                        help='most pairs used, evenly spread over the inputs (default 12)')
    parser.add_argument('--threads', type=int, default=DEFAULT_THREADS, metavar='N',
                        help=f'torch intra-op threads (default {DEFAULT_THREADS})')
    method = parser.add_argument_group('method (defaults are the documented ones)')
    method.add_argument('--lr', type=float, default=_DEFAULTS.lr)
    method.add_argument('--parameters', choices=[p.value for p in AdaptedParameters],
                        default=_DEFAULTS.parameters.value, help='which parameters adapt')
    method.add_argument('--photometric', choices=[p.value for p in Photometric],
                        default=_DEFAULTS.photometric.value)
    method.add_argument('--check-every', type=int, default=_DEFAULTS.check_every,
                        help='steps between guard checks')
    method.add_argument('--seed', type=int, default=_DEFAULTS.seed)
    method.add_argument('--refresh-batch-norm', action='store_true',
                        help='first recompute the BatchNorm statistics on the frames (AdaBN)')
    method.add_argument('--tone-correction', action=argparse.BooleanOptionalAction,
                        default=_DEFAULTS.tone_correction,
                        help='first fit a tone correction that gives both cameras one '
                             'tone, kept only when the guard accepts it (default: on)')
    add_topic_options(parser)
    parser.add_argument('--json', action='store_true', help='print the report as JSON')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')
    return parser


def _config(args: argparse.Namespace) -> AdaptConfig:
    return AdaptConfig(steps=args.steps, minutes=args.minutes, crop=tuple(args.crop),
                       lr=args.lr, parameters=AdaptedParameters(args.parameters),
                       photometric=Photometric(args.photometric),
                       check_every=args.check_every, seed=args.seed,
                       refresh_batch_norm=args.refresh_batch_norm,
                       tone_correction=args.tone_correction)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run ``dr-stereo-adapt``; return an :class:`~dr_stereo_ros.adaptation.errors.ExitCode`."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.threads < 1:
        parser.error('--threads must be >= 1')
    if args.max_frames < 1:
        parser.error('--max-frames must be >= 1')
    if args.crop[0] < 32 or args.crop[1] < 32:
        parser.error('--crop must be at least 32 32')
    output = Path(args.output)
    if output.exists() and not args.overwrite:
        parser.error(f'--output {output} exists; pass --overwrite to replace it')
    started = time.monotonic()
    try:
        config = _config(args)
    except BudgetError as exc:
        return _fail(ExitCode.BUDGET, str(exc))
    try:
        with torch_threads(args.threads):
            return _run(args, config, output, started)
    except AdaptInputError as exc:
        return _fail(ExitCode.BAD_INPUT, str(exc))
    except BudgetError as exc:
        return _fail(ExitCode.BUDGET, str(exc))
    except (ValueError, OSError) as exc:  # e.g. an unreadable --init
        return _fail(ExitCode.BAD_INPUT, str(exc))


def _fail(code: ExitCode, message: str) -> int:
    print(f'dr-stereo-adapt: error: {message}', file=sys.stderr)
    return int(code)


def _run(args: argparse.Namespace, config: AdaptConfig, output: Path, started: float) -> int:
    from ..adaptation.inputs import load_frames  # lazy: keeps --help fast (torch, rosbags)
    from ..adaptation.output import adapted_metadata, write_checkpoint
    from ..adaptation.run import run_adaptation
    from ..inference import BUNDLED_WEIGHTS

    init = Path(args.init) if args.init else BUNDLED_WEIGHTS
    frames, sources = load_frames(args.inputs, topic_choice(args), max_frames=args.max_frames)
    run = run_adaptation(init, frames, config, progress=not args.no_progress and not args.json,
                         started=started)
    result = run.result
    written = None
    if result.best is not None:
        try:
            written = write_checkpoint(output, run.model, result.best.state,
                                       adapted_metadata(run, init, sources, config))
        except KeyboardInterrupt:
            written = None  # the temporary file is gone; nothing half-written remains
    report = _report(run, frames, sources, written, time.monotonic() - started)
    print(json.dumps(report, indent=2) if args.json else _text(report))
    if result.interrupted:
        return int(ExitCode.INTERRUPTED)
    return int(ExitCode.WRITTEN if written else ExitCode.REFUSED)


def _report(run: Any, frames: Sequence[Any], sources: Sequence[Any],
            written: Optional[Path], seconds: float) -> Dict[str, Any]:
    result = run.result
    last = result.checks[-1][1] if result.checks else None
    return {
        'output': str(written) if written else None,
        'inputs': [s.to_dict() for s in sources],
        'frames': len(frames), 'size': list(frames[0].size),
        'trained': run.trained, 'held_back': run.held_back,
        'steps': result.steps, 'stop': result.stop,
        'step_kept': result.best.step if result.best else None,
        'seconds': round(seconds, 1), 'seconds_per_step': round(result.seconds_per_step, 2),
        'reference_seconds': round(run.reference_seconds, 1),
        'initial': result.initial.to_dict() if result.initial else None,
        # On the held-back frames, like 'initial' (a kept tone correction alone was
        # judged on every frame: see 'tone_fit').
        'kept': result.best.ranking_score.to_dict() if result.best else None,
        'last_check': last.to_dict() if last else None,
        'calibration_dropped': 'uncertainty_calibration' in run.metadata,
        'tone_fit': _tone_report(run),
        'tone_kept': bool(result.best and result.best.tone is not None),
    }


def _tone_report(run: Any) -> Optional[Dict[str, Any]]:
    fit = run.tone_fit
    if fit is None:
        return None
    verdict = run.tone_verdict
    return {'rounds': fit.rounds, 'correspondences': fit.pixels,
            'largest_change': fit.correction.largest_change(),
            'accepted': bool(verdict and verdict.accepted),
            'guard': verdict.to_dict() if verdict else None}


def _text(report: Dict[str, Any]) -> str:
    lines = [f"adapted on {report['frames']} pair(s) of {report['size'][1]}x"
             f"{report['size'][0]} from {len(report['inputs'])} input(s); "
             f"{len(report['held_back'])} held back for the guard",
             f"{report['steps']} steps ({report['stop']}), {report['seconds_per_step']} s/step,"
             f" {report['seconds']} s in all"]
    initial = report['initial']
    tone = report['tone_fit']
    if tone:
        verdict = 'accepted' if tone['accepted'] else 'refused'
        lines.append(f"tone correction: largest change {tone['largest_change']} levels, "
                     f"{tone['correspondences']} correspondences; guard {verdict}")
    for label, score in (('start', initial), ('kept', report['kept'])):
        if score:
            lines.append(f"  {label:5s} photometric {score['photometric']:.4f}, left-right "
                         f"inconsistent {100 * score['inconsistent']:.2f} %, U ranking "
                         f"{score['uncertainty_ranking']:.3f} of random")
    if report['output']:
        if report['step_kept'] == 0:
            kept = 'the initial weights with the tone correction'
        else:
            kept = f"state of step {report['step_kept']}"
            kept += ', tone correction included' if report['tone_kept'] else ''
        lines.append(f"wrote {report['output']} ({kept})")
        if report['calibration_dropped']:
            lines.append('note: the initial uncertainty calibration was not kept (U changed);'
                         ' refit it with dr-stereo-calibrate')
    else:
        reasons = (report['last_check'] or {}).get('reasons') or ['no guard check ran']
        lines.append('nothing written: no adapted state was clearly better than the start '
                     f"({'; '.join(reasons)})")
    return '\n'.join(lines)


if __name__ == '__main__':
    sys.exit(main())
