"""From the command line's inputs to the work: bags, their outputs, and units."""

from __future__ import annotations

from dataclasses import dataclass
import glob
import hashlib
import os
from pathlib import Path
from typing import Iterable, List, Optional, Tuple

from ..replay.bag import open_reader, topic_types
from ..replay.errors import ReplayError
from ..replay.offline import SetRange
from ..replay.topics import find_stereo_topics, TopicChoice

BAG_SUFFIXES = ('.mcap', '.db3')
_GLOB_CHARS = frozenset('*?[')
#: Fewest sets per unit when the chunk size is automatic.
DEFAULT_CHUNK_SETS = 256
#: Most units per bag when the chunk size is automatic: every unit reads the bag
#: from its start, so the reading grows with the square of the chunk count.
MAX_AUTO_CHUNKS = 16


@dataclass(frozen=True)
class WorkUnit:
    """
    One piece of work: a range ``sets`` of one bag into a part bag.

    :ivar part_dir: folder of the part bag and its previews; emptied before every attempt.
    """

    bag_index: int
    part: int
    input_bag: str
    sets: SetRange
    part_dir: str
    output_name: str
    previews: bool = False

    @property
    def part_bag(self) -> Path:
        """Return the part bag this unit writes."""
        return Path(self.part_dir) / self.output_name

    @property
    def preview_dir(self) -> Path:
        """Return the folder of this unit's previews (local indices)."""
        return Path(self.part_dir) / 'previews'

    def describe(self) -> str:
        """Return e.g. 'bags/run1 sets [256, 512)'."""
        stop = 'end' if self.sets.stop is None else self.sets.stop
        return f'{self.input_bag} sets [{self.sets.start}, {stop})'


@dataclass(frozen=True)
class BagPlan:
    """
    A bag and its plan: ``output_name``, ``ranges`` of its units, ``error`` or None.

    ``max_sets`` bounds its sets (at most ``--limit``); 0 when it could not be planned.
    """

    index: int
    input_bag: str
    output_name: str
    max_sets: int = 0
    ranges: Tuple[SetRange, ...] = ()
    error: Optional[str] = None


def is_bag(path: Path) -> bool:
    """Return True for a rosbag2 folder (with metadata.yaml) or a bag file."""
    if path.is_file():
        return path.suffix in BAG_SUFFIXES
    return (path / 'metadata.yaml').is_file()


def _bags_under(folder: Path) -> List[Path]:
    found = []
    for root, dirs, files in os.walk(folder):
        dirs.sort()
        here = Path(root)
        kept = []
        for name in dirs:
            if name.startswith('.'):
                continue  # e.g. a batch's own work folder
            (found if is_bag(here / name) else kept).append(here / name)
        found += [here / f for f in sorted(files) if Path(f).suffix in BAG_SUFFIXES]
        dirs[:] = [d.name for d in kept]
    return sorted(found)


def find_bags(inputs: Iterable[str]) -> Tuple[List[Path], List[str]]:
    """Expand inputs into bags (each once); return (bags, messages for inputs without bags)."""
    bags: List[Path] = []
    problems: List[str] = []
    seen = set()
    for given in inputs:
        if _GLOB_CHARS & set(given):
            matches = [Path(m) for m in sorted(glob.glob(given, recursive=True))]
            if not matches:
                problems.append(f'{given}: the pattern matches nothing')
        else:
            matches = [Path(given)]
            if not matches[0].exists():
                problems.append(f'{given}: no such bag or folder')
                continue
        found = []
        for match in matches:
            found += [match] if is_bag(match) else (
                _bags_under(match) if match.is_dir() else [])
        if matches and not found:
            problems.append(f'{given}: no rosbag2 bag (a folder with metadata.yaml, or a '
                            f'{" or ".join(BAG_SUFFIXES)} file) found there')
        for bag in found:
            key = bag.resolve()
            if key not in seen:
                seen.add(key)
                bags.append(bag)
    return bags, problems


def output_name(bag: Path) -> str:
    """Return the output bag's name: the bag folder's name, or the file's stem."""
    return bag.stem if bag.is_file() else bag.resolve().name


def max_sets(bag: Path, topics: TopicChoice = TopicChoice()) -> int:
    """Return the fewer of a bag's left and right images; ReplayError if unreadable."""
    reader = open_reader(bag)
    try:
        stereo = find_stereo_topics(topic_types(reader), topics)
        counts = {name: info.msgcount for name, info in reader.topics.items()}
        return min(counts[stereo.left_image], counts[stereo.right_image])
    finally:
        reader.close()


def auto_chunk_sets(count: int) -> int:
    """Return the automatic chunk size: 256 sets, more if that gives over 16 chunks."""
    return max(DEFAULT_CHUNK_SETS, -(-count // MAX_AUTO_CHUNKS))


def split_sets(count: int, chunk_sets: Optional[int] = None,
               limit: Optional[int] = None) -> Tuple[SetRange, ...]:
    """Return the set ranges of ``count`` sets in chunks of ``chunk_sets``; the last is open."""
    if limit is not None:
        count = min(count, limit)
    if chunk_sets is None:
        chunk_sets = auto_chunk_sets(count)
    if chunk_sets < 1:
        msg = f'chunk_sets must be >= 1, got {chunk_sets}'
        raise ValueError(msg)
    if count <= chunk_sets:
        return (SetRange(0, limit),)
    starts = list(range(0, count, chunk_sets))
    ranges = [SetRange(a, a + chunk_sets) for a in starts[:-1]]
    return tuple(ranges + [SetRange(starts[-1], limit)])


def plan_bags(bags: Iterable[Path], *, topics: TopicChoice = TopicChoice(),
              chunk_sets: Optional[int] = None,
              limit: Optional[int] = None) -> List[BagPlan]:
    """Plan every bag (output name, bound, ranges); of two equal names the later fails."""
    plans: List[BagPlan] = []
    names = {}
    for index, bag in enumerate(bags):
        name = output_name(bag)
        if name in names:
            error = (f'its output name {name!r} is taken by {names[name]}; rename one of '
                     'them or run them into different --output-dir folders')
            plans.append(BagPlan(index, str(bag), name, error=error))
            continue
        names[name] = str(bag)
        try:
            count = max_sets(bag, topics)
        except ReplayError as exc:
            plans.append(BagPlan(index, str(bag), name, error=str(exc)))
            continue
        bound = count if limit is None else min(count, limit)
        plans.append(BagPlan(index, str(bag), name, bound, split_sets(count, chunk_sets,
                                                                      limit)))
    return plans


def bag_digest(bag: Path) -> str:
    """Return the sha256 of a bag's files (names, sizes, contents); OSError if unreadable."""
    bag = Path(bag)
    files = [bag] if bag.is_file() else sorted(p for p in bag.iterdir() if p.is_file())
    digest = hashlib.sha256()
    for file in files:
        digest.update(f'{file.name}\0{file.stat().st_size}\0'.encode())
        with open(file, 'rb') as stream:
            for block in iter(lambda: stream.read(1 << 20), b''):
                digest.update(block)
    return digest.hexdigest()
