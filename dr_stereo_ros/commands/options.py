"""Options several commands declare the same way (imports only argparse and ranges at once)."""

from __future__ import annotations

import argparse
import dataclasses
from typing import Any, TYPE_CHECKING

from .. import ranges

if TYPE_CHECKING:
    from ..processing import StereoConfig
    from ..replay.topics import TopicChoice


def add_device_option(parser: Any) -> None:
    """Add ``--device`` (default ``auto``), as ``dr-stereo-eval`` and ``dr-stereo-calibrate``."""
    parser.add_argument('--device', default='auto',
                        help="'auto' (CUDA when available), 'cpu', 'cuda[:N]'")


def add_topic_options(parser: argparse.ArgumentParser) -> None:
    """Add ``--left-topic``, ``--right-topic`` and the two ``--*-info-topic`` options."""
    for side in ('left', 'right'):
        parser.add_argument(f'--{side}-topic', help=f'{side} image topic (Image or '
                            'CompressedImage); default: found from types and names')
        parser.add_argument(f'--{side}-info-topic', help=f'{side} CameraInfo topic; '
                            'default: found from types and names')


def topic_choice(args: argparse.Namespace) -> TopicChoice:
    """Return the :class:`TopicChoice` of parsed :func:`add_topic_options` options."""
    from ..replay.topics import TopicChoice

    return TopicChoice(args.left_topic, args.right_topic, args.left_info_topic,
                       args.right_info_topic)


def add_offline_options(group: Any, *, preview_help: str = 'write colourised disparity/'
                        'uncertainty/depth PNGs per frame') -> None:
    """Add the offline replay options (``--params-file``, ``--device``, ``--threads``, ...)."""
    from ..inference.threads import DEFAULT_THREADS

    group.add_argument('--params-file', help='dr_stereo_node parameters YAML (e.g. '
                       'config/dr_stereo.yaml); default: the node defaults')
    group.add_argument('--device', help="torch device ('cpu', 'cuda', 'cuda:N', 'auto'); "
                       "default: the params file's device")
    group.add_argument('--threads', type=ranges.argument(ranges.THREADS),
                       default=None, metavar='N',
                       help='torch intra-op threads per process (default: every core for '
                       f'a replay, {DEFAULT_THREADS} per batch worker); CPU results are '
                       'bit-identical only at equal thread counts')
    group.add_argument('--preview', metavar='DIR', help=preview_help)
    group.add_argument('--limit', type=ranges.argument(ranges.SET_LIMIT), metavar='N',
                       help='stop after N synchronised sets')
    group.add_argument('--storage', choices=('mcap', 'sqlite3'),
                       help="output storage (default: the input's)")
    group.add_argument('--output-namespace', help='namespace of the output topics '
                       '(default: the one the image topics share, e.g. /stereo)')
    group.add_argument('--json', action='store_true',
                       help='print the report as JSON instead of text')
    group.add_argument('--no-progress', action='store_true', help='no progress bar')


def config_from_args(args: argparse.Namespace) -> StereoConfig:
    """
    Return the settings of ``--params-file`` (node defaults without), with ``--device``.

    :raises ValueError: for a parameter file the node would refuse.
    :raises OSError: when the file cannot be read.
    """
    from ..processing import load_parameters_file, settings_from_parameters, StereoConfig

    config = (settings_from_parameters(load_parameters_file(args.params_file))
              if args.params_file else StereoConfig())
    if args.device:
        config = dataclasses.replace(
            config, model=dataclasses.replace(config.model, device=args.device))
    return config
