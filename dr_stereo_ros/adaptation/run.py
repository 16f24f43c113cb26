"""One adaptation run from frames: split, reference pass, loop with a progress bar."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
import sys
import time
from typing import List, Optional, Sequence, Tuple, Union

from .frames import StereoFrame
from .guard import GuardScore, GuardVerdict, judge, score_frames
from .loop import adapt, AdaptConfig, AdaptResult, BudgetError, Snapshot, state_copy
from .reference import as_scored_by_input, frame_tensors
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

    :ivar model: the network (holding the last weights, not necessarily the best).
    :ivar metadata: the initial checkpoint's metadata.
    :ivar result: the loop's result.
    :ivar trained: names of the frames trained on.
    :ivar held_back: names of the frames the guard scored.
    :ivar reference_seconds: time of the initial network's passes over the frames
        (the tone fit included).
    :ivar tone_fit: the fitted tone correction, when one was fitted (whether or not
        the guard accepted it: see ``result.checks`` at step 0).
    :ivar tone: the tone correction the steps trained with (the fitted one when the
        guard accepted it, else the initial checkpoint's, else None).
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
    """
    Return (trained, held-back) frame indices; the held-back ones spread over the input.

    One frame is both (the guard then scores the frame trained on); otherwise
    ``max(1, round(0.2 * count))`` frames are held back.
    """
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
    Load ``init``, fit a tone correction, compute the outputs on every frame, and adapt.

    The guard scores the start (the initial checkpoint as it runs, with its own tone
    correction if it has one) on the held-back frames. Ctrl-C before the loop, or a
    budget that leaves no room for a step, ends the run with what was accepted so far
    (the tone correction alone, or nothing). When
    ``config.tone_correction`` is on, a tone correction of both views is fitted on the
    training frames and judged first (step 0): the initial weights with it against the
    start, on the corrected pairs of every frame. If accepted, it is the first
    snapshot, and the steps train on corrected pairs and are scored on them; if not,
    the rest of the run is the run without the option.

    :param init: the checkpoint to start from.
    :param frames: the input pairs (one size).
    :param progress: show a tqdm progress bar on stderr.
    :param started: when the time budget started (default: now).
    """
    from tqdm import tqdm  # lazy, as elsewhere

    started = time.monotonic() if started is None else started
    model, metadata = load_checkpoint(init)
    trained, held = split_frames(len(frames))
    t0 = time.monotonic()
    # The start as it runs in deployment: with the initial checkpoint's own tone
    # correction, if it carries one.
    tone = ToneCorrection.from_metadata(metadata)
    prior: List[Tuple[int, GuardVerdict]] = []
    best: Optional[Snapshot] = None
    fit: Optional[ToneFit] = None
    initial: Optional[GuardScore] = None
    names = ([frames[i].name for i in trained], [frames[i].name for i in held])

    def stopped(stop: str) -> AdaptRun:
        """Return the run as it stands before the loop: the tone alone, or nothing."""
        result = AdaptResult(best=best, initial=initial, checks=list(prior), stop=stop)
        return AdaptRun(model, metadata, result, *names, time.monotonic() - t0, fit, tone)

    try:
        guard_tone = tone
        if config.tone_correction:
            fit = fit_tone_correction(model, [frames[i] for i in trained])
            guard_tone = fit.correction
        # The start and the candidate are scored on the same images: the pairs
        # through the fitted correction.
        start = [frame_tensors(model, f, tone, guard_tone) for f in frames]
        initial = score_frames([start[i] for i in held])
        if fit is not None:
            # The correction is judged on every frame, the ones it was fitted on
            # included: 768 monotone levels cannot fit a frame's geometry, and a
            # frame where the start fails is where it matters (docs/adaptation.md).
            candidate = [frame_tensors(model, f, fit.correction, fit.correction)
                         for f in frames]
            verdict = judge(score_frames(start), score_frames(candidate), config.tolerance)
            prior.append((0, verdict))
            if verdict.accepted:
                snapshot = Snapshot(0, state_copy(model), verdict, fit.correction,
                                    held_back_score=score_frames([candidate[i]
                                                                  for i in held]))
                best, tone, start = snapshot, fit.correction, candidate
            else:
                # Refused: the rest of the run is the run without the option, its
                # states scored on the pairs as the start sees them.
                as_input = [as_scored_by_input(t) for t in start]
                initial, start = score_frames([as_input[i] for i in held]), as_input
        start_held = [start[i] for i in held]
        tensors = [start[i] for i in trained]
    except KeyboardInterrupt:
        return stopped('interrupted')
    reference_seconds = time.monotonic() - t0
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

    for step, verdict in prior:
        on_check(step, verdict)
    try:
        result = adapt(model, tensors, start_held, config, on_step=on_step,
                       on_check=on_check, started=started, tone=tone, initial=initial,
                       prior=prior, best=best)
    except BudgetError:
        if best is None:
            raise
        # No step fits what the tone fit left of the budget; the accepted tone stands.
        return stopped('time')
    finally:
        bar.close()
    return AdaptRun(model, metadata, result, *names, reference_seconds, fit, tone)
