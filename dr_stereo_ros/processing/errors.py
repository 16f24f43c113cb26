"""Reason codes and the error type for inputs the processing core cannot use."""

from __future__ import annotations

from dataclasses import dataclass
import enum


class Reason(str, enum.Enum):
    """Why an input set was rejected or only partly processed (diagnostics keys)."""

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


#: Counter of a set whose processing raised an unexpected exception (not an input
#: problem): the node's diagnostics and the replay report share the name.
PROCESSING_ERROR = 'processing_error'


class InputError(ValueError):
    """
    An input message or set that cannot be processed.

    :param reason: the :class:`Reason` code (what diagnostics count).
    :param message: a human-readable explanation with what to fix.
    """

    def __init__(self, reason: Reason, message: str) -> None:
        """Store the reason code next to the message."""
        super().__init__(message)
        self.reason = Reason(reason)

    def __str__(self) -> str:
        """Return the message prefixed with its reason code."""
        return f'[{self.reason.value}] {self.args[0]}'


@dataclass(frozen=True)
class Issue:
    """
    A problem with an input set that still let part of it be processed.

    :ivar reason: the :class:`Reason` code.
    :ivar message: a human-readable explanation.
    """

    reason: Reason
    message: str

    @classmethod
    def from_error(cls, error: InputError) -> 'Issue':
        """Return the issue describing ``error``."""
        return cls(error.reason, error.args[0])
