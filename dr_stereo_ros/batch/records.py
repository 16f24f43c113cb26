"""The completion record (:data:`RECORD_NAME`) of an output bag, and its ``--resume`` check."""

from __future__ import annotations

import dataclasses
import enum
import json
from pathlib import Path
from typing import Any, Dict, Optional, Tuple, Union

from .work import BatchSettings
from ..replay.bag import open_reader
from ..replay.errors import ReplayError

RECORD_NAME = 'dr_stereo_batch.json'
RECORD_VERSION = 1


def settings_fingerprint(settings: BatchSettings, weights: str) -> Dict[str, Any]:
    """Return what decides an output's content besides its input, JSON-ready."""
    values = dataclasses.asdict(settings)
    values.pop('preview')
    values['weights'] = weights
    return json.loads(json.dumps(values, sort_keys=True, default=_enum_name))


def _enum_name(value: Any) -> str:
    """Write an enum member that is not a plain string (the shipped weights) by its name."""
    if isinstance(value, enum.Enum):
        return value.name.lower()
    raise TypeError(f'{type(value).__name__} is not JSON serializable')


def read_record(output_bag: Union[str, Path]) -> Optional[Dict[str, Any]]:
    """Return the record of an output bag, or None when it has none (or a broken one)."""
    path = Path(output_bag) / RECORD_NAME
    try:
        record = json.loads(path.read_text(encoding='utf-8'))
    except (OSError, ValueError):
        return None
    return record if isinstance(record, dict) else None


def write_record(output_bag: Union[str, Path], record: Dict[str, Any]) -> None:
    """Write ``record`` into an output bag folder."""
    data = dict(record, record_version=RECORD_VERSION)
    (Path(output_bag) / RECORD_NAME).write_text(json.dumps(data, indent=2, sort_keys=True),
                                                encoding='utf-8')


def check_complete(output_bag: Union[str, Path], input_digest: str,
                   fingerprint: Dict[str, Any]) -> Tuple[bool, str]:
    """Return (True, '') when an output bag matches its record, else (False, why)."""
    record = read_record(output_bag)
    if record is None:
        return False, f'{output_bag} has no batch record ({RECORD_NAME})'
    if record.get('record_version') != RECORD_VERSION:
        return False, f'its record has version {record.get("record_version")!r}'
    if record.get('input_digest') != input_digest:
        return False, 'the input bag changed since (its digest differs)'
    if record.get('settings') != fingerprint:
        return False, 'the settings or weights changed since'
    try:
        reader = open_reader(output_bag)
    except ReplayError as exc:
        return False, f'the output bag does not open: {exc}'
    try:
        counts = {topic: info.msgcount for topic, info in reader.topics.items()}
    finally:
        reader.close()
    if counts != record.get('outputs_written'):
        return False, (f'the output bag holds {counts} messages, its record says '
                       f'{record.get("outputs_written")}')
    return True, ''
