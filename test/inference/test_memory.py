"""The memory model, its budget logic and predictions against measured peaks; malloc's reuse."""

import json
import os
import platform
import subprocess
import sys
from typing import Optional

from dr_stereo_ros.inference import memory
from dr_stereo_ros.inference.backends import Backend
from dr_stereo_ros.inference.devices import resolve_precision
from dr_stereo_ros.model import Architecture
import pytest
import torch


MIB = memory.MIB

# One process per size: the peak resident memory (VmHWM, reset once the estimator is
# loaded) of three estimates above the loaded estimator (eager graphs, the precision
# this CPU runs by default).
_MEASURE = """
import json, sys
import numpy as np, torch
from dr_stereo_ros.inference import StereoEstimator
torch.set_num_threads(2)
h, w = int(sys.argv[1]), int(sys.argv[2])
est = StereoEstimator.from_pretrained(device='cpu', graph_fusion=False)
def high_water_mark():
    for line in open('/proc/self/status'):
        if line.startswith('VmHWM:'):
            return int(line.split()[1]) * 1024
base = int(open('/proc/self/statm').read().split()[1]) * 4096
with open('/proc/self/clear_refs', 'w') as refs:  # the peak of loading does not count
    refs.write('5')
rng = np.random.default_rng(0)
img = rng.integers(0, 256, (h // 4 + 1, w // 4 + 3, 3), dtype=np.uint8)
img = np.repeat(np.repeat(img, 4, 0), 4, 1)
left, right = np.ascontiguousarray(img[:h, 8:w + 8]), np.ascontiguousarray(img[:h, :w])
for _ in range(3):
    est.estimate(left, right)
peak = high_water_mark()
print(json.dumps({'used': peak - base, 'base': base, 'peak': peak, 'precision': est.precision}))
"""


def test_the_peak_grows_with_size_precision_and_the_fused_graphs():
    small = memory.inference_peak_bytes(240, 320)
    assert memory.inference_peak_bytes(480, 640) > 2.5 * small
    assert memory.inference_peak_bytes(480, 640, precision='fp32') > \
        memory.inference_peak_bytes(480, 640)
    assert memory.inference_peak_bytes(480, 640, fused=True) > \
        memory.inference_peak_bytes(480, 640)
    assert memory.inference_peak_bytes(480, 640, disparity_bins=96) > \
        memory.inference_peak_bytes(480, 640)
    # The correlation pyramid grows with the width: a wide image costs more per pixel.
    assert memory.inference_peak_bytes(270, 3840) > memory.inference_peak_bytes(1080, 960)
    assert memory.inference_peak_bytes(480, 640, backend=Backend.ONNXRUNTIME) > \
        memory.inference_peak_bytes(480, 640, precision='fp32')
    with pytest.raises(ValueError, match='positive'):
        memory.inference_peak_bytes(0, 10)


def test_large_fp32_inferences_map_their_blocks_and_are_predicted_lower():
    assert not memory.maps_large_blocks(720, 1280, precision='fp32')
    assert memory.maps_large_blocks(1080, 1920, precision='fp32')
    assert not memory.maps_large_blocks(1080, 1920, precision='fp32',
                                        backend=Backend.ONNXRUNTIME)
    mapped = memory.inference_peak_bytes(1080, 1920, precision='fp32')
    fitted = memory.inference_peak_bytes(1080, 1920, precision='fp32', fused=True)
    assert mapped == pytest.approx(0.7 * fitted, rel=1e-6)  # fp32 has no fused graphs
    # bf16 keeps its fitted peak (not measured with mapped blocks).
    assert memory.inference_peak_bytes(1080, 1920) == \
        memory.inference_peak_bytes(1080, 1920, fused=False, precision='fp16')
    # 1080p fp32 fits the automatic budget's cap at full resolution.
    assert memory.fitting_downscale(1080, 1920, 1.0, 3072 * MIB, precision='fp32') == 1.0


def test_the_budget_only_ever_lowers_the_downscale():
    budget = memory.inference_peak_bytes(1080, 1920)
    assert memory.fitting_downscale(1080, 1920, 1.0, budget) == 1.0
    assert memory.fitting_downscale(1080, 1920, 0.5, budget) == 0.5
    # 4K: the largest step whose (scaled) pair fits.
    factor = memory.fitting_downscale(2160, 3840, 1.0, budget)
    assert factor == 0.5
    assert memory.inference_peak_bytes(1080, 1920) <= budget
    assert memory.inference_peak_bytes(1890, 3360) > budget  # 0.875 does not fit
    with pytest.raises(MemoryError, match='raise max_memory_mb'):
        memory.fitting_downscale(2160, 3840, 1.0, 10 * MIB)


def test_the_automatic_budget_is_a_capped_quarter_of_the_available_memory():
    assert memory.resolve_budget_bytes(512) == 512 * MIB
    assert memory.resolve_budget_bytes(0, available=4096 * MIB) == 1024 * MIB
    assert memory.resolve_budget_bytes(0, available=64 << 30) == \
        memory.AUTO_BUDGET_CAP_MB * MIB
    assert memory.resolve_budget_bytes(0) <= memory.AUTO_BUDGET_CAP_MB * MIB
    with pytest.raises(ValueError, match='>= 0'):
        memory.resolve_budget_bytes(-1)


def _measured_peak(code: str, height: int, width: int, runs: int = 1) -> dict:
    """Run ``code`` in ``runs`` fresh interpreters; return the record of median 'used'."""
    records = []
    for _ in range(runs):
        run = subprocess.run([sys.executable, '-c', code, str(height), str(width)],
                             capture_output=True, text=True, timeout=300, check=True)
        records.append(json.loads(run.stdout.strip().splitlines()[-1]))
    return sorted(records, key=lambda record: record['used'])[len(records) // 2]


# Small sizes take the median of three processes, whose peaks vary most (docs/memory.md).
@pytest.mark.parametrize('height, width, runs', [(480, 640, 3), (720, 1280, 3),
                                                 (1080, 1920, 1)])
def test_the_prediction_is_within_a_quarter_of_the_measured_peak(height, width, runs):
    measured = _measured_peak(_MEASURE, height, width, runs)
    precision = resolve_precision('auto', torch.device('cpu'))
    assert measured['precision'] == precision
    predicted = memory.inference_peak_bytes(height, width, precision=precision)
    assert abs(predicted - measured['used']) <= 0.25 * measured['used'], (
        f'{width}x{height} {precision}: predicted {predicted / MIB:.0f} MiB, measured '
        f"{measured['used'] / MIB:.0f} MiB")


@pytest.mark.parametrize('height, width', [(720, 1280), (1080, 1920)])
def test_the_fast_network_has_its_own_smaller_prediction_within_a_quarter(height, width):
    code = _MEASURE.replace(
        "StereoEstimator.from_pretrained(device='cpu', graph_fusion=False)",
        "StereoEstimator(None, DRStereoConfig.fast(), device='cpu', graph_fusion=False)"
    ).replace('from dr_stereo_ros.inference import StereoEstimator',
              'from dr_stereo_ros.inference import StereoEstimator\n'
              'from dr_stereo_ros.model import DRStereoConfig')
    measured = _measured_peak(code, height, width)
    fast = memory.inference_peak_bytes(height, width, precision=measured['precision'],
                                       architecture=Architecture.FAST)
    assert abs(fast - measured['used']) <= 0.25 * measured['used'], (
        f'{width}x{height}: predicted {fast / MIB:.0f} MiB, measured '
        f"{measured['used'] / MIB:.0f} MiB")
    igev = memory.inference_peak_bytes(height, width, precision=measured['precision'])
    assert fast < 0.5 * igev


glibc_only = pytest.mark.skipif(
    not sys.platform.startswith('linux') or platform.libc_ver()[0] != 'glibc'
    or bool(os.environ.get(memory.ENVIRONMENT_VARIABLE)),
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
from dr_stereo_ros.inference import memory
if sys.argv[1] == 'opt-out':
    memory.keep_default_malloc()
applied = memory.reuse_freed_memory() if sys.argv[1] != 'default' else False
if sys.argv[1] == 'mapped':
    applied = memory.map_large_blocks(True)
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
    env = {k: v for k, v in os.environ.items() if k != memory.ENVIRONMENT_VARIABLE}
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
    assert memory.reuse_freed_memory() is True
    assert memory.reuse_freed_memory() is True
    assert memory.freed_memory_reused() is True
    with pytest.raises(RuntimeError, match='cannot be undone'):
        memory.keep_default_malloc()


@glibc_only
def test_mapped_large_blocks_are_returned_when_freed():
    """While large blocks are mapped, a freed 64 MB block leaves; switching back keeps it."""
    mapped = _repeated_allocation_faults('mapped')
    assert mapped['applied'] is True and min(mapped['faults']) >= 30
    assert memory.reuse_freed_memory() is True
    assert memory.map_large_blocks(True) is True
    assert memory.map_large_blocks(False) is True
    assert memory.freed_memory_reused() is True
