"""The error bag replay raises for unusable bags, topics or outputs."""

from __future__ import annotations

from typing import Any


class ReplayError(RuntimeError):
    """
    A bag cannot be replayed (unreadable, missing topics, wrong types...).

    :param message: what went wrong, where, and what to do about it.
    :param report: the :class:`~.report.ReplayReport` of the work done before the
        error (its output bag, if any, was closed and is readable), or None.
    """

    def __init__(self, message: str, report: Any = None) -> None:
        """Keep the partial report next to the message."""
        super().__init__(message)
        self.report = report
