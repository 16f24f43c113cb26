"""The node's health verdict for /diagnostics, from what happened since the last one."""

from __future__ import annotations

from dataclasses import dataclass
import enum
from typing import List, Sequence, Tuple


class Level(enum.IntEnum):
    """``diagnostic_msgs/DiagnosticStatus`` levels."""

    OK = 0
    WARN = 1
    ERROR = 2


@dataclass(frozen=True)
class HealthSnapshot:
    """
    What the node saw over one diagnostics period.

    :ivar random_weights: the network runs without trained weights.
    :ivar bad_inputs: input sets rejected or partly processed for bad input since
        the previous verdict.
    :ivar processing_errors: sets whose processing raised an unexpected error, over
        the last ``window_seconds`` (one estimate may take longer than a period).
    :ivar processed: sets processed and published over that window.
    :ivar subscribed: some output has a subscriber (the node is expected to work).
    :ivar silent_inputs: input topics without a message for longer than the window
        (once the node has run that long).
    :ivar window_seconds: that window, for the messages.
    """

    random_weights: bool = False
    bad_inputs: int = 0
    processing_errors: int = 0
    processed: int = 0
    subscribed: bool = False
    silent_inputs: Sequence[str] = ()
    window_seconds: float = 5.0


def assess(snapshot: HealthSnapshot) -> Tuple[Level, List[str]]:
    """
    Return the level and the problems (a short phrase each) of ``snapshot``.

    ERROR when sets failed with unexpected errors and none was processed (the node
    publishes nothing); WARN for random weights, bad input, occasional processing
    errors, and inputs that went silent while an output has subscribers. Sets
    replaced by newer ones (the newest-wins worker) are normal and no problem.
    """
    level, problems = Level.OK, []
    window = f'{snapshot.window_seconds:g} s'
    if snapshot.processing_errors and not snapshot.processed:
        level = Level.ERROR
        problems.append(f'{snapshot.processing_errors} processing errors in {window} '
                        'and no set processed')
    elif snapshot.processing_errors:
        level = Level.WARN
        problems.append(f'{snapshot.processing_errors} processing errors in {window}')
    if snapshot.random_weights:
        problems.append('random weights')
    if snapshot.bad_inputs:
        problems.append(f'{snapshot.bad_inputs} bad inputs')
    if snapshot.subscribed and snapshot.silent_inputs:
        problems.append(f'no messages on {", ".join(snapshot.silent_inputs)} for over '
                        f'{window}')
    if problems and level is Level.OK:
        level = Level.WARN
    return level, problems
