"""``dr-stereo-batch``: DR-Stereo over many bags, on local processes or Ray (docs/batch.md)."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Optional, Sequence

from .options import add_offline_options, add_topic_options, config_from_args, topic_choice
from .. import ranges
from ..batch.planning import DEFAULT_CHUNK_SETS, MAX_AUTO_CHUNKS

#: Exit code of an interrupted batch (128 + SIGINT, as shells report it).
INTERRUPTED = 130


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of ``dr-stereo-batch``."""
    parser = argparse.ArgumentParser(
        prog='dr-stereo-batch', description='Run DR-Stereo over many rosbag2 bags into '
        'one output bag each, on local worker processes or a Ray cluster.')
    parser.add_argument('inputs', nargs='+', metavar='INPUT',
                        help='a bag, a folder of bags (searched recursively) or a glob '
                        "pattern (quote it; '**' is recursive)")
    parser.add_argument('--output-dir', required=True, metavar='DIR',
                        help='folder of the output bags, one per input bag, named after it')
    add_topic_options(parser)
    add_offline_options(parser.add_argument_group('replay options (as dr-stereo-replay)'),
                        preview_help='write colourised PNGs per frame into DIR/<bag name>/')
    batch = parser.add_argument_group('batch')
    batch.add_argument('--workers', type=ranges.argument(ranges.WORKERS), metavar='N',
                       help='worker processes (or Ray actors); default: cores // --threads')
    batch.add_argument('--ray', nargs='?', const='', default=None, metavar='ADDRESS',
                       help="run on Ray: no ADDRESS starts a local cluster; 'auto', "
                       'HOST:PORT or ray://HOST:PORT attaches to a running one')
    batch.add_argument('--chunk-sets', type=ranges.argument(ranges.CHUNK_SETS), metavar='N',
                       help='split bags with more synchronised sets into units of N sets '
                       f'(default: {DEFAULT_CHUNK_SETS}, or more to keep a bag to '
                       f'{MAX_AUTO_CHUNKS} units)')
    batch.add_argument('--resume', action='store_true',
                       help='skip bags whose output is complete (checked against the '
                       "input's digest, the settings and the recorded message counts)")
    return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
    """
    Run ``dr-stereo-batch``.

    :return: 0 when no bag failed, 1 when one did or it could not start, 2 usage, 130 Ctrl-C.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return _run(args)
    except KeyboardInterrupt:
        print('dr-stereo-batch: interrupted; outputs finished so far are complete, run '
              'again with --resume to do the rest', file=sys.stderr)
        return INTERRUPTED
    except (ValueError, OSError, RuntimeError) as exc:
        print(f'dr-stereo-batch: error: {exc}', file=sys.stderr)
        return 1


def _run(args: argparse.Namespace) -> int:
    from ..batch.runner import BatchRun  # lazy: torch
    from ..batch.work import BatchSettings
    from ..inference.threads import DEFAULT_THREADS, usable_cores

    args.threads = args.threads or DEFAULT_THREADS
    settings = BatchSettings(config=config_from_args(args), topics=topic_choice(args),
                             storage=args.storage, output_namespace=args.output_namespace,
                             limit=args.limit, threads=args.threads, preview=args.preview)
    if args.ray is None:
        from ..batch.local import LocalEngine

        workers = args.workers or max(1, usable_cores() // args.threads)
        if workers * args.threads > usable_cores():
            print(f'warning: {workers} workers x {args.threads} threads exceed the '
                  f'{usable_cores()} cores: they will slow each other down',
                  file=sys.stderr)

        def engine():
            return LocalEngine(workers, settings)
    else:
        from ..batch.ray_engine import RayEngine

        def engine():
            return RayEngine(settings, address=args.ray or None, workers=args.workers)
    run = BatchRun(args.inputs, args.output_dir, settings, resume=args.resume,
                   chunk_sets=args.chunk_sets, progress=not (args.no_progress or args.json),
                   log=lambda line: print(line, file=sys.stderr, flush=True))
    summary = run.run(engine, describe='no engine started: nothing to do')
    print(json.dumps(summary.to_dict(), indent=2) if args.json else summary.summary())
    return 0 if summary.ok else 1


if __name__ == '__main__':
    sys.exit(main())
