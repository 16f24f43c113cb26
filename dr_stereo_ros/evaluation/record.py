"""The held-out record stored with exported weights: Motorcycle, the model and SGBM."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Dict

from .evaluate import evaluate_pairs
from ..data.motorcycle import load_motorcycle


def motorcycle_record(weights: Path) -> Dict[str, Any]:
    """Return the held-out Motorcycle metrics of checkpoint ``weights`` and of SGBM."""
    from ..inference import StereoEstimator  # lazy: loads torch

    estimator = StereoEstimator(weights, device='cpu', precision='fp32')  # reference path
    summary = evaluate_pairs(estimator, [load_motorcycle()], warmup=False)
    ours, sgbm = summary['model'], summary['sgbm']
    record = {key: ours[key] for key in ('epe', 'bad1', 'bad2', 'bad3', 'density', 'auc',
                                         'oracle_auc', 'random_auc', 'pue')}
    record.update({f'sgbm_{key}': sgbm[key] for key in ('epe', 'bad2', 'bad3', 'density')})
    record['settings'] = (f'{estimator.device} {estimator.precision}, '
                          f'{estimator.iterations} updates, downscale {estimator.downscale:g}')
    record['command'] = 'dr-stereo-eval --pair motorcycle'
    return record
