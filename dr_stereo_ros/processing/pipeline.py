"""The per-set pipeline shared by node, replay and benchmark, and the counters of its outcomes."""

from __future__ import annotations

import collections
from dataclasses import dataclass, field
import math
import threading
import time
from types import MappingProxyType
from typing import (Any, Callable, Deque, Dict, FrozenSet, Iterable, List, Mapping,
                    Optional, Tuple)

from .errors import BAD_INPUT_REASONS, InputError, Issue, Reason
from .health import CameraTraffic, HealthSnapshot
from .messages import build_output_messages, MessageClasses
from .processor import ProcessingResult, StereoProcessor
from .sync import Slot, SyncedSet, SyncStats
from .topics import ALL_OUTPUTS, CAMERAS, INPUT_TOPICS, Output

#: Seconds the rates, latencies and the health verdict look back.
STATS_WINDOW_SECONDS = 5.0
#: At most one log line per reason per this period.
LOG_THROTTLE_SECONDS = 5.0

_EMPTY: Mapping[Output, Any] = MappingProxyType({})


@dataclass(frozen=True)
class SetOutcome:
    """
    What became of one synchronised set (``stamp_ns``: its left image's).

    :ivar messages: {output: message} to publish; empty when skipped.
    :ivar result: the arrays behind ``messages`` (None when processing failed).
    :ivar skip: the :class:`~.errors.Reason` nothing is published, or None.
    :ivar issues: non-fatal problems; ``detail``: what went wrong, for a log line.
    :ivar timings: ms: 'decode', 'network', 'depth', 'messages', 'total'.
    :ivar error: the exception of a PROCESSING_ERROR skip, else None.
    """

    stamp_ns: int
    messages: Mapping[Output, Any] = field(default_factory=lambda: _EMPTY)
    result: Optional[ProcessingResult] = None
    skip: Optional[Reason] = None
    detail: str = ''
    issues: Tuple[Issue, ...] = ()
    timings: Mapping[str, float] = field(default_factory=lambda: MappingProxyType({}))
    error: Optional[BaseException] = None

    @property
    def published(self) -> bool:
        """Return True when the set produced messages."""
        return self.skip is None

    @property
    def network_ms(self) -> float:
        """Return the network's time on this set (0 when it did not run)."""
        return float(self.timings.get('network', 0.0))


class SetPipeline:
    """Turn sets into messages of ``classes`` (thread-safe as ``processor`` is)."""

    def __init__(self, processor: StereoProcessor, classes: MessageClasses) -> None:
        self.processor = processor
        self.classes = classes

    def run(self, synced: SyncedSet, outputs: Iterable[Output] = ALL_OUTPUTS) -> SetOutcome:
        """
        Process one set into the messages of ``outputs``; never raises for a set.

        Failures skip with their :class:`~.errors.Reason`; no ``outputs``: NO_SUBSCRIBERS.
        """
        wanted: FrozenSet[Output] = frozenset(outputs)
        stamp = synced.stamp_ns
        if not wanted:
            return SetOutcome(stamp, skip=Reason.NO_SUBSCRIBERS,
                              detail='no output has a subscriber')
        started = time.perf_counter()
        try:
            result = self.processor.process_set(synced, outputs=wanted)
            built = time.perf_counter()
            messages = build_output_messages(result, self.classes, wanted)
        except InputError as exc:
            return SetOutcome(stamp, skip=exc.reason, detail=exc.args[0],
                              timings=_timings({}, started))
        except Exception as exc:  # a bug or a runtime failure: count it, go on
            return SetOutcome(stamp, skip=Reason.PROCESSING_ERROR,
                              detail=f'unexpected {type(exc).__name__}: {exc}', error=exc,
                              timings=_timings({}, started))
        timings = dict(result.timings)
        timings['messages'] = 1e3 * (time.perf_counter() - built)
        if not messages:
            return SetOutcome(stamp, result=result, skip=Reason.NOTHING_TO_PUBLISH,
                              detail='none of the wanted outputs could be built',
                              issues=result.issues, timings=_timings(timings, started))
        return SetOutcome(stamp, MappingProxyType(messages), result, issues=result.issues,
                          timings=_timings(timings, started))


def _timings(timings: dict, started: float) -> Mapping[str, float]:
    timings['total'] = 1e3 * (time.perf_counter() - started)
    return MappingProxyType(timings)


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


@dataclass(frozen=True)
class SetCounts:
    """
    Set counters since the start: ``sets``, ``submitted``, ``dropped``, ``processed``.

    Also ``rejected`` (bad input), ``no_subscribers`` and ``errors`` (unexpected).
    """

    sets: int = 0
    submitted: int = 0
    dropped: int = 0
    processed: int = 0
    rejected: int = 0
    no_subscribers: int = 0
    errors: int = 0


@dataclass(frozen=True)
class LogLine:
    """A throttled log line: ``reason``, ``message``, ``suppressed`` lines since the last."""

    reason: Reason
    message: str
    suppressed: int = 0

    @property
    def is_error(self) -> bool:
        """Return True for an unexpected processing error (else it is bad input)."""
        return self.reason is Reason.PROCESSING_ERROR

    def text(self) -> str:
        """Return the log text, e.g. 'bad input [fx_zero]: ... (+3 more since ...)'."""
        more = f' (+{self.suppressed} more since the last report)' if self.suppressed else ''
        kind = 'processing failed' if self.is_error else 'bad input'
        return f'{kind} [{self.reason.value}]: {self.message}{more}'


class PipelineStats:
    """
    Counters, rates and latencies of the per-set pipeline. Thread-safe.

    :param window_seconds: rate window; ``throttle_seconds``: per-reason log period.
    :param clock: monotonic seconds, for calls without ``now``.
    """

    def __init__(self, window_seconds: float = STATS_WINDOW_SECONDS,
                 throttle_seconds: float = LOG_THROTTLE_SECONDS,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.window_seconds = float(window_seconds)
        self._clock = clock
        self._started = clock()
        self._lock = threading.Lock()
        self._counts: Dict[str, int] = dict.fromkeys(SetCounts.__dataclass_fields__, 0)
        self._skipped: Dict[Reason, int] = {}
        self._issues: Dict[Reason, int] = {}
        self._bad_input = ReasonCounter(sorted(r.value for r in BAD_INPUT_REASONS),
                                        throttle_seconds)
        self._inputs = {slot: WindowStats(window_seconds) for slot in Slot}
        self._sets = WindowStats(window_seconds)
        self._outputs = WindowStats(window_seconds)
        self._latency = WindowStats(window_seconds)
        self._compute = WindowStats(window_seconds)
        self._errors = WindowStats(window_seconds)
        self._network_ms = 0.0
        self._gate = (math.nan, math.nan)
        self._internal_downscale = math.nan
        self._memory_downscaled = 0
        self._last_bad = 0

    def _now(self, now: Optional[float]) -> float:
        return self._clock() if now is None else now

    # --- recording ---------------------------------------------------------
    def input_received(self, slot: Slot, now: Optional[float] = None) -> None:
        """Count one message on input ``slot``."""
        self._inputs[slot].add(self._now(now))

    def set_synced(self, now: Optional[float] = None) -> None:
        """Count one synchronised set."""
        self._sets.add(self._now(now))
        self._bump('sets')

    def set_submitted(self, replaced: bool) -> None:
        """Count one set handed to a worker, which ``replaced`` a waiting one or not."""
        self._bump('submitted')
        if replaced:
            self._bump('dropped')

    def count_skip(self, reason: Reason, number: int = 1, message: str = '',
                   now: Optional[float] = None) -> Optional[LogLine]:
        """Count ``number`` skips of ``reason``; return the line to log, or None."""
        if number <= 0:
            return None
        with self._lock:
            self._skipped[reason] = self._skipped.get(reason, 0) + number
        line = None
        for _ in range(number):
            line = self._bad(reason, message, self._now(now)) or line
        return line

    def record(self, outcome: SetOutcome, now: Optional[float] = None,
               latency_ms: Optional[float] = None) -> List[LogLine]:
        """
        Count one set's outcome once published; ``latency_ms``: stamp to publish, if known.

        :return: the lines to log (bad input, errors), throttled per reason.
        """
        now = self._now(now)
        lines = [self._bad(issue.reason, issue.message, now) for issue in outcome.issues]
        with self._lock:
            for issue in outcome.issues:
                self._issues[issue.reason] = self._issues.get(issue.reason, 0) + 1
            if outcome.skip is not None:
                self._skipped[outcome.skip] = self._skipped.get(outcome.skip, 0) + 1
        skip = outcome.skip
        if skip is None:
            self._bump('processed')
            self._outputs.add(now)
            self._compute.add(now, outcome.timings.get('total', 0.0))
            if latency_ms is not None:
                self._latency.add(now, latency_ms)
            result = outcome.result
            with self._lock:
                self._network_ms += outcome.network_ms
                if result is not None and not math.isnan(result.kept_fraction):
                    self._gate = (result.gate_threshold, result.kept_fraction)
                factor = getattr(result, 'internal_downscale', math.nan)
                if not math.isnan(factor):
                    self._internal_downscale = factor
                    self._memory_downscaled += result.downscaled_for_memory
        elif skip is Reason.NO_SUBSCRIBERS:
            self._bump('no_subscribers')
        elif skip is Reason.PROCESSING_ERROR:
            self._bump('errors')
            self._errors.add(now)
            lines.append(self._bad(skip, outcome.detail, now))
        else:
            self._bump('rejected')
            if skip in BAD_INPUT_REASONS:
                lines.append(self._bad(skip, f'{outcome.detail}; set skipped', now))
        return [line for line in lines if line is not None]

    def record_error(self, message: str, now: Optional[float] = None) -> Optional[LogLine]:
        """Count an unexpected error outside :meth:`record` (e.g. publishing failed)."""
        now = self._now(now)
        self._bump('errors')
        self._errors.add(now)
        with self._lock:
            self._skipped[Reason.PROCESSING_ERROR] = \
                self._skipped.get(Reason.PROCESSING_ERROR, 0) + 1
        return self._bad(Reason.PROCESSING_ERROR, message, now)

    def _bump(self, name: str) -> None:
        with self._lock:
            self._counts[name] += 1

    def _bad(self, reason: Reason, message: str, now: float) -> Optional[LogLine]:
        if reason not in BAD_INPUT_REASONS:
            return None
        suppressed = self._bad_input.record(reason.value, now)
        return None if suppressed is None else LogLine(reason, message, suppressed)

    # --- reading -----------------------------------------------------------
    @property
    def counts(self) -> SetCounts:
        """Return the set counters."""
        with self._lock:
            return SetCounts(**self._counts)

    def skipped(self) -> Dict[Reason, int]:
        """Return the skipped sets and messages per reason (in first-seen order)."""
        with self._lock:
            return dict(self._skipped)

    def issues(self) -> Dict[Reason, int]:
        """Return the non-fatal issues of processed sets per reason."""
        with self._lock:
            return dict(self._issues)

    def bad_input_counts(self) -> Dict[Reason, int]:
        """Return the ``bad_input.<reason>`` counts (every reason, zeros included)."""
        return {Reason(r): n for r, n in self._bad_input.counts().items()}

    @property
    def network_ms_mean(self) -> float:
        """Return the mean network time of the processed sets (0 before the first)."""
        processed = self.counts.processed
        with self._lock:
            return self._network_ms / processed if processed else 0.0

    @property
    def memory_downscaled_sets(self) -> int:
        """Return how many processed sets the memory budget ran at a lower resolution."""
        with self._lock:
            return self._memory_downscaled

    @property
    def last_gate(self) -> Tuple[float, float]:
        """Return (uncertainty cut, kept fraction) of the newest gated set (NaN before)."""
        with self._lock:
            return self._gate

    def diagnostic_values(self, sync: SyncStats,
                          now: Optional[float] = None) -> Dict[str, str]:
        """Return the ``/diagnostics`` counter and rate values at ``now``."""
        now = self._now(now)
        counts = self.counts
        values = {f'input_rate_hz.{INPUT_TOPICS[slot]}': f'{w.rate(now):.2f}'
                  for slot, w in self._inputs.items()}
        values.update({
            'synced_rate_hz': f'{self._sets.rate(now):.2f}',
            'output_rate_hz': f'{self._outputs.rate(now):.2f}',
            'latency_ms.mean': f'{self._latency.mean(now):.1f}',
            'latency_ms.max': f'{self._latency.maximum(now):.1f}',
            'processing_ms.mean': f'{self._compute.mean(now):.1f}',
            'sets_synced': str(counts.sets), 'sets_processed': str(counts.processed),
            'sets_dropped': str(counts.dropped), 'sets_rejected': str(counts.rejected),
            'sets_without_subscribers': str(counts.no_subscribers),
            'sets_without_camera_info': str(sync.incomplete_sets),
            'images_unmatched': str(sync.dropped_images),
            'sync_resets': str(sync.resets),
        })
        bad = sorted(self.bad_input_counts().items(), key=lambda item: item[0].value)
        values.update({f'bad_input.{reason.value}': str(n) for reason, n in bad})
        threshold, kept = self.last_gate
        values['gate.uncertainty_threshold'] = f'{threshold:.4f}'
        values['gate.kept_fraction'] = f'{kept:.4f}'
        with self._lock:
            values['internal_downscale'] = f'{self._internal_downscale:g}'
            values['sets_downscaled_for_memory'] = str(self._memory_downscaled)
        return values

    def health(self, *, random_weights: bool, subscribed: bool,
               now: Optional[float] = None) -> HealthSnapshot:
        """Return what :func:`~.health.assess` judges, and start the next period."""
        now = self._now(now)
        bad = self.bad_input_counts()
        bad_total = sum(bad.values()) - bad.get(Reason.PROCESSING_ERROR, 0)
        with self._lock:
            new_bad, self._last_bad = bad_total - self._last_bad, bad_total
        window = self.window_seconds
        running_long = now - self._started > window
        in_window = {slot: w.count_in_window(now) for slot, w in self._inputs.items()}
        cameras = [CameraTraffic(INPUT_TOPICS[image], in_window[image], in_window[info])
                   for image, info in CAMERAS] if running_long else []
        silent = [INPUT_TOPICS[slot] for slot, w in self._inputs.items()
                  if running_long and (w.last() is None or now - w.last() > window)]
        return HealthSnapshot(
            random_weights=random_weights, bad_inputs=new_bad,
            processing_errors=self._errors.count_in_window(now),
            processed=self._outputs.count_in_window(now), subscribed=subscribed,
            silent_inputs=silent, window_seconds=window, cameras=cameras)
