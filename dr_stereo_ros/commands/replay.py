"""``dr-stereo-replay``: DR-Stereo over a rosbag2 bag, offline or live (docs/replay.md)."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Dict, List, Optional, Sequence

from .options import add_offline_options, add_topic_options, config_from_args, topic_choice
from .. import ranges
from ..inference.threads import torch_threads, usable_cores
from ..processing import StereoConfig
from ..replay.errors import ReplayError
from ..replay.live import LivePacing, LiveSettings as LiveDefaults
from ..replay.topics import TopicChoice
from ..transport import apply_bundled_profile

_NOTHING_WRITTEN = 'live mode writes nothing, the node publishes the outputs'
#: Offline-only options (argparse dest) and why they mean nothing with --live.
OFFLINE_ONLY: Dict[str, str] = {
    'params_file': 'the running node has its own parameters: start dr_stereo_node with '
                   '--ros-args --params-file FILE',
    'limit': 'live mode plays the whole bag (Ctrl-C stops it)',
    'preview': _NOTHING_WRITTEN, 'storage': _NOTHING_WRITTEN,
    'output_namespace': "the node's namespace decides its output topics",
    'json': 'live mode prints no report', 'no_progress': 'live mode shows no progress bar',
    'device': 'the running node has its own device parameter',
    'threads': 'the running node runs the network',
}
#: Live-only options (argparse dest) and why they mean nothing offline.
LIVE_ONLY: Dict[str, str] = {
    'rate': 'offline replay processes every set as fast as it can',
    'loop': 'offline replay reads the bag once',
    'namespace': 'offline, --output-namespace names the output topics',
    'wait_for_subscribers': 'offline replay publishes nothing',
    'pace': 'offline replay processes every set in turn',
    'output_timeout': 'offline replay waits for no node',
}


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of ``dr-stereo-replay``."""
    description = ('Run DR-Stereo over a rosbag2 bag (mcap or sqlite3, raw or compressed '
                   'images), offline into a new bag or live over ROS.')
    parser = argparse.ArgumentParser(prog='dr-stereo-replay', description=description)
    parser.add_argument('input_bag', help='rosbag2 directory (or .mcap / .db3 file)')
    parser.add_argument('output_bag', nargs='?',
                        help='bag to create (offline; must not exist)')
    add_topic_options(parser)
    add_offline_options(parser.add_argument_group('offline (not with --live)'))
    live = parser.add_argument_group('live (only with --live)')
    live.add_argument('--live', action='store_true',
                      help='publish INPUT_BAG over ROS instead of processing it')
    live.add_argument('--rate', type=ranges.argument(ranges.PLAYBACK_RATE, float), default=1.0,
                      help='playback speed factor (default 1: as recorded)')
    live.add_argument('--loop', action='store_true', help='play the bag again and again')
    live.add_argument('--namespace', default='',
                      help="namespace of the node's inputs (e.g. /stereo)")
    live.add_argument('--wait-for-subscribers', default=LiveDefaults.wait_for_subscribers,
                      metavar='SECONDS', type=ranges.argument(ranges.WAIT_SECONDS, float),
                      help='wait up to this long for the node to subscribe before playing '
                      f'(default {LiveDefaults.wait_for_subscribers:g}; 0: play at once, '
                      'losing what is sent before the subscriptions match)')
    live.add_argument('--pace', choices=[p.value for p in LivePacing],
                      default=LiveDefaults.pace.value,
                      help="node (default): send each set after the node's disparity for "
                      "the one before, so that every set is processed; clock: the bag's "
                      'clock only, like ros2 bag play (a slower node keeps the newest set)')
    live.add_argument('--output-timeout', default=LiveDefaults.output_timeout,
                      metavar='SECONDS',
                      type=ranges.argument(ranges.OUTPUT_TIMEOUT_SECONDS, float),
                      help="--pace node: wait at most this long for one set's output "
                      f'(default {LiveDefaults.output_timeout:g})')
    return parser


def _flag(dest: str) -> str:
    return '--' + dest.replace('_', '-')


def check_mode_options(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """
    Refuse options of the other mode, before heavy imports (``parser``'s defaults tell).

    :raises SystemExit: code 2, naming each such option.
    """
    given = {dest: why for dest, why in (OFFLINE_ONLY if args.live else LIVE_ONLY).items()
             if getattr(args, dest) != parser.get_default(dest)}
    if not given:
        return
    mode = 'offline-only (not with --live)' if args.live else 'only for --live'
    if len(given) == 1:
        (dest, why), = given.items()
        parser.error(f'{_flag(dest)} is {mode}: {why}')
    *first, last = [_flag(d) for d in given]
    reasons = '; '.join(f'{_flag(d)}: {why}' for d, why in given.items())
    parser.error(f"{', '.join(first)} and {last} are {mode}. {reasons}")


def main(argv: Optional[Sequence[str]] = None) -> int:
    """
    Run ``dr-stereo-replay``; ROS arguments after ``--ros-args`` go to rclpy (``--live``).

    :return: 0 on success, 1 on a replay error, 2 on a usage error.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    ros_args: List[str] = []
    if '--ros-args' in argv:
        index = argv.index('--ros-args')
        argv, ros_args = argv[:index], argv[index:]
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.live == (args.output_bag is not None):
        parser.error('give OUTPUT_BAG (offline) or --live, not both'
                     if args.live else 'OUTPUT_BAG is required unless --live is given')
    check_mode_options(parser, args)
    choice = topic_choice(args)
    try:
        if args.live:
            return _live(args, choice, ros_args)
        return _offline(args, config_from_args(args), choice)
    except (ValueError, OSError) as exc:
        print(f'dr-stereo-replay: error: {exc}', file=sys.stderr)
        return 1


def offline_threads(requested: Optional[int]) -> int:
    """Return the torch threads of an offline replay: ``--threads``, else every core."""
    return requested or usable_cores()


def _live(args: argparse.Namespace, choice: TopicChoice, ros_args: List[str]) -> int:
    from ..replay.live import LiveSettings, play_bag  # lazy: needs rclpy

    def log(message: str) -> None:
        print(message, file=sys.stderr, flush=True)

    settings = LiveSettings(rate=args.rate, loop=args.loop, namespace=args.namespace,
                            wait_for_subscribers=args.wait_for_subscribers,
                            pace=LivePacing(args.pace), output_timeout=args.output_timeout)
    # A sender's transport decides whether full-size images arrive: before rclpy.init.
    log(f'transport: {apply_bundled_profile().describe()}')
    try:
        play_bag(args.input_bag, settings, choice, args=['dr-stereo-replay'] + ros_args,
                 log=log)
    except ReplayError as exc:
        print(f'dr-stereo-replay: error: {exc}', file=sys.stderr)
        return 1
    return 0


def _offline(args: argparse.Namespace, config: StereoConfig, choice: TopicChoice) -> int:
    from ..replay.offline import replay_bag  # lazy: keeps --help fast (torch)

    def warn(message: str) -> None:
        print(f'warning: {message}', file=sys.stderr, flush=True)

    try:
        with torch_threads(offline_threads(args.threads)):
            report = replay_bag(args.input_bag, args.output_bag, config=config,
                                topics=choice, storage=args.storage,
                                output_namespace=args.output_namespace,
                                preview_dir=args.preview, limit=args.limit,
                                progress=not args.no_progress and not args.json, warn=warn)
    except ReplayError as exc:
        if exc.report is not None and (args.json or exc.report.pairs):
            print(json.dumps(exc.report.to_dict(), indent=2) if args.json
                  else exc.report.summary())
        print(f'dr-stereo-replay: error: {exc}', file=sys.stderr)
        return 1
    print(json.dumps(report.to_dict(), indent=2) if args.json else report.summary())
    return 0


if __name__ == '__main__':
    sys.exit(main())
