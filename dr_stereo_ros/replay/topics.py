"""Choose the four stereo input topics of a bag: from flags, or from types and names."""

from __future__ import annotations

from dataclasses import dataclass
import os
import re
from typing import Dict, List, Mapping, Optional, Tuple

from .errors import ReplayError
from ..processing.sync import Slot
from ..processing.topics import output_topic  # noqa: F401 (part of this API)

IMAGE_TYPE = 'sensor_msgs/msg/Image'
COMPRESSED_IMAGE_TYPE = 'sensor_msgs/msg/CompressedImage'
CAMERA_INFO_TYPE = 'sensor_msgs/msg/CameraInfo'
IMAGE_TYPES = (IMAGE_TYPE, COMPRESSED_IMAGE_TYPE)

_WORDS = re.compile(r'[/_\-.]+')


@dataclass(frozen=True)
class TopicChoice:
    """Topics given on the command line: ``left_image`` ... ``right_info``; None: find it."""

    left_image: Optional[str] = None
    right_image: Optional[str] = None
    left_info: Optional[str] = None
    right_info: Optional[str] = None


@dataclass(frozen=True)
class StereoTopics:
    """The bag topics of the four inputs, with the image topics' ``left_type``, ``right_type``."""

    left_image: str
    right_image: str
    left_info: str
    right_info: str
    left_type: str = IMAGE_TYPE
    right_type: str = IMAGE_TYPE

    def slots(self) -> Dict[str, Slot]:
        """Return {topic: synchroniser slot}."""
        return {self.left_image: Slot.LEFT_IMAGE, self.right_image: Slot.RIGHT_IMAGE,
                self.left_info: Slot.LEFT_INFO, self.right_info: Slot.RIGHT_INFO}

    def namespace(self) -> str:
        """Return the namespace the image topics share ('/' for none), e.g. '/stereo'."""
        common = os.path.commonprefix([self.left_image, self.right_image])
        parts = common.rsplit('/', 1)[0].strip('/')
        return '/' + parts if parts else '/'

    def as_dict(self) -> Dict[str, str]:
        """Return the topics keyed by input name (for reports)."""
        return {'left_image': self.left_image, 'right_image': self.right_image,
                'left_info': self.left_info, 'right_info': self.right_info}


def side_of(topic: str) -> Optional[str]:
    """Return 'left' or 'right' when exactly one of them is a word of ``topic``."""
    words = set(_WORDS.split(topic.lower()))
    sides = [side for side in ('left', 'right') if side in words]
    return sides[0] if len(sides) == 1 else None


def _listing(available: Mapping[str, Optional[str]]) -> str:
    return ', '.join(f'{t} [{m}]' for t, m in sorted(available.items())) or '(no topics)'


def _check_given(topic: str, allowed: Tuple[str, ...], flag: str,
                 available: Mapping[str, Optional[str]]) -> str:
    if topic not in available:
        msg = f'topic {topic!r} ({flag}) is not in the bag; it has: {_listing(available)}'
        raise ReplayError(msg)
    msgtype = available[topic]
    if msgtype not in allowed:
        msg = (f'topic {topic!r} ({flag}) has message type {msgtype!r}; expected '
               f'{" or ".join(allowed)}')
        raise ReplayError(msg)
    return topic


def _image_score(topic: str, msgtype: str) -> Tuple[int, int]:
    return ('rect' in topic.lower(), msgtype == IMAGE_TYPE)


def _pick(candidates: List[str], score, what: str, flag: str,
          available: Mapping[str, Optional[str]]) -> str:
    if not candidates:
        msg = (f'no {what} topic found (none has the right type and "left"/"right" in its '
               f'name); pass {flag}. The bag has: {_listing(available)}')
        raise ReplayError(msg)
    best = max(score(t) for t in candidates)
    top = sorted(t for t in candidates if score(t) == best)
    if len(top) > 1:
        msg = f'several {what} topics fit: {", ".join(top)}; choose one with {flag}'
        raise ReplayError(msg)
    return top[0]


def find_stereo_topics(available: Mapping[str, Optional[str]],
                       choice: TopicChoice = TopicChoice()) -> StereoTopics:
    """
    Return the stereo topics of ``available`` ({topic: type}), given ``choice`` first.

    :raises ReplayError: for a bad given topic, or one not found or ambiguous.
    """
    for given, allowed, flag in (
            (choice.left_image, IMAGE_TYPES, '--left-topic'),
            (choice.right_image, IMAGE_TYPES, '--right-topic'),
            (choice.left_info, (CAMERA_INFO_TYPE,), '--left-info-topic'),
            (choice.right_info, (CAMERA_INFO_TYPE,), '--right-info-topic')):
        if given is not None:
            _check_given(given, allowed, flag, available)
    images = {}
    for side, given, flag in (('left', choice.left_image, '--left-topic'),
                              ('right', choice.right_image, '--right-topic')):
        if given is not None:
            images[side] = _check_given(given, IMAGE_TYPES, flag, available)
            continue
        candidates = [t for t, m in available.items() if m in IMAGE_TYPES and side_of(t) == side]
        images[side] = _pick(candidates, lambda t: _image_score(t, available[t]),
                             f'{side} image', flag, available)
    infos = {}
    for side, given, flag in (('left', choice.left_info, '--left-info-topic'),
                              ('right', choice.right_info, '--right-info-topic')):
        if given is not None:
            infos[side] = _check_given(given, (CAMERA_INFO_TYPE,), flag, available)
            continue
        candidates = [t for t, m in available.items()
                      if m == CAMERA_INFO_TYPE and side_of(t) == side]
        image = images[side]
        infos[side] = _pick(candidates, lambda t: len(os.path.commonprefix([t, image])),
                            f'{side} camera_info', flag, available)
    topics = [images['left'], images['right'], infos['left'], infos['right']]
    if len(set(topics)) != 4:
        msg = f'the four stereo inputs must be different topics, got {topics}'
        raise ReplayError(msg)
    return StereoTopics(images['left'], images['right'], infos['left'], infos['right'],
                        left_type=str(available[images['left']]),
                        right_type=str(available[images['right']]))
