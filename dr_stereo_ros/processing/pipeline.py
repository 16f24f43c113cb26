"""The per-set pipeline shared by node, replay and benchmark: one set in, one outcome out."""

from __future__ import annotations

from dataclasses import dataclass, field
import time
from types import MappingProxyType
from typing import Any, FrozenSet, Iterable, Mapping, Optional, Tuple

from .errors import InputError, Issue, Reason
from .messages import build_output_messages, MessageClasses
from .processor import ProcessingResult, StereoProcessor
from .sync import SyncedSet
from .topics import ALL_OUTPUTS, Output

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
