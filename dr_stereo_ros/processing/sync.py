"""Message stamps in nanoseconds, and the synchronisation of images and CameraInfos."""

from __future__ import annotations

from dataclasses import dataclass
import enum
from typing import Any, Callable, Dict, List, Optional, Tuple

NANOSECONDS_PER_SECOND = 1_000_000_000


def stamp_to_ns(stamp: Any) -> int:
    """Return a builtin_interfaces/Time-like ``stamp`` (``sec``, ``nanosec``) in nanoseconds."""
    return int(stamp.sec) * NANOSECONDS_PER_SECOND + int(stamp.nanosec)


def ns_to_stamp(stamp_ns: int) -> Tuple[int, int]:
    """Return ``(sec, nanosec)`` of a stamp in nanoseconds (nanosec in [0, 1e9))."""
    return divmod(int(stamp_ns), NANOSECONDS_PER_SECOND)


def header_stamp_ns(msg: Any) -> int:
    """Return ``msg.header.stamp`` in nanoseconds."""
    return stamp_to_ns(msg.header.stamp)


class Slot(str, enum.Enum):
    """The four inputs."""

    LEFT_IMAGE = 'left_image'
    RIGHT_IMAGE = 'right_image'
    LEFT_INFO = 'left_info'
    RIGHT_INFO = 'right_info'


_IMAGES = (Slot.LEFT_IMAGE, Slot.RIGHT_IMAGE)


@dataclass(frozen=True)
class SyncSettings:
    """
    Synchronisation settings under stereo_image_proc's parameter names.

    :ivar approximate: ``approximate_sync``; ``tolerance_seconds``: >= 0, 0.0: no bound.
    :ivar queue_size: >= 1, messages kept per input (see :attr:`capacity`).
    :raises ValueError: for a negative tolerance or a queue size below 1.
    """

    approximate: bool = False
    tolerance_seconds: float = 0.0
    queue_size: int = 5

    def __post_init__(self) -> None:
        if not self.tolerance_seconds >= 0:
            msg = f'tolerance_seconds must be >= 0, got {self.tolerance_seconds}'
            raise ValueError(msg)
        if self.queue_size < 1:
            msg = f'queue_size must be >= 1, got {self.queue_size}'
            raise ValueError(msg)

    @property
    def unbounded(self) -> bool:
        """Return True for approximate sync without a tolerance (nearest stamps pair)."""
        return self.approximate and self.tolerance_seconds == 0.0

    @property
    def capacity(self) -> int:
        """Return the messages kept per input: ``queue_size``, at least 2 when unbounded."""
        return max(self.queue_size, 2) if self.unbounded else self.queue_size

    @property
    def tolerance_ns(self) -> int:
        """Return the pairing tolerance in ns (0 in exact or unbounded mode)."""
        return int(round(self.tolerance_seconds * 1e9)) if self.approximate else 0


@dataclass(frozen=True)
class SyncedSet:
    """One synced set; ``left_info``/``right_info`` None when missing, ``stamp_ns`` the left's."""

    left: Any
    right: Any
    left_info: Any
    right_info: Any
    stamp_ns: int

    @property
    def complete(self) -> bool:
        """Return True when both CameraInfos are present."""
        return self.left_info is not None and self.right_info is not None


@dataclass
class SyncStats:
    """Cumulative ``sets``, ``incomplete_sets``, ``dropped_images`` and ``resets``."""

    sets: int = 0
    incomplete_sets: int = 0
    dropped_images: int = 0
    resets: int = 0


class StereoSynchronizer:
    """
    Match images and CameraInfos by stamp. Not thread-safe.

    :param on_time_jump: ``on_time_jump(slot, previous_ns, stamp_ns)`` before a reset.
    """

    def __init__(self, settings: Optional[SyncSettings] = None, *,
                 on_time_jump: Optional[Callable[[Slot, int, int], None]] = None) -> None:
        self._settings = settings or SyncSettings()
        self._on_time_jump = on_time_jump
        self.stats = SyncStats()
        self._queues: Dict[Slot, List[Tuple[int, Any]]] = {slot: [] for slot in Slot}
        self._last: Dict[Slot, Optional[int]] = dict.fromkeys(Slot)
        self._emitted: Dict[Slot, Optional[int]] = dict.fromkeys(_IMAGES)

    @property
    def settings(self) -> SyncSettings:
        """Return the current settings."""
        return self._settings

    def configure(self, settings: SyncSettings) -> None:
        """Apply new settings; queued messages are discarded (images counted)."""
        self._settings = settings
        self._clear()

    def reset(self) -> None:
        """Discard everything queued (images counted as dropped) and the stamp history."""
        self._clear()
        self._last = dict.fromkeys(Slot)

    def pending(self) -> Dict[Slot, int]:
        """Return how many messages wait on each input."""
        return {slot: len(queue) for slot, queue in self._queues.items()}

    def add(self, slot: Slot, msg: Any, stamp_ns: Optional[int] = None) -> List[SyncedSet]:
        """
        Add ``msg`` on ``slot`` (stamp: ``stamp_ns`` or its header's); return completed sets.

        A stamp older than the previous one on ``slot`` resets the synchroniser first.
        """
        slot = Slot(slot)
        stamp = header_stamp_ns(msg) if stamp_ns is None else int(stamp_ns)
        last = self._last[slot]
        if last is not None and stamp < last:
            if self._on_time_jump is not None:
                self._on_time_jump(slot, last, stamp)
            self.stats.resets += 1
            self.reset()
        self._last[slot] = stamp
        queue = self._queues[slot]
        queue[:] = [item for item in queue if item[0] != stamp]
        queue.append((stamp, msg))
        queue.sort(key=lambda item: item[0])
        # Match before trimming: a pair whose image would be trimmed goes out first.
        sets = self._match(final=False)
        while len(queue) > self._settings.capacity:
            queue.pop(0)
            if slot in _IMAGES:
                self.stats.dropped_images += 1
        return sets

    def flush(self) -> List[SyncedSet]:
        """Emit every image pair still queued (end of input), then clear."""
        sets = self._match(final=True)
        self._clear()
        return sets

    def _clear(self) -> None:
        for slot in _IMAGES:
            self.stats.dropped_images += len(self._queues[slot])
        self._queues = {slot: [] for slot in Slot}
        self._emitted = dict.fromkeys(_IMAGES)

    def _pairs(self, final: bool) -> List[Tuple[int, int]]:
        """Return (left index, right index) of matching images, oldest first."""
        if self._settings.unbounded:
            return self._nearest_pairs(final)
        tol = self._settings.tolerance_ns
        rights = self._queues[Slot.RIGHT_IMAGE]
        pairs: List[Tuple[int, int]] = []
        start = 0
        for li, (stamp, _) in enumerate(self._queues[Slot.LEFT_IMAGE]):
            best = None
            for ri in range(start, len(rights)):
                gap = abs(rights[ri][0] - stamp)
                if gap <= tol and (best is None or gap < abs(rights[best][0] - stamp)):
                    best = ri
            if best is not None:
                pairs.append((li, best))
                start = best + 1
        return pairs

    def _nearest_pairs(self, final: bool) -> List[Tuple[int, int]]:
        """Return settled nearest-stamp (left, right) index pairs (all if ``final``)."""
        lefts = [stamp for stamp, _ in self._queues[Slot.LEFT_IMAGE]]
        rights = [stamp for stamp, _ in self._queues[Slot.RIGHT_IMAGE]]
        pairs: List[Tuple[int, int]] = []
        li = ri = 0
        while li < len(lefts) and ri < len(rights):
            if lefts[li] >= rights[ri]:
                partner = _nearest_from(rights, ri, lefts[li], final)
                if partner is None:
                    break
                pairs.append((li, partner))
            else:
                partner = _nearest_from(lefts, li, rights[ri], final)
                if partner is None:
                    break
                pairs.append((partner, ri))
            li, ri = pairs[-1][0] + 1, pairs[-1][1] + 1
        return pairs

    def _nearest_info(self, slot: Slot, image: Slot,
                      index: int) -> Tuple[Optional[int], bool]:
        """Return (info index or None, settled) for image ``index`` (unbounded mode)."""
        images = self._queues[image]
        infos = self._queues[slot]
        stamp = images[index][0]
        before = self._emitted[image]
        after = images[index + 1][0] if index + 1 < len(images) else None
        best = None
        for i, (info_stamp, _) in enumerate(infos):
            gap = abs(info_stamp - stamp)
            if before is not None and abs(info_stamp - before) < gap:
                continue
            if after is not None and abs(after - info_stamp) < gap:
                continue
            if best is None or gap < abs(infos[best][0] - stamp):
                best = i
        settled = bool(infos) and infos[-1][0] >= stamp and (
            best is None or infos[best][0] <= stamp or after is not None)
        return best, settled

    def _info(self, slot: Slot, stamp: int) -> Optional[int]:
        tol = self._settings.tolerance_ns
        best = None
        for i, (info_stamp, _) in enumerate(self._queues[slot]):
            gap = abs(info_stamp - stamp)
            if gap <= tol and (best is None or gap < abs(self._queues[slot][best][0] - stamp)):
                best = i
        return best

    def _match(self, final: bool) -> List[SyncedSet]:
        sets: List[SyncedSet] = []
        while True:
            pairs = self._pairs(final)
            if not pairs:
                return sets
            li, ri = pairs[0]
            left_stamp, left = self._queues[Slot.LEFT_IMAGE][li]
            right_stamp, right = self._queues[Slot.RIGHT_IMAGE][ri]
            if self._settings.unbounded:
                lii, left_settled = self._nearest_info(Slot.LEFT_INFO, Slot.LEFT_IMAGE, li)
                rii, right_settled = self._nearest_info(Slot.RIGHT_INFO, Slot.RIGHT_IMAGE, ri)
                ready = left_settled and right_settled
            else:
                lii = self._info(Slot.LEFT_INFO, left_stamp)
                rii = self._info(Slot.RIGHT_INFO, right_stamp)
                ready = lii is not None and rii is not None
            complete = lii is not None and rii is not None
            if not (ready or final or self._give_up_on_infos(
                    (li, ri), ((Slot.LEFT_INFO, lii, left_stamp),
                               (Slot.RIGHT_INFO, rii, right_stamp)))):
                return sets
            left_info = self._take_info(Slot.LEFT_INFO, lii, left_stamp)
            right_info = self._take_info(Slot.RIGHT_INFO, rii, right_stamp)
            self._take_image(Slot.LEFT_IMAGE, li)
            self._take_image(Slot.RIGHT_IMAGE, ri)
            self._emitted[Slot.LEFT_IMAGE] = left_stamp
            self._emitted[Slot.RIGHT_IMAGE] = right_stamp
            self.stats.sets += 1
            self.stats.incomplete_sets += 0 if complete else 1
            sets.append(SyncedSet(left, right, left_info, right_info, left_stamp))

    def _give_up_on_infos(self, images: Tuple[int, int],
                          infos: Tuple[Tuple[Slot, Optional[int], int], ...]) -> bool:
        """Return whether the oldest pair goes out without its missing infos."""
        if any(index == 0 and len(self._queues[slot]) > self._settings.capacity
               for slot, index in zip(_IMAGES, images)):
            return True
        if self._settings.unbounded:
            return False
        tol = self._settings.tolerance_ns
        missing = [(slot, stamp) for slot, index, stamp in infos if index is None]
        return bool(missing) and all(
            self._queues[slot] and self._queues[slot][-1][0] > stamp + tol
            for slot, stamp in missing)

    def _take_image(self, slot: Slot, index: int) -> None:
        """Remove image ``index`` and the older ones (which can no longer pair)."""
        self.stats.dropped_images += index
        del self._queues[slot][:index + 1]

    def _take_info(self, slot: Slot, index: Optional[int], image_stamp: int) -> Any:
        """Return info ``index`` (or None) and drop the infos it makes obsolete."""
        queue = self._queues[slot]
        if index is None:
            queue[:] = [item for item in queue if item[0] > image_stamp]
            return None
        info = queue[index][1]
        del queue[:index + 1]
        return info


def _nearest_from(stamps: List[int], start: int, pivot: int, final: bool) -> Optional[int]:
    """Return the index from ``start`` nearest ``pivot`` (ties: older); None if unsettled."""
    for i in range(start, len(stamps)):
        if stamps[i] >= pivot:
            if i > start and pivot - stamps[i - 1] <= stamps[i] - pivot:
                return i - 1
            return i
    return len(stamps) - 1 if final and start < len(stamps) else None
