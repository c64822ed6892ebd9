"""twsbr_tools.reindex (``twsbr-record --reindex``): bags of a writer killed with SIGKILL.

A child process writes a bag with :class:`~twsbr_tools.bagwriter.BagWriter`, flushes after
``FLUSHED`` messages, writes ``MORE`` that are never flushed, and kills itself: exactly the
flushed messages must come back, and nothing else.
"""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from rclpy.serialization import deserialize_message
from rosbags.rosbag2 import Reader
from sensor_msgs.msg import JointState

from twsbr_tools import msgtypes, record
from twsbr_tools.reindex import ReindexError, reindex

FLUSHED = 700
MORE = 40

CHILD = '''
import os, signal, sys
from pathlib import Path
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from twsbr_common.qos import DATA_QOS
from twsbr_tools import bagwriter, msgtypes
writer = bagwriter.BagWriter(Path(sys.argv[1]), sys.argv[2], custom_data={'recorder': 'child'})
writer.open()
msgdef, rihs01 = msgtypes.message_definition('sensor_msgs/msg/JointState')
handle = writer.add_topic(bagwriter.TopicMetadata(
    '/measured_positions', 'sensor_msgs/msg/JointState', rihs01,
    [msgtypes.jazzy_qos(DATA_QOS)], message_definition=msgdef))
for k in range(int(sys.argv[3]) + int(sys.argv[4])):
    if k == int(sys.argv[3]):
        writer.flush()
    msg = JointState(name=['x', 'psi', 'delta'], position=[float(k), 0.0, 0.0])
    msg.header.stamp.nanosec = k * 5_000_000 % 1_000_000_000
    msg.header.stamp.sec = k // 200
    writer.write(handle, 1_700_000_000_000_000_000 + k * 5_000_000, serialize_message(msg))
os.kill(os.getpid(), signal.SIGKILL)
'''


def killed_bag(path: Path, storage: str) -> Path:
    proc = subprocess.run([sys.executable, '-c', CHILD, str(path), storage, str(FLUSHED),
                           str(MORE)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    assert not (path / 'metadata.yaml').exists()
    return path


def positions(bag: Path) -> list[float]:
    with Reader(bag) as reader:
        return [deserialize_message(bytes(raw), JointState).position[0]
                for _c, _t, raw in reader.messages()]


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_reindex_recovers_every_flushed_message(tmp_path, storage, capsys) -> None:
    bag = killed_bag(tmp_path / 'bag', storage)
    assert record.main(['--reindex', str(bag)]) == record.EXIT_OK
    assert 'reindexed' in capsys.readouterr().err
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['message_count'] == FLUSHED and info['ros_distro']
    assert info['custom_data'] == {'recorder': 'child', 'reindexed_by': 'twsbr-record --reindex'}
    tm = info['topics_with_message_count'][0]['topic_metadata']
    assert tm['type_description_hash'] == msgtypes.installed_type_hash(tm['type'])
    assert tm['offered_qos_profiles'][0]['depth'] == 1000
    assert positions(bag) == [float(k) for k in range(FLUSHED)]  # rosbags reads it
    if storage == 'mcap':  # and the mcap reader, through the new summary
        with (bag / 'bag.mcap').open('rb') as f:
            summary = make_reader(f).get_summary()
        assert summary.statistics.message_count == FLUSHED
        (channel,) = summary.channels.values()
        assert channel.metadata['topic_type_hash'] == tm['type_description_hash']
    else:
        assert sorted(p.name for p in bag.iterdir()) == ['bag.db3', 'metadata.yaml']


def test_reindex_of_a_closed_bag_keeps_it(tmp_path) -> None:
    bag = killed_bag(tmp_path / 'bag', 'mcap')
    first = reindex(bag)
    assert first.truncated is False and first.was_closed is False  # died between records
    again = reindex(bag)
    assert again.was_closed and again.message_count == FLUSHED
    assert positions(bag) == [float(k) for k in range(FLUSHED)]


def test_reindex_refuses_what_is_not_a_bag(tmp_path, capsys) -> None:
    (tmp_path / 'empty').mkdir()
    with pytest.raises(ReindexError, match='expected one .mcap or .db3 file'):
        reindex(tmp_path / 'empty')
    junk = tmp_path / 'junk'
    junk.mkdir()
    (junk / 'junk.mcap').write_bytes(b'not an mcap file at all')
    with pytest.raises(ReindexError, match='not an MCAP file'):
        reindex(junk)
    assert (junk / 'junk.mcap').read_bytes() == b'not an mcap file at all'  # untouched
    assert record.main(['--reindex', str(tmp_path / 'nowhere')]) == record.EXIT_USAGE
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f'twsbr-record: error: {tmp_path / "nowhere"}: not a bag directory']


def test_reindex_cut_off_mid_chunk(tmp_path) -> None:
    bag = killed_bag(tmp_path / 'bag', 'mcap')
    with (bag / 'bag.mcap').open('ab') as f:  # a chunk record cut off by the kill
        f.write(b'\x06' + (10_000).to_bytes(8, 'little') + b'\x00' * 100)
    result = reindex(bag)
    assert result.truncated and result.message_count == FLUSHED
