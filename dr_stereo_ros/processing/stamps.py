"""Message stamps as integer nanoseconds, and back (the one conversion of the package)."""

from __future__ import annotations

from typing import Any, Tuple

NANOSECONDS_PER_SECOND = 1_000_000_000


def stamp_to_ns(stamp: Any) -> int:
    """Return a builtin_interfaces/Time-like ``stamp`` (``sec``, ``nanosec``) in nanoseconds."""
    return int(stamp.sec) * NANOSECONDS_PER_SECOND + int(stamp.nanosec)


def ns_to_stamp(stamp_ns: int) -> Tuple[int, int]:
    """Return ``(sec, nanosec)`` of a stamp in nanoseconds (nanosec in [0, 1e9))."""
    return divmod(int(stamp_ns), NANOSECONDS_PER_SECOND)


def header_stamp_ns(msg: Any) -> int:
    """Return ``msg.header.stamp`` in nanoseconds."""
    return stamp_to_ns(msg.header.stamp)
