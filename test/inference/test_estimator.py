"""StereoEstimator: input handling, sizes, errors and downscaling."""

from dr_stereo_ros.inference import StereoEstimator
from dr_stereo_ros.model import DRStereo, DRStereoConfig, DRStereoOutput
from dr_stereo_ros.model.checkpoint import save_checkpoint
import numpy as np
import pytest
import torch


@pytest.fixture(scope='module')
def estimator():
    torch.manual_seed(0)
    return StereoEstimator(config=DRStereoConfig.lite(), device='cpu', iterations=2)


def _image(h, w, channels=3, seed=0):
    rng = np.random.default_rng(seed)
    shape = (h, w, channels) if channels else (h, w)
    return rng.integers(0, 256, shape, dtype=np.uint8)


def test_odd_size_rgb_gives_input_sized_maps(estimator):
    left = _image(97, 131)
    result = estimator.estimate(left, np.roll(left, -4, axis=1))
    assert result.disparity.shape == (97, 131) and result.disparity.dtype == np.float32
    assert result.uncertainty.shape == (97, 131) and result.uncertainty.dtype == np.float32
    assert float(result.disparity.min()) >= 0.0
    assert 0.0 <= float(result.uncertainty.min()) <= float(result.uncertainty.max()) <= 1.0
    assert set(result.timings) == {'preprocess', 'network', 'postprocess', 'total'}
    assert result.timings['total'] >= result.timings['network'] > 0


def test_mono_input_equals_gray_replicated_rgb(estimator):
    mono = _image(40, 70, channels=0)
    a = estimator.estimate(mono, mono)
    b = estimator.estimate(np.repeat(mono[..., None], 3, 2), np.repeat(mono[..., None], 3, 2))
    c = estimator.estimate(mono[..., None], mono[..., None])
    assert np.array_equal(a.disparity, b.disparity)
    assert np.array_equal(a.disparity, c.disparity)


def test_downscaled_inference_returns_input_resolution(estimator):
    left = _image(96, 128)
    estimator.downscale = 0.5
    try:
        result = estimator.estimate(left, left)
    finally:
        estimator.downscale = 1.0
    assert result.disparity.shape == (96, 128)


class _ColumnModel(torch.nn.Module):
    """Stub network: disparity = column index + 10, uncertainty = row index / 100."""

    def __init__(self):
        super().__init__()
        self.inputs = []

    def forward(self, left, right, iters=None):
        self.inputs.append(left.clone())
        b, _, h, w = left.shape
        disp = torch.arange(w, dtype=torch.float32).expand(b, 1, h, w) + 10.0
        unc = (torch.arange(h, dtype=torch.float32) / 100.0).view(1, 1, h, 1).expand(b, 1, h, w)
        return DRStereoOutput(disparity=disp, uncertainty=unc)


def test_padding_is_edge_replicated_and_cropped_away():
    estimator = StereoEstimator(config=DRStereoConfig.lite(), device='cpu', precision='fp32')
    estimator.model = _ColumnModel()
    left = _image(37, 45)
    result = estimator.estimate(left, left)
    seen = estimator.model.inputs[0]
    assert tuple(seen.shape) == (1, 3, 64, 64)  # padded right/bottom to multiples of 32
    torch.testing.assert_close(seen[..., :37, :45], torch.from_numpy(
        left.astype(np.float32)).permute(2, 0, 1)[None])
    torch.testing.assert_close(seen[..., 40, :45], seen[..., 36, :45])  # bottom rows repeat
    torch.testing.assert_close(seen[..., :37, 60], seen[..., :37, 44])  # right columns too
    torch.testing.assert_close(seen[..., 50, 60], seen[..., 36, 44])  # and the corner
    # The padded copy keeps the image's own pixel-interleaved layout.
    assert seen.is_contiguous(memory_format=torch.channels_last)
    np.testing.assert_allclose(result.disparity, np.arange(45) + 10.0 + np.zeros((37, 1)))
    np.testing.assert_allclose(result.uncertainty, np.arange(37)[:, None] / 100.0
                               + np.zeros((1, 45)), atol=1e-6)


class _OvershootModel(_ColumnModel):
    """Stub whose uncertainty leaves [0, 1] (as bf16 rounding or a bad head could)."""

    def forward(self, left, right, iters=None):
        out = super().forward(left, right, iters)
        h = left.shape[-2]
        out.uncertainty = torch.linspace(-0.5, 1.5, h).view(1, 1, h, 1).expand_as(
            out.uncertainty).clone()
        out.disparity = out.disparity - 20.0  # negative disparities stay as they are
        return out


def test_uncertainty_is_clamped_to_unit_range_and_disparity_is_not():
    """U outside [0, 1] is clamped to it exactly; a negative disparity is kept."""
    estimator = StereoEstimator(config=DRStereoConfig.lite(), device='cpu', precision='fp32')
    estimator.model = _OvershootModel()
    result = estimator.estimate(_image(64, 32), _image(64, 32))
    expected = np.clip(np.linspace(-0.5, 1.5, 64), 0.0, 1.0)[:, None] + np.zeros((1, 32))
    np.testing.assert_allclose(result.uncertainty, expected, atol=1e-6)
    assert result.uncertainty.min() == 0.0 and result.uncertainty.max() == 1.0
    np.testing.assert_allclose(result.disparity[0], np.arange(32) - 10.0)


def test_downscaled_disparity_is_rescaled_to_input_pixels():
    """At downscale 0.5 the network sees half-size images; its disparity doubles."""
    estimator = StereoEstimator(config=DRStereoConfig.lite(), device='cpu', precision='fp32',
                                downscale=0.5)
    estimator.model = _ColumnModel()
    result = estimator.estimate(_image(64, 128), _image(64, 128, seed=1))
    assert tuple(estimator.model.inputs[0].shape) == (1, 3, 32, 64)
    assert result.disparity.shape == (64, 128)
    # Column c of the 64-wide run is disparity c + 10 there, 2 * (c + 10) here; the
    # bilinear resize puts input column x at run column (x + 0.5) / 2 - 0.5.
    x = np.arange(128)
    expected = 2.0 * (np.clip((x + 0.5) / 2.0 - 0.5, 0, 63) + 10.0)
    np.testing.assert_allclose(result.disparity[10], expected, atol=1e-4)
    np.testing.assert_allclose(result.disparity[0], result.disparity[63])


@pytest.mark.parametrize('left,right,match', [
    (np.zeros((10, 12, 3), np.uint8), np.zeros((10, 14, 3), np.uint8), 'differ in shape'),
    (np.zeros((10, 12, 3), np.float32), np.zeros((10, 12, 3), np.float32), 'dtype'),
    (np.zeros((10, 12, 4), np.uint8), np.zeros((10, 12, 4), np.uint8), 'shape'),
    (np.zeros((0, 12, 3), np.uint8), np.zeros((0, 12, 3), np.uint8), 'empty'),
    ([[1, 2]], [[1, 2]], 'numpy array'),
])
def test_bad_inputs_raise_value_error(estimator, left, right, match):
    with pytest.raises(ValueError, match=match):
        estimator.estimate(left, right)


def test_settings_are_validated(estimator):
    with pytest.raises(ValueError, match='iterations'):
        estimator.iterations = 0
    with pytest.raises(ValueError, match='downscale'):
        estimator.downscale = 1.5
    with pytest.raises(ValueError, match='precision'):
        StereoEstimator(precision='int3')
    with pytest.raises(ValueError, match='fp16'):
        StereoEstimator(device='cpu', precision='fp16')


def test_checkpoint_loading_and_description(tmp_path):
    torch.manual_seed(5)
    model = DRStereo(DRStereoConfig.lite())
    path = save_checkpoint(tmp_path / 'w.pt', model, metadata={'steps': 1})
    est = StereoEstimator(path, device='cpu', precision='fp32', iterations=1)
    assert est.metadata == {'steps': 1}
    assert 'w.pt' in est.describe() and 'cpu' in est.describe()
    left = _image(32, 32)
    direct = est.estimate(left, left).disparity
    with torch.no_grad():
        ref = model.eval()(torch.from_numpy(left).permute(2, 0, 1)[None].float(),
                           torch.from_numpy(left).permute(2, 0, 1)[None].float(),
                           iters=1).disparity[0, 0].numpy()
    assert np.allclose(direct, ref, atol=1e-5)


def test_bf16_on_cpu_casts_the_weights_once_and_stays_close_to_fp32(tmp_path):
    torch.manual_seed(0)
    path = save_checkpoint(tmp_path / 'w.pt', DRStereo(DRStereoConfig.lite()))
    fp32 = StereoEstimator(path, device='cpu', precision='fp32', iterations=2)
    bf16 = StereoEstimator(path, device='cpu', precision='bf16', iterations=2)
    assert bf16.precision == 'bf16' and fp32.precision == 'fp32'
    # Every applied BatchNorm is folded; the one IGEV owns but never applies is left,
    # in fp32 like any BatchNorm the cast meets.
    norms = [m for m in bf16.model.modules()
             if isinstance(m, torch.nn.modules.batchnorm._BatchNorm)]
    assert norms == [bf16.model.cost_agg.conv1_up.bn]
    convs = [m for m in bf16.model.modules() if isinstance(m, torch.nn.Conv2d)]
    assert norms and all(m.weight.dtype == m.running_var.dtype == torch.float32
                         for m in norms)
    assert convs and all(m.weight.dtype == torch.bfloat16 for m in convs)
    assert {p.dtype for p in fp32.model.parameters()} == {torch.float32}
    left = _image(64, 64)
    right = np.roll(left, -3, axis=1)
    a = fp32.estimate(left, right)
    b = bf16.estimate(left, right)
    assert b.disparity.dtype == np.float32 and np.isfinite(b.disparity).all()
    assert float(np.abs(b.uncertainty - a.uncertainty).mean()) < 0.05
    assert float(np.abs(b.disparity - a.disparity).mean()) < 0.5
    with pytest.raises(AttributeError):
        bf16.precision = 'fp32'  # fixed at construction: the weights were cast


def test_auto_precision_follows_the_cpu(monkeypatch):
    from dr_stereo_ros.inference import devices
    cpu = torch.device('cpu')
    monkeypatch.setattr(devices, 'cpu_has_fast_bf16', lambda: True)
    assert devices.resolve_precision('auto', cpu) == 'bf16'
    monkeypatch.setattr(devices, 'cpu_has_fast_bf16', lambda: False)
    assert devices.resolve_precision('auto', cpu) == 'fp32'
    assert devices.resolve_precision('bf16', cpu) == 'bf16'


@pytest.mark.parametrize('flags, expected', [
    ('fpu sse avx512f amx_bf16 amx_tile', True),
    ('fpu sse avx512f avx512_bf16', True),
    ('fpu sse avx2 avx512f', False),
])
def test_fast_bf16_is_read_from_the_cpu_flags(tmp_path, flags, expected):
    from dr_stereo_ros.inference.devices import cpu_has_fast_bf16
    info = tmp_path / 'cpuinfo'
    info.write_text(f'processor\t: 0\nflags\t\t: {flags}\n')
    assert cpu_has_fast_bf16.__wrapped__(info) is expected
    assert cpu_has_fast_bf16.__wrapped__(tmp_path / 'missing') is False
