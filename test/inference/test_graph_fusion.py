"""oneDNN graph fusion: when it is used, that it computes the same, and its fallback."""

from contextlib import contextmanager
import logging
import re
import warnings

import cv2
from dr_stereo_ros.inference import BUNDLED_WEIGHTS, graph_fusion
from dr_stereo_ros.inference import StereoEstimator
from dr_stereo_ros.inference.graph_fusion import (fuse_graphs, FUSED_KEEPING_DTYPES,
                                                  FUSED_SUBNETWORKS, FusedGraph,
                                                  fusion_fallbacks, resolve_graph_fusion)
from dr_stereo_ros.model import DRStereo, DRStereoConfig
import numpy as np
import pytest
import torch
from torch import nn

CPU = torch.device('cpu')


@contextmanager
def _logged_once(caplog, pattern):
    """Expect one INFO line matching ``pattern`` from the fusion module in the block."""
    caplog.clear()
    with caplog.at_level(logging.INFO, logger=graph_fusion.__name__):
        yield
    lines = [r.getMessage() for r in caplog.records if re.search(pattern, r.getMessage())]
    assert len(lines) == 1 and all(r.levelno == logging.INFO for r in caplog.records)


def test_auto_fuses_cpu_bf16_only_and_refuses_other_cases():
    """None fuses CPU bf16 only; forcing it on elsewhere is an error a user can act on."""
    assert resolve_graph_fusion(None, CPU, 'bf16') is True
    assert resolve_graph_fusion(None, CPU, 'fp32') is False
    assert resolve_graph_fusion(None, torch.device('cuda'), 'bf16') is False
    assert resolve_graph_fusion(False, CPU, 'bf16') is False
    with pytest.raises(ValueError, match='bf16 on the CPU only'):
        resolve_graph_fusion(True, CPU, 'fp32')


def _conv_stack() -> nn.Module:
    torch.manual_seed(0)
    stack = nn.Sequential(nn.Conv2d(3, 16, 3, padding=1), nn.ReLU6(),
                          nn.Conv2d(16, 8, 1), nn.LeakyReLU(0.1))
    return stack.eval().to(torch.bfloat16).to(memory_format=torch.channels_last)


def test_fused_graph_equals_eager_bf16_and_keeps_one_graph_per_size(monkeypatch):
    """Eager bf16's values from the first call on, and one graph per input size."""
    stack = _conv_stack()
    fused = FusedGraph(stack, 'stack')
    monkeypatch.setattr(graph_fusion, 'MAX_GRAPHS', 2)
    for size in ((20, 24), (16, 40), (20, 24), (8, 8)):
        x = torch.randn(2, 3, *size) * 50
        with torch.inference_mode():
            got = fused(x)
            assert torch.equal(fused(x), got)  # the first call is the fused graph's too
            with torch.autocast('cpu', dtype=torch.bfloat16):
                want = stack(x)
        assert got.dtype == want.dtype == torch.bfloat16
        scale = float(want.float().abs().max())
        assert float((got.float() - want.float()).abs().max()) <= 0.02 * scale
    assert not fused.failed
    # (20, 24) was used again after (16, 40): the least recently used is dropped.
    # Keys: ('tuple', (shape, strides, dtype, device)) of the one argument.
    assert [key[1][0][-2:] for key in fused.graphs] == [(20, 24), (8, 8)]


def test_fused_graph_runs_eagerly_with_gradients_and_after_a_failed_trace(caplog):
    """Training-style calls bypass the graph; an untraceable module logs once."""
    stack = _conv_stack().float()
    fused = FusedGraph(stack, 'stack')
    x = torch.randn(1, 3, 8, 8, requires_grad=True)
    fused(x).sum().backward()
    assert x.grad is not None and not fused.graphs

    class ReturnsAnInt(nn.Module):
        def forward(self, x):
            return {'x': x, 'count': 1}

    training = FusedGraph(_conv_stack().train(), 'training')  # bf16: it could trace
    with torch.inference_mode(), torch.autocast('cpu', dtype=torch.bfloat16):
        training(torch.randn(1, 3, 8, 8))
    assert not training.graphs and not training.failed  # training mode runs eagerly

    class TakesAnInt(nn.Module):
        def forward(self, x, count):
            return x * count

    untraceable_arguments = FusedGraph(TakesAnInt().eval(), 'takes_an_int')
    with torch.inference_mode():
        assert float(untraceable_arguments(torch.ones(1, 1, 2, 2), 3).sum()) == 12.0
    assert not untraceable_arguments.graphs and not untraceable_arguments.failed

    broken = FusedGraph(ReturnsAnInt().eval(), 'broken')
    with torch.inference_mode():
        with _logged_once(caplog, "graph fusion of 'broken' failed"):
            out = broken(torch.ones(1, 1, 2, 2))
        assert broken.failed and out['count'] == 1
        assert broken(torch.ones(1, 1, 2, 2))['count'] == 1  # no second log line


def test_a_graph_that_computes_differently_runs_eagerly(monkeypatch, caplog):
    """A miscompiled fusion (outputs off by more than the tolerance) logs and falls back."""
    stack = _conv_stack()
    x = torch.randn(1, 3, 8, 8) * 50
    bf16 = torch.autocast('cpu', dtype=torch.bfloat16)  # as the estimator calls it
    with torch.inference_mode(), bf16:
        want = stack(x)
    real_trace = graph_fusion._trace

    def off_by(factor):
        def trace(module, inputs):
            graph = real_trace(module, inputs)
            return lambda *args: graph(*args) * factor
        return trace

    monkeypatch.setattr(graph_fusion, '_trace', off_by(1.01))  # rounding: kept
    close = FusedGraph(stack, 'close')
    with torch.inference_mode(), bf16:
        assert float((close(x).float() - want.float()).abs().max()) > 0
    assert close.graphs and not close.failed
    monkeypatch.setattr(graph_fusion, '_trace', off_by(1.2))
    wrong = FusedGraph(stack, 'wrong')
    with torch.inference_mode(), bf16:
        with _logged_once(caplog, "fusion of 'wrong' computes differently"):
            got = wrong(x)
        assert torch.equal(got, want) and wrong.failed and not wrong.graphs
        assert torch.equal(wrong(x), want)  # eager from then on, no second log line


def test_mismatch_is_relative_to_the_eager_scale_and_checks_the_structure():
    want = (torch.tensor([10.0, -20.0]), torch.tensor([1, 2]))
    assert graph_fusion._mismatch((torch.tensor([10.0, -19.0]), torch.tensor([1, 2])),
                                  want) == pytest.approx(0.05)
    assert graph_fusion._mismatch((torch.tensor([10.0, -20.0]), torch.tensor([1, 3])),
                                  want) == float('inf')
    assert graph_fusion._mismatch((torch.tensor([10.0, -20.0]),), want) == float('inf')
    assert graph_fusion._mismatch((torch.zeros(3), torch.tensor([1, 2])),
                                  want) == float('inf')
    assert graph_fusion._mismatch((torch.tensor([10.0, -20.0], dtype=torch.bfloat16),
                                   torch.tensor([1, 2])), want) == float('inf')
    nan = float('nan')
    assert graph_fusion._mismatch((torch.tensor([nan, -20.0]), torch.tensor([1, 2])),
                                  want) == float('inf')
    assert graph_fusion._mismatch(torch.tensor([nan, 1.0]), torch.tensor([nan, 1.0])) == 0


def _fused_count(model: nn.Module) -> int:
    """Return how many of the fusable sub-networks ``model`` has (the cue is optional)."""
    names = FUSED_SUBNETWORKS + FUSED_KEEPING_DTYPES
    return sum(getattr(model, name, None) is not None for name in names)


def test_fuse_graphs_wraps_the_named_subnetworks_once():
    names = FUSED_SUBNETWORKS + FUSED_KEEPING_DTYPES
    model = DRStereo(DRStereoConfig.lite()).eval()
    assert model.uec_image is None and fuse_graphs(model) == len(names) - 1
    assert all(isinstance(getattr(model, name), FusedGraph) for name in names
               if name != 'uec_image')
    assert fuse_graphs(model) == 0
    assert not isinstance(model.cost_agg, FusedGraph)
    assert model.cnet.cast_inputs and not model.update_block.cast_inputs
    with_cue = DRStereo(DRStereoConfig.lite().with_overrides(uec_image_channels=8)).eval()
    assert fuse_graphs(with_cue) == len(names) == _fused_count(with_cue)
    assert isinstance(with_cue.uec_image, FusedGraph)


def test_the_uncertainty_head_fuses_with_its_image_term():
    """The UEC's two inputs (G_f features and the cue's term) trace as one graph."""
    torch.manual_seed(0)
    model = DRStereo(DRStereoConfig.lite().with_overrides(uec_image_channels=8)).eval()
    head = model.uec.to(torch.bfloat16).to(memory_format=torch.channels_last)
    fused = FusedGraph(head, 'uec')
    geo = torch.randn(2, model.config.geo_channels, 12, 16)
    term = torch.randn(1, model.config.uec_dims[0], 12, 16)
    with torch.inference_mode():
        got = fused(geo, term)
        with torch.autocast('cpu', dtype=torch.bfloat16):
            want = head(geo, term)
            plain = head(geo)
    assert fused.graphs and not fused.failed
    assert float((got.float() - want.float()).abs().max()) <= 0.02
    assert float((want.float() - plain.float()).abs().max()) > 0.05  # the term counts


def test_fused_estimator_gives_the_eager_estimate():
    """
    The default CPU bf16 estimator fuses; its output is eager bf16's to rounding.

    With the bundled weights, on a textured pair 4 px apart, where one bf16 step of
    the disparity is 1/64 px (a randomly initialised network answers near the top
    of the range instead, where it is 0.5 px).
    """
    rng = np.random.default_rng(1)
    left = cv2.GaussianBlur(rng.integers(0, 256, (64, 96, 3), dtype=np.uint8), (3, 3), 0)
    right = np.roll(left, -4, axis=1)
    runs = {}
    for fusion in (False, None):
        estimator = StereoEstimator(BUNDLED_WEIGHTS, device='cpu', precision='bf16',
                                    iterations=2, graph_fusion=fusion)
        assert estimator.graph_fusion is (fusion is None)
        assert ('fused graphs' in estimator.describe()) is (fusion is None)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter('always', RuntimeWarning)
            for _ in range(2):
                runs[fusion] = estimator.estimate(left, right)
        wrappers = [m for m in estimator.model.modules() if isinstance(m, FusedGraph)]
        assert len(wrappers) == (_fused_count(estimator.model) if fusion is None else 0)
        # Every stack traces and fuses; one that this CPU's oneDNN computes differently
        # from eager (seen: the context encoder on AVX512-BF16) runs eagerly, as warned.
        differs = list(fusion_fallbacks(estimator.model).values())
        assert not [m for m in differs if 'failed, running it eagerly' in m]
        assert not [w for w in caught if 'graph fusion' in str(w.message)]  # logged, not warned
        for wrapper in wrappers:
            assert wrapper.failed is any(f"'{wrapper.name}'" in m for m in differs)
            assert bool(wrapper.graphs) is not wrapper.failed
        assert {wrapper.name for wrapper in wrappers if wrapper.failed} <= {'cnet'}, differs
    eager, fused = runs[False], runs[None]
    assert abs(float(np.median(eager.disparity[:, 8:-8])) - 4.0) < 0.5
    difference = np.abs(fused.disparity - eager.disparity)
    assert difference.max() < 0.25 and difference.mean() < 0.05
    assert np.abs(fused.uncertainty - eager.uncertainty).max() < 0.05
    assert not StereoEstimator(BUNDLED_WEIGHTS, device='cpu', precision='fp32').graph_fusion


def test_failed_trace_falls_back_under_the_callers_autocast(monkeypatch, caplog):
    """fp32 images into a bf16 stack: the eager fallback still gets autocast's casts."""
    stack = _conv_stack()
    fused = FusedGraph(stack, 'stack')

    def refuse(module, inputs):
        raise RuntimeError('no graph today')

    monkeypatch.setattr(graph_fusion, '_trace', refuse)
    x = torch.randn(1, 3, 12, 12) * 50
    with torch.inference_mode(), torch.autocast('cpu', dtype=torch.bfloat16):
        with _logged_once(caplog, 'no graph today'):
            got = fused(x)
        want = stack(x)
    assert fused.failed and torch.equal(got, want)


def test_fused_update_keeps_the_fp32_hidden_state_and_eager_values():
    """The GRU update fused as it is: fp32 states stay fp32, values are eager bf16's."""
    torch.manual_seed(3)
    config = DRStereoConfig.lite()
    model = DRStereo(config).eval().to(torch.bfloat16)
    update = model.update_block
    h, w = 8, 12
    hidden = [torch.randn(1, config.hidden_dims[0], h, w),
              torch.randn(1, config.hidden_dims[1], h // 2, w // 2)]
    context = [tuple(torch.randn(1, config.hidden_dims[i], h >> i, w >> i).bfloat16()
                     for _ in range(3)) for i in range(2)]
    geo = torch.randn(1, config.geo_channels, h, w).bfloat16()
    disp = torch.rand(1, 1, h, w) * 20
    fused = FusedGraph(update, 'update_block', cast_inputs=False)
    with torch.inference_mode():
        got_hidden, got_mask, got_delta = fused(hidden, context, geo, disp)
        with torch.autocast('cpu', dtype=torch.bfloat16):
            want_hidden, want_mask, want_delta = update(hidden, context, geo, disp)
    assert fused.graphs and not fused.failed
    assert [t.dtype for t in got_hidden] == [torch.float32, torch.float32]
    assert got_mask.dtype == want_mask.dtype == torch.bfloat16
    for got, want in zip(got_hidden + [got_mask, got_delta],
                         want_hidden + [want_mask, want_delta]):
        scale = float(want.float().abs().max())
        assert float((got.float() - want.float()).abs().max()) <= 0.03 * scale
