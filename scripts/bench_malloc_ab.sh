#!/usr/bin/env bash
# A/B of the C allocator setting every CPU estimator makes (malloc keeps freed
# memory: dr_stereo_ros/inference/allocator.py) against glibc's defaults. It is
# process-wide, so it cannot be a variant of one dr-stereo-bench run: this runs
# ROUNDS pairs of short benches in alternating processes (order A B, B A, ...),
# each timing the default lite estimate and SGBM on the Motorcycle pair, and
# prints every run's medians and, per setting, the median over its runs of the
# estimate and of its ratio to SGBM in the same run (the host's load shifts both).
# Usage: scripts/bench_malloc_ab.sh [ROUNDS] [extra dr-stereo-bench options]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
rounds="${1:-4}"
shift || true
out="$(mktemp -d)"
trap 'rm -rf "$out"' EXIT
for ((i = 0; i < rounds; i++)); do
  if ((i % 2 == 0)); then order="default reuse"; else order="reuse default"; fi
  for malloc in $order; do
    "$root/.venv/bin/dr-stereo-bench" --presets lite --variants default \
      --sizes motorcycle --repeats 7 --warmup 2 --no-flops --malloc "$malloc" \
      --json "$out/$malloc-$i.json" "$@" > /dev/null 2>&1
  done
done
"$root/.venv/bin/python" - "$out" <<'PY'
import json
import pathlib
import statistics
import sys

runs = {'default': [], 'reuse': []}
ratios = {'default': [], 'reuse': []}
for path in sorted(pathlib.Path(sys.argv[1]).glob('*.json'),
                   key=lambda p: p.stat().st_mtime):  # in the order they ran
    result = json.loads(path.read_text())
    malloc = path.stem.split('-')[0]
    model = next(r for r in result['rows'] if r['kind'] == 'model')
    sgbm = next(r for r in result['rows'] if r['kind'] == 'sgbm')
    runs[malloc].append(model['median_ms'])
    ratios[malloc].append(model['median_ms'] / sgbm['median_ms'])
    print(f"run {path.stem:10s} estimate {model['median_ms']:7.1f} ms  SGBM "
          f"{sgbm['median_ms']:5.1f} ms  ({ratios[malloc][-1]:4.1f}x)  malloc reused "
          f"freed memory: {result['machine']['malloc_reuses_freed_memory']}")
for malloc, times in runs.items():
    print(f'malloc {malloc:7s}: median of {len(times)} runs {statistics.median(times):.1f} ms, '
          f'{statistics.median(ratios[malloc]):.2f}x SGBM')
PY
