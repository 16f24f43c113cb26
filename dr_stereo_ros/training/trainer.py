"""
Training loop for DR-Stereo: AdamW + one-cycle, DR loss, bf16 autocast, exact resume.

Step ``s`` reads samples ``s * batch + j``, so a resumed run replays the same data.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
import json
import math
from pathlib import Path
import random
import time
from typing import Any, Callable, Dict, Iterator, List, Optional

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, default_collate, Sampler

from .batch_norm_statistics import recompute_batch_norm_statistics
from .loss import distillation_loss, dr_loss, DRLossConfig
from .parameter_groups import (parameter_groups, set_training_mode, trained_modules,
                               TrainedPart)
from ..data.synthetic.domains import SyntheticDomain, trainable_domains
from ..inference.devices import cpu_has_fast_bf16, cuda_has_native_bf16, resolve_device
from ..inference.memory_format import resolve_channels_last, to_channels_last
from ..model import build_network, DRStereo, DRStereoConfig
from ..model.checkpoint import (architecture_of, load_checkpoint, load_igev_checkpoint,
                                load_weights_strict, read_checkpoint, save_checkpoint,
                                warm_start_state_dict)
from ..model.config import Architecture, FeatureEncoder
from ..sparsification import sparsification_auc
from ..stage_errors import StageErrors, StageScore


#: Precisions a run may ask for (see :func:`training_uses_bf16`).
TRAIN_PRECISIONS = ('auto', 'bf16', 'fp32')


@dataclass(frozen=True)
class TrainConfig:
    """
    Settings of one training run (``None``: the preset's value).

    :ivar crop: (height, width) of training crops, multiples of 32.
    :ivar train_iters: GRU updates in training; ``valid_iters``: at validation and saved.
    :ivar udr_step: UDR magnitude s in 1/4-resolution pixels.
    :ivar precision: 'bf16', 'fp32' or 'auto' (:func:`training_uses_bf16`).
    :ivar validate_every: steps between validations (0: never).
    :ivar bn_batches: batches BatchNorm statistics are averaged over before validating (0: none).
    :ivar encoder_lr_scale: a pretrained encoder's lr as a share of ``lr`` (0: frozen).
    :ivar trained_part: a :class:`~.parameter_groups.TrainedPart` or its name.
    :ivar update_lr_scale: a refinement run's disparity-head and motion-encoder lr as a
        multiple of ``lr``; ``restart_disparity_head``: re-initialise that head (zero
        output) after warm-starting, with ``seed``; ``motion_feature_scale``: multiply
        the warm-started motion encoder's features by this (1: unchanged). The last two
        are for runs that train the IGEV update block (whole or refinement), as is
        ``detach_upsampling_mask``: the GRU's upsampling mask reads its state through
        ``detach()``, so the mask's loss does not train the GRU; ``state_noise``: the
        amplitude (1/4-resolution px) of a smooth random offset added in training to the
        disparity the updates start from, so they see errors the lookup can show.
    :ivar disp_head_leak: the disparity head's negative slope (None: the preset's, 0: ReLU).
    :ivar train_domains: synthetic domains (or names) the training pairs cycle through.
    :ivar teacher: a checkpoint whose inference output each training pair is also
        distilled from (None: ground truth only), ``distill_weight`` times
        :func:`~.loss.distillation_loss` (its uncertainty share ``distill_uncertainty_weight``)
        on every ``distill_every``-th step.
    :raises ValueError: for settings no run can use.
    """

    preset: str = 'lite'
    steps: int = 20000
    batch_size: int = 2
    crop: tuple = (256, 320)
    lr: float = 4e-4
    weight_decay: float = 1e-5
    pct_start: float = 0.03
    train_iters: Optional[int] = None
    valid_iters: Optional[int] = None
    udr_step: Optional[float] = None
    precision: str = 'auto'
    channels_last: Optional[bool] = None
    checkpoint_minutes: float = 5.0
    validate_every: int = 500
    val_samples: int = 16
    val_small_samples: int = 0
    probe_loss_weight: float = 0.0
    bn_batches: int = 50
    seed: int = 0
    num_workers: int = 1
    grad_clip: float = 1.0
    max_disparity: int = 192
    encoder_lr_scale: float = 0.0
    trained_part: TrainedPart = TrainedPart.WHOLE
    update_lr_scale: float = 1.0
    restart_disparity_head: bool = False
    motion_feature_scale: float = 1.0
    detach_upsampling_mask: bool = False
    state_noise: float = 0.0
    train_domains: tuple = (SyntheticDomain.STANDARD,)
    uncertainty_loss_weight: float = 1.0
    uec_image_channels: Optional[int] = None
    disp_head_leak: Optional[float] = None
    teacher: Optional[str] = None
    distill_weight: float = 1.0
    distill_uncertainty_weight: float = 0.5
    distill_every: int = 1

    def __post_init__(self) -> None:
        """Reject settings no run can use; read a part given by name."""
        try:
            object.__setattr__(self, 'trained_part', TrainedPart(self.trained_part))
        except ValueError:
            names = ', '.join(p.value for p in TrainedPart)
            msg = f'trained_part must be one of {names}, got {self.trained_part!r}'
            raise ValueError(msg) from None
        object.__setattr__(self, 'train_domains', trainable_domains(self.train_domains))
        if self.encoder_lr_scale and self.trained_part is not TrainedPart.WHOLE:
            msg = (f'encoder_lr_scale {self.encoder_lr_scale} trains the encoder; a '
                   f'{self.trained_part.value}-only run must leave it at 0')
            raise ValueError(msg)
        self._check_update_block_settings()
        if self.val_samples < 1:
            msg = (f'val_samples must be >= 1 (validate_every=0 turns validation off), '
                   f'got {self.val_samples}')
            raise ValueError(msg)
        for name in ('train_iters', 'valid_iters'):
            if getattr(self, name) is not None and getattr(self, name) < 1:
                msg = f"{name} must be >= 1 (None: the preset's), got {getattr(self, name)}"
                raise ValueError(msg)
        if self.udr_step is not None and self.udr_step < 0:
            msg = f'udr_step must be >= 0 (0 turns UDR off), got {self.udr_step}'
            raise ValueError(msg)
        if not (math.isfinite(self.uncertainty_loss_weight)
                and self.uncertainty_loss_weight > 0):
            msg = ("uncertainty_loss_weight must be a positive number (1: the paper's "
                   f'loss), got {self.uncertainty_loss_weight}')
            raise ValueError(msg)
        if not self.probe_loss_weight >= 0:
            msg = ("probe_loss_weight must be >= 0 (0: the paper's loss), got "
                   f'{self.probe_loss_weight}')
            raise ValueError(msg)
        if self.val_small_samples < 0:
            msg = f'val_small_samples must be >= 0, got {self.val_small_samples}'
            raise ValueError(msg)
        if self.uec_image_channels is not None and self.uec_image_channels < 0:
            msg = ('uec_image_channels must be >= 0 (0: no image cue; None: the '
                   f"preset's), got {self.uec_image_channels}")
            raise ValueError(msg)
        if self.disp_head_leak is not None and not 0.0 <= self.disp_head_leak < 1.0:
            msg = f'disp_head_leak must be in [0, 1) (0: ReLU), got {self.disp_head_leak}'
            raise ValueError(msg)
        if self.bn_batches < 0:
            msg = f'bn_batches must be >= 0 (0 keeps the moving averages), got {self.bn_batches}'
            raise ValueError(msg)
        if not 0.0 <= self.encoder_lr_scale <= 1.0:
            msg = ('encoder_lr_scale must be in [0, 1] (0 keeps a pretrained encoder '
                   f'frozen), got {self.encoder_lr_scale}')
            raise ValueError(msg)
        if (self.encoder_lr_scale
                and self.model_config().feature_encoder is not FeatureEncoder.EFFICIENTNET_LITE0):
            msg = (f'encoder_lr_scale applies to a pretrained encoder; preset '
                   f'{self.preset!r} has none (its encoder trains at lr)')
            raise ValueError(msg)
        if self.precision not in TRAIN_PRECISIONS:
            msg = f'precision must be one of {TRAIN_PRECISIONS}, got {self.precision!r}'
            raise ValueError(msg)
        if not (self.distill_weight >= 0 and self.distill_uncertainty_weight >= 0):
            msg = ('distill_weight and distill_uncertainty_weight must be >= 0, got '
                   f'{self.distill_weight} and {self.distill_uncertainty_weight}')
            raise ValueError(msg)
        if self.distill_every < 1:
            msg = f'distill_every must be >= 1 (1: every step), got {self.distill_every}'
            raise ValueError(msg)
        if (self.model_config().architecture is Architecture.FAST
                and self.trained_part is not TrainedPart.WHOLE):
            msg = (f'the fast network trains as a whole; trained_part '
                   f'{self.trained_part.value!r} names parts of the IGEV network')
            raise ValueError(msg)

    def _check_update_block_settings(self) -> None:
        """Reject update-block settings (rates, surgery, noise) this run cannot use."""
        if self.update_lr_scale != 1.0 and self.trained_part is not TrainedPart.REFINEMENT:
            msg = ('update_lr_scale is for refinement runs (trained_part refinement), '
                   f'not {self.trained_part.value}')
            raise ValueError(msg)
        surgery = (self.restart_disparity_head or self.motion_feature_scale != 1.0
                   or self.detach_upsampling_mask or self.state_noise != 0.0)
        if surgery and (self.trained_part is TrainedPart.UNCERTAINTY
                        or self.model_config().architecture is Architecture.FAST):
            msg = ('restart_disparity_head, motion_feature_scale, detach_upsampling_mask and '
                   'state_noise change how the IGEV update block trains, and this run does '
                   'not train it')
            raise ValueError(msg)
        for name, allowed, rule in (
                ('state_noise', self.state_noise >= 0, '>= 0 (0: none)'),
                ('motion_feature_scale', self.motion_feature_scale > 0, '> 0'),
                ('update_lr_scale', self.update_lr_scale > 0, '> 0 (1: the same rate)')):
            if not allowed:
                raise ValueError(f'{name} must be {rule}, got {getattr(self, name)}')

    def model_config(self) -> DRStereoConfig:
        """Return the network configuration this run trains."""
        cfg = DRStereoConfig.preset(self.preset).with_overrides(max_disp=self.max_disparity)
        if self.train_iters is not None:
            cfg = cfg.with_overrides(train_iters=self.train_iters)
        if self.valid_iters is not None:
            cfg = cfg.with_overrides(valid_iters=self.valid_iters)
        if self.udr_step is not None:
            cfg = cfg.with_overrides(udr_step=self.udr_step)
        if self.uec_image_channels is not None:
            cfg = cfg.with_overrides(uec_image_channels=self.uec_image_channels)
        if self.disp_head_leak is not None:
            cfg = cfg.with_overrides(disp_head_leak=self.disp_head_leak)
        return cfg


#: Settings that do not change what the run computes (beyond rounding, for the memory
#: layout and the precision): they may differ on resume. The validation settings only
#: change which step ``best.pt`` keeps (and, for ``bn_batches``, the BatchNorm
#: statistics it is evaluated and saved with, which training-mode steps never read;
#: for ``valid_iters``, the update count saved with it).
_RESUMABLE_CHANGES = frozenset({'num_workers', 'checkpoint_minutes', 'validate_every',
                                'val_samples', 'val_small_samples', 'channels_last',
                                'bn_batches',
                                'precision', 'valid_iters'})


def training_uses_bf16(precision: str, device: torch.device) -> bool:
    """
    Return True when a run of ``precision`` trains under bf16 autocast on ``device``.

    'bf16': on the CPU and on CUDA with native bf16; 'auto': only where bf16 is fast
    (CUDA with native bf16, a CPU with bf16 matrix units); 'fp32': never.

    :raises ValueError: for a precision other than :data:`TRAIN_PRECISIONS`.
    """
    if precision not in TRAIN_PRECISIONS:
        msg = f'precision must be one of {TRAIN_PRECISIONS}, got {precision!r}'
        raise ValueError(msg)
    if precision == 'fp32':
        return False
    if device.type == 'cuda':
        return cuda_has_native_bf16(device)
    return precision == 'bf16' or cpu_has_fast_bf16()


class _StepSampler(Sampler):
    """Indices ``start, start+1, ...`` (each step consumes ``batch_size`` of them)."""

    def __init__(self, start: int, stop: int) -> None:
        self.start, self.stop = start, stop

    def __iter__(self) -> Iterator[int]:
        return iter(range(self.start, self.stop))

    def __len__(self) -> int:
        return self.stop - self.start


@dataclass
class TrainState:
    """Mutable state of a run: step count and the history of logged metrics."""

    step: int = 0
    best_val: float = math.inf
    history: List[Dict[str, float]] = field(default_factory=list)


class Trainer:
    """
    Train a DR-Stereo network on a deterministic stereo dataset.

    :param run_dir: holds ``last.pt``, ``best.pt``, ``train.log`` and ``metrics.jsonl``.
    :param train_set: item ``i`` is a dict of 'left', 'right' (3, H, W) in [0, 255],
        'disparity' and 'valid' (1, H, W); ``val_set``, ``small_val_set`` the same.
    :param device: 'auto' (CUDA when available), 'cpu', 'cuda' or 'cuda:N'.
    """

    def __init__(self, config: TrainConfig, run_dir: Path, train_set: Dataset,
                 val_set: Optional[Dataset] = None,
                 metadata: Optional[Dict[str, Any]] = None, *, device: str = 'cpu',
                 small_val_set: Optional[Dataset] = None) -> None:
        """Create model, optimiser and schedule; nothing is loaded yet."""
        self.config = config
        self.run_dir = Path(run_dir)
        self.train_set = train_set
        self.val_set = val_set
        self.small_val_set = small_val_set
        self.metadata = dict(metadata or {})
        self.device = resolve_device(device)
        self.autocast_bf16 = training_uses_bf16(config.precision, self.device)
        _seed_everything(config.seed)
        self.model = build_network(config.model_config()).to(self.device)
        if config.detach_upsampling_mask:
            self.model.update_block.detach_mask_state = True
        self.model.state_noise = config.state_noise
        self.channels_last = resolve_channels_last(config.channels_last, self.device)
        if self.channels_last:
            to_channels_last(self.model)
        self.loss_config = DRLossConfig(max_disparity=float(config.max_disparity),
                                        uncertainty_weight=config.uncertainty_loss_weight,
                                        probe_weight=config.probe_loss_weight)
        self.teacher = None
        if config.teacher is not None:
            self.teacher, _ = load_checkpoint(config.teacher)
            self.teacher.requires_grad_(False)
            self.teacher.to(self.device).eval()
            if self.channels_last:
                to_channels_last(self.teacher)
        groups = parameter_groups(self.model, config.lr, config.encoder_lr_scale,
                                  config.trained_part, config.update_lr_scale)
        self.optimizer = torch.optim.AdamW(groups, lr=config.lr,
                                           weight_decay=config.weight_decay, eps=1e-8)
        self.scheduler = torch.optim.lr_scheduler.OneCycleLR(
            self.optimizer, [g['lr'] for g in groups], total_steps=config.steps + 100,
            pct_start=config.pct_start, cycle_momentum=False, anneal_strategy='linear')
        self.state = TrainState()

    # ----------------------------------------------------------------- resume / init
    @property
    def last_path(self) -> Path:
        """Return the path of the resumable checkpoint."""
        return self.run_dir / 'last.pt'

    def init_from_igev(self, path: Path) -> None:
        """Initialise the IGEV part from an official IGEV-Stereo checkpoint."""
        source, report = load_igev_checkpoint(path, self.model.config)
        self.model.load_state_dict(source.state_dict())
        self._log(f'initialised from IGEV-Stereo {path}; missing (UEC) '
                  f'{len(report.missing)} keys')

    def init_from_checkpoint(self, path: Path, adapter_batches: int = 16) -> None:
        """
        Warm-start the weights from a dr_stereo_ros checkpoint.

        Another architecture gives the tensors that keep name and shape; a swap to the
        EfficientNet-Lite0 encoder fits its adapters over ``adapter_batches`` batches.
        """
        source, meta = load_checkpoint(path)
        record: Dict[str, Any] = {'path': str(path), 'steps': meta.get('steps')}
        lite = FeatureEncoder.EFFICIENTNET_LITE0
        if architecture_of(source.config) == architecture_of(self.model.config):
            self.model.load_state_dict(source.state_dict())
            self._log(f'initialised from {path} (its steps: {meta.get("steps")})')
        else:
            own = self.model.state_dict()
            report = warm_start_state_dict(self.model, source.state_dict())
            record['kept_tensors'] = len(own) - len(report.missing)
            record['new_tensors'] = len(report.missing)
            self._log(f'warm-started from {path} (its steps: {meta.get("steps")}): '
                      f'{len(own) - len(report.missing)} of {len(own)} tensors copied, '
                      f'{len(report.unexpected)} of the source unused')
            if (self.model.config.feature_encoder is lite
                    and source.config.feature_encoder is not lite):
                self.init_pretrained_encoder()
                fit = self._fit_adapters(source, adapter_batches)
                record['adapter_r_squared'] = [round(r, 4) for r in fit.r_squared]
                self._log(f'encoder adapters fitted by least squares over {fit.images} '
                          'training images; R^2 per level (1/4..1/32) '
                          f'{", ".join(f"{r:.3f}" for r in fit.r_squared)}')
        if self.config.restart_disparity_head:
            self.model.update_block.disp_head.restart(self.config.seed)
            record['disparity_head'] = f'restarted (seed {self.config.seed}, zero output)'
            self._log('disparity head re-initialised: live ReLUs, zero output')
        if self.config.motion_feature_scale != 1.0:
            self.model.update_block.encoder.rescale_output(self.config.motion_feature_scale)
            record['motion_feature_scale'] = self.config.motion_feature_scale
            self._log(f'motion features scaled by {self.config.motion_feature_scale:g}')
        self.metadata['initialised_from'] = record

    def init_pretrained_encoder(self) -> None:
        """Load a pretrained encoder's ImageNet weights (a no-op for one trained from scratch)."""
        if self.model.config.feature_encoder is FeatureEncoder.EFFICIENTNET_LITE0:
            self.model.feature.load_imagenet_encoder()
            scale = self.config.encoder_lr_scale
            how = f'fine-tuned at {scale:g} x lr' if scale else 'frozen'
            self._log(f'feature encoder: ImageNet EfficientNet-Lite0, {how}')

    def _fit_adapters(self, source: DRStereo, batches: int):
        from .encoder_transfer import fit_encoder_adapters
        size = self.config.batch_size
        count = max(1, min(batches, len(self.train_set) // size))
        images = (torch.cat([self.train_set[k * size + j][side][None]
                             for j in range(size) for side in ('left', 'right')])
                  for k in range(count))
        scaled = (2.0 * (batch / 255.0) - 1.0 for batch in images)
        target = self.model.feature
        device = next(target.parameters()).device
        try:
            return fit_encoder_adapters(target.cpu(), source.feature, scaled)
        finally:
            target.to(device)

    def resume(self) -> bool:
        """Load ``last.pt`` if present, return whether it was; ValueError for other settings."""
        if not self.last_path.is_file():
            return False
        payload = read_checkpoint(self.last_path)
        training = payload.get('training')
        if not training:
            msg = f'{self.last_path} has no training state; cannot resume'
            raise ValueError(msg)
        # A setting added since the run was written takes its default there.
        stored = {**_config_dict(TrainConfig()), **training['config']}
        current = _config_dict(self.config)
        differ = sorted(key for key in set(stored) | set(current)
                        if key not in _RESUMABLE_CHANGES and stored.get(key) != current.get(key))
        if differ:
            changes = ', '.join(f'{k} {stored.get(k)!r} -> {current.get(k)!r}' for k in differ)
            msg = (f'{self.last_path} was written by a run with different settings '
                   f'({changes}); use another --run-dir or the same settings')
            raise ValueError(msg)
        load_weights_strict(self.model, payload['state_dict'], str(self.last_path))
        self.optimizer.load_state_dict(training['optimizer'])
        self.scheduler.load_state_dict(training['scheduler'])
        self.state = TrainState(step=training['step'], best_val=training['best_val'],
                                history=list(training.get('history', [])))
        torch.set_rng_state(training['torch_rng'])
        if self.device.type == 'cuda' and training.get('cuda_rng') is not None:
            torch.cuda.set_rng_state(training['cuda_rng'], self.device)
        random.setstate(_tuple_state(training['python_rng']))
        np.random.set_state(_numpy_state(training['numpy_rng']))
        self._log(f'resumed {self.last_path} at step {self.state.step}')
        dropped = self._drop_metrics_after(self.state.step)
        if dropped:
            self._log(f'dropped {dropped} metrics rows logged after step {self.state.step} '
                      'by the interrupted run (this run logs those steps again)')
        stored_samples = stored.get('val_samples', self.config.val_samples)
        stored_bn = stored.get('bn_batches', 0)  # runs before it kept moving averages
        stored_iters = stored.get('valid_iters')
        stored_small = stored.get('val_small_samples', 0)
        if (stored_samples != self.config.val_samples or stored_bn != self.config.bn_batches
                or stored_iters != self.config.valid_iters
                or stored_small != self.config.val_small_samples):
            # Scores on another validation set, with other BatchNorm statistics or
            # another update count do not compare: best.pt restarts.
            self.state.best_val = math.inf
            self._log(f'validation changed ({stored_samples} -> {self.config.val_samples} '
                      f'pairs, {stored_small} -> {self.config.val_small_samples} '
                      f'small-disparity pairs, BatchNorm statistics over {stored_bn} -> '
                      f'{self.config.bn_batches} batches, {stored_iters} -> '
                      f'{self.config.valid_iters} updates): the best score restarts')
        return True

    def save(self) -> Path:
        """Write the resumable checkpoint ``last.pt``."""
        np_state = np.random.get_state()
        training = {
            'config': _config_dict(self.config),
            'step': self.state.step,
            'best_val': self.state.best_val,
            'history': self.state.history[-200:],
            'optimizer': self.optimizer.state_dict(),
            'scheduler': self.scheduler.state_dict(),
            'torch_rng': torch.get_rng_state(),
            'cuda_rng': (torch.cuda.get_rng_state(self.device)
                         if self.device.type == 'cuda' else None),
            'python_rng': _listify(random.getstate()),
            'numpy_rng': [np_state[0], torch.from_numpy(np_state[1].astype(np.int64)),
                          int(np_state[2]), int(np_state[3]), float(np_state[4])],
        }
        return save_checkpoint(self.last_path, self.model, metadata=self._metadata(),
                               extra={'training': training})

    # ------------------------------------------------------------------------ train
    def train(self, *, max_steps: Optional[int] = None, max_minutes: Optional[float] = None,
              progress: bool = True,
              on_step: Optional[Callable[[int, Dict[str, float]], None]] = None
              ) -> TrainState:
        """Train to ``config.steps``, ``max_steps`` more or ``max_minutes``; checkpoints as set."""
        cfg = self.config
        target = cfg.steps
        if max_steps is not None:
            target = min(cfg.steps, self.state.step + max_steps)
        if self.state.step >= target:
            return self.state
        arithmetic = 'bf16 autocast' if self.autocast_bf16 else 'fp32'
        self._log(f'training steps {self.state.step + 1}-{target} on {self.device} '
                  f'({arithmetic}, precision {cfg.precision!r})')
        loader = DataLoader(
            self.train_set, batch_size=cfg.batch_size, num_workers=cfg.num_workers,
            sampler=_StepSampler(self.state.step * cfg.batch_size, target * cfg.batch_size),
            drop_last=True, persistent_workers=False,
            pin_memory=self.device.type == 'cuda')
        bar = _progress(self.state.step, target, progress)
        started = last_ckpt = time.monotonic()
        set_training_mode(self.model, cfg.trained_part)
        for batch in loader:
            metrics = self._step(batch)
            self.state.step += 1
            bar.update(1)
            bar.set_postfix(loss=f'{metrics["total"]:.3f}', epe=f'{metrics["epe"]:.2f}')
            if self.state.step % 10 == 0 or self.state.step == target:
                self._record(metrics)
            if on_step is not None:
                on_step(self.state.step, metrics)
            if cfg.validate_every and self.val_set is not None and \
                    self.state.step % cfg.validate_every == 0:
                self.validate()
            now = time.monotonic()
            if now - last_ckpt > 60.0 * cfg.checkpoint_minutes:
                self.save()
                last_ckpt = now
            if max_minutes is not None and now - started > 60.0 * max_minutes:
                break
        bar.close()
        self.save()
        return self.state

    def _forward(self, batch: Dict[str, torch.Tensor], model: Optional[torch.nn.Module] = None):
        """Run ``model`` (default: the trained one) on a batch's 'left' and 'right'."""
        left, right = (batch[key].to(self.device, non_blocking=True)
                       for key in ('left', 'right'))
        with torch.autocast(self.device.type, dtype=torch.bfloat16,
                            enabled=self.autocast_bf16):
            return (self.model if model is None else model)(left, right)

    def recompute_batch_norm(self, batches: Optional[int] = None) -> int:
        """Recompute BatchNorm statistics over ``batches`` (None: config); return the count."""
        size = self.config.batch_size
        count = min(self.config.bn_batches if batches is None else batches,
                    len(self.train_set) // size)
        if count < 1:
            self._log('BatchNorm statistics kept: the training set holds no full batch')
            return 0
        items = (default_collate([self.train_set[k * size + j] for j in range(size)])
                 for k in range(count))
        was_training = self.model.training
        part = self.config.trained_part
        set_training_mode(self.model, part)  # a frozen part keeps its statistics
        try:
            return recompute_batch_norm_statistics(trained_modules(self.model, part), items,
                                                   self._forward)
        finally:
            if was_training:
                set_training_mode(self.model, part)
            else:
                self.model.eval()

    def _step(self, batch: Dict[str, torch.Tensor]) -> Dict[str, float]:
        cfg = self.config
        gt, valid = (batch[key].to(self.device, non_blocking=True)
                     for key in ('disparity', 'valid'))
        output = self._forward(batch)
        losses = dr_loss(output, gt, valid, self.loss_config)
        if self.teacher is not None and self.state.step % cfg.distill_every == 0:
            with torch.no_grad():
                taught = self._forward(batch, self.teacher)
            parts = distillation_loss(output, taught, max_disparity=float(cfg.max_disparity),
                                      uncertainty_weight=cfg.distill_uncertainty_weight)
            losses.update(parts)
            losses['total'] = losses['total'] + cfg.distill_weight * parts['distill']
        self.optimizer.zero_grad(set_to_none=True)
        losses['total'].backward()
        torch.nn.utils.clip_grad_norm_(self.model.parameters(), cfg.grad_clip)
        self.optimizer.step()
        self.scheduler.step()
        out = {k: float(v.detach()) for k, v in losses.items()}
        out['lr'] = float(self.scheduler.get_last_lr()[0])
        return out

    @property
    def selection_metric(self) -> str:
        """
        Return the validation key ``best.pt`` is kept by (lower is better).

        'val_bad2' (whole network), 'val_bad1' (refinement) or 'val_auc' (uncertainty head).
        """
        part = self.config.trained_part
        if part is TrainedPart.UNCERTAINTY:
            return 'val_auc'
        return 'val_bad1' if part is TrainedPart.REFINEMENT else 'val_bad2'

    @torch.no_grad()
    def validate(self) -> Dict[str, float]:
        """
        Score every stage on the validation pairs; keep ``best.pt`` by :attr:`selection_metric`.

        :return: ``val_epe``, ``val_bad1``, ``val_bad2``, ``val_median``, ``val_auc``,
            ``val_bad1_it{k}``, ``val_init_*``/``val_udr_*`` and ``val_small_*`` metrics.
        """
        if self.val_set is None:
            return {}
        if self.config.bn_batches:
            self.recompute_batch_norm()
        self.model.eval()
        every, small = StageErrors(), StageErrors()
        aucs: List[float] = []
        sets = [(self.val_set, self.config.val_samples, None)]
        if self.small_val_set is not None and self.config.val_small_samples:
            sets.append((self.small_val_set, self.config.val_small_samples, small))
        for dataset, count, own in sets:
            for i in range(min(count, len(dataset))):
                item = {key: value.to(self.device) for key, value in dataset[i].items()
                        if isinstance(value, torch.Tensor)}
                out = self.model(item['left'][None], item['right'][None], stages=True)
                gt = item['disparity'][0].cpu().numpy()
                mask = (item['valid'][0].bool().cpu().numpy()
                        & (gt < self.config.max_disparity))
                stages = {k: v[0, 0].float().cpu().numpy() for k, v in out.stages().items()}
                for scores in (every, own) if own is not None else (every,):
                    scores.add(stages, gt, mask)
                if mask.any():
                    err = np.abs(stages[next(reversed(stages))] - gt)[mask]
                    aucs.append(sparsification_auc(
                        err > 2.0, out.uncertainty[0, 0].float().cpu().numpy()[mask]))
        set_training_mode(self.model, self.config.trained_part)
        result = _validation_result(every.scores(), 'val_')
        if len(sets) > 1:
            result.update(_validation_result(small.scores(), 'val_small_'))
        result['val_auc'] = float(np.mean(aucs)) if aucs else math.nan
        self._record(result)
        score = result[self.selection_metric]
        if score < self.state.best_val:
            self.state.best_val = score
            save_checkpoint(self.run_dir / 'best.pt', self.model,
                            metadata=self._metadata(result))
        updates = ' '.join(f'{k.rsplit("it", 1)[1]}:{100 * v:.2f}' for k, v in result.items()
                           if k.startswith('val_bad1_it'))
        self._log(f'step {self.state.step}: val EPE {result["val_epe"]:.3f} '
                  f'bad-1 {100 * result["val_bad1"]:.2f}% '
                  f'bad-2 {100 * result["val_bad2"]:.2f}% median {result["val_median"]:+.3f} '
                  f'(init {result["val_init_median"]:+.3f}, UDR '
                  f'{result["val_udr_median"]:+.3f}); bad-1 by updates {updates}; '
                  f'uncertainty AUC {result["val_auc"]:.4f}')
        return result

    # ---------------------------------------------------------------------- logging
    def _metadata(self, extra: Optional[Dict[str, float]] = None) -> Dict[str, Any]:
        meta = dict(self.metadata)
        meta.update({'steps': self.state.step, 'train_config': _config_dict(self.config),
                     'channels_last': self.channels_last})
        if extra:
            meta['validation'] = extra
        return meta

    def _record(self, metrics: Dict[str, float]) -> None:
        row = {'step': self.state.step, 'time': time.time(), **metrics}
        self.state.history.append(row)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        with open(self.run_dir / 'metrics.jsonl', 'a', encoding='utf-8') as fh:
            fh.write(json.dumps(row) + '\n')

    def _drop_metrics_after(self, step: int) -> int:
        """Remove ``metrics.jsonl`` rows past ``step``; return how many were removed."""
        path = self.run_dir / 'metrics.jsonl'
        if not path.is_file():
            return 0
        kept, dropped = [], 0
        for line in path.read_text(encoding='utf-8').splitlines():
            try:
                row_step = json.loads(line).get('step', 0)
            except (json.JSONDecodeError, AttributeError):
                row_step = math.inf  # a line cut short when the run was killed
            if row_step > step:
                dropped += 1
            else:
                kept.append(line + '\n')
        if dropped:
            partial = path.with_name(path.name + '.partial')
            partial.write_text(''.join(kept), encoding='utf-8')
            partial.replace(path)
        return dropped

    def _log(self, line: str) -> None:
        self.run_dir.mkdir(parents=True, exist_ok=True)
        stamp = time.strftime('%Y-%m-%d %H:%M:%S')
        with open(self.run_dir / 'train.log', 'a', encoding='utf-8') as fh:
            fh.write(f'{stamp} {line}\n')


def _progress(start: int, total: int, enabled: bool):
    from tqdm import tqdm
    return tqdm(total=total, initial=start, disable=not enabled, unit='step',
                dynamic_ncols=True, desc='train')


def _validation_result(scores: Dict[str, StageScore], prefix: str) -> Dict[str, float]:
    """Flatten per-stage scores into ``metrics.jsonl`` keys (see :meth:`Trainer.validate`)."""
    final = scores[next(reversed(scores))]
    out = {f'{prefix}epe': final.epe, f'{prefix}bad1': final.bad1,
           f'{prefix}bad2': final.bad2, f'{prefix}median': final.median_error}
    for name in ('init', 'udr'):
        if name in scores:
            out[f'{prefix}{name}_median'] = scores[name].median_error
            out[f'{prefix}{name}_bad1'] = scores[name].bad1
    for name, score in scores.items():
        if name.startswith('update '):
            out[f'{prefix}bad1_it{name.split()[1]}'] = score.bad1
    return out


def _config_dict(config: TrainConfig) -> Dict[str, Any]:
    data = asdict(config)
    data['crop'] = list(config.crop)
    data['trained_part'] = config.trained_part.value  # checkpoints hold plain types
    data['train_domains'] = [domain.value for domain in config.train_domains]
    return data


def _seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def _listify(value: Any) -> Any:
    if isinstance(value, tuple):
        return [_listify(v) for v in value]
    return value


def _tuple_state(value: Any) -> Any:
    if isinstance(value, list):
        return tuple(_tuple_state(v) for v in value)
    return value


def _numpy_state(value: List[Any]) -> tuple:
    return (value[0], value[1].numpy().astype(np.uint32), value[2], value[3], value[4])
