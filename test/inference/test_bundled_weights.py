"""
The weights shipped in ``dr_stereo_ros/weights``: they load and beat SGBM on Motorcycle.

Motorcycle (Middlebury 2014, from scikit-image) is the held-out real test pair: it is
never used to train or to choose weights, only checked here and by
``dr-stereo-eval --pair motorcycle``. The network and OpenCV SGBM run side by side
through the same evaluation code as the CLI (every valid-GT pixel counts; a hole is
an error), in fp32 (the reference path) and, on CPUs with bf16 units, in bf16 (the
default there).
"""

from dr_stereo_ros.data.motorcycle import load_motorcycle
from dr_stereo_ros.evaluation.evaluate import evaluate_pairs
from dr_stereo_ros.inference import BUNDLED_WEIGHTS, StereoEstimator, Weights
from dr_stereo_ros.inference.devices import cpu_has_fast_bf16
from dr_stereo_ros.model import DRStereoConfig
from dr_stereo_ros.model.checkpoint import architecture_of
import pytest

pytestmark = pytest.mark.skipif(not BUNDLED_WEIGHTS.is_file(),
                                reason=f'no bundled weights at {BUNDLED_WEIGHTS}')


#: bf16 is the default only where the CPU has bf16 units (precision 'auto'). Elsewhere it
#: is emulated: the full-size Motorcycle run took 269 s on a 2-core Zen 2 EPYC, more than a
#: quarter of the suite. bf16 numerics are still checked there at small sizes
#: (test_memory_format, test_batch_norm_folding).
BF16 = pytest.param('bf16', marks=pytest.mark.skipif(
    not cpu_has_fast_bf16(), reason='bf16 is emulated on this CPU (no AMX or AVX512-BF16), '
    'so precision auto never picks it here and a full-size run takes minutes'))


@pytest.fixture(scope='module', params=['fp32', BF16])
def motorcycle(request):
    estimator = StereoEstimator.from_pretrained(device='cpu', precision=request.param)
    summary = evaluate_pairs(estimator, [load_motorcycle()], warmup=False)
    return request.param, estimator, summary


def test_bundled_weights_beat_sgbm_on_motorcycle_epe_and_bad3(motorcycle):
    ours, sgbm = motorcycle[2]['model'], motorcycle[2]['sgbm']
    assert ours['epe'] < sgbm['epe'] and ours['bad3'] < sgbm['bad3']


def test_bundled_weights_beat_sgbm_on_the_motorcycle_pair(motorcycle):
    _, _, summary = motorcycle
    ours, sgbm = summary['model'], summary['sgbm']
    assert ours['bad2'] < sgbm['bad2'], (ours['bad2'], sgbm['bad2'])


def test_bundled_uncertainty_ranks_the_errors_on_the_motorcycle_pair(motorcycle):
    ours = motorcycle[2]['model']
    # Removing the most uncertain pixels first removes errors far faster than chance.
    assert ours['auc'] < 0.5 * ours['random_auc']


def test_bundled_weights_record_their_motorcycle_numbers(motorcycle):
    precision, estimator, summary = motorcycle
    # The registry's preset; the update count and UDR step are the export's choice.
    preset = DRStereoConfig.preset(Weights.DEFAULT.info.preset)
    assert architecture_of(estimator.config) == architecture_of(preset)
    # The shipped run settings (docs/training.md).
    assert (estimator.config.valid_iters, estimator.config.udr_step) == (1, 1.5)
    record = estimator.metadata.get('motorcycle')
    if record is None:  # weights exported before --export recorded Motorcycle
        pytest.skip('the bundled weights carry no Motorcycle record yet')
    assert 'fp32' in record['settings']
    # The metadata (and docs/training.md) numbers are those of the shipped file (fp32); bf16
    # rounding moves them a little (run 9's EPE by 0.005 px, 0.3 %).
    tolerance = 1e-4 if precision == 'fp32' else 1e-2
    for key in ('bad2', 'epe', 'auc'):
        assert summary['model'][key] == pytest.approx(record[key], abs=tolerance), key
    assert summary['sgbm']['bad2'] == pytest.approx(record['sgbm_bad2'], abs=1e-6)
