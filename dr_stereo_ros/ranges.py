"""Every numeric range of the package's settings, in one table (imports nothing of the package)."""

from __future__ import annotations

import argparse
from dataclasses import dataclass
import math
import numbers
from typing import Callable, Type, Union

Number = Union[int, float]


@dataclass(frozen=True)
class Range:
    """
    An interval of allowed values, inclusive unless ``open_minimum``.

    :ivar name: the setting's name, for messages.
    :ivar maximum: the upper bound (``math.inf``: none).
    :ivar note: what a special value means, appended to errors (e.g. '0 = automatic').
    """

    name: str
    minimum: float
    maximum: float = math.inf
    open_minimum: bool = False
    note: str = ''

    def __contains__(self, value: object) -> bool:
        """Return True when ``value`` is a finite number in the range."""
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            return False
        if not math.isfinite(value):
            return False
        low_ok = value > self.minimum if self.open_minimum else value >= self.minimum
        return low_ok and value <= self.maximum

    def describe(self) -> str:
        """Return the range as text, e.g. '[0.05, 1]', '> 0' or '>= 1'."""
        low = _number(self.minimum)
        if math.isinf(self.maximum):
            return f'> {low}' if self.open_minimum else f'>= {low}'
        return f'{"(" if self.open_minimum else "["}{low}, {_number(self.maximum)}]'

    def check(self, value: Number, name: str = '') -> Number:
        """Return ``value`` if in the range, else ValueError naming ``name`` or :attr:`name`."""
        if value not in self:
            note = f' ({self.note})' if self.note else ''
            msg = f'{name or self.name} must be {self._phrase()}{note}, got {value!r}'
            raise ValueError(msg)
        return value

    def _phrase(self) -> str:
        text = self.describe()
        return text if text.startswith(('>', '<')) else f'in {text}'


def _number(value: float) -> str:
    return f'{value:g}'


def argument(limits: Range, kind: Type = int) -> Callable[[str], Number]:
    """Return an argparse ``type=`` parsing an ``int`` or ``float`` checked against ``limits``."""
    def parse(text: str) -> Number:
        try:
            value = kind(text)
        except ValueError:
            what = 'a whole number' if kind is int else 'a number'
            msg = f'{limits.name} must be {what}, got {text!r}'
            raise argparse.ArgumentTypeError(msg) from None
        try:
            return limits.check(value)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    parse.__name__ = kind.__name__
    return parse


# --- node parameters (and the settings they make) ----------------------------
ITERATIONS = Range('iterations', 0, 64, note="0 = the network's default")
DOWNSCALE = Range('downscale', 0.05, 1.0)
MAX_DISPARITY = Range('max_disparity', 0.0, 8192.0, note='0 = automatic')
MAX_ERROR_RATE = Range('max_error_rate', 0.0, 1.0)
UNCERTAINTY_THRESHOLD = Range('uncertainty_threshold', 0.0, 1.0)
MIN_DEPTH = Range('min_depth', 0.0, 1e4, note='0 = no limit')
MAX_DEPTH = Range('max_depth', 0.0, 1e6, note='0 = no limit')
SYNC_TOLERANCE = Range('approximate_sync_tolerance_seconds', 0.0, 10.0,
                       note='0 = no bound')
QUEUE_SIZE = Range('queue_size', 1, 100)
MAX_MEMORY_MB = Range('max_memory_mb', 0, 1 << 20, note='0 = automatic')

# --- the estimator and its benchmark variants ---------------------------------
GRU_UPDATES = Range('iterations', 1)

# --- command lines -------------------------------------------------------------
THREADS = Range('--threads', 1)
SET_LIMIT = Range('--limit', 1)
WORKERS = Range('--workers', 1)
CHUNK_SETS = Range('--chunk-sets', 1)
PLAYBACK_RATE = Range('--rate', 0.0, open_minimum=True)
WAIT_SECONDS = Range('--wait-for-subscribers', 0.0)
OUTPUT_TIMEOUT_SECONDS = Range('--output-timeout', 0.0, open_minimum=True)
SUBSCRIBER_CHECK_SECONDS = Range('subscriber_check', 0.0)
QOS_DEPTH = Range('qos_depth', 1)
