#!/usr/bin/env bash
# A/B benchmark of this working tree against another revision (or of two option
# sets), in alternating processes: ROUNDS pairs of short dr-stereo-bench runs in
# the order A B, B A, ..., each timing the default lite estimate and SGBM on the
# Motorcycle pair. Prints every run's medians and, per side, the median over its
# runs of the estimate and of its ratio to SGBM in the same run (the host's load
# shifts both). For what one process cannot compare: code changes, and the
# process-wide malloc setting.
#
# Usage: scripts/bench_ab.sh BASE_REV [ROUNDS]
#   BASE_REV   git revision for side A, checked out in a temporary worktree and run
#              from there with this checkout's .venv; '.' runs this tree on both
#              sides (with A_ARGS / B_ARGS telling them apart).
#   A_ARGS, B_ARGS   extra dr-stereo-bench options for each side (environment; split
#              on spaces). A revision older than an option refuses it (e.g.
#              --malloc, added on 2026-12-14).
# Examples:
#   scripts/bench_ab.sh 42988b8 4
#   A_ARGS='--malloc default' scripts/bench_ab.sh . 4
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
base="${1:?usage: scripts/bench_ab.sh BASE_REV [ROUNDS]}"
rounds="${2:-4}"
if [[ ! "$rounds" =~ ^[1-9][0-9]*$ ]]; then
  echo "bench_ab.sh: ROUNDS must be a positive integer, got '$rounds'" >&2
  exit 2
fi
read -r -a args_a <<< "${A_ARGS:-}"
read -r -a args_b <<< "${B_ARGS:-}"
out="$(mktemp -d)"
tree_a="$root"
cleanup() {
  if [[ "$tree_a" != "$root" ]]; then
    git -C "$root" worktree remove --force "$tree_a" || true
  fi
  git -C "$root" worktree prune || true
  rm -rf "$out"
}
trap cleanup EXIT
if [[ "$base" != "." ]]; then
  git -C "$root" worktree add --detach --quiet "$out/base" "$base"
  tree_a="$out/base"
fi
run_side() {  # side round tree [extra dr-stereo-bench options...]
  local side="$1" i="$2" tree="$3"
  shift 3
  # Run from the side's tree, whose package then comes first on sys.path (before
  # the editable install's finder): the side's own code runs.
  # DR_STEREO_MALLOC would override --malloc on both sides: only the options count.
  cd "$tree" && env -u DR_STEREO_MALLOC PYTHONPATH="$tree" "$root/.venv/bin/python" -c \
    'import sys, dr_stereo_ros; print("package:", dr_stereo_ros.__file__, file=sys.stderr)
from dr_stereo_ros.commands.bench import main; sys.exit(main())' \
    --presets lite --variants default --sizes motorcycle --repeats 7 --warmup 2 \
    --no-flops --json "$out/$side-$i.json" "$@" > /dev/null 2> "$out/$side-$i.log" \
    || { cat "$out/$side-$i.log" >&2; exit 1; }
  cd "$root"
}
for ((i = 0; i < rounds; i++)); do
  if ((i % 2 == 0)); then order="A B"; else order="B A"; fi
  for side in $order; do
    if [[ "$side" == A ]]; then run_side A "$i" "$tree_a" "${args_a[@]}"
    else run_side B "$i" "$root" "${args_b[@]}"; fi
  done
done
"$root/.venv/bin/python" - "$out" "$base" <<'PY'
import json
import pathlib
import statistics
import sys

out, base = pathlib.Path(sys.argv[1]), sys.argv[2]
times = {'A': [], 'B': []}
ratios = {'A': [], 'B': []}
for path in sorted(out.glob('*.json'), key=lambda p: p.stat().st_mtime):  # as they ran
    side = path.stem.split('-')[0]
    result = json.loads(path.read_text())
    model = next(r for r in result['rows'] if r['kind'] == 'model')
    sgbm = next(r for r in result['rows'] if r['kind'] == 'sgbm')
    times[side].append(model['median_ms'])
    ratios[side].append(model['median_ms'] / sgbm['median_ms'])
    bad2 = (model['accuracy'] or {}).get('bad2')
    print(f"{path.stem:5s} estimate {model['median_ms']:7.1f} ms  SGBM {sgbm['median_ms']:5.1f} ms"
          f"  ({ratios[side][-1]:4.1f}x)  bad-2 {'N/A' if bad2 is None else f'{100 * bad2:.2f} %'}"
          f"  malloc reuse: {result['machine'].get('malloc_reuses_freed_memory')}")
names = {'A': f'A ({base})', 'B': 'B (this tree)'}
for side in 'AB':  # the code each side's first process imported
    log = next(iter(sorted(out.glob(f'{side}-*.log'))))
    print(f'{names[side]}: {log.read_text().splitlines()[0]}')
for side in 'AB':
    print(f'{names[side]:22s} median of {len(times[side])} runs '
          f'{statistics.median(times[side]):.1f} ms, {statistics.median(ratios[side]):.2f}x SGBM')
PY
