"""Human-readable forms of a benchmark result: an aligned table, Markdown, a verdict."""

from __future__ import annotations

from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

from .bench_core import TARGET_BAD2_POINTS, TARGET_TIME_RATIO

Formatter = Callable[[Dict[str, Any]], str]


def _number(key: str, fmt: str) -> Formatter:
    def format_row(row: Dict[str, Any]) -> str:
        value = row.get(key)
        return '-' if value is None else fmt.format(value)
    return format_row


def _accuracy(key: str, fmt: str, scale: float = 1.0) -> Formatter:
    def format_row(row: Dict[str, Any]) -> str:
        if row.get('accuracy') is None:
            return 'N/A'
        return fmt.format(scale * row['accuracy'][key])
    return format_row


def _percent_of_peak(row: Dict[str, Any]) -> str:
    value = row.get('peak_fraction')
    return '-' if value is None else f'{100.0 * value:.1f}'


def _layout(row: Dict[str, Any]) -> str:
    if row['kind'] == 'sgbm' or row.get('channels_last') is None:
        return '-'
    layout = 'NHWC' if row['channels_last'] else 'NCHW'
    return layout + (' fused' if row.get('graph_fusion') else '')


#: (header, formatter) of every column, in order.
COLUMNS: Tuple[Tuple[str, Formatter], ...] = (
    ('model', _number('preset', '{}')),
    ('variant', _number('variant', '{}')),
    ('size', _number('size', '{}')),
    ('precision', _number('precision', '{}')),
    ('layout', _layout),
    ('iters', _number('iterations', '{}')),
    ('downscale', _number('downscale', '{:g}')),
    ('median ms', _number('median_ms', '{:.1f}')),
    ('p90 ms', _number('p90_ms', '{:.1f}')),
    ('pairs/s', _number('pairs_per_s', '{:.2f}')),
    ('x SGBM', _number('x_sgbm', '{:.1f}')),
    ('bad-2 %', _accuracy('bad2', '{:.1f}', 100.0)),
    ('EPE px', _accuracy('epe', '{:.2f}')),
    ('density %', _accuracy('density', '{:.1f}', 100.0)),
    ('GFLOPs', _number('gflops', '{:.1f}')),
    ('GFLOP/s', _number('gflops_per_s', '{:.1f}')),
    ('% peak', _percent_of_peak),
)


def table_cells(result: Dict[str, Any]) -> Tuple[List[str], List[List[str]]]:
    """Return the header and rows of cells of a :func:`~.bench_core.run_benchmark` result."""
    sizes = [image['name'] for image in result['images']]
    ordered = sorted(result['rows'], key=lambda r: (sizes.index(r['size']),
                                                    r['kind'] != 'sgbm'))
    header = [name for name, _ in COLUMNS]
    cells = [[fmt(row) for _, fmt in COLUMNS] for row in ordered]
    return header, cells


def format_table(result: Dict[str, Any]) -> str:
    """Return a benchmark result as an aligned plain-text table with its context lines."""
    header, cells = table_cells(result)
    widths = [max(len(h), *(len(c[i]) for c in cells)) for i, h in enumerate(header)]
    lines = [context_line(result), '']
    lines.append('  '.join(h.rjust(w) for h, w in zip(header, widths)))
    lines.append('  '.join('-' * w for w in widths))
    lines += ['  '.join(c.rjust(w) for c, w in zip(row, widths)) for row in cells]
    lines += _unavailable_lines(result)
    lines += ['', verdict(result.get('summary'))]
    lines += _flops_lines(result.get('flops_by_module'))
    return '\n'.join(lines)


def format_markdown(result: Dict[str, Any]) -> str:
    """Return a benchmark result as a Markdown table with its context lines."""
    header, cells = table_cells(result)
    lines = [context_line(result), '']
    lines.append('| ' + ' | '.join(header) + ' |')
    lines.append('|' + '|'.join('---' if i < 3 else '---:' for i in range(len(header))) + '|')
    lines += ['| ' + ' | '.join(row) + ' |' for row in cells]
    lines += _unavailable_lines(result)
    lines += ['', verdict(result.get('summary'))]
    lines += _flops_lines(result.get('flops_by_module'))
    return '\n'.join(lines)


def format_flops_by_module(parts: Dict[str, Any]) -> str:
    """Return one line of where the default's FLOPs go (``flops_by_module``)."""
    gflops = parts['gflops']
    total = sum(gflops.values())
    shares = ', '.join(f'{name} {value:.1f} ({100.0 * value / total:.0f} %)'
                       for name, value in sorted(gflops.items(), key=lambda kv: -kv[1]))
    return (f"GFLOPs of the default by part ({parts['preset']}, {parts['size']}, "
            f"{parts['iterations']} updates, downscale {parts['downscale']:g}; "
            f'{total:.1f} in all): {shares}.')


def _flops_lines(parts: Optional[Dict[str, Any]]) -> List[str]:
    return [] if not parts else ['', format_flops_by_module(parts)]


def context_line(result: Dict[str, Any]) -> str:
    """Return one line naming the machine, the peak and how the times were taken."""
    machine, peak = result['machine'], result['peak_gflops']
    sizes = peak.get('matrix_sizes', {})

    def measured(name: str, gflops: float) -> str:
        size = sizes.get(name, peak['matrix_size'])
        if size == peak['matrix_size']:
            return f'{name} {gflops:.0f}'
        return f'{name} {gflops:.0f} (at {size}^2: too slow for the full size)'

    peaks = ', '.join(measured(k, v) for k, v in peak['best'].items())
    amx = f" ({', '.join(machine['amx'])})" if machine['amx'] else ''
    repeats = ', '.join(f"{p['preset']} {p['repeats']}" for p in result['settings']['plans'])
    sgbm = result['settings']['sgbm']['description']
    malloc = ('malloc reusing freed memory' if machine.get('malloc_reuses_freed_memory')
              else 'default malloc')
    return (f"{machine['cpu']}{amx}, {machine['torch_threads']} torch threads, "
            f"{machine['device']}, torch {machine['torch']}, {malloc}; matmul peak GFLOP/s "
            f"({peak['matrix_size']}^2): {peaks}. Median/p90 of {repeats} calls "
            f"(SGBM {result['settings']['repeats']}) interleaved round-robin after "
            f"{result['settings']['warmup']} warm-up; baseline {sgbm}. bad-2/EPE/density "
            'on the Motorcycle GT (holes count as errors); N/A = random init or no GT.')


def verdict(summary: Optional[Dict[str, Any]]) -> str:
    """Return the sentence judging :func:`~.bench_core.summarize_targets` output (or None)."""
    if summary is None:
        return ('Default settings: not measured (needs the lite "default" variant and '
                'SGBM in the same run).')
    layout = ', channels-last' if summary.get('channels_last') else ''
    layout += ', fused graphs' if summary.get('graph_fusion') else ''
    settings = (f"{summary['precision']}{layout}, {summary['iterations']} updates, "
                f"downscale {summary['downscale']:g}")
    time_part = (f"{summary['median_ms']:.0f} ms = {summary['x_sgbm']:.1f}x SGBM "
                 f"({summary['sgbm_median_ms']:.0f} ms) [target <= {TARGET_TIME_RATIO:g}x: "
                 f"{_pass(summary['time_ok'])}]")
    if summary.get('floor_ms') is not None:
        time_part += (f"; its {summary['gflops']:.0f} GFLOPs take {summary['floor_ms']:.0f} "
                      f"ms = {summary['floor_x_sgbm']:.1f}x SGBM even at the measured "
                      f"{summary['precision']} matmul peak")
    text = (f"Default StereoEstimator.from_pretrained() ({summary['weights']}; {settings}) "
            f"on {summary['size']}: {time_part}")
    if summary['bad2'] is None:
        return text + '; bad-2 N/A (random init).'
    return (f"{text}; bad-2 {summary['bad2']:.1%} vs SGBM {summary['sgbm_bad2']:.1%} "
            f"[beat it: {_pass(summary['beats_sgbm'])}] and vs the most accurate variant "
            f"{summary['best_variant']} {summary['best_bad2']:.1%} "
            f"({summary['points_from_best']:+.1f} points) [within {TARGET_BAD2_POINTS:g}: "
            f"{_pass(summary['points_from_best'] <= TARGET_BAD2_POINTS)}].")


def format_node(node: Dict[str, Any]) -> str:
    """Return :func:`~.bench_node.run_node_benchmark` output as text."""
    if node.get('error'):
        return f"Node throughput: {node['error']}"
    lat = node['stamp_to_receive_ms']
    diag = node.get('node_diagnostics', {})
    return '\n'.join([
        f"Node throughput ({node['size']}, {node['estimator']}, {node['seconds']:g} s at "
        f"{node['target_rate_hz']:g} Hz):",
        f"  input {node['input_rate_hz']:.2f} Hz ({node['published']} pairs), output "
        f"{node['output_rate_hz']:.2f} Hz ({node['answered']} answered; expected "
        f"min(input, 1/processing) = {_hz(node['expected_rate_hz'])})",
        f"  stamp-to-receive latency median {_ms(lat['median'])} p90 {_ms(lat['p90'])}; "
        f"node stamp-to-publish mean {diag.get('latency_ms.mean', '-')} ms, max "
        f"{diag.get('latency_ms.max', '-')} ms; processing mean "
        f"{diag.get('processing_ms.mean', '-')} ms",
        f"  dropped {node['unanswered']} of {node['published']} pairs "
        f"({node['worker_dropped']} replaced by a newer pair while waiting)",
    ])


def _hz(value: Optional[float]) -> str:
    return '-' if value is None else f'{value:.2f} Hz'


def _ms(value: Optional[float]) -> str:
    return '-' if value is None else f'{value:.0f} ms'


def _pass(ok: Optional[bool]) -> str:
    return 'n/a' if ok is None else ('pass' if ok else 'FAIL')


def _unavailable_lines(result: Dict[str, Any]) -> List[str]:
    entries: Sequence[Dict[str, str]] = result.get('unavailable', [])
    return [''] + [f"{e['preset']} {e['variant']} {e['size']}: {e['reason']}"
                   for e in entries] if entries else []
