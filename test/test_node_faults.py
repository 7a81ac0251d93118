"""Fault injection against a real node in another process (issue 13, "Show").

One ``ergorow_node`` process; ``ergorow replay`` (a second process) publishes 4 s of
scenario A with bad messages injected among the valid ones, each fault at its own place
(a joint state apart from the others), and the wrenches of one second held back and sent
in one burst; this process publishes ``std_msgs/String`` on ``/seat/wrench`` (a wrong type
on an input topic) and listens. For each fault class the test asserts the reason in the
node's ``/diagnostics`` with its exact count; for all of them together that the node keeps
running (diagnostics after the last fault, a clean SIGINT exit) and that zero valid rows
are lost: the node's ``joint_torques`` are the rows of the offline pipeline on exactly the
valid messages, the same stamps and the same torques to the estimator's rounding (the node
fits in other blocks, test/tolerances.py). One node run holds every class, which keeps the
suite to about 15 s.
"""

from pathlib import Path
import signal
import sys

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from ergorow_ros.bag import RELIABLE
from ergorow_ros.msgs import convert
from ergorow_ros.msgs.outputs import published_rows
from ergorow_ros.msgs.recording import open_recording
from ergorow_ros.ros.parameters import settings_from_values
from ergorow_ros.topics import GENERALIZED_NAMES

sys.path.insert(0, str(Path(__file__).parent))
from ros_helpers import (
    BIN,
    TOPIC,
    localhost_domain,
    offline,
    scenario_events,
    spin_until,
    start,
    stop,
)
from tolerances import results_atols

pytestmark = [pytest.mark.ros, pytest.mark.slow]

QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
BURST = (1.5, 2.5)
"""Wrenches stamped in this window (s from the start) go out together at its end."""


def _joint_state_bytes(stamp_ns, names, values, nanosec=None):
    msg = convert.joint_state(stamp_ns, names, values)
    if nanosec is not None:
        msg.header.stamp.nanosec = nanosec
    return convert.encode(msg)


def _wrench_bytes(stamp_ns, force, frame='ergometer'):
    return convert.encode(convert.wrench(stamp_ns, np.asarray(force, float), frame_id=frame))


def fault_sequence(events):
    """(topic, bytes, log time) of the replay and the expected counts per stream and reason.

    Each fault goes in right after its own joint state (every 12th from the 30th), with
    the log time of that joint state, so it reaches the node between valid messages.
    """
    joints = [e for e in events if e.stream == 'joint_states']
    names = joints[0].names_or_frame
    knee = names.index('knee')
    q = np.radians([118.2, 73.4, 75.8, 75.8, 30.0, 0.0, 30.0, 0.0])
    q[1] = np.arcsin(0.435 / 0.4 * np.sin(q[0]))  # a plausible pose on the seat constraint

    def bent_knee(v):
        v = v.copy()
        v[knee] = 20.0  # rad
        return v

    faults = [  # (stream, reason counted, bytes of the bad message from its anchor joint state)
        ('joint_states', 'nonfinite', lambda j: _joint_state_bytes(
            j.stamp_ns + 1, names, j.values * np.nan)),
        ('joint_states', 'unknown_names', lambda j: _joint_state_bytes(
            j.stamp_ns + 1, ('hip_enc', 'chain'), np.zeros(2))),
        ('joint_states', 'length_mismatch', lambda j: _joint_state_bytes(
            j.stamp_ns + 1, names, j.values[:-1])),
        ('joint_states', 'backwards_stamp', lambda j: _joint_state_bytes(
            j.stamp_ns - 5_000_000, names, j.values)),
        ('joint_states', 'future_stamp', lambda j: _joint_state_bytes(
            j.stamp_ns + 100_000_000_000, names, j.values)),
        ('joint_states', 'invalid_stamp', lambda j: _joint_state_bytes(
            j.stamp_ns + 1, names, j.values, nanosec=1_500_000_000)),
        ('joint_states', 'angle_out_of_range', lambda j: _joint_state_bytes(
            j.stamp_ns + 1, names, bent_knee(j.values))),
        ('joint_states', 'layout_switch', lambda j: _joint_state_bytes(
            j.stamp_ns + 1, GENERALIZED_NAMES, q)),
        ('joint_states', 'callback_error', lambda j: b'\x00\x01\x00\x00\x07'),
        ('handle', 'force_out_of_range', lambda j: _wrench_bytes(j.stamp_ns + 1,
                                                                 [0.0, -1e12, 0.0])),
        ('seat', 'force_out_of_range', lambda j: _wrench_bytes(j.stamp_ns + 1,
                                                               [0.0, 0.0, -5000.0])),
        ('handle', 'wrong_frame', lambda j: _wrench_bytes(j.stamp_ns + 1, [0.0, -500.0, 0.0],
                                                          'world')),
    ]
    anchors = {joints[30 + 12 * k].stamp_ns: fault for k, fault in enumerate(faults)}
    t0 = events[0].stamp_ns
    lo, hi = (t0 + round(s * 1e9) for s in BURST)
    items, expected = [], {}
    for e in events:
        late = e.stream != 'joint_states' and lo <= e.stamp_ns < hi
        items.append(('/' + TOPIC[e.stream], e.data(), hi if late else e.stamp_ns))
        if e.stream == 'joint_states' and e.stamp_ns in anchors:
            stream, reason, make = anchors[e.stamp_ns]
            items.append(('/' + TOPIC[stream], make(e), e.stamp_ns))
            key = f'rejected.{reason}'
            expected.setdefault(stream, {})[key] = expected.get(stream, {}).get(key, 0) + 1
    items.sort(key=lambda item: item[2])  # stable: a fault stays right after its anchor
    return items, expected


def diag_values(status):
    return {kv.key: kv.value for kv in status.values}


def test_every_fault_class_is_said_and_costs_no_valid_row(monkeypatch, tmp_path):
    events = scenario_events(duration_s=4.0)
    items, expected = fault_sequence(events)
    with open_recording(tmp_path / 'faults', input_qos=dict.fromkeys(TOPIC.values(),
                                                                     (RELIABLE,))) as bag:
        for topic, data, log_ns in items:
            bag.write(topic, data, log_ns)
    settings = settings_from_values({})
    ref = offline(events, settings.pipeline, settings.params)
    n_ref = int(published_rows(ref).sum())
    with localhost_domain(monkeypatch) as (ctx, procs):
        node = start(procs, [str(BIN / 'ergorow_node'), '--ros-args',
                             '-p', 'qos.reliable_inputs:=true', '-p', 'qos.depth:=1000',
                             '-p', 'qos.output_depth:=1000', '-p', 'diagnostics.period_s:=0.2'])
        listener = rclpy.create_node('listener', context=ctx)
        torques, diagnostics = [], []
        torque_sub = listener.create_subscription(JointState, '/joint_torques', torques.append,
                                                  QOS)
        listener.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, QOS)
        wrong = listener.create_publisher(String, '/seat/wrench', QOS)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(listener)

        def status(stream):
            name = f'/ergorow: {stream}'
            found = [s for d in diagnostics[-1:] for s in d.status if s.name == name]
            return diag_values(found[0]) if found else {}

        spin_until(ex, lambda: torque_sub.get_publisher_count() == 1
                   and status('seat').get('wrong_types') == 'std_msgs/msg/String from '
                   '/listener', 'node up, the wrong type said', procs=procs)
        assert status('seat')['wrong_type_publishers'] == '1'
        assert wrong.get_subscription_count() == 0  # DDS never matches the wrong type
        replay = start(procs, [sys.executable, '-m', 'ergorow_ros.ros.replay',
                               str(tmp_path / 'faults'), '--wait-for-subscribers', '1'])
        spin_until(ex, lambda: len(torques) >= n_ref,
                   lambda: f'every valid row ({len(torques)} of {n_ref})', 60.0, procs=[node])
        assert replay.wait(timeout=30) == 0

        def counts():
            return {stream: {k: int(status(stream).get(k, 0)) for k in want}
                    for stream, want in expected.items()}

        spin_until(ex, lambda: counts() == expected,
                   lambda: f'every reason in /diagnostics ({counts()} of {expected})',
                   procs=[node])
        seen = len(diagnostics)
        spin_until(ex, lambda: len(diagnostics) > seen + 2, 'diagnostics go on', procs=[node])
        final = {s.name: diag_values(s) for s in diagnostics[-1].status}
        log = stop(node, signal.SIGINT)
        assert node.returncode == 0, log
        assert 'context is invalid' not in log  # the summary reached /rosout before shutdown
        ex.shutdown()
        listener.destroy_node()
    # zero valid rows lost: exactly the reference's rows, the same torques
    ok = published_rows(ref)
    np.testing.assert_array_equal([convert.stamp_to_ns(m.header.stamp) for m in torques],
                                  ref.stamp_ns[ok])
    atol = results_atols(ref, settings.pipeline.filt, settings.params, 100.0, 500.0,
                         500.0)['torques']
    np.testing.assert_allclose([m.effort for m in torques], ref.torques[ok], rtol=0, atol=atol)
    js = final['/ergorow: joint_states']
    assert int(js['flagged_rows']) == 0 and int(js['clock_jumps']) == 0
    assert int(js['layout_switches']) == 0  # one message in another layout is no switch
    for stream in ('handle', 'seat'):  # the late burst: waited for, nothing stalled
        assert int(final[f'/ergorow: {stream}']['stalled_outputs']) == 0
    assert int(final['/ergorow']['step_errors']) == 0
    assert int(final['/ergorow']['stroke_errors']) == 0
