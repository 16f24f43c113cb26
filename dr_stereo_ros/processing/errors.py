"""Reason codes and the error type for inputs the processing core cannot use."""

from __future__ import annotations

from dataclasses import dataclass
import enum
from typing import FrozenSet


class Reason(str, enum.Enum):
    """Why a set was not (fully) processed; values are ``bad_input.<reason>`` and report keys."""

    UNKNOWN_ENCODING = 'unknown_encoding'
    ENCODING_MISMATCH = 'encoding_mismatch'
    SIZE_MISMATCH = 'size_mismatch'
    DATA_SIZE = 'data_size'
    BAD_STEP = 'bad_step'
    EMPTY_IMAGE = 'empty_image'
    DECODE_FAILED = 'decode_failed'
    NON_FINITE_PIXELS = 'non_finite_pixels'
    CAMERA_INFO_MISSING = 'camera_info_missing'
    FX_ZERO = 'fx_zero'
    ZERO_BASELINE = 'zero_baseline'
    NEGATIVE_BASELINE = 'negative_baseline'
    NOT_RECTIFIED = 'not_rectified'
    INFO_SIZE_MISMATCH = 'info_size_mismatch'
    TIME_JUMP_BACKWARDS = 'time_jump_backwards'
    #: The pair needs more memory than ``max_memory_mb`` at any internal downscale.
    TOO_LARGE_FOR_MEMORY = 'too_large_for_memory'
    #: The set's processing raised an unexpected exception (not an input problem).
    PROCESSING_ERROR = 'processing_error'
    #: An image that never found a partner (replay; the node counts
    #: ``images_unmatched``).
    UNMATCHED_IMAGE = 'unmatched_image'
    #: No output had a subscriber, so the set was not processed (node).
    NO_SUBSCRIBERS = 'no_subscribers'
    #: The set was processed but none of the wanted outputs could be built (e.g. only
    #: depth wanted and no usable calibration).
    NOTHING_TO_PUBLISH = 'nothing_to_publish'


#: The reasons counted under ``bad_input.<reason>`` in the node's diagnostics: bad
#: messages and sets, stamp jumps and unexpected processing errors.
BAD_INPUT_REASONS: FrozenSet[Reason] = frozenset(Reason) - {
    Reason.UNMATCHED_IMAGE, Reason.NO_SUBSCRIBERS, Reason.NOTHING_TO_PUBLISH}
#: Alias of :attr:`Reason.PROCESSING_ERROR` (a ``str``: usable as a counter key).
PROCESSING_ERROR = Reason.PROCESSING_ERROR


class InputError(ValueError):
    """An unusable input: ``reason`` (a :class:`Reason`) and a ``message`` with the fix."""

    def __init__(self, reason: Reason, message: str) -> None:
        super().__init__(message)
        self.reason = Reason(reason)

    def __str__(self) -> str:
        """Return the message prefixed with its reason code."""
        return f'[{self.reason.value}] {self.args[0]}'


@dataclass(frozen=True)
class Issue:
    """A problem that still let part of a set be processed: ``reason`` and ``message``."""

    reason: Reason
    message: str

    @classmethod
    def from_error(cls, error: InputError) -> 'Issue':
        """Return the issue describing ``error``."""
        return cls(error.reason, error.args[0])
