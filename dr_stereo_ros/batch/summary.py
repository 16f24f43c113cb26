"""What a batch did, per bag and in total: text for people, a dict for ``--json``."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
import enum
from typing import Any, Dict, List, Optional


class BagStatus(str, enum.Enum):
    """How a bag of a batch ended."""

    DONE = 'done'
    COMPLETE = 'complete'  # --resume: a verified output was there already
    FAILED = 'failed'


@dataclass
class BagOutcome:
    """
    One bag's outcome: ``status``, ``units``, ``retries``, ``report`` dict, ``error``.

    ``seconds`` runs from its first unit's start to its output's rename.
    """

    input_bag: str
    output_bag: str = ''
    status: BagStatus = BagStatus.FAILED
    units: int = 0
    retries: int = 0
    seconds: float = 0.0
    report: Optional[Dict[str, Any]] = None
    error: Optional[str] = None


def _add(total: Dict[str, int], counts: Dict[str, int]) -> None:
    for key, value in counts.items():
        total[key] = total.get(key, 0) + value


@dataclass
class BatchSummary:
    """A batch's outcome: ``engine``, ``output_dir``, ``bags`` in input order, ``seconds``."""

    engine: str
    output_dir: str
    bags: List[BagOutcome] = field(default_factory=list)
    seconds: float = 0.0

    def count(self, status: BagStatus) -> int:
        """Return how many bags ended with ``status``."""
        return sum(1 for bag in self.bags if bag.status is status)

    def totals(self) -> Dict[str, Any]:
        """Return sets, processed, outputs and skips summed over the bags done now."""
        totals: Dict[str, Any] = {'pairs': 0, 'processed': 0, 'outputs_written': {},
                                  'skipped': {}, 'issues': {}}
        for bag in self.bags:
            if bag.status is BagStatus.DONE and bag.report:
                totals['pairs'] += bag.report['pairs']
                totals['processed'] += bag.report['processed']
                for name in ('outputs_written', 'skipped', 'issues'):
                    _add(totals[name], bag.report[name])
        totals['pairs_per_second'] = (totals['processed'] / self.seconds
                                      if self.seconds else 0.0)
        return totals

    @property
    def ok(self) -> bool:
        """Return True when no bag failed."""
        return not self.count(BagStatus.FAILED)

    def to_dict(self) -> Dict[str, Any]:
        """Return a JSON-serialisable dict."""
        data = asdict(self)
        for bag in data['bags']:
            bag['status'] = bag['status'].value
        data['totals'] = self.totals()
        data['counts'] = {status.value: self.count(status) for status in BagStatus}
        return data

    def summary(self) -> str:
        """Return a human-readable summary."""
        lines = [f'{len(self.bags)} bag{"s" if len(self.bags) != 1 else ""}: '
                 f'{self.count(BagStatus.DONE)} done, {self.count(BagStatus.COMPLETE)} '
                 f'complete already, {self.count(BagStatus.FAILED)} failed '
                 f'({self.engine}) -> {self.output_dir}']
        width = max([len(b.input_bag) for b in self.bags] + [5])
        for bag in self.bags:
            head = f'  {bag.status.value.upper():<8} {bag.input_bag:<{width}}'
            report = bag.report or {}
            if bag.status is BagStatus.FAILED:
                lines.append(f'{head}  {bag.error}')
                continue
            skipped = ', '.join(f'{r} x{n}' for r, n in sorted(report.get('skipped',
                                                                          {}).items()))
            retries = f', {bag.retries} retried' if bag.retries else ''
            took = f', {bag.seconds:.1f} s' if bag.status is BagStatus.DONE else ''
            lines.append(f'{head}  {report.get("pairs", 0)} sets, '
                         f'{report.get("processed", 0)} processed'
                         f'{", skipped " + skipped if skipped else ""}, {bag.units} '
                         f"unit{'s' if bag.units != 1 else ''}{retries}{took}")
        totals = self.totals()
        lines.append(f'total (bags done now): {totals["pairs"]} sets, {totals["processed"]} '
                     f'processed in {self.seconds:.1f} s '
                     f'({totals["pairs_per_second"]:.2f} sets/s)')
        lines += [f'  wrote {n:>6} on {topic}'
                  for topic, n in sorted(totals['outputs_written'].items())]
        lines += [f'  skipped {n:>4} {reason}' for reason, n in sorted(totals['skipped'].items())]
        lines += [f'  issue   {n:>4} {reason}' for reason, n in sorted(totals['issues'].items())]
        return '\n'.join(lines)
