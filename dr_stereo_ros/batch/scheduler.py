"""
Hand units to an engine's workers; retry a unit once when its worker dies.

The engines (:mod:`.local`, :mod:`.ray_engine`) only start workers, run a unit
on an idle one and say when a unit finished or its worker died. The policy is
here, shared: a unit whose worker died goes back to the front of the queue once
(a fresh worker takes it); a second death is reported as the unit's error.
"""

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
        """
        Wait for a running unit to end.

        :return: (the unit, its result, '') or, when its worker died,
            (the unit, None, what happened).
        """

    def close(self) -> None:
        """Stop every worker (safe to call twice)."""


def run_units(engine: Engine, units: Iterable[WorkUnit],
              on_result: Callable[[WorkUnit, UnitResult, int], None],
              cancelled: Callable[[WorkUnit], bool] = lambda unit: False) -> None:
    """
    Run every unit on ``engine``, at most ``engine.workers`` at a time.

    :param engine: a started engine (closed by the caller).
    :param units: the units, in the order to start them.
    :param on_result: called with (unit, result, attempts) as each unit ends; a
        unit whose worker died twice gets a result with the error.
    :param cancelled: units for which this is True when their turn comes are not
        run (e.g. another unit of their bag failed).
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
