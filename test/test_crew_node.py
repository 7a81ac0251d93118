"""The crew node in process (discovery off): what it publishes equals the offline matcher on
the same summaries, its bag and Rerun sinks, bad messages; and its SIGINT shutdown across
processes. The full pipeline across processes is in test_crew.py."""

import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rerun.chunk import RrdReader
from rosbags.highlevel import AnyReader

from ergorow_ros.analytics import StrokeSummary
from ergorow_ros.analytics.crew import CrewConfig, crew_strokes
from ergorow_ros.errors import ParameterError
from ergorow_ros.msgs.crew import crew_message, crew_values, stroke_summaries
from ergorow_ros.msgs.outputs import stroke_message
from ergorow_ros.ros.crew_node import CrewNode

pytestmark = pytest.mark.ros

BIN = Path(sys.executable).parent
MS = 1_000_000
T0 = 1_765_500_000_000_000_000
PERIOD = 2_300 * MS
QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
OFFSETS_MS = {'/erg1': 0.0, '/erg2': 42.0, '/erg3': -17.5}


def summary(k, offset_ms, work_j):
    curve = np.sin(np.pi * np.linspace(0, 1, 51)) ** (1.5 + offset_ms / 100) * 950.0
    catch = T0 + k * PERIOD + round(offset_ms * MS)
    return StrokeSummary(
        index=k, catch_ns=catch, finish_ns=catch + 800 * MS, end_ns=catch + PERIOD,
        rate_spm=60 / 2.3, drive_s=0.8, recovery_s=1.5, ratio=1.875, drive_length_m=0.95,
        peak_force_n=950.0, mean_force_n=600.0, work_j=work_j, drive_power_w=work_j / 0.8,
        stroke_power_w=work_j / 2.3, peak_power_w=1500.0, force_curve_n=tuple(curve.tolist()),
        catch_onset_ns=catch + 160 * MS, finish_approach_ns=catch + 600 * MS)


SESSION = {r: [summary(k, o, 650.0 + 40 * j + k) for k in range(5) if (r, k) != ('/erg2', 2)]
           for j, (r, o) in enumerate(OFFSETS_MS.items())}


def _spin_until(ex, done, what, timeout_s=20.0):
    deadline = time.monotonic() + timeout_s
    while not done():
        assert time.monotonic() < deadline, f'timed out waiting for {what}'
        ex.spin_once(timeout_sec=0.01)


def test_node_publishes_records_and_logs_what_the_offline_matcher_gives(context, tmp_path):
    node = CrewNode(list(OFFSETS_MS), CrewConfig(reference='mean'), context=context,
                    record_path=str(tmp_path / 'bag'), rerun_mode='file',
                    rerun_path=str(tmp_path / 'crew.rrd'))
    probe = rclpy.create_node('probe', context=context)
    pubs = {r: probe.create_publisher(DiagnosticArray, f'{r}/strokes', QOS) for r in OFFSETS_MS}
    got = []
    sub = probe.create_subscription(DiagnosticArray, '/crew/strokes', got.append, QOS, raw=True)
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(node)
    ex.add_node(probe)
    _spin_until(ex, lambda: all(p.get_subscription_count() == 1 for p in pubs.values())
                and sub.get_publisher_count() == 1, 'matching')
    order = [(r, s) for k in range(5) for r in OFFSETS_MS for s in SESSION[r] if s.index == k]
    order = order[:-1]       # without /erg3's last stroke: the last crew stroke waits for it
    for sent, (r, s) in enumerate(order, start=1):   # stroke by stroke, seats in order
        pubs[r].publish(stroke_message(s)[1])
        _spin_until(ex, lambda n=sent: node.received == n, f'message {sent}')
    pubs['/erg3'].publish(b'\x00\x01 not cdr')
    _spin_until(ex, lambda: node.errors == 1, 'the bad message')
    # the offline matcher on the summaries as they travel (force curves at 0.01 N)
    session = {r: [x for q, s in order if q == r for x in stroke_summaries(stroke_message(s)[1])]
               for r in OFFSETS_MS}
    want = [crew_message(c)[1] for c in crew_strokes(session, CrewConfig(reference='mean'))]
    _spin_until(ex, lambda: len(got) == len(want) - 1, 'the crew strokes')
    assert [crew_values(bytes(d)) for d in got] == [crew_values(d) for d in want[:-1]]
    assert crew_values(want[2])['ergorow/crew']['missing'] == '/erg2'
    ex.shutdown()
    node.destroy_node()      # the last crew stroke still waits: recorded, not published
    probe.destroy_node()
    assert node.published == len(want) - 1
    with AnyReader([tmp_path / 'bag']) as bag:
        counts = {c.topic: c.msgcount for c in bag.connections}
        conns = [c for c in bag.connections if c.topic == '/crew/strokes']
        recorded = [raw for _, _, raw in bag.messages(conns)]
    assert counts == {'/crew/strokes': len(want), '/erg1/strokes': 5, '/erg2/strokes': 4,
                      '/erg3/strokes': 5}   # 4 strokes and the bad message
    assert [crew_values(bytes(d)) for d in recorded] == [crew_values(d) for d in want]
    entities = {chunk.entity_path for chunk in RrdReader(tmp_path / 'crew.rrd').stream()}
    assert {'/crew/force_curves/erg1', '/crew/bars/catch/erg3', '/crew/catch_offset_ms/erg2',
            '/crew/work_share_pct/erg1', '/crew/log'} <= entities


def test_node_refuses_a_bad_rerun_mode_and_rower_list(context):
    with pytest.raises(ParameterError, match='rerun_mode'):
        CrewNode(['/erg1'], context=context, rerun_mode='web')
    with pytest.raises(ParameterError, match='unique'):
        CrewNode(['/erg1', '/erg1'], context=context)


def test_sigint_stops_the_crew_node_and_closes_its_bag(tmp_path, monkeypatch):
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(BIN.parent))
    ns = f'/crewsig{os.getpid()}'
    proc = subprocess.Popen([str(BIN / 'ergorow'), 'crew', '--ergometers', f'{ns}/erg1',
                             f'{ns}/erg2', '--record', str(tmp_path / 'bag'),
                             '--ros-args', '-r', f'__ns:={ns}'],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        probe = rclpy.create_node('probe', context=ctx)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(probe)
        _spin_until(ex, lambda: probe.count_subscribers(f'{ns}/erg2/strokes') == 1
                    or proc.poll() is not None, 'the crew node', 60.0)
        assert proc.poll() is None, proc.stdout.read().decode()
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=20) == 0, proc.stdout.read().decode()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
        rclpy.try_shutdown(context=ctx)
    assert (tmp_path / 'bag' / 'metadata.yaml').is_file()
    with AnyReader([tmp_path / 'bag']) as bag:
        assert {c.topic for c in bag.connections} == {
            f'{ns}/erg1/strokes', f'{ns}/erg2/strokes', f'{ns}/crew/strokes'}
