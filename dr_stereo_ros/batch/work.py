"""What a worker does: load the model once, then replay units with ``replay_bag``."""

from __future__ import annotations

from dataclasses import dataclass, field
import os
from pathlib import Path
import shutil
import socket
import time
import traceback
from typing import Any, Callable, Dict, Optional

from .planning import WorkUnit
from ..inference.threads import DEFAULT_THREADS
from ..processing import create_estimator, StereoConfig
from ..replay.errors import ReplayError
from ..replay.offline import replay_bag
from ..replay.topics import TopicChoice

#: Makes the estimator of a worker from the batch's settings (tests pass stubs).
EstimatorFactory = Callable[[StereoConfig], Any]


@dataclass(frozen=True)
class BatchSettings:
    """
    The replay settings of every bag (``dr-stereo-replay``'s options).

    ``threads``: torch threads per worker; ``preview``: a folder (one subfolder per bag).
    """

    config: StereoConfig = field(default_factory=StereoConfig)
    topics: TopicChoice = field(default_factory=TopicChoice)
    storage: Optional[str] = None
    output_namespace: Optional[str] = None
    limit: Optional[int] = None
    threads: int = DEFAULT_THREADS
    preview: Optional[str] = None


@dataclass(frozen=True)
class UnitResult:
    """A unit's result: ``report`` dict (None: failed early), ``error`` or None, ``seconds``."""

    bag_index: int
    part: int
    report: Optional[Dict[str, Any]] = None
    error: Optional[str] = None
    seconds: float = 0.0
    worker: str = ''


class BagWorker:
    """
    A worker: one model at a fixed thread count; a load failure fails every unit instead.

    :param device: overrides ``settings.config.model.device``; None keeps it.
    """

    def __init__(self, settings: BatchSettings,
                 estimator_factory: Optional[EstimatorFactory] = None,
                 device: Optional[str] = None) -> None:
        """Set the thread count and load the model."""
        import dataclasses

        import torch

        torch.set_num_threads(settings.threads)
        config = settings.config
        if device is not None:
            config = dataclasses.replace(
                config, model=dataclasses.replace(config.model, device=device))
        self.settings = dataclasses.replace(settings, config=config)
        self.warnings = []
        self.load_error: Optional[str] = None
        self.name = f'{socket.gethostname()}:{os.getpid()}'
        try:
            if estimator_factory is not None:
                self.estimator = estimator_factory(config)
            else:
                self.estimator = create_estimator(config.model, config.processing,
                                                  warn=self.warnings.append)
        except Exception as exc:  # reported with every unit
            self.estimator = None
            self.load_error = f'the worker cannot load the model: {type(exc).__name__}: {exc}'

    def run(self, unit: WorkUnit) -> UnitResult:
        """Replay one unit into its emptied part bag; never raises for a bad bag."""
        started = time.perf_counter()
        if self.load_error is not None:
            return UnitResult(unit.bag_index, unit.part, error=self.load_error,
                              worker=self.name)
        part_dir = Path(unit.part_dir)
        if part_dir.exists():
            shutil.rmtree(part_dir)
        part_dir.mkdir(parents=True)
        settings = self.settings
        report = None
        error = None
        try:
            replay = replay_bag(unit.input_bag, unit.part_bag, config=settings.config,
                                topics=settings.topics, estimator=self.estimator,
                                storage=settings.storage,
                                output_namespace=settings.output_namespace,
                                preview_dir=unit.preview_dir if unit.previews else None,
                                warn=lambda message: None, sets=unit.sets)
            replay.warnings[:0] = self.warnings
            report = replay.to_dict()
        except ReplayError as exc:
            error = str(exc)
            report = exc.report.to_dict() if exc.report is not None else None
        except Exception as exc:  # a bug must fail its bag, not the batch
            where = traceback.format_exc(limit=-1).strip().splitlines()[-2:]
            error = f'unexpected {type(exc).__name__}: {exc} ({" ".join(where)})'
        return UnitResult(unit.bag_index, unit.part, report, error,
                          time.perf_counter() - started, self.name)
