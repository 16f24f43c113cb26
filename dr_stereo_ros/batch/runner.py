"""Run a batch: plan bags, run units on an engine, assemble outputs (only complete ones)."""

from __future__ import annotations

from pathlib import Path
import shutil
import time
from typing import Callable, Dict, Iterable, List, Optional

from tqdm import tqdm

from .assemble import merge_part_bags, merge_previews, merge_reports
from .planning import bag_digest, BagPlan, find_bags, plan_bags, WorkUnit
from .records import check_complete, read_record, settings_fingerprint, \
    write_record
from .scheduler import Engine, run_units
from .summary import BagOutcome, BagStatus, BatchSummary
from .work import BatchSettings, UnitResult
from ..inference import BUNDLED_WEIGHTS
from ..inference.export import file_sha256
from ..replay.errors import ReplayError
from ..replay.offline import check_outcome
from ..replay.report import ReplayReport

WORK_DIR = '.dr_stereo_batch'


def weights_digest(settings: BatchSettings) -> str:
    """Return the sha256 of the weights the workers load ('none' without a file)."""
    checkpoint = settings.config.model.checkpoint
    path = Path(checkpoint) if checkpoint else BUNDLED_WEIGHTS
    if checkpoint and not path.is_file():
        msg = (f'checkpoint {checkpoint!r} does not exist; give a dr_stereo_ros checkpoint '
               'file or leave it empty for the bundled weights')
        raise FileNotFoundError(msg)
    return file_sha256(path) if path.is_file() else 'none'


class _Bag:
    """A planned bag's state while the batch runs."""

    def __init__(self, plan: BagPlan, outcome: BagOutcome, work: Path) -> None:
        self.plan = plan
        self.outcome = outcome
        self.work = work
        self.digest = ''
        self.replace = False
        self.results: Dict[int, UnitResult] = {}
        self.units: List[WorkUnit] = []
        self.started: Optional[float] = None


class BatchRun:
    """
    One batch over ``inputs`` (bags, folders, globs) into ``output_dir``.

    :param resume: skip bags whose output is complete; else an existing output fails.
    :param chunk_sets: units of this many sets; None: :func:`~.planning.auto_chunk_sets`.
    """

    def __init__(self, inputs: Iterable[str], output_dir: str, settings: BatchSettings, *,
                 resume: bool = False, chunk_sets: Optional[int] = None,
                 progress: bool = False, log: Callable[[str], None] = print) -> None:
        self.inputs = list(inputs)
        self.output_dir = Path(output_dir)
        self.settings = settings
        self.resume = resume
        self.chunk_sets = chunk_sets
        self.progress = progress
        self.log = log
        self._bar: Optional[tqdm] = None

    def run(self, engine_factory: Callable[[], Engine],
            describe: str = '') -> BatchSummary:
        """
        Run the batch; ``engine_factory`` is called only when there is work.

        :raises FileNotFoundError: when the checkpoint does not exist.
        :raises KeyboardInterrupt: after the workers are stopped.
        """
        started = time.perf_counter()
        fingerprint = settings_fingerprint(self.settings, weights_digest(self.settings))
        summary = BatchSummary(describe, str(self.output_dir))
        bags, problems = find_bags(self.inputs)
        summary.bags += [BagOutcome(problem.split(':')[0], error=problem)
                         for problem in problems]
        self.output_dir.mkdir(parents=True, exist_ok=True)
        plans = plan_bags(bags, topics=self.settings.topics, chunk_sets=self.chunk_sets,
                          limit=self.settings.limit)
        states = [self._prepare(plan, fingerprint) for plan in plans]
        summary.bags += [state.outcome for state in states]
        todo = [s for s in states if s.units]
        units = [unit for state in todo for unit in state.units]
        if units:
            engine = engine_factory()
            summary.engine = engine.describe()
            total = sum(s.plan.max_sets for s in todo)
            self._bar = tqdm(total=total, unit='set', desc='batch', disable=not self.progress)
            try:
                run_units(engine, units,
                          lambda unit, result, tries: self._done(
                              states[unit.bag_index], unit, result, tries, fingerprint),
                          cancelled=lambda unit: self._cancelled(states[unit.bag_index]))
            finally:
                self._bar.close()
                engine.close()
        for state in todo:
            if state.outcome.status is BagStatus.FAILED:
                shutil.rmtree(state.work, ignore_errors=True)
        try:
            (self.output_dir / WORK_DIR).rmdir()
        except OSError:
            pass  # not empty (another batch?) or absent
        summary.seconds = time.perf_counter() - started
        return summary

    def _prepare(self, plan: BagPlan, fingerprint: dict) -> _Bag:
        output = self.output_dir / plan.output_name
        outcome = BagOutcome(plan.input_bag, str(output), error=plan.error)
        state = _Bag(plan, outcome, self.output_dir / WORK_DIR / plan.output_name)
        if plan.error is not None:
            return state
        try:
            state.digest = bag_digest(Path(plan.input_bag))
        except OSError as exc:
            outcome.error = f'cannot read the bag to digest it: {exc}'
            return state
        if output.exists():
            complete, why = check_complete(output, state.digest, fingerprint)
            if not self.resume:
                outcome.error = (f'output {output} exists already; --resume skips complete '
                                 'outputs, or remove it / choose another --output-dir')
                return state
            if complete:
                outcome.status = BagStatus.COMPLETE
                outcome.report = (read_record(output) or {}).get('report')
                return state
            if read_record(output) is None:
                outcome.error = (f'output {output} exists but is no dr-stereo-batch output '
                                 f'({why}); remove it or choose another --output-dir')
                return state
            state.replace = True  # ours, but stale: made again, then swapped in
            self.log(f'redoing {output}: {why}')
        if state.work.exists():
            shutil.rmtree(state.work)  # what an interrupted run left
        state.units = [WorkUnit(plan.index, part, plan.input_bag, sets,
                                str(state.work / f'part-{part:04d}'), plan.output_name,
                                previews=bool(self.settings.preview))
                       for part, sets in enumerate(plan.ranges)]
        outcome.units = len(state.units)
        return state

    def _cancelled(self, state: _Bag) -> bool:
        if state.started is None:
            state.started = time.perf_counter()
        return state.outcome.error is not None

    def _done(self, state: _Bag, unit: WorkUnit, result: UnitResult, tries: int,
              fingerprint: dict) -> None:
        outcome = state.outcome
        outcome.retries += tries - 1
        if self._bar is not None and result.report:
            self._bar.update(result.report['pairs'])
        if outcome.error is not None:
            return  # the bag failed already
        if result.error is not None:
            outcome.error = result.error
            self._finish_line(state)
            return
        state.results[unit.part] = result
        if len(state.results) < len(state.units):
            return
        try:
            self._assemble(state, fingerprint)
            outcome.status = BagStatus.DONE
        except (ReplayError, OSError) as exc:
            outcome.error = str(exc)
            if isinstance(exc, ReplayError) and exc.report is not None:
                outcome.report = exc.report.to_dict()
        outcome.seconds = time.perf_counter() - (state.started or time.perf_counter())
        self._finish_line(state)

    def _assemble(self, state: _Bag, fingerprint: dict) -> None:
        units = state.units
        reports = [state.results[u.part].report for u in units]
        output = Path(state.outcome.output_bag)
        report: ReplayReport = merge_reports(reports, str(output))
        state.outcome.report = report.to_dict()
        check_outcome(report, self.settings.config)
        if len(units) == 1:
            assembled = units[0].part_bag
        else:
            assembled = state.work / 'assembled' / state.plan.output_name
            assembled.parent.mkdir(parents=True, exist_ok=True)
            written = merge_part_bags([u.part_bag for u in units], assembled,
                                      report.storage)
            if written != report.outputs_written:
                msg = f'{assembled}: reassembled {written} messages, the units wrote ' \
                      f'{report.outputs_written}'
                raise ReplayError(msg)
        write_record(assembled, {'input': state.plan.input_bag, 'input_digest': state.digest,
                                 'settings': fingerprint, 'sets': report.pairs,
                                 'processed': report.processed,
                                 'outputs_written': report.outputs_written,
                                 'units': len(units), 'report': report.to_dict()})
        if self.settings.preview:
            merge_previews([u.preview_dir for u in units], [r['processed'] for r in reports],
                           Path(self.settings.preview) / state.plan.output_name)
        if state.replace:
            stale = state.work / 'stale'
            output.rename(stale)
        assembled.rename(output)
        shutil.rmtree(state.work, ignore_errors=True)

    def _finish_line(self, state: _Bag) -> None:
        outcome = state.outcome
        report = outcome.report or {}
        text = (f'failed {outcome.input_bag}: {outcome.error}' if outcome.error else
                f'done   {outcome.input_bag}: {report.get("processed", 0)}/'
                f'{report.get("pairs", 0)} sets in {outcome.seconds:.1f} s -> '
                f'{outcome.output_bag}')
        if self._bar is not None and not self._bar.disable:
            self._bar.write(text)
        else:
            self.log(text)
