"""Correlation volume and geometry lookup G_f(d): values, borders, layout, gradients."""

from dr_stereo_ros.model import cost_volume
from dr_stereo_ros.model.cost_volume import (_level_store, _window_lookup, GeometryLookup,
                                             groupwise_correlation_volume)
import numpy as np
import pytest
import torch


def _reference_correlation(left, right, bins, groups):
    """Compute the definition: per disparity, group means of left(x) * right(x - d)."""
    b, c, h, w = left.shape
    lg = left.reshape(b, groups, c // groups, h, w)
    rg = right.reshape(b, groups, c // groups, h, w)
    volume = left.new_zeros((b, groups, bins, h, w))
    for d in range(min(bins, w)):
        volume[:, :, d, :, d:] = (lg[..., d:] * rg[..., :w - d]).mean(dim=2)
    return volume


@pytest.mark.parametrize('bins, width', [(6, 40), (12, 9), (8, 70)])
def test_correlation_volume_matches_its_definition(bins, width, monkeypatch):
    """Across chunk borders (chunk 16 here), in the zero band and for bins > width."""
    monkeypatch.setattr(cost_volume, '_CORRELATION_CHUNK', 16)
    gen = torch.Generator().manual_seed(0)
    left = torch.randn(2, 12, 5, width, generator=gen, dtype=torch.float64)
    right = torch.randn(2, 12, 5, width, generator=gen, dtype=torch.float64)
    volume = groupwise_correlation_volume(left, right, bins, groups=3)
    assert volume.shape == (2, 3, bins, 5, width)
    assert torch.allclose(volume, _reference_correlation(left, right, bins, 3), atol=1e-12)
    d, x = 3, 10 % width
    expected = (left[1, 4:8, 2, x] * right[1, 4:8, 2, x - d]).mean() if x >= d else 0.0
    assert float(volume[1, 1, d, 2, x]) == pytest.approx(float(expected), abs=1e-12)
    assert float(volume[:, :, 5:6, :, :5].abs().max()) == 0.0  # x < d: no match


def test_correlation_volume_layout_precision_and_gradient(monkeypatch):
    gen = torch.Generator().manual_seed(1)
    left = torch.randn(1, 16, 4, 48, generator=gen)
    right = torch.randn(1, 16, 4, 48, generator=gen)
    reference = _reference_correlation(left, right, 10, 4)
    channels_last = groupwise_correlation_volume(
        left.contiguous(memory_format=torch.channels_last),
        right.contiguous(memory_format=torch.channels_last), 10, 4)
    assert channels_last.is_contiguous(memory_format=torch.channels_last_3d)
    assert groupwise_correlation_volume(left, right, 10, 4).is_contiguous()
    assert torch.allclose(channels_last, reference, atol=1e-6)
    bf16 = groupwise_correlation_volume(left.bfloat16(), right.bfloat16(), 10, 4)
    assert bf16.dtype == torch.bfloat16
    assert float((bf16.float() - reference).abs().max()) < 0.05
    monkeypatch.setattr(cost_volume, '_CORRELATION_CHUNK', 4)  # backward across chunks
    inputs = (torch.randn(1, 4, 2, 11, generator=gen, dtype=torch.float64, requires_grad=True),
              torch.randn(1, 4, 2, 11, generator=gen, dtype=torch.float64, requires_grad=True))
    assert torch.autograd.gradcheck(
        lambda a, b: groupwise_correlation_volume(a, b, 5, 2), inputs)
    with pytest.raises(ValueError, match='cannot be split into 3 groups'):
        groupwise_correlation_volume(left, right, 10, 3)


def _reference_sample(row: np.ndarray, position: float) -> float:
    """Linear interpolation with zeros outside the row (grid_sample 'zeros')."""
    x0 = int(np.floor(position))
    frac = position - x0

    def value(i: int) -> float:
        return float(row[i]) if 0 <= i < len(row) else 0.0

    return (1.0 - frac) * value(x0) + frac * value(x0 + 1)


def _lookup_rows(values: torch.Tensor, starts: torch.Tensor, taps: int,
                 levels: int = 1) -> torch.Tensor:
    """
    Window lookup of (N, C, L) values through the pixel-major store.

    Returns (N, K, C, taps), channels before taps as in the values given (the
    lookup itself returns (N, K, taps, C)).
    """
    store, offsets, bounds = _level_store(values.transpose(1, 2), levels, taps)
    return _window_lookup(store, starts, offsets, bounds, taps).transpose(2, 3)


def test_window_lookup_matches_per_tap_interpolation():
    """Every tap equals its own linear interpolation, including across both borders."""
    rng = np.random.default_rng(0)
    values = rng.normal(size=(5, 3, 12)).astype(np.float32)
    starts = np.array([[-6.5], [-0.25], [2.75], [8.5], [11.0]], dtype=np.float32)
    taps = 5
    out = _lookup_rows(torch.from_numpy(values), torch.from_numpy(starts), taps)[:, 0]
    assert out.shape == (5, 3, taps)
    for n in range(5):
        for c in range(3):
            expected = [_reference_sample(values[n, c], starts[n, 0] + k) for k in range(taps)]
            np.testing.assert_allclose(out[n, c].numpy(), expected, rtol=1e-6, atol=1e-6)
    assert np.all(out[0, :, :1].numpy() == 0.0)  # all of tap 0 lies left of the row


def test_level_store_pools_pairs_between_zero_rows():
    """Level 1 is avg_pool1d(2, 2) of level 0, sampled in its own rows; far off, zeros."""
    gen = torch.Generator().manual_seed(3)
    values = torch.randn(4, 2, 11, generator=gen)  # odd length: the last row is dropped
    store, offsets, bounds = _level_store(values.transpose(1, 2), 2, 3)
    pooled = torch.nn.functional.avg_pool1d(values, 2, stride=2)
    # 3 taps: 4 zero rows before, between and after the levels.
    assert store.shape == (4, 4 + 11 + 4 + 5 + 4, 2)
    assert offsets.tolist() == [4, 19] and bounds.tolist() == [[0, 15], [15, 24]]
    torch.testing.assert_close(store[:, 4:15].transpose(1, 2), values, rtol=0, atol=0)
    torch.testing.assert_close(store[:, 19:24].transpose(1, 2), pooled, rtol=1e-6, atol=1e-6)
    for row in (0, 1, 2, 3, 15, 16, 17, 18, 24, 25, 26, 27):
        assert float(store[:, row].abs().max()) == 0.0
    starts = torch.tensor([[1.25, 0.5], [9.5, 3.75], [30.0, -40.0], [-30.0, 40.0]])
    out = _window_lookup(store, starts, offsets, bounds, 3).transpose(2, 3)
    for n in range(4):
        for level, rows in enumerate((values, pooled)):
            for c in range(2):
                expected = [_reference_sample(rows[n, c].numpy(), float(starts[n, level]) + k)
                            for k in range(3)]
                np.testing.assert_allclose(out[n, level, c].numpy(), expected, atol=1e-6)
    assert float(out[2:].abs().max()) == 0.0


def test_lookup_reads_the_volume_and_correlation_at_the_disparity():
    """At an integer disparity the centre taps are the volume and the correlation there."""
    torch.manual_seed(0)
    b, c, d, h, w = 1, 2, 8, 3, 16
    left, right = torch.randn(b, 4, h, w), torch.randn(b, 4, h, w)
    volume = torch.randn(b, c, d, h, w)
    lookup = GeometryLookup(left, right, volume, levels=1, radius=1)
    disp = torch.full((b, 1, h, w), 3.0)
    out = lookup.lookup(disp)
    assert out.shape == (b, lookup.channels, h, w) == (1, 3 * (c + 1), h, w)
    assert out.is_contiguous()  # the layout of the matching features
    # Channel order: c geometry channels x 3 taps, then the correlation's 3 taps.
    for ch in range(c):
        torch.testing.assert_close(out[0, 3 * ch + 1], volume[0, ch, 3])
    x = 7
    corr = (left[0, :, :, x] * right[0, :, :, x - 3]).sum(0)
    torch.testing.assert_close(out[0, 3 * c + 1, :, x], corr)


def test_lookup_follows_the_layout_of_the_features():
    """Channels-last features give channels-last G_f with the same values."""
    torch.manual_seed(1)
    left, right = torch.randn(1, 4, 3, 16), torch.randn(1, 4, 3, 16)
    volume = torch.randn(1, 2, 8, 3, 16)
    disp = torch.rand(1, 1, 3, 16) * 6
    plain = GeometryLookup(left, right, volume, levels=2, radius=2).lookup(disp)
    nhwc = GeometryLookup(left.contiguous(memory_format=torch.channels_last),
                          right.contiguous(memory_format=torch.channels_last), volume,
                          levels=2, radius=2).lookup(disp)
    assert plain.is_contiguous() and nhwc.stride(1) == 1
    torch.testing.assert_close(nhwc, plain, rtol=0, atol=0)


def _grid_sample_lookup(left, right, volume, disp, levels, radius):
    """G_f(disp) by grid_sample (zeros padding, align_corners) over avg-pooled levels."""
    b, c, d, h, w = volume.shape
    geo = volume.permute(0, 3, 4, 1, 2).reshape(b * h * w, c, 1, d)
    corr = torch.einsum('bchx,bchy->bhxy', left, right).reshape(b * h * w, 1, 1, w)
    x = torch.arange(w, dtype=disp.dtype).view(1, 1, w).expand(b, h, w).reshape(-1, 1)
    dd = disp.reshape(-1, 1)
    taps = torch.arange(-radius, radius + 1, dtype=disp.dtype).view(1, -1)
    parts = []
    for i in range(levels):
        for rows, centre in ((geo, dd / 2 ** i), (corr, (x - dd) / 2 ** i)):
            pos = centre + taps
            grid = torch.stack((2 * pos / (rows.shape[-1] - 1) - 1, torch.zeros_like(pos)), -1)
            sampled = torch.nn.functional.grid_sample(
                rows, grid.unsqueeze(1), align_corners=True, padding_mode='zeros')
            parts.append(sampled.reshape(b * h * w, -1))
        geo = torch.nn.functional.avg_pool2d(geo, (1, 2), stride=(1, 2))
        corr = torch.nn.functional.avg_pool2d(corr, (1, 2), stride=(1, 2))
    return torch.cat(parts, 1).view(b, h, w, -1).permute(0, 3, 1, 2)


def test_lookup_equals_grid_sampling_of_the_pooled_levels():
    """Values and gradients against IGEV-style grid_sample, for b=2 and 3 levels."""
    gen = torch.Generator().manual_seed(4)
    b, c, d, h, w = 2, 3, 13, 3, 21  # odd D and W: each level drops a last sample

    def make(*shape):
        return torch.randn(*shape, generator=gen, dtype=torch.float64, requires_grad=True)

    left, right, volume = make(b, 4, h, w), make(b, 4, h, w), make(b, c, d, h, w)
    disp = (torch.rand(b, 1, h, w, generator=gen, dtype=torch.float64) * 20 - 3)
    disp[0, 0, 0, :3] = torch.tensor([1e30, -1e30, 40.0], dtype=torch.float64)
    disp.requires_grad_()
    ours = GeometryLookup(left, right, volume, levels=3, radius=2).lookup(disp)
    reference = _grid_sample_lookup(left, right, volume, disp, levels=3, radius=2)
    assert ours.shape == (b, 3 * 5 * (c + 1), h, w)
    # The lookup runs in fp32 whatever its inputs (here float64 leaves).
    torch.testing.assert_close(ours, reference.float(), rtol=1e-5, atol=1e-5)
    assert float(ours.detach()[0, :, 0, :2].abs().max()) == 0.0  # far outside: zeros
    with torch.no_grad():  # the inference path: window gathers, written in place
        lookup = GeometryLookup(left, right, volume, levels=3, radius=2)
        windows = lookup.lookup(disp)
        torch.testing.assert_close(windows, ours.detach(), rtol=0, atol=0)
        nhwc = GeometryLookup(left.contiguous(memory_format=torch.channels_last),
                              right.contiguous(memory_format=torch.channels_last),
                              volume, levels=3, radius=2).lookup(disp)
        torch.testing.assert_close(nhwc, reference.float(), rtol=1e-5, atol=1e-5)
    weights = torch.randn(ours.shape, generator=gen, dtype=torch.float64)
    inputs = (left, right, volume, disp)
    got = torch.autograd.grad((ours * weights).sum(), inputs)
    want = torch.autograd.grad((reference * weights).sum(), inputs)
    for g, expected in zip(got, want):
        torch.testing.assert_close(g, expected, rtol=1e-4, atol=1e-4)


def test_window_lookup_gradients_match_per_tap_interpolation():
    """Gradients to the values and to the (fractional) start are the interpolation's."""
    torch.manual_seed(2)
    values = torch.randn(4, 2, 10, dtype=torch.float64, requires_grad=True)
    start = torch.tensor([[-1.3], [0.4], [3.7], [7.2]], dtype=torch.float64,
                         requires_grad=True)

    def per_tap(v: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
        padded = torch.nn.functional.pad(v, (8, 8))  # zeros outside the row
        pos = s + 8 + torch.arange(3, dtype=s.dtype)
        x0 = torch.floor(pos)
        frac = (pos - x0).unsqueeze(1)
        idx = x0.long().unsqueeze(1).expand(-1, v.shape[1], -1)
        return (padded.gather(2, idx) * (1 - frac) + padded.gather(2, idx + 1) * frac)

    def lookup(v: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
        return _lookup_rows(v, s, 3)[:, 0]

    torch.testing.assert_close(lookup(values, start), per_tap(values, start))
    assert torch.autograd.gradcheck(lookup, (values, start))
    weights = torch.randn(4, 2, 3, dtype=torch.float64)
    grads = torch.autograd.grad((lookup(values, start) * weights).sum(), (values, start))
    expected = torch.autograd.grad((per_tap(values, start) * weights).sum(),
                                   (values, start))
    for got, want in zip(grads, expected):
        torch.testing.assert_close(got, want)


def test_bf16_inference_lookup_uses_bf16_stores_close_to_fp32():
    """bf16 stores when asked for and nothing needs a gradient; fp32 otherwise."""
    gen = torch.Generator().manual_seed(5)
    b, c, d, h, w = 1, 8, 24, 4, 40
    left = torch.randn(b, 16, h, w, generator=gen).bfloat16()
    right = torch.randn(b, 16, h, w, generator=gen).bfloat16()
    volume = torch.randn(b, c, d, h, w, generator=gen).bfloat16()
    disp = torch.rand(b, 1, h, w, generator=gen) * 30 - 2
    with torch.no_grad():
        low = GeometryLookup(left, right, volume, levels=2, radius=4, bf16_stores=True)
        assert GeometryLookup(left, right, volume, levels=2, radius=4).dtype == torch.float32
        exact = GeometryLookup(left.float(), right.float(), volume.float(), levels=2,
                               radius=4)
        got, want = low.lookup(disp), exact.lookup(disp)
    assert low.dtype == got.dtype == torch.bfloat16 and want.dtype == torch.float32
    # bf16 rounding of the correlation, the weights and the result: about 2**-8 of
    # the values' scale (the correlation sums 16 products, so it is ~4 times larger).
    scale = want.abs().amax(dim=(0, 2, 3), keepdim=True).clamp_min(1.0)
    assert float(((got.float() - want) / scale).abs().max()) < 0.02
    assert float(((got.float() - want) / scale).abs().mean()) < 0.002
    trained = GeometryLookup(left, right, volume.requires_grad_(), levels=2, radius=4,
                             bf16_stores=True)
    assert trained.dtype == torch.float32 and trained.lookup(disp).dtype == torch.float32


def test_level_store_casts_on_the_way_in():
    """A permuted fp32 view goes into a bf16 store; its pooled level is the pairs' mean."""
    values = torch.arange(2 * 6 * 3, dtype=torch.float32).view(2, 3, 6).transpose(1, 2)
    store, offsets, bounds = _level_store(values, 2, 1, torch.bfloat16)
    assert store.dtype == torch.bfloat16 and store.shape == (2, 2 + 6 + 2 + 3 + 2, 3)
    torch.testing.assert_close(store[:, 2:8].float(), values)
    torch.testing.assert_close(store[:, 10:13].float(), 0.5 * (values[:, 0::2] + values[:, 1::2]))
    assert float(store[:, [0, 1, 8, 9, 13, 14]].abs().max()) == 0.0


def test_window_gather_and_row_gather_read_the_same_values():
    """Inference gathers whole windows, training one row at a time: equal values."""
    gen = torch.Generator().manual_seed(11)
    values = torch.randn(6, 3, 20, generator=gen)
    # Starts inside, across both borders, far outside and NaN-free extremes.
    starts = torch.tensor([[-30.0, 2.5], [-4.75, 7.25], [0.0, 9.5], [15.5, -2.0],
                           [18.25, 1e6], [-1e6, 3.0]])
    with torch.no_grad():
        windows = _lookup_rows(values, starts, 5, levels=2)
    rows = _lookup_rows(values.clone().requires_grad_(), starts, 5, levels=2)
    assert rows.requires_grad
    torch.testing.assert_close(windows, rows.detach(), rtol=0, atol=0)
    assert float(windows[0, 0].abs().max()) == 0.0  # wholly left of level 0
    assert float(windows[4, 1].abs().max()) == 0.0  # wholly right of level 1


def test_band_view_equals_the_strided_window_it_replaced():
    """``_band`` (reshapes and slices) reads what ``as_strided`` read, t = 1 included."""
    gen = torch.Generator().manual_seed(6)
    for t, span in ((32, 48), (8, 3), (1, 5), (2, 1)):
        products = torch.randn(3, t, t + span - 1, generator=gen)
        s_r, s_i, s_j = products.stride()
        strided = products.as_strided((3, t, span), (s_r, s_i - s_j, s_j),
                                      products.storage_offset() + (t - 1) * s_j)
        torch.testing.assert_close(cost_volume._band(products, span), strided,
                                   rtol=0, atol=0)


@pytest.mark.parametrize('channels_last', [False, True])
def test_traced_paths_equal_the_eager_ones(monkeypatch, channels_last):
    """What an ONNX export records (concatenations, row gathers) equals eager inference."""
    gen = torch.Generator().manual_seed(7)
    b, c, d, h, w = 1, 2, 12, 3, 20
    layout = torch.channels_last if channels_last else torch.contiguous_format
    left = torch.randn(b, 8, h, w, generator=gen).contiguous(memory_format=layout)
    right = torch.randn(b, 8, h, w, generator=gen).contiguous(memory_format=layout)
    volume = torch.randn(b, c, d, h, w, generator=gen)
    disp = torch.rand(b, 1, h, w, generator=gen) * 16 - 2

    def run():
        with torch.no_grad():
            corr = [groupwise_correlation_volume(left, right, bins, 4) for bins in (6, 24)]
            lookup = GeometryLookup(left, right, volume, levels=2, radius=2).lookup(disp)
        return corr + [lookup]

    monkeypatch.setattr(cost_volume, '_CORRELATION_CHUNK', 8)
    eager = run()
    monkeypatch.setattr(cost_volume, 'tracing', lambda: True)
    traced = run()
    for got, want in zip(traced, eager):
        assert got.stride() == want.stride()
        torch.testing.assert_close(got, want, rtol=0, atol=0)
