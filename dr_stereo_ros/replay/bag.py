"""
rosbag2 access through ``rosbags``: storage detection, reading and writing.

Readers and writers are wrapped so that every failure becomes a
:class:`~.errors.ReplayError` that says which bag and what to do.
"""

from __future__ import annotations

from pathlib import Path
import sqlite3
import struct
from typing import Any, Dict, Iterator, Optional, Tuple, Union

from rosbags.rosbag2 import Reader, ReaderError, StoragePlugin, Writer, WriterError
from rosbags.serde import SerdeError
from rosbags.typesys import get_typestore, Stores

from .errors import ReplayError

STORAGES = ('mcap', 'sqlite3')
_SUFFIXES = {'.mcap': 'mcap', '.db3': 'sqlite3'}
_PLUGINS = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
#: Errors the storage plugins raise for damaged files (they share no base class).
STORAGE_ERRORS = (ReaderError, OSError, sqlite3.Error, struct.error, ValueError, KeyError,
                  EOFError, AssertionError, IndexError)


def jazzy_typestore() -> Any:
    """Return the rosbags typestore of ROS 2 Jazzy's message definitions."""
    return get_typestore(Stores.ROS2_JAZZY)


def bag_storage(path: Union[str, Path]) -> str:
    """
    Return the storage ('mcap' or 'sqlite3') of a bag directory or file.

    :raises ReplayError: when the path does not exist or holds no bag file.
    """
    path = Path(path)
    if not path.exists():
        msg = f'input bag {str(path)!r} does not exist'
        raise ReplayError(msg)
    files = [path] if path.is_file() else sorted(path.iterdir())
    for file in files:
        if file.suffix in _SUFFIXES:
            return _SUFFIXES[file.suffix]
    msg = f'{path}: no .mcap or .db3 file found; is this a rosbag2 bag?'
    raise ReplayError(msg)


def open_reader(path: Union[str, Path]) -> Reader:
    """
    Open a bag for reading.

    :raises ReplayError: when it is missing, not a bag, or its metadata or index is
        damaged (a truncated mcap, a corrupt metadata.yaml, ...).
    """
    bag_storage(path)
    try:
        reader = Reader(Path(path))
        reader.open()
    except FileNotFoundError as exc:
        msg = f'{path}: not a readable rosbag2 bag ({exc})'
        raise ReplayError(msg) from exc
    except STORAGE_ERRORS as exc:
        msg = (f'{path}: cannot open the bag, it looks corrupt or truncated '
               f'({type(exc).__name__}: {exc}); a recording cut short has no index: '
               'try `mcap recover` (mcap) or `ros2 bag reindex`')
        raise ReplayError(msg) from exc
    return reader


def topic_types(reader: Reader) -> Dict[str, Optional[str]]:
    """Return {topic: message type} (None for a topic recorded with several types)."""
    return {name: info.msgtype for name, info in reader.topics.items()}


def read_messages(reader: Reader, connections: Any) -> Iterator[Tuple[Any, int, bytes]]:
    """
    Yield (connection, log time ns, raw CDR) of ``connections`` in log-time order.

    :raises ReplayError: when the storage fails part-way (truncated or corrupt
        file), saying after which message.
    """
    count, last = 0, None
    iterator = reader.messages(connections=connections)
    while True:
        try:
            item = next(iterator)
        except StopIteration:
            return
        except STORAGE_ERRORS as exc:
            where = f'after {count} messages (last log time {last} ns)' if count else \
                'before the first message'
            msg = (f'{reader.path}: the bag is corrupt or truncated: reading failed {where} '
                   f'({type(exc).__name__}: {exc})')
            raise ReplayError(msg) from exc
        count += 1
        last = item[1]
        yield item


def deserialize(typestore: Any, data: bytes, msgtype: str, topic: str, timestamp: int) -> Any:
    """
    Deserialize one CDR message.

    The bytes are copied first so that arrays in the message are writable (torch
    warns about read-only numpy arrays).

    :raises ReplayError: when the bytes do not hold a ``msgtype`` (corrupt message).
    """
    try:
        return typestore.deserialize_cdr(bytearray(data), msgtype)
    except (SerdeError, struct.error, ValueError, IndexError, KeyError,
            AssertionError) as exc:
        msg = (f'corrupt message on {topic} at log time {timestamp} ns: cannot deserialize '
               f'{len(data)} bytes as {msgtype} ({type(exc).__name__}: {exc})')
        raise ReplayError(msg) from exc


class BagWriter:
    """
    Write messages to a new bag, one connection per topic, created on first use.

    :param path: the output bag directory (must not exist).
    :param storage: 'mcap' or 'sqlite3'.
    :param typestore: the typestore that serialises the messages.
    :raises ReplayError: for an unknown storage or an existing output path.
    """

    def __init__(self, path: Union[str, Path], storage: str, typestore: Any) -> None:
        """Create the bag directory and open the storage."""
        if storage not in STORAGES:
            msg = f'output storage must be one of {STORAGES}, got {storage!r}'
            raise ReplayError(msg)
        self.path = Path(path)
        self.storage = storage
        self._typestore = typestore
        self._connections: Dict[str, Any] = {}
        self.counts: Dict[str, int] = {}
        if self.path.exists():
            msg = f'output bag {str(self.path)!r} exists already; remove it or choose another'
            raise ReplayError(msg)
        try:
            self._writer = Writer(self.path, version=Writer.VERSION_LATEST,
                                  storage_plugin=_PLUGINS[storage])
            self._writer.open()
        except (WriterError, OSError) as exc:
            msg = f'cannot create output bag {self.path}: {exc}'
            raise ReplayError(msg) from exc
        self._open = True

    def write(self, topic: str, msg: Any, timestamp: int) -> None:
        """Serialise ``msg`` (a typestore message) to ``topic`` at log time ``timestamp``."""
        msgtype = msg.__msgtype__
        self.write_raw(topic, msgtype, self._typestore.serialize_cdr(msg, msgtype), timestamp)

    def write_raw(self, topic: str, msgtype: str, data: bytes, timestamp: int) -> None:
        """Write an already serialised (CDR) ``msgtype`` message to ``topic``."""
        connection = self._connections.get(topic)
        if connection is None:
            connection = self._writer.add_connection(topic, msgtype, typestore=self._typestore)
            self._connections[topic] = connection
            self.counts[topic] = 0
        self._writer.write(connection, int(timestamp), data)
        self.counts[topic] += 1

    def close(self) -> None:
        """Finish the bag (index and metadata.yaml); safe to call twice."""
        if self._open:
            self._open = False
            self._writer.close()
