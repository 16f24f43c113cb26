"""Reassemble a bag's units, in range order, into one output bag, report and previews folder."""

from __future__ import annotations

from pathlib import Path
import shutil
from typing import Any, Dict, List, Mapping, Sequence, Union

from ..processing.errors import Reason
from ..replay.bag import BagWriter, jazzy_typestore, open_reader, read_messages
from ..replay.offline import MAX_WARNINGS
from ..replay.report import ReplayReport

#: Skip reasons about the whole message stream (not about a set): each unit
#: counts them over what it read, and only the last unit read the whole bag.
STREAM_REASONS = frozenset({Reason.UNMATCHED_IMAGE.value, Reason.TIME_JUMP_BACKWARDS.value})


def merge_reports(parts: Sequence[Mapping[str, Any]], output_bag: str) -> ReplayReport:
    """Return a whole bag's report from its units' (in range order): counts add up."""
    first, last = parts[0], parts[-1]
    report = ReplayReport(first['input_bag'], str(output_bag))
    for name in ('storage', 'topics', 'output_namespace', 'weights', 'settings',
                 'ignored_topics'):
        setattr(report, name, first[name])
    report.messages_read = dict(last['messages_read'])
    network = 0.0
    for part in parts:
        report.pairs += part['pairs']
        report.processed += part['processed']
        report.seconds += part['seconds']
        network += part['network_ms'] * part['processed']
        for topic, count in part['outputs_written'].items():
            report.outputs_written[topic] = report.outputs_written.get(topic, 0) + count
        for reason, count in part['skipped'].items():
            if reason not in STREAM_REASONS:
                report.count_skip(reason, count)
        for reason, count in part['issues'].items():
            report.issues[reason] = report.issues.get(reason, 0) + count
        for warning in part['warnings']:
            if warning not in report.warnings and len(report.warnings) < MAX_WARNINGS:
                report.warnings.append(warning)
    for reason, count in last['skipped'].items():
        if reason in STREAM_REASONS:
            report.count_skip(reason, count)
    report.network_ms = network / report.processed if report.processed else 0.0
    return report


def merge_part_bags(parts: Sequence[Union[str, Path]], output_bag: Union[str, Path],
                    storage: str) -> Dict[str, int]:
    """
    Copy ``parts`` in order (CDR bytes) into the new bag ``output_bag``; return counts per topic.

    :raises ReplayError: when a part cannot be read or the output not written.
    """
    typestore = jazzy_typestore()
    writer = BagWriter(output_bag, storage, typestore)
    try:
        for part in parts:
            reader = open_reader(part)
            try:
                for connection, log_time, data in read_messages(reader, reader.connections):
                    writer.write_raw(connection.topic, connection.msgtype, data, log_time)
            finally:
                reader.close()
    finally:
        writer.close()
    return dict(writer.counts)


def merge_previews(folders: Sequence[Path], processed: Sequence[int], destination: Path) -> int:
    """Move the units' previews into ``destination``, renumbered; return the count."""
    destination.mkdir(parents=True, exist_ok=True)
    moved, offset = 0, 0
    for folder, count in zip(folders, processed):
        files: List[Path] = sorted(folder.glob('*.png')) if folder.is_dir() else []
        for file in files:
            index, _, rest = file.name.partition('_')
            shutil.move(str(file), str(destination / f'{int(index) + offset:06d}_{rest}'))
            moved += 1
        offset += count
    return moved
