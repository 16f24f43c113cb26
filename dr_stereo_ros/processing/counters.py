"""Counters, throttles and rate meters for diagnostics (clock passed in, no ROS)."""

from __future__ import annotations

import collections
import math
import threading
from typing import Deque, Dict, Iterable, Optional, Tuple


class ReasonCounter:
    """Count events per reason; throttle their log lines per ``throttle_seconds``. Thread-safe."""

    def __init__(self, reasons: Iterable[str] = (), throttle_seconds: float = 5.0) -> None:
        self._counts: Dict[str, int] = {str(r): 0 for r in reasons}
        self._last_log: Dict[str, float] = {}
        self._suppressed: Dict[str, int] = {}
        self._throttle = float(throttle_seconds)
        self._lock = threading.Lock()

    def record(self, reason: str, now: float) -> Optional[int]:
        """Count ``reason`` at ``now``; return None to suppress its log, else suppressed count."""
        reason = str(reason)
        with self._lock:
            self._counts[reason] = self._counts.get(reason, 0) + 1
            last = self._last_log.get(reason)
            if last is not None and now - last < self._throttle:
                self._suppressed[reason] = self._suppressed.get(reason, 0) + 1
                return None
            self._last_log[reason] = now
            return self._suppressed.pop(reason, 0)

    def counts(self) -> Dict[str, int]:
        """Return a copy of the counts per reason."""
        with self._lock:
            return dict(self._counts)

    def total(self) -> int:
        """Return the sum of all counts."""
        with self._lock:
            return sum(self._counts.values())


class WindowStats:
    """Event rate and value statistics over a sliding ``window_seconds`` window. Thread-safe."""

    def __init__(self, window_seconds: float = 5.0) -> None:
        self._window = float(window_seconds)
        self._events: Deque[Tuple[float, float]] = collections.deque()
        self._start: Optional[float] = None
        self._latest: Optional[float] = None
        self._lock = threading.Lock()
        self.count = 0

    def add(self, now: float, value: float = 0.0) -> None:
        """Record one event at ``now`` (seconds) with an optional ``value``."""
        with self._lock:
            if self._start is None:
                self._start = now
            self._events.append((now, float(value)))
            self._latest = now if self._latest is None else max(self._latest, now)
            self.count += 1
            self._trim(now)

    def _trim(self, now: float) -> None:
        while self._events and self._events[0][0] < now - self._window:
            self._events.popleft()

    def rate(self, now: float) -> float:
        """Return events per second over the window (or since the first event)."""
        with self._lock:
            self._trim(now)
            if self._start is None:
                return 0.0
            span = min(self._window, now - self._start)
            return len(self._events) / span if span > 0 else 0.0

    def count_in_window(self, now: float) -> int:
        """Return how many events the window holds at ``now``."""
        with self._lock:
            self._trim(now)
            return len(self._events)

    def last(self) -> Optional[float]:
        """Return the time of the latest event ever added (None before the first)."""
        with self._lock:
            return self._latest

    def mean(self, now: float) -> float:
        """Return the mean value over the window (NaN without events)."""
        with self._lock:
            self._trim(now)
            if not self._events:
                return math.nan
            return sum(v for _, v in self._events) / len(self._events)

    def maximum(self, now: float) -> float:
        """Return the largest value over the window (NaN without events)."""
        with self._lock:
            self._trim(now)
            return max((v for _, v in self._events), default=math.nan)
