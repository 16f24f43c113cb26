"""Offline bag replay over the node's processing core: every set, into a new bag."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
import time
import traceback
from typing import Any, Callable, Dict, Optional, Union

import numpy as np
from tqdm import tqdm

from .bag import (bag_messages, bag_storage, BagWriter, jazzy_typestore, open_reader,
                  topic_connections, topic_types)
from .errors import ReplayError
from .report import ReplayReport
from .topics import find_stereo_topics, output_topic, StereoTopics, TopicChoice
from ..processing import (create_estimator, MessageClasses, ProcessingResult, Slot,
                          StereoConfig, StereoProcessor, StereoSynchronizer, SyncedSet)
from ..processing.errors import Reason
from ..processing.pipeline import PipelineStats, SetOutcome, SetPipeline
from ..processing.sync import header_stamp_ns
from ..visualization import colourize_depth, colourize_disparity, colourize_uncertainty, \
    write_png

#: Skipped-set messages kept in the report (the counts are always complete).
MAX_WARNINGS = 20
#: Unexpected processing errors logged as they happen (the count is always complete).
MAX_ERROR_LOGS = 3


@dataclass(frozen=True)
class SetRange:
    """
    The sets [``start``, ``stop``) of a bag, in stamp order (``stop`` None: to the end).

    Earlier sets are paired but neither processed nor counted.

    :raises ValueError: for a negative or empty range.
    """

    start: int = 0
    stop: Optional[int] = None

    def __post_init__(self) -> None:
        if self.start < 0 or (self.stop is not None and self.stop <= self.start):
            msg = f'a set range needs 0 <= start < stop, got [{self.start}, {self.stop})'
            raise ValueError(msg)


def write_previews(directory: Union[str, Path], index: int, result: ProcessingResult) -> None:
    """Write ``NNNNNN_{disparity,uncertainty,depth}.png`` of set ``index`` to ``directory``."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    stem = f'{index:06d}'
    if result.disparity is not None:
        write_png(directory / f'{stem}_disparity.png', colourize_disparity(result.disparity))
    if result.uncertainty is not None:
        write_png(directory / f'{stem}_uncertainty.png',
                  colourize_uncertainty(result.uncertainty))
    if result.depth is not None:
        finite = result.depth[np.isfinite(result.depth)]
        near, far = (np.percentile(finite, [2, 98]) if finite.size else (0.0, 1.0))
        far = max(float(far), float(near) + 1e-3)
        write_png(directory / f'{stem}_depth.png',
                  colourize_depth(result.depth, max(0.0, float(near)), far))


class _Replay:
    """One replay's state: writes, counts and previews each processed set."""

    def __init__(self, pipeline: SetPipeline, writer: BagWriter, report: ReplayReport,
                 namespace: str, preview_dir: Optional[Path],
                 on_result: Optional[Callable[[ProcessingResult], None]],
                 warn: Callable[[str], None]) -> None:
        self.pipeline = pipeline
        self.stats = PipelineStats()
        self.writer = writer
        self.report = report
        self.namespace = namespace
        self.preview_dir = preview_dir
        self.on_result = on_result
        self.warn = warn
        self.log_times: Dict[int, int] = {}

    def take_log_time(self, synced: SyncedSet) -> int:
        """Return the log time of a set's left image, forgetting it and older ones."""
        log_time = self.log_times.pop(synced.stamp_ns, synced.stamp_ns)
        for stamp in [s for s in self.log_times if s < synced.stamp_ns]:
            del self.log_times[stamp]
        return log_time

    def process(self, synced: SyncedSet) -> None:
        self.stats.set_synced()
        log_time = self.take_log_time(synced)
        outcome = self.pipeline.run(synced)
        index = self.stats.counts.processed
        for out, msg in outcome.messages.items():
            self.writer.write(output_topic(self.namespace, out.value), msg, log_time)
        self.stats.record(outcome)
        self.fill_report()
        if outcome.skip is Reason.PROCESSING_ERROR:
            self._processing_error(outcome)
        elif not outcome.published:
            if len(self.report.warnings) < MAX_WARNINGS:
                self.report.warnings.append(
                    f'set at stamp {outcome.stamp_ns} ns skipped: '
                    f'[{outcome.skip.value}] {outcome.detail}')
        else:
            self.report.outputs_written = dict(self.writer.counts)
            if self.preview_dir is not None:
                write_previews(self.preview_dir, index, outcome.result)
            if self.on_result is not None:
                self.on_result(outcome.result)

    def count_skip(self, reason: Reason, number: int = 1) -> None:
        """Count messages skipped outside a set (stamp jumps, unmatched images)."""
        self.stats.count_skip(reason, number)
        self.fill_report()

    def fill_report(self) -> None:
        """Copy the counters into the report (it is current after every set)."""
        stats, report = self.stats, self.report
        counts = stats.counts
        report.pairs, report.processed = counts.sets, counts.processed
        report.skipped = {reason.value: n for reason, n in stats.skipped().items()}
        report.issues = {reason.value: n for reason, n in stats.issues().items()}
        report.network_ms = stats.network_ms_mean

    def _processing_error(self, outcome: SetOutcome) -> None:
        count = self.report.skipped[Reason.PROCESSING_ERROR.value]
        if count > MAX_ERROR_LOGS:
            return
        frames = traceback.extract_tb(outcome.error.__traceback__) if outcome.error else []
        where = f' (at {Path(frames[-1].filename).name}:{frames[-1].lineno})' if frames else ''
        message = (f'set at stamp {outcome.stamp_ns} ns skipped '
                   f'[{Reason.PROCESSING_ERROR.value}]: {outcome.detail}{where}')
        if count == MAX_ERROR_LOGS:
            message += '; further processing errors are only counted'
        _warn(self.report, self.warn, message)


def replay_bag(input_bag: Union[str, Path], output_bag: Union[str, Path], *,
               config: StereoConfig = StereoConfig(), topics: TopicChoice = TopicChoice(),
               estimator: Any = None, storage: Optional[str] = None,
               output_namespace: Optional[str] = None,
               preview_dir: Optional[Union[str, Path]] = None, limit: Optional[int] = None,
               progress: bool = False, warn: Callable[[str], None] = print,
               on_result: Optional[Callable[[ProcessingResult], None]] = None,
               sets: Optional[SetRange] = None) -> ReplayReport:
    """
    Replay ``input_bag`` through DR-Stereo and write the outputs to ``output_bag``.

    Rejected sets and sets that raise are skipped, counted in ``report.skipped``.

    :param input_bag: rosbag2 directory or .mcap / .db3 file; ``output_bag``: a new path.
    :param config: settings (``image_transport`` is ignored: the bag's types decide).
    :param topics: input topics given explicitly; the others are found in the bag.
    :param estimator: a ready estimator; None loads ``config.model``.
    :param storage: 'mcap' or 'sqlite3', None: the input's; ``output_namespace``: None:
        the image topics' namespace.
    :param limit: stop after this many sets; ``sets``: only this :class:`SetRange` (then
        an empty result is no error).
    :param progress: tqdm bar on stderr; ``warn``, ``on_result``: callbacks.
    :raises ValueError: for both ``limit`` and ``sets``.
    :raises ReplayError: for an unusable bag, topics or output; ``exc.report`` holds
        what was done, and the output bag written so far is closed and readable.
    """
    if sets is not None and limit is not None:
        msg = 'give limit or sets, not both'
        raise ValueError(msg)
    input_bag, output_bag = Path(input_bag), Path(output_bag)
    report = ReplayReport(str(input_bag), str(output_bag))
    report.settings = dataclasses.asdict(config.processing)
    writer = None
    reader = None
    try:
        if output_bag.exists():
            msg = f'output bag {str(output_bag)!r} exists already; remove it or choose another'
            raise ReplayError(msg)
        reader = open_reader(input_bag)
        stereo = _choose_topics(reader, input_bag, topics, storage, output_namespace, report)
        estimator = _estimator(estimator, config, report, warn)
        typestore = jazzy_typestore()
        writer = BagWriter(output_bag, report.storage, typestore)
        processor = StereoProcessor(estimator, config.processing)
        gate_warning = processor.gate_warning()
        if gate_warning is not None:
            _warn(report, warn, gate_warning)
        pipeline = SetPipeline(processor, MessageClasses.from_typestore(typestore))
        replay = _Replay(pipeline, writer, report, report.output_namespace,
                         Path(preview_dir) if preview_dir else None, on_result, warn)
        started = time.perf_counter()
        _feed(reader, stereo.slots(), typestore, replay, config,
              sets or SetRange(0, limit), progress)
        report.seconds = time.perf_counter() - started
    except ReplayError as exc:
        report.error = str(exc)
        exc.report = report
        raise
    finally:
        if writer is not None:
            writer.close()
            report.outputs_written = dict(writer.counts)
        if reader is not None and reader.is_open:
            reader.close()
    if sets is None:
        check_outcome(report, config)
    return report


def _choose_topics(reader: Any, input_bag: Path, topics: TopicChoice, storage: Optional[str],
                   output_namespace: Optional[str], report: ReplayReport) -> StereoTopics:
    """Return the bag's stereo topics; fill the report's topics, storage and namespace."""
    stereo = find_stereo_topics(topic_types(reader), topics)
    report.topics = stereo.as_dict()
    report.ignored_topics = {t: info.msgcount for t, info in reader.topics.items()
                             if t not in stereo.slots()}
    report.storage = storage or bag_storage(input_bag)
    report.output_namespace = output_namespace or stereo.namespace()
    return stereo


def _estimator(estimator: Any, config: StereoConfig, report: ReplayReport,
               warn: Callable[[str], None]) -> Any:
    """Return ``estimator``, or load ``config.model``; record the weights in ``report``."""
    if estimator is None:
        estimator = create_estimator(config.model, config.processing,
                                     warn=lambda m: _warn(report, warn, m))
    report.weights = str(estimator.checkpoint or 'RANDOM WEIGHTS')
    return estimator


def _feed(reader: Any, slots: Dict[str, Slot], typestore: Any, replay: _Replay,
          config: StereoConfig, chosen: SetRange, progress: bool) -> None:
    """Synchronise the stereo messages in log-time order; process the sets of ``chosen``."""
    report = replay.report
    sync = StereoSynchronizer(config.sync, on_time_jump=lambda *_: replay.count_skip(
        Reason.TIME_JUMP_BACKWARDS))
    total = sum(c.msgcount for c in topic_connections(reader, slots))
    emitted = 0

    def room() -> bool:
        return chosen.stop is None or emitted < chosen.stop

    def handle(synced: SyncedSet) -> None:
        nonlocal emitted
        if emitted >= chosen.start:
            replay.process(synced)
        else:  # before the range: paired, not processed
            replay.take_log_time(synced)
        emitted += 1

    with tqdm(total=total, disable=not progress, unit='msg', desc='replay') as bar:
        for topic, log_time, msg in bag_messages(reader, slots, typestore):
            report.messages_read[topic] = report.messages_read.get(topic, 0) + 1
            slot = slots[topic]
            if slot is Slot.LEFT_IMAGE:
                replay.log_times[header_stamp_ns(msg)] = log_time
            for synced in sync.add(slot, msg):
                if room():
                    handle(synced)
            bar.update(1)
            bar.set_postfix(pairs=report.pairs)
            if not room():
                break
        for synced in sync.flush() if room() else ():
            if room():
                handle(synced)
    replay.count_skip(Reason.UNMATCHED_IMAGE, sync.stats.dropped_images)


def check_outcome(report: ReplayReport, config: StereoConfig = StereoConfig()) -> None:
    """Raise ReplayError (and set ``report.error``) when a whole-bag replay produced nothing."""
    if report.pairs and not report.processed:
        report.error = (f'none of the {report.pairs} synchronised sets could be processed: '
                        + ', '.join(f'{r} x{n}' for r, n in sorted(report.skipped.items())))
        raise ReplayError(report.error, report)
    if not report.pairs:
        if config.sync.unbounded:
            hint = 'is a left or right image topic empty?'
        elif config.sync.approximate:
            hint = ('no left/right stamps within approximate_sync_tolerance_seconds? raise '
                    'it, or set it to 0.0 to pair the nearest stamps')
        else:
            hint = ('left/right stamps never equal? set approximate_sync: true in '
                    '--params-file to pair the nearest stamps')
        report.error = (f'no synchronised stereo set in {report.input_bag}: '
                        f'{report.messages_read} messages read on the inputs ({hint})')
        raise ReplayError(report.error, report)


def _warn(report: ReplayReport, warn: Callable[[str], None], message: str) -> None:
    report.warnings.append(message)
    warn(message)
