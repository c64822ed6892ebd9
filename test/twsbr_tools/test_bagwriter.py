"""twsbr_tools.bagwriter: bags as Jazzy's rosbag2 writes them, read back by independent readers."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.rosbag2 import Reader
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from twsbr_common.qos import CLOCK_QOS, DATA_QOS
from twsbr_tools import bagwriter, msgtypes
from twsbr_tools.bagwriter import BagWriter, TopicMetadata

JOINT_STATE = 'sensor_msgs/msg/JointState'
CLOCK = 'rosgraph_msgs/msg/Clock'
T0 = 1_700_000_000 * 1_000_000_000

#: The top-level keys of Jazzy's metadata.yaml, in the order rosbag2 writes them.
JAZZY_KEYS = ['version', 'storage_identifier', 'duration', 'starting_time', 'message_count',
              'topics_with_message_count', 'compression_format', 'compression_mode',
              'relative_file_paths', 'files', 'custom_data', 'ros_distro']


def topic(name: str, type_name: str = JOINT_STATE, qos=DATA_QOS) -> TopicMetadata:
    msgdef, rihs01 = msgtypes.message_definition(type_name)
    return TopicMetadata(name, type_name, rihs01, [msgtypes.jazzy_qos(qos)],
                         message_definition=msgdef)


def joint_state(k: int) -> bytes:
    msg = JointState(name=['x'], position=[float(k)])
    msg.header.stamp.nanosec = k
    return serialize_message(msg)


def write_bag(path: Path, storage: str, n: int = 300) -> BagWriter:
    writer = BagWriter(path, storage, custom_data={'recorder': 'test'})
    writer.open()
    a = writer.add_topic(topic('/a'))
    b = writer.add_topic(topic('/clock', CLOCK, CLOCK_QOS))
    for k in range(n):
        writer.write(a, T0 + 1000 * k, joint_state(k), publish_time_ns=T0 + 1000 * k - 7,
                     sequence=k + 1)
        if k % 3 == 0:
            writer.write(b, T0 + 1000 * k + 1, serialize_message(_clock(k)))
    writer.close()
    return writer


def _clock(k: int) -> Clock:
    msg = Clock()
    msg.clock.sec = k
    return msg


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_metadata_as_jazzy_writes_it(tmp_path, storage, monkeypatch) -> None:
    monkeypatch.delenv('ROS_DISTRO', raising=False)
    write_bag(tmp_path / 'bag', storage)
    text = (tmp_path / 'bag' / 'metadata.yaml').read_text()
    info = yaml.safe_load(text)['rosbag2_bagfile_information']
    assert list(info) == JAZZY_KEYS
    assert info['version'] == 9 and info['ros_distro'] == 'jazzy'
    assert info['storage_identifier'] == storage and info['message_count'] == 400
    assert info['relative_file_paths'] == [f'bag{bagwriter.EXTENSIONS[storage]}']
    assert info['starting_time']['nanoseconds_since_epoch'] == T0
    assert info['duration']['nanoseconds'] == 1000 * 299
    assert info['custom_data'] == {'recorder': 'test'}
    first = info['topics_with_message_count'][0]
    assert first['message_count'] == 300
    meta = first['topic_metadata']
    assert list(meta) == ['name', 'type', 'serialization_format', 'offered_qos_profiles',
                          'type_description_hash']
    assert meta['type_description_hash'] == msgtypes.installed_type_hash(JOINT_STATE)
    # v9 QoS: rmw's policy names, {sec, nsec} durations (infinite as rmw writes it).
    assert meta['offered_qos_profiles'] == [{
        'history': 'keep_last', 'depth': 1000, 'reliability': 'reliable',
        'durability': 'volatile', 'deadline': {'sec': 0, 'nsec': 0},
        'lifespan': {'sec': 0, 'nsec': 0}, 'liveliness': 'system_default',
        'liveliness_lease_duration': {'sec': 0, 'nsec': 0},
        'avoid_ros_namespace_conventions': False,
    }]
    with Reader(tmp_path / 'bag') as reader:  # rosbags, independently
        assert reader.message_count == 400 and reader.ros_distro == 'jazzy'
        conns = {c.topic: c for c in reader.connections}
        assert conns['/a'].digest == msgtypes.installed_type_hash(JOINT_STATE)
        ks = [deserialize_message(bytes(raw), JointState).position[0]
              for c, _t, raw in reader.messages() if c.topic == '/a']
    assert ks == [float(k) for k in range(300)]


def test_ros_distro_from_the_environment(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv('ROS_DISTRO', 'rolling')
    write_bag(tmp_path / 'bag', 'sqlite3', 3)
    info = yaml.safe_load((tmp_path / 'bag' / 'metadata.yaml').read_text())
    assert info['rosbag2_bagfile_information']['ros_distro'] == 'rolling'
    with sqlite3.connect(tmp_path / 'bag' / 'bag.db3') as db:
        assert db.execute('SELECT schema_version, ros_distro FROM schema').fetchall() == [
            (4, 'rolling')]


def test_mcap_channels_carry_the_type_hash(tmp_path) -> None:
    write_bag(tmp_path / 'bag', 'mcap')
    with (tmp_path / 'bag' / 'bag.mcap').open('rb') as f:
        reader = make_reader(f)  # the mcap package's own reader
        header = reader.get_header()
        summary = reader.get_summary()
        assert header.profile == 'ros2'
        for channel in summary.channels.values():
            schema = summary.schemas[channel.schema_id]
            assert channel.message_encoding == 'cdr' and schema.encoding == 'ros2msg'
            assert set(channel.metadata) == {'offered_qos_profiles', 'topic_type_hash'}
            assert channel.metadata['topic_type_hash'] == msgtypes.installed_type_hash(
                schema.name)
            assert yaml.safe_load(channel.metadata['offered_qos_profiles'])[0]['depth'] == 1000
        messages = [m for _s, c, m in reader.iter_messages() if c.topic == '/a']
        meta = [m for m in reader.iter_metadata() if m.name == 'rosbag2']
    assert [m.sequence for m in messages] == list(range(1, 301))
    assert messages[5].publish_time == messages[5].log_time - 7
    assert yaml.safe_load(meta[0].metadata['serialized_metadata'])['ros_distro']


def test_sqlite3_tables_as_jazzy(tmp_path) -> None:
    write_bag(tmp_path / 'bag', 'sqlite3')
    assert sorted(p.name for p in (tmp_path / 'bag').iterdir()) == ['bag.db3', 'metadata.yaml']
    with sqlite3.connect(tmp_path / 'bag' / 'bag.db3') as db:
        tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        assert tables == {'schema', 'metadata', 'topics', 'message_definitions', 'messages'}
        name, qos, rihs01 = db.execute(
            'SELECT name, offered_qos_profiles, type_description_hash FROM topics').fetchone()
        assert name == '/a' and rihs01.startswith('RIHS01_')
        assert yaml.safe_load(qos)[0]['reliability'] == 'reliable'
        assert db.execute('SELECT COUNT(*) FROM messages').fetchone() == (400,)
        # The last row is the bag's metadata (rosbag2 takes the last; the first was written
        # when the bag was opened).
        rows = db.execute('SELECT metadata FROM metadata ORDER BY id').fetchall()
        assert [yaml.safe_load(m)['message_count'] for (m,) in rows] == [0, 400]
        assert db.execute('PRAGMA journal_mode').fetchone() == ('delete',)


def test_open_refuses_an_existing_directory_and_discard_removes_it(tmp_path) -> None:
    (tmp_path / 'bag').mkdir()
    with pytest.raises(FileExistsError):
        BagWriter(tmp_path / 'bag').open()
    writer = BagWriter(tmp_path / 'new', 'sqlite3')
    writer.open()
    writer.discard()
    assert not (tmp_path / 'new').exists()


def test_flush_makes_everything_written_so_far_readable(tmp_path) -> None:
    """What :meth:`flush` pushed out is in the file: a copy taken then (a kill) holds it."""
    from twsbr_tools.reindex import reindex

    writer = BagWriter(tmp_path / 'bag', 'mcap')
    writer.open()
    a = writer.add_topic(topic('/a'))
    for k in range(50):
        writer.write(a, T0 + k, joint_state(k))
    writer.flush()
    snapshot = writer.file.read_bytes()
    for k in range(50, 60):
        writer.write(a, T0 + k, joint_state(k))
    writer.close()
    killed = tmp_path / 'killed'
    killed.mkdir()
    (killed / 'killed.mcap').write_bytes(snapshot)
    result = reindex(killed)
    assert result.message_count == 50 and not result.was_closed
