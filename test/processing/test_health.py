"""The node's diagnostics verdict (processing.health)."""

from dr_stereo_ros.processing.health import (assess, CameraTraffic, HealthSnapshot, Level,
                                             TRANSPORT_DOCS)
import pytest


def test_a_quiet_healthy_period_is_ok():
    assert assess(HealthSnapshot(processed=3, subscribed=True)) == (Level.OK, [])
    # Nobody subscribed and no input: idle, not a problem.
    assert assess(HealthSnapshot(silent_inputs=('left/image_rect',))) == (Level.OK, [])


def test_every_set_failing_is_an_error_and_some_failing_a_warning():
    level, problems = assess(HealthSnapshot(processing_errors=4, subscribed=True))
    assert level is Level.ERROR
    assert problems == ['4 processing errors in 5 s and no set processed']
    level, problems = assess(HealthSnapshot(processing_errors=1, processed=2))
    assert (level, problems) == (Level.WARN, ['1 processing errors in 5 s'])


def test_warnings_are_listed_together():
    level, problems = assess(HealthSnapshot(
        random_weights=True, bad_inputs=2, subscribed=True,
        silent_inputs=('left/image_rect', 'right/camera_info'), window_seconds=5.0))
    assert level is Level.WARN
    assert problems == ['random weights', '2 bad inputs',
                        'no messages on left/image_rect, right/camera_info for over 5 s']


def test_an_error_stays_an_error_beside_warnings():
    level, problems = assess(HealthSnapshot(processing_errors=1, bad_inputs=1))
    assert level is Level.ERROR and problems[1:] == ['1 bad inputs']


LEFT, RIGHT = 'left/image_rect', 'right/image_rect'


def test_camera_infos_without_their_images_name_the_transport_and_the_fix():
    """Infos arrive, images do not: WARN with the cause, instead of 'no messages on'."""
    level, problems = assess(HealthSnapshot(
        processed=0, subscribed=True, silent_inputs=(LEFT, RIGHT),
        cameras=(CameraTraffic(LEFT, 0, 10), CameraTraffic(RIGHT, 1, 10))))
    assert level is Level.WARN
    assert problems == [
        f'images lost: 0 on {LEFT} for 10 CameraInfos, 1 on {RIGHT} for 10 CameraInfos '
        "in 5 s; large messages are probably lost in transport (the sender's Fast DDS "
        f'shared memory is too small): configure the camera driver as {TRANSPORT_DOCS} says']
    assert TRANSPORT_DOCS == 'docs/transport.md#configuring-the-sender'


def test_one_starved_camera_and_other_silent_topics_are_both_reported():
    """Only the starved image topic leaves the 'no messages' list."""
    level, problems = assess(HealthSnapshot(
        subscribed=True, silent_inputs=(LEFT, 'right/camera_info'),
        cameras=(CameraTraffic(LEFT, 1, 5), CameraTraffic(RIGHT, 5, 0))))
    assert level is Level.WARN
    assert problems[0].startswith(f'images lost: 1 on {LEFT} for 5 CameraInfos in 5 s;')
    assert problems[1:] == ['no messages on right/camera_info for over 5 s']


@pytest.mark.parametrize('images, infos, lost', [
    (10, 10, False),  # all there
    (8, 10, False),  # 80 %: above the limit
    (7, 10, True),  # 70 %: below three quarters
    (2, 3, False),  # one image in flight at the window's edge
    (1, 3, True),
    (0, 1, False),  # too few infos to judge (start-up, a slow camera)
    (0, 2, True),
    (112, 150, True),  # a 30 Hz camera losing a quarter of its images
    (113, 150, False),
    (0, 0, False),  # nothing at all: the silent-input check's business
    (12, 5, False),  # more images than infos (infos dropped): not this problem
])
def test_images_count_as_lost_below_half_the_info_count(images, infos, lost):
    """The threshold: two infos more than images, and fewer than three quarters as many."""
    camera = CameraTraffic(LEFT, images, infos)
    assert camera.images_lost is lost
    level, problems = assess(HealthSnapshot(processed=1, subscribed=True, cameras=(camera,)))
    assert (level is Level.WARN) is lost
    assert bool(problems) is lost


def test_lost_images_are_reported_without_output_subscribers():
    """Unlike a silent input, lost images are a fault even when nobody listens yet."""
    level, problems = assess(HealthSnapshot(cameras=(CameraTraffic(RIGHT, 0, 5),)))
    assert level is Level.WARN and problems[0].startswith('images lost: 0 on right/image_rect')
