"""``ergorow info``: a bag described as ``ros2 bag info`` does, on the bundled bags, an empty
bag, a bag cut by a hard kill and an uncompressed one."""

from pathlib import Path

import pytest
from rosbags.highlevel import AnyReader

from ergorow_ros.bag import RELIABLE, SENSOR_DATA, BagWriter
from ergorow_ros.bag.info import bag_info, format_info, format_size, format_time
from ergorow_ros.cli import main
from ergorow_ros.msgs import convert

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize('name', ['scenario_a', 'scenario_b'])
def test_bundled_bags(name):
    path = ROOT / 'bags' / name
    info = bag_info(path)
    with AnyReader([path]) as reader:          # an independent reader for the expectations
        counts = {c.topic: c.msgcount for c in reader.connections}
        start, end = reader.start_time, reader.end_time
        qos = {c.topic: c.ext.offered_qos_profiles[0] for c in reader.connections}
    assert info.message_count == sum(counts.values()) == 17998
    assert {t.name: t.message_count for t in info.topics} == counts
    assert info.start_ns == start and info.end_ns == end - 1       # rosbags: end exclusive
    assert info.duration_ns * 1e-9 == pytest.approx(13.84, abs=0.01)
    assert info.compression == ('zstd',)
    assert info.storage_id == 'mcap' and info.ros_distro == 'jazzy'
    assert info.size_bytes == (path / f'{name}_0.mcap').stat().st_size
    rates = {t.name: t.rate_hz for t in info.topics}
    assert rates['/joint_states'] == pytest.approx(100.0, rel=1e-3)
    assert rates['/handle/wrench'] == pytest.approx(500.0, rel=1e-3)
    topics = {t.name: t for t in info.topics}
    assert topics['/joint_states'].qos[0].reliability.value == 'best_effort'
    assert qos['/joint_states'].reliability.name == 'BEST_EFFORT'
    assert topics['/truth/joint_torques'].qos[0].reliability.value == 'reliable'
    text = format_info(info)
    for line in ('Storage id:        mcap', 'Messages:          17998',
                 'Compression:       zstd (MCAP chunks)', 'Duration:          13.84'):
        assert line in text, text
    assert ('Topic: /joint_states        | Type: sensor_msgs/msg/JointState      | Count: 1384 '
            '| Rate:   100.00 Hz | Serialization Format: cdr | QoS: best_effort, volatile, '
            'history unknown') in text


def test_empty_bag_has_zero_duration(tmp_path, capsys):
    with BagWriter(tmp_path / 'empty') as bag:
        bag.add_topic('/joint_states', 'sensor_msgs/msg/JointState', SENSOR_DATA)
    info = bag_info(tmp_path / 'empty')
    assert info.message_count == 0 and info.duration_ns == 0
    assert info.start_ns is None and info.end_ns is None
    assert info.topics[0].rate_hz is None and info.compression == ()
    assert main(['info', str(tmp_path / 'empty')]) == 0
    out = capsys.readouterr().out
    assert 'Duration:          0.000000000s' in out
    assert 'Start:             - (no messages)' in out
    assert '-9223372036' not in out and 'Count: 0' in out


def write_bag(path, n=300, compression=None, close=True):
    writer = BagWriter(path, compression=compression, flush_period_s=0.5)
    writer.add_topic('/joint_states', 'sensor_msgs/msg/JointState', SENSOR_DATA)
    writer.add_topic('/handle/wrench', 'geometry_msgs/msg/WrenchStamped', RELIABLE)
    t0 = 1_700_000_000_000_000_000
    for k in range(n):
        t = t0 + k * 10_000_000
        writer.write('/joint_states', convert.encode(convert.joint_state(t, ['q1'], [0.1])), t)
        for j in range(5):
            tw = t + j * 2_000_000
            writer.write('/handle/wrench', convert.encode(convert.wrench(tw, [0, -1, 0])), tw)
    if close:
        writer.close()
    else:
        writer.flush()
    return path


def test_uncompressed_bag_and_rates(tmp_path):
    info = bag_info(write_bag(tmp_path / 'plain'))
    assert info.compression == ('none',)
    rates = {t.name: t.rate_hz for t in info.topics}
    assert rates == {'/handle/wrench': pytest.approx(500.0, rel=1e-9),
                     '/joint_states': pytest.approx(100.0, rel=1e-9)}
    assert 'Compression:       none (MCAP chunks)' in format_info(info)
    lz4 = bag_info(write_bag(tmp_path / 'lz4', n=20, compression='lz4'))
    assert lz4.compression == ('lz4',)


def test_bag_cut_by_a_hard_kill(tmp_path):
    path = write_bag(tmp_path / 'cut', close=False)        # flushed chunks, no summary
    info = bag_info(path)
    assert info.problems and 'unfinished' in info.problems[0]
    assert 0 < info.message_count <= 1800
    topics = {t.name: t for t in info.topics}
    assert topics['/joint_states'].rate_hz == pytest.approx(100.0, rel=1e-9)
    assert info.duration_ns > 0
    assert 'Problems:' in format_info(info)


def test_formatting_helpers():
    assert format_size(999) == '999 B'
    assert format_size(1536) == '1.5 KiB'
    assert format_size(5 * 1024**3) == '5.0 GiB'
    assert format_time(1_700_000_000_123_456_789) == (
        'Nov 14 2023 22:13:20.123456789 UTC (1700000000.123456789)')
