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
    """
    Messages one camera delivered over the window.

    :ivar image_topic: its image topic (as named in the messages).
    :ivar images: images received.
    :ivar infos: CameraInfos received.
    """

    image_topic: str
    images: int
    infos: int

    @property
    def images_lost(self) -> bool:
        """
        Return True when CameraInfos arrive but few of the same camera's images do.

        A driver publishes one CameraInfo per image; when at least
        :data:`MIN_MISSING_IMAGES` more infos than images came, and fewer images than
        :data:`MIN_IMAGE_FRACTION` of the infos, the large messages are being lost on
        the way (the small ones get through). A few infos are enough to judge: the
        lost large samples crowd out some small ones too, and on a loaded host as few
        as two of a 2 Hz camera's ten infos may arrive in 5 s.
        """
        return (self.infos - self.images >= MIN_MISSING_IMAGES
                and self.images < MIN_IMAGE_FRACTION * self.infos)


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
    :ivar cameras: images and CameraInfos per camera over that window.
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
    Return the level and the problems (a short phrase each) of ``snapshot``.

    ERROR when sets failed with unexpected errors and none was processed (the node
    publishes nothing); WARN for random weights, bad input, occasional processing
    errors, inputs that went silent while an output has subscribers, and images
    lost in transport (:attr:`CameraTraffic.images_lost`, reported instead of
    their topics being silent). Sets replaced by newer ones (the newest-wins
    worker) are normal and no problem.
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
