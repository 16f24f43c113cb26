"""One adaptation run from frames: split, reference pass, loop with a progress bar."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
import sys
import time
from typing import Any, Callable, List, Optional, Sequence, Tuple, Union

from .frames import StereoFrame
from .guard import GuardScore, GuardVerdict, judge, score_frames
from .loop import adapt, AdaptConfig, AdaptResult, BudgetError, Snapshot, state_copy
from .reference import as_scored_by_input, frame_tensors, FrameTensors
from .tone import fit_tone_correction, ToneFit
from ..inference.tone_correction import ToneCorrection
from ..model import DRStereo
from ..model.checkpoint import load_checkpoint

#: Share of the frames the guard holds back (at least one).
HELD_BACK_SHARE = 0.2


@dataclass
class AdaptRun:
    """
    A finished (or interrupted) run.

    :ivar model: the network, holding the last weights (not necessarily the best).
    :ivar trained: names of the frames trained on; ``held_back``: those the guard scored.
    :ivar reference_seconds: time of the initial passes over the frames (tone fit included).
    :ivar tone_fit: the fitted tone correction, accepted or not (None: not fitted).
    :ivar tone: the tone correction the steps trained with (None: none).
    """

    model: DRStereo
    metadata: dict
    result: AdaptResult
    trained: List[str]
    held_back: List[str]
    reference_seconds: float
    tone_fit: Optional[ToneFit] = None
    tone: Optional[ToneCorrection] = None

    @property
    def tone_verdict(self) -> Optional[GuardVerdict]:
        """Return the guard's verdict on the fitted tone correction (step 0), or None."""
        checks = self.result.checks
        return checks[0][1] if self.tone_fit is not None and checks and checks[0][0] == 0 \
            else None


def split_frames(count: int) -> Tuple[List[int], List[int]]:
    """Return (trained, held-back) indices, ~20 % held back (1 frame: both); ValueError for 0."""
    if count < 1:
        msg = 'no frames to adapt on'
        raise ValueError(msg)
    if count == 1:
        return [0], [0]
    held = max(1, int(round(HELD_BACK_SHARE * count)))
    step = count / held
    chosen = sorted({min(count - 1, int(step * (k + 0.5))) for k in range(held)})
    return [i for i in range(count) if i not in chosen], chosen


def run_adaptation(init: Union[str, Path], frames: Sequence[StereoFrame],
                   config: AdaptConfig = AdaptConfig(), *, progress: bool = False,
                   started: float = None) -> AdaptRun:
    """
    Load ``init``, fit and judge a tone correction, score the start, and adapt ``frames``.

    Ctrl-C before the loop, or a budget with no room for a step after an accepted
    tone correction, ends the run with what was accepted so far (or nothing).

    :param progress: show a tqdm progress bar on stderr.
    :param started: when the time budget started (default: now).
    :raises BudgetError: when the budget fits no step and nothing was accepted.
    """
    started = time.monotonic() if started is None else started
    model, metadata = load_checkpoint(init)
    trained, held = split_frames(len(frames))
    t0 = time.monotonic()
    # The start as it runs in deployment: with the checkpoint's own tone correction.
    state = _Start(ToneCorrection.from_metadata(metadata))
    names = ([frames[i].name for i in trained], [frames[i].name for i in held])

    def stopped(stop: str) -> AdaptRun:
        """Return the run as it stands before the loop: the tone alone, or nothing."""
        result = AdaptResult(best=state.best, initial=state.initial, checks=list(state.prior),
                             stop=stop)
        return AdaptRun(model, metadata, result, *names, time.monotonic() - t0, state.fit,
                        state.tone)

    try:
        _reference_pass(model, frames, trained, held, config, state)
        start_held = [state.start[i] for i in held]
        tensors = [state.start[i] for i in trained]
    except KeyboardInterrupt:
        return stopped('interrupted')
    reference_seconds = time.monotonic() - t0
    bar, on_step, on_check = _progress_bar(config, progress)
    for step, verdict in state.prior:
        on_check(step, verdict)
    try:
        result = adapt(model, tensors, start_held, config, on_step=on_step,
                       on_check=on_check, started=started, tone=state.tone,
                       initial=state.initial, prior=state.prior, best=state.best)
    except BudgetError:
        if state.best is None:
            raise
        # No step fits what the tone fit left of the budget; the accepted tone stands.
        return stopped('time')
    finally:
        bar.close()
    return AdaptRun(model, metadata, result, *names, reference_seconds, state.fit, state.tone)


@dataclass
class _Start:
    """What a run holds before its loop; :func:`_reference_pass` fills it in."""

    tone: Optional[ToneCorrection]
    prior: List[Tuple[int, GuardVerdict]] = field(default_factory=list)
    best: Optional[Snapshot] = None
    fit: Optional[ToneFit] = None
    initial: Optional[GuardScore] = None
    start: List[FrameTensors] = field(default_factory=list)


def _reference_pass(model: DRStereo, frames: Sequence[StereoFrame], trained: List[int],
                    held: List[int], config: AdaptConfig, state: _Start) -> None:
    """Fit and judge the tone correction (step 0) and score the start, into ``state``."""
    guard_tone = state.tone
    if config.tone_correction:
        state.fit = fit_tone_correction(model, [frames[i] for i in trained])
        guard_tone = state.fit.correction
    # The start and the candidate are scored on the same images.
    start = [frame_tensors(model, f, state.tone, guard_tone) for f in frames]
    state.initial = score_frames([start[i] for i in held])
    fit = state.fit
    if fit is not None:
        candidate = [frame_tensors(model, f, fit.correction, fit.correction)
                     for f in frames]
        verdict = judge(score_frames(start), score_frames(candidate), config.tolerance)
        state.prior.append((0, verdict))
        if verdict.accepted:
            snapshot = Snapshot(0, state_copy(model), verdict, fit.correction,
                                held_back_score=score_frames([candidate[i] for i in held]))
            state.best, state.tone, start = snapshot, fit.correction, candidate
        else:
            # Refused: the states are scored on the pairs as the start sees them.
            as_input = [as_scored_by_input(t) for t in start]
            state.initial, start = score_frames([as_input[i] for i in held]), as_input
    state.start = start


def _progress_bar(config: AdaptConfig, progress: bool
                  ) -> Tuple[Any, Callable[[int, dict], None], Callable[[int, Any], None]]:
    """Return a tqdm bar (hidden unless ``progress``) and the loop's callbacks that feed it."""
    from tqdm import tqdm  # lazy, as elsewhere

    bar = tqdm(total=config.steps, disable=not progress, unit='step', desc='adapt',
               dynamic_ncols=True)

    def on_step(step: int, parts: dict) -> None:
        bar.update(1)
        bar.set_postfix(photo=f'{parts["photometric"]:.4f}',
                        occl=f'{100 * parts["occluded"]:.0f}%')

    def on_check(step: int, verdict) -> None:
        state = 'kept' if verdict.accepted else 'refused'
        what = 'tone correction alone, every frame' if step == 0 else f'step {step}'
        bar.write(f'{what}: guard {state}: photometric '
                  f'{verdict.adapted.photometric:.4f} (start {verdict.initial.photometric:.4f}),'
                  f' left-right inconsistent {100 * verdict.adapted.inconsistent:.2f} % '
                  f'(start {100 * verdict.initial.inconsistent:.2f} %)', file=sys.stderr)

    return bar, on_step, on_check
