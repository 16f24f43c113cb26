"""Saving and loading DR-Stereo checkpoints (one ``torch.save`` dict), and IGEV-Stereo weights."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Tuple, Union

import torch

from .config import DRStereoConfig, PRESETS
from .dr_stereo import DRStereo, UNCERTAINTY_HEAD
from .network import build_network, StereoNetwork

CHECKPOINT_FORMAT = 'dr_stereo_ros/checkpoint'
CHECKPOINT_VERSION = 1
PathLike = Union[str, Path]


class CheckpointError(ValueError):
    """A checkpoint file is missing, unreadable, of the wrong kind or mismatched."""


@dataclass(frozen=True)
class LoadReport:
    """Keys that did not match when loading a state dict."""

    missing: Tuple[str, ...]
    unexpected: Tuple[str, ...]


def save_checkpoint(path: PathLike, model: StereoNetwork, *,
                    metadata: Optional[Mapping[str, Any]] = None,
                    extra: Optional[Mapping[str, Any]] = None,
                    half_precision: bool = False) -> Path:
    """
    Write ``model`` (config, weights, metadata) to ``path`` atomically; return ``path``.

    ``extra``: training state stored in the same file; ``half_precision``: float16 weights.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload: Dict[str, Any] = {
        'format': CHECKPOINT_FORMAT,
        'version': CHECKPOINT_VERSION,
        'config': model.config.to_dict(),
        'state_dict': {k: _stored(v, half_precision) for k, v in model.state_dict().items()},
        'metadata': dict(metadata or {}),
    }
    if extra:
        payload.update(extra)
    tmp = path.with_name(path.name + '.tmp')
    torch.save(payload, tmp)
    tmp.replace(path)
    return path


def _stored(tensor: torch.Tensor, half: bool) -> torch.Tensor:
    tensor = tensor.detach().cpu()
    return tensor.half() if half and tensor.is_floating_point() else tensor


def read_checkpoint(path: PathLike) -> Dict[str, Any]:
    """Return a checkpoint file's validated payload dict; CheckpointError if it is not one."""
    path = Path(path)
    if not path.is_file():
        msg = f'checkpoint {path} does not exist'
        raise CheckpointError(msg)
    try:
        payload = torch.load(path, map_location='cpu', weights_only=True)
    except Exception as exc:  # torch raises many types for corrupt files
        msg = f'checkpoint {path} is unreadable (truncated or not a torch file): {exc}'
        raise CheckpointError(msg) from exc
    if not isinstance(payload, dict) or payload.get('format') != CHECKPOINT_FORMAT:
        msg = (f'{path} is not a dr_stereo_ros checkpoint (no format tag); an official '
               'IGEV-Stereo file loads with load_igev_checkpoint()')
        raise CheckpointError(msg)
    if payload.get('version') != CHECKPOINT_VERSION:
        msg = f'{path}: unsupported checkpoint version {payload.get("version")!r}'
        raise CheckpointError(msg)
    for key in ('config', 'state_dict'):
        if key not in payload:
            msg = f'{path}: checkpoint has no {key!r} entry'
            raise CheckpointError(msg)
    return payload


def update_metadata(path: PathLike, updates: Mapping[str, Any], *,
                    output: Optional[PathLike] = None) -> Path:
    """
    Merge ``updates`` into a checkpoint's metadata; return the file written.

    :param output: where to write (default: ``path``, replaced atomically).
    :raises CheckpointError: when ``path`` is not a readable checkpoint.
    """
    payload = read_checkpoint(path)
    payload['metadata'] = {**dict(payload.get('metadata') or {}), **dict(updates)}
    target = Path(output) if output is not None else Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(target.name + '.tmp')
    torch.save(payload, tmp)
    tmp.replace(target)
    return target


#: Config fields that do not affect the weights (the update counts and the UDR
#: step): on loading, a requested config's values replace the stored ones.
RUN_SETTINGS = ('train_iters', 'valid_iters', 'udr_step')


def architecture_of(config: DRStereoConfig) -> Dict[str, Any]:
    """Return ``config``'s fields without :data:`RUN_SETTINGS`: what the weights fix."""
    return {k: v for k, v in config.to_dict().items() if k not in RUN_SETTINGS}


def preset_name(config: DRStereoConfig) -> str:
    """Return the preset whose architecture ``config`` has (run settings may differ)."""
    for name in PRESETS:
        if architecture_of(config) == architecture_of(DRStereoConfig.preset(name)):
            return name
    return 'custom'


def load_checkpoint(path: PathLike, *, config: Optional[DRStereoConfig] = None
                    ) -> Tuple[StereoNetwork, Dict[str, Any]]:
    """
    Return ``(model, metadata)`` of the checkpoint at ``path``, in eval mode on the CPU.

    :param config: expected architecture; must equal the stored one except for
        :data:`RUN_SETTINGS`, which it overrides.
    :raises CheckpointError: for a bad file or another architecture.
    """
    payload = read_checkpoint(path)
    try:
        stored = DRStereoConfig.from_dict(payload['config'])
    except (TypeError, ValueError) as exc:
        msg = f'{path}: invalid config in checkpoint: {exc}'
        raise CheckpointError(msg) from exc
    if config is not None:
        arch, stored_arch = architecture_of(config), architecture_of(stored)
        if arch != stored_arch:
            diff = sorted(k for k in arch if arch[k] != stored_arch[k])
            msg = f'{path}: checkpoint architecture differs from the requested config in {diff}'
            raise CheckpointError(msg)
        stored = stored.with_overrides(**{k: getattr(config, k) for k in RUN_SETTINGS})
    model = build_network(stored)
    load_weights_strict(model, payload['state_dict'], str(path))
    model.eval()
    return model, dict(payload.get('metadata', {}))


def load_weights_strict(model: StereoNetwork, state: Mapping[str, torch.Tensor],
                        source: str) -> None:
    """Load ``state`` into ``model``; CheckpointError for missing, unexpected or misshapen keys."""
    own = model.state_dict()
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    shapes = sorted(k for k in set(own) & set(state)
                    if tuple(own[k].shape) != tuple(state[k].shape))
    if missing or unexpected or shapes:
        parts = []
        for label, keys in (('missing', missing), ('unexpected', unexpected),
                            ('shape mismatch', shapes)):
            if keys:
                parts.append(f'{label}: {_preview(keys)}')
        msg = f'{source}: weights do not match the network ({"; ".join(parts)})'
        raise CheckpointError(msg)
    model.load_state_dict(state, strict=True)


def _preview(keys: List[str], limit: int = 5) -> str:
    shown = ', '.join(keys[:limit])
    return f'{shown} (+{len(keys) - limit} more)' if len(keys) > limit else shown


def load_igev_state_dict(model: DRStereo, state: Mapping[str, torch.Tensor]) -> LoadReport:
    """Load IGEV-Stereo weights; CheckpointError unless only UEC's keys are missing."""
    state = {(k[len('module.'):] if k.startswith('module.') else k): v
             for k, v in state.items()}
    own = model.state_dict()
    missing = tuple(sorted(set(own) - set(state)))
    unexpected = tuple(sorted(set(state) - set(own)))
    shapes = sorted(k for k in set(own) & set(state)
                    if tuple(own[k].shape) != tuple(state[k].shape))
    head = tuple(f'{name}.' for name in UNCERTAINTY_HEAD)
    bad_missing = [k for k in missing if not k.startswith(head)]
    if bad_missing or unexpected or shapes:
        msg = ('IGEV-Stereo weights do not fit this network (use DRStereoConfig.paper()): '
               f'missing {_preview(bad_missing)}; unexpected {_preview(list(unexpected))}; '
               f'shape mismatch {_preview(shapes)}')
        raise CheckpointError(msg)
    model.load_state_dict(state, strict=False)
    return LoadReport(missing=missing, unexpected=unexpected)


def load_igev_checkpoint(path: PathLike, config: Optional[DRStereoConfig] = None
                         ) -> Tuple[DRStereo, LoadReport]:
    """Return a ``paper`` DR-Stereo initialised from an IGEV checkpoint and the load report."""
    path = Path(path)
    if not path.is_file():
        msg = f'IGEV-Stereo checkpoint {path} does not exist'
        raise CheckpointError(msg)
    try:
        state = torch.load(path, map_location='cpu', weights_only=True)
    except Exception as exc:
        msg = f'IGEV-Stereo checkpoint {path} is unreadable: {exc}'
        raise CheckpointError(msg) from exc
    if isinstance(state, dict) and 'state_dict' in state and isinstance(
            state['state_dict'], dict):
        state = state['state_dict']
    if not isinstance(state, dict):
        msg = f'{path} does not hold a state dict'
        raise CheckpointError(msg)
    model = DRStereo(config or DRStereoConfig.paper())
    report = load_igev_state_dict(model, state)
    return model, report


def warm_start_state_dict(model: StereoNetwork, state: Mapping[str, torch.Tensor]
                          ) -> LoadReport:
    """Copy the tensors of ``state`` fitting ``model`` by name and shape; none: CheckpointError."""
    own = model.state_dict()
    fits = {k: v for k, v in state.items()
            if k in own and tuple(own[k].shape) == tuple(v.shape)}
    if not fits:
        msg = 'no tensor of the source fits this network: nothing to warm-start from'
        raise CheckpointError(msg)
    model.load_state_dict(fits, strict=False)
    return LoadReport(missing=tuple(sorted(set(own) - set(fits))),
                      unexpected=tuple(sorted(set(state) - set(fits))))
