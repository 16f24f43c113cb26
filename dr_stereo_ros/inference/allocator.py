"""Process-wide glibc ``malloc`` settings that keep freed memory for large tensors' reuse."""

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
    Make ``malloc`` keep freed memory, process-wide and for good; return if in effect.

    Only the first call acts; call it before threads start. Not in effect after
    :func:`keep_default_malloc`, with ``DR_STEREO_MALLOC=default`` or off glibc.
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
    """Map large blocks (True) or reuse freed memory (False), process-wide; return if acted."""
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
    """Make later :func:`reuse_freed_memory` calls no-ops; RuntimeError if already changed."""
    global _opted_out
    with _lock:
        if _changed:
            msg = 'malloc already reuses freed memory in this process; it cannot be undone'
            raise RuntimeError(msg)
        _opted_out = True


def _is_glibc() -> bool:
    """Return whether this process runs on glibc (whose ``mallopt`` this module sets)."""
    return sys.platform.startswith('linux') and platform.libc_ver()[0] == 'glibc'
