"""What a replay did: pairs, outputs per topic, skipped messages and why, timing."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any, Dict, List, Optional


@dataclass
class ReplayReport:
    """
    The outcome of :func:`~.offline.replay_bag`, filled in as the replay goes.

    :ivar pairs: sets synchronised; ``processed``: sets that produced outputs.
    :ivar skipped: messages or sets not turned into outputs, by reason (processor reasons,
        'processing_error', 'unmatched_image', 'time_jump_backwards').
    :ivar issues: non-fatal problems of processed sets by reason.
    :ivar seconds: wall time without model loading; ``network_ms``: mean per set.
    :ivar weights: the checkpoint, or 'RANDOM WEIGHTS'; ``error``: the fatal error.
    """

    input_bag: str
    output_bag: str
    storage: str = ''
    topics: Dict[str, str] = field(default_factory=dict)
    output_namespace: str = ''
    weights: str = ''
    settings: Dict[str, Any] = field(default_factory=dict)
    messages_read: Dict[str, int] = field(default_factory=dict)
    pairs: int = 0
    processed: int = 0
    outputs_written: Dict[str, int] = field(default_factory=dict)
    skipped: Dict[str, int] = field(default_factory=dict)
    issues: Dict[str, int] = field(default_factory=dict)
    ignored_topics: Dict[str, int] = field(default_factory=dict)
    seconds: float = 0.0
    network_ms: float = 0.0
    warnings: List[str] = field(default_factory=list)
    error: Optional[str] = None

    def count_skip(self, reason: str, number: int = 1) -> None:
        """Add ``number`` to the skip count of ``reason`` (0 adds nothing)."""
        if number:
            self.skipped[reason] = self.skipped.get(reason, 0) + number

    def count_issue(self, reason: str) -> None:
        """Count one non-fatal issue of ``reason``."""
        self.issues[reason] = self.issues.get(reason, 0) + 1

    @property
    def seconds_per_pair(self) -> float:
        """Return wall seconds per processed set (0 when none was processed)."""
        return self.seconds / self.processed if self.processed else 0.0

    def to_dict(self) -> Dict[str, Any]:
        """Return a JSON-serialisable dict (``seconds_per_pair`` included)."""
        data = asdict(self)
        data['seconds_per_pair'] = self.seconds_per_pair
        return data

    def summary(self) -> str:
        """Return a human-readable summary."""
        lines = [f'input   {self.input_bag}', f'output  {self.output_bag} ({self.storage})',
                 f'weights {self.weights}']
        lines += [f'  {name:<11} {topic} ({self.messages_read.get(topic, 0)} msgs)'
                  for name, topic in self.topics.items()]
        lines.append(f'pairs {self.pairs}, processed {self.processed}, '
                     f'{self.seconds:.1f} s ({self.seconds_per_pair:.2f} s/pair, network '
                     f'{self.network_ms:.0f} ms/pair)')
        lines += [f'  wrote {n:>4} on {topic}'
                  for topic, n in sorted(self.outputs_written.items())]
        lines += [f'  skipped {n:>4} {reason}' for reason, n in sorted(self.skipped.items())]
        lines += [f'  issue   {n:>4} {reason}' for reason, n in sorted(self.issues.items())]
        if self.ignored_topics:
            lines.append('  ignored topics: ' + ', '.join(
                f'{t} ({n})' for t, n in sorted(self.ignored_topics.items())))
        lines += [f'warning: {w}' for w in self.warnings]
        if self.error:
            lines.append(f'ERROR: {self.error}')
        return '\n'.join(lines)
