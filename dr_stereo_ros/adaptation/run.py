"""One adaptation run from frames: split, reference pass, loop with a progress bar."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
import sys
import time
from typing import List, Sequence, Tuple, Union

from .frames import StereoFrame
from .loop import adapt, AdaptConfig, AdaptResult
from .reference import frame_tensors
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
    :ivar reference_seconds: time of the initial network's pass over all frames.
    """

    model: DRStereo
    metadata: dict
    result: AdaptResult
    trained: List[str]
    held_back: List[str]
    reference_seconds: float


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
    Load ``init``, compute its outputs on every frame, and adapt it.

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
    tensors = [frame_tensors(model, f) for f in frames]
    reference_seconds = time.monotonic() - t0
    bar = tqdm(total=config.steps, disable=not progress, unit='step', desc='adapt',
               dynamic_ncols=True)

    def on_step(step: int, parts: dict) -> None:
        bar.update(1)
        bar.set_postfix(photo=f'{parts["photometric"]:.4f}',
                        occl=f'{100 * parts["occluded"]:.0f}%')

    def on_check(step: int, verdict) -> None:
        state = 'kept' if verdict.accepted else 'refused'
        bar.write(f'step {step}: guard {state}: photometric '
                  f'{verdict.adapted.photometric:.4f} (start {verdict.initial.photometric:.4f}),'
                  f' left-right inconsistent {100 * verdict.adapted.inconsistent:.2f} % '
                  f'(start {100 * verdict.initial.inconsistent:.2f} %)', file=sys.stderr)

    try:
        result = adapt(model, [tensors[i] for i in trained], [tensors[i] for i in held],
                       config, on_step=on_step, on_check=on_check, started=started)
    finally:
        bar.close()
    return AdaptRun(model, metadata, result, [frames[i].name for i in trained],
                    [frames[i].name for i in held], reference_seconds)
