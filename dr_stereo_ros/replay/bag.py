"""rosbag2 access through ``rosbags``; every failure becomes a ReplayError naming the fix."""

from __future__ import annotations

from pathlib import Path
import sqlite3
import struct
from typing import Any, Collection, Dict, Iterator, List, NamedTuple, Optional, Tuple, Union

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
    """Return 'mcap' or 'sqlite3' for a bag directory or file; raise ReplayError if none."""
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
    """Open a bag; raise ReplayError when it is missing, not a bag, or damaged."""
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
    """Yield (connection, log time ns, CDR) in log-time order; ReplayError if storage fails."""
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
    """Deserialize one CDR message (writable copy); raise ReplayError when corrupt."""
    try:
        return typestore.deserialize_cdr(bytearray(data), msgtype)
    except (SerdeError, struct.error, ValueError, IndexError, KeyError,
            AssertionError) as exc:
        msg = (f'corrupt message on {topic} at log time {timestamp} ns: cannot deserialize '
               f'{len(data)} bytes as {msgtype} ({type(exc).__name__}: {exc})')
        raise ReplayError(msg) from exc


class BagMessage(NamedTuple):
    """One deserialized message of :func:`bag_messages`: ``topic``, ``log_time`` ns, ``msg``."""

    topic: str
    log_time: int
    msg: Any


def topic_connections(reader: Reader, topics: Collection[str]) -> List[Any]:
    """Return the reader's connections of ``topics``."""
    return [c for c in reader.connections if c.topic in topics]


def bag_messages(reader: Reader, topics: Collection[str],
                 typestore: Any) -> Iterator[BagMessage]:
    """Yield the messages of ``topics`` deserialized, in log-time order; ReplayError if corrupt."""
    for connection, log_time, data in read_messages(reader, topic_connections(reader, topics)):
        topic = connection.topic
        yield BagMessage(topic, log_time,
                         deserialize(typestore, data, connection.msgtype, topic, log_time))


class BagWriter:
    """
    Write messages to a new bag (``storage`` mcap or sqlite3), one connection per topic.

    :raises ReplayError: for an unknown storage or an existing ``path``.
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
