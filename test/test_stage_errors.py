"""Per-stage errors: hand-made maps with known errors."""

from dr_stereo_ros.stage_errors import format_stage_table, StageErrors
import numpy as np
import pytest


def test_scores_per_stage_in_order_with_signed_median():
    gt = np.full((2, 4), 10.0)
    valid = np.ones((2, 4), bool)
    valid[1, 3] = False  # not counted
    init = gt + np.array([[0.5, 1.5, 2.5, -0.5], [-1.5, 0.0, 0.2, 99.0]])
    later = gt - 0.25
    scores = StageErrors()
    scores.add({'init': init, 'update 1': later}, gt, valid)
    scores.add({'init': gt + 3.0, 'update 1': gt}, gt, valid)
    out = scores.scores()
    assert list(out) == ['init', 'update 1']
    first = np.abs([0.5, 1.5, 2.5, -0.5, -1.5, 0.0, 0.2])
    assert out['init'].epe == pytest.approx((first.sum() + 7 * 3.0) / 14)
    assert out['init'].bad1 == pytest.approx((3 + 7) / 14)
    assert out['init'].bad2 == pytest.approx((1 + 7) / 14)
    assert out['update 1'].epe == pytest.approx(7 * 0.25 / 14)
    assert out['update 1'].bad1 == 0.0
    # The median keeps every 4th counted pixel of each pair: (-0.25, -0.25, 0, 0).
    assert out['update 1'].median_error == pytest.approx(-0.125)
    table = format_stage_table(out)
    assert '| update 1 | 0.125 | 0.00 | 0.00 | -0.125 |' in table


def test_a_stage_of_another_shape_is_refused():
    with pytest.raises(ValueError, match='shape'):
        StageErrors().add({'init': np.zeros((2, 2))}, np.zeros((2, 3)), np.ones((2, 3), bool))
