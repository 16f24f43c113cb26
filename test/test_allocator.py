"""Tests of dr_stereo_ros.inference.allocator: malloc keeps and reuses freed memory."""

import json
import subprocess
import sys

from dr_stereo_ros.inference import allocator
import pytest

glibc_only = pytest.mark.skipif(not sys.platform.startswith('linux'),
                                reason='mallopt is a glibc (Linux) setting')

# Minor page faults of allocating, touching and freeing a 64 MB tensor four more
# times after six, in a fresh interpreter; argv[1] says whether to reuse freed
# memory first. (With reuse, small blocks that take the front of a freed one make
# the heap grow by a block or two over the first cycles; then it has room.)
_FAULTS = """
import json, resource, sys
import torch
from dr_stereo_ros.inference import allocator
if sys.argv[1] == 'opt-out':
    allocator.keep_default_malloc()
applied = allocator.reuse_freed_memory() if sys.argv[1] != 'default' else False
def touch():
    t = torch.empty(16 * 1024 * 1024)
    t.fill_(1.0)
    del t
for _ in range(6):
    touch()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(4):
    touch()
faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before
print(json.dumps({'applied': applied, 'faults': faults}))
"""


def _repeated_allocation_faults(mode: str) -> dict:
    out = subprocess.run([sys.executable, '-c', _FAULTS, mode], check=True,
                         capture_output=True, text=True, timeout=120)
    return json.loads(out.stdout.strip().splitlines()[-1])


@glibc_only
def test_reused_memory_is_not_faulted_in_again():
    """The default maps a freed 64 MB block afresh; reuse keeps its pages mapped."""
    default = _repeated_allocation_faults('default')
    reused = _repeated_allocation_faults('reuse')
    assert reused['applied'] is True and default['applied'] is False
    # 4 x 64 MB is 65,536 pages of 4 KiB (or 128 transparent huge pages).
    assert default['faults'] >= 120
    assert reused['faults'] <= default['faults'] // 4


@glibc_only
def test_opting_out_first_keeps_the_default():
    """After keep_default_malloc() the reuse call does nothing and says so."""
    result = _repeated_allocation_faults('opt-out')
    assert result['applied'] is False and result['faults'] >= 120


@glibc_only
def test_reuse_is_idempotent_and_cannot_be_undone():
    """In this process (an estimator may have set it already): on, stays on."""
    assert allocator.reuse_freed_memory() is True
    assert allocator.reuse_freed_memory() is True
    assert allocator.freed_memory_reused() is True
    with pytest.raises(RuntimeError, match='cannot be undone'):
        allocator.keep_default_malloc()
