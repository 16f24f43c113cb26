"""The adaptation input: rosbag2 bags, or folders with ``left/`` and ``right/`` pairs."""

from __future__ import annotations

from dataclasses import dataclass
import hashlib
from pathlib import Path
from typing import Dict, Iterator, List, Optional, Sequence, Tuple, Union

import numpy as np

from .errors import AdaptInputError
from .frames import StereoFrame
from ..data.formats import read_image
from ..inference.export import file_sha256
from ..processing.errors import InputError
from ..processing.messages import decode_image
from ..processing.processor import network_pair
from ..processing.sync import header_stamp_ns
from ..replay.bag import bag_messages, bag_storage, jazzy_typestore, open_reader, topic_types
from ..replay.errors import ReplayError
from ..replay.topics import find_stereo_topics, TopicChoice

PathLike = Union[str, Path]
#: Image files a pair folder may hold.
IMAGE_SUFFIXES = ('.png', '.jpg', '.jpeg', '.ppm', '.pgm', '.bmp', '.tif', '.tiff')


@dataclass(frozen=True)
class InputSource:
    """One input as the metadata records it: ``path``, ``kind``, ``sha256``, ``frames`` taken."""

    path: str
    kind: str
    sha256: str
    frames: int

    def to_dict(self) -> Dict[str, object]:
        """Return the source as a dict."""
        return {'path': self.path, 'kind': self.kind, 'sha256': self.sha256,
                'frames': self.frames}


def tree_sha256(path: PathLike) -> str:
    """Return the sha256 of a file, or of a directory's relative names and file digests."""
    path = Path(path)
    if path.is_file():
        return file_sha256(path)
    digest = hashlib.sha256()
    for file in sorted(p for p in path.rglob('*') if p.is_file()):
        digest.update(str(file.relative_to(path)).encode())
        digest.update(file_sha256(file).encode())
    return digest.hexdigest()


def is_pair_folder(path: PathLike) -> bool:
    """Return True for a directory with ``left/`` and ``right/`` subdirectories."""
    path = Path(path)
    return path.is_dir() and (path / 'left').is_dir() and (path / 'right').is_dir()


def folder_pairs(path: PathLike) -> Iterator[StereoFrame]:
    """Yield ``left/NAME`` + ``right/NAME`` pairs; AdaptInputError for a bad or unmatched image."""
    path = Path(path)

    def images(side: str) -> Dict[str, Path]:
        return {p.stem: p for p in sorted((path / side).iterdir())
                if p.suffix.lower() in IMAGE_SUFFIXES}

    left, right = images('left'), images('right')
    unmatched = sorted(set(left) ^ set(right))
    if unmatched:
        msg = (f'{path}: {len(unmatched)} image(s) without a partner in the other of '
               f'left/ and right/ (e.g. {", ".join(unmatched[:3])}); pairs share a name')
        raise AdaptInputError(msg)
    for stem in sorted(left):
        try:
            pixels = read_image(left[stem]), read_image(right[stem])
        except ValueError as exc:
            raise AdaptInputError(f'{path}: {exc}') from exc
        if pixels[0].shape != pixels[1].shape:
            msg = (f'{path}: {stem}: left is {pixels[0].shape[1]}x{pixels[0].shape[0]} but '
                   f'right is {pixels[1].shape[1]}x{pixels[1].shape[0]}')
            raise AdaptInputError(msg)
        yield StereoFrame(pixels[0], pixels[1], str(path), left[stem].name)


def _rgb(image: np.ndarray) -> np.ndarray:
    return np.repeat(image[..., None], 3, axis=2) if image.ndim == 2 else image


def bag_pairs(path: PathLike, choice: TopicChoice = TopicChoice()) -> Iterator[StereoFrame]:
    """Yield a bag's left/right images of equal stamps; AdaptInputError for unusable input."""
    try:
        reader = open_reader(path)
    except ReplayError as exc:
        raise AdaptInputError(str(exc)) from exc
    try:
        if reader.message_count == 0:
            msg = f'{path}: the bag is empty (no messages): nothing to adapt on'
            raise AdaptInputError(msg)
        try:
            topics = find_stereo_topics(topic_types(reader), choice)
        except ReplayError as exc:
            raise AdaptInputError(f'{path}: {exc}') from exc
        sides = {topics.left_image: 0, topics.right_image: 1}
        pending: Dict[int, List[Optional[object]]] = {}
        try:
            for topic, _, msg in bag_messages(reader, sides, jazzy_typestore()):
                stamp = header_stamp_ns(msg)
                slot = pending.setdefault(stamp, [None, None])
                slot[sides[topic]] = msg
                if slot[0] is not None and slot[1] is not None:
                    del pending[stamp]
                    yield _frame(path, stamp, slot[0], slot[1])
        except ReplayError as exc:
            raise AdaptInputError(str(exc)) from exc
    finally:
        reader.close()


def _frame(path: PathLike, stamp: int, left_msg: object, right_msg: object) -> StereoFrame:
    try:
        pair = network_pair(decode_image(left_msg), decode_image(right_msg))
    except (InputError, ValueError) as exc:
        msg = f'{path}: the pair stamped {stamp} ns is unusable: {exc}'
        raise AdaptInputError(msg) from exc
    return StereoFrame(_rgb(pair.left), _rgb(pair.right), str(path), f'stamp {stamp}')


def _is_bag(path: Path) -> bool:
    try:
        bag_storage(path)
    except ReplayError:
        return False
    return True


def load_frames(inputs: Sequence[PathLike], choice: TopicChoice = TopicChoice(), *,
                max_frames: int = 12) -> Tuple[List[StereoFrame], List[InputSource]]:
    """
    Read every input and return up to ``max_frames`` pairs, evenly spread over them.

    :param inputs: bags (directories, .mcap/.db3 files) and pair folders.
    :return: the pairs (one size) and a record of each input.
    :raises AdaptInputError: for a missing, unknown or empty input, or mixed sizes.
    """
    if max_frames < 1:
        msg = f'max_frames must be >= 1, got {max_frames}'
        raise AdaptInputError(msg)
    frames: List[StereoFrame] = []
    sources: List[InputSource] = []
    for given in inputs:
        path = Path(given)
        if not path.exists():
            raise AdaptInputError(f'input {str(path)!r} does not exist')
        if is_pair_folder(path):
            kind, pairs = 'folder', list(folder_pairs(path))
        elif _is_bag(path):
            kind, pairs = 'bag', list(bag_pairs(path, choice))
        else:
            msg = (f'{path}: neither a rosbag2 bag (no .mcap or .db3 file) nor a folder of '
                   'pairs (left/ and right/ subfolders with the same file names)')
            raise AdaptInputError(msg)
        if not pairs:
            what = ('no left/right image pair with equal stamps'
                    if kind == 'bag' else 'no images in left/ and right/')
            raise AdaptInputError(f'{path}: {what}: nothing to adapt on')
        frames.extend(pairs)
        sources.append(InputSource(str(path), kind, tree_sha256(path), len(pairs)))
    sizes = sorted({f.size for f in frames})
    if len(sizes) > 1:
        listing = ', '.join(f'{w}x{h}' for h, w in sizes)
        msg = (f'the input pairs have different sizes ({listing}); adapt on recordings of '
               'one camera setup at a time')
        raise AdaptInputError(msg)
    if len(frames) > max_frames:
        keep = np.linspace(0, len(frames) - 1, max_frames).round().astype(int)
        frames = [frames[i] for i in sorted(set(keep.tolist()))]
    return frames, sources
