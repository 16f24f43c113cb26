"""
``dr-stereo-export``: write DR-Stereo as an ONNX file at one input size, and check it.

Examples::

    dr-stereo-export dr_stereo_640x480.onnx                 # bundled weights, 640x480
    dr-stereo-export net.onnx --size 1280x736 --iterations 4 --checkpoint run/best.pt

Inputs left, right: RGB 0..255 float32 1x3xHxW, edge-padded to the size (a multiple of
32); outputs disparity, uncertainty: 1x1xHxW. A failed PyTorch vs ONNX Runtime check on
Motorcycle exits 1 and removes the file (docs/deployment.md).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
import json
from pathlib import Path
import sys
import time
from typing import Any, Dict, Optional, Sequence, Tuple

import cv2
import numpy as np
import torch

from .. import ranges
from ..benchmark.bench_data import parse_size
from ..data.motorcycle import load_motorcycle
from ..evaluation.metrics import bad_pixel_rate
from ..help_text import doc_description, plain_text
from ..inference import BUNDLED_WEIGHTS, StereoEstimator
from ..inference.backends import onnxruntime_runner
from ..inference.export import DEFAULT_OPSET, export_onnx, ExportSpec, read_metadata
from ..model import DRStereoConfig
from ..model.checkpoint import read_checkpoint

#: The check fails above these (the issue's bar for the onnxruntime backend).
MAX_MEAN_DIFF_PX = 0.05
MAX_BAD2_DIFF_POINTS = 0.2
#: (H, W) the Motorcycle pair (500x741) is padded to.
MOTORCYCLE_PADDED = (512, 768)


@dataclass(frozen=True)
class CheckResult:
    """
    PyTorch against ONNX Runtime on one pair at the export size.

    Disparity differences in px (``mean_abs_diff``, ``max_abs_diff``), bad-2 in %, seconds.
    """

    mean_abs_diff: float
    max_abs_diff: float
    uncertainty_mean_abs_diff: float
    bad2_torch: float
    bad2_onnx: float
    seconds_torch: float
    seconds_onnx: float

    @property
    def passed(self) -> bool:
        """Whether the export is within the bars."""
        return (self.mean_abs_diff <= MAX_MEAN_DIFF_PX
                and abs(self.bad2_onnx - self.bad2_torch) <= MAX_BAD2_DIFF_POINTS)


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of ``dr-stereo-export``."""
    parser = argparse.ArgumentParser(
        prog='dr-stereo-export', description=doc_description(__doc__),
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=plain_text(__doc__.split('\n\n', 1)[1]))
    parser.add_argument('output', type=Path, help='ONNX file to write')
    parser.add_argument('--checkpoint', type=Path, default=None,
                        help='dr_stereo_ros checkpoint (default: the bundled weights)')
    parser.add_argument('--size', default='640x480',
                        help='input WIDTHxHEIGHT, multiples of 32, or motorcycle (768x512, '
                        'its padded size; default: %(default)s)')
    parser.add_argument('--iterations', type=int, default=None,
                        help="GRU updates (default: the checkpoint's)")
    parser.add_argument('--udr-step', type=float, default=None,
                        help="UDR step (default: the checkpoint's)")
    parser.add_argument('--opset', type=int, default=DEFAULT_OPSET,
                        help='ONNX opset (default: %(default)s)')
    parser.add_argument('--threads', type=ranges.argument(ranges.THREADS), default=None,
                        help="CPU threads of the check (default: PyTorch's)")
    parser.add_argument('--no-check', action='store_true',
                        help='skip the PyTorch / ONNX Runtime comparison')
    parser.add_argument('--json', action='store_true', help='print the result as JSON')
    return parser


def load_for_export(checkpoint: Path, udr_step: Optional[float] = None,
                    iterations: Optional[int] = None) -> StereoEstimator:
    """Return an fp32, contiguous, CPU estimator of ``checkpoint`` (what is exported)."""
    config = None
    if udr_step is not None:
        config = DRStereoConfig.from_dict(read_checkpoint(checkpoint)['config'])
        config = config.with_overrides(udr_step=udr_step)
    return StereoEstimator(checkpoint, config, device='cpu', precision='fp32',
                           iterations=iterations, channels_last=False, graph_fusion=False)


def motorcycle_at(size: Tuple[int, int]) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return Motorcycle at ``size`` (H, W): (left, right) float32 1x3xHxW and its GT."""
    pair = load_motorcycle()
    height, width = size
    rows, cols = pair.size
    if height >= rows and width >= cols:
        pad = ((0, height - rows), (0, width - cols))
        images = [np.pad(image, pad + ((0, 0),), mode='edge')
                  for image in (pair.left, pair.right)]
        gt = np.pad(pair.disparity, pad, constant_values=np.nan)
    else:
        images = [cv2.resize(image, (width, height), interpolation=cv2.INTER_AREA)
                  for image in (pair.left, pair.right)]
        gt = cv2.resize(pair.disparity, (width, height),
                        interpolation=cv2.INTER_NEAREST) * (width / cols)
    left, right = (np.ascontiguousarray(image.transpose(2, 0, 1)[None], np.float32)
                   for image in images)
    return left, right, gt


def check_export(estimator: StereoEstimator, path: Path, spec: ExportSpec,
                 threads: Optional[int] = None) -> CheckResult:
    """Run Motorcycle at ``spec``'s size through ``estimator.model`` and through ``path``."""
    left, right, gt = motorcycle_at(spec.size)
    start = time.perf_counter()
    with torch.inference_mode():
        out = estimator.model(torch.from_numpy(left), torch.from_numpy(right),
                              iters=spec.iterations)
    seconds_torch = time.perf_counter() - start
    disp_t = out.disparity[0, 0].numpy()
    unc_t = out.uncertainty[0, 0].clamp(0.0, 1.0).numpy()
    runner = onnxruntime_runner(path, threads or torch.get_num_threads())
    start = time.perf_counter()
    disp_o, unc_o = runner(left, right)
    seconds_onnx = time.perf_counter() - start
    disp_o, unc_o = disp_o[0, 0], unc_o[0, 0]
    diff = np.abs(disp_o - disp_t)
    valid = np.isfinite(gt)
    return CheckResult(
        mean_abs_diff=float(diff.mean()), max_abs_diff=float(diff.max()),
        uncertainty_mean_abs_diff=float(np.abs(unc_o - unc_t).mean()),
        bad2_torch=100.0 * bad_pixel_rate(disp_t, gt, 2.0, valid),
        bad2_onnx=100.0 * bad_pixel_rate(disp_o, gt, 2.0, valid),
        seconds_torch=seconds_torch, seconds_onnx=seconds_onnx)


def run_export(args: argparse.Namespace) -> Dict[str, Any]:
    """Export as ``args`` say; return what was written and the check's numbers."""
    size = parse_size(args.size)
    height, width = size or MOTORCYCLE_PADDED
    checkpoint = args.checkpoint or BUNDLED_WEIGHTS
    estimator = load_for_export(checkpoint, args.udr_step, args.iterations)
    spec = ExportSpec(height, width, estimator.iterations, args.opset)
    start = time.perf_counter()
    export_onnx(estimator.model, args.output, spec, estimator.weights_sha256)
    report: Dict[str, Any] = {'output': str(args.output),
                              'export_seconds': time.perf_counter() - start,
                              'metadata': read_metadata(args.output)}
    if not args.no_check:
        result = check_export(estimator, args.output, spec, args.threads)
        report['check'] = {**result.__dict__, 'passed': result.passed}
    return report


def _describe(report: Dict[str, Any]) -> str:
    meta = report['metadata']
    lines = [f"wrote {report['output']} ({meta['preset']}, {meta['width']}x{meta['height']}, "
             f"{meta['iterations']} update(s), UDR step {meta['udr_step']}, opset "
             f"{meta['opset']}, weights sha256 {meta['weights_sha256'][:16]}...) in "
             f"{report['export_seconds']:.1f} s"]
    check = report.get('check')
    if check:
        lines.append(
            'check on Motorcycle at the export size: mean |disparity diff| '
            f"{check['mean_abs_diff']:.2e} px (max {check['max_abs_diff']:.2e}), "
            f"uncertainty {check['uncertainty_mean_abs_diff']:.2e}; bad-2 torch "
            f"{check['bad2_torch']:.2f} %, onnxruntime {check['bad2_onnx']:.2f} %; "
            f"{check['seconds_torch']:.2f} s torch, {check['seconds_onnx']:.2f} s onnxruntime")
        lines.append('check passed' if check['passed'] else
                     f'CHECK FAILED (bars: {MAX_MEAN_DIFF_PX} px mean, '
                     f'{MAX_BAD2_DIFF_POINTS} points bad-2); the file was removed')
    return '\n'.join(lines)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Export, check and report; return 0 when done, 1 when the check failed, 2 for bad options."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.threads is not None:
        torch.set_num_threads(args.threads)
    if args.checkpoint is not None and not args.checkpoint.is_file():
        parser.error(f'checkpoint {args.checkpoint} does not exist')
    try:
        report = run_export(args)
    except (ValueError, ImportError) as exc:
        parser.error(str(exc))
    passed = report.get('check', {}).get('passed', True)
    if not passed:
        Path(args.output).unlink(missing_ok=True)
    print(json.dumps(report, indent=2) if args.json else _describe(report))
    return 0 if passed else 1


if __name__ == '__main__':
    sys.exit(main())
