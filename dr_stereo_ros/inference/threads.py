"""
Torch's intra-op thread count, which CPU results depend on.

Convolutions and matrix products split their sums over the threads, so the same
pair gives disparities that differ in the last bits between 1 and 2 threads
(while repeated runs at one thread count agree bit for bit). The offline tools
(``dr-stereo-replay``, ``dr-stereo-batch``) therefore fix the count per process
(:data:`DEFAULT_THREADS` unless ``--threads`` says otherwise), so that a batch
gives the bits of a replay whatever its number of workers.
"""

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
    """
    Run the block with ``count`` torch intra-op threads, then restore the count.

    :raises ValueError: for a count below 1.
    """
    if count < 1:
        msg = f'the torch thread count must be >= 1, got {count}'
        raise ValueError(msg)
    previous = torch.get_num_threads()
    torch.set_num_threads(count)
    try:
        yield
    finally:
        torch.set_num_threads(previous)
