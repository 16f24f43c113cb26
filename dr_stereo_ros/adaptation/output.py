"""Write the adapted checkpoint atomically, with its provenance and tone correction."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Dict, Mapping, Sequence, Union

import torch

from .inputs import InputSource
from .loop import AdaptConfig
from .run import AdaptRun
from ..inference.export import file_sha256
from ..inference.tone_correction import METADATA_KEY as TONE_KEY
from ..inference.uncertainty_map import METADATA_KEY
from ..model import DRStereo
from ..model.checkpoint import save_checkpoint

PathLike = Union[str, Path]
#: Initial-checkpoint metadata carried into the adapted one (the rest describes the
#: initial network only: its validation numbers, its calibration).
CARRIED = ('training_data', 'synthetic_config', 'steps', 'train_config')


def adapted_metadata(run: AdaptRun, init: PathLike, sources: Sequence[InputSource],
                     config: AdaptConfig) -> Dict[str, Any]:
    """Return the metadata of the adapted checkpoint (inputs, settings, guard numbers)."""
    result = run.result
    best = result.best
    metadata: Dict[str, Any] = {k: run.metadata[k] for k in CARRIED if k in run.metadata}
    metadata['adaptation'] = {
        'tool': 'dr-stereo-adapt',
        'init': {'path': str(init), 'sha256': file_sha256(init)},
        'inputs': [s.to_dict() for s in sources],
        'frames_trained': list(run.trained),
        'frames_held_back': list(run.held_back),
        'settings': config.to_dict(),
        'steps_run': result.steps,
        'step_kept': best.step if best else None,
        'stop': result.stop,
        'seconds': round(result.seconds, 1),
        'seconds_per_step': round(result.seconds_per_step, 3),
        'losses': {k: round(v, 5) for k, v in result.losses.items()},
        'guard': best.verdict.to_dict() if best else None,
        'kept_held_back': best.ranking_score.to_dict() if best else None,
        'checks': [{'step': s, 'frames': 'every' if s == 0 else 'held back', **v.to_dict()}
                   for s, v in result.checks],
    }
    if best is not None and best.tone is not None:
        metadata[TONE_KEY] = best.tone.to_metadata()
    if run.tone_fit is not None:
        metadata['adaptation']['tone_fit'] = {
            'rounds': run.tone_fit.rounds, 'correspondences': run.tone_fit.pixels,
            'largest_change': run.tone_fit.correction.largest_change(),
            'accepted': bool(run.tone_verdict and run.tone_verdict.accepted)}
    if METADATA_KEY in run.metadata:
        metadata['uncertainty_calibration_dropped'] = (
            'the initial checkpoint carried an uncertainty calibration fitted on the '
            'initial network; adaptation changes U, so it was not kept: refit it with '
            'dr-stereo-calibrate')
    return metadata


def write_checkpoint(path: PathLike, model: DRStereo, state: Mapping[str, torch.Tensor],
                     metadata: Mapping[str, Any]) -> Path:
    """Write ``model`` holding ``state`` to ``path`` via a temporary file; return ``path``."""
    path = Path(path)
    model.load_state_dict(dict(state))
    tmp = path.with_name(f'.{path.name}.adapt-{os.getpid()}.tmp')
    try:
        save_checkpoint(tmp, model, metadata=metadata)
        os.replace(tmp, path)
    finally:
        for leftover in (tmp, tmp.with_name(tmp.name + '.tmp')):
            if leftover.exists():
                leftover.unlink()
    return path
