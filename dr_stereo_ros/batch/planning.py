"""
From the command line's inputs to the work: bags, their outputs, and units.

An input is a bag (a rosbag2 folder with its metadata.yaml, or a lone ``.mcap``
/ ``.db3`` file), a folder searched recursively for bags (a bag's own folder is
not searched further), or a glob pattern (``**`` recursive) matching either. Each bag becomes
one or more :class:`WorkUnit` s: one per bag, or one per chunk of
``chunk_sets`` synchronised sets for long bags (automatic: 256, or more so that
a bag has at most 16 units). A bag that cannot be planned
(unreadable, no stereo topics) gets an error instead of units and fails alone.
"""

from __future__ import annotations

from dataclasses import dataclass
import glob
import hashlib
import os
from pathlib import Path
from typing import Iterable, List, Optional, Tuple

from ..replay.bag import open_reader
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
    One piece of work for a worker: a range of one bag's sets into a part bag.

    :ivar bag_index: index of the bag in the plan.
    :ivar part: index of this unit among its bag's units (stamp order).
    :ivar input_bag: the bag to read.
    :ivar sets: the sets to process.
    :ivar part_dir: folder of this unit's part bag (``part_dir / output name``) and
        previews (``part_dir / 'previews'``); emptied before every attempt.
    :ivar output_name: the name of the output bag (and of the part bag).
    :ivar previews: whether to write previews (into ``preview_dir``).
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
    A bag and what will be done with it.

    :ivar index: position in the plan.
    :ivar input_bag: the bag.
    :ivar output_name: name of its output bag in the output folder.
    :ivar max_sets: an upper bound of its synchronised sets (the fewer of its left
        and right images, and at most ``--limit``); 0 when it could not be planned.
    :ivar ranges: the set ranges of its units, in stamp order.
    :ivar error: why it cannot be processed, or None.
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
    """
    Expand bags, folders of bags and globs into a list of bags (each once).

    :return: (the bags in input order, then sorted within a folder or glob;
        messages for inputs that exist not or hold no bag).
    """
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
    """
    Return an upper bound of a bag's synchronised sets, from its index only.

    Every set takes one left and one right image, so there are at most as many
    sets as the fewer of the two.

    :raises ReplayError: for an unreadable bag or missing/ambiguous topics.
    """
    reader = open_reader(bag)
    try:
        stereo = find_stereo_topics({n: i.msgtype for n, i in reader.topics.items()}, topics)
        counts = {name: info.msgcount for name, info in reader.topics.items()}
        return min(counts[stereo.left_image], counts[stereo.right_image])
    finally:
        reader.close()


def auto_chunk_sets(count: int) -> int:
    """Return the automatic chunk size: 256 sets, more if that gives over 16 chunks."""
    return max(DEFAULT_CHUNK_SETS, -(-count // MAX_AUTO_CHUNKS))


def split_sets(count: int, chunk_sets: Optional[int] = None,
               limit: Optional[int] = None) -> Tuple[SetRange, ...]:
    """
    Return the set ranges of a bag with at most ``count`` sets.

    One range when ``count <= chunk_sets``; else chunks of ``chunk_sets`` sets
    (None: :func:`auto_chunk_sets`). The last range is open (to the end, or to
    ``limit``), so that sets beyond the estimate are never lost.
    """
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
    """
    Plan every bag: output name, set bound and unit ranges (or why it cannot run).

    Two bags with one output name: the later one fails (its output would overwrite).
    """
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
    """
    Return the sha256 of a bag's files (names, sizes and contents, sorted by name).

    :raises OSError: when a file cannot be read.
    """
    bag = Path(bag)
    files = [bag] if bag.is_file() else sorted(p for p in bag.iterdir() if p.is_file())
    digest = hashlib.sha256()
    for file in files:
        digest.update(f'{file.name}\0{file.stat().st_size}\0'.encode())
        with open(file, 'rb') as stream:
            for block in iter(lambda: stream.read(1 << 20), b''):
                digest.update(block)
    return digest.hexdigest()
