"""Damaged bags: a SIGKILLed writer, truncated and corrupted files, non-bags."""

import os

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'OFF')  # serialisation only; no discovery

from pathlib import Path
import shutil
import signal
import subprocess
import sys
import textwrap

from mcap.exceptions import McapError
from mcap.reader import SeekingReader, make_reader
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.highlevel import AnyReader
from sensor_msgs.msg import JointState

from ergorow_ros.bag import SENSOR_DATA, BagReader, BagWriter, recover_bag
from ergorow_ros.errors import BagError

REPO = Path(__file__).resolve().parents[1]
T0_NS = 1_700_000_000 * 10**9
PERIOD_NS = 10_000_000  # 100 Hz
FLUSH_PERIOD_S = 1.0

CHILD = textwrap.dedent('''
    import os, sys
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'OFF')
    from geometry_msgs.msg import WrenchStamped
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from ergorow_ros.bag import SENSOR_DATA, BagWriter

    bag_dir, n_ticks = sys.argv[1], int(sys.argv[2])
    bag = BagWriter(bag_dir, flush_period_s={flush}, max_bag_duration_s=2.0)
    bag.add_topic('joint_states', 'sensor_msgs/msg/JointState', SENSOR_DATA)
    bag.add_topic('handle/wrench', 'geometry_msgs/msg/WrenchStamped', SENSOR_DATA)
    for i in range(n_ticks):
        t = {t0} + i * {period}
        js = JointState(name=['q1'], position=[float(i)], velocity=[0.5], effort=[-1.0])
        bag.write('joint_states', serialize_message(js), t)
        ws = WrenchStamped()
        ws.wrench.force.y = -float(i)
        bag.write('handle/wrench', serialize_message(ws), t + 5_000_000)
    print(t + 5_000_000, flush=True)
    sys.stdin.read()  # still writing, as far as anyone knows, when SIGKILL arrives
''').format(flush=FLUSH_PERIOD_S, t0=T0_NS, period=PERIOD_NS)


def joint_states(n):
    return [(T0_NS + i * PERIOD_NS, JointState(name=['q1'], position=[float(i)],
                                               velocity=[0.5], effort=[-1.0]))
            for i in range(n)]


def write_bag(path, n=500, **options):
    with BagWriter(path, **options) as bag:
        bag.add_topic('joint_states', 'sensor_msgs/msg/JointState', SENSOR_DATA)
        for t, msg in joint_states(n):
            bag.write('joint_states', serialize_message(msg), t)


def chunk_indexes(mcap_path):
    with open(mcap_path, 'rb') as f:
        return sorted(make_reader(f).get_summary().chunk_indexes,
                      key=lambda c: c.chunk_start_offset)


def assert_readable_everywhere(bag_dir, expected_count):
    with AnyReader([bag_dir]) as reader:  # checks the RIHS01 hashes of metadata.yaml
        assert sum(1 for _ in reader.messages()) == expected_count
    total = 0
    for mcap_path in sorted(bag_dir.glob('*.mcap')):
        with open(mcap_path, 'rb') as f:
            summary = SeekingReader(f).get_summary()
            total += summary.statistics.message_count
    assert total == expected_count


@pytest.fixture(scope='module')
def killed_bag(tmp_path_factory):
    """A bag whose writer got SIGKILL after 5.6 s of log time (files _0, _1 split, _2 open)."""
    tmp = tmp_path_factory.mktemp('kill')
    script = tmp / 'child.py'
    script.write_text(CHILD)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(REPO), *filter(None, [os.environ.get('PYTHONPATH')])]))
    proc = subprocess.Popen([sys.executable, str(script), str(tmp / 'bag'), '560'],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env)
    try:
        last_written_ns = int(proc.stdout.readline())
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    return tmp / 'bag', last_written_ns


def test_killed_bag_state(killed_bag):
    bag, _ = killed_bag
    assert sorted(p.name for p in bag.iterdir()) == ['bag_0.mcap', 'bag_1.mcap', 'bag_2.mcap']
    with pytest.raises(FileNotFoundError):  # no metadata.yaml: rosbags refuses the directory
        AnyReader([bag]).open()


def test_reader_salvages_killed_bag_within_flush_period(killed_bag):
    bag, last_written_ns = killed_bag
    reader = BagReader(bag)
    assert len(reader.problems) == 1
    problem = reader.problems[0]
    assert problem.startswith('bag_2.mcap: unfinished') and 'salvaged' in problem
    messages = list(reader.messages())
    salvaged = int(problem.rsplit('salvaged ', 1)[1].split()[0])
    assert salvaged == sum(1 for m in messages if m.log_time_ns > T0_NS + 4 * 10**9 + 5_000_000)
    last_ns = messages[-1].log_time_ns
    # everything up to the last flush survives, and the last flush is less than one flush
    # period (of log time) before the last message written
    assert last_written_ns - last_ns < FLUSH_PERIOD_S * 1e9
    expected = []
    for i in range((last_ns - T0_NS) // PERIOD_NS + 1):
        t = T0_NS + i * PERIOD_NS
        expected += [('joint_states', t, i), ('handle/wrench', t + 5_000_000, i)]
    expected = [e for e in expected if e[1] <= last_ns]
    assert [(m.topic, m.log_time_ns) for m in messages] == [e[:2] for e in expected]
    for m, (_, _, i) in zip(messages, expected, strict=True):
        if m.topic == 'joint_states':
            assert list(deserialize_message(m.data, JointState).position) == [float(i)]
    assert len(messages) < 2 * 560  # the kill did cut an unflushed tail


def test_recover_killed_bag(killed_bag, tmp_path):
    bag = tmp_path / 'bag'
    shutil.copytree(killed_bag[0], bag)
    before = list(BagReader(bag).messages())
    salvaged = [m.log_time_ns for m in before]
    report = recover_bag(bag)
    assert [f.path.name for f in report.files] == ['bag_2.mcap']
    assert report.files[0].backup.name == 'bag_2.mcap.damaged'
    assert report.files[0].messages == sum(t > T0_NS + 4 * 10**9 + 5_000_000 for t in salvaged)
    assert report.wrote_metadata and 'bag_2.mcap' in str(report)
    assert (bag / 'bag_2.mcap.damaged').read_bytes() == (
        killed_bag[0] / 'bag_2.mcap').read_bytes()
    assert_readable_everywhere(bag, len(salvaged))
    with AnyReader([bag]) as reader:
        assert [t for _, t, _ in reader.messages()] == salvaged
        assert {c.topic: c.msgcount for c in reader.connections} == {
            topic: sum(m.topic == topic for m in before)
            for topic in ('joint_states', 'handle/wrench')}
    after = BagReader(bag)
    assert after.problems == [] and [m.log_time_ns for m in after.messages()] == salvaged
    again = recover_bag(bag)
    assert again.nothing_to_do and str(again).endswith('intact, nothing to do')


def test_recover_intact_bag_does_nothing(tmp_path):
    write_bag(tmp_path / 'ok', n=50)
    before = {p.name: p.read_bytes() for p in (tmp_path / 'ok').iterdir()}
    assert recover_bag(tmp_path / 'ok').nothing_to_do
    assert {p.name: p.read_bytes() for p in (tmp_path / 'ok').iterdir()} == before


def test_recover_writes_missing_metadata_only(tmp_path):
    write_bag(tmp_path / 'nometa', n=50, max_bag_duration_s=0.2)
    (tmp_path / 'nometa' / 'metadata.yaml').unlink()
    report = recover_bag(tmp_path / 'nometa')
    assert report.files == () and report.wrote_metadata
    assert_readable_everywhere(tmp_path / 'nometa', 50)


def test_recover_replaces_broken_metadata(tmp_path):
    write_bag(tmp_path / 'badmeta', n=40)
    (tmp_path / 'badmeta' / 'metadata.yaml').write_text('rosbag2_bagfile_information: [')
    with pytest.raises(BagError, match='metadata.yaml: is not valid YAML'):
        BagReader(tmp_path / 'badmeta')
    report = recover_bag(tmp_path / 'badmeta')
    assert report.files == () and report.wrote_metadata
    assert_readable_everywhere(tmp_path / 'badmeta', 40)


def test_truncated_in_the_middle_of_a_chunk(tmp_path):
    bag = tmp_path / 'cut'
    write_bag(bag, n=500, flush_period_s=0.5)
    path = bag / 'cut_0.mcap'
    chunks = chunk_indexes(path)
    assert len(chunks) >= 8
    cut = chunks[5]
    with open(path, 'r+b') as f:
        f.truncate(cut.chunk_start_offset + cut.chunk_length // 2)
    kept = sum(1 for t, _ in joint_states(500) if t <= chunks[4].message_end_time)
    reader = BagReader(bag)
    (problem,) = reader.problems
    assert problem.startswith('cut_0.mcap: truncated at byte') and 'inside a CHUNK record' in problem
    assert problem.endswith(f'salvaged {kept} messages')
    assert reader.message_count == kept == len(list(reader.messages()))
    with open(path, 'rb') as f, pytest.raises(McapError):  # mcap's indexed reader gives up
        SeekingReader(f).get_summary()
    report = recover_bag(bag)
    assert report.messages_salvaged == kept
    assert_readable_everywhere(bag, kept)


def test_corrupt_chunk_is_skipped_and_neighbours_kept(tmp_path):
    bag = tmp_path / 'rot'
    write_bag(bag, n=500, flush_period_s=0.5)
    path = bag / 'rot_0.mcap'
    chunks = chunk_indexes(path)
    bad, cut = chunks[2], chunks[7]
    data = bytearray(path.read_bytes()[:cut.chunk_start_offset + 10])  # unfinished file
    middle = bad.chunk_start_offset + bad.chunk_length // 2
    data[middle:middle + 64] = os.urandom(64)
    path.write_bytes(bytes(data))
    times = [t for t, _ in joint_states(500)]
    lost = {t for t in times if bad.message_start_time <= t <= bad.message_end_time}
    kept = [t for t in times if t <= chunks[6].message_end_time and t not in lost]
    reader = BagReader(bag)
    (problem,) = reader.problems
    assert 'unreadable record at bytes' in problem and 'truncated' in problem
    assert [m.log_time_ns for m in reader.messages()] == kept
    recover_bag(bag)
    assert_readable_everywhere(bag, len(kept))


def test_garbage_file_is_named(tmp_path):
    garbage = tmp_path / 'noise.mcap'
    garbage.write_bytes(os.urandom(4096))
    with pytest.raises(BagError, match=r'noise\.mcap: is not an MCAP file'):
        BagReader(garbage)
    bag = tmp_path / 'mixed'
    write_bag(bag, n=20)
    shutil.copy(garbage, bag / 'mixed_0.mcap')
    with pytest.raises(BagError, match=r'mixed_0\.mcap: is not an MCAP file'):
        BagReader(bag)
    with pytest.raises(BagError, match=r'mixed_0\.mcap: is not an MCAP file'):
        recover_bag(bag)
    assert not list(bag.glob('*.damaged'))


def test_empty_and_missing_paths(tmp_path):
    (tmp_path / 'empty').mkdir()
    with pytest.raises(BagError, match='empty: is a directory without .mcap files'):
        BagReader(tmp_path / 'empty')
    with pytest.raises(BagError, match='without .mcap files'):
        recover_bag(tmp_path / 'empty')
    with pytest.raises(BagError, match='nowhere: does not exist'):
        BagReader(tmp_path / 'nowhere')


def test_bare_mcap_and_tiny_files(tmp_path):
    write_bag(tmp_path / 'b', n=30)
    bare = tmp_path / 'b' / 'b_0.mcap'
    reader = BagReader(bare)
    assert reader.problems == [] and reader.message_count == 30
    assert reader.topics['joint_states'].qos == (SENSOR_DATA,)
    tiny = tmp_path / 'tiny.mcap'
    tiny.write_bytes(bare.read_bytes()[:5])
    (problem,) = BagReader(tiny).problems
    assert problem == 'tiny.mcap: truncated inside the MCAP magic (5 bytes); salvaged 0 messages'
    empty = tmp_path / 'zero.mcap'
    empty.write_bytes(b'')
    assert BagReader(empty).message_count == 0


def test_missing_listed_file_is_a_problem(tmp_path):
    write_bag(tmp_path / 'gone', n=50, max_bag_duration_s=0.2)
    (tmp_path / 'gone' / 'gone_1.mcap').unlink()
    reader = BagReader(tmp_path / 'gone')
    assert reader.problems == ['gone_1.mcap: listed in metadata.yaml but missing; '
                               'salvaged 0 messages']
    assert reader.message_count == 50 - 21
