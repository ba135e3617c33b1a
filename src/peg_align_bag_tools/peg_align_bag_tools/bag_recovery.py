"""A bag whose recorder never closed it (killed, or the power lost), made whole again.

bag_record checkpoints its bag every CHECKPOINT_PERIOD_S (bag_io.BagWriter.checkpoint): the
MCAP chunk being filled is closed (or the sqlite3 transaction committed), the file is fsynced,
and metadata.yaml is rewritten with what is on disk and a note that the recording is open, by
which process. A recording cut off there holds every message up to its last checkpoint; after
it, at most one unfinished chunk.

recover() does what `ros2 bag reindex` does, and first makes the storage readable:
- mcap: the file is cut after its last complete record (an unfinished chunk cannot be read
  anyway) and closed with a DataEnd record and a footer without a summary section, which the
  MCAP format allows (readers then scan the data section);
- sqlite3: opened once read-write, which rolls an interrupted transaction back;
- metadata.yaml is rebuilt from the storage file alone: topics, types, QoS, counts and times.
"""

from __future__ import annotations

import os
import socket
import sqlite3
import struct
import time
from dataclasses import dataclass
from pathlib import Path

from rosbags.rosbag2 import Reader, ReaderError
from rosbags.typesys import get_types_from_msg
from rosbags.typesys.base import TypesysError

from peg_align_bag_tools import bag_io

OP_DATA_END, OP_FOOTER = 0x0F, 0x02
OP_LAST = 0x0F  # MCAP's highest opcode: 0x00 and above this are no record (a zero-filled tail)
STILL_WRITTEN_S = 2.0  # a storage file modified this recently may have a writer we cannot see
RECORD_HEAD = struct.Struct('<BQ')  # opcode, content length
ZSTD_MAGIC = b'\x28\xb5\x2f\xfd'


@dataclass(frozen=True)
class McapScan:
    size: int  # bytes in the file
    data_end: int  # offset just after the last complete record of the data section
    closed: bool  # the data section ends (DataEnd) and the file ends in the footer's magic


def scan_mcap(path: Path) -> McapScan:
    """Walk the top-level records of an MCAP file, stopping at the first incomplete one."""
    size = path.stat().st_size
    with path.open('rb') as handle:
        if handle.read(len(bag_io.MCAP_MAGIC)) != bag_io.MCAP_MAGIC:
            raise bag_io.BagCorrupt(f'{path} is not an MCAP file (bad magic): the bag is corrupt')
        offset = len(bag_io.MCAP_MAGIC)
        while True:
            head = handle.read(RECORD_HEAD.size)
            if len(head) < RECORD_HEAD.size:
                return McapScan(size, offset, False)
            opcode, length = RECORD_HEAD.unpack(head)
            if not 0 < opcode <= OP_LAST or offset + RECORD_HEAD.size + length > size:
                return McapScan(size, offset, False)  # cut inside this record, or garbage after it
            if opcode == OP_DATA_END:
                handle.seek(size - len(bag_io.MCAP_MAGIC))
                return McapScan(size, offset, handle.read() == bag_io.MCAP_MAGIC)
            handle.seek(length, os.SEEK_CUR)
            offset += RECORD_HEAD.size + length


def _record(opcode: int, content: bytes) -> bytes:
    return RECORD_HEAD.pack(opcode, len(content)) + content


def close_mcap(path: Path, scan: McapScan) -> int:
    """Cut an unclosed MCAP file after its last complete record and close it; bytes cut."""
    if scan.data_end <= len(bag_io.MCAP_MAGIC):
        raise bag_io.BagCorrupt(f'{path} ends inside its header: nothing was recorded')
    with path.open('r+b') as handle:
        handle.truncate(scan.data_end)
        handle.seek(scan.data_end)
        handle.write(_record(OP_DATA_END, struct.pack('<I', 0)))  # data section CRC 0: not computed
        handle.write(_record(OP_FOOTER, struct.pack('<QQI', 0, 0, 0)))  # no summary section
        handle.write(bag_io.MCAP_MAGIC)
        handle.flush()
        os.fsync(handle.fileno())
    return scan.size - scan.data_end


@dataclass(frozen=True)
class Recovery:
    path: Path
    storage: str
    messages: int
    duration_s: float
    cut_bytes: int  # of unfinished records at the end of an mcap file
    repaired: bool  # the storage file had to be closed

    def describe(self) -> str:
        cut = f', cut {self.cut_bytes} bytes of unfinished records' if self.cut_bytes else ''
        how = 'closed its storage file and rebuilt' if self.repaired else 'rebuilt'
        return (f'{self.path}: {how} metadata.yaml from the {self.storage} file: {self.messages} '
                f'messages over {self.duration_s:.2f} s{cut}')


def storage_file(bag: Path) -> tuple[Path, str]:
    """The bag's one storage file and its storage id."""
    found = [(p, storage) for storage, suffix in (('mcap', '.mcap'), ('sqlite3', '.db3'))
             for p in sorted(bag.glob('*' + suffix))]
    if not found:
        raise bag_io.BagCorrupt(f'{bag} has no .mcap or .db3 file: nothing to recover')
    if len(found) > 1:
        names = ', '.join(p.name for p, _ in found)
        raise bag_io.BagCorrupt(f'{bag} has {len(found)} storage files ({names}): bag_record writes one; '
                                f'recover a split bag with `ros2 bag reindex`')
    return found[0]


def recorder_alive(bag: Path) -> int | None:
    """The pid of the bag_record process still writing this bag, if one runs on this host."""
    recording = bag_io.recording_state(bag)
    if recording is None or recording.host != socket.gethostname():
        return None
    try:
        cmdline = Path(f'/proc/{recording.pid}/cmdline').read_bytes()
    except OSError:
        return None
    return recording.pid if b'bag_record' in cmdline else None


def recover(bag: str | Path, quiet_s: float = STILL_WRITTEN_S) -> Recovery:
    """Make an unclosed bag readable and give it metadata.yaml rebuilt from its storage. A
    storage file modified less than `quiet_s` ago is refused: its writer may still be at work."""
    bag = Path(bag)
    if not bag.is_dir():
        raise bag_io.BagNotFound(f'no bag folder at {bag}')
    pid = recorder_alive(bag)
    if pid is not None:
        raise bag_io.BagError(f'{bag} is still being recorded (bag_record, pid {pid}): stop it first')
    path, storage = storage_file(bag)
    age = time.time() - path.stat().st_mtime
    if age < quiet_s:
        raise bag_io.BagError(f'{path} was written {age:.1f} s ago: if a recorder still writes it, stop '
                              f'that first; else try again in a few seconds')
    cut, repaired = 0, False
    try:
        if storage == 'mcap':
            scan = scan_mcap(path)
            if not scan.closed:
                cut, repaired = close_mcap(path, scan), True
        document, messages, duration_ns = _metadata(path, storage)
        bag_io.write_metadata(bag, document)
    except OSError as err:
        raise bag_io.BagError(f'cannot repair {bag}: {err} (recover a writable copy)') from None
    return Recovery(bag, storage, messages, duration_ns * 1e-9, cut, repaired)


def _metadata(path: Path, storage: str) -> tuple[dict, int, int]:
    if storage == 'sqlite3':
        db = None
        try:  # a hot journal is rolled back by the first read-write connection
            db = sqlite3.connect(path)
            db.execute('SELECT count(*) FROM messages').fetchone()
        except sqlite3.Error as err:
            raise bag_io.BagCorrupt(f'{path} is not a readable sqlite3 bag: {err}') from None
        finally:
            if db is not None:
                db.close()
    return _metadata_from_storage(path, storage)


def _metadata_from_storage(path: Path, storage: str) -> tuple[dict, int, int]:
    reader = Reader(path)
    try:
        reader.open()
    except (ReaderError, sqlite3.Error, OSError, ValueError, KeyError) as err:
        raise bag_io.BagCorrupt(f'cannot read {path}: {" ".join(str(err).split())}') from None
    try:
        typestore = bag_io.make_typestore()
        topics = []
        for conn in reader.connections:
            topics.append(bag_io.TopicRecord(conn.topic, conn.msgtype, conn.ext.serialization_format,
                                             list(conn.ext.offered_qos_profiles),
                                             conn.digest or _digest(typestore, conn), conn.msgcount))
        count = reader.message_count
        start, end = (reader.start_time, reader.end_time - 1) if count else (0, 0)
        mode = fmt = ''
        if storage == 'sqlite3' and count:
            first = next(reader.messages())[2]
            if bytes(first[:4]) == ZSTD_MAGIC:  # rosbag2's message mode
                mode, fmt = 'message', 'zstd'
    finally:
        reader.close()
    document = bag_io.metadata_document(storage, path.name, topics, start, end, mode, fmt)
    return document, count, end - start


def _digest(typestore, conn) -> str:
    """RIHS01 of a connection's type: from the store, else from the definition the bag carries."""
    if conn.msgtype not in typestore.fielddefs and conn.msgdef.data.strip():
        try:
            typestore.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
        except (TypesysError, ValueError):
            return ''
    return typestore.hash_rihs01(conn.msgtype) if conn.msgtype in typestore.fielddefs else ''
