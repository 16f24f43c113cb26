#!/usr/bin/env python3
"""
Regenerate the sample bags in bags/ and their reference outputs, deterministically.

    python scripts/make_sample_bags.py               # bags, then references
    python scripts/make_sample_bags.py --references  # references only (after new weights)

Writes ``bags/motorcycle`` (mcap) and ``bags/synthetic`` (sqlite3) and then the
references; see ``bags/README.md``. This is development tooling, outside the
installed package: the tests import it (setup.cfg puts ``scripts/`` on pytest's
path) to regenerate the bags and compare them with the committed ones.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
import itertools
import json
from pathlib import Path
import shutil
import sys
import tempfile
from typing import Any, Dict, Iterable, List, Optional, Sequence, Tuple

from dr_stereo_ros.data.motorcycle import load_motorcycle
from dr_stereo_ros.data.synthetic import render_pair, SyntheticConfig
from dr_stereo_ros.geometry import StereoCalibration
from dr_stereo_ros.inference.export import file_sha256
from dr_stereo_ros.processing import (create_estimator, encode_compressed, HeaderData,
                                      load_parameters_file, MessageClasses,
                                      settings_from_parameters)
from dr_stereo_ros.processing.messages import (calibration_info_message, header_message,
                                               image_message)
from dr_stereo_ros.replay.bag import BagWriter, jazzy_typestore
from dr_stereo_ros.replay.errors import ReplayError
from dr_stereo_ros.replay.offline import replay_bag
from dr_stereo_ros.replay.references import read_output_images, save_reference
import numpy as np

#: The committed bags.
BAGS_DIR = Path(__file__).resolve().parent.parent / 'bags'
#: First stamp of every sample bag: 2025-01-01T00:00:00Z.
START_NS = 1_735_689_600 * 1_000_000_000
#: Frame period of the sample bags (5 Hz).
PERIOD_NS = 200_000_000
#: Log time minus stamp: camera_info, left image, right image, ground truth.
LOG_DELAYS_NS = {'left_info': 2_000_000, 'right_info': 2_500_000, 'left': 3_000_000,
                 'right': 3_500_000, 'gt': 4_000_000}
NAMESPACE = '/stereo'
GT_TOPIC = '/gt/disparity'
SYNTHETIC_CONFIG = SyntheticConfig(height=160, width=224, max_disparity=64.0,
                                   typical_max_disparity=40.0)
SYNTHETIC_SEED = 20250101
SYNTHETIC_CALIBRATION = StereoCalibration(fx=180.0, fy=180.0, cx_left=111.5, cx_right=111.5,
                                          cy=79.5, baseline=0.12, width=224, height=160)


@dataclass(frozen=True)
class SampleBag:
    """
    One committed sample bag.

    :ivar name: directory name under ``bags/``.
    :ivar storage: 'mcap' or 'sqlite3'.
    :ivar frames: stereo sets in the bag.
    :ivar compressed: images are sensor_msgs/CompressedImage (png).
    :ivar reference_frames: indices of the frames stored in the reference.
    :ivar reference_stride: the reference keeps every this-th row and column.
    """

    name: str
    storage: str
    frames: int
    compressed: bool
    reference_frames: Tuple[int, ...]
    reference_stride: int

    def path(self, bags_dir: Path) -> Path:
        """Return the bag directory."""
        return Path(bags_dir) / self.name

    def params(self, bags_dir: Path) -> Path:
        """Return the parameters file its references (and tests) use."""
        return Path(bags_dir) / 'params' / f'{self.name}.yaml'

    def reference(self, bags_dir: Path) -> Path:
        """Return its reference file."""
        return Path(bags_dir) / 'references' / f'{self.name}.npz'

    def stamps(self) -> List[int]:
        """Return the header stamp (ns) of each frame."""
        return [START_NS + i * PERIOD_NS for i in range(self.frames)]

    def image_topics(self) -> Tuple[str, str]:
        """Return its (left, right) image topics."""
        suffix = '/compressed' if self.compressed else ''
        return (f'{NAMESPACE}/left/image_rect{suffix}', f'{NAMESPACE}/right/image_rect{suffix}')


MOTORCYCLE = SampleBag('motorcycle', 'mcap', 3, True, (0,), 2)
SYNTHETIC = SampleBag('synthetic', 'sqlite3', 5, False, (0, 1, 2, 3, 4), 1)
SAMPLE_BAGS = (MOTORCYCLE, SYNTHETIC)


class _SetWriter:
    """Write stereo sets (two images, two infos) under :data:`NAMESPACE`."""

    def __init__(self, path: Path, sample: SampleBag, calibration: StereoCalibration) -> None:
        self.typestore = jazzy_typestore()
        self.classes = MessageClasses.from_typestore(self.typestore)
        self.writer = BagWriter(path, sample.storage, self.typestore)
        self.sample = sample
        self.calibration = calibration

    def image(self, pixels: np.ndarray, header: HeaderData) -> Any:
        if not self.sample.compressed:
            return image_message(self.classes, header, pixels, 'rgb8')
        fmt, data = encode_compressed(pixels, 'rgb8', 'png')
        return self.typestore.types['sensor_msgs/msg/CompressedImage'](
            header=header_message(self.classes, header), format=fmt,
            data=np.frombuffer(data, np.uint8).copy())

    def write_set(self, stamp: int, left: np.ndarray, right: np.ndarray) -> None:
        sec, nanosec = divmod(stamp, 1_000_000_000)
        left_topic, right_topic = self.sample.image_topics()
        for side in ('left', 'right'):
            header = HeaderData(sec, nanosec, f'stereo_{side}_optical')
            info = calibration_info_message(self.classes, self.calibration, side, header)
            self.writer.write(f'{NAMESPACE}/{side}/camera_info', info,
                              stamp + LOG_DELAYS_NS[f'{side}_info'])
        for side, topic, pixels in (('left', left_topic, left), ('right', right_topic, right)):
            header = HeaderData(sec, nanosec, f'stereo_{side}_optical')
            self.writer.write(topic, self.image(pixels, header), stamp + LOG_DELAYS_NS[side])


def write_stereo_bag(path: Path, sample: SampleBag, calibration: StereoCalibration,
                     pairs: Iterable[Tuple[np.ndarray, np.ndarray]]) -> Path:
    """
    Write a stereo bag laid out as the sample bags are: one set per stamp of ``sample``.

    :param path: the bag directory to create.
    :param sample: storage, frame count and image transport (raw or png).
    :param calibration: the CameraInfos' calibration (its size is the images').
    :param pairs: (left, right) ``rgb8`` pixels, one pair per frame (at least
        ``sample.frames``; the rest are ignored).
    :return: ``path``.
    """
    out = _SetWriter(path, sample, calibration)
    try:
        for stamp, (left, right) in zip(sample.stamps(), pairs):
            out.write_set(stamp, left, right)
    finally:
        out.writer.close()
    return path


def write_motorcycle_bag(path: Path) -> Path:
    """Write the Motorcycle bag: the same pair and calibration, ``MOTORCYCLE.frames`` times."""
    pair = load_motorcycle()
    return write_stereo_bag(path, MOTORCYCLE, pair.calibration,
                            itertools.repeat((pair.left, pair.right)))


def synthetic_samples() -> List[Any]:
    """Return the :class:`~dr_stereo_ros.data.synthetic.SyntheticSample` of each frame."""
    rng = np.random.default_rng(SYNTHETIC_SEED)
    return [render_pair(rng, SYNTHETIC_CONFIG) for _ in range(SYNTHETIC.frames)]


def write_synthetic_bag(path: Path) -> Path:
    """Write the synthetic bag, with ground-truth disparity on :data:`GT_TOPIC`."""
    out = _SetWriter(path, SYNTHETIC, SYNTHETIC_CALIBRATION)
    try:
        for stamp, sample in zip(SYNTHETIC.stamps(), synthetic_samples()):
            out.write_set(stamp, sample.left, sample.right)
            header = HeaderData(*divmod(stamp, 1_000_000_000), 'stereo_left_optical')
            out.writer.write(GT_TOPIC, image_message(out.classes, header,
                                                     sample.disparity.astype(np.float32),
                                                     '32FC1'), stamp + LOG_DELAYS_NS['gt'])
    finally:
        out.writer.close()
    return path


def make_sample_bags(bags_dir: Path) -> List[Path]:
    """Write both sample bags into ``bags_dir``, replacing existing ones."""
    written = []
    for sample, write in ((MOTORCYCLE, write_motorcycle_bag), (SYNTHETIC, write_synthetic_bag)):
        path = sample.path(bags_dir)
        if path.exists():
            shutil.rmtree(path)
        written.append(write(path))
    return written


def make_reference(sample: SampleBag, bags_dir: Path) -> Dict[str, Any]:
    """
    Replay ``sample`` with its parameters file and store its reference outputs.

    :return: the reference metadata (parameters, weights, timing).
    :raises ReplayError: when only random weights are available (references of an
        untrained network are meaningless) or the replay fails.
    """
    import torch  # lazy: only needed for version metadata

    params = load_parameters_file(sample.params(bags_dir))
    config = settings_from_parameters(params)
    estimator = create_estimator(config.model, config.processing, warn=lambda m: None)
    if estimator.checkpoint is None:
        msg = ('no trained weights (bundled weights missing and checkpoint empty): '
               'references would be meaningless')
        raise ReplayError(msg)
    with tempfile.TemporaryDirectory() as tmp:
        output = Path(tmp) / 'out'
        report = replay_bag(sample.path(bags_dir), output, config=config, estimator=estimator)
        frames = read_output_images(output, report.output_namespace)
    stamps = [sample.stamps()[i] for i in sample.reference_frames]
    metadata = {
        'bag': sample.name, 'params': params, 'weights': Path(estimator.checkpoint).name,
        'weights_sha256': file_sha256(Path(estimator.checkpoint)),
        'torch': torch.__version__, 'numpy': np.__version__,
        'device': str(estimator.device), 'precision': estimator.precision,
        'stride': sample.reference_stride, 'seconds_per_pair': report.seconds_per_pair,
    }
    save_reference(sample.reference(bags_dir), frames, stamps, stride=sample.reference_stride,
                   metadata=metadata)
    return metadata


def main(argv: Optional[Sequence[str]] = None, bags_dir: Optional[Path] = None) -> int:
    """
    Regenerate the sample bags and/or their references.

    :param argv: command-line arguments (default ``sys.argv[1:]``).
    :param bags_dir: default ``--bags-dir`` (``bags`` next to ``scripts``).
    :return: the exit status.
    """
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--bags-dir', type=Path, default=bags_dir or BAGS_DIR)
    parser.add_argument('--references', action='store_true',
                        help='only refresh the references (bags unchanged), e.g. after '
                             'new weights')
    parser.add_argument('--bags', action='store_true',
                        help='only write the bags (no references)')
    args = parser.parse_args(argv)
    try:
        if not args.references:
            for path in make_sample_bags(args.bags_dir):
                size = sum(f.stat().st_size for f in path.iterdir())
                print(f'wrote {path} ({size / 1e6:.2f} MB)')
        if not args.bags:
            for sample in SAMPLE_BAGS:
                meta = make_reference(sample, args.bags_dir)
                print(f'wrote {sample.reference(args.bags_dir)} with {meta["weights"]} '
                      f'({meta["seconds_per_pair"]:.2f} s/pair): {json.dumps(meta["params"])}')
    except ReplayError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
