"""ergorow_node with real rclpy: in-process against the bare Pipeline, and across processes.

In-process tests run the node and a probe node on one executor of their own context with
discovery OFF. Across processes, a replay subprocess feeds a node subprocess while this
process listens (discovery LOCALHOST, one ROS_DOMAIN_ID per test run). Every wait is on a
condition (matched counts, received counts) with a monotonic deadline, never a fixed sleep.
"""

from collections import defaultdict
from pathlib import Path
import signal
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
import numpy as np
import pyarrow as pa
import pytest
import rclpy
from rclpy.exceptions import InvalidParameterValueException, ParameterUninitializedException
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rerun.chunk import RrdReader
from rosbags.highlevel import AnyReader
from sensor_msgs.msg import JointState
import yaml

from ergorow_ros.bag import BagReader, recover_bag
from ergorow_ros.errors import ParameterError
from ergorow_ros.model.dynamics import TORQUE_NAMES
from ergorow_ros.msgs import convert
from ergorow_ros.msgs.outputs import MOMENT_NAMES, published_rows
from ergorow_ros.offline.process import process_bag
from ergorow_ros.ros.node import ErgorowNode, build_nodes, run_node
from ergorow_ros.ros.parameters import SPEC_BY_NAME, SPECS, settings_from_values, validate
from ergorow_ros.stream.stroke_tracker import StrokeTracker
from ergorow_ros.topics import GENERALIZED_NAMES

sys.path.insert(0, str(Path(__file__).parent))
from ros_helpers import (
    BIN,
    TOPIC,
    Event,
    events_from_bag,
    offline,
    scenario_events,
    spin_until,
    start,
    stop,
    write_input_bag,
)
from tolerances import results_atols

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[1]
PARAMS_FILE = ROOT / 'config' / 'ergorow_node.yaml'
RELIABLE_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
OUTPUTS = ('joint_torques', 'joint_moments', 'kinematics/filtered')
ERROR_TEXT = 'CdrError: JointState'
BASE = {'qos.reliable_inputs': True, 'qos.depth': 1000, 'qos.output_depth': 1000,
        'input.handle_height_m': 0.17}


def stamp_ns(msg):
    return convert.stamp_to_ns(msg.header.stamp)


class Harness:
    """The node under test and a probe that publishes inputs and collects outputs."""

    def __init__(self, ctx, overrides, namespace=None):
        self.node = ErgorowNode(context=ctx, namespace=namespace, parameter_overrides=[
            Parameter(k, value=v) for k, v in {**BASE, **overrides}.items()])
        self.probe = rclpy.create_node('probe', context=ctx, namespace=namespace)
        types = {'joint_states': JointState, 'handle': WrenchStamped, 'seat': WrenchStamped,
                 'stretcher': WrenchStamped}
        self.pubs = {s: self.probe.create_publisher(types[s], TOPIC[s], RELIABLE_QOS)
                     for s in types}
        self.got = defaultdict(list)
        self.subs = [self.probe.create_subscription(JointState, t, self.got[t].append,
                                                    RELIABLE_QOS) for t in OUTPUTS]
        self.subs += [self.probe.create_subscription(
            DiagnosticArray, topic, self.got[key].append, RELIABLE_QOS)
            for topic, key in (('/diagnostics', 'diagnostics'), ('strokes', 'strokes'))]
        self.sent = dict.fromkeys(types, 0)
        self.ex = SingleThreadedExecutor(context=ctx)
        self.ex.add_node(self.node)
        self.ex.add_node(self.probe)
        self.spin_until(lambda: all(p.get_subscription_count() == 1
                                    for p in self.pubs.values())
                        and all(s.get_publisher_count() == 1 for s in self.subs), 'matching')

    def spin_until(self, done, what, timeout_s=20.0):
        deadline = time.monotonic() + timeout_s
        while not done():
            assert time.monotonic() < deadline, f'timed out waiting for {what}'
            self.ex.spin_once(timeout_sec=0.01)

    def send(self, stream, msg_or_bytes):
        """Publish one input and spin until the node took it."""
        self.send_all([(stream, msg_or_bytes)])

    def send_all(self, items, batch=200):
        """Publish (stream, message or bytes) items, ``batch`` at a time, spinning until the
        node took each batch (its steps take whatever has arrived; arrival order within a
        stream = send order)."""
        items = list(items)
        for lo in range(0, len(items), batch):
            for stream, msg in items[lo:lo + batch]:
                self.pubs[stream].publish(msg)
                self.sent[stream] += 1
            self.spin_until(lambda: all(self.node.inputs[k].received == n
                                        for k, n in self.sent.items()),
                            f'messages {lo}..{lo + batch}')

    def close(self):
        if self.ex is None:
            return
        self.ex.shutdown()
        self.node.destroy_node()
        self.probe.destroy_node()
        self.ex = None


@pytest.fixture
def harness(context):
    made = []

    def make(overrides=None, namespace=None):
        made.append(Harness(context, overrides or {}, namespace))
        return made[-1]

    yield make
    for h in made:
        h.close()


def finite_rows(res):
    return published_rows(res)


def rounding_atols(events, ref, settings):
    """Bounds for the node against the pipeline on the same samples (tolerances.py).

    The node steps on its timer (or per joint state), the reference pops once: the same
    windows, fitted in blocks of other shapes, so equal up to the estimator's rounding.
    """
    rates = [1e9 / np.median(np.diff([e.stamp_ns for e in events if e.stream == stream]))
             for stream in ('joint_states', 'handle', 'seat')]
    return results_atols(ref, settings.pipeline.filt, settings.params, *rates)


@pytest.mark.parametrize(('period_s', 'strokes'), [(0.02, 3), (0.0, 1)])
def test_torques_equal_the_pipeline_on_the_same_samples(harness, period_s, strokes):
    h = harness({'output.period_s': period_s})
    events = scenario_events(strokes=strokes)
    h.send_all((e.stream, e.message()) for e in events)
    if period_s == 0:  # steps only on joint states: forces after the last one wait
        events = events[:max(k for k, e in enumerate(events) if e.stream == 'joint_states') + 1]
    ref = offline(events, h.node.settings.pipeline, h.node.settings.params)
    ok = finite_rows(ref)
    assert ok.sum() > 150  # most of the 2.3 s stroke at 100 Hz
    h.spin_until(lambda: [len(h.got[t]) for t in OUTPUTS] == [ok.sum(), ok.sum(), len(ref)],
                 'every output')
    torques = h.got['joint_torques']
    assert all(tuple(m.name) == TORQUE_NAMES for m in torques)
    stamps = np.array([stamp_ns(m) for m in torques])
    kin_stamps = [e.stamp_ns for e in events if e.stream == 'joint_states']
    assert np.isin(stamps, kin_stamps).all()
    np.testing.assert_array_equal(stamps, ref.stamp_ns[ok])
    atol = rounding_atols(events, ref, h.node.settings)
    np.testing.assert_allclose([m.effort for m in torques], ref.torques[ok], rtol=0,
                               atol=atol['torques'])
    moments = h.got['joint_moments']
    assert tuple(moments[0].name) == MOMENT_NAMES
    np.testing.assert_allclose([m.effort for m in moments],
                               ref.moments[ok].reshape(-1, len(MOMENT_NAMES)), rtol=0,
                               atol=atol['moments'])
    kin = h.got['kinematics/filtered']
    assert tuple(kin[0].name) == GENERALIZED_NAMES and len(kin) == len(ref)
    np.testing.assert_allclose([m.position for m in kin], ref.q, rtol=0, atol=atol['q'])
    np.testing.assert_allclose([m.effort for m in kin], ref.qdd, rtol=0, atol=atol['qdd'])
    summaries = StrokeTracker(h.node.settings.params).push(ref).summaries
    assert len(summaries) == max(strokes - 2, 0)  # complete once the next one has begun
    h.spin_until(lambda: len(h.got['strokes']) == len(summaries), 'stroke summaries')
    for msg, want in zip(h.got['strokes'], summaries):
        assert stamp_ns(msg) == want.catch_ns
        values = diag_values(msg.status[0])
        assert int(values['index']) == want.index
        assert float(values['work_j']) == pytest.approx(want.work_j, rel=1e-9)


def test_torques_follow_the_handle_height_parameter(harness):
    """Without a measured height, raising input.handle_height_m by dh raises the handle
    force's moment about the ankle by dh |F7y| (Q_ext row 7, carried into T4 by A^-1)."""
    events = scenario_events(duration_s=1.0)
    peaks = {}
    for height in (0.17, 0.30):
        h = harness({'input.handle_height_m': height})
        settings = h.node.settings
        n_rows = finite_rows(offline(events, settings.pipeline, settings.params)).sum()
        h.send_all((e.stream, e.message()) for e in events)
        h.spin_until(lambda h=h, n=n_rows: len(h.got['joint_torques']) == n, 'torques')
        peaks[height] = max(abs(m.effort[3]) for m in h.got['joint_torques'])
        h.close()
    fy = max(abs(e.values[1]) for e in events if e.stream == 'handle')
    assert peaks[0.30] - peaks[0.17] == pytest.approx(0.13 * fy, rel=0.15)


def diag_values(status):
    return {kv.key: kv.value for kv in status.values}


def test_bad_messages_are_counted_and_valid_data_still_flows(harness):
    h = harness({'diagnostics.period_s': 0.1})
    events = scenario_events(duration_s=1.2)
    joints = [k for k, e in enumerate(events) if e.stream == 'joint_states']
    j, names = events[joints[40]], events[joints[40]].names_or_frame
    bad = {  # inserted after the 40th joint state
        'unknown_names': Event('joint_states', j.stamp_ns + 1, ('a', 'b'), np.zeros(2)),
        'length_mismatch': Event('joint_states', j.stamp_ns + 2, names, j.values[:-1]),
        'nonfinite': Event('joint_states', j.stamp_ns + 3, names, j.values * np.nan),
        'backwards_stamp': Event('joint_states', j.stamp_ns - 5_000_000, names, j.values),
        'zero_stamp': Event('joint_states', 0, names, j.values),
        'wrong_frame': Event('handle', j.stamp_ns + 4, 'world', np.array([0, -500.0, 0])),
        'zero_stamp_seat': Event('seat', 0, 'ergometer', np.array([0, 0, 400.0])),
    }
    sequence = events[:joints[40] + 1] + list(bad.values()) + events[joints[40] + 1:]
    items = []
    for e in sequence:
        items.append((e.stream, e.message()))
        if e is bad['zero_stamp_seat']:
            items.append(('joint_states', b'\x00\x01\x00\x00\x07'))  # not a JointState
    h.send_all(items)
    ref = offline(sequence, h.node.settings.pipeline, h.node.settings.params)
    h.spin_until(lambda: len(h.got['joint_torques']) == finite_rows(ref).sum(), 'torques')
    np.testing.assert_allclose([m.effort for m in h.got['joint_torques']],
                               ref.torques[finite_rows(ref)], rtol=0,
                               atol=rounding_atols(sequence, ref, h.node.settings)['torques'])
    expected = {'joint_states': {'rejected.unknown_names': 1, 'rejected.length_mismatch': 1,
                                 'rejected.nonfinite': 1, 'rejected.backwards_stamp': 1,
                                 'rejected.zero_stamp': 1, 'rejected.callback_error': 1,
                                 'rejected': 6},
                'handle': {'rejected.wrong_frame': 1, 'rejected': 1},
                'seat': {'rejected.zero_stamp': 1, 'rejected': 1}}
    prefix = h.node.get_fully_qualified_name()

    def final_counts():
        if not h.got['diagnostics']:
            return None
        status = {s.name: diag_values(s) for s in h.got['diagnostics'][-1].status}
        return {stream: {k: int(status[f'{prefix}: {stream}'][k]) for k in keys}
                for stream, keys in expected.items()}

    h.spin_until(lambda: final_counts() == expected, 'diagnostics with every rejection')
    last = {s.name: s for s in h.got['diagnostics'][-1].status}
    assert diag_values(last[f'{prefix}: joint_states'])['last_error'].startswith(ERROR_TEXT)
    warned = [s for d in h.got['diagnostics'] for s in d.status
              if s.name == f'{prefix}: joint_states' and s.level == DiagnosticStatus.WARN]
    assert warned and any('backwards_stamp: 1' in s.message for s in warned)
    nodes = [s for d in h.got['diagnostics'] for s in d.status if s.name == prefix]
    assert any(s.level == DiagnosticStatus.WARN for s in nodes)

    def node_status():
        return next(s for s in h.got['diagnostics'][-1].status if s.name == prefix)

    h.spin_until(lambda: node_status().level == DiagnosticStatus.ERROR, 'inputs stopped')
    assert 'joint_states: no message for' in node_status().message
    assert diag_values(node_status())['outputs'] == str(len(ref))


def test_namespace_topics_and_recording(harness, tmp_path):
    h = harness({'record.path': str(tmp_path / 'bag')}, namespace='/erg1')
    assert {s.topic_name for s in h.node.subscriptions} == {
        '/erg1/joint_states', '/erg1/handle/wrench', '/erg1/seat/wrench',
        '/erg1/stretcher/wrench'}
    assert h.node.count_subscribers('/erg1/joint_torques') == 1
    assert h.node.count_publishers('/joint_states') == 0
    events = scenario_events(duration_s=0.5)
    wrench = np.array([1.0, 300.0, -50.0, 0.0, 2.0, 0.0])  # optional stretcher input
    events += [Event('stretcher', e.stamp_ns + 1, 'ergometer', wrench) for e in events
               if e.stream == 'handle']
    events.sort(key=lambda e: e.stamp_ns)
    h.send_all((e.stream, e.message()) for e in events)
    ref = offline(events, h.node.settings.pipeline, h.node.settings.params)
    assert ref.stretcher_residual.shape == (len(ref), 6)
    n_out = len(ref)
    h.spin_until(lambda: len(h.got['kinematics/filtered']) == n_out, 'outputs under /erg1')
    n_stretcher = sum(e.stream == 'stretcher' for e in events)
    # the last stretcher samples may still wait in the node's queue for its next step
    h.spin_until(lambda: h.node.pipeline.diagnostics().get('stretcher', {}).get('accepted')
                 == n_stretcher, 'every stretcher sample accepted')
    h.close()  # closes the bag
    reader = BagReader(tmp_path / 'bag')
    assert not reader.problems
    counts = {name: t.message_count for name, t in reader.topics.items()}
    assert counts['/erg1/joint_states'] == sum(e.stream == 'joint_states' for e in events)
    assert counts['/erg1/handle/wrench'] == sum(e.stream == 'handle' for e in events)
    assert counts['/erg1/stretcher/wrench'] == sum(e.stream == 'stretcher' for e in events)
    assert counts['/erg1/kinematics/filtered'] == n_out
    assert counts['/erg1/joint_torques'] == finite_rows(ref).sum() == len(h.got['joint_torques'])
    # rower/markers: one pose per 1/30 s bin of sensor time, the first row of each bin
    # drawn when its q is finite (Foxglove and RViz read it; read back with rosbags)
    bins = ref.stamp_ns // round(1e9 / 30.0)
    first = np.r_[True, bins[1:] != bins[:-1]] & np.isfinite(ref.q).all(axis=1)
    assert counts['/erg1/rower/markers'] == first.sum() > 0
    with AnyReader([tmp_path / 'bag']) as bag:
        conns = [c for c in bag.connections if c.topic == '/erg1/rower/markers']
        arrays = [bag.deserialize(raw, c.msgtype) for c, _, raw in bag.messages(conns)]
    assert {m.header.frame_id for a in arrays for m in a.markers} == {'ergometer'}
    sent = [e for e in events if e.stream == 'joint_states']
    recorded = events_from_bag(tmp_path / 'bag', namespace='/erg1')
    recorded = [e for e in recorded if e.stream == 'joint_states']
    assert [e.stamp_ns for e in recorded] == [e.stamp_ns for e in sent]
    np.testing.assert_array_equal([e.values for e in recorded], [e.values for e in sent])


def test_rerun_file_sink_gets_the_torques_at_their_stamps(harness, tmp_path):
    h = harness({'rerun.mode': 'file', 'rerun.path': str(tmp_path)})
    events = scenario_events(duration_s=0.5)
    h.send_all((e.stream, e.message()) for e in events)
    ref = offline(events, h.node.settings.pipeline, h.node.settings.params)
    h.spin_until(lambda: len(h.got['kinematics/filtered']) == len(ref), 'outputs')
    h.close()  # flushes and closes the .rrd
    (rrd,) = tmp_path.glob('ergorow_*.rrd')
    stamps = set()
    for chunk in RrdReader(rrd).stream():
        if chunk.entity_path.startswith('/torques/paper') and not chunk.is_static:
            column = chunk.to_record_batch().column('ros_time')
            stamps.update(column.cast(pa.int64()).to_pylist())
    assert stamps == set(ref.stamp_ns[finite_rows(ref)].tolist())


def split_events(events, at_s):
    """The events before and after ``at_s`` of stamp time from the first one."""
    cut = events[0].stamp_ns + round(at_s * 1e9)
    return [e for e in events if e.stamp_ns < cut], [e for e in events if e.stamp_ns >= cut]


def send_over(h, events, seconds, pieces=8):
    """Send ``events`` in ``pieces`` batches spread over ``seconds`` of wall time."""
    start = time.monotonic()
    for k, part in enumerate(np.array_split(np.arange(len(events)), pieces)):
        h.send_all((events[i].stream, events[i].message()) for i in part)
        until = start + seconds * (k + 1) / pieces
        h.spin_until(lambda until=until: time.monotonic() >= until, 'the wall clock')


def status_values(h, stream):
    name = f'{h.node.get_fully_qualified_name()}: {stream}'
    return [(s.level, s.message, diag_values(s)) for d in h.got['diagnostics']
            for s in d.status if s.name == name]


def test_forces_held_back_then_sent_in_a_burst_lose_no_row(harness):
    """Issue 13 item 3: every wrench arrives, 1 s late and then at 10x: rows wait for
    them (stalls are judged on arrivals, sync.stall_timeout_s = 2 s); none goes out NaN."""
    h = harness({'diagnostics.period_s': 0.1})
    events = scenario_events(duration_s=2.5)
    early, late = split_events(events, 0.8)
    h.send_all((e.stream, e.message()) for e in early)
    joints = [e for e in late if e.stream == 'joint_states']
    send_over(h, joints, 1.0)  # 1.7 s of joint states in 1 s; the wrenches held back
    assert h.node.pipeline.diagnostics()['joint_states']['waiting_rows'] > 50
    h.send_all((e.stream, e.message()) for e in late if e.stream != 'joint_states')
    ref = offline(events, h.node.settings.pipeline, h.node.settings.params)
    h.spin_until(lambda: len(h.got['kinematics/filtered']) == len(ref), 'every row')
    assert finite_rows(ref).all()
    h.spin_until(lambda: len(h.got['joint_torques']) == len(ref), 'every torque row')
    np.testing.assert_array_equal([stamp_ns(m) for m in h.got['joint_torques']], ref.stamp_ns)
    np.testing.assert_allclose([m.effort for m in h.got['joint_torques']], ref.torques,
                               rtol=0, atol=rounding_atols(events, ref, h.node.settings)['torques'])
    diag = h.node.pipeline.diagnostics()
    assert diag['handle']['stalled_outputs'] == diag['seat']['stalled_outputs'] == 0
    waits = [v for _, _, v in status_values(h, 'joint_states')]
    assert max(float(v['waited_s']) for v in waits) > 0.5  # the rows did wait


def test_a_stopped_force_stream_releases_its_rows_stalled_after_the_bound(harness, tmp_path):
    """The seat stops sending at 1 s for 0.8 s of wall time (bound 0.3 s), then resumes: the
    rows in between go out without the seat force (T1..T3 NaN), said in /diagnostics; and
    ``ergorow process`` on the node's bag, its log times as arrivals, gives the same rows."""
    h = harness({'sync.stall_timeout_s': 0.3, 'diagnostics.period_s': 0.1,
                 'record.path': str(tmp_path / 'bag')})
    events = scenario_events(duration_s=3.0)
    before, after = split_events(events, 1.0)
    gap, resumed = split_events(after, 0.6)
    gap = [e for e in gap if e.stream != 'seat']
    h.send_all((e.stream, e.message()) for e in before)
    send_over(h, gap, 0.8)
    h.send_all((e.stream, e.message()) for e in resumed)
    h.spin_until(lambda: h.node.pipeline.diagnostics()['joint_states']['waiting_rows'] == 0
                 and not len(h.node._queue), 'the last rows')
    n_rows = int(h.node.outputs.rows)
    h.spin_until(lambda: len(h.got['kinematics/filtered']) == n_rows, 'every row published')
    torques = np.array([m.effort for m in h.got['joint_torques']])
    stamps = np.array([stamp_ns(m) for m in h.got['joint_torques']])
    no_seat = np.isnan(torques[:, :3]).all(axis=1)
    assert no_seat.sum() > 40 and np.isfinite(torques[:, 3:]).all()
    diag = h.node.pipeline.diagnostics()['seat']
    assert diag['stalled.no_arrival'] > 20 and diag['stalled.buffer_bound'] == 0
    assert diag['stalled_outputs'] == diag['stalled.no_arrival']
    h.spin_until(lambda: any(level == DiagnosticStatus.ERROR and 'stalled' in text
                             for level, text, _ in status_values(h, 'seat')), 'the stall said')
    h.close()
    out = process_bag(tmp_path / 'bag', tmp_path / 'processed', config=h.node.settings.pipeline,
                      params=h.node.settings.params, rerun=False, progress=False)
    res = out.results
    mine = np.isin(res.stamp_ns, stamps)
    assert mine.sum() == len(stamps)  # the node's rows, then the flushed tail
    np.testing.assert_array_equal(res.stamp_ns[:len(h.got['kinematics/filtered'])],
                                  [stamp_ns(m) for m in h.got['kinematics/filtered']])
    np.testing.assert_array_equal(np.isnan(res.torques[mine]), np.isnan(torques))
    atol = results_atols(res, h.node.settings.pipeline.filt, h.node.settings.params,
                         100.0, 500.0, 500.0)['torques']
    np.testing.assert_allclose(res.torques[mine], torques, rtol=0, atol=atol)
    assert out.diagnostics['seat']['stalled.no_arrival'] == diag['stalled.no_arrival']


def test_several_ergometers_in_one_process_share_one_executor(context):
    nodes = build_nodes(['erg1', 'erg2'], context=context, parameter_overrides=[
        Parameter(k, value=v) for k, v in BASE.items()])
    probe = rclpy.create_node('probe', context=context)
    try:
        assert [n.get_fully_qualified_name() for n in nodes] == ['/erg1/ergorow',
                                                                '/erg2/ergorow']
        assert len(list(nodes[0].timers)) == 2 and len(list(nodes[1].timers)) == 1  # 1 step
        ex = SingleThreadedExecutor(context=context)
        for node in (*nodes, probe):
            ex.add_node(node)
        types = {'joint_states': JointState, 'handle': WrenchStamped, 'seat': WrenchStamped}
        pubs = {(ns, k): probe.create_publisher(t, f'/{ns}/{TOPIC[k]}', RELIABLE_QOS)
                for ns in ('erg1', 'erg2') for k, t in types.items()}
        got = {ns: [] for ns in ('erg1', 'erg2')}
        subs = [probe.create_subscription(JointState, f'/{ns}/joint_torques', got[ns].append,
                                          RELIABLE_QOS) for ns in got]
        spin_until(ex, lambda: all(p.get_subscription_count() == 1 for p in pubs.values())
                   and all(s.get_publisher_count() == 1 for s in subs), 'matching')
        events = {'erg1': scenario_events(duration_s=1.0, seed=1),
                  'erg2': scenario_events(duration_s=1.0, seed=2)}
        for lo in range(0, len(events['erg1']), 200):
            for ns, evs in events.items():
                for e in evs[lo:lo + 200]:
                    pubs[(ns, e.stream)].publish(e.message())
            spin_until(ex, lambda lo=lo: all(
                n.inputs['joint_states'].received + n.inputs['handle'].received
                + n.inputs['seat'].received >= min(lo + 200, len(events['erg1']))
                for n in nodes), 'taken')
        for node, (ns, evs) in zip(nodes, events.items(), strict=True):
            ref = offline(evs, node.settings.pipeline, node.settings.params)
            ok = finite_rows(ref)
            n_ok = int(ok.sum())
            spin_until(ex, lambda ns=ns, n=n_ok: len(got[ns]) == n, f'{ns} torques')
            np.testing.assert_allclose([m.effort for m in got[ns]], ref.torques[ok], rtol=0,
                                       atol=rounding_atols(evs, ref, node.settings)['torques'])
        ex.shutdown()
    finally:
        for node in nodes:
            node.destroy_node()
        probe.destroy_node()


def test_a_step_that_finds_a_queue_half_full_says_falling_behind_before_any_loss(harness):
    h = harness({'qos.depth': 40, 'diagnostics.period_s': 0.1})
    events = [e for e in scenario_events(duration_s=0.5) if e.stream == 'handle']
    for e in events[:30]:  # more than half the depth arrives between two steps
        h.pubs['handle'].publish(e.message())
    h.spin_until(lambda: h.node.inputs['handle'].received == 30, 'the burst taken')
    prefix = h.node.get_fully_qualified_name()

    def node_status():
        return [s for d in h.got['diagnostics'] for s in d.status if s.name == prefix]

    h.spin_until(lambda: any('falling behind' in s.message for s in node_status()),
                 'falling behind said')
    said = next(s for s in node_status() if 'falling behind' in s.message)
    assert said.level >= DiagnosticStatus.WARN and 'handle: 30 of qos.depth 40' in said.message
    assert int(diag_values(said)['backlog.handle']) == 30
    assert h.node.inputs['handle'].lost == 0


def test_parameters_refuse_with_reasons(harness):
    h = harness()
    node = h.node
    result = node.set_parameters([Parameter('diagnostics.period_s', value=100.0)])[0]
    assert not result.successful
    assert 'diagnostics.period_s' in result.reason and '100' in result.reason
    result = node.set_parameters([Parameter('estimator.window_s', value=0.2)])[0]
    assert not result.successful and 'read-only' in result.reason
    assert node.set_parameters([Parameter('diagnostics.period_s', value=0.5)])[0].successful
    assert node._diagnostics_timer.timer_period_ns == 500_000_000
    reason = validate([Parameter('rerun.mode', value='web')]).reason
    assert 'rerun.mode' in reason and "'web'" in reason
    reason = validate([Parameter('input.name_map', value=['enc3 lumbosacral'])]).reason
    assert 'input.name_map' in reason and 'enc3 lumbosacral' in reason
    assert validate([Parameter('input.name_map', value=['enc3:lumbosacral'])]).successful
    reason = validate([Parameter('record.max_bag_size', value=100)]).reason
    assert 'record.max_bag_size' in reason and '100' in reason
    assert not validate([Parameter('model.formulations', value=['newton_euler'])]).successful


def test_bad_overrides_stop_the_node_naming_the_value(context):
    with pytest.raises(InvalidParameterValueException, match='4d'):
        ErgorowNode(context=context, parameter_overrides=[
            Parameter('model.representation', value='4d')])
    with pytest.raises(ParameterError, match='lag_s'):
        ErgorowNode(context=context, parameter_overrides=[
            Parameter('estimator.window_s', value=0.1), Parameter('estimator.lag_s', value=0.2)])
    with pytest.raises(ParameterError, match='lag_s'):
        settings_from_values({'estimator.window_s': 0.1, 'estimator.lag_s': 0.2})


def flatten(tree, prefix=''):
    out = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out.update(flatten(value, f'{prefix}{key}.'))
        else:
            out[f'{prefix}{key}'] = value
    return out


def test_params_file_loads_every_parameter(monkeypatch):
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'OFF')
    declared = flatten(yaml.safe_load(PARAMS_FILE.read_text())['ergorow']['ros__parameters'])
    assert set(declared) == {s.name for s in SPECS}
    for name, value in declared.items():  # the file states the defaults
        default = SPEC_BY_NAME[name].default
        assert value == (list(default) if isinstance(default, tuple) else default), name
    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=['test', '--ros-args', '--params-file', str(PARAMS_FILE),
                                  '-p', 'estimator.lag_s:=0.05',
                                  '-p', 'input.name_map:=["enc3:lumbosacral"]'])
    try:
        node = ErgorowNode(context=ctx)
        overridden = {'estimator.lag_s': 0.05, 'input.name_map': ['enc3:lumbosacral']}
        for name, value in declared.items():
            if value == [] and name not in overridden:  # an empty array is unset in rclpy
                with pytest.raises(ParameterUninitializedException):
                    node.get_parameter(name)
                continue
            assert node.get_parameter(name).value == overridden.get(name, value), name
        assert node.settings.pipeline.filt.lag_s == 0.05
        assert node.settings.pipeline.inputs.name_map == {'enc3': 'lumbosacral'}
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def test_an_empty_name_map_is_unset_and_means_no_mapping(harness):
    node = harness().node
    with pytest.raises(ParameterUninitializedException):
        node.get_parameter('input.name_map')
    assert node.settings.pipeline.inputs.name_map == {}


def test_help_and_docs_list_every_parameter(capsys):
    with pytest.raises(SystemExit) as exit_info:
        run_node(['--help'])
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    docs = (ROOT / 'docs' / 'node.md').read_text()
    assert all(s.name in out and f'`{s.name}`' in docs for s in SPECS)


# ---------------------------------------------------------------- across processes

def start_node(procs, name, bag, *extra):
    return start(procs, [str(BIN / 'ergorow_node'), '--ros-args', '-r', f'__node:={name}',
                         '-p', 'qos.reliable_inputs:=true', '-p', 'qos.depth:=1000',
                         '-p', 'qos.output_depth:=1000',
                         '-p', f'record.path:={bag}', *extra])


def start_replay(procs, bag, *extra):
    return start(procs, [sys.executable, '-m', 'ergorow_ros.ros.replay', str(bag), *extra])


class Listener:
    """This process's subscriber: joint_torques (and joint_states if asked), reliable."""

    def __init__(self, ctx, joint_states=False):
        self.node = rclpy.create_node('listener', context=ctx)
        self.torques, self.joints = [], []
        self.torque_sub = self.node.create_subscription(
            JointState, '/joint_torques', self.torques.append, RELIABLE_QOS)
        if joint_states:
            self.node.create_subscription(JointState, '/joint_states', self.joints.append,
                                          RELIABLE_QOS)
        self.ex = SingleThreadedExecutor(context=ctx)
        self.ex.add_node(self.node)

    def spin_until(self, done, what, timeout_s=30.0, procs=()):
        spin_until(self.ex, done, what, timeout_s, procs)


def test_replay_node_and_listener_in_three_processes(domain, tmp_path):
    ctx, procs = domain
    events = scenario_events(strokes=1)
    write_input_bag(tmp_path / 'input', events)
    node = start_node(procs, 'ergorow', tmp_path / 'out')
    listener = Listener(ctx)
    listener.spin_until(lambda: listener.torque_sub.get_publisher_count() == 1, 'node up',
                        procs=procs)
    replay = start_replay(procs, tmp_path / 'input', '--wait-for-subscribers', '1')
    ref = offline(events, settings_from_values({}).pipeline)
    n_ref = int(finite_rows(ref).sum())
    listener.spin_until(lambda: len(listener.torques) == n_ref,
                        lambda: f'every torque row ({len(listener.torques)} of {n_ref})', 60.0)
    assert replay.wait(timeout=30) == 0
    log = stop(node, signal.SIGINT)
    assert node.returncode == 0, log
    reader = BagReader(tmp_path / 'out')
    assert not reader.problems and (tmp_path / 'out' / 'metadata.yaml').is_file()
    with AnyReader([tmp_path / 'out']) as bag:
        counts = {c.topic: c.msgcount for c in bag.connections}
        for conn, _, raw in bag.messages([c for c in bag.connections
                                          if c.topic == '/joint_torques']):
            assert tuple(bag.deserialize(raw, conn.msgtype).name) == TORQUE_NAMES
    assert counts['/joint_torques'] == n_ref
    assert counts['/joint_states'] == sum(e.stream == 'joint_states' for e in events)
    assert counts['/handle/wrench'] == sum(e.stream == 'handle' for e in events)
    recorded = events_from_bag(tmp_path / 'out')
    assert sorted(e.stamp_ns for e in recorded) == sorted(e.stamp_ns for e in events)
    node_ref = offline(recorded, settings_from_values({}).pipeline)
    ok = finite_rows(node_ref)
    stamps = np.array([stamp_ns(m) for m in listener.torques])
    np.testing.assert_array_equal(stamps, node_ref.stamp_ns[ok])
    # Same samples in the node's arrival order (its bag) or in the input bag's order: equal
    # to the estimator's rounding; the order across streams does not matter.
    for reference in (node_ref, ref):
        atol = rounding_atols(recorded, reference, settings_from_values({}))['torques']
        np.testing.assert_allclose([m.effort for m in listener.torques],
                                   reference.torques[finite_rows(reference)], rtol=0,
                                   atol=atol)


def test_replay_with_clock_into_a_sim_time_node(domain, tmp_path):
    """Issue 15 item 6: ``replay --clock --rate 2`` into ``use_sim_time:=true``. The delay is
    measured on the node clock (the bag's time here), every input is taken and recorded at
    a simulated log time, and every row comes out. Before: ``delay_s`` compared old stamps
    with the wall clock (3.2e7 s), and the step timer ran on simulated time. Item 7 on the
    way: a misspelled ``-p`` is named with the nearest parameter, each stroke gets a log
    line and the shutdown a summary."""
    ctx, procs = domain
    events = scenario_events(strokes=3)
    write_input_bag(tmp_path / 'input', events)
    node = start_node(procs, 'ergorow', tmp_path / 'out', '-p', 'use_sim_time:=true',
                      '-p', 'diagnostics.period_s:=0.25', '-p', 'subject.mas_kg:=80.0')
    listener = Listener(ctx)
    listener.spin_until(lambda: listener.torque_sub.get_publisher_count() == 1, 'node up',
                        procs=procs)
    replay = start_replay(procs, tmp_path / 'input', '--clock', '100', '--rate', '2',
                          '--wait-for-subscribers', '1')
    n_ref = int(finite_rows(offline(events, settings_from_values({}).pipeline)).sum())
    listener.spin_until(lambda: len(listener.torques) == n_ref,
                        lambda: f'every torque row ({len(listener.torques)} of {n_ref})', 60.0)
    assert replay.wait(timeout=30) == 0
    log = stop(node, signal.SIGINT)
    assert node.returncode == 0, log
    first, last = min(e.stamp_ns for e in events), max(e.stamp_ns for e in events)
    assert ("parameter 'subject.mas_kg' is not a parameter of this node (ignored); "
            "did you mean 'subject.mass_kg'?") in log
    summaries = sum(s.name == 'ergorow/stroke' for m in BagReader(tmp_path / 'out').messages(
        topics=['/strokes']) for s in convert.decode(m.data, m.msgtype).status)
    assert summaries >= 1 and log.count(']: stroke ') == summaries, log
    assert f"shutting down: {n_ref} result rows, {summaries} strokes; joint_states " \
           f"{sum(e.stream == 'joint_states' for e in events)} received, 0 rejected" in log
    assert f"bag {tmp_path / 'out'}" in log
    inputs, delays, clocks = 0, [], set()
    for msg in BagReader(tmp_path / 'out').messages():
        if msg.topic in ('/joint_states', '/handle/wrench', '/seat/wrench'):
            inputs += 1
            # taken on the simulated clock: within the bag's time (plus a /clock period
            # and a step of the player's lead), never 0 or the wall clock
            assert first - 100_000_000 <= msg.log_time_ns <= last + 100_000_000
        elif msg.topic == '/diagnostics':
            for status in convert.decode(msg.data, msg.msgtype).status:
                values = diag_values(status)
                if 'clock' in values:
                    clocks.add(values['clock'])
                    if values['delay_s'] != 'nan':
                        delays.append(float(values['delay_s']))
    assert inputs == len(events)
    assert clocks <= {'sim', 'waiting for /clock'} and 'sim' in clocks
    # the lag (60 ms), a step (20 ms) and a /clock period (10 ms) of bag time, with room
    # for scheduling on a loaded machine; the wall clock against these stamps gave 3.2e7 s
    assert delays and max(delays) < 1.0, delays


def test_one_process_hosts_two_ergometers_fed_from_other_processes(domain, tmp_path):
    """``ergorow node --ergometers erg1,erg2``: one process, one executor, two namespaced
    nodes, each fed by its own replay (remapped into its namespace) and recording its bag."""
    ctx, procs = domain
    events = scenario_events(strokes=1)
    write_input_bag(tmp_path / 'input', events)
    start(procs, [str(BIN / 'ergorow'), 'node', '--ergometers', 'erg1,erg2', '--ros-args',
                  '-p', 'qos.reliable_inputs:=true', '-p', 'qos.depth:=1000',
                  '-p', 'qos.output_depth:=1000', '-p', f'record.path:={tmp_path}'])
    node = rclpy.create_node('listener', context=ctx)
    got = {ns: [] for ns in ('erg1', 'erg2')}
    subs = [node.create_subscription(JointState, f'/{ns}/joint_torques', got[ns].append,
                                     RELIABLE_QOS) for ns in got]
    # a node publishes its first rows as soon as inputs come; that it has matched this
    # listener (not only the listener it) shows once its reliable /diagnostics arrive here
    # (endpoints of one participant are announced together)
    diagnosed = set()
    node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: diagnosed.update(
        s.name.split(':')[0] for s in m.status), RELIABLE_QOS)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    spin_until(ex, lambda: all(s.get_publisher_count() == 1 for s in subs)
               and {f'/{ns}/ergorow' for ns in got} <= diagnosed, 'nodes up', procs=procs)
    for ns in got:
        remaps = [a for t in ('joint_states', 'handle/wrench', 'seat/wrench')
                  for a in ('--remap', f'/{t}:=/{ns}/{t}')]
        start_replay(procs, tmp_path / 'input', '--wait-for-subscribers', '1', *remaps)
    ref = offline(events, settings_from_values({}).pipeline)
    n_ref = int(finite_rows(ref).sum())
    spin_until(ex, lambda: all(len(v) == n_ref for v in got.values()),
               lambda: f'every torque row ({[len(v) for v in got.values()]} of {n_ref})', 60.0)
    log = stop(procs[0], signal.SIGINT)
    assert procs[0].returncode == 0, log
    for ns in got:
        (bag,) = tmp_path.glob(f'ergorow_{ns}_*')
        counts = {n: t.message_count for n, t in BagReader(bag).topics.items()}
        assert counts[f'/{ns}/joint_torques'] == n_ref
        assert counts[f'/{ns}/joint_states'] == sum(e.stream == 'joint_states' for e in events)
    ex.shutdown()
    node.destroy_node()


def test_sigterm_keeps_a_complete_bag_and_sigkill_a_recoverable_one(domain, tmp_path):
    ctx, procs = domain
    events = scenario_events(strokes=2)
    write_input_bag(tmp_path / 'input', events)
    term = start_node(procs, 'ergorow_term', tmp_path / 'term')
    kill = start_node(procs, 'ergorow_kill', tmp_path / 'kill')
    listener = Listener(ctx, joint_states=True)
    listener.spin_until(lambda: listener.torque_sub.get_publisher_count() == 2, 'nodes up',
                        procs=procs)
    start_replay(procs, tmp_path / 'input', '--wait-for-subscribers', '2')
    t0 = events[0].stamp_ns
    listener.spin_until(lambda: listener.joints and stamp_ns(listener.joints[-1]) - t0 > 2.5e9,
                        '2.5 s of replay', 60.0, procs=procs)
    kill.send_signal(signal.SIGKILL)
    newest_sent_ns = stamp_ns(listener.joints[-1])
    log = stop(term, signal.SIGTERM)
    assert term.returncode == 0, log
    kill.wait(timeout=10)
    reader = BagReader(tmp_path / 'term')
    assert not reader.problems
    with AnyReader([tmp_path / 'term']) as bag:
        assert sum(c.msgcount for c in bag.connections if c.topic == '/joint_states') > 200
    damaged = BagReader(tmp_path / 'kill')
    assert damaged.problems  # no summary, no metadata.yaml
    report = recover_bag(tmp_path / 'kill')
    assert report.messages_salvaged > 0
    recovered = BagReader(tmp_path / 'kill')
    assert not recovered.problems
    joints = [convert.decode(m.data, m.msgtype) for m in recovered.messages(['/joint_states'])]
    newest_kept_ns = max(stamp_ns(m) for m in joints)
    # the bag is flushed every 1 s of log time; what the killed node had not yet taken
    # (its queue, up to a few hundred ms on a loaded 2-core machine) adds to the loss, so
    # 1 s of flush period plus 1 s of backlog; a bag without periodic flushes loses all
    assert newest_sent_ns - newest_kept_ns < 2.0e9
    with AnyReader([tmp_path / 'kill']) as bag:
        assert any(c.topic == '/joint_torques' and c.msgcount > 0 for c in bag.connections)


def test_process_online_reproduces_what_the_node_published(domain, tmp_path):
    """The node (adaptive estimator, a parameter file) on a replayed bag, and ``ergorow
    process --online --params-file`` on the node's own recording: the same rows.

    The node's bag holds the inputs it took, logged at the arrival time it pushed them with,
    so the offline run sees the same samples with the same arrivals; the adaptive windows
    depend on stamps only, never on the chunking (20 ms steps live, 0.5 s chunks offline).
    The values agree to the estimator's rounding (test/tolerances.py: the same fits in
    blocks of other shapes). The recording is 11.5 s, past the 8 s warm-up, so the windows
    adapt; the bandwidths are read back from the node's /diagnostics, its bag's
    custom_data and its .rrd.
    """
    import json

    from ergorow_ros.cli import main
    from ergorow_ros.stream.live_config import read_params_file

    ctx, procs = domain
    events = scenario_events(strokes=5)
    write_input_bag(tmp_path / 'input', events)
    params = tmp_path / 'params.yaml'   # not the defaults: the file must reach both runs
    params.write_text(yaml.safe_dump({'/**': {'ros__parameters': {
        'estimator': {'lag_s': 0.05, 'start_window_s': 0.2}}}}))
    rrd = tmp_path / 'node.rrd'
    node = start_node(procs, 'ergorow', tmp_path / 'out', '--params-file', str(params),
                      '-p', 'rerun.mode:=file', '-p', f'rerun.path:={rrd}')
    listener = Listener(ctx)
    listener.spin_until(lambda: listener.torque_sub.get_publisher_count() == 1, 'node up',
                        procs=procs)
    settings = settings_from_values(read_params_file(params))
    assert settings.pipeline.filt.lag_s == 0.05 and settings.pipeline.filt.adapt
    # before the replay: the listener must keep spinning while the node publishes (its
    # keep-last depth of 1000 would drop the oldest rows otherwise)
    n_ref = int(finite_rows(offline(events, settings.pipeline, settings.params)).sum())
    replay = start_replay(procs, tmp_path / 'input', '--wait-for-subscribers', '1')
    # Under load a late force stream can stall rows (judged on arrival): the node's rows
    # are then not the input bag's, but the offline run of its recording still reproduces
    # them. So wait for the replay to end and the torques to stop coming (quiet for 1 s).
    seen = [-1, time.monotonic()]

    def quiet():
        if len(listener.torques) != seen[0]:
            seen[:] = [len(listener.torques), time.monotonic()]
        return replay.poll() is not None and time.monotonic() - seen[1] > 1.0

    listener.spin_until(quiet, lambda: f'the last torque row ({len(listener.torques)})', 90.0)
    assert replay.returncode == 0
    assert len(listener.torques) > 0.95 * n_ref
    log = stop(node, signal.SIGINT)
    assert node.returncode == 0, log
    assert main(['process', str(tmp_path / 'out'), '-o', str(tmp_path / 'p'), '--online',
                 '--params-file', str(params), '-q', '--no-rerun']) == 0

    def rows(bag, topic, field):
        out = {}
        for _, msgtype, _, data in BagReader(bag).messages(topics=[topic]):
            msg = convert.decode(data, msgtype)
            out[stamp_ns(msg)] = np.array(getattr(msg, field))
        return out

    published = {stamp_ns(m): np.array(m.effort) for m in listener.torques}
    recorded = events_from_bag(tmp_path / 'out')
    atols = rounding_atols(recorded, offline(recorded, settings.pipeline, settings.params),
                           settings)
    for topic, field, key in (('/joint_torques', 'effort', 'torques'),
                              ('/kinematics/filtered', 'position', 'q'),
                              ('/kinematics/filtered', 'effort', 'qdd')):
        node_rows = rows(tmp_path / 'out', topic, field)
        offline_rows = rows(tmp_path / 'p' / 'out', topic, field)
        if topic == '/joint_torques':
            assert node_rows.keys() == published.keys()
        # the node stops before its last lag of rows; process flushes them as well
        assert set(node_rows) <= set(offline_rows) and len(node_rows) > 0.9 * len(offline_rows)
        stamps = sorted(node_rows)
        np.testing.assert_allclose([offline_rows[t] for t in stamps],
                                   [node_rows[t] for t in stamps], rtol=0, atol=atols[key],
                                   err_msg=topic)
    # the windows adapted, and the node says so: /diagnostics, custom_data, Rerun
    with AnyReader([tmp_path / 'out']) as bag:
        conns = [c for c in bag.connections if c.topic == '/diagnostics']
        states = []
        for conn, _, raw in bag.messages(conns):
            for status in bag.deserialize(raw, conn.msgtype).status:
                if status.name == '/ergorow: estimator':
                    states.append({kv.key: kv.value for kv in status.values})
    assert states and states[-1]['mode'] == 'adaptive' and states[-1]['lag_s'] == '0.05'
    assert states[0].get('state.q1', 'warmup') == 'warmup'
    assert states[-1]['state.q1'] in ('adapting', 'on_target')
    custom = yaml.safe_load((tmp_path / 'out' / 'metadata.yaml').read_text())[
        'rosbag2_bagfile_information']['custom_data']
    final = json.loads(custom['ergorow.bandwidths'])
    assert json.loads(custom['ergorow.estimator'])['start_window_s'] == 0.2
    assert any(abs(c['window_s'] - 0.2) > 0.01 for c in final.values())   # moved from 0.2
    # the last status is at most one diagnostics period (1 s) before the last row: a window
    # moves 0.25 octave (19 %) in that time at most
    assert float(states[-1]['window_s.q1']) == pytest.approx(final['q1']['window_s'],
                                                             rel=0.19)
    windows = {}
    for chunk in RrdReader(rrd).stream():
        if chunk.entity_path.startswith('/estimator/window_s/') and not chunk.is_static:
            column = chunk.to_record_batch().column('Scalars:scalars').to_pylist()
            windows.setdefault(chunk.entity_path.rsplit('/', 1)[1], []).extend(
                v[0] for v in column)
    assert set(windows) == set(final)
    assert windows['q1'][0] == pytest.approx(0.2, rel=0.07)       # the start window (grid)
    # logged once per 0.1 s of stamps: at most 0.025 octave (1.8 %) before the last row
    assert windows['q1'][-1] == pytest.approx(final['q1']['window_s'], rel=0.018)
