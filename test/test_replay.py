"""ergorow replay in a subprocess against subscribers in this process (real rclpy, no mocks).

The bags are written here with BagWriter from synthesised, rclpy-serialised messages, so the
bytes a subscriber receives can be compared with the bytes recorded.
"""

from pathlib import Path
import signal
import sys

from geometry_msgs.msg import WrenchStamped
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from ergorow_ros.bag import RELIABLE, SENSOR_DATA, BagReader, BagWriter, QosProfile
from ergorow_ros.errors import ParameterError
from ergorow_ros.msgs import convert
from ergorow_ros.ros.rclpy_qos import replay_qos, to_rclpy
from ergorow_ros.ros.replay import (
    MIN_DEPTH,
    BagPlayer,
    parse_remaps,
    publisher_qos,
    run_replay,
    split_ros_args,
    wall_offset_s,
)

sys.path.insert(0, str(Path(__file__).parent))
from ros_helpers import scenario_events, spin_until, start, stop

pytestmark = pytest.mark.ros

RELIABLE_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
BEST_EFFORT_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
TYPES = {'/joint_states': ('sensor_msgs/msg/JointState', JointState),
         '/handle/wrench': ('geometry_msgs/msg/WrenchStamped', WrenchStamped),
         '/seat/wrench': ('geometry_msgs/msg/WrenchStamped', WrenchStamped)}
TOPIC = {'joint_states': '/joint_states', 'handle': '/handle/wrench', 'seat': '/seat/wrench'}
RECORDED_QOS = {'/joint_states': RELIABLE, '/handle/wrench': SENSOR_DATA,
                '/seat/wrench': RELIABLE}


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    """0.4 s of scenario A: joint_states and seat recorded reliable, handle best effort."""
    path = tmp_path_factory.mktemp('replay') / 'input'
    with BagWriter(path) as writer:
        for topic, (msgtype, _) in TYPES.items():
            writer.add_topic(topic, msgtype, RECORDED_QOS[topic])
        writer.add_topic('/unused', 'sensor_msgs/msg/JointState', RELIABLE)
        for e in scenario_events(duration_s=0.4):
            writer.write(TOPIC[e.stream], e.data(), e.stamp_ns, e.stamp_ns + 1000)
    return path


def recorded(bag, topic):
    return [m.data for m in BagReader(bag).messages(topics=[topic])]


def replay(procs, bag, *extra):
    return start(procs, [sys.executable, '-m', 'ergorow_ros.ros.replay', str(bag), *extra])


class Probe:
    def __init__(self, ctx, topics):
        self.node = rclpy.create_node('probe', context=ctx)
        self.got = {t: [] for t in topics}
        self.subs = {t: self.node.create_subscription(
            cls, t, self.got[t].append, qos, raw=raw) for t, (cls, qos, raw) in topics.items()}
        self.ex = SingleThreadedExecutor(context=ctx)
        self.ex.add_node(self.node)


def test_every_message_goes_out_with_its_recorded_bytes_and_qos(domain, bag):
    ctx, procs = domain
    probe = Probe(ctx, {'/joint_states': (JointState, RELIABLE_QOS, True),
                        '/handle/wrench': (WrenchStamped, BEST_EFFORT_QOS, True),
                        '/seat/wrench': (WrenchStamped, RELIABLE_QOS, True)})
    proc = replay(procs, bag, '--wait-for-subscribers', '1', '--rate', '2')
    want = {t: recorded(bag, t) for t in TYPES}
    spin_until(probe.ex, lambda: all(s.get_publisher_count() == 1
                                     for s in probe.subs.values()), 'replay publishers',
               procs=procs)
    info = {t: probe.node.get_publishers_info_by_topic(t)[0].qos_profile for t in TYPES}
    assert info['/handle/wrench'].reliability == ReliabilityPolicy.BEST_EFFORT
    assert info['/joint_states'].reliability == ReliabilityPolicy.RELIABLE
    assert info['/seat/wrench'].durability == DurabilityPolicy.VOLATILE
    for t in ('/joint_states', '/seat/wrench'):  # reliable: every message, in order
        spin_until(probe.ex, lambda t=t: len(probe.got[t]) == len(want[t]), t, procs=())
        assert probe.got[t] == want[t]
    got = probe.got['/handle/wrench']  # best effort: in order, maybe not all
    assert got and all(data in want['/handle/wrench'] for data in got)
    index = [want['/handle/wrench'].index(data) for data in got]
    assert index == sorted(index)
    assert proc.wait(timeout=30) == 0
    out = proc.stdout.read().decode()
    assert f'published {sum(map(len, want.values()))} messages' in out
    assert '/unused' not in {name for name, _ in probe.node.get_topic_names_and_types()}


def test_loop_clock_topic_selection_and_remap(domain, bag):
    ctx, procs = domain
    probe = Probe(ctx, {'/replayed/joint_states': (JointState, RELIABLE_QOS, True),
                        '/joint_states': (JointState, RELIABLE_QOS, True),
                        '/handle/wrench': (WrenchStamped, BEST_EFFORT_QOS, True),
                        '/clock': (Clock, RELIABLE_QOS, False)})
    proc = replay(procs, bag, '--loop', '--clock', '50', '--rate', '4', '--topics',
                  '/joint_states', '--remap', '/joint_states:=/replayed/joint_states',
                  '--wait-for-subscribers', '1')
    want = recorded(bag, '/joint_states')
    got = probe.got['/replayed/joint_states']
    spin_until(probe.ex, lambda: len(got) > 2 * len(want) and probe.got['/clock'],
               'two passes and a clock tick', procs=procs)
    assert got[:2 * len(want)] == want + want
    assert probe.got['/joint_states'] == [] and probe.got['/handle/wrench'] == []
    reader = BagReader(bag)
    clocks = [convert.stamp_to_ns(c.clock) for c in probe.got['/clock']]
    assert all(reader.start_time_ns <= t <= reader.end_time_ns + 50_000_000 for t in clocks)
    stop(proc, signal.SIGINT)
    assert proc.returncode == 0


def test_waiting_for_absent_subscribers_fails(domain, bag):
    _, procs = domain
    proc = replay(procs, bag, '--wait-for-subscribers', '1', '--wait-timeout', '0.2')
    assert proc.wait(timeout=30) == 1
    assert 'fewer than 1 subscribers' in proc.stdout.read().decode()


def test_command_line_errors(bag, capsys, tmp_path):
    with pytest.raises(SystemExit) as exit_info:
        run_replay(['--help'])
    assert exit_info.value.code == 0 and '--wait-for-subscribers' in capsys.readouterr().out
    assert run_replay([str(tmp_path / 'missing')]) == 2
    assert run_replay([str(bag), '--topics', '/nope']) == 2
    assert "'/nope'" in capsys.readouterr().err
    assert run_replay([str(bag), '--rate', '0']) == 2
    with pytest.raises(ParameterError, match='old:=new'):
        parse_remaps(['/a=/b'])
    assert parse_remaps(['/a:=/b', 'c:=/d']) == {'/a': '/b', 'c': '/d'}


def test_ros_arguments_are_split_off_and_bare_remaps_kept():
    user, ros = split_ros_args(['prog', 'bag', '--remap', '/a:=/b', '--ros-args', '-r',
                                '__ns:=/x', '--', '--loop'])
    assert user == ['prog', 'bag', '--remap', '/a:=/b', '--loop']
    assert ros == ['--ros-args', '-r', '__ns:=/x']


def test_schedule_scales_log_time_by_rate():
    assert wall_offset_s(3_500_000_000, 1_000_000_000, 2.0) == pytest.approx(1.25)
    assert wall_offset_s(1_000_000_000, 1_000_000_000, 0.5) == 0.0


def test_recorded_qos_maps_to_a_publisher_qos():
    qos = to_rclpy(SENSOR_DATA)  # as discovery reports it: history unknown, depth 0
    assert (qos.history, qos.depth, qos.reliability, qos.durability) == (
        HistoryPolicy.KEEP_LAST, 10, ReliabilityPolicy.BEST_EFFORT, DurabilityPolicy.VOLATILE)
    qos = to_rclpy(QosProfile(depth=3, durability='transient_local',
                              deadline={'sec': 1, 'nsec': 5}))
    assert qos.depth == 3 and qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert qos.deadline.nanoseconds == 1_000_000_005
    assert replay_qos([RELIABLE, RELIABLE]) == (to_rclpy(RELIABLE), None)
    merged, warning = replay_qos([SENSOR_DATA, QosProfile(durability='transient_local')])
    assert merged.reliability == ReliabilityPolicy.RELIABLE
    assert merged.durability == DurabilityPolicy.TRANSIENT_LOCAL and '2 different' in warning
    assert replay_qos([])[0].reliability == ReliabilityPolicy.RELIABLE


def test_reliable_volatile_publishers_keep_a_burst(bag):
    """A reliable keep-last-10 writer overwrites messages not yet acknowledged when a burst
    (wrenches held back, then sent at once) outruns the subscriber: CI lost 15 of 500 that
    way. The replay's reliable, volatile publishers keep ``--min-depth`` (default 1000)."""
    reader = BagReader(bag)
    topics, _ = publisher_qos(reader, {t: t for t in TYPES})
    assert topics['/joint_states'][1].depth == MIN_DEPTH == 1000  # recorded RELIABLE, 10
    assert topics['/seat/wrench'][1].reliability == ReliabilityPolicy.RELIABLE
    assert topics['/handle/wrench'][1].depth == 10  # best effort: no retransmission history
    assert publisher_qos(reader, {'/seat/wrench': '/s'}, 5)[0]['/s'][1].depth == 10
    assert run_replay([str(bag), '--min-depth', '0']) == 2


def test_clock_waits_for_a_subscriber_of_its_own(domain):
    """A ``use_sim_time`` node takes nothing before its first /clock: data that reaches it
    first waits in its queue, and a slow /clock discovery overflowed it (CI: 86 of 7614
    inputs lost). So ``--wait-for-subscribers`` waits for a /clock subscriber too."""
    ctx, _ = domain
    player = BagPlayer({'/joint_states': ('sensor_msgs/msg/JointState', RELIABLE_QOS)},
                       clock=True, context=ctx)
    probe = Probe(ctx, {'/joint_states': (JointState, RELIABLE_QOS, True)})
    assert player.wait_for_subscribers(0, 0.0) == []
    spin_until(probe.ex, lambda: player.topic_publishers['/joint_states']
               .get_subscription_count() == 1, 'the data subscriber')
    assert player.wait_for_subscribers(1, 0.2) == ['/clock']
    probe.node.create_subscription(Clock, '/clock', lambda _: None, RELIABLE_QOS)
    assert player.wait_for_subscribers(1, 30.0) == []
    probe.ex.shutdown()
    probe.node.destroy_node()
    player.destroy_node()
