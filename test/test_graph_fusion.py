"""oneDNN graph fusion: when it is used, that it computes the same, and its fallback."""

from dr_stereo_ros.inference import graph_fusion
from dr_stereo_ros.inference import StereoEstimator
from dr_stereo_ros.inference.graph_fusion import (fuse_graphs, FUSED_SUBNETWORKS, FusedGraph,
                                                  resolve_graph_fusion)
from dr_stereo_ros.model import DRStereo, DRStereoConfig
from dr_stereo_ros.model.checkpoint import save_checkpoint
import numpy as np
import pytest
import torch
from torch import nn

CPU = torch.device('cpu')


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
    assert [key[0][0][-2:] for key in fused.graphs] == [(20, 24), (8, 8)]


def test_fused_graph_runs_eagerly_with_gradients_and_after_a_failed_trace():
    """Training-style calls bypass the graph; an untraceable module warns once."""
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

    broken = FusedGraph(ReturnsAnInt().eval(), 'broken')
    with torch.inference_mode():
        with pytest.warns(RuntimeWarning, match="graph fusion of 'broken' failed"):
            out = broken(torch.ones(1, 1, 2, 2))
        assert broken.failed and out['count'] == 1
        assert broken(torch.ones(1, 1, 2, 2))['count'] == 1  # no second warning


def test_fuse_graphs_wraps_the_named_subnetworks_once():
    model = DRStereo(DRStereoConfig.lite()).eval()
    assert fuse_graphs(model) == len(FUSED_SUBNETWORKS)
    assert all(isinstance(getattr(model, name), FusedGraph) for name in FUSED_SUBNETWORKS)
    assert fuse_graphs(model) == 0
    assert not isinstance(model.cost_agg, FusedGraph)
    assert not isinstance(model.update_block, FusedGraph)


def test_fused_estimator_gives_the_eager_estimate(tmp_path):
    """The default CPU bf16 estimator fuses; its output is eager bf16's to rounding."""
    torch.manual_seed(0)
    weights = save_checkpoint(tmp_path / 'w.pt', DRStereo(DRStereoConfig.lite()))
    rng = np.random.default_rng(1)
    left = rng.integers(0, 256, (64, 96, 3), dtype=np.uint8)
    right = np.roll(left, -4, axis=1)
    runs = {}
    for fusion in (False, None):
        estimator = StereoEstimator(weights, device='cpu', precision='bf16', iterations=2,
                                    graph_fusion=fusion)
        assert estimator.graph_fusion is (fusion is None)
        assert ('fused graphs' in estimator.describe()) is (fusion is None)
        for _ in range(2):
            runs[fusion] = estimator.estimate(left, right)
        wrappers = [m for m in estimator.model.modules() if isinstance(m, FusedGraph)]
        assert len(wrappers) == (len(FUSED_SUBNETWORKS) if fusion is None else 0)
        assert all(w.graphs and not w.failed for w in wrappers)  # every stack fused
    eager, fused = runs[False], runs[None]
    assert np.abs(fused.disparity - eager.disparity).max() < 0.25
    assert np.abs(fused.uncertainty - eager.uncertainty).max() < 0.025
    assert not StereoEstimator(weights, device='cpu', precision='fp32').graph_fusion


def test_failed_trace_falls_back_under_the_callers_autocast(monkeypatch):
    """fp32 images into a bf16 stack: the eager fallback still gets autocast's casts."""
    stack = _conv_stack()
    fused = FusedGraph(stack, 'stack')

    def refuse(module, inputs):
        raise RuntimeError('no graph today')

    monkeypatch.setattr(graph_fusion, '_trace', refuse)
    x = torch.randn(1, 3, 12, 12) * 50
    with torch.inference_mode(), torch.autocast('cpu', dtype=torch.bfloat16):
        with pytest.warns(RuntimeWarning, match='no graph today'):
            got = fused(x)
        want = stack(x)
    assert fused.failed and torch.equal(got, want)
