"""
Time synchronisation of the four stereo inputs (two images, two CameraInfos).

Pure Python and clock-free: stamps are integer nanoseconds, so the node and bag
replay share it. Exact mode pairs equal stamps; approximate mode pairs stamps at
most ``tolerance_seconds`` apart (choose a tolerance below half the frame period).

A set is emitted as soon as both images and both CameraInfos are there. An image
pair whose infos have not arrived is held until a newer image pair exists; it is
then emitted without them (``SyncedSet.left_info`` / ``right_info`` None), so a
dead camera_info stream costs depth, not disparity. Older images that never find
a partner are dropped and counted. A stamp older than the previous one on the
same input (a looping bag, a restarted driver) resets the synchroniser.
"""

from __future__ import annotations

from dataclasses import dataclass
import enum
from typing import Any, Callable, Dict, List, Optional, Tuple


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

    :ivar approximate: ``approximate_sync``: pair stamps within the tolerance.
    :ivar tolerance_seconds: ``approximate_sync_tolerance_seconds`` (approximate
        mode only; 0 pairs only identical stamps).
    :ivar queue_size: ``queue_size``: messages kept per input while waiting.
    """

    approximate: bool = False
    tolerance_seconds: float = 0.0
    queue_size: int = 5

    def __post_init__(self) -> None:
        """Reject a negative tolerance or an empty queue."""
        if not self.tolerance_seconds >= 0:
            msg = f'tolerance_seconds must be >= 0, got {self.tolerance_seconds}'
            raise ValueError(msg)
        if self.queue_size < 1:
            msg = f'queue_size must be >= 1, got {self.queue_size}'
            raise ValueError(msg)

    @property
    def tolerance_ns(self) -> int:
        """Return the largest stamp difference that pairs, in nanoseconds."""
        return int(round(self.tolerance_seconds * 1e9)) if self.approximate else 0


@dataclass(frozen=True)
class SyncedSet:
    """
    One synchronised set.

    :ivar left: left image message.
    :ivar right: right image message.
    :ivar left_info: left CameraInfo, None when it did not arrive.
    :ivar right_info: right CameraInfo, None when it did not arrive.
    :ivar stamp_ns: the left image's stamp.
    """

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
    """
    Counters of a :class:`StereoSynchronizer` (cumulative).

    :ivar sets: sets emitted.
    :ivar incomplete_sets: sets emitted without one or both CameraInfos.
    :ivar dropped_images: images discarded without being part of a set.
    :ivar resets: resets because a stamp jumped backwards.
    """

    sets: int = 0
    incomplete_sets: int = 0
    dropped_images: int = 0
    resets: int = 0


def header_stamp_ns(msg: Any) -> int:
    """Return ``msg.header.stamp`` in nanoseconds."""
    stamp = msg.header.stamp
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


class StereoSynchronizer:
    """
    Match left/right images and CameraInfos by stamp.

    Not thread-safe: call from one thread (or under a lock).

    :param settings: the :class:`SyncSettings`.
    :param on_time_jump: called as ``on_time_jump(slot, previous_ns, stamp_ns)``
        when a stamp goes backwards (before the reset).
    """

    def __init__(self, settings: Optional[SyncSettings] = None, *,
                 on_time_jump: Optional[Callable[[Slot, int, int], None]] = None) -> None:
        """Start with empty queues."""
        self._settings = settings or SyncSettings()
        self._on_time_jump = on_time_jump
        self.stats = SyncStats()
        self._queues: Dict[Slot, List[Tuple[int, Any]]] = {slot: [] for slot in Slot}
        self._last: Dict[Slot, Optional[int]] = dict.fromkeys(Slot)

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
        Add one message and return the sets it completes, oldest first.

        :param slot: which input ``msg`` came from.
        :param msg: the message (kept as is in the emitted set).
        :param stamp_ns: its stamp; default ``msg.header.stamp``.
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
        while len(queue) > self._settings.queue_size:
            queue.pop(0)
            if slot in _IMAGES:
                self.stats.dropped_images += 1
        return self._match(final=False)

    def flush(self) -> List[SyncedSet]:
        """Emit every image pair still queued (end of input), then clear."""
        sets = self._match(final=True)
        self._clear()
        return sets

    def _clear(self) -> None:
        for slot in _IMAGES:
            self.stats.dropped_images += len(self._queues[slot])
        self._queues = {slot: [] for slot in Slot}

    def _pairs(self) -> List[Tuple[int, int]]:
        """Return (left index, right index) of matching images, oldest first."""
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
            pairs = self._pairs()
            if not pairs:
                return sets
            li, ri = pairs[0]
            left_stamp, left = self._queues[Slot.LEFT_IMAGE][li]
            right_stamp, right = self._queues[Slot.RIGHT_IMAGE][ri]
            lii = self._info(Slot.LEFT_INFO, left_stamp)
            rii = self._info(Slot.RIGHT_INFO, right_stamp)
            complete = lii is not None and rii is not None
            if not (complete or len(pairs) > 1 or final):
                return sets
            left_info = self._take_info(Slot.LEFT_INFO, lii, left_stamp)
            right_info = self._take_info(Slot.RIGHT_INFO, rii, right_stamp)
            self._take_image(Slot.LEFT_IMAGE, li)
            self._take_image(Slot.RIGHT_IMAGE, ri)
            self.stats.sets += 1
            self.stats.incomplete_sets += 0 if complete else 1
            sets.append(SyncedSet(left, right, left_info, right_info, left_stamp))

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
