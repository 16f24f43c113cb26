"""UEC head, UDR and UDC against hand-computed values."""

import math

from dr_stereo_ros.model.uncertainty import udc_update, udr_update, UncertaintyEstimator
import torch


def test_udr_moves_towards_the_more_certain_probe():
    disp = torch.tensor([[[[10.0, 20.0]]]])

    def uncertainty_of(d):
        # More certain (lower U) at larger disparity: U = 1 - d / 100.
        return 1.0 - d / 100.0

    out = udr_update(disp, uncertainty_of, step=2.0)
    # d + s * (U(d - s) - U(d + s)) = d + 2 * ((1 - (d-2)/100) - (1 - (d+2)/100))
    expected = disp + 2.0 * (4.0 / 100.0)
    assert torch.allclose(out, expected)


def test_udr_with_zero_step_is_identity():
    disp = torch.rand(1, 1, 3, 4)
    assert torch.equal(udr_update(disp, lambda d: d, 0.0), disp)


def test_udc_hand_values():
    disp = torch.tensor([5.0, 5.0, 5.0, 5.0])
    delta = torch.tensor([0.5, 8.0, -8.0, 100.0])
    unc = torch.tensor([0.0, 0.0, 1.0, 0.5])
    m = 4.0
    out = udc_update(disp, delta, unc, m)
    expected = [5.0 + m * math.tanh(0.5 / m),
                5.0 + m * math.tanh(2.0),
                5.0 - m * math.tanh(2.0) * 1.5,
                5.0 + m * math.tanh(25.0) * 1.25]
    assert torch.allclose(out, torch.tensor(expected))
    # A single update is bounded by 1.5 m whatever the raw update.
    assert float((out - disp).abs().max()) <= 1.5 * m


def test_uec_outputs_probabilities_and_has_paper_size():
    head = UncertaintyEstimator(162, (64, 32)).eval()
    assert sum(p.numel() for p in head.parameters()) == 171_137
    with torch.no_grad():
        u = head(torch.randn(2, 162, 5, 7) * 10)
    assert u.shape == (2, 1, 5, 7)
    assert float(u.min()) > 0.0 and float(u.max()) < 1.0
