"""``dr-stereo-export`` and the ONNX file it writes: names, metadata, its own check."""

import json

from dr_stereo_ros.commands import export as export_cli
from dr_stereo_ros.inference import BUNDLED_WEIGHTS, Weights
from dr_stereo_ros.inference.export import ExportSpec, file_sha256
import onnx
import pytest


@pytest.mark.skipif(not BUNDLED_WEIGHTS.is_file(), reason='no bundled weights')
def test_export_writes_a_named_described_and_checked_file(tmp_path, capsys):
    """Inputs left/right, outputs disparity/uncertainty, metadata, and a passed check."""
    path = tmp_path / 'net.onnx'
    assert export_cli.main([str(path), '--size', '96x64', '--iterations', '2',
                            '--udr-step', '1.0', '--json']) == 0
    report = json.loads(capsys.readouterr().out)
    model = onnx.load(str(path))
    assert [i.name for i in model.graph.input] == ['left', 'right']
    assert [o.name for o in model.graph.output] == ['disparity', 'uncertainty']
    dims = [d.dim_value for d in model.graph.input[0].type.tensor_type.shape.dim]
    assert dims == [1, 3, 64, 96]
    meta = {p.key: p.value for p in model.metadata_props}
    assert meta == report['metadata']
    assert (meta['preset'], meta['height'], meta['width'], meta['iterations'],
            meta['udr_step']) == (Weights.DEFAULT.info.preset, '64', '96', '2', '1.0')
    assert meta['weights_sha256'] == file_sha256(BUNDLED_WEIGHTS)
    assert 'RGB, 0..255, float32, NCHW' in meta['input_convention']
    check = report['check']
    assert check['passed'] and check['mean_abs_diff'] < 1e-3
    assert check['bad2_torch'] == pytest.approx(check['bad2_onnx'], abs=0.2)


def test_export_refuses_sizes_the_network_cannot_run(tmp_path):
    """Multiples of 32 only; at least one update."""
    with pytest.raises(ValueError, match='multiples of 32'):
        ExportSpec(100, 64, 1)
    with pytest.raises(ValueError, match='iterations'):
        ExportSpec(64, 64, 0)
    with pytest.raises(SystemExit):
        export_cli.main([str(tmp_path / 'x.onnx'), '--size', '100x64'])
    assert not (tmp_path / 'x.onnx').exists()
