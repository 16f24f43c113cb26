"""The node's diagnostics verdict (processing.health)."""

from dr_stereo_ros.processing.health import assess, HealthSnapshot, Level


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
