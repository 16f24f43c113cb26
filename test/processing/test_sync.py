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


def test_dead_infos_hold_pairs_until_the_image_queue_overflows():
    """Without any CameraInfo, pairs wait queue_size frames, then come out infoless."""
    sync = StereoSynchronizer(SyncSettings(queue_size=3))
    assert frame(sync, 10, infos=False) == []
    assert frame(sync, 20, infos=False) == []
    assert frame(sync, 30, infos=False) == []
    (old,) = feed(sync, Slot.LEFT_IMAGE, 40)  # no room for it: frame 10 goes out
    assert old.stamp_ns == 10 * MS and not old.complete
    assert old.left_info is None and old.right_info is None
    assert feed(sync, Slot.RIGHT_IMAGE, 40) == []
    (old,) = frame(sync, 50, infos=False)
    assert old.stamp_ns == 20 * MS
    # Infos of 40: those of 30 were lost (30 goes out infoless), 40 is complete.
    out = feed(sync, Slot.LEFT_INFO, 40) + feed(sync, Slot.RIGHT_INFO, 40)
    assert [(s.stamp_ns // MS, s.complete) for s in out] == [(30, False), (40, True)]
    assert sync.stats.incomplete_sets == 3 and sync.stats.sets == 4
    assert sync.stats.dropped_images == 0


@pytest.mark.parametrize('settings', [SyncSettings(queue_size=1),
                                      SyncSettings(approximate=True, tolerance_seconds=0.005,
                                                   queue_size=1)])
def test_queue_of_one_still_waits_for_infos_that_follow_their_images(settings):
    """Images first, then their infos (the usual order): complete sets at queue_size 1."""
    sync = StereoSynchronizer(settings)
    out = []
    for t in (10, 20, 30):
        out += feed(sync, Slot.LEFT_IMAGE, t) + feed(sync, Slot.RIGHT_IMAGE, t)
        out += feed(sync, Slot.LEFT_INFO, t) + feed(sync, Slot.RIGHT_INFO, t)
    assert [(s.stamp_ns // MS, s.complete) for s in out] == [
        (10, True), (20, True), (30, True)]


def test_queue_of_two_pairs_infos_one_frame_late():
    """At queue_size 2, infos one frame behind their images still pair."""
    sync = StereoSynchronizer(SyncSettings(queue_size=2))
    out = []
    for t in range(0, 60, 10):
        out += feed(sync, Slot.LEFT_IMAGE, t) + feed(sync, Slot.RIGHT_IMAGE, t)
        if t >= 10:
            out += feed(sync, Slot.LEFT_INFO, t - 10) + feed(sync, Slot.RIGHT_INFO, t - 10)
    assert [(s.stamp_ns // MS, s.complete) for s in out] == [
        (0, True), (10, True), (20, True), (30, True), (40, True)]


@pytest.mark.parametrize('settings', [SyncSettings(),
                                      SyncSettings(approximate=True, tolerance_seconds=0.005),
                                      SyncSettings(approximate=True)])
def test_infos_lagging_by_two_frames_still_pair(settings):
    """Infos that arrive two frames after their images are not lost."""
    sync = StereoSynchronizer(settings)
    out = []
    for t in range(0, 100, 10):
        out += feed(sync, Slot.LEFT_IMAGE, t) + feed(sync, Slot.RIGHT_IMAGE, t)
        if t >= 20:
            out += feed(sync, Slot.LEFT_INFO, t - 20) + feed(sync, Slot.RIGHT_INFO, t - 20)
    out += sync.flush()
    assert [(s.stamp_ns // MS, s.complete) for s in out] == [
        (t, t <= 70) for t in range(0, 100, 10)]  # 80 and 90 never got their infos
    assert all((s.left_info[1], s.right_info[1]) == (s.left[1], s.right[1])
               for s in out if s.complete)


def test_a_lost_info_releases_its_pair_once_a_later_info_is_there():
    """Infos of one topic arrive in order: a later one means the missing one is lost."""
    sync = StereoSynchronizer()
    assert frame(sync, 10, infos=False) == []
    assert feed(sync, Slot.LEFT_INFO, 20) == []     # the right info may still come
    (old,) = feed(sync, Slot.RIGHT_INFO, 20)        # now neither can
    assert old.stamp_ns == 10 * MS and not old.complete
    (new,) = frame(sync, 20, infos=False)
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


NEAREST = SyncSettings(approximate=True, tolerance_seconds=0.0)


def test_nearest_sync_pairs_far_apart_stamps_once_the_other_side_is_later():
    """Tolerance 0: 30 ms apart still pair; a set waits for a later image opposite."""
    sync = StereoSynchronizer(NEAREST)
    assert sync.settings.unbounded and not SyncSettings(approximate=True,
                                                        tolerance_seconds=0.001).unbounded
    assert frame(sync, 100, right_offset_ms=30) == []  # no left image at or after 130 yet
    (out,) = feed(sync, Slot.LEFT_IMAGE, 200)  # now 100 (30 ms) beats 200 (70 ms)
    assert out.complete and out.stamp_ns == 100 * MS
    assert (out.left, out.right) == (('left_image', 100), ('right_image', 130))
    assert (out.left_info, out.right_info) == (('left_info', 100), ('right_info', 130))
    assert feed(sync, Slot.RIGHT_IMAGE, 230) + feed(sync, Slot.LEFT_INFO, 200) \
        + feed(sync, Slot.RIGHT_INFO, 230) == []
    (out,) = feed(sync, Slot.LEFT_IMAGE, 300)
    assert (out.left, out.right) == (('left_image', 200), ('right_image', 230))
    assert sync.stats.sets == 2 and sync.stats.dropped_images == 0
    assert sync.pending() == {Slot.LEFT_IMAGE: 1, Slot.RIGHT_IMAGE: 0,
                              Slot.LEFT_INFO: 0, Slot.RIGHT_INFO: 0}


def test_nearest_sync_equal_stamps_do_not_wait():
    """Tolerance 0 with equal stamps emits each set on its fourth message, like exact."""
    sync = StereoSynchronizer(NEAREST)
    for t in (10, 20, 30):
        (out,) = frame(sync, t)
        assert out.complete and out.stamp_ns == t * MS
    assert sync.stats.dropped_images == 0 and sum(sync.pending().values()) == 0


def test_nearest_sync_drops_older_unmatched_images():
    """The pivot takes the nearest partner; older images on that side are dropped."""
    sync = StereoSynchronizer(NEAREST)
    for t in (0, 10, 20):
        feed(sync, Slot.LEFT_IMAGE, t)
    feed(sync, Slot.LEFT_INFO, 20)
    feed(sync, Slot.RIGHT_INFO, 19)
    (out,) = feed(sync, Slot.RIGHT_IMAGE, 19)
    assert (out.left, out.right) == (('left_image', 20), ('right_image', 19))
    assert out.complete and out.left_info == ('left_info', 20)
    assert sync.stats.dropped_images == 2 and sync.stats.sets == 1
    assert sum(sync.pending().values()) == 0


def test_nearest_sync_tie_goes_to_the_older_image():
    """Pivot 10 halfway between 5 and 15: 5 pairs with it, 15 stays queued."""
    sync = StereoSynchronizer(NEAREST)
    feed(sync, Slot.RIGHT_IMAGE, 5)
    feed(sync, Slot.RIGHT_IMAGE, 15)
    feed(sync, Slot.RIGHT_INFO, 5)
    (out,) = feed(sync, Slot.LEFT_IMAGE, 10) + feed(sync, Slot.LEFT_INFO, 10)
    assert (out.left, out.right) == (('left_image', 10), ('right_image', 5))
    assert out.complete and out.right_info == ('right_info', 5)
    assert sync.pending()[Slot.RIGHT_IMAGE] == 1 and sync.stats.dropped_images == 0
    assert sync.flush() == []  # 15 never got a left partner
    assert sync.stats.dropped_images == 1


def test_nearest_sync_missing_infos_do_not_take_the_next_frames():
    """Frame 10 without infos comes out infoless; frame 20 keeps its own infos."""
    sync = StereoSynchronizer(NEAREST)
    assert frame(sync, 10, infos=False) == []
    assert feed(sync, Slot.LEFT_IMAGE, 20) == []
    assert feed(sync, Slot.LEFT_INFO, 20) + feed(sync, Slot.RIGHT_INFO, 20) == []
    old, new = feed(sync, Slot.RIGHT_IMAGE, 20)
    assert old.stamp_ns == 10 * MS and old.left_info is None and old.right_info is None
    assert new.complete and new.stamp_ns == 20 * MS
    assert (new.left_info, new.right_info) == (('left_info', 20), ('right_info', 20))
    assert sync.stats.incomplete_sets == 1 and sync.stats.dropped_images == 0


def test_nearest_sync_offset_infos_pair_with_their_nearest_image():
    """Infos 2 ms after their images still go to those images, not to the next."""
    sync = StereoSynchronizer(NEAREST)
    assert frame(sync, 100, info_offset_ms=2) == []  # an info after its image waits
    (out,) = frame(sync, 200, info_offset_ms=2)
    assert out.complete and out.stamp_ns == 100 * MS
    assert (out.left_info, out.right_info) == (('left_info', 102), ('right_info', 102))
    (out,) = sync.flush()
    assert out.stamp_ns == 200 * MS and out.left_info == ('left_info', 202)


def test_epsilon_sync_does_not_pair_beyond_the_tolerance():
    """A non-zero tolerance is a bound: 30 ms apart never pair, both images dropped."""
    sync = StereoSynchronizer(SyncSettings(approximate=True, tolerance_seconds=0.010))
    assert frame(sync, 100, right_offset_ms=30) == []
    (out,) = frame(sync, 200, right_offset_ms=8)
    assert (out.left, out.right) == (('left_image', 200), ('right_image', 208))
    assert out.complete and sync.stats.dropped_images == 2 and sync.stats.sets == 1


def test_exact_sync_ignores_nearest_pairing():
    """Exact mode never pairs a 1 ms offset, even when nothing nearer exists."""
    sync = StereoSynchronizer(SyncSettings(approximate=False, tolerance_seconds=0.0))
    assert frame(sync, 100, right_offset_ms=1) == []
    assert frame(sync, 200, right_offset_ms=1) == []
    assert sync.flush() == []
    assert sync.stats.sets == 0 and sync.stats.dropped_images == 4


@pytest.mark.parametrize('arrival', ['up_to_a_frame_late', 'random_walk'])
def test_nearest_sync_jittered_streams(arrival):
    """Right offsets up to +-45 ms at 10 Hz: every left pairs with its own right."""
    import random
    rng = random.Random(0)
    frames = 40
    left = [100 * t for t in range(frames)]
    right = [100 * t + rng.randint(-45, 45) for t in range(frames)]
    stamps = {Slot.LEFT_IMAGE: left, Slot.RIGHT_IMAGE: right,
              Slot.LEFT_INFO: left, Slot.RIGHT_INFO: right}
    if arrival == 'up_to_a_frame_late':  # any order within one frame period
        order = sorted((100 * t + rng.random() * 100, slot.value, t)
                       for slot in Slot for t in range(frames))
        order = [(Slot(slot), t) for _, slot, t in order]
    else:  # one input may run many frames ahead of another
        sent = dict.fromkeys(Slot, 0)
        order = []
        while len(order) < 4 * frames:
            slot = rng.choice([s for s in Slot if sent[s] < frames])
            order.append((slot, sent[slot]))
            sent[slot] += 1
    sync = StereoSynchronizer(SyncSettings(approximate=True, queue_size=100))
    out = []
    for slot, t in order:
        out += feed(sync, slot, stamps[slot][t])
    out += sync.flush()
    assert [(s.left[1], s.right[1]) for s in out] == list(zip(left, right))
    for s in out:
        assert s.left_info in (None, ('left_info', s.left[1]))
        assert s.right_info in (None, ('right_info', s.right[1]))
    assert sync.stats.sets == frames and sync.stats.dropped_images == 0
    if arrival == 'up_to_a_frame_late':
        assert sync.stats.incomplete_sets == 0


@pytest.mark.parametrize('queue_size', [1, 2])
def test_nearest_sync_works_with_the_smallest_queues(queue_size):
    """A right camera 10 ms late still pairs every frame with queue_size 1 or 2."""
    sync = StereoSynchronizer(SyncSettings(approximate=True, queue_size=queue_size))
    assert sync.settings.capacity == 2
    out = []
    for stamp in range(0, 40 * 33, 33):
        out += frame(sync, stamp, right_offset_ms=10, info_offset_ms=1)
    assert [s.stamp_ns // MS for s in out] == list(range(0, 39 * 33, 33))
    assert all(s.complete and s.right[1] == s.left[1] + 10 for s in out)
    assert sync.stats.dropped_images == 0
    assert SyncSettings(queue_size=1).capacity == 1


def test_an_unpaired_image_overflowing_its_queue_does_not_release_the_pair():
    """The image trimmed is the older, unpaired one: the pair keeps waiting for infos."""
    sync = StereoSynchronizer(SyncSettings(queue_size=2))
    assert feed(sync, Slot.LEFT_IMAGE, 5) == []      # never gets a right partner
    assert frame(sync, 10, infos=False) == []
    assert feed(sync, Slot.LEFT_IMAGE, 20) == []     # overflow: left 5 is dropped
    assert sync.stats.dropped_images == 1
    out = feed(sync, Slot.LEFT_INFO, 10) + feed(sync, Slot.RIGHT_INFO, 10)
    assert [(s.stamp_ns // MS, s.complete) for s in out] == [(10, True)]
