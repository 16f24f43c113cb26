"""Tests of dr_stereo_ros.inference.allocator: malloc keeps and reuses freed memory."""

import json
import os
import platform
import subprocess
import sys
from typing import Optional

from dr_stereo_ros.inference import allocator
import pytest

glibc_only = pytest.mark.skipif(
    not sys.platform.startswith('linux') or platform.libc_ver()[0] != 'glibc'
    or bool(os.environ.get(allocator.ENVIRONMENT_VARIABLE)),
    reason='mallopt settings of glibc, not opted out of in this environment')

# Minor page faults of each of twenty cycles of allocating, touching and freeing
# a 64 MB tensor, in a fresh interpreter, on the main thread or on a thread
# started after the setting (as the node's worker is). argv[1] says whether to
# reuse freed memory first. (With reuse, small blocks that take the front of a
# freed one make the heap grow by a block over some of the first cycles, up to
# about eight on a thread; then it has room.)
_FAULTS = """
import json, resource, sys, threading
import torch
from dr_stereo_ros.inference import allocator
if sys.argv[1] == 'opt-out':
    allocator.keep_default_malloc()
applied = allocator.reuse_freed_memory() if sys.argv[1] != 'default' else False
if sys.argv[1] == 'mapped':
    applied = allocator.map_large_blocks(True)
def touch():
    t = torch.empty(16 * 1024 * 1024)
    t.fill_(1.0)
    del t
result = {}
def cycles():
    result['faults'] = []
    for _ in range(20):
        before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
        touch()
        result['faults'].append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
if sys.argv[2] == 'thread':
    worker = threading.Thread(target=cycles)
    worker.start()
    worker.join()
else:
    cycles()
print(json.dumps({'applied': applied, 'faults': result['faults']}))
"""


def _repeated_allocation_faults(mode: str, where: str = 'main',
                                environment: Optional[dict] = None) -> dict:
    env = {k: v for k, v in os.environ.items() if k != allocator.ENVIRONMENT_VARIABLE}
    env.update(environment or {})
    out = subprocess.run([sys.executable, '-c', _FAULTS, mode, where], check=True,
                         capture_output=True, text=True, timeout=120, env=env)
    return json.loads(out.stdout.strip().splitlines()[-1])


@glibc_only
@pytest.mark.parametrize('where', ['main', 'thread'])
def test_reused_memory_is_not_faulted_in_again(where):
    """The default maps a freed 64 MB block afresh; reuse keeps its pages mapped."""
    default = _repeated_allocation_faults('default', where)
    reused = _repeated_allocation_faults('reuse', where)
    assert reused['applied'] is True and default['applied'] is False
    # 64 MB is 16,384 pages of 4 KiB (or 32 transparent huge pages): every cycle of
    # the default faults them in; with reuse the last four cycles fault in at most
    # one block's worth between them (a late growth of the heap), usually none.
    assert min(default['faults']) >= 30
    assert sum(reused['faults'][-4:]) <= max(default['faults'][-4:])


@glibc_only
def test_opting_out_keeps_the_default():
    """After keep_default_malloc(), or with DR_STEREO_MALLOC=default, nothing changes."""
    result = _repeated_allocation_faults('opt-out')
    assert result['applied'] is False and min(result['faults']) >= 30
    result = _repeated_allocation_faults('reuse', environment={'DR_STEREO_MALLOC': 'default'})
    assert result['applied'] is False and min(result['faults']) >= 30


@glibc_only
def test_reuse_is_idempotent_and_cannot_be_undone():
    """
    In this process: on, stays on, and the opt-out comes too late.

    Every CPU estimator of the suite sets it anyway (auto), so this changes nothing
    for the tests after it.
    """
    assert allocator.reuse_freed_memory() is True
    assert allocator.reuse_freed_memory() is True
    assert allocator.freed_memory_reused() is True
    with pytest.raises(RuntimeError, match='cannot be undone'):
        allocator.keep_default_malloc()


@glibc_only
def test_mapped_large_blocks_are_returned_when_freed():
    """While large blocks are mapped, a freed 64 MB block leaves; switching back keeps it."""
    mapped = _repeated_allocation_faults('mapped')
    assert mapped['applied'] is True and min(mapped['faults']) >= 30
    assert allocator.reuse_freed_memory() is True
    assert allocator.map_large_blocks(True) is True
    assert allocator.map_large_blocks(False) is True
    assert allocator.freed_memory_reused() is True
