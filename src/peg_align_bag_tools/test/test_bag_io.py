"""bag_io with no ROS running: type hashes, round trips through mcap and sqlite3, other readers,
and the errors a user sees for missing, truncated, corrupt bags and unknown types."""

import json
import os
import sqlite3

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from peg_align_bag_tools import bag_io

ELLIPSE = 'peg_align_interfaces/msg/ImageEllipse'
FEEDBACK = 'peg_align_interfaces/action/Align_FeedbackMessage'
INF = QosTime(9223372036, 854775807)
SENSOR_QOS = Qos(QosHistory.UNKNOWN, 0, QosReliability.BEST_EFFORT, QosDurability.VOLATILE, INF, INF,
                 QosLiveliness.AUTOMATIC, INF, False)


@pytest.fixture(scope='module')
def typestore():
    return bag_io.make_typestore()


def ellipse(ts, sweep_id=3, a=1.25):
    types = ts.types
    return types[ELLIPSE](
        header=types['std_msgs/msg/Header'](stamp=types['builtin_interfaces/msg/Time'](12, 500),
                                            frame_id='cam'),
        sweep_id=sweep_id, final=True, valid=True, message='', a=a, b=-2.0, c=120.5, d=0.5, e=3.0,
        f=99.25, center_u=120.5, center_v=99.25, size_px2=10.0, area_px2=5.0, rms_px=0.02,
        center_sigma_px=0.01, size_sigma_px2=0.1, size_noise_px2=0.004, n_samples=3, n_dropped=1,
        theta_start=0.1, theta_span=1.5, sample_theta=np.array([0.1, 0.8, 1.6]),
        sample_u=np.array([1.0, 2.0, 3.0]), sample_v=np.array([4.0, 5.0, 6.5]))


def feedback(ts):
    types = ts.types
    return types[FEEDBACK](
        goal_id=types['unique_identifier_msgs/msg/UUID'](uuid=np.arange(16, dtype=np.uint8)),
        feedback=types['peg_align_interfaces/action/Align_Feedback'](
            position=2, phase=2, phase_name='probing +X', message='', x=0.41, y=-0.02,
            last_size_px2=271.0))


def write_bag(path, ts, storage='mcap', compression='zstd'):
    with bag_io.BagWriter(path, storage, compression, typestore=ts) as writer:
        writer.add_topic('/ellipse_fitter/ellipse', ELLIPSE)
        writer.add_topic('/align/_action/feedback', FEEDBACK)
        writer.add_topic('/wrist_camera/image_raw', 'sensor_msgs/msg/Image', [SENSOR_QOS])
        writer.write_message('/ellipse_fitter/ellipse', 1_000_000_000, ellipse(ts))
        writer.write_message('/align/_action/feedback', 1_500_000_000, feedback(ts))
        writer.write_message('/ellipse_fitter/ellipse', 2_000_000_000, ellipse(ts, sweep_id=4, a=7.5))
    return path


def test_type_hashes_equal_the_ones_rosidl_generated(typestore):
    share = bag_io.interfaces_share()
    checked = 0
    for path in sorted(share.glob('*/*.json')):
        for entry in json.loads(path.read_text())['type_hashes']:
            name = entry['type_name']
            if name.startswith('peg_align_interfaces/') and name in typestore.fielddefs:
                assert typestore.hash_rihs01(name) == entry['hash_string'], name
                checked += 1
    assert FEEDBACK in typestore.fielddefs
    assert checked >= 20  # messages, services' requests/responses, actions' derived messages


def test_mcap_bag_reads_back_with_rosbags_version_9_hashes_qos(tmp_path, typestore):
    bag = write_bag(tmp_path / 'run', typestore)
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    topics = {t['topic_metadata']['name']: t['topic_metadata'] for t in info['topics_with_message_count']}
    assert topics['/ellipse_fitter/ellipse']['type_description_hash'] == typestore.hash_rihs01(ELLIPSE)
    assert topics['/wrist_camera/image_raw']['offered_qos_profiles'][0]['reliability'] == 'best_effort'
    with bag_io.BagReader(bag) as reader:
        reader.verify()
        assert reader.message_count == 3
        assert [m.a for _, m in reader.decoded('/ellipse_fitter/ellipse')] == [1.25, 7.5]
        assert reader.qos('/wrist_camera/image_raw') == [SENSOR_QOS]
        assert bag_io.playback_qos(reader.qos('/wrist_camera/image_raw')).best_effort


def test_mcap_bag_decodes_with_the_mcap_packages(tmp_path, typestore):
    """mcap + mcap_ros2 read the file on their own. Their vendored rosidl parser refuses the
    underscore in rosidl's action-derived names (Align_FeedbackMessage), so that one channel is
    checked for its schema text and decoded from the mcap's raw bytes with rosbags instead."""
    bag = write_bag(tmp_path / 'run', typestore)
    factory = DecoderFactory()
    decoded = []
    with open(bag / 'run.mcap', 'rb') as handle:
        reader = make_reader(handle)
        summary = reader.get_summary()
        assert {c.compression for c in summary.chunk_indexes} == {'zstd'}
        for schema, channel, message in reader.iter_messages():
            assert schema.encoding == 'ros2msg' and schema.data
            if schema.name == FEEDBACK:
                assert b'MSG: peg_align_interfaces/Align_Feedback' in schema.data
                decoded.append((channel.topic, typestore.deserialize_cdr(message.data, FEEDBACK)))
            else:
                decode = factory.decoder_for(channel.message_encoding, schema)
                decoded.append((channel.topic, decode(message.data)))
    assert [t for t, _ in decoded] == ['/ellipse_fitter/ellipse', '/align/_action/feedback',
                                       '/ellipse_fitter/ellipse']
    first, fb, last = decoded[0][1], decoded[1][1], decoded[2][1]
    assert (first.a, first.f, first.sweep_id, first.header.frame_id) == (1.25, 99.25, 3, 'cam')
    assert list(first.sample_v) == [4.0, 5.0, 6.5] and (last.sweep_id, last.a) == (4, 7.5)
    assert (fb.feedback.phase_name, fb.feedback.last_size_px2, list(fb.goal_id.uuid)) == \
        ('probing +X', 271.0, list(range(16)))


def test_sqlite3_bag_reads_back_with_rosbags(tmp_path, typestore):
    bag = write_bag(tmp_path / 'run', typestore, storage='sqlite3')
    assert (bag / 'run.db3').is_file()
    with bag_io.BagReader(bag) as reader:
        reader.verify()
        got = reader.decoded('/align/_action/feedback')
    assert got[0][0] == 1_500_000_000 and got[0][1].feedback.position == 2


def test_bag_definitions_resolve_a_type_the_reader_does_not_know(tmp_path):
    writer_store = get_typestore(Stores.ROS2_JAZZY)
    writer_store.register(get_types_from_msg('float64 weight_kg\nstring label', 'other_pkg/msg/Thing'))
    with bag_io.BagWriter(tmp_path / 'b', typestore=writer_store) as writer:
        writer.add_topic('/thing', 'other_pkg/msg/Thing')
        writer.write_message('/thing', 5, writer_store.types['other_pkg/msg/Thing'](2.5, 'x'))
    with bag_io.BagReader(tmp_path / 'b') as reader:
        reader.resolve_types()
        assert reader.decoded('/thing')[0][1].weight_kg == 2.5


def test_refusals(tmp_path, typestore):
    bag = write_bag(tmp_path / 'run', typestore)
    with pytest.raises(bag_io.BagExists, match='exists already'):
        bag_io.BagWriter(bag, typestore=typestore)
    with pytest.raises(bag_io.UnknownType, match='unknown'):
        bag_io.BagWriter(tmp_path / 'other', typestore=typestore).add_topic('/x', 'nope_msgs/msg/X')
    with pytest.raises(bag_io.BagNotFound, match='no bag at'):
        bag_io.BagReader(tmp_path / 'missing')


def test_truncated_mcap_is_reported(tmp_path, typestore):
    bag = write_bag(tmp_path / 'run', typestore)
    storage = bag / 'run.mcap'
    os.truncate(storage, storage.stat().st_size // 2)
    with pytest.raises(bag_io.BagCorrupt, match='truncated'):
        bag_io.BagReader(bag)


def test_missing_metadata_and_garbage_storage_are_reported(tmp_path, typestore):
    bag = write_bag(tmp_path / 'run', typestore, storage='sqlite3')
    (bag / 'run.db3').write_bytes(b'not a database' * 100)
    with pytest.raises(bag_io.BagCorrupt, match=r'run\.db3: file is not a database'):
        with bag_io.BagReader(bag) as reader:
            reader.verify()
    (bag / 'metadata.yaml').unlink()
    with pytest.raises(bag_io.BagCorrupt, match='metadata.yaml'):
        bag_io.BagReader(bag)


def test_truncated_sqlite3_is_reported(tmp_path, typestore):
    bag = write_bag(tmp_path / 'run', typestore, storage='sqlite3')
    db = bag / 'run.db3'
    with sqlite3.connect(db) as con:  # a few pages worth of messages, so truncation hits data
        con.execute('VACUUM')
    os.truncate(db, db.stat().st_size // 2)
    with pytest.raises(bag_io.BagCorrupt, match=r'run\.db3: database disk image is malformed'):
        with bag_io.BagReader(bag) as reader:
            reader.verify()


def test_playback_qos_follows_the_recorded_publishers():
    reliable_latched = SENSOR_QOS._replace(reliability=QosReliability.RELIABLE,
                                           durability=QosDurability.TRANSIENT_LOCAL)
    assert bag_io.playback_qos([SENSOR_QOS]) == bag_io.PlaybackQos(True, False, 10)
    assert bag_io.playback_qos([reliable_latched]) == bag_io.PlaybackQos(False, True, 1)
    assert bag_io.playback_qos([reliable_latched, SENSOR_QOS]).best_effort
    assert bag_io.playback_qos([]) == bag_io.PlaybackQos(False, False, 10)


def test_a_topic_recorded_before_its_interface_changed_is_named_not_misread(tmp_path):
    # A bag recorded by an older version: its ImageEllipse lacked the last field.
    old = get_typestore(Stores.ROS2_JAZZY)
    text = (bag_io.interfaces_share() / 'msg' / 'ImageEllipse.msg').read_text()
    old.register(get_types_from_msg(text.replace('float64[] sample_v', ''), ELLIPSE))
    with bag_io.BagWriter(tmp_path / 'b', typestore=old) as writer:
        writer.add_topic('/e', ELLIPSE)
        writer.write('/e', 5, b'\x00\x01\x00\x00')  # never decoded: the definitions differ
    with bag_io.BagReader(tmp_path / 'b') as reader:
        assert list(reader.changed_types()) == ['/e']
        with pytest.raises(bag_io.ChangedType, match='recorded with another definition of .*ImageEllipse'):
            reader.decoded('/e')
