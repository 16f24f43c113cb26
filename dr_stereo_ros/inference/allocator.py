"""
Keep freed memory in the C heap, so that large tensors reuse pages already mapped.

By default glibc's ``malloc`` serves a block above its mmap threshold (128 KiB at
first, raised as blocks are freed, to at most 32 MiB) by mapping fresh memory, and
returns it to the system when the block is freed; a thread other than the main one
allocates from its own arena, made of 64 MiB heaps that are mapped and unmapped as
they fill and empty. One estimate allocates and frees many large tensors (a
741x500 pair's G_f store alone is 40 MB), so each call faulted their pages in
again, and the kernel zeroes each one first.

:func:`reuse_freed_memory` turns that off for the process: no block is mapped on
its own (``M_MMAP_MAX`` 0), freed memory at the top of the heap is kept up to 1 GiB
(``M_TRIM_THRESHOLD``), and threads share the main arena (``M_ARENA_MAX`` 1) if
they first allocate after the call: ``dr_stereo_node`` makes it first thing, before
DDS or its worker start threads (glibc may hand a thread started later an arena
made before the call). The resident size
then stays near the largest peak an estimate has had (about 0.9 GB for the lite
network on a 741x500 pair; 802-804 MB over 150 estimates at 640x480 in a worker
thread) instead of dropping between calls, and may first grow by a few blocks
while the heap settles. Set ``DR_STEREO_MALLOC=default`` in the
environment to leave the allocator alone in a process (e.g. a component container
shared with other nodes); ``dr-stereo-bench --malloc default`` does the same, for
A/B runs in alternating processes (``scripts/bench_ab.sh``; docs/performance.md). An
allocator preloaded instead of glibc's (jemalloc, tcmalloc) ignores the settings,
though :func:`freed_memory_reused` may then still say True.
"""

from __future__ import annotations

import ctypes
import os
import platform
import sys
import threading
import warnings

#: ``mallopt`` parameters (glibc ``malloc.h``) and the values set, in this order.
M_TRIM_THRESHOLD = -1
M_MMAP_MAX = -4
M_ARENA_MAX = -8
SETTINGS = ((M_TRIM_THRESHOLD, 1 << 30), (M_MMAP_MAX, 0), (M_ARENA_MAX, 1))

#: While large blocks are mapped (:func:`map_large_blocks`): blocks from 4 MiB up are
#: mapped on their own, and freed memory above 128 KiB at the heap's top is returned.
M_MMAP_THRESHOLD = -3
LARGE_BLOCK_SETTINGS = ((M_MMAP_MAX, 1 << 16), (M_MMAP_THRESHOLD, 4 << 20),
                        (M_TRIM_THRESHOLD, 128 << 10))

#: Environment variable that, set to ``default``, keeps glibc's defaults.
ENVIRONMENT_VARIABLE = 'DR_STEREO_MALLOC'

_lock = threading.Lock()
_attempted = False
_changed = False  # at least one setting took effect: the process is not as it was
_applied = False  # all of them did
_opted_out = False
_large_blocks_mapped = False


def reuse_freed_memory() -> bool:
    """
    Make the process's ``malloc`` keep and reuse freed memory (glibc on Linux).

    Process-wide and permanent; only the first call acts. Returns whether it is in
    effect: False after :func:`keep_default_malloc`, with ``DR_STEREO_MALLOC=default``,
    or where the C library is not glibc or refuses a setting, which changes nothing
    but speed.
    """
    global _attempted, _changed, _applied
    with _lock:
        if _attempted:
            return _applied
        _attempted = True
        choice = os.environ.get(ENVIRONMENT_VARIABLE, '').strip().lower()
        if choice not in ('', 'default', 'reuse'):
            warnings.warn(f'{ENVIRONMENT_VARIABLE}={choice!r} is neither "default" nor '
                          '"reuse"; reusing freed memory', RuntimeWarning)
        if _opted_out or choice == 'default' or not _is_glibc():
            return False
        try:
            mallopt = ctypes.CDLL(None).mallopt
        except (AttributeError, OSError):
            return False
        mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
        mallopt.restype = ctypes.c_int
        # mallopt returns 1 on success; glibc applies each setting on its own.
        results = [mallopt(parameter, value) == 1 for parameter, value in SETTINGS]
        _changed = any(results)
        _applied = all(results)
        return _applied


def map_large_blocks(enabled: bool) -> bool:
    """
    Switch between reusing freed memory (False) and mapping large blocks (True).

    For an inference too large for its freed blocks to be reused without the heap
    fragmenting: its large tensors are then mapped and unmapped one by one, so the
    resident size follows what is live. Acts only where :func:`reuse_freed_memory`
    is in effect, process-wide, until the next call; returns whether it acted.
    """
    global _large_blocks_mapped
    with _lock:
        if not _applied:
            return False
        if enabled == _large_blocks_mapped:
            return True
        mallopt = ctypes.CDLL(None).mallopt
        mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
        mallopt.restype = ctypes.c_int
        for parameter, value in (LARGE_BLOCK_SETTINGS if enabled else SETTINGS[:2]):
            mallopt(parameter, value)
        _large_blocks_mapped = enabled
        return True


def freed_memory_reused() -> bool:
    """Return whether :func:`reuse_freed_memory` is in effect in this process."""
    return _applied


def keep_default_malloc() -> None:
    """
    Make later :func:`reuse_freed_memory` calls do nothing (for A/B benchmarks).

    :raises RuntimeError: if the settings were changed already (it cannot be undone).
    """
    global _opted_out
    with _lock:
        if _changed:
            msg = 'malloc already reuses freed memory in this process; it cannot be undone'
            raise RuntimeError(msg)
        _opted_out = True


def _is_glibc() -> bool:
    """Return whether this process runs on glibc (whose ``mallopt`` this module sets)."""
    return sys.platform.startswith('linux') and platform.libc_ver()[0] == 'glibc'
