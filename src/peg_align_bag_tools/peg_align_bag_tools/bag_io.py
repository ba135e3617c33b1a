"""Rosbag2 bags for this project, written and read with the `rosbags` library (no ROS here).

There is no `ros2 bag` in the PyPI wheel set, so the recorder and player are the project's own;
the bags are standard rosbag2 (metadata version 9, mcap or sqlite3 storage) that `ros2 bag`,
Foxglove and the `mcap` packages read. What makes them right for other tools:

- the type store is Jazzy's (`Stores.ROS2_JAZZY`; `Stores.LATEST` would be Kilted), plus this
  project's types parsed from the `.msg`, `.srv` and `.action` files that
  peg_align_interfaces installs (found through the ament index), including the
  action-derived messages (`Align_FeedbackMessage`, ...): so the RIHS01 type hashes equal
  the ones rosidl generated (a unit test checks them against the installed `.json` files);
- every connection carries its message definition (ros2msg text) and its offered QoS.

Errors are BagError subclasses whose str() is one line saying what is wrong and what to do.
"""

from __future__ import annotations

import os
import re
import socket
import sqlite3
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml
from rosbags.interfaces import (
    Connection,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import Reader, ReaderError, Writer, WriterError
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode, StoragePlugin
from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.base import TypesysError
from rosbags.typesys.store import Typestore

if TYPE_CHECKING:
    from rclpy.qos import QoSProfile

INTERFACES_PACKAGE = 'peg_align_interfaces'
STORE = Stores.ROS2_JAZZY
BAG_VERSION = 9
STORAGES = ('mcap', 'sqlite3')
COMPRESSIONS = ('zstd', 'none')
MCAP_MAGIC = b'\x89MCAP0\r\n'
INFINITE_NS = 2**63 - 1  # rmw's "infinite" duration, written as sec 9223372036, nsec 854775807


class BagError(Exception):
    """A bag problem; str() is one line for the user."""


class BagExists(BagError):
    pass


class BagNotFound(BagError):
    pass


class BagCorrupt(BagError):
    """Missing or unreadable metadata, a truncated or damaged storage file."""


class BagNotClosed(BagCorrupt):
    """A recording that was never closed (its recorder killed, or the power lost): bag_recovery
    makes it whole."""


class UnknownType(BagError):
    """A message type that is neither in Jazzy's store, the project's, nor the bag's definitions."""


class ChangedType(BagError):
    """A topic recorded with another definition of its type than the one installed (the project's
    interfaces changed since): its messages cannot be decoded or republished as the new type."""


# --- types ----------------------------------------------------------------------------------

def interfaces_share(package: str = INTERFACES_PACKAGE) -> Path:
    """The installed share folder of the interface package (ament index)."""
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

    try:
        return Path(get_package_share_directory(package))
    except PackageNotFoundError:
        raise UnknownType(f'package {package!r} is not in the ament index: build the workspace '
                          f'(tools/setup.sh) and source tools/env.sh') from None


def _sections(path: Path, count: int) -> list[str]:
    parts = re.split(r'^---\s*$', path.read_text(), flags=re.MULTILINE)
    if len(parts) != count:
        raise UnknownType(f'{path}: expected {count} sections separated by ---, found {len(parts)}')
    return parts


def project_types(share: Path) -> dict:
    """rosbags typesdict of every interface in share/{msg,srv,action}, as rosidl names them."""
    pkg = share.name
    found: dict = {}

    def add(text: str, name: str) -> None:
        found.update(get_types_from_msg(text, name))

    for path in sorted(share.glob('msg/*.msg')):
        add(path.read_text(), f'{pkg}/msg/{path.stem}')
    for path in sorted(share.glob('srv/*.srv')):
        request, response = _sections(path, 2)
        for suffix, text in (('Request', request), ('Response', response)):
            # rosbags would file a srv name under .../srv/msg/; rosidl's name is .../srv/X_Request.
            name = f'{pkg}/srv/{path.stem}_{suffix}'
            (typ,) = get_types_from_msg(text, name).values()
            found[name] = typ
    for path in sorted(share.glob('action/*.action')):
        goal, result, feedback = _sections(path, 3)
        base = f'{pkg}/action/{path.stem}'
        add(goal, f'{base}_Goal')
        add(result, f'{base}_Result')
        add(feedback, f'{base}_Feedback')
        # The messages rosidl derives for an action's topics and services.
        add(f'unique_identifier_msgs/UUID goal_id\n{base}_Feedback feedback', f'{base}_FeedbackMessage')
        add(f'unique_identifier_msgs/UUID goal_id\n{base}_Goal goal', f'{base}_SendGoal_Request')
        add('bool accepted\nbuiltin_interfaces/Time stamp', f'{base}_SendGoal_Response')
        add('unique_identifier_msgs/UUID goal_id', f'{base}_GetResult_Request')
        add(f'int8 status\n{base}_Result result', f'{base}_GetResult_Response')
    return found


def make_typestore(share: Path | None = None) -> Typestore:
    """Jazzy's type store with the project's interfaces registered."""
    typestore = get_typestore(STORE)
    typestore.register(project_types(share if share is not None else interfaces_share()))
    return typestore


def _short(name: str) -> str:
    """pkg/msg/X (or pkg/action/X, pkg/srv/X) -> pkg/X, the form .msg field types use."""
    parts = name.split('/')
    return f'{parts[0]}/{parts[-1]}'


def _field_type(desc) -> str:
    kind, arg = desc
    if kind == 1:  # BASE
        base, bound = arg
        return f'{base}<={bound}' if base == 'string' and bound else base
    if kind == 2:  # NAME
        return _short(arg)
    sub, count = arg
    size = '' if count == 0 else str(count) if kind == 3 else f'<={count}'
    return f'{_field_type(sub)}[{size}]'


def _referenced(desc) -> Iterator[str]:
    kind, arg = desc
    if kind == 2:
        yield arg
    elif kind in (3, 4):
        yield from _referenced(arg[0])


def message_definition(typestore: Typestore, typename: str) -> str:
    """The ros2msg text of a type and, after `=== / MSG:` separators, of every type it uses.

    rosbags' own generator asserts on non-`/msg/` names (the action feedback); this one writes
    every name as pkg/Type, which the mcap ROS 2 decoder and rosbags both parse.
    """
    order: list[str] = []
    pending = [typename]
    while pending:
        name = pending.pop(0)
        if name in order:
            continue
        if name not in typestore.fielddefs:
            raise UnknownType(f'type {name!r} is not known')
        order.append(name)
        for _, desc in typestore.fielddefs[name][1]:
            pending.extend(_referenced(desc))
    blocks = []
    for name in order:
        consts, fields = typestore.fielddefs[name][:2]
        lines = [f'{typ} {cname}={value}' for cname, typ, value in consts]
        lines += [f'{_field_type(desc)} {fname}' for fname, desc in fields
                  if fname != 'structure_needs_at_least_one_member']
        text = '\n'.join(lines) + '\n'
        blocks.append(text if name == typename else f'{"=" * 80}\nMSG: {_short(name)}\n{text}')
    return ''.join(blocks)


def require_type(typestore: Typestore, typename: str) -> None:
    if typename not in typestore.fielddefs:
        raise UnknownType(f"message type {typename!r} is unknown: it is neither a ROS 2 Jazzy "
                          f"standard type nor one of {INTERFACES_PACKAGE}'s (is its package built "
                          f"and sourced?)")


# --- QoS ------------------------------------------------------------------------------------

def _time(ns: int) -> QosTime:
    sec, nsec = divmod(int(min(ns, INFINITE_NS)), 1_000_000_000)
    return QosTime(sec, nsec)


def qos_from_endpoint(profile: QoSProfile) -> Qos:
    """A rosbags Qos from an rclpy QoSProfile (duck-typed: enums with .value, Durations).

    Graph discovery reports history UNKNOWN and depth 0 (DDS does not carry them); kept as is,
    like `ros2 bag record` does.
    """
    def enum(kind, value, unknown):
        try:
            return kind(int(value))
        except ValueError:
            return unknown

    return Qos(
        history=enum(QosHistory, profile.history.value, QosHistory.UNKNOWN),
        depth=int(profile.depth),
        reliability=enum(QosReliability, profile.reliability.value, QosReliability.UNKNOWN),
        durability=enum(QosDurability, profile.durability.value, QosDurability.UNKNOWN),
        deadline=_time(profile.deadline.nanoseconds),
        lifespan=_time(profile.lifespan.nanoseconds),
        liveliness=enum(QosLiveliness, profile.liveliness.value, QosLiveliness.UNKNOWN),
        liveliness_lease_duration=_time(profile.liveliness_lease_duration.nanoseconds),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


@dataclass(frozen=True)
class PlaybackQos:
    """What a player offers for one topic, decided from the recorded publishers' QoS."""

    best_effort: bool
    transient_local: bool
    depth: int


def playback_qos(profiles: Sequence[Qos], default_depth: int = 10) -> PlaybackQos:
    """rosbag2's rule: reliable / transient-local only when every recorded publisher was.

    Depth: the recorded depth when one was known (KEEP_LAST > 0), else default_depth; a
    transient-local topic (e.g. an action's status) keeps 1, the latched state.
    """
    if not profiles:
        return PlaybackQos(False, False, default_depth)
    best_effort = any(q.reliability == QosReliability.BEST_EFFORT for q in profiles)
    transient = all(q.durability == QosDurability.TRANSIENT_LOCAL for q in profiles)
    depths = [q.depth for q in profiles if q.history == QosHistory.KEEP_LAST and q.depth > 0]
    depth = max(depths) if depths else (1 if transient else default_depth)
    return PlaybackQos(best_effort, transient, depth)


# --- metadata.yaml --------------------------------------------------------------------------

METADATA = 'metadata.yaml'
# How often a recorder puts what it has on disk: a killed recording loses at most this much.
CHECKPOINT_PERIOD_S = 0.5
# custom_data keys of a bag being recorded (and of one whose recording was cut off)
RECORDING_KEY, RECORDER_KEY = 'peg_align.recording', 'peg_align.recorder'


@dataclass(frozen=True)
class TopicRecord:
    topic: str
    msgtype: str
    serialization_format: str
    offered_qos: list
    digest: str
    count: int


def metadata_document(storage: str, file_name: str, topics: Sequence[TopicRecord], start_ns: int,
                      end_ns: int, compression_mode: str = '', compression_format: str = '',
                      custom_data: dict | None = None) -> dict:
    """rosbag2's metadata (version 9) of a one-file bag, laid out as rosbags writes it on close."""
    count = sum(t.count for t in topics)
    duration = {'nanoseconds': max(0, end_ns - start_ns)}
    start = {'nanoseconds_since_epoch': start_ns}
    return {'rosbag2_bagfile_information': {
        'version': BAG_VERSION, 'storage_identifier': storage, 'relative_file_paths': [file_name],
        'duration': duration, 'starting_time': start, 'message_count': count,
        'topics_with_message_count': [
            {'topic_metadata': {'name': t.topic, 'type': t.msgtype,
                                'serialization_format': t.serialization_format,
                                'offered_qos_profiles': dump_qos_v9(t.offered_qos),
                                'type_description_hash': t.digest},
             'message_count': t.count} for t in topics],
        'compression_format': compression_format, 'compression_mode': compression_mode,
        'files': [{'path': file_name, 'starting_time': start, 'duration': duration, 'message_count': count}],
        'custom_data': custom_data or None, 'ros_distro': 'rosbags'}}


def write_metadata(bag: Path, document: dict) -> None:
    """Replace metadata.yaml atomically and durably: a reader sees the old or the new one."""
    tmp = bag / (METADATA + '.tmp')
    with tmp.open('w') as handle:
        yaml.safe_dump(document, handle, sort_keys=False)
        handle.flush()
        os.fsync(handle.fileno())
    tmp.replace(bag / METADATA)
    folder = os.open(bag, os.O_RDONLY)
    try:
        os.fsync(folder)  # the rename itself survives a power loss
    finally:
        os.close(folder)


@dataclass(frozen=True)
class Recording:
    pid: int
    host: str


def recording_state(bag: Path) -> Recording | None:
    """Who was recording this bag when its metadata was last written, if it was left open."""
    try:
        info = yaml.safe_load((bag / METADATA).read_text())['rosbag2_bagfile_information']
        custom = info.get('custom_data') or {}
    except (OSError, yaml.YAMLError, KeyError, TypeError, AttributeError):
        return None
    if custom.get(RECORDING_KEY) != 'open':
        return None
    pid, _, host = str(custom.get(RECORDER_KEY, '')).partition('@')
    return Recording(int(pid), host) if pid.isdigit() else Recording(0, host)


# --- writing --------------------------------------------------------------------------------

class BagWriter:
    """A rosbag2 bag being written: add_topic, then write raw CDR; close() finalises it.

    storage 'mcap' with compression 'zstd' compresses each chunk (rosbag2's storage-level
    compression, what `ros2 bag record -s mcap --storage-preset-profile zstd_fast` makes);
    'sqlite3' with 'zstd' compresses each message (rosbag2's message mode).
    """

    def __init__(self, path: str | Path, storage: str = 'mcap', compression: str = 'zstd',
                 typestore: Typestore | None = None):
        self.path = Path(path)
        if storage not in STORAGES:
            raise BagError(f'storage {storage!r} is not one of {", ".join(STORAGES)}')
        if compression not in COMPRESSIONS:
            raise BagError(f'compression {compression!r} is not one of {", ".join(COMPRESSIONS)}')
        if self.path.exists():
            raise BagExists(f'{self.path} exists already: choose a new output path (a bag is never '
                            f'overwritten)')
        self.typestore = typestore or make_typestore()
        plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
        self._writer = Writer(self.path, version=BAG_VERSION, storage_plugin=plugin)
        if compression == 'zstd':
            mode = CompressionMode.STORAGE if storage == 'mcap' else CompressionMode.MESSAGE
            self._writer.set_compression(mode, CompressionFormat.ZSTD)
        try:
            self._writer.open()
        except (WriterError, OSError) as err:
            raise BagError(f'cannot create {self.path}: {err}') from None
        self.storage = storage
        self.compression = compression
        self.connections: dict[str, Connection] = {}
        self.counts: dict[str, int] = {}
        self._first_ns, self._last_ns = None, None
        self._checkpointed = None  # (messages, topics) at the last checkpoint
        self.checkpoint()  # metadata.yaml from the start: an unclosed bag says who records it

    def add_topic(self, topic: str, msgtype: str, qos: Sequence[Qos] = ()) -> Connection:
        require_type(self.typestore, msgtype)
        conn = self._writer.add_connection(
            topic, msgtype, msgdef=message_definition(self.typestore, msgtype),
            rihs01=self.typestore.hash_rihs01(msgtype), offered_qos_profiles=list(qos))
        self.connections[topic] = conn
        self.counts[topic] = 0
        return conn

    def write(self, topic: str, timestamp_ns: int, data: bytes | memoryview) -> None:
        timestamp_ns = int(timestamp_ns)
        self._writer.write(self.connections[topic], timestamp_ns, data)
        self.counts[topic] += 1
        self._first_ns = timestamp_ns if self._first_ns is None else min(self._first_ns, timestamp_ns)
        self._last_ns = timestamp_ns if self._last_ns is None else max(self._last_ns, timestamp_ns)

    def checkpoint(self) -> None:
        """Put everything written so far on disk, readable after a crash (bag_recovery), and say
        so in metadata.yaml: the MCAP chunk being filled is closed (rosbags closes one per MiB
        otherwise), or the sqlite3 transaction committed; the file is fsynced."""
        state = (sum(self.counts.values()), len(self.connections))
        if state == self._checkpointed:
            return  # nothing new: no fsync for nothing
        self._checkpointed = state
        store = self._writer.storage  # rosbags' storage writer (pinned version: test_bag_recovery)
        if self.storage == 'mcap':
            if store.chunk.msgs:
                store.close_chunk()
            store.bio.flush()
            os.fsync(store.bio.fileno())
        else:
            store.conn.commit()
        topics = [TopicRecord(topic, conn.msgtype, conn.ext.serialization_format,
                              list(conn.ext.offered_qos_profiles), conn.digest, self.counts[topic])
                  for topic, conn in self.connections.items()]
        message_mode = self.storage == 'sqlite3' and self.compression == 'zstd'
        write_metadata(self.path, metadata_document(
            self.storage, store.path.name, topics, self._first_ns or 0, self._last_ns or 0,
            'message' if message_mode else '', 'zstd' if message_mode else '',
            {RECORDING_KEY: 'open', RECORDER_KEY: f'{os.getpid()}@{socket.gethostname()}'}))

    def write_message(self, topic: str, timestamp_ns: int, message: object) -> None:
        """Serialize a rosbags message object (tests, tools) and write it."""
        msgtype = self.connections[topic].msgtype
        self.write(topic, timestamp_ns, self.typestore.serialize_cdr(message, msgtype))

    def close(self) -> None:
        """Finish the bag: rosbags writes the MCAP summary and the final metadata.yaml."""
        if self._writer.storage is not None:
            self._writer.close()

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# --- reading --------------------------------------------------------------------------------

@dataclass(frozen=True)
class BagMessage:
    topic: str
    msgtype: str
    timestamp_ns: int  # the bag's (receive) timestamp
    data: bytes


NOT_CLOSED = 'its recording was cut off before it was closed (recorder killed, or a power loss)'
RECOVER_HINT = 'bag_reindex {} recovers every message up to its last checkpoint'


def _check_storage_files(path: Path) -> None:
    """Catch what rosbags would read past silently: a truncated mcap (no footer magic)."""
    for mcap in path.glob('*.mcap'):
        size = mcap.stat().st_size
        with mcap.open('rb') as handle:
            head = handle.read(len(MCAP_MAGIC))
            handle.seek(max(0, size - len(MCAP_MAGIC)))
            tail = handle.read(len(MCAP_MAGIC))
        if head != MCAP_MAGIC:
            raise BagCorrupt(f'{mcap} is not an MCAP file (bad magic): the bag is corrupt')
        if tail != MCAP_MAGIC:
            raise BagNotClosed(f'{mcap} is truncated (no MCAP footer, {size} bytes): {NOT_CLOSED}; '
                               + RECOVER_HINT.format(path))


class BagReader:
    """An open rosbag2 bag (mcap or sqlite3): topics, types, QoS, raw messages in time order."""

    def __init__(self, path: str | Path, typestore: Typestore | None = None):
        self.path = Path(path)
        if not self.path.exists():
            raise BagNotFound(f'no bag at {self.path}')
        if not self.path.is_dir():
            raise BagCorrupt(f'{self.path} is a file, not a rosbag2 bag folder (with metadata.yaml)')
        if not (self.path / METADATA).is_file():
            if any(self.path.glob('*.mcap')) or any(self.path.glob('*.db3')):
                raise BagNotClosed(f'{self.path} has no {METADATA}: {NOT_CLOSED}, or it was written by '
                                   f'a recorder that only writes it on close; '
                                   + RECOVER_HINT.format(self.path))
            raise BagCorrupt(f'{self.path} has no {METADATA} and no storage file: not a rosbag2 bag')
        _check_storage_files(self.path)
        if recording_state(self.path) is not None:
            raise BagNotClosed(f'{self.path} is still being recorded, or {NOT_CLOSED}; '
                               + RECOVER_HINT.format(self.path))
        self.typestore = typestore or make_typestore()
        self._changed: dict[str, str] | None = None  # changed_types(), once asked
        self._installed = set(self.typestore.fielddefs)  # before any type taken from the bag
        self._reader = Reader(self.path)
        try:
            self._reader.open()
        except (ReaderError, sqlite3.Error, OSError, ValueError, KeyError, TypeError) as err:
            raise BagCorrupt(f'cannot open {self.path}: {_one_line(err)}') from None

    @property
    def connections(self) -> list[Connection]:
        return self._reader.connections

    @property
    def topics(self) -> dict[str, str]:
        return {c.topic: c.msgtype for c in self.connections}

    @property
    def message_count(self) -> int:
        return self._reader.message_count

    @property
    def start_ns(self) -> int:
        return self._reader.start_time

    @property
    def end_ns(self) -> int:
        return self._reader.end_time

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.start_ns) * 1e-9 if self.message_count else 0.0

    def qos(self, topic: str) -> list[Qos]:
        return [q for c in self.connections if c.topic == topic for q in c.ext.offered_qos_profiles]

    def resolve_types(self, topics: Iterable[str] | None = None) -> None:
        """Make every (selected) topic's type deserializable, or raise UnknownType.

        A type not in the store is taken from the definition the bag carries.
        """
        wanted = set(self.topics) if topics is None else set(topics)
        for conn in self.connections:
            if conn.topic not in wanted or conn.msgtype in self.typestore.fielddefs:
                continue
            if not conn.msgdef.data.strip():
                raise UnknownType(f'topic {conn.topic}: type {conn.msgtype!r} is unknown and the bag '
                                  f'carries no definition for it')
            try:
                self.typestore.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
            except (TypesysError, ValueError) as err:
                raise UnknownType(f'topic {conn.topic}: type {conn.msgtype!r} cannot be resolved from '
                                  f'the bag: {_one_line(err)}') from None

    def changed_types(self, topics: Iterable[str] | None = None) -> dict[str, str]:
        """{topic: why} for the (selected) topics whose recorded type hash is not the installed
        type's: recorded before a change to that interface."""
        wanted = set(self.topics) if topics is None else set(topics)
        out = {}
        for conn in self.connections:
            if (conn.topic in wanted and conn.msgtype in self._installed
                    and str(conn.digest).startswith('RIHS01_')):
                installed = self.typestore.hash_rihs01(conn.msgtype)
                if installed != conn.digest:
                    out[conn.topic] = (f'topic {conn.topic} was recorded with another definition of '
                                       f'{conn.msgtype} than the installed one (type hash '
                                       f'{conn.digest[:15]}... in the bag, {installed[:15]}... here): read '
                                       f'it with the version that recorded it, or record it again')
        return out

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
        """Raw messages in bag-time order; BagCorrupt if the storage is damaged midway."""
        chosen = self.connections if topics is None else [c for c in self.connections
                                                           if c.topic in set(topics)]
        try:
            for conn, timestamp, data in self._reader.messages(connections=chosen):
                yield BagMessage(conn.topic, conn.msgtype, timestamp, bytes(data))
        except (ReaderError, sqlite3.Error, OSError, ValueError, KeyError, EOFError) as err:
            raise BagCorrupt(f'{self.path} is damaged: {_one_line(err)}') from None

    def verify(self) -> None:
        """Read every message once (no deserialization): BagCorrupt if any is unreadable or the
        counts disagree with the metadata."""
        counted = sum(1 for _ in self.messages())
        if counted != self.message_count:
            raise BagCorrupt(f'{self.path}: metadata promises {self.message_count} messages, the '
                             f'storage holds {counted}: the bag is damaged')

    def deserialize(self, message: BagMessage) -> object:
        """The message as the installed type; ChangedType when the bag's definition of it differs."""
        if self._changed is None:
            self._changed = self.changed_types()
        if message.topic in self._changed:
            raise ChangedType(self._changed[message.topic])
        return self.typestore.deserialize_cdr(message.data, message.msgtype)

    def decoded(self, topic: str) -> list[tuple[int, object]]:
        """(bag timestamp ns, message) of one topic; for tests and offline passes."""
        return [(m.timestamp_ns, self.deserialize(m)) for m in self.messages([topic])]

    def close(self) -> None:
        self._reader.close()

    def __enter__(self) -> BagReader:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _one_line(err: BaseException) -> str:
    text = ' '.join(str(err).split())
    return text or type(err).__name__


def stamp_ns(stamp: Any) -> int:
    """builtin_interfaces/Time (rosbags or rclpy object) -> ns."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def describe(reader: BagReader) -> str:
    """A few lines like `ros2 bag info`: duration, counts per topic."""
    lines = [f'bag {reader.path}: {reader.message_count} messages, {reader.duration_s:.2f} s']
    counts: dict[str, int] = {}
    for conn in reader.connections:
        counts[conn.topic] = counts.get(conn.topic, 0) + conn.msgcount
    for topic, msgtype in sorted(reader.topics.items()):
        lines.append(f'  {topic}  {msgtype}  {counts[topic]}')
    return '\n'.join(lines)

