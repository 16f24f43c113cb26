"""Torch's intra-op thread count, which CPU results depend on in their last bits."""

from __future__ import annotations

from contextlib import contextmanager
import os
from typing import Iterator

import torch

#: Intra-op threads per process of the offline tools: the bits of the references.
DEFAULT_THREADS = 1


def usable_cores() -> int:
    """Return the CPU cores this process may run on (its affinity mask)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not Linux
        return max(1, os.cpu_count() or 1)


@contextmanager
def torch_threads(count: int) -> Iterator[None]:
    """Run the block with ``count`` (>= 1) torch intra-op threads, then restore the count."""
    if count < 1:
        msg = f'the torch thread count must be >= 1, got {count}'
        raise ValueError(msg)
    previous = torch.get_num_threads()
    torch.set_num_threads(count)
    try:
        yield
    finally:
        torch.set_num_threads(previous)
