"""
Time synchronisation of the four stereo inputs (two images, two CameraInfos).

Pure Python and clock-free: stamps are integer nanoseconds, so the node and bag
replay share it. The modes follow stereo_image_proc's disparity node:

- exact (``approximate_sync`` false): equal stamps pair.
- approximate with ``approximate_sync_tolerance_seconds`` > 0 (message_filters'
  ApproximateEpsilonTime there): stamps at most the tolerance apart pair, the
  nearest partner first (choose a tolerance below half the frame period).
- approximate with tolerance 0.0 (message_filters' ApproximateTime there): the
  nearest stamps pair, however far apart. Our approximation of that policy: the
  pivot is the later of the oldest left and the oldest right image; its partner
  is the image of the other side nearest to it, chosen once that side holds an
  image stamped at or after the pivot (so no later arrival can be nearer; an
  exact tie goes to the older image). Images older than the partner are dropped
  and counted. Each CameraInfo goes to the image of its side it is nearest to
  (ties to the older image), chosen once the info queue holds a stamp at or
  after the image's (and, for an info stamped after it, once the next image of
  that side is there). Offset streams thus wait for one more frame of the other
  side before a set comes out; equal stamps do not wait.

A set is emitted as soon as both images and both CameraInfos are there (without
a bound: as soon as those choices are final). An image pair whose infos have not
arrived waits for them, as message_filters would, so CameraInfos that lag their
images by a frame or more still pair. It is emitted without them
(``SyncedSet.left_info`` / ``right_info`` None) once they cannot come any more (a
later info of that side is already queued: each topic arrives in order) or when
an image arrives that its queue has no room for, so that a dead camera_info stream
costs disparity and depth (the processor still gives uncertainty, ``queue_size``
frames late), not the images. Older images that never find a partner are dropped
and counted. A stamp older than the previous one on the same input (a looping bag,
a restarted driver) resets the synchroniser.
"""

from __future__ import annotations

from dataclasses import dataclass
import enum
from typing import Any, Callable, Dict, List, Optional, Tuple

from .stamps import header_stamp_ns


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

    :ivar approximate: ``approximate_sync``: pair the nearest stamps instead of
        equal ones.
    :ivar tolerance_seconds: ``approximate_sync_tolerance_seconds`` (approximate
        mode only): the largest stamp difference that pairs; 0.0 means no bound
        (nearest stamps pair, however far apart).
    :ivar queue_size: ``queue_size``: messages kept per input while waiting. Without a
        bound at least 2 are kept (see :attr:`capacity`).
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
    def unbounded(self) -> bool:
        """Return True for approximate sync without a tolerance (nearest stamps pair)."""
        return self.approximate and self.tolerance_seconds == 0.0

    @property
    def capacity(self) -> int:
        """
        Return how many messages each input queue holds.

        ``queue_size``, but at least 2 when :attr:`unbounded`: a nearest-stamp pair
        settles only once the other side holds a later image, so a queue of one
        would always drop the image that waits for its partner.
        """
        return max(self.queue_size, 2) if self.unbounded else self.queue_size

    @property
    def tolerance_ns(self) -> int:
        """
        Return the largest stamp difference that pairs, in nanoseconds.

        0 in exact mode, and also when :attr:`unbounded` (where it is not used).
        """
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
        """
        Pair images by nearest stamp without a bound (approximate, tolerance 0).

        Walks both queues from their oldest images: the later of the two heads is
        the pivot, and its partner is the nearest image on the other side. A pair is
        settled once the other side holds an image at or after the pivot; unsettled
        pairs are returned only when ``final`` (end of input).
        """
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
        """
        Return (info index or None, settled) for image ``index`` of ``image``.

        Without a bound: an info is a candidate unless the last emitted image or the
        next queued image of the same side is strictly nearer to it; the nearest
        candidate wins. Settled means the info queue holds a stamp at or after the
        image's (no later info can be nearer) and, when the choice is an info
        stamped after the image, the next image of that side is there too (it could
        be nearer to that info).
        """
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
        """
        Return whether the oldest pair should go out without its missing infos.

        ``images`` are the pair's (left, right) queue indices and ``infos`` holds
        (info slot, queued index or None, image stamp) per side. True when one of
        the pair's images is the oldest of a queue that holds more than its capacity
        (the newest image just arrived: waiting longer would drop the pair; an
        older, unpaired image is dropped instead) or when every missing info's
        queue already holds a stamp past the image's (plus the tolerance): messages
        of one topic arrive in order, so that info was lost. Without a bound the
        settled choices of :meth:`_nearest_info` already say so.
        """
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
    """
    Return the index (from ``start``) of the stamp nearest to ``pivot``.

    None while no stamp at or after ``pivot`` is there (a later arrival could be
    nearer), unless ``final``. On a tie the older stamp wins.
    """
    for i in range(start, len(stamps)):
        if stamps[i] >= pivot:
            if i > start and pivot - stamps[i - 1] <= stamps[i] - pivot:
                return i - 1
            return i
    return len(stamps) - 1 if final and start < len(stamps) else None
