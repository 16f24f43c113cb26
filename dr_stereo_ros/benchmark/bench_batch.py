"""
Batch throughput against the worker count: ``python -m dr_stereo_ros.benchmark.bench_batch``.

Runs ``dr-stereo-batch``'s code on ``--copies`` copies of bags/synthetic for each
WORKERSxTHREADS configuration (optionally on Ray) and checks outputs agree.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import shutil
import sys
import tempfile
import time
from typing import Any, Dict, List, Optional, Sequence

from .bench_core import machine_info
from ..batch.local import LocalEngine
from ..batch.runner import BatchRun
from ..batch.work import BatchSettings
from ..processing import load_parameters_file, settings_from_parameters

ROOT = Path(__file__).resolve().parent.parent.parent


def _messages(bag: Path) -> Dict[str, List[Any]]:
    from rosbags.rosbag2 import Reader

    out: Dict[str, List[Any]] = {}
    with Reader(bag) as reader:
        for connection, log_time, data in reader.messages():
            out.setdefault(connection.topic, []).append((log_time, bytes(data)))
    return out


def run(configs: Sequence[str], copies: int, ray: bool, work: Path) -> Dict[str, Any]:
    """Time each configuration; return the machine, rows and the identity checks."""
    import torch

    inputs = []
    for i in range(copies):
        shutil.copytree(ROOT / 'bags' / 'synthetic', work / 'in' / f'synthetic_{i}')
        inputs.append(str(work / 'in' / f'synthetic_{i}'))
    config = settings_from_parameters(load_parameters_file(
        ROOT / 'bags' / 'params' / 'synthetic.yaml'))
    rows = []
    first: Dict[int, Dict[str, Any]] = {}
    engines = [('local', c) for c in configs] + ([('ray', c) for c in configs] if ray else [])
    for number, (kind, spec) in enumerate(engines):
        workers, threads = (int(v) for v in spec.split('x'))
        settings = BatchSettings(config=config, threads=threads)
        out = work / f'{number}_{kind}_{spec}'
        if kind == 'local':
            def factory(w=workers, s=settings):
                return LocalEngine(w, s)
        else:
            from ..batch.ray_engine import RayEngine

            def factory(w=workers, s=settings):
                return RayEngine(s, workers=w)
        started = time.perf_counter()
        load = os.getloadavg()[0]
        summary = BatchRun(inputs, str(out), settings, progress=False,
                           log=lambda line: None).run(factory)
        wall = time.perf_counter() - started
        processed = summary.totals()['processed']
        busy = sum(b.report['seconds'] for b in summary.bags if b.report)
        if not summary.ok:
            print(summary.summary(), file=sys.stderr)
        outputs = {b.output_bag: _messages(Path(b.output_bag)) for b in summary.bags}
        key = threads
        same = None
        if key in first:
            same = all(outputs[a] == first[key][b] for a, b in zip(
                sorted(outputs), sorted(first[key])))
        else:
            first[key] = outputs
        rows.append({'engine': kind, 'workers': workers, 'threads': threads,
                     'processed': processed, 'wall_s': wall,
                     'sets_per_s': processed / wall, 'ok': summary.ok,
                     'load_average_before': load,
                     'worker_s_per_set': busy / processed if processed else 0.0,
                     'identical_to_first_at_these_threads': same})
        print(f'{kind:5} {workers} worker(s) x {threads} thread(s): {processed} sets in '
              f'{wall:.1f} s = {processed / wall:.3f} sets/s (load {load:.1f} before), '
              f'{busy / max(processed, 1):.2f} s per set in a worker'
              + ('' if same is None else f', bit-identical: {same}'), flush=True)
    return {'machine': machine_info(torch.device('cpu')), 'load_average': os.getloadavg(),
            'copies': copies, 'rows': rows}


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the benchmark; print a markdown table (and write --json)."""
    parser = argparse.ArgumentParser(prog='bench_batch', description=__doc__.split('\n')[1])
    parser.add_argument('--configs', default='1x1,2x1,1x2',
                        help='WORKERSxTHREADS list (default %(default)s)')
    parser.add_argument('--copies', type=int, default=4,
                        help='copies of bags/synthetic (5 sets each)')
    parser.add_argument('--ray', action='store_true', help='also run them on local Ray')
    parser.add_argument('--json', metavar='FILE', help='write the results there')
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix='bench_batch_') as tmp:
        result = run(args.configs.split(','), args.copies, args.ray, Path(tmp))
    print(f"\n{result['machine']['cpu']}, {result['machine']['cpu_count']} cores, load "
          f"average at the end {result['load_average'][0]:.2f}\n")
    print('| engine | workers x threads | sets | wall s | sets/s | vs first | s/set in a worker '
          '| load before |')
    print('| --- | --- | --- | --- | --- | --- | --- | --- |')
    base = result['rows'][0]['sets_per_s']
    for row in result['rows']:
        print(f"| {row['engine']} | {row['workers']} x {row['threads']} | {row['processed']} "
              f"| {row['wall_s']:.1f} | {row['sets_per_s']:.3f} | "
              f"{row['sets_per_s'] / base:.2f}x | {row['worker_s_per_set']:.2f} | "
              f"{row['load_average_before']:.1f} |")
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2), encoding='utf-8')
    return 0 if all(r['ok'] for r in result['rows']) else 1


if __name__ == '__main__':
    sys.exit(main())
