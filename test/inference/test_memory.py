"""The memory model: its budget logic, and its predictions against measured peaks."""

import json
import subprocess
import sys

from dr_stereo_ros.inference import memory
from dr_stereo_ros.inference.backends import Backend
from dr_stereo_ros.inference.devices import resolve_precision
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


@pytest.mark.parametrize('height, width', [(480, 640), (720, 1280), (1080, 1920)])
def test_the_prediction_is_within_a_quarter_of_the_measured_peak(height, width):
    run = subprocess.run([sys.executable, '-c', _MEASURE, str(height), str(width)],
                         capture_output=True, text=True, timeout=300, check=True)
    measured = json.loads(run.stdout.strip().splitlines()[-1])
    precision = resolve_precision('auto', torch.device('cpu'))
    assert measured['precision'] == precision
    predicted = memory.inference_peak_bytes(height, width, precision=precision)
    assert abs(predicted - measured['used']) <= 0.25 * measured['used'], (
        f'{width}x{height} {precision}: predicted {predicted / MIB:.0f} MiB, measured '
        f"{measured['used'] / MIB:.0f} MiB")
