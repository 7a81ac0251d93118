"""BagWriter output read back by rosbags (hash check), mcap, mcap_ros2 and rclpy."""

import os

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'OFF')  # serialisation only; no discovery

import array
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.highlevel import AnyReader
from sensor_msgs.msg import JointState
import yaml

from ergorow_ros.bag import (
    RELIABLE,
    SENSOR_DATA,
    BagReader,
    BagWriter,
    message_definition,
    type_hash,
)
from ergorow_ros.errors import BagError, ParameterError

T0_NS = 1_700_000_000 * 10**9
TYPES = {JointState: 'sensor_msgs/msg/JointState', WrenchStamped: 'geometry_msgs/msg/WrenchStamped',
         DiagnosticArray: 'diagnostic_msgs/msg/DiagnosticArray'}


def stamp(msg, t_ns):
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 10**9)
    msg.header.frame_id = 'ergometer'


def joint_state(i, t_ns):
    msg = JointState(name=['q1', 'q2', 'handle'], position=[0.1 * i, -0.2 * i, 1e-3 * i],
                     velocity=[1.5, -2.5 * i, 0.25], effort=[3.0 * i, 4.0, -5.0])
    stamp(msg, t_ns)
    return msg


def wrench(i, t_ns):
    msg = WrenchStamped()
    stamp(msg, t_ns)
    msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z = 0.5, -900.0 + i, -80.0 - i
    msg.wrench.torque.x, msg.wrench.torque.y, msg.wrench.torque.z = 1.0 * i, 2.0, -3.0
    return msg


def diagnostics(i, t_ns):
    msg = DiagnosticArray(status=[DiagnosticStatus(
        level=DiagnosticStatus.WARN, name='ergorow: rates', message=f'tick {i}',
        hardware_id='erg-1', values=[KeyValue(key='rate_hz', value=str(100 + i))])])
    stamp(msg, t_ns)
    return msg


def same(decoded, expected, where='msg'):
    """Compare a decoded message of any library with the rclpy original, field by field."""
    if hasattr(expected, 'get_fields_and_field_types'):
        for name in expected.get_fields_and_field_types():
            same(getattr(decoded, name), getattr(expected, name), f'{where}.{name}')
    elif isinstance(expected, (list, tuple, array.array, np.ndarray)):
        decoded = list(decoded)
        assert len(decoded) == len(expected), where
        for k, (d, e) in enumerate(zip(decoded, expected, strict=True)):
            same(d, e, f'{where}[{k}]')
    elif isinstance(expected, bytes):
        assert (decoded if isinstance(decoded, bytes) else bytes([decoded])) == expected, where
    else:
        assert decoded == expected, where


def write_sample_bag(path, n=60, **options):
    """Three sensor-rate topics and one output topic, interleaved; returns what was written."""
    written = []
    with BagWriter(path, **options) as bag:
        bag.add_topic('joint_states', 'sensor_msgs/msg/JointState', SENSOR_DATA)
        bag.add_topic('handle/wrench', 'geometry_msgs/msg/WrenchStamped', SENSOR_DATA)
        bag.add_topic('joint_torques', 'sensor_msgs/msg/JointState', RELIABLE)
        bag.add_topic('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', [RELIABLE])
        for i in range(n):
            t = T0_NS + i * 10_000_000
            for topic, make, dt in (('joint_states', joint_state, 0),
                                    ('handle/wrench', wrench, 2_000_000),
                                    ('joint_torques', joint_state, 7_000_000)):
                msg = make(i, t)
                bag.write(topic, serialize_message(msg), t + dt, publish_time_ns=t + dt - 1000)
                written.append((topic, t + dt, msg))
            if i % 20 == 0:
                msg = diagnostics(i, t)
                bag.write('/diagnostics', serialize_message(msg), t + 9_000_000)
                written.append(('/diagnostics', t + 9_000_000, msg))
    written.sort(key=lambda w: w[1])
    return written


@pytest.fixture(scope='module')
def sample(tmp_path_factory):
    path = tmp_path_factory.mktemp('rt') / 'sample'
    return path, write_sample_bag(path)


def test_layout_and_metadata_yaml(sample):
    path, written = sample
    assert sorted(p.name for p in path.iterdir()) == ['metadata.yaml', 'sample_0.mcap']
    info = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert list(info) == ['version', 'storage_identifier', 'duration', 'starting_time',
                          'message_count', 'topics_with_message_count', 'compression_format',
                          'compression_mode', 'relative_file_paths', 'files', 'custom_data',
                          'ros_distro']
    times = [w[1] for w in written]
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['message_count'] == len(written)
    assert info['starting_time'] == {'nanoseconds_since_epoch': min(times)}
    assert info['duration'] == {'nanoseconds': max(times) - min(times)}
    assert info['relative_file_paths'] == ['sample_0.mcap']
    assert info['files'] == [{'path': 'sample_0.mcap',
                              'starting_time': {'nanoseconds_since_epoch': min(times)},
                              'duration': {'nanoseconds': max(times) - min(times)},
                              'message_count': len(written)}]
    assert (info['compression_format'], info['compression_mode']) == ('', '')
    assert info['custom_data'] is None and info['ros_distro'] == 'jazzy'
    topics = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    for name, entry in topics.items():
        meta = entry['topic_metadata']
        assert entry['message_count'] == sum(w[0] == name for w in written)
        assert meta['serialization_format'] == 'cdr'
        assert meta['type_description_hash'] == type_hash(meta['type'])
        (qos,) = meta['offered_qos_profiles']
        assert qos['reliability'] == ('best_effort' if name in ('joint_states', 'handle/wrench')
                                      else 'reliable')


def test_rosbags_reads_every_field_with_hash_check(sample):
    path, written = sample
    with AnyReader([Path(path)]) as reader:
        conns = {c.topic: c for c in reader.connections}
        assert {t: c.msgtype for t, c in conns.items()} == {
            'joint_states': 'sensor_msgs/msg/JointState',
            'handle/wrench': 'geometry_msgs/msg/WrenchStamped',
            'joint_torques': 'sensor_msgs/msg/JointState',
            '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray'}
        assert conns['joint_states'].digest.startswith('RIHS01_a13ee3a3')
        assert conns['handle/wrench'].digest.startswith('RIHS01_8dc3deaf')
        got = [(c.topic, t, reader.deserialize(raw, c.msgtype)) for c, t, raw in reader.messages()]
    assert [(g[0], g[1]) for g in got] == [(w[0], w[1]) for w in written]
    for (_, _, decoded), (topic, t, expected) in zip(got, written, strict=True):
        same(decoded, expected, f'{topic}@{t}')


def test_mcap_library_view(sample):
    path, written = sample
    with open(path / 'sample_0.mcap', 'rb') as f:
        reader = make_reader(f)
        header = reader.get_header()
        assert header.profile == 'ros2' and header.library.startswith('ergorow_ros/')
        summary = reader.get_summary()
        schemas = {s.id: s for s in summary.schemas.values()}
        assert sorted(s.name for s in schemas.values()) == sorted(set(TYPES.values()))
        for s in schemas.values():
            assert s.encoding == 'ros2msg'
            assert s.data.decode() == message_definition(s.name)
        by_topic = {c.topic: c for c in summary.channels.values()}
        assert len(by_topic) == 4
        for topic, channel in by_topic.items():
            assert channel.message_encoding == 'cdr'
            assert set(channel.metadata) == {'offered_qos_profiles', 'topic_type_hash'}
            assert channel.metadata['topic_type_hash'] == type_hash(
                schemas[channel.schema_id].name)
            (qos,) = yaml.safe_load(channel.metadata['offered_qos_profiles'])
            assert list(qos) == ['history', 'depth', 'reliability', 'durability', 'deadline',
                                 'lifespan', 'liveliness', 'liveliness_lease_duration',
                                 'avoid_ros_namespace_conventions']
            assert qos['history'] == ('unknown' if topic in ('joint_states', 'handle/wrench')
                                      else 'keep_last')
        stats = summary.statistics
        assert stats.message_count == len(written)
        assert (stats.message_start_time, stats.message_end_time) == (written[0][1],
                                                                       written[-1][1])
        assert {summary.channels[k].topic: v for k, v in stats.channel_message_counts.items()} \
            == {t: sum(w[0] == t for w in written) for t in by_topic}
        records = [m for m in reader.iter_metadata() if m.name == 'rosbag2']
        assert len(records) == 2  # at open and at close
        final = yaml.safe_load(records[-1].metadata['serialized_metadata'])
        assert final['message_count'] == len(written) and final['version'] == 9
        assert yaml.safe_load(records[0].metadata['serialized_metadata'])['message_count'] == 0
        # publish time given for the sensor and output topics, defaulted for /diagnostics
        lag = {c.topic: m.publish_time - m.log_time for _, c, m in reader.iter_messages()}
        assert lag == {'joint_states': -1000, 'handle/wrench': -1000, 'joint_torques': -1000,
                       '/diagnostics': 0}


def test_mcap_ros2_decoder(sample):
    path, written = sample
    with open(path / 'sample_0.mcap', 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        got = [(c.topic, m.log_time, d) for _, c, m, d in reader.iter_decoded_messages()]
    assert len(got) == len(written)
    for (topic, t, decoded), (w_topic, w_t, expected) in zip(got, written, strict=True):
        assert (topic, t) == (w_topic, w_t)
        same(decoded, expected, f'{topic}@{t}')


def test_bag_reader_and_rclpy(sample):
    path, written = sample
    reader = BagReader(path)
    assert reader.problems == []
    assert {name: (t.msgtype, t.message_count) for name, t in reader.topics.items()} == {
        name: (TYPES[type(msg)], sum(w[0] == name for w in written)) for name, _, msg in written}
    assert reader.topics['joint_states'].qos == (SENSOR_DATA,)
    assert reader.topics['/diagnostics'].qos == (RELIABLE,)
    got = list(reader.messages())
    assert [(m.topic, m.log_time_ns) for m in got] == [(w[0], w[1]) for w in written]
    for message, (_, _, expected) in zip(got, written, strict=True):
        assert deserialize_message(message.data, type(expected)) == expected
    wrenches = list(reader.messages(topics=['handle/wrench']))
    assert [m.log_time_ns for m in wrenches] == [w[1] for w in written if w[0] == 'handle/wrench']
    with pytest.raises(ParameterError, match='topics'):
        list(reader.messages(topics=['nope']))


def test_out_of_order_log_times(tmp_path):
    # arrival jitter of up to 40 ms on a 3 ms grid, plus a few very late messages
    rng = np.random.default_rng(7)
    times = [T0_NS + k * 3_000_000 + int(j) for k, j in enumerate(rng.integers(0, 40e6, 400))]
    times[100], times[300] = times[300], times[100]
    with BagWriter(tmp_path / 'ooo', flush_period_s=0.05, chunk_size=4096) as bag:
        bag.add_topic('joint_states', 'sensor_msgs/msg/JointState', SENSOR_DATA)
        for i, t in enumerate(times):
            bag.write('joint_states', serialize_message(joint_state(i, t)), t)
    with open(tmp_path / 'ooo' / 'ooo_0.mcap', 'rb') as f:
        reader = make_reader(f)
        stats = reader.get_summary().statistics
        assert (stats.message_start_time, stats.message_end_time) == (min(times), max(times))
        assert len(reader.get_summary().chunk_indexes) > 5
        assert [m.log_time for _, _, m in reader.iter_messages()] == sorted(times)
    info = yaml.safe_load((tmp_path / 'ooo' / 'metadata.yaml').read_text())
    info = info['rosbag2_bagfile_information']
    assert info['starting_time']['nanoseconds_since_epoch'] == min(times)
    assert info['duration']['nanoseconds'] == max(times) - min(times)
    with AnyReader([tmp_path / 'ooo']) as reader:
        got = [(t, reader.deserialize(raw, c.msgtype)) for c, t, raw in reader.messages()]
    assert [t for t, _ in got] == sorted(times)
    order = np.argsort(times, kind='stable')
    for (_, decoded), i in zip(got, order, strict=True):
        same(decoded, joint_state(int(i), times[i]))
    assert [m.log_time_ns for m in BagReader(tmp_path / 'ooo').messages()] == sorted(times)


def split_files(path):
    info = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    names = [f'{path.name}_{k}.mcap' for k in range(len(info['files']))]
    assert info['relative_file_paths'] == names == [f['path'] for f in info['files']]
    assert sorted(p.name for p in path.glob('*.mcap')) == sorted(names)
    return info


def file_stats(path):
    with open(path, 'rb') as f:
        return make_reader(f).get_summary().statistics


def test_split_by_size(tmp_path):
    path = tmp_path / 'bysize'
    written = write_sample_bag(path, n=200, max_bag_size=16 * 1024, flush_period_s=0.1)
    info = split_files(path)
    assert len(info['files']) >= 3
    for entry in info['files']:
        stats = file_stats(path / entry['path'])
        assert entry['message_count'] == stats.message_count > 0
        assert entry['starting_time']['nanoseconds_since_epoch'] == stats.message_start_time
        assert entry['duration']['nanoseconds'] == (stats.message_end_time
                                                     - stats.message_start_time)
    for entry in info['files'][:-1]:
        # split before the first message that finds the file at or over the limit
        assert (path / entry['path']).stat().st_size > 16 * 1024 * 0.9
    assert sum(f['message_count'] for f in info['files']) == len(written)
    with AnyReader([path]) as reader:
        got = [(c.topic, t) for c, t, _ in reader.messages()]
    assert got == [(w[0], w[1]) for w in written]
    assert [(m.topic, m.log_time_ns) for m in BagReader(path).messages()] == got


def test_split_by_duration(tmp_path):
    path = tmp_path / 'bytime'
    written = write_sample_bag(path, n=350, max_bag_duration_s=1.0)
    # reference: a new file when a message is more than 1 s after its file's first message,
    # for the writing order (joint_states, handle/wrench, joint_torques, diagnostics per tick)
    order = []
    for i in range(350):
        t = T0_NS + i * 10_000_000
        order += [t, t + 2_000_000, t + 7_000_000] + ([t + 9_000_000] if i % 20 == 0 else [])
    counts, start = [], None
    for t in order:
        if start is None or t - start > 10**9:
            counts.append(0)
            start = t
        counts[-1] += 1
    info = split_files(path)
    assert [f['message_count'] for f in info['files']] == counts
    for entry in info['files']:
        stats = file_stats(path / entry['path'])
        assert stats.message_end_time - stats.message_start_time <= 10**9
    with AnyReader([path]) as reader:
        assert [t for _, t, _ in reader.messages()] == [w[1] for w in written]


def test_zstd_compression_and_custom_data(tmp_path):
    path = tmp_path / 'zstd'
    written = write_sample_bag(path, n=30, compression='zstd', custom_data={'subject': 'A'})
    with open(path / 'zstd_0.mcap', 'rb') as f:
        assert {c.compression for c in make_reader(f).get_summary().chunk_indexes} == {'zstd'}
    info = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['custom_data'] == {'subject': 'A'}
    with AnyReader([path]) as reader:
        assert len(list(reader.messages())) == len(written)


def test_refuses_existing_output(tmp_path):
    (tmp_path / 'busy').mkdir()
    (tmp_path / 'busy' / 'x').write_text('')
    with pytest.raises(BagError, match='busy: already exists and is not an empty directory'):
        BagWriter(tmp_path / 'busy')
    (tmp_path / 'afile').write_text('')
    with pytest.raises(BagError, match='afile: already exists'):
        BagWriter(tmp_path / 'afile')
    (tmp_path / 'empty').mkdir()
    BagWriter(tmp_path / 'empty').close()
    assert (tmp_path / 'empty' / 'metadata.yaml').is_file()


def test_writer_errors_and_idempotent_close(tmp_path):
    bag = BagWriter(tmp_path / 'w')
    with pytest.raises(ParameterError, match='topic must be declared'):
        bag.write('joint_states', b'\x00\x01\x00\x00', T0_NS)
    bag.add_topic('joint_states', 'sensor_msgs/msg/JointState')
    bag.add_topic('joint_states', 'sensor_msgs/JointState')
    with pytest.raises(ParameterError, match='qos must be a QosProfile'):
        bag.add_topic('handle/wrench', 'geometry_msgs/msg/WrenchStamped', qos='best_effort')
    with pytest.raises(ParameterError, match='msgtype has no interface file'):
        bag.add_topic('x', 'sensor_msgs/msg/Nope')
    with pytest.raises(ParameterError, match='differs from'):
        bag.add_topic('joint_states', 'geometry_msgs/msg/WrenchStamped')
    with pytest.raises(ParameterError, match='log_time_ns must be a non-negative integer'):
        bag.write('joint_states', b'', -1)
    with pytest.raises(ParameterError, match='publish_time_ns must be an integer'):
        bag.write('joint_states', b'', T0_NS, publish_time_ns=1.5)
    bag.write('joint_states', serialize_message(joint_state(0, T0_NS)), np.int64(T0_NS))
    bag.close()
    bag.close()
    with pytest.raises(BagError, match='closed'):
        bag.write('joint_states', b'', T0_NS)
    with AnyReader([tmp_path / 'w']) as reader:
        assert [c.topic for c in reader.connections] == ['joint_states']
        assert [t for _, t, _ in reader.messages()] == [T0_NS]


@pytest.mark.parametrize(('option', 'value'), [
    ('max_bag_size', 100), ('max_bag_duration_s', 0.0), ('flush_period_s', -1.0),
    ('compression', 'gzip'), ('chunk_size', 0)])
def test_writer_rejects_bad_options(tmp_path, option, value):
    with pytest.raises(ParameterError, match=f'{option} must'):
        BagWriter(tmp_path / 'bad', **{option: value})
    assert not (tmp_path / 'bad').exists()
