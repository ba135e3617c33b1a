"""A recording cut off without close (what SIGKILL or a power loss leaves), recovered.

What a killed recorder leaves on disk is the bytes it had handed to the kernel: a snapshot of
the bag folder taken while the writer is still open is exactly that (rosbags buffers the rest).
"""

import shutil

import numpy as np
import pytest
from mcap.reader import make_reader

from peg_align_bag_tools import bag_io, bag_recovery

TOPIC, TYPE = '/joint_states', 'sensor_msgs/msg/JointState'
STEP_NS = 10_000_000


@pytest.fixture(scope='module')
def typestore():
    return bag_io.make_typestore()


def joint_state(ts, k):
    types = ts.types
    stamp = types['builtin_interfaces/msg/Time'](*divmod(k * STEP_NS, 10**9))
    return types[TYPE](header=types['std_msgs/msg/Header'](stamp=stamp, frame_id=''), name=['joint_6'],
                       position=np.array([0.001 * k]), velocity=np.array([]), effort=np.array([]))


def record(path, ts, storage, compression, checkpointed, after):
    """Write `checkpointed` messages and checkpoint, then `after` more; return a snapshot of the
    folder as the process would leave it if killed now (the writer is never closed)."""
    writer = bag_io.BagWriter(path, storage, compression, typestore=ts)
    writer.add_topic(TOPIC, TYPE)
    for k in range(checkpointed):
        writer.write_message(TOPIC, 10**18 + k * STEP_NS, joint_state(ts, k))
    writer.checkpoint()
    for k in range(checkpointed, checkpointed + after):
        writer.write_message(TOPIC, 10**18 + k * STEP_NS, joint_state(ts, k))
    killed = path.with_name(path.name + '-killed')
    shutil.copytree(path, killed)
    writer.close()
    return killed


def positions(reader):
    return [round(m.position[0] * 1000) for _, m in reader.decoded(TOPIC)]


@pytest.mark.parametrize('storage, compression', [('mcap', 'zstd'), ('mcap', 'none'), ('sqlite3', 'zstd'),
                                                  ('sqlite3', 'none')])
def test_a_killed_recording_keeps_every_message_up_to_its_last_checkpoint(tmp_path, typestore, storage,
                                                                          compression):
    killed = record(tmp_path / 'run', typestore, storage, compression, checkpointed=250, after=40)
    with pytest.raises(bag_io.BagNotClosed, match='cut off before it was closed'):
        bag_io.BagReader(killed)
    recovery = bag_recovery.recover(killed, quiet_s=0)
    assert recovery.messages >= 250 and 'rebuilt metadata.yaml' in recovery.describe()
    with bag_io.BagReader(killed) as reader:
        reader.verify()  # the rebuilt metadata's counts are the storage's
        got = positions(reader)
        assert reader.topics == {TOPIC: TYPE}
        hashes = {c.digest for c in reader.connections}
    assert got == list(range(len(got)))  # a prefix, in order, nothing damaged
    assert len(got) in (250, 290)  # the checkpoint's, or all when rosbags had flushed the rest too
    assert hashes == {typestore.hash_rihs01(TYPE)}


def checkpointed_every(path, ts, every, total):
    """A snapshot of a recording with a checkpoint after every `every` messages."""
    writer = bag_io.BagWriter(path, 'mcap', 'zstd', typestore=ts)
    writer.add_topic(TOPIC, TYPE)
    for k in range(total):
        writer.write_message(TOPIC, 10**18 + k * STEP_NS, joint_state(ts, k))
        if k % every == every - 1:
            writer.checkpoint()
    killed = path.with_name(path.name + '-killed')
    shutil.copytree(path, killed)
    writer.close()
    return killed


def test_an_mcap_cut_at_any_byte_recovers_whole_chunks(tmp_path, typestore):
    whole = checkpointed_every(tmp_path / 'run', typestore, 50, 300)
    size = (whole / 'run.mcap').stat().st_size
    kept = []
    for fraction in (0.2, 0.4, 0.6, 0.8, 0.999):
        cut = tmp_path / f'cut{fraction}'
        shutil.copytree(whole, cut)
        with (cut / 'run.mcap').open('r+b') as handle:
            handle.truncate(int(size * fraction))
        recovery = bag_recovery.recover(cut, quiet_s=0)
        assert recovery.repaired and recovery.cut_bytes > 0
        with bag_io.BagReader(cut) as reader:
            got = positions(reader)
        assert got == list(range(len(got))) and len(got) % 50 == 0, fraction  # whole chunks, in order
        with (cut / 'run.mcap').open('rb') as handle:  # the independent reader agrees
            assert sum(1 for _ in make_reader(handle).iter_messages()) == len(got)
        kept.append(len(got))
    assert kept == sorted(kept) and 0 < kept[1] < kept[-1] == 300, kept


def test_a_checkpoint_puts_everything_before_it_on_disk(tmp_path, typestore):
    # Three checkpoints, killed after the third: nothing of the 3 x 50 is lost.
    killed = checkpointed_every(tmp_path / 'run', typestore, 50, 150)
    bag_recovery.recover(killed, quiet_s=0)
    with bag_io.BagReader(killed) as reader:
        assert positions(reader) == list(range(150))


def test_recover_refuses_a_bag_its_recorder_still_writes(tmp_path, typestore, monkeypatch):
    killed = record(tmp_path / 'run', typestore, 'mcap', 'zstd', checkpointed=10, after=0)
    monkeypatch.setattr(bag_recovery, 'recorder_alive', lambda bag: 4242)
    with pytest.raises(bag_io.BagError, match='still being recorded .*4242'):
        bag_recovery.recover(killed, quiet_s=0)


def test_a_closed_bag_says_nothing_about_recording(tmp_path, typestore):
    killed = record(tmp_path / 'run', typestore, 'mcap', 'zstd', checkpointed=10, after=0)
    assert bag_io.recording_state(killed) is not None  # the snapshot is of an open recording
    assert bag_io.recording_state(tmp_path / 'run') is None  # closed: rosbags' final metadata
    with bag_io.BagReader(tmp_path / 'run') as reader:
        assert reader.message_count == 10


def test_recover_reports_what_cannot_be_recovered(tmp_path):
    (tmp_path / 'empty').mkdir()
    with pytest.raises(bag_io.BagCorrupt, match='no .mcap or .db3'):
        bag_recovery.recover(tmp_path / 'empty', quiet_s=0)
    (tmp_path / 'header').mkdir()
    (tmp_path / 'header' / 'header.mcap').write_bytes(bag_io.MCAP_MAGIC + b'\x01\x05')
    with pytest.raises(bag_io.BagCorrupt, match='nothing was recorded'):
        bag_recovery.recover(tmp_path / 'header', quiet_s=0)
    (tmp_path / 'junk').mkdir()
    (tmp_path / 'junk' / 'junk.mcap').write_bytes(b'not an mcap file at all')
    with pytest.raises(bag_io.BagCorrupt, match='bad magic'):
        bag_recovery.recover(tmp_path / 'junk', quiet_s=0)
    with pytest.raises(bag_io.BagNotFound, match='no bag folder at .*missing'):
        bag_recovery.recover(tmp_path / 'missing')


def test_a_storage_file_still_being_written_is_not_touched(tmp_path, typestore):
    killed = record(tmp_path / 'run', typestore, 'mcap', 'zstd', checkpointed=10, after=0)
    (killed / 'metadata.yaml').unlink()  # as `ros2 bag record` leaves a bag it is writing
    (killed / 'run.mcap').touch()
    size = (killed / 'run.mcap').stat().st_size
    with pytest.raises(bag_io.BagError, match=r'was written [0-9.]+ s ago: if a recorder still writes it'):
        bag_recovery.recover(killed)
    assert (killed / 'run.mcap').stat().st_size == size and not (killed / 'metadata.yaml').exists()


def test_a_zero_filled_tail_is_cut_as_no_record(tmp_path, typestore):
    # A power loss can leave the file's last blocks allocated but never written: zeros.
    killed = checkpointed_every(tmp_path / 'run', typestore, 50, 100)
    with (killed / 'run.mcap').open('ab') as handle:
        handle.write(bytes(4096))
    recovery = bag_recovery.recover(killed, quiet_s=0)
    assert recovery.cut_bytes >= 4096
    with bag_io.BagReader(killed) as reader:
        assert positions(reader) == list(range(100))
