"""The node's topic names, relative to its namespace; every user of a topic takes it from here."""

from __future__ import annotations

import enum
from typing import Dict, FrozenSet, Tuple

from .sync import Slot

#: The input topic of each synchroniser slot.
INPUT_TOPICS: Dict[Slot, str] = {
    Slot.LEFT_IMAGE: 'left/image_rect', Slot.RIGHT_IMAGE: 'right/image_rect',
    Slot.LEFT_INFO: 'left/camera_info', Slot.RIGHT_INFO: 'right/camera_info'}
#: The image slots (their topics take :data:`COMPRESSED_SUFFIX` when compressed).
IMAGE_SLOTS: Tuple[Slot, Slot] = (Slot.LEFT_IMAGE, Slot.RIGHT_IMAGE)
#: Each camera's (image, CameraInfo) inputs.
CAMERAS: Tuple[Tuple[Slot, Slot], ...] = ((Slot.LEFT_IMAGE, Slot.LEFT_INFO),
                                          (Slot.RIGHT_IMAGE, Slot.RIGHT_INFO))
#: image_transport's suffix of the compressed image topic.
COMPRESSED_SUFFIX = '/compressed'
#: Where the node publishes its health (absolute, as every ROS node does).
DIAGNOSTICS_TOPIC = '/diagnostics'


class Output(str, enum.Enum):
    """The outputs; values are the node's relative topic names (REP 118 image/info siblings)."""

    DISPARITY = 'disparity'
    UNCERTAINTY = 'uncertainty'
    DEPTH = 'depth/image_rect'
    DEPTH_INFO = 'depth/camera_info'
    DEPTH_FILTERED = 'depth_filtered/image_rect'
    DEPTH_FILTERED_INFO = 'depth_filtered/camera_info'
    POINTS = 'points2'


ALL_OUTPUTS: FrozenSet[Output] = frozenset(Output)


def input_topic(slot: Slot, compressed: bool = False, namespace: str = '') -> str:
    """Return ``slot``'s topic (``compressed``: the compressed one), under ``namespace``."""
    name = INPUT_TOPICS[slot]
    if compressed and slot in IMAGE_SLOTS:
        name += COMPRESSED_SUFFIX
    return f'{namespace.rstrip("/")}/{name}' if namespace else name


def output_topic(namespace: str, name: str) -> str:
    """Return the absolute topic of output ``name`` (e.g. 'depth/image_rect')."""
    return namespace.rstrip('/') + '/' + name
