"""The adaptation loop: random crops, GT-free loss, a time budget and guarded snapshots."""

from __future__ import annotations

from dataclasses import dataclass, field
import time
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np
import torch

from .frames import crop_origin, fit_crop, padded
from .guard import GuardScore, GuardTolerance, GuardVerdict, judge, score_frames
from .losses import adaptation_loss, LossWeights, mirrored, Photometric, Reference
from .parameters import AdaptedParameters, select_parameters
from .reference import FrameTensors, run_both_views
from ..inference.tone_correction import ToneCorrection
from ..model import DRStereo
from ..training.batch_norm_statistics import recompute_batch_norm_statistics


class BudgetError(ValueError):
    """The time or step budget does not allow one step and the final guard check."""


@dataclass(frozen=True)
class AdaptConfig:
    """
    Settings of one adaptation run.

    :ivar steps: most optimiser steps; ``minutes``: wall-clock budget (checks included).
    :ivar crop: (height, width) of the training crops (shrunk to the frames, x32).
    :ivar check_every: steps between guard checks (the end is always checked).
    :ivar refresh_batch_norm: first recompute BatchNorm statistics on the frames (AdaBN).
    :ivar tone_correction: first fit and judge a tone correction of both views.
    :raises BudgetError: for no steps or minutes; ValueError: for a bad lr or check_every.
    """

    steps: int = 150
    minutes: float = 12.0
    crop: Tuple[int, int] = (256, 320)
    lr: float = 5e-6
    parameters: AdaptedParameters = AdaptedParameters.NORM_REFINEMENT
    photometric: Photometric = Photometric.CENSUS
    weights: LossWeights = LossWeights()
    check_every: int = 50
    tolerance: GuardTolerance = GuardTolerance()
    grad_clip: float = 1.0
    seed: int = 0
    refresh_batch_norm: bool = False
    tone_correction: bool = True

    def __post_init__(self) -> None:
        """Refuse settings that cannot run."""
        if self.steps < 1:
            msg = f'steps must be >= 1, got {self.steps}'
            raise BudgetError(msg)
        if not self.minutes > 0:
            msg = f'minutes must be > 0, got {self.minutes}'
            raise BudgetError(msg)
        if self.lr <= 0 or self.check_every < 1:
            msg = 'lr must be > 0 and check_every >= 1'
            raise ValueError(msg)

    def to_dict(self) -> Dict[str, Any]:
        """Return the settings as plain values (for checkpoint metadata)."""
        return {'steps': self.steps, 'minutes': self.minutes, 'crop': list(self.crop),
                'lr': self.lr, 'parameters': self.parameters.value,
                'photometric': self.photometric.value,
                'weights': dict(self.weights.__dict__), 'check_every': self.check_every,
                'tolerance': dict(self.tolerance.__dict__), 'grad_clip': self.grad_clip,
                'seed': self.seed, 'refresh_batch_norm': self.refresh_batch_norm,
                'tone_correction': self.tone_correction}


@dataclass
class Snapshot:
    """
    An accepted state: the network's weights, its guard verdict and its tone correction.

    :ivar step: optimiser steps taken (0: the initial weights with a new tone correction).
    :ivar tone: the tone correction of the state's input (None: none).
    :ivar held_back_score: the held-back score, when ``verdict`` was on other frames.
    """

    step: int
    state: Dict[str, torch.Tensor]
    verdict: GuardVerdict
    tone: Optional[ToneCorrection] = None
    held_back_score: Optional[GuardScore] = None

    @property
    def ranking_score(self) -> GuardScore:
        """Return the state's score on the held-back frames (what a later state must beat)."""
        return self.verdict.adapted if self.held_back_score is None else self.held_back_score


@dataclass
class AdaptResult:
    """
    What a run did.

    :ivar best: the best accepted snapshot, or None; ``initial``: the start's score.
    :ivar checks: (step, verdict) of every guard check.
    :ivar losses: mean loss parts; ``seconds``: loop time; ``seconds_per_step``: mean.
    :ivar stop: why the loop ended ('steps', 'time', 'interrupted').
    """

    steps: int = 0
    best: Optional[Snapshot] = None
    initial: Optional[GuardScore] = None
    checks: List[Tuple[int, GuardVerdict]] = field(default_factory=list)
    losses: Dict[str, float] = field(default_factory=dict)
    seconds: float = 0.0
    seconds_per_step: float = 0.0
    stop: str = 'steps'

    @property
    def interrupted(self) -> bool:
        """Whether Ctrl-C ended the run."""
        return self.stop == 'interrupted'


def state_copy(model: DRStereo) -> Dict[str, torch.Tensor]:
    """Return a detached copy of ``model``'s state dict (a snapshot's weights)."""
    return {k: v.detach().clone() for k, v in model.state_dict().items()}


@torch.no_grad()
def refresh_right_views(model: DRStereo, frames: List[FrameTensors]) -> None:
    """Replace each training frame's right-view disparity by the current network's."""
    model.eval()
    for i, frame in enumerate(frames):
        height, width = frame.left.shape[-2:]
        out = model(padded(mirrored(frame.right)), padded(mirrored(frame.left)))
        right = mirrored(out.disparity[..., :height, :width]).float()
        ref = frame.reference
        frames[i] = FrameTensors(frame.left, frame.right,
                                 Reference(ref.disparity, ref.uncertainty, right),
                                 frame.guard_pair)


def guard_check(model: DRStereo, held_back: Sequence[FrameTensors],
                initial: GuardScore, tolerance: GuardTolerance) -> GuardVerdict:
    """Run ``model`` on the held-back frames and judge it against ``initial``."""
    model.eval()
    scored = [FrameTensors(f.left, f.right, run_both_views(model, f.left, f.right),
                           f.guard_pair) for f in held_back]
    return judge(initial, score_frames(scored), tolerance)


def adapt(model: DRStereo, frames: Sequence[FrameTensors],
          held_back: Sequence[FrameTensors], config: AdaptConfig = AdaptConfig(), *,
          on_step: Optional[Callable[[int, Dict[str, float]], None]] = None,
          on_check: Optional[Callable[[int, GuardVerdict], None]] = None,
          clock: Callable[[], float] = time.monotonic,
          started: Optional[float] = None, tone: Optional[ToneCorrection] = None,
          initial: Optional[GuardScore] = None,
          prior: Sequence[Tuple[int, GuardVerdict]] = (),
          best: Optional[Snapshot] = None) -> AdaptResult:
    """
    Adapt ``model`` in place to ``frames``; it ends holding the last weights.

    :param frames: training frames, ``held_back``: guard frames, with the start's outputs.
    :param on_step: called with (step, loss parts); ``on_check``: with (step, verdict).
    :param clock: monotonic seconds; ``started``: when the budget started (default: now).
    :param tone: the tone correction the pairs went through (recorded in snapshots).
    :param initial: the start's guard score (default: scored from ``held_back``).
    :param prior: guard checks made before the loop; ``best``: a snapshot accepted then.
    :return: the result; ``result.best.state`` holds the chosen weights.
    :raises BudgetError: when the budget cannot fit one step and the final check.
    :raises ValueError: for empty frame lists.
    """
    if not frames or not held_back:
        msg = 'adaptation needs at least one training and one held-back frame'
        raise ValueError(msg)
    started = clock() if started is None else started
    budget = 60.0 * config.minutes
    size = tuple(frames[0].left.shape[-2:])
    crop = fit_crop(config.crop, size)
    frames = list(frames)  # the right views are refreshed at each check
    params = select_parameters(model, config.parameters)
    optimizer = torch.optim.Adam(params, lr=config.lr)
    rng = np.random.default_rng(config.seed)
    result = AdaptResult(initial=initial if initial is not None else score_frames(held_back),
                         best=best, checks=list(prior))
    sums: Dict[str, float] = {}
    check_seconds: Optional[float] = None
    step_seconds: List[float] = []
    _require_time_left(config, clock() - started)
    if config.refresh_batch_norm:
        recompute_batch_norm_statistics(
            model, frames, lambda f: model(padded(f.left), padded(f.right)))
    model.eval()
    try:
        while result.steps < config.steps:
            t0 = clock()
            parts = _train_step(model, frames, rng, size, crop, optimizer, params, config)
            result.steps += 1
            values = {k: float(v.detach()) for k, v in parts.items()}
            for key, value in values.items():
                sums[key] = sums.get(key, 0.0) + value
            step_seconds.append(clock() - t0)
            if on_step is not None:
                on_step(result.steps, values)
            last = result.steps == config.steps
            elapsed = clock() - started
            if check_seconds is None:
                check_seconds = _estimate_check(held_back, frames, crop, step_seconds[0])
                _require_final_check(config, elapsed, step_seconds[0], check_seconds)
            out_of_time = elapsed + np.mean(step_seconds) + check_seconds > budget
            if last or out_of_time or result.steps % config.check_every == 0:
                t_check = clock()
                final = last or out_of_time
                _check(model, frames, held_back, config, result, on_check, refresh=not final,
                       tone=tone)
                check_seconds = max(check_seconds, clock() - t_check)
            if out_of_time and not last:
                result.stop = 'time'
                break
    except KeyboardInterrupt:
        result.stop = 'interrupted'
    result.losses = {k: v / max(result.steps, 1) for k, v in sums.items()}
    result.seconds = clock() - started
    result.seconds_per_step = float(np.mean(step_seconds)) if step_seconds else 0.0
    return result


def _train_step(model: DRStereo, frames: Sequence[FrameTensors], rng: np.random.Generator,
                size: Tuple[int, int], crop: Tuple[int, int],
                optimizer: torch.optim.Optimizer, params: List[torch.nn.Parameter],
                config: AdaptConfig) -> Dict[str, torch.Tensor]:
    """Take one optimiser step on a random crop of a random frame; return the loss parts."""
    frame = frames[int(rng.integers(len(frames)))]
    y, x = crop_origin(rng, size, crop)
    window = frame.crop(y, x, *crop)
    with torch.enable_grad():
        out = model(window.left, window.right)
        parts = adaptation_loss(window.left, window.right, out.disparity,
                                out.uncertainty, window.reference, config.weights,
                                config.photometric)
        optimizer.zero_grad(set_to_none=True)
        parts['total'].backward()
        torch.nn.utils.clip_grad_norm_(params, config.grad_clip)
        optimizer.step()
    return parts


def _require_time_left(config: AdaptConfig, spent: float) -> None:
    """Raise :class:`BudgetError` when ``spent`` seconds already exceed the budget."""
    if spent > 60.0 * config.minutes:
        msg = (f'a budget of {config.minutes:g} min is too small: it was spent before the '
               "first step (reading the input and the initial network's pass)")
        raise BudgetError(msg)


def _require_final_check(config: AdaptConfig, elapsed: float, step: float,
                         check: float) -> None:
    """Raise :class:`BudgetError` unless ``elapsed + check`` seconds fit the budget."""
    if elapsed + check > 60.0 * config.minutes:
        msg = (f'a budget of {config.minutes:g} min is too small: one step took '
               f'{step:.1f} s and the final guard check takes about '
               f'{check:.0f} s more; give at least '
               f'{(elapsed + check) / 60 * 1.2:.1f} min')
        raise BudgetError(msg)


def _estimate_check(held_back: Sequence[FrameTensors], frames: Sequence[FrameTensors],
                    crop: Tuple[int, int], step: float) -> float:
    """Guess a check's time: two passes per held-back frame, one per training frame."""
    pixels = sum(2.0 * f.left.shape[-1] * f.left.shape[-2] for f in held_back)
    pixels += sum(float(f.left.shape[-1] * f.left.shape[-2]) for f in frames)
    # A step is about one forward and two backward passes of a crop (~3 forwards).
    return 2.0 * step / 3.0 * pixels / float(crop[0] * crop[1])


def _check(model: DRStereo, frames: List[FrameTensors], held_back: Sequence[FrameTensors],
           config: AdaptConfig, result: AdaptResult,
           on_check: Optional[Callable[[int, GuardVerdict], None]], *, refresh: bool = True,
           tone: Optional[ToneCorrection] = None) -> None:
    verdict = guard_check(model, held_back, result.initial, config.tolerance)
    if refresh:  # not after the last step: nothing trains on them any more
        refresh_right_views(model, frames)
    result.checks.append((result.steps, verdict))
    if on_check is not None:
        on_check(result.steps, verdict)
    if verdict.accepted and _replaces(result.best, verdict.adapted, config.tolerance):
        result.best = Snapshot(result.steps, state_copy(model), verdict, tone)


def _replaces(best: Optional[Snapshot], adapted: GuardScore,
              tolerance: GuardTolerance) -> bool:
    """Whether ``adapted`` beats ``best``: a step's photometric error, or clearly a tone alone."""
    if best is None:
        return True
    if best.held_back_score is not None:
        return judge(best.held_back_score, adapted, tolerance).accepted
    return adapted.photometric < best.ranking_score.photometric
