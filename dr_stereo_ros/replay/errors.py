"""The error bag replay raises for unusable bags, topics or outputs."""

from __future__ import annotations

from typing import Any


class ReplayError(RuntimeError):
    """A bag that cannot be replayed: ``message`` with the fix, ``report`` of work done or None."""

    def __init__(self, message: str, report: Any = None) -> None:
        super().__init__(message)
        self.report = report
