"""Tests of the four-input stereo synchroniser."""

from dr_stereo_ros.processing.sync import Slot, StereoSynchronizer, SyncSettings
import pytest

MS = 1_000_000


def feed(sync, slot, stamp_ms, tag=None):
    """Add a message identified by (slot, stamp) and return the emitted sets."""
    return sync.add(slot, (slot.value, stamp_ms if tag is None else tag), stamp_ms * MS)


def frame(sync, stamp_ms, infos=True, right_offset_ms=0, info_offset_ms=0):
    """Add a whole frame; return everything emitted."""
    out = feed(sync, Slot.LEFT_IMAGE, stamp_ms)
    out += feed(sync, Slot.RIGHT_IMAGE, stamp_ms + right_offset_ms)
    if infos:
        out += feed(sync, Slot.LEFT_INFO, stamp_ms + info_offset_ms)
        out += feed(sync, Slot.RIGHT_INFO, stamp_ms + right_offset_ms + info_offset_ms)
    return out


def test_exact_sync_emits_complete_sets_in_any_arrival_order():
    """A set comes out when its fourth message arrives, whatever the order."""
    sync = StereoSynchronizer()
    assert feed(sync, Slot.RIGHT_INFO, 10) == []
    assert feed(sync, Slot.LEFT_IMAGE, 10) == []
    assert feed(sync, Slot.LEFT_INFO, 10) == []
    (out,) = feed(sync, Slot.RIGHT_IMAGE, 10)
    assert out.complete and out.stamp_ns == 10 * MS
    assert (out.left, out.right) == (('left_image', 10), ('right_image', 10))
    assert (out.left_info, out.right_info) == (('left_info', 10), ('right_info', 10))
    assert sync.stats.sets == 1 and sync.stats.dropped_images == 0
    assert sum(sync.pending().values()) == 0


def test_exact_sync_does_not_pair_different_stamps_and_counts_drops():
    """Unpaired images are dropped (counted) once a newer pair is emitted."""
    sync = StereoSynchronizer()
    assert feed(sync, Slot.LEFT_IMAGE, 10) == []
    assert frame(sync, 11, right_offset_ms=1) == []  # left 11, right 12: no pair
    out = frame(sync, 20)
    assert [s.stamp_ns for s in out] == [20 * MS]
    assert sync.stats.dropped_images == 3


def test_approximate_sync_pairs_within_tolerance():
    """Offset stamps pair within the tolerance, not beyond it."""
    sync = StereoSynchronizer(SyncSettings(approximate=True, tolerance_seconds=0.005))
    (out,) = frame(sync, 100, right_offset_ms=3, info_offset_ms=1)
    assert out.complete and out.right == ('right_image', 103)
    assert out.right_info == ('right_info', 104)
    assert frame(sync, 200, right_offset_ms=8, infos=False) == []
    (out,) = frame(sync, 300, right_offset_ms=-2)
    assert out.stamp_ns == 300 * MS and out.right == ('right_image', 298)
    assert sync.stats.dropped_images == 2


def test_approximate_sync_chooses_nearest_partner():
    """With two candidates in tolerance, the nearer one pairs."""
    sync = StereoSynchronizer(SyncSettings(approximate=True, tolerance_seconds=0.010))
    feed(sync, Slot.RIGHT_IMAGE, 95)
    feed(sync, Slot.RIGHT_IMAGE, 102)
    feed(sync, Slot.LEFT_INFO, 100)
    feed(sync, Slot.RIGHT_INFO, 102)
    (out,) = feed(sync, Slot.LEFT_IMAGE, 100)
    assert out.right == ('right_image', 102)


def test_missing_infos_emit_when_a_newer_pair_exists():
    """A pair without infos is emitted infoless once the next pair is there."""
    sync = StereoSynchronizer()
    assert frame(sync, 10, infos=False) == []
    (old,) = frame(sync, 20, infos=False)
    assert old.stamp_ns == 10 * MS and not old.complete
    assert old.left_info is None and old.right_info is None
    (new,) = feed(sync, Slot.LEFT_INFO, 20) + feed(sync, Slot.RIGHT_INFO, 20)
    assert new.complete and new.stamp_ns == 20 * MS
    assert sync.stats.incomplete_sets == 1 and sync.stats.sets == 2


def test_one_missing_info():
    """Only the right info missing: the left one is still passed on."""
    sync = StereoSynchronizer()
    feed(sync, Slot.LEFT_INFO, 10)
    frame(sync, 10, infos=False)
    out, new = frame(sync, 20)
    assert out.left_info == ('left_info', 10) and out.right_info is None
    assert new.complete and new.stamp_ns == 20 * MS


def test_backwards_stamp_resets():
    """A looping bag: the stamp jump is reported, queues reset, new era syncs."""
    jumps = []
    sync = StereoSynchronizer(on_time_jump=lambda *a: jumps.append(a))
    assert len(frame(sync, 1000)) == 1
    feed(sync, Slot.LEFT_IMAGE, 1040)  # waits for its right image
    (out,) = frame(sync, 0)
    assert out.stamp_ns == 0 and out.left == ('left_image', 0)
    assert jumps == [(Slot.LEFT_IMAGE, 1040 * MS, 0)]
    assert sync.stats.resets == 1 and sync.stats.dropped_images == 1


def test_queue_size_bounds_memory():
    """Images without partners never pile up beyond queue_size."""
    sync = StereoSynchronizer(SyncSettings(queue_size=3))
    for t in range(10):
        feed(sync, Slot.LEFT_IMAGE, t)
    assert sync.pending()[Slot.LEFT_IMAGE] == 3
    assert sync.stats.dropped_images == 7


def test_flush_emits_waiting_pairs():
    """At the end of a bag, held pairs come out even without their infos."""
    sync = StereoSynchronizer()
    frame(sync, 10, infos=False)
    (out,) = sync.flush()
    assert out.stamp_ns == 10 * MS and not out.complete
    assert sync.flush() == []


def test_configure_and_invalid_settings():
    """Reconfiguring clears the queues; bad settings are refused."""
    sync = StereoSynchronizer()
    feed(sync, Slot.LEFT_IMAGE, 10)
    sync.configure(SyncSettings(approximate=True, tolerance_seconds=0.02))
    assert sum(sync.pending().values()) == 0 and sync.stats.dropped_images == 1
    assert sync.settings.tolerance_ns == 20 * MS
    assert SyncSettings(approximate=False, tolerance_seconds=1.0).tolerance_ns == 0
    with pytest.raises(ValueError):
        SyncSettings(queue_size=0)
    with pytest.raises(ValueError):
        SyncSettings(tolerance_seconds=-1.0)


def test_stamp_from_header():
    """Without stamp_ns the header stamp is used."""
    from types import SimpleNamespace as Ns
    sync = StereoSynchronizer()
    stamp = Ns(sec=3, nanosec=5)
    for slot in Slot:
        out = sync.add(slot, Ns(header=Ns(stamp=stamp)))
    assert out[0].stamp_ns == 3_000_000_005
