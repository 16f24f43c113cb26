"""The Ray engine: ``--ray [ADDRESS]`` runs the workers as :class:`~.work.BagWorker` actors."""

from __future__ import annotations

from typing import Any, Dict, Optional, Tuple

from .planning import WorkUnit
from .work import BagWorker, BatchSettings, EstimatorFactory, UnitResult

#: Object store of a local cluster: units and reports are small.
LOCAL_OBJECT_STORE_BYTES = 100 * 1024 * 1024


def ray_module() -> Any:
    """Import ray; raise RuntimeError with the install hint when it is missing."""
    try:
        import ray
    except ImportError as exc:
        msg = ('--ray needs the ray package: pip install ray==2.60.0 '
               '(it is in requirements.txt)')
        raise RuntimeError(msg) from exc
    return ray


class RayEngine:
    """
    Ray actors as workers, ``settings.threads`` CPUs each (and a GPU where available).

    :param address: 'auto', 'HOST:PORT' or 'ray://...'; None: a local cluster, shut down.
    :param workers: number of actors; None: as the cluster's CPUs (or GPUs) allow.
    """

    def __init__(self, settings: BatchSettings, address: Optional[str] = None,
                 workers: Optional[int] = None,
                 estimator_factory: Optional[EstimatorFactory] = None,
                 num_cpus: Optional[int] = None) -> None:
        """Start or attach to the cluster and size the actor pool."""
        ray = self._ray = ray_module()
        self.settings = settings
        self._factory = estimator_factory
        self._owns = False
        self.address = address or 'new local cluster'
        if ray.is_initialized():
            self.address = 'cluster of this process'
        else:
            self._owns = True  # from here on, close() shuts down what init started
            try:
                if address is None:
                    ray.init(address='local', num_cpus=num_cpus, include_dashboard=False,
                             object_store_memory=LOCAL_OBJECT_STORE_BYTES,
                             log_to_driver=False, configure_logging=False)
                else:
                    ray.init(address=address, log_to_driver=False, configure_logging=False)
            except BaseException:
                self.close()
                raise
        try:
            resources = ray.cluster_resources()
            gpus = int(resources.get('GPU', 0))
            self.gpu_per_worker = 1 if gpus and settings.config.model.device != 'cpu' else 0
            cpus = max(1, int(resources.get('CPU', 1)))
            if settings.threads > cpus:
                msg = (f'each actor asks for --threads {settings.threads} CPUs but the '
                       f'cluster has {cpus}; lower --threads')
                raise ValueError(msg)
            fit = cpus // settings.threads
            if self.gpu_per_worker:
                fit = min(fit, gpus)
            self.workers = workers or max(1, fit)
            self._actor_class = ray.remote(BagWorker).options(
                num_cpus=settings.threads, num_gpus=self.gpu_per_worker, max_restarts=0,
                max_task_retries=0)
            self._actors: list = [None] * self.workers
            self._running: Dict[Any, Tuple[int, WorkUnit]] = {}
            self.cpus = cpus
        except BaseException:
            self.close()
            raise

    def describe(self) -> str:
        """Return e.g. 'ray (local cluster, 2 CPUs), 2 actors x 1 thread'."""
        gpu = ', 1 GPU each' if self.gpu_per_worker else ''
        threads = self.settings.threads
        return (f'ray ({self.address}, {self.cpus} CPUs), {self.workers} '
                f"actor{'s' if self.workers != 1 else ''} x {threads} "
                f"thread{'s' if threads != 1 else ''}{gpu}")

    def submit(self, unit: WorkUnit) -> None:
        """Run ``unit`` on an idle actor (created on first use or after a death)."""
        busy = {slot for slot, _ in self._running.values()}
        slot = next(i for i in range(self.workers) if i not in busy)
        if self._actors[slot] is None:
            self._actors[slot] = self._actor_class.remote(self.settings, self._factory)
        self._running[self._actors[slot].run.remote(unit)] = (slot, unit)

    def wait(self) -> Tuple[WorkUnit, Optional[UnitResult], str]:
        """Wait for a unit to end, or its actor to die."""
        ray = self._ray
        ready, _ = ray.wait(list(self._running), num_returns=1)
        slot, unit = self._running.pop(ready[0])
        try:
            return unit, ray.get(ready[0]), ''
        except (ray.exceptions.RayActorError, ray.exceptions.WorkerCrashedError,
                ray.exceptions.ObjectLostError) as exc:
            actor, self._actors[slot] = self._actors[slot], None
            try:
                ray.kill(actor)
            except Exception:  # already gone
                pass
            first = str(exc).strip().splitlines()
            return unit, None, f'{type(exc).__name__}: {first[0] if first else ""}'

    def close(self) -> None:
        """Kill the actors; shut a cluster this engine started down (always)."""
        ray = self._ray
        try:
            for actor in getattr(self, '_actors', []):
                if actor is not None:
                    try:
                        ray.kill(actor)
                    except Exception:  # already gone
                        pass
            self._actors = [None] * getattr(self, 'workers', 0)
            self._running = {}
        finally:
            if self._owns:
                self._owns = False
                ray.shutdown()

    def __enter__(self) -> 'RayEngine':
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
