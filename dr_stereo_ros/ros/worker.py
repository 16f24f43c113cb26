"""A worker thread that always processes the newest submitted item."""

from __future__ import annotations

import threading
from typing import Any, Callable, Optional

_NOTHING = object()


class LatestWorker:
    """
    Run ``handler(item)`` on a thread named ``name``, newest item first, no queue.

    Exceptions from ``handler`` go to ``on_error``; the thread keeps running.
    """

    def __init__(self, handler: Callable[[Any], None], *,
                 on_error: Callable[[Exception], None], name: str = 'latest_worker') -> None:
        """Start the thread."""
        self._handler = handler
        self._on_error = on_error
        self._cond = threading.Condition()
        self._pending: Any = _NOTHING
        self._busy = False
        self._stopping = False
        self.processed = 0
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def submit(self, item: Any) -> Optional[Any]:
        """Hand over ``item`` without blocking; return the waiting item it replaced, or None."""
        with self._cond:
            replaced = None if self._pending is _NOTHING else self._pending
            self._pending = item
            self._cond.notify()
        return replaced

    @property
    def idle(self) -> bool:
        """Return True when nothing is waiting or running."""
        with self._cond:
            return self._pending is _NOTHING and not self._busy

    def stop(self, timeout: float = 10.0) -> bool:
        """Stop after the current item and join; return False if it still ran at ``timeout``."""
        with self._cond:
            self._stopping = True
            self._pending = _NOTHING
            self._cond.notify()
        self._thread.join(timeout)
        return not self._thread.is_alive()

    def _run(self) -> None:
        while True:
            with self._cond:
                while self._pending is _NOTHING and not self._stopping:
                    self._cond.wait()
                if self._stopping:
                    return
                item, self._pending = self._pending, _NOTHING
                self._busy = True
            try:
                self._handler(item)
            except Exception as exc:  # the worker must survive anything a set does
                self._on_error(exc)
            finally:
                with self._cond:
                    self._busy = False
                    self.processed += 1
