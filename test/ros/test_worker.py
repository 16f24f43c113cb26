"""Tests of the newest-item-wins worker thread."""

import threading

from dr_stereo_ros.ros.worker import LatestWorker


def test_newest_item_wins_and_drops_are_returned():
    """While busy, waiting items are replaced (and handed back); the newest runs."""
    gate = threading.Event()
    started = threading.Event()
    seen = []

    def handler(item):
        seen.append(item)
        started.set()
        gate.wait(5)

    worker = LatestWorker(handler, on_error=lambda exc: None)
    try:
        assert worker.submit(0) is None
        assert started.wait(5)
        assert worker.submit(1) is None
        assert worker.submit(2) == 1
        assert worker.submit(3) == 2
        assert not worker.idle
        gate.set()
        done = threading.Event()
        worker.submit(4)  # replaces 3 or runs after it
        while not done.wait(0.01):
            if worker.idle:
                done.set()
        assert seen[0] == 0 and seen[-1] == 4 and 1 not in seen and 2 not in seen
        assert worker.processed == len(seen)
    finally:
        worker.stop()


def test_errors_do_not_kill_the_thread():
    """A raising handler reports to on_error and the next item still runs."""
    errors, seen = [], []
    done = threading.Event()

    def handler(item):
        if item == 'bad':
            raise RuntimeError('boom')
        seen.append(item)
        done.set()

    worker = LatestWorker(handler, on_error=errors.append)
    try:
        worker.submit('bad')
        while not worker.idle:
            threading.Event().wait(0.01)
        worker.submit('good')
        assert done.wait(5)
        assert seen == ['good'] and [str(e) for e in errors] == ['boom']
    finally:
        worker.stop()


def test_stop_says_whether_the_thread_ended():
    """stop() joins an idle worker; a handler still busy after the timeout is reported."""
    assert LatestWorker(lambda item: None, on_error=lambda exc: None).stop(5) is True
    gate, started = threading.Event(), threading.Event()

    def handler(item):
        started.set()
        gate.wait(5)

    worker = LatestWorker(handler, on_error=lambda exc: None)
    worker.submit('slow')
    assert started.wait(5)
    assert worker.stop(0.05) is False
    gate.set()
    assert worker.stop(5) is True
