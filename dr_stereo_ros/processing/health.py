"""The node's health verdict for /diagnostics, from what happened since the last one."""

from __future__ import annotations

from dataclasses import dataclass
import enum
from typing import List, Sequence, Tuple

from ..transport import DOCS_SECTION as TRANSPORT_DOCS

#: Fewer images than this fraction of a camera's CameraInfos means images are lost
#: (a healthy link delivers about as many of each).
MIN_IMAGE_FRACTION = 0.75
#: How many more CameraInfos than images a camera must deliver in the window before
#: its images count as lost: one image may still be in flight at the window's edge.
MIN_MISSING_IMAGES = 2


class Level(enum.IntEnum):
    """``diagnostic_msgs/DiagnosticStatus`` levels."""

    OK = 0
    WARN = 1
    ERROR = 2


@dataclass(frozen=True)
class CameraTraffic:
    """One camera's ``images`` and ``infos`` received over the window, on ``image_topic``."""

    image_topic: str
    images: int
    infos: int

    @property
    def images_lost(self) -> bool:
        """Return True when many more CameraInfos than images arrived (see the thresholds)."""
        return (self.infos - self.images >= MIN_MISSING_IMAGES
                and self.images < MIN_IMAGE_FRACTION * self.infos)


@dataclass(frozen=True)
class HealthSnapshot:
    """
    What the node saw over one diagnostics period (counts over ``window_seconds``).

    :ivar bad_inputs: since the previous verdict; ``processing_errors``, ``processed``.
    :ivar subscribed: some output has a subscriber; ``random_weights``: no trained weights.
    :ivar silent_inputs: inputs silent longer than the window; ``cameras``: traffic.
    """

    random_weights: bool = False
    bad_inputs: int = 0
    processing_errors: int = 0
    processed: int = 0
    subscribed: bool = False
    silent_inputs: Sequence[str] = ()
    window_seconds: float = 5.0
    cameras: Sequence[CameraTraffic] = ()


def assess(snapshot: HealthSnapshot) -> Tuple[Level, List[str]]:
    """
    Return the level and the problems (short phrases) of ``snapshot``.

    ERROR: sets failed and none was processed; WARN: any other problem (docs/node.md).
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
    starved = [c for c in snapshot.cameras if c.images_lost]
    if starved:
        counts = ', '.join(f'{c.images} on {c.image_topic} for {c.infos} CameraInfos'
                           for c in starved)
        problems.append(f'images lost: {counts} in {window}; large messages are probably '
                        "lost in transport (the sender's Fast DDS shared memory is too "
                        f'small): configure the camera driver as {TRANSPORT_DOCS} says')
    silent = [t for t in snapshot.silent_inputs if t not in {c.image_topic for c in starved}]
    if snapshot.subscribed and silent:
        problems.append(f'no messages on {", ".join(silent)} for over {window}')
    if problems and level is Level.OK:
        level = Level.WARN
    return level, problems
