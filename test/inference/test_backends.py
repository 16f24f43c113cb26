"""
The ONNX Runtime and OpenVINO backends: the same disparity as PyTorch, and the cache.

Exports are slow (seconds), so each module-scoped fixture exports once; the
Motorcycle pair runs at half size (network input 256x384) to keep this fast.
"""

from dr_stereo_ros.data.motorcycle import load_motorcycle
from dr_stereo_ros.evaluation.metrics import bad_pixel_rate
from dr_stereo_ros.inference import BUNDLED_WEIGHTS, StereoEstimator
from dr_stereo_ros.inference.backends import Backend, backend_precision
from dr_stereo_ros.model import DRStereoConfig
import numpy as np
import pytest
import torch


@pytest.fixture(scope='module')
def motorcycle_runs(tmp_path_factory):
    """Disparity and uncertainty of every backend on Motorcycle at downscale 0.5."""
    if not BUNDLED_WEIGHTS.is_file():
        pytest.skip(f'no bundled weights at {BUNDLED_WEIGHTS}')
    cache = tmp_path_factory.mktemp('onnx_cache')
    pair = load_motorcycle()
    runs = {}
    for backend in Backend:
        estimator = StereoEstimator.from_pretrained(precision='fp32', backend=backend,
                                                    downscale=0.5, cache_dir=cache)
        runs[backend] = estimator.estimate(pair.left, pair.right)
    return pair, runs, sorted(cache.iterdir())


def test_onnxruntime_and_openvino_give_the_torch_disparity_on_motorcycle(motorcycle_runs):
    """Within 0.05 px mean |diff| and 0.2 points of bad-2 (the issue's bar), far inside."""
    pair, runs, _ = motorcycle_runs
    reference = runs[Backend.TORCH]
    bad2_torch = 100 * bad_pixel_rate(reference.disparity, pair.disparity, 2.0, pair.valid)
    assert bad2_torch < 50.0  # a real disparity (34 % at this size), not noise
    for backend in (Backend.ONNXRUNTIME, Backend.OPENVINO):
        result = runs[backend]
        assert result.disparity.shape == pair.size and result.disparity.dtype == np.float32
        diff = np.abs(result.disparity - reference.disparity)
        assert float(diff.mean()) < 1e-3, backend  # measured 2e-5 px at full size
        bad2 = 100 * bad_pixel_rate(result.disparity, pair.disparity, 2.0, pair.valid)
        assert abs(bad2 - bad2_torch) < 0.2, backend
        assert float(np.abs(result.uncertainty - reference.uncertainty).mean()) < 1e-4
        assert 0.0 <= result.uncertainty.min() and result.uncertainty.max() <= 1.0


def test_both_runtimes_share_one_cached_export(motorcycle_runs):
    """One file for the size, updates and weights: the second backend reused it."""
    _, _, files = motorcycle_runs
    assert [f.suffix for f in files] == ['.onnx']
    assert '_256x384_it1_udr1p5_' in files[0].name


@pytest.fixture(scope='module')
def tiny():
    """Return a seeded random lite network's torch estimator (2 updates)."""
    torch.manual_seed(0)
    return StereoEstimator(None, DRStereoConfig.lite(), device='cpu', precision='fp32',
                           iterations=2)


def _pair(height, width):
    rng = np.random.default_rng(height * width)
    left = rng.integers(0, 255, (height, width, 3), dtype=np.uint8)
    return left, np.roll(left, -3, axis=1)


def test_a_new_size_exports_again_and_a_known_one_reuses_the_cache(tiny, tmp_path,
                                                                   monkeypatch):
    """Two padded sizes, two files; a new estimator of the same weights exports nothing."""
    torch.manual_seed(0)
    onnx = StereoEstimator(None, DRStereoConfig.lite(), backend='onnxruntime',
                           iterations=2, cache_dir=tmp_path)
    assert onnx.weights_sha256 == tiny.weights_sha256
    for height, width in ((64, 64), (70, 60)):  # unpadded, and padded to 96x64
        left, right = _pair(height, width)
        got, want = onnx.estimate(left, right), tiny.estimate(left, right)
        assert got.disparity.shape == (height, width)
        np.testing.assert_allclose(got.disparity, want.disparity, atol=1e-3)
        np.testing.assert_allclose(got.uncertainty, want.uncertainty, atol=1e-4)
    names = sorted(f.name for f in tmp_path.iterdir())
    assert len(names) == 2 and '_64x64_it2_' in names[0] and '_96x64_it2_' in names[1]

    def no_export(*args, **kwargs):
        raise AssertionError('exported although the cache holds this size')

    monkeypatch.setattr('dr_stereo_ros.inference.export.export_onnx', no_export)
    torch.manual_seed(0)
    again = StereoEstimator(None, DRStereoConfig.lite(), backend=Backend.ONNXRUNTIME,
                            iterations=2, cache_dir=tmp_path)
    left, right = _pair(40, 60)
    np.testing.assert_allclose(again.estimate(left, right).disparity,
                               tiny.estimate(left, right).disparity, atol=1e-3)
    assert again.exported_path.name == names[0]
    assert 'onnxruntime (cpu) fp32' in again.describe()


def test_backend_names_and_precisions_are_checked():
    """Enum values or members; unknown names and precisions a runtime lacks are errors."""
    assert Backend.parse('openvino') is Backend.OPENVINO
    assert Backend.parse(Backend.TORCH) is Backend.TORCH
    with pytest.raises(ValueError, match='torch, onnxruntime, openvino'):
        Backend.parse('tensorrt')
    assert backend_precision(Backend.ONNXRUNTIME, 'auto') == 'fp32'
    assert backend_precision(Backend.OPENVINO, 'int8') == 'int8'
    with pytest.raises(ValueError, match='use backend torch for bf16'):
        backend_precision(Backend.ONNXRUNTIME, 'bf16')
    with pytest.raises(ValueError, match='fp32'):
        backend_precision(Backend.ONNXRUNTIME, 'int8')
    with pytest.raises(ValueError, match='use backend torch'):
        StereoEstimator(None, DRStereoConfig.lite(), backend='openvino', precision='fp16')
