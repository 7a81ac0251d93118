"""ergorow record in a subprocess, recording what ``ergorow replay`` (another process)
publishes; the bag is read back with rosbags and compared byte for byte with the input."""

from pathlib import Path
import signal
import subprocess
import sys
import time

import pytest
import rclpy
from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)
from rosbags.highlevel import AnyReader
from sensor_msgs.msg import JointState

from ergorow_ros.bag import INFINITE, RELIABLE, SENSOR_DATA, BagReader, BagWriter
from ergorow_ros.errors import ParameterError
from ergorow_ros.ros.rclpy_qos import from_rclpy, subscription_qos
from ergorow_ros.ros.record import TopicSelection, run_record

sys.path.insert(0, str(Path(__file__).parent))
from ros_helpers import BIN, scenario_events, start, stop

pytestmark = pytest.mark.ros

TOPICS = {'joint_states': ('/erg1/joint_states', 'sensor_msgs/msg/JointState', SENSOR_DATA),
          'handle': ('/erg1/handle/wrench', 'geometry_msgs/msg/WrenchStamped', RELIABLE)}


@pytest.fixture(scope='module')
def source(tmp_path_factory):
    """0.5 s of scenario A on /erg1: joint states best effort, handle wrench reliable."""
    path = tmp_path_factory.mktemp('record') / 'source'
    with BagWriter(path) as writer:
        for topic, msgtype, qos in TOPICS.values():
            writer.add_topic(topic, msgtype, qos)
        for e in scenario_events(duration_s=0.5):
            if e.stream in TOPICS:
                writer.write(TOPICS[e.stream][0], e.data(), e.stamp_ns)
    return path


def read_back(path):
    """Topic -> (msgtype, offered QoS, [raw bytes]) of a bag, read with rosbags (hash check)."""
    out = {}
    with AnyReader([path]) as reader:
        for c in reader.connections:
            out[c.topic] = (c.msgtype, c.ext.offered_qos_profiles, [])
        for c, _, raw in reader.messages():
            out[c.topic][2].append(bytes(raw))
    return out


def wait_for_line(proc, text, timeout_s=30.0):
    """Read ``proc``'s output until a line contains ``text``; the lines read."""
    lines, deadline = [], time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        line = proc.stdout.readline().decode()
        if not line:
            break
        lines.append(line)
        if text in line:
            return lines
    raise AssertionError(f'no {text!r} in the output: {"".join(lines)}')


def replay(procs, bag, *topics):
    """Publish ``bag`` once its topics have one subscriber each; wait for the end."""
    proc = start(procs, [str(BIN / 'ergorow'), 'replay', str(bag), '--topics', *topics,
                         '--wait-for-subscribers', '1', '--wait-timeout', '30'])
    out = proc.communicate(timeout=90)[0].decode()
    assert proc.returncode == 0, out
    return out


def test_namespace_recorded_byte_for_byte_and_closed_on_sigint(domain, source, tmp_path):
    ctx, procs = domain
    node = rclpy.create_node('other', context=ctx)
    other = node.create_publisher(JointState, '/other/joint_states', 10)   # not in /erg1
    out = tmp_path / 'rec'
    recorder = start(procs, [str(BIN / 'ergorow'), 'record', '--namespace', '/erg1',
                             '-o', str(out), '--polling-interval', '0.1'])
    wait_for_line(recorder, 'writing')
    replay(procs, source, *(t for t, _, _ in TOPICS.values()))
    other.publish(JointState())
    text = stop(recorder, signal.SIGINT)
    node.destroy_node()
    assert recorder.returncode == 0, text
    assert (out / 'metadata.yaml').is_file() and BagReader(out).problems == []
    got = read_back(out)
    want = read_back(source)
    assert set(got) == set(want) == {t for t, _, _ in TOPICS.values()}
    for topic, (msgtype, _, data) in want.items():
        assert got[topic][0] == msgtype
        assert got[topic][2] == data, f'{topic}: {len(got[topic][2])} of {len(data)} messages'
    assert got['/erg1/joint_states'][1][0].reliability.name == 'BEST_EFFORT'
    assert got['/erg1/handle/wrench'][1][0].reliability.name == 'RELIABLE'
    times = [(m.log_time_ns) for m in BagReader(out).messages()]
    assert times == sorted(times)
    assert f'{sum(len(d) for _, _, d in want.values())} messages on 2 topics' in text


def test_named_topics_closed_on_sigterm_uncompressed(domain, source, tmp_path):
    _, procs = domain
    out = tmp_path / 'rec'
    recorder = start(procs, [str(BIN / 'ergorow'), 'record', 'erg1/handle/wrench', '-o',
                             str(out), '--compression', 'none', '--polling-interval', '0.1'])
    wait_for_line(recorder, 'writing')
    replay(procs, source, '/erg1/handle/wrench')
    text = stop(recorder, signal.SIGTERM)
    assert recorder.returncode == 0, text
    got = read_back(out)
    assert list(got) == ['/erg1/handle/wrench']
    assert got['/erg1/handle/wrench'][2] == read_back(source)['/erg1/handle/wrench'][2]
    reader = BagReader(out)
    assert {s.compression for s in reader.scans} == {''}


def test_duration_ends_the_recording(domain, tmp_path):
    _, procs = domain
    out = tmp_path / 'rec'
    proc = start(procs, [str(BIN / 'ergorow'), 'record', '--all', '-o', str(out),
                         '--duration', '0.5'])
    assert proc.wait(timeout=60) == 0, proc.stdout.read().decode()
    assert (out / 'metadata.yaml').is_file()


def test_topic_selection():
    everything = TopicSelection(all_topics=True, exclude='/camera/.*')
    assert everything.wants('/joint_states')
    assert not everything.wants('/rosout') and not everything.wants('/parameter_events')
    assert not everything.wants('/camera/image') and not everything.wants('/a/_hidden')
    ns = TopicSelection(namespace='erg1/')
    assert ns.wants('/erg1/joint_states') and not ns.wants('/erg10/joint_states')
    assert not ns.wants('/joint_states')
    named = TopicSelection(topics=('rosout', '/a'))
    assert named.wants('/rosout') and named.wants('/a') and not named.wants('/b')
    with pytest.raises(ParameterError, match='--all or --namespace'):
        TopicSelection()
    with pytest.raises(ParameterError, match='--exclude'):
        TopicSelection(all_topics=True, exclude='(')


def test_command_line_errors(capsys):
    assert run_record(['--all', '--duration', '0']) == 2
    assert '--duration' in capsys.readouterr().err
    assert run_record([]) == 2
    with pytest.raises(SystemExit):
        run_record(['--compression', 'gzip'])


def test_offered_qos_as_recorded_and_the_subscription_that_matches():
    sensor = from_rclpy(qos_profile_sensor_data)
    assert (sensor.reliability.value, sensor.durability.value, sensor.depth) == (
        'best_effort', 'volatile', 5)
    offer = QoSProfile(history=HistoryPolicy.UNKNOWN, depth=0,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL,
                       deadline=Duration(nanoseconds=2**63 - 1))
    recorded = from_rclpy(offer)
    assert recorded.history.value == 'unknown' and recorded.deadline == INFINITE
    both = subscription_qos([offer, qos_profile_sensor_data], depth=100)
    assert (both.reliability, both.durability, both.depth) == (
        ReliabilityPolicy.BEST_EFFORT, DurabilityPolicy.VOLATILE, 100)
    latched = subscription_qos([offer], depth=7)
    assert (latched.reliability, latched.durability) == (ReliabilityPolicy.RELIABLE,
                                                         DurabilityPolicy.TRANSIENT_LOCAL)


def test_help_lists_the_options():
    out = subprocess.run([str(BIN / 'ergorow'), 'record', '--help'], capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0 and '--namespace' in out.stdout and 'SIGTERM' in out.stdout
