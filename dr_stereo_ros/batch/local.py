"""The local engine: ``--workers N`` spawned processes on this machine, one model each."""

from __future__ import annotations

import multiprocessing
from multiprocessing.connection import Connection, wait as wait_for
import signal
from typing import Any, Dict, List, Optional, Tuple

from .planning import WorkUnit
from .work import BagWorker, BatchSettings, EstimatorFactory, UnitResult


def _worker_main(conn: Connection, settings: BatchSettings,
                 estimator_factory: Optional[EstimatorFactory], device: Optional[str]) -> None:
    """Run units sent over ``conn`` until it closes (the worker process's body)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the coordinator's
    worker = BagWorker(settings, estimator_factory, device)
    while True:
        try:
            unit = conn.recv()
        except (EOFError, OSError):
            return
        if unit is None:
            return
        conn.send(worker.run(unit))


class _Process:
    """One worker process and its pipe."""

    def __init__(self, context: Any, settings: BatchSettings,
                 estimator_factory: Optional[EstimatorFactory], device: Optional[str]) -> None:
        self.conn, child = context.Pipe()
        self.process = context.Process(target=_worker_main, name='dr-stereo-batch-worker',
                                       args=(child, settings, estimator_factory, device),
                                       daemon=True)
        self.process.start()
        child.close()
        self.unit: Optional[WorkUnit] = None

    def stop(self, timeout: float = 5.0) -> None:
        try:
            self.conn.send(None)
        except (OSError, ValueError):
            pass
        self.process.join(timeout)
        if self.process.is_alive():
            self.process.kill()
            self.process.join()
        self.conn.close()


class LocalEngine:
    """``workers`` processes of ``settings.threads`` threads; CUDA: worker i on GPU i % n."""

    def __init__(self, workers: int, settings: BatchSettings,
                 estimator_factory: Optional[EstimatorFactory] = None) -> None:
        """Start nothing yet (workers start with their first unit)."""
        if workers < 1:
            msg = f'workers must be >= 1, got {workers}'
            raise ValueError(msg)
        self.workers = workers
        self.settings = settings
        self._factory = estimator_factory
        self._context = multiprocessing.get_context('spawn')
        self._slots: List[Optional[_Process]] = [None] * workers
        self._devices = self._worker_devices(settings.config.model.device, workers)

    @staticmethod
    def _worker_devices(device: str, workers: int) -> List[Optional[str]]:
        if device not in ('auto', 'cuda'):
            return [None] * workers
        import torch

        count = torch.cuda.device_count() if torch.cuda.is_available() else 0
        return [f'cuda:{i % count}' if count else None for i in range(workers)]

    def describe(self) -> str:
        """Return e.g. 'local, 2 workers x 1 thread'."""
        threads = self.settings.threads
        return (f"local, {self.workers} worker{'s' if self.workers != 1 else ''} x "
                f"{threads} thread{'s' if threads != 1 else ''}")

    def submit(self, unit: WorkUnit) -> None:
        """Send ``unit`` to an idle worker (starting or replacing it)."""
        for i, proc in enumerate(self._slots):
            if proc is not None and proc.unit is not None:
                continue
            if proc is None or not proc.process.is_alive():
                proc = self._slots[i] = _Process(self._context, self.settings,
                                                 self._factory, self._devices[i])
            proc.unit = unit
            proc.conn.send(unit)
            return
        msg = 'no idle worker'
        raise RuntimeError(msg)

    def wait(self) -> Tuple[WorkUnit, Optional[UnitResult], str]:
        """Wait for a unit to finish or its worker to die."""
        busy: Dict[Any, _Process] = {}
        for proc in self._slots:
            if proc is not None and proc.unit is not None:
                busy[proc.conn] = proc
                busy[proc.process.sentinel] = proc
        if not busy:
            msg = 'no unit is running'
            raise RuntimeError(msg)
        ready = wait_for(list(busy))
        proc = busy[ready[0]]
        unit, proc.unit = proc.unit, None
        if proc.conn.poll():
            try:
                return unit, proc.conn.recv(), ''
            except (EOFError, OSError):
                pass
        proc.process.join(5.0)
        code = proc.process.exitcode
        self._slots[self._slots.index(proc)] = None
        proc.conn.close()
        if proc.process.is_alive():
            proc.process.kill()
        return unit, None, f'worker process exited with code {code}'

    def close(self) -> None:
        """Stop every worker process."""
        for i, proc in enumerate(self._slots):
            if proc is not None:
                proc.stop()
                self._slots[i] = None

    def __enter__(self) -> 'LocalEngine':
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
