"""
Keep freed memory in the C heap, so that large tensors reuse pages already mapped.

By default glibc's ``malloc`` serves every block above a threshold (at most
32 MiB) by mapping fresh memory, and returns it to the system when the block is
freed. One estimate allocates and frees many such tensors (a 741x500 pair's G_f
store alone is 40 MB), so each call faults every page of them in again, and the
kernel zeroes each one first. :func:`reuse_freed_memory` turns that off for the
process: blocks come from the heap, and freed memory stays there for the next
call (``mallopt(M_MMAP_MAX, 0)`` and a 1 GiB ``M_TRIM_THRESHOLD``). The resident
size then stays near the peak of one estimate (about 0.9 GB for the lite network on
a 741x500 pair; the peak itself was within 5 % of the default's) instead of
dropping between calls. ``dr-stereo-bench --malloc default`` leaves the allocator
alone, for A/B runs in alternating processes (``scripts/bench_ab.sh``; README,
Speed).
"""

from __future__ import annotations

import ctypes
import sys
import threading

#: ``mallopt`` parameters (glibc ``malloc.h``).
M_TRIM_THRESHOLD = -1
M_MMAP_MAX = -4

#: Free memory at the top of the heap that glibc keeps rather than returns.
TRIM_THRESHOLD_BYTES = 1 << 30

_lock = threading.Lock()
_applied = False
_opted_out = False


def reuse_freed_memory() -> bool:
    """
    Make the process's ``malloc`` keep and reuse freed memory (glibc on Linux).

    Process-wide and permanent; calling it again does nothing. Returns whether it is
    in effect: False after :func:`keep_default_malloc`, or where the C library has
    no ``mallopt`` or refuses the settings (e.g. musl, macOS, Windows), which
    changes nothing but speed.
    """
    global _applied
    with _lock:
        if _applied:
            return True
        if _opted_out or not sys.platform.startswith('linux'):
            return False
        try:
            mallopt = ctypes.CDLL(None).mallopt
        except (AttributeError, OSError):
            return False
        mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
        mallopt.restype = ctypes.c_int
        # mallopt returns 1 on success; glibc applies each setting on its own.
        _applied = (mallopt(M_MMAP_MAX, 0) == 1
                    and mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES) == 1)
        return _applied


def freed_memory_reused() -> bool:
    """Return whether :func:`reuse_freed_memory` is in effect in this process."""
    return _applied


def keep_default_malloc() -> None:
    """
    Make later :func:`reuse_freed_memory` calls do nothing (for A/B benchmarks).

    :raises RuntimeError: if it is in effect already (it cannot be undone).
    """
    global _opted_out
    with _lock:
        if _applied:
            msg = 'malloc already reuses freed memory in this process; it cannot be undone'
            raise RuntimeError(msg)
        _opted_out = True
