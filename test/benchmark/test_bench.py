"""dr-stereo-bench on tiny inputs: statistics, variants, result layout (no timing asserts)."""

import json

from dr_stereo_ros.benchmark import bench_report, bench_stats
from dr_stereo_ros.benchmark.bench_core import (BenchSettings, count_gflops,
                                                count_gflops_by_module,
                                                count_gflops_per_update, ModelPlan,
                                                run_benchmark, summarize_targets)
from dr_stereo_ros.benchmark.bench_data import bench_image, parse_size
from dr_stereo_ros.benchmark.bench_report import (format_flops_by_module, format_markdown,
                                                  format_table, verdict)
from dr_stereo_ros.benchmark.bench_stats import gemm_gflops, latency_stats, median, \
    percentile
from dr_stereo_ros.benchmark.bench_variants import (build_estimator, checkpoint_preset,
                                                    ModelSource,
                                                    parse_variant, parse_variants, Variant)
from dr_stereo_ros.commands import bench
from dr_stereo_ros.evaluation.sgbm import SGBMConfig
from dr_stereo_ros.inference import BUNDLED_WEIGHTS
from dr_stereo_ros.inference.devices import resolve_precision
import numpy as np
import pytest
import torch

TINY = '96x64'
RANDOM_LITE = ModelSource('lite')


@pytest.fixture(scope='module')
def tiny_image():
    """Return the 96x64 left-edge crop of Motorcycle (with its ground truth)."""
    return bench_image(TINY)


@pytest.fixture(scope='module')
def tiny_result():
    """Return a 2-round run of three random-init lite variants and SGBM."""
    variants = (Variant(), parse_variant('bf16+it2'), parse_variant('fp32+it1+ds0.5+cl'))
    settings = BenchSettings(plans=(ModelPlan(RANDOM_LITE, variants, repeats=1),),
                             sizes=(TINY,), repeats=2, warmup=0, gemm_size=64,
                             sgbm=SGBMConfig(num_disparities=64))
    return run_benchmark(settings)


def test_median_and_p90_of_known_lists():
    """Median and linearly interpolated percentiles, as numpy computes them."""
    assert median([3.0, 1.0, 2.0]) == 2.0
    assert median([4.0, 1.0, 2.0, 3.0]) == 2.5
    assert percentile(list(range(1, 11)), 90.0) == pytest.approx(9.1)
    assert percentile([5.0], 90.0) == 5.0
    stats = latency_stats([100.0, 200.0, 300.0])
    assert (stats.count, stats.median_ms, stats.min_ms) == (3, 200.0, 100.0)
    assert stats.p90_ms == pytest.approx(280.0)
    assert stats.pairs_per_s == pytest.approx(3 / 0.6)
    with pytest.raises(ValueError):
        median([])
    with pytest.raises(ValueError):
        percentile([1.0], 101.0)
    with pytest.raises(ValueError):
        latency_stats([1.0, 0.0])


def test_matmul_peak_shrinks_a_product_that_would_overrun_its_budget(monkeypatch):
    """A slow precision (emulated bf16) is measured on a smaller product, in budget."""
    calls = []

    def fake_seconds(size, dtype, device, *, repeats, warmup):
        calls.append((size, repeats, warmup))
        return 1e-9 * size ** 3  # 2 GFLOP/s whatever the size

    monkeypatch.setattr(bench_stats, '_best_product_seconds', fake_seconds)
    cpu = torch.device('cpu')
    # 7 calls of 2048^3 ns take 60 s, over 10 s; 7 calls at 1024 take 7.5 s.
    assert gemm_gflops(2048, torch.bfloat16, cpu) == (pytest.approx(2.0), 1024)
    assert calls == [(128, 2, 1), (1024, 5, 2)]
    calls.clear()
    # Nothing fits: the probe's side, measured with the caller's repeats.
    assert gemm_gflops(2048, torch.bfloat16, cpu, max_seconds=1e-6) == (pytest.approx(2.0),
                                                                        128)
    assert calls[-1] == (128, 5, 2)
    calls.clear()
    assert gemm_gflops(1000, torch.float32, cpu, max_seconds=1e-6).size == 128  # not 125
    calls.clear()
    assert gemm_gflops(2048, torch.float32, cpu, max_seconds=1e9).size == 2048
    calls.clear()
    assert gemm_gflops(64, torch.float32, cpu, repeats=3, warmup=0).size == 64
    assert calls == [(64, 3, 0)]  # small enough: no probe, the caller's settings
    monkeypatch.undo()
    rate = gemm_gflops(64, torch.float32, cpu, repeats=1, warmup=0)
    assert rate.size == 64 and 0 < rate.gflops < 1e6
    for kwargs in ({'repeats': 0}, {'max_seconds': 0.0}):
        with pytest.raises(ValueError):
            gemm_gflops(64, torch.float32, cpu, **kwargs)


def test_machine_line_names_a_peak_measured_on_a_smaller_product():
    """The report says at which side a precision was measured when it is not the asked one."""
    result = {'machine': {'cpu': 'CPU', 'amx': [], 'torch_threads': 2, 'device': 'cpu',
                          'torch': '2', 'malloc_reuses_freed_memory': True},
              'peak_gflops': {'best': {'fp32': 150.0, 'bf16': 1.0}, 'matrix_size': 2048,
                              'matrix_sizes': {'fp32': 2048, 'bf16': 256}},
              'settings': {'plans': [{'preset': 'lite', 'repeats': 5}], 'repeats': 5,
                           'warmup': 1, 'sgbm': {'description': 'SGBM'}}}
    line = bench_report.context_line(result)
    assert 'matmul peak GFLOP/s (2048^2): fp32 150, bf16 1 (at 256^2: too slow' in line


def test_variant_specs_round_trip_and_reject_bad_tokens():
    """Specs parse into settings and print back canonically; mistakes are errors."""
    variant = parse_variant('bf16+ds0.5+it6')
    assert variant == Variant(precision='bf16', iterations=6, downscale=0.5)
    assert variant.name == 'bf16+it6+ds0.5'
    assert parse_variant(variant.name) == variant
    assert parse_variant('default') == Variant() and Variant().name == 'default'
    assert parse_variant('fp32+cl+compile') == Variant('fp32', channels_last=True,
                                                       compiled=True)
    assert parse_variant('bf16+nocl') == Variant('bf16', channels_last=False)
    assert parse_variant('bf16+nocl').name == 'bf16+nocl'
    assert parse_variant('nocl').estimator_kwargs() == {'channels_last': False}
    assert parse_variant('bf16+nofuse') == Variant('bf16', graph_fusion=False)
    assert parse_variant('nofuse+cl').name == 'cl+nofuse'
    assert parse_variant('fuse').estimator_kwargs() == {'graph_fusion': True}
    # torch.compile cannot trace the TorchScript graphs: compile turns fusion off.
    assert parse_variant('compile').estimator_kwargs() == {'graph_fusion': False}
    assert [v.name for v in parse_variants('fp32, bf16,fp32')] == ['fp32', 'bf16']
    assert Variant().estimator_kwargs() == {}
    for bad in ('fp64', 'bf16+fp32', 'it0', 'ds2', 'dsx', 'bf16++it4', 'cl+nocl',
                'fuse+nofuse', 'fp32+fuse', 'fuse+compile'):
        with pytest.raises(ValueError):
            parse_variant(bad)


def test_backend_tokens_pick_the_exported_runtimes():
    """Tokens ort / ov select a backend; int8 only with ov; torch-only ones are refused."""
    assert parse_variant('ov+int8') == Variant('int8', backend='openvino')
    assert parse_variant('int8+ov').name == 'ov+int8'
    kwargs = parse_variant('ort+it4').estimator_kwargs()
    assert kwargs == {'backend': 'onnxruntime', 'iterations': 4}
    for bad in ('ort+int8', 'int8', 'ov+bf16', 'ort+cl', 'ov+compile', 'ort+ov'):
        with pytest.raises(ValueError):
            parse_variant(bad)


def test_sizes_are_crops_with_ground_truth_or_resizes_without():
    """A WxH inside the pair is a crop (left edge, GT kept); a larger one a resize."""
    assert parse_size('motorcycle') is None and parse_size('640x480') == (480, 640)
    with pytest.raises(ValueError):
        parse_size('640')
    crop = bench_image('640x480')
    assert crop.size == (480, 640) and crop.method == 'crop' and crop.has_ground_truth
    full = bench_image('motorcycle')
    np.testing.assert_array_equal(crop.left, full.left[10:490, :640])
    assert crop.calibration.cy == pytest.approx(full.calibration.cy - 10)
    big = bench_image('800x600')
    assert big.method == 'resize' and big.size == (600, 800) and not big.has_ground_truth


def test_variants_configure_the_estimator(tiny_image):
    """bf16 sets the precision, dsX keeps the output at input size, cl converts the convs."""
    default = build_estimator(RANDOM_LITE, Variant(), 'cpu')
    assert default.precision == resolve_precision('auto', torch.device('cpu'))
    assert default.downscale == 1.0
    assert default.iterations == default.config.valid_iters
    bf16 = build_estimator(RANDOM_LITE, parse_variant('bf16+it2'), 'cpu')
    assert bf16.precision == 'bf16' and bf16.iterations == 2
    small = build_estimator(RANDOM_LITE, parse_variant('it1+ds0.5+cl'), 'cpu')
    assert small.downscale == 0.5
    result = small.estimate(tiny_image.left, tiny_image.right)
    assert result.disparity.shape == tiny_image.size == result.uncertainty.shape
    convs = [m for m in small.model.modules() if isinstance(m, torch.nn.Conv2d)]
    assert convs and all(m.weight.is_contiguous(memory_format=torch.channels_last)
                         for m in convs)
    conv3d = next(m for m in small.model.modules() if isinstance(m, torch.nn.Conv3d))
    assert conv3d.weight.is_contiguous(memory_format=torch.channels_last_3d)
    assert small.channels_last and bf16.channels_last  # forced on / auto for CPU bf16
    assert not build_estimator(RANDOM_LITE, parse_variant('bf16+nocl'), 'cpu').channels_last
    # Random init with the same seed: every variant runs the same weights (the CPU bf16
    # path casts them to bf16; the default is fp32 on CPUs without bf16 units).
    for (name, a), b in zip(default.model.state_dict().items(),
                            bf16.model.state_dict().values()):
        assert torch.equal(a.to(b.dtype), b), name


def test_flops_are_linear_in_updates(tiny_image):
    """The base + N * per-update extrapolation equals a direct count at 3 updates."""
    base, per_update = count_gflops_per_update(RANDOM_LITE, tiny_image, 1.0, 'cpu')
    assert base > 0 and per_update > 0
    estimator = build_estimator(RANDOM_LITE, parse_variant('fp32+it3'), 'cpu')
    assert count_gflops(estimator, tiny_image) == pytest.approx(base + 3 * per_update,
                                                                rel=1e-9)


def test_flops_by_module_add_up_to_the_total(tiny_image):
    """Each part of the network has its share; UEC and updates count every call."""
    estimator = build_estimator(RANDOM_LITE, parse_variant('fp32+it2'), 'cpu')
    parts = count_gflops_by_module(estimator, tiny_image)
    total = count_gflops(estimator, tiny_image)
    assert sum(parts.values()) == pytest.approx(total, rel=1e-9)
    # Nearly everything is attributed to a named part of the network.
    assert parts.get('(outside modules)', 0.0) < 0.05 * total
    assert {'feature', 'cost_agg', 'uec', 'update_block', 'cnet'} <= set(parts)
    assert all(value > 0 for value in parts.values())
    estimator.iterations = 4  # two more update-block and UEC calls, nothing else
    more = count_gflops_by_module(estimator, tiny_image)
    assert more['update_block'] == pytest.approx(2 * parts['update_block'], rel=1e-9)
    assert more['feature'] == pytest.approx(parts['feature'], rel=1e-9)
    assert more['uec'] > parts['uec']


def test_run_result_layout_with_sgbm_in_the_same_run(tiny_result):
    """Rows, SGBM, peak, FLOPs and summary are filled; the result is JSON."""
    result = json.loads(json.dumps(tiny_result))
    assert result['schema'] == 'dr_stereo_bench/1'
    assert set(result['peak_gflops']['best']) >= {'fp32', 'bf16'}
    assert result['images'] == [{'name': TINY, 'method': 'crop', 'height': 64, 'width': 96,
                                 'ground_truth': True}]
    rows = result['rows']
    assert [r['kind'] for r in rows] == ['sgbm', 'model', 'model', 'model']
    sgbm = rows[0]
    assert sgbm['count'] == 2 and sgbm['x_sgbm'] == pytest.approx(1.0)
    assert 0.0 <= sgbm['accuracy']['bad2'] <= 1.0 and 'density' in sgbm['accuracy']
    models = {r['variant']: r for r in rows[1:]}
    assert list(models) == ['default', 'bf16+it2', 'fp32+it1+ds0.5+cl']
    assert models['bf16+it2']['precision'] == 'bf16' and models['bf16+it2']['iterations'] == 2
    assert models['fp32+it1+ds0.5+cl']['downscale'] == 0.5
    assert models['fp32+it1+ds0.5+cl']['channels_last'] is True
    for row in models.values():
        assert row['count'] == 1 and len(row['times_ms']) == 1  # paper-style spread
        assert row['accuracy'] is None and row['accuracy_na'] == 'random init'
        assert row['gflops'] > 0 and row['gflops_per_s'] > 0 and row['peak_fraction'] > 0
        assert row['median_ms'] <= row['p90_ms'] and row['x_sgbm'] > 0
    assert models['default']['gflops'] > models['fp32+it1+ds0.5+cl']['gflops']
    summary = result['summary']
    assert summary['size'] == TINY and summary['bad2'] is None
    assert summary['time_ok'] == (summary['x_sgbm'] <= 3.0)
    default = models['default']
    assert summary['floor_ms'] == pytest.approx(
        1e3 * default['gflops'] / result['peak_gflops']['best'][default['precision']])
    assert summary['floor_x_sgbm'] == pytest.approx(summary['floor_ms'] / sgbm['median_ms'])
    parts = result['flops_by_module']
    assert (parts['size'], parts['iterations']) == (TINY, default['iterations'])
    assert sum(parts['gflops'].values()) == pytest.approx(default['gflops'], rel=1e-6)


def test_table_markdown_and_verdict_text(tiny_result):
    """The tables list every row with N/A accuracy for random init; the verdict is one line."""
    table = format_table(tiny_result)
    lines = table.splitlines()
    assert 'median ms' in lines[2] and 'bad-2 %' in lines[2] and '% peak' in lines[2]
    body = [line for line in lines if line.strip().startswith(('sgbm', 'lite'))]
    assert len(body) == 4 and all('N/A' in line for line in body[1:])
    assert 'N/A' not in body[0]
    markdown = format_markdown(tiny_result)
    pipes = [line for line in markdown.splitlines() if line.startswith('|')]
    assert len(pipes) == 2 + 4 and pipes[1].startswith('|---|')
    assert 'Default StereoEstimator.from_pretrained()' in markdown
    assert 'bad-2 N/A' in verdict(tiny_result['summary'])
    summary = tiny_result['summary']
    assert f"even at the measured {summary['precision']} matmul peak" in verdict(summary)
    assert format_flops_by_module(tiny_result['flops_by_module']) in markdown


def test_targets_pass_and_fail():
    """The verdict compares time with SGBM and bad-2 with SGBM and the best variant."""
    def row(kind, variant, ms, bad2):
        return {'kind': kind, 'preset': 'lite' if kind == 'model' else 'sgbm',
                'variant': variant, 'size': 'motorcycle', 'median_ms': ms,
                'x_sgbm': ms / 50.0, 'accuracy': {'bad2': bad2}, 'weights': 'bundled',
                'precision': 'bf16', 'iterations': 6, 'downscale': 0.5}
    rows = [row('sgbm', 'sgbm', 50.0, 0.18), row('model', 'default', 140.0, 0.12),
            row('model', 'fp32+it16', 900.0, 0.105)]
    summary = summarize_targets(rows)
    assert summary['time_ok'] and summary['beats_sgbm'] and summary['accuracy_ok']
    assert summary['best_variant'] == 'fp32+it16'
    assert summary['points_from_best'] == pytest.approx(1.5)
    assert 'FAIL' not in verdict(summary)
    rows[1] = row('model', 'default', 200.0, 0.15)
    summary = summarize_targets(rows)
    assert not summary['time_ok'] and summary['beats_sgbm'] and not summary['accuracy_ok']
    assert verdict(summary).count('FAIL') == 2
    assert summary['floor_ms'] is None and 'matmul peak' not in verdict(summary)
    rows[1].update(gflops=100.0, peak_fraction=0.25)  # 100 GFLOPs at 2,000 GFLOP/s
    summary = summarize_targets(rows)
    assert summary['floor_ms'] == pytest.approx(50.0) and summary['floor_x_sgbm'] == 1.0
    assert '100 GFLOPs take 50 ms = 1.0x SGBM even at the measured bf16' in verdict(summary)
    assert summarize_targets(rows[:1]) is None


def test_cli_writes_json(tmp_path, capsys):
    """dr-stereo-bench runs a tiny configuration end to end and writes its JSON."""
    out = tmp_path / 'bench.json'
    argv = ['--presets', 'lite', '--random-init', '--variants', 'it1', '--sizes', TINY,
            '--repeats', '1', '--warmup', '0', '--gemm-size', '64', '--no-flops',
            '--threads', str(torch.get_num_threads()), '--json', str(out), '--markdown']
    assert bench.main(argv) == 0
    printed = capsys.readouterr().out
    assert '| sgbm | sgbm | 96x64 |' in printed
    result = json.loads(out.read_text())
    assert [r['variant'] for r in result['rows']] == ['sgbm', 'it1']
    assert result['rows'][1]['gflops'] is None
    # The estimator above set the C allocator up for the whole process.
    assert result['machine']['malloc_reuses_freed_memory'] is True
    assert 'malloc reusing freed memory' in printed
    with pytest.raises(SystemExit):
        bench.main(['--presets', 'tiny'])
    with pytest.raises(SystemExit):  # too late to keep the default in this process
        bench.main(argv + ['--malloc', 'default'])
    assert 'cannot be undone' in capsys.readouterr().err
    with pytest.raises(SystemExit):
        bench.main(['--variants', 'bf16+warp'])


def test_quick_fills_only_options_not_given():
    """--quick shrinks repeats and sizes unless they are given explicitly."""
    args = bench.build_parser().parse_args(['--quick', '--repeats', '4'])
    options = bench.resolve_options(args)
    assert options['repeats'] == 4 and options['warmup'] == 0 and options['sizes'] == '128x96'
    options = bench.resolve_options(bench.build_parser().parse_args([]))
    assert options['repeats'] == 10 and options['sizes'] == 'motorcycle,640x480'


@pytest.mark.ros  # bench_node imports rclpy
def test_node_settings_map_to_parameters():
    """A node variant becomes node parameters; layout/compile options are refused."""
    from dr_stereo_ros.benchmark.bench_node import node_parameters, NodeBenchSettings
    values = node_parameters(NodeBenchSettings(variant=parse_variant('bf16+it6+ds0.5')))
    assert values == {'checkpoint': '', 'device': 'auto', 'precision': 'bf16',
                      'iterations': 6, 'downscale': 0.5}
    for spec in ('bf16+cl', 'nofuse'):
        with pytest.raises(ValueError, match='the node has no'):
            NodeBenchSettings(variant=parse_variant(spec))


@pytest.mark.skipif(not BUNDLED_WEIGHTS.is_file(), reason='bundled weights not installed')
def test_bundled_weights_get_an_accuracy():
    """With weights, every model row on a pair with GT carries bad-2, EPE and density."""
    bundled = ModelSource(checkpoint_preset(BUNDLED_WEIGHTS), bundled=True)
    settings = BenchSettings(plans=(ModelPlan(bundled, (parse_variant('it1'),)),),
                             sizes=(TINY,), repeats=1, warmup=0, gemm_size=64,
                             count_flops=False)
    rows = run_benchmark(settings)['rows']
    assert rows[1]['weights'] == 'bundled' and rows[1]['accuracy_na'] is None
    assert set(rows[1]['accuracy']) >= {'bad2', 'epe', 'density'}


def test_a_baseline_checkpoint_of_another_preset_runs_side_by_side(tmp_path):
    """--baseline adds the previous weights' network with the same variants."""
    from dr_stereo_ros.model import DRStereo, DRStereoConfig
    from dr_stereo_ros.model.checkpoint import save_checkpoint
    torch.manual_seed(0)
    old = save_checkpoint(tmp_path / 'old.pt', DRStereo(DRStereoConfig.lite()))
    new = save_checkpoint(tmp_path / 'new.pt',
                          DRStereo(DRStereoConfig.preset('lite-imagenet')))
    args = bench.build_parser().parse_args(
        ['--presets', 'lite', '--checkpoint', str(new), '--baseline', str(old),
         '--variants', 'fp32+it1', '--sizes', TINY])
    settings = bench.build_settings(args)
    assert [(p.source.preset, p.source.weights) for p in settings.plans] == [
        ('lite-imagenet', 'new.pt'), ('lite', 'old.pt')]
    assert settings.plans[0].variants == settings.plans[1].variants
    same = bench.build_parser().parse_args(
        ['--presets', 'lite', '--checkpoint', str(old), '--baseline', str(old)])
    with pytest.raises(ValueError, match='different presets'):
        bench.build_settings(same)


def test_the_fast_preset_benches_the_shipped_fast_weights_with_the_lite_variants():
    from dr_stereo_ros.inference import Weights
    args = bench.build_parser().parse_args(['--presets', 'lite,fast', '--variants',
                                            'default,fp32+ds0.5', '--quick'])
    plans = bench.build_settings(args).plans
    assert [plan.source.preset for plan in plans] == ['lite-imagenet', 'fast']
    assert plans[1].source.checkpoint == Weights.FAST.info.path
    assert [v.name for v in plans[1].variants] == [v.name for v in plans[0].variants]
    assert [v.name for v in plans[1].variants] == ['default', 'fp32+ds0.5']
