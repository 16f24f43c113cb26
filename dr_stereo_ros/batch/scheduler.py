"""Hand units to an engine's workers; retry a unit once when its worker dies."""

from __future__ import annotations

import collections
from typing import Callable, Deque, Dict, Iterable, Optional, Protocol, Tuple

from .planning import WorkUnit
from .work import UnitResult

#: Attempts per unit: the first run and one retry after a worker died.
MAX_ATTEMPTS = 2


class Engine(Protocol):
    """What the scheduler needs of an engine."""

    #: Workers that can run units at once.
    workers: int

    def describe(self) -> str:
        """Return e.g. 'local, 2 workers x 1 thread'."""

    def submit(self, unit: WorkUnit) -> None:
        """Run ``unit`` on an idle worker (started or replaced as needed)."""

    def wait(self) -> Tuple[WorkUnit, Optional[UnitResult], str]:
        """Wait for a running unit: (unit, result, ''), or (unit, None, why) if its worker died."""

    def close(self) -> None:
        """Stop every worker (safe to call twice)."""


def run_units(engine: Engine, units: Iterable[WorkUnit],
              on_result: Callable[[WorkUnit, UnitResult, int], None],
              cancelled: Callable[[WorkUnit], bool] = lambda unit: False) -> None:
    """
    Run ``units`` on ``engine``, at most ``engine.workers`` at a time, retrying deaths once.

    :param on_result: called with (unit, result, attempts); ``cancelled``: True skips.
    """
    queue: Deque[WorkUnit] = collections.deque(units)
    attempts: Dict[Tuple[int, int], int] = collections.defaultdict(int)
    running = 0
    while queue or running:
        while queue and running < engine.workers:
            unit = queue.popleft()
            if cancelled(unit):
                continue
            attempts[unit.bag_index, unit.part] += 1
            engine.submit(unit)
            running += 1
        if not running:
            break
        unit, result, death = engine.wait()
        running -= 1
        tries = attempts[unit.bag_index, unit.part]
        if result is None:
            if tries < MAX_ATTEMPTS:
                queue.appendleft(unit)
                continue
            result = UnitResult(unit.bag_index, unit.part, error=(
                f'{unit.describe()}: the worker died {tries} times running it ({death})'))
        on_result(unit, result, tries)
