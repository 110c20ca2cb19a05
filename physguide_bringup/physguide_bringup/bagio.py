"""rosbag2 bag reading and writing with ``rosbags`` (ROS-free, no rosbag2 needed).

Messages stay in their serialized CDR form end to end: the player publishes the
recorded bytes as they are (so every field and header stamp is the original)
and the recorder writes what arrives. The typestore knows the ROS 2 Kilted
standard messages plus physguide_msgs, read from its installed ``.msg`` files,
so that bags we write carry message definitions and type hashes that
``ros2 bag info`` and other rosbags users can read.
"""

from __future__ import annotations

import os
from contextlib import contextmanager
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Iterator, Sequence

STORAGES = ('mcap', 'sqlite3')


class BagError(RuntimeError):
    """A bag that cannot be read or written; the message says which and why."""


@dataclass(frozen=True)
class TopicInfo:
    name: str
    msgtype: str
    count: int


@dataclass(frozen=True)
class BagInfo:
    path: str
    storage: str
    start_ns: int
    end_ns: int
    message_count: int
    topics: tuple[TopicInfo, ...]

    @property
    def duration_s(self) -> float:
        return max(0, self.end_ns - self.start_ns) * 1e-9

    def format(self) -> str:
        """Human-readable summary, in the spirit of ``ros2 bag info``."""
        lines = [
            f'Bag:        {self.path}',
            f'Storage:    {self.storage}',
            f'Duration:   {self.duration_s:.3f} s',
            f'Start:      {self.start_ns * 1e-9:.9f}',
            f'End:        {self.end_ns * 1e-9:.9f}',
            f'Messages:   {self.message_count}',
            'Topics:',
        ]
        width = max((len(t.name) for t in self.topics), default=0)
        for t in self.topics:
            lines.append(f'  {t.name:<{width}}  {t.count:>7}  {t.msgtype}')
        return '\n'.join(lines)


def _msgs_dirs() -> list[Path]:
    """Directories holding physguide_msgs' .msg files (installed share first, then the checkout)."""
    dirs = []
    try:
        from ament_index_python.packages import get_package_share_directory
        dirs.append(Path(get_package_share_directory('physguide_msgs')) / 'msg')
    except Exception:  # noqa: BLE001 - not installed through ament; fall back to the source tree
        pass
    dirs.append(Path(__file__).resolve().parents[2] / 'physguide_msgs' / 'msg')
    return [d for d in dirs if d.is_dir()]


@lru_cache(maxsize=1)
def typestore():
    """A rosbags typestore with ROS 2 Kilted's messages and physguide_msgs."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    store = get_typestore(Stores.ROS2_KILTED)
    dirs = _msgs_dirs()
    if not dirs:
        raise BagError('physguide_msgs .msg files not found (run make setup, or source your ROS workspace)')
    types = {}
    for msg in sorted(dirs[0].glob('*.msg')):
        types.update(get_types_from_msg(msg.read_text(), f'physguide_msgs/msg/{msg.stem}'))
    store.register(types)
    return store


def _storage_of(path: Path) -> str:
    if path.is_dir():
        files = list(path.iterdir())
        if any(f.suffix == '.mcap' for f in files):
            return 'mcap'
        if any(f.suffix == '.db3' for f in files):
            return 'sqlite3'
    return 'unknown'


def _check_bag_path(path: Path) -> None:
    if not path.exists():
        raise BagError(f'{path}: no such bag')
    if not path.is_dir():
        raise BagError(f'{path}: a rosbag2 bag is a directory with metadata.yaml and .mcap or .db3 files')
    if not (path / 'metadata.yaml').is_file():
        raise BagError(f'{path}: not a rosbag2 bag (metadata.yaml is missing)')


def open_reader(path: str | os.PathLike):
    """Open a bag for reading; raises :class:`BagError` with a clear reason on any failure."""
    from rosbags.rosbag2 import Reader
    path = Path(path)
    _check_bag_path(path)
    reader = Reader(path)
    try:
        reader.open()
    except Exception as err:  # noqa: BLE001 - rosbags raises several types for broken files
        raise BagError(f'{path}: cannot open bag: {err}') from None
    return reader


@contextmanager
def _reading(path: Path):
    """An open reader that is closed afterwards (a broken bag may fail to close; that is ignored)."""
    reader = open_reader(path)
    try:
        yield reader
    finally:
        try:
            reader.close()
        except Exception:  # noqa: BLE001
            pass


def bag_summary(path: str | os.PathLike) -> BagInfo:
    """Summary of a bag from its metadata and index only (cheap; does not read the messages).

    Broken metadata and files whose header or footer is damaged are found here;
    damage inside the data surfaces when the messages are read."""
    path = Path(path)
    with _reading(path) as reader:
        try:
            topics = tuple(sorted((TopicInfo(c.topic, c.msgtype, c.msgcount) for c in reader.connections),
                                  key=lambda t: t.name))
            count = reader.message_count
            end = reader.end_time - 1 if count else 0     # rosbags' end_time is one past the last stamp
            return BagInfo(str(path), _storage_of(path), reader.start_time if count else 0, end, count, topics)
        except Exception as err:  # noqa: BLE001
            raise BagError(f'{path}: cannot read the bag index: {err}') from None


#: Trailing bytes a CDR message may carry beyond its last field. rosbags allows 3; Fast CDR (what
#: rclpy serializes with) aligns even empty float64 sequences, so a JointState with empty velocity
#: and effort carries 8 (measured: 92 bytes where rosbags' own serialization has 84).
CDR_TAIL = 16


def deserialize(store, raw: bytes, msgtype: str):
    """A message of ``msgtype`` from CDR bytes, as ``store.deserialize_cdr`` but accepting the
    alignment padding Fast CDR leaves after a message (up to :data:`CDR_TAIL` bytes)."""
    import struct

    from rosbags.serde import SerdeError
    raw = memoryview(raw)
    if len(raw) < 4 or bytes(raw[:2]) not in {b'\x00\x00', b'\x00\x01'}:
        raise SerdeError('Invalid or unsupported CDR encapsulation.')
    msgdef = store.get_msgdef(msgtype)
    func = msgdef.deserialize_cdr_le if raw[1] else msgdef.deserialize_cdr_be
    try:
        message, pos = func(raw[4:], 0, msgdef.cls, store)
    except (struct.error, UnicodeDecodeError, ValueError) as exc:
        raise SerdeError(f'Could not deserialize {msgtype!r}: {exc}') from exc
    if pos + 4 + CDR_TAIL < len(raw):
        raise SerdeError(f'CDR message size mismatch for {msgtype!r}: {len(raw) - 4 - pos} bytes after its '
                         'last field')
    return message


def bag_typestore(reader):
    """A typestore of the bag's own message definitions (what its writer recorded), with our
    typestore's types for connections that carry none."""
    from rosbags.interfaces import MessageDefinitionFormat
    from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore
    types = {}
    ours = typestore()
    for conn in reader.connections:
        fmt = conn.msgdef.format
        try:
            if fmt == MessageDefinitionFormat.MSG and conn.msgdef.data:
                types.update(get_types_from_msg(conn.msgdef.data, conn.msgtype))
                continue
            if fmt == MessageDefinitionFormat.IDL and conn.msgdef.data:
                sep = '=' * 80 + '\n'
                parts = (conn.msgdef.data.split(sep)[1:] if conn.msgdef.data.startswith(f'{sep}IDL: ')
                         else ['IDL: x\n' + conn.msgdef.data])
                for part in parts:
                    types.update(get_types_from_idl(part.split('\n', 1)[1]))
                continue
        except Exception as err:  # noqa: BLE001 - a damaged definition is damage too
            raise BagError(f'topic {conn.topic}: its message definition cannot be parsed: {err}') from None
        if conn.msgtype not in ours.fielddefs:
            raise BagError(f'topic {conn.topic}: the bag has no definition of {conn.msgtype} and it is unknown here')
    store = get_typestore(Stores.EMPTY)
    store.register({**{k: v for k, v in ours.fielddefs.items()}, **types})
    return store


def bag_info(path: str | os.PathLike) -> BagInfo:
    """Summary of a bag. Reads and decodes every message once (with the bag's own message
    definitions), so truncated or corrupt data is found here: :class:`BagError` names the first
    damaged message (topic, its index on the topic, its time)."""
    path = Path(path)
    counts: dict[str, int] = {}
    start = end = None
    total = 0
    with _reading(path) as reader:
        listed = reader.message_count
        store = bag_typestore(reader)
        last = None
        try:
            for conn, t, raw in reader.messages():
                last = (conn.topic, counts.get(conn.topic, 0), t)
                deserialize(store, raw, conn.msgtype)
                counts[conn.topic] = counts.get(conn.topic, 0) + 1
                start = t if start is None else min(start, t)
                end = t if end is None else max(end, t)
                total += 1
            types = {c.topic: c.msgtype for c in reader.connections}
        except Exception as err:  # noqa: BLE001
            if last is not None and counts.get(last[0], 0) == last[1]:      # this message failed to decode
                raise BagError(f'{path}: damaged message: {last[0]} message {last[1]} (time {last[2] * 1e-9:.9f} s, '
                               f'{total} messages read before it): {type(err).__name__}: {err}') from None
            after = f' (after {last[0]} message {last[1]}, time {last[2] * 1e-9:.9f} s)' if last else ''
            raise BagError(f'{path}: bag is truncated or corrupt after {total} messages{after}: {err}') from None
    if listed and total != listed:
        raise BagError(f'{path}: metadata lists {listed} messages but only {total} could be read '
                       '(bag truncated?)')
    topics = tuple(TopicInfo(name, types[name], counts.get(name, 0)) for name in sorted(types))
    return BagInfo(str(path), _storage_of(path), start or 0, end or 0, total, topics)


@dataclass(frozen=True)
class BagMessage:
    topic: str
    msgtype: str
    log_time_ns: int     #: recording (receive) time, the bag's timeline
    data: bytes          #: serialized CDR, as published


def read_messages(path: str | os.PathLike, topics: Sequence[str] | None = None,
                  start_offset_s: float = 0.0) -> Iterator[BagMessage]:
    """Yield the bag's messages in recording order, optionally only ``topics``,
    skipping the first ``start_offset_s`` seconds. Errors surface as :class:`BagError`."""
    path = Path(path)
    with _reading(path) as reader:
        conns = list(reader.connections)
        if topics:
            missing = sorted(set(topics) - {c.topic for c in conns})
            if missing:
                raise BagError(f'{path}: topics not in the bag: {", ".join(missing)}')
            conns = [c for c in conns if c.topic in set(topics)]
        begin = reader.start_time + int(start_offset_s * 1e9)
        n = 0
        try:
            for conn, t, raw in reader.messages(connections=conns, start=begin):
                n += 1
                yield BagMessage(conn.topic, conn.msgtype, t, bytes(raw))
        except BagError:
            raise
        except Exception as err:  # noqa: BLE001
            raise BagError(f'{path}: bag is truncated or corrupt after {n} messages: {err}') from None


def decode_messages(path: str | os.PathLike, topics: Sequence[str] | None = None) -> Iterator[tuple[BagMessage, object]]:
    """(message, decoded message) of the bag's ``topics``; a message that cannot be decoded is a
    :class:`BagError` naming its topic, index and time (never a deserializer's traceback)."""
    store = typestore()
    index: dict[str, int] = {}
    for m in read_messages(path, topics):
        k = index.get(m.topic, 0)
        index[m.topic] = k + 1
        try:
            yield m, deserialize(store, m.data, m.msgtype)
        except Exception as err:  # noqa: BLE001 - rosbags raises several types for damaged data
            raise BagError(f'{path}: damaged message: {m.topic} message {k} (time {m.log_time_ns * 1e-9:.9f} s): '
                           f'{type(err).__name__}: {err}') from None


class BagWriter:
    """Write serialized messages to a new rosbag2 bag (MCAP by default, or sqlite3)."""

    def __init__(self, path: str | os.PathLike, storage: str = 'mcap'):
        from rosbags.rosbag2 import StoragePlugin, Writer
        if storage not in STORAGES:
            raise BagError(f'unknown storage {storage!r}; use one of {", ".join(STORAGES)}')
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f'{self.path}: already exists; choose a new output path')
        plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
        self._writer = Writer(self.path, version=9, storage_plugin=plugin)
        try:
            self._writer.open()
        except Exception as err:  # noqa: BLE001
            raise BagError(f'{self.path}: cannot create bag: {err}') from None
        self._conns: dict[str, object] = {}
        self.count = 0

    def add_topic(self, topic: str, msgtype: str) -> None:
        """Declare a topic before writing to it; ``msgtype`` like ``sensor_msgs/msg/Image``."""
        if topic in self._conns:
            return
        store = typestore()
        if msgtype not in store.fielddefs:
            raise BagError(f'message type {msgtype!r} of topic {topic} is unknown to the bag typestore')
        self._conns[topic] = self._writer.add_connection(topic, msgtype, typestore=store)

    def write(self, topic: str, time_ns: int, data: bytes) -> None:
        try:
            conn = self._conns[topic]
        except KeyError:
            raise BagError(f'topic {topic} was not added to the bag') from None
        self._writer.write(conn, int(time_ns), data)
        self.count += 1

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None
            for mcap in self.path.glob('*.mcap'):
                add_chunk_crcs(mcap)

    def __enter__(self) -> 'BagWriter':
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def add_chunk_crcs(path: str | os.PathLike) -> int:
    """Write the CRC-32 of every uncompressed chunk of an MCAP file into its chunk record, so that
    readers detect damaged data (rosbags writes 0, "no CRC"). Returns the number of chunks."""
    import struct
    from binascii import crc32
    n = 0
    with open(path, 'r+b') as f:
        magic = f.read(8)
        if magic != b'\x89MCAP0\r\n':
            raise BagError(f'{path}: not an MCAP file')
        while True:
            head = f.read(9)
            if len(head) < 9:
                break
            op, length = head[0], struct.unpack('<Q', head[1:])[0]
            start = f.tell()
            if op == 0x0F:                      # DataEnd: the summary follows
                break
            if op == 0x06:                      # Chunk: start, end, uncompressed size, crc, compression, records
                body = f.read(length)
                (size,) = struct.unpack_from('<Q', body, 16)
                (clen,) = struct.unpack_from('<I', body, 28)
                compression = body[32:32 + clen].decode()
                (rlen,) = struct.unpack_from('<Q', body, 32 + clen)
                records = body[40 + clen:40 + clen + rlen]
                if compression == '' and len(records) == size:
                    f.seek(start + 24)
                    f.write(struct.pack('<I', crc32(records)))
                    n += 1
            f.seek(start + length)
    return n
