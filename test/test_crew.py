"""Synthetic crews through the whole pipeline: synth -> process -> crew, against the exact
truth (the targets: catch offsets within 5 ms, work shares within 1 %), the outputs read back
with independent readers, and the crew node across processes (replayed strokes).

Two noisy crews of four (0.3 deg angle noise, 1 mm handle noise, 3 N force noise, 5 %
stamp jitter; forces at 250 Hz to keep the test short), offsets of both signs up to 80 ms,
four strengths and three pull profiles; the second crew has a late starter.
"""

import csv
import json
import os
from pathlib import Path
import signal
import subprocess
import sys

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pyarrow as pa
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rerun.chunk import RrdReader
from rosbags.highlevel import AnyReader

from ergorow_ros.analytics.crew import CrewConfig, CrewMatcher, arrival_order
from ergorow_ros.bag import BagReader
from ergorow_ros.cli import main as ergorow
from ergorow_ros.model import paper_params
from ergorow_ros.msgs.crew import CREW_STATUS, crew_values, rower_status_name
from ergorow_ros.offline.crew import crew_from_bags, read_rowers
from ergorow_ros.offline.process import process_bag
from ergorow_ros.stream.stroke_tracker import StrokeTracker

BIN = Path(sys.executable).parent
SYNTH = ['--strokes', '7', '--force-rate', '250']
CREW_A = [*SYNTH, '--crew', '4', '--seed', '0', '--catch-offsets-ms', '0', '35', '-20', '80',
                  '--force-scales', '1', '0.85', '1.15', '0.95',
                  '--pull-peaks-at', '0.4', '0.32', '0.48', '0.4']
CREW_B = [*SYNTH, '--crew', '4', '--seed', '7', '--catch-offsets-ms', '0', '-80', '55', '-10',
                  '--force-scales', '1', '1.2', '0.75', '1.05',
                  '--pull-peaks-at', '0.45', '0.35', '0.4', '0.5',
                  '--start-strokes', '0', '0', '0', '2']
CATCH_TOLERANCE_MS = 5.0
FINISH_TOLERANCE_MS = 8.0
"""No target; the handle nears the finish slower than it leaves the catch, so its crossing
5 cm short of the finish is timed about 1.8 times less precisely (docs/crew.md)."""
SHARE_TOLERANCE = 0.01


@pytest.fixture(scope='module')
def crews(tmp_path_factory):
    """Both crews: synthesised with ``ergorow synth --crew``; A processed by process_bag
    then given to crew_from_bags as output bags, B given as input bags (processed inside)."""
    root = tmp_path_factory.mktemp('crews')
    out = {}
    for name, argv in (('a', CREW_A), ('b', CREW_B)):
        assert ergorow(['synth', '-o', str(root / name), *argv]) == 0
        truth = json.loads((root / name / 'crew_truth.json').read_text())
        inputs = [root / name / r['bag'] for r in truth['rowers']]
        processed = []
        if name == 'a':
            processed = [process_bag(bag, root / 'a_processed', rerun=False, progress=False)
                         for bag in inputs]
            bags = [p.bag for p in processed]
        else:
            bags = inputs
        runs = {}
        for ref in ('stroke', 'mean'):
            runs[ref] = crew_from_bags(bags, root / f'{name}_{ref}', CrewConfig(reference=ref),
                                       recording_id=f'crew-{name}-{ref}')
            bags = runs[ref].processed or bags   # B: processed once, by the first run
        out[name] = {'truth': truth, 'runs': runs, 'processed': processed, 'root': root}
    return out


def _errors(run, truth):
    """Per present rower stroke: catch, finish, turn offset errors (ms), share errors."""
    rowers = {r['name']: r for r in truth['rowers']}
    err = {k: [] for k in ('catch', 'finish', 'turn', 'work', 'work_rel', 'power')}
    for c in run.strokes:
        present = [m.rower for m in c.present]
        off = {r: rowers[r]['catch_offset_ms'] for r in present}
        ref = off[c.reference] if c.reference != 'mean' else np.mean(list(off.values()))
        total = sum(rowers[r]['work_j'] for r in present)
        for m in c.present:
            want = off[m.rower] - ref
            err['catch'].append(m.catch_offset_ms - want)
            err['finish'].append(m.finish_offset_ms - want)
            err['turn'].append(m.catch_turn_offset_ms - want)
            share = rowers[m.rower]['work_j'] / total
            err['work'].append(m.work_share - share)
            err['work_rel'].append(m.work_share / share - 1)
            err['power'].append(m.power_share - share)   # one rate: power shares = work's
    return {k: np.abs(v) for k, v in err.items()}


@pytest.mark.slow
@pytest.mark.parametrize('crew', ['a', 'b'])
@pytest.mark.parametrize('reference', ['stroke', 'mean'])
def test_catch_offsets_within_5_ms_and_work_shares_within_1_percent(crews, crew, reference):
    run, truth = crews[crew]['runs'][reference], crews[crew]['truth']
    assert len(run.strokes) >= 5
    err = _errors(run, truth)
    msg = (f'crew {crew}, reference {reference}: max errors catch '
           f'{err["catch"].max():.2f} ms, finish {err["finish"].max():.2f} ms, work share '
           f'{100 * err["work"].max():.3f} pp')
    assert err['catch'].max() <= CATCH_TOLERANCE_MS, msg
    assert err['finish'].max() <= FINISH_TOLERANCE_MS, msg
    assert err['work'].max() <= SHARE_TOLERANCE, msg
    assert err['work_rel'].max() <= SHARE_TOLERANCE, msg
    assert err['power'].max() <= SHARE_TOLERANCE, msg
    # the detector's turns scatter where the handle dwells (docs/crew.md): reported, looser
    assert err['turn'].max() <= 40.0, msg


@pytest.mark.slow
def test_the_late_starter_is_missing_until_it_rows(crews):
    """Its first stroke rowed is not counted (a recording that starts at a catch has no
    turn before it, see analytics.stroke_detection), the next ones are."""
    run, truth = crews['b']['runs']['stroke'], crews['b']['truth']
    started = truth['rowers'][3]['catch_ns'][0]
    (late,) = [r for r in run.rowers if r.name == '/erg4']
    first = late.summaries[0].catch_ns
    assert started < first < started + 3e9
    for c in run.strokes:
        assert c.rower('/erg4').present == (c.catch_ns > first - 1e9), c.index
    assert sum('/erg4' in c.missing for c in run.strokes) >= 1
    assert all(c.missing in ((), ('/erg4',)) for c in run.strokes)


@pytest.mark.slow
def test_summary_catches_are_the_detector_s_interpolated_events(crews):
    """The catch and finish stamps that the offsets start from are the detector's event
    stamps (interpolated, ns), not sample stamps."""
    summary = crews['a']['processed'][1]
    tracker = StrokeTracker(paper_params())
    tracker.push(summary.results)
    tracker.close()
    events = {(e.kind.value, e.stamp_ns) for e in tracker.events}
    samples = set(summary.results.stamp_ns.tolist())
    (rower,) = read_rowers(summary.bag)
    assert len(rower.summaries) == len(summary.strokes) >= 4
    for s in rower.summaries:
        assert ('catch', s.catch_ns) in events and ('finish', s.finish_ns) in events
        assert s.catch_ns not in samples
        assert s.catch_ns < s.catch_onset_ns < s.finish_approach_ns < s.finish_ns


@pytest.mark.slow
def test_crew_bag_csv_and_rrd_read_back_with_independent_readers(crews):
    run = crews['a']['runs']['mean']
    names = [r.name for r in run.rowers]
    assert names == ['/erg1', '/erg2', '/erg3', '/erg4']
    with AnyReader([run.bag]) as bag:
        counts = {c.topic: c.msgcount for c in bag.connections}
        assert counts == {'/crew/strokes': len(run.strokes),
                          **{f'{n}/strokes': len(r.messages) for n, r in zip(names, run.rowers)}}
        conns = [c for c in bag.connections if c.topic == '/crew/strokes']
        for (conn, _, raw), c in zip(bag.messages(conns), run.strokes, strict=True):
            msg = bag.deserialize(raw, conn.msgtype)
            assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == c.catch_ns
            status = {s.name: {kv.key: kv.value for kv in s.values} for s in msg.status}
            assert status[CREW_STATUS]['reference'] == 'mean'
            assert int(status[CREW_STATUS]['index']) == c.index
            for m in c.rowers:
                values = status[rower_status_name(m.rower)]
                assert float(values['catch_offset_ms']) == m.catch_offset_ms
                assert float(values['work_share']) == m.work_share
                assert float(values['force_correlation']) == m.force_correlation
    with run.csv.open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 4 * len(run.strokes)
    for row in rows:
        m = run.strokes[int(row['crew_stroke'])].rower(row['ergometer'])
        assert float(row['catch_offset_ms']) == m.catch_offset_ms
        assert float(row['power_share_window']) == m.power_share_window
    series = {}
    for chunk in RrdReader(run.rrd).stream():
        if chunk.is_static:
            continue
        table = pa.Table.from_batches([chunk.to_record_batch()])
        series.setdefault(chunk.entity_path, []).append(table)
    assert {f'/crew/force_curves/erg{k}' for k in range(1, 5)} <= set(series)
    table = pa.concat_tables(series['/crew/catch_offset_ms/erg2']).sort_by('stroke')
    assert table.column('stroke').to_pylist() == [c.index for c in run.strokes]
    scalars = [v[0] for v in table.column('Scalars:scalars').to_pylist()]
    np.testing.assert_allclose(scalars, [c.rower('/erg2').catch_offset_ms for c in run.strokes])


def test_crew_command_help_and_refusals(capsys):
    with pytest.raises(SystemExit):
        ergorow(['crew', '--help'])
    out = ' '.join(capsys.readouterr().out.split())  # as wrapped to any terminal width
    for text in ('--ergometers', '--reference', 'default stroke', '--match-window',
                 'default 0.5', '--power-window', 'default 10', 'ms', '--record'):
        assert text in out, text
    assert ergorow(['crew']) == 2
    assert 'either bags' in capsys.readouterr().err
    assert ergorow(['crew', 'x', '--ergometers', '/erg1']) == 2


# ---------------------------------------------------------------- across processes

def _spin_until(ex, done, what, procs, timeout_s=60.0):
    import time

    deadline = time.monotonic() + timeout_s
    while not done():
        for p in procs:
            assert p.poll() is None, p.stdout.read().decode()
        assert time.monotonic() < deadline, f'timed out waiting for {what()}'
        ex.spin_once(timeout_sec=0.05)


@pytest.mark.ros
@pytest.mark.slow
def test_crew_node_across_processes_equals_the_offline_crew(crews, tmp_path, domain):
    """A replay process publishes the ergometers' recorded strokes (under a namespace of
    this test), an ``ergorow crew`` node process matches them; what it publishes and records
    equals the offline crew of the same strokes; after SIGTERM its bag is complete."""
    ctx, procs = domain
    run = crews['b']['runs']['stroke']
    names = [r.name for r in run.rowers]
    ns = f'/crewtest{os.getpid()}'
    # crew strokes published live: those complete before the end (the rest at shutdown)
    matcher = CrewMatcher(names, CrewConfig())
    strokes = {r.name: r.summaries for r in run.rowers}
    live = sum(len(matcher.push(n, s)) for n, s in arrival_order(strokes, names))
    assert live >= len(run.strokes) - 1
    probe = rclpy.create_node('crew_probe', context=ctx)
    got = []
    probe.create_subscription(DiagnosticArray, f'{ns}/crew/strokes', got.append,
                              QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE),
                              raw=True)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(probe)
    node = subprocess.Popen(
        [str(BIN / 'ergorow'), 'crew', '--ergometers', *(f'{ns}{n}' for n in names),
         '--record', str(tmp_path / 'node_bag'), '--ros-args', '-r', f'__ns:={ns}'],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    procs.append(node)
    _spin_until(ex, lambda: all(probe.count_subscribers(f'{ns}{n}/strokes') == 1
                                for n in names)
                and probe.count_publishers(f'{ns}/crew/strokes') == 1,
                lambda: 'the crew node', procs)
    remaps = [a for n in names for a in ('--remap', f'{n}/strokes:={ns}{n}/strokes')]
    replay = subprocess.Popen(
        [sys.executable, '-m', 'ergorow_ros.ros.replay', str(run.bag), '--rate', '10',
         '--topics', *(f'{n}/strokes' for n in names), *remaps,
         '--wait-for-subscribers', '1'],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    procs.append(replay)
    _spin_until(ex, lambda: len(got) == live,
                lambda: f'{live} crew strokes (got {len(got)})', [node])
    assert replay.wait(timeout=30) == 0, replay.stdout.read().decode()
    node.send_signal(signal.SIGTERM)   # SIGINT: the same shutdown (docs/crew.md)
    assert node.wait(timeout=20) == 0, node.stdout.read().decode()
    offline = [crew_values(m.data) for m in BagReader(run.bag).messages(['/crew/strokes'])]

    def offline_names(values):   # the node's rowers are /crewtest<pid>/erg1, ...
        return {k.replace(ns, ''): {kk: v.replace(ns, '') for kk, v in kv.items()}
                for k, kv in values.items()}

    assert [offline_names(crew_values(bytes(data))) for data in got] == offline[:live]
    with AnyReader([tmp_path / 'node_bag']) as bag:
        counts = {c.topic: c.msgcount for c in bag.connections}
        assert counts[f'{ns}/crew/strokes'] == len(run.strokes)
        for n, r in zip(names, run.rowers):
            assert counts[f'{ns}{n}/strokes'] == len(r.messages)
        conns = [c for c in bag.connections if c.topic == f'{ns}/crew/strokes']
        recorded = [bag.deserialize(raw, c.msgtype) for c, _, raw in bag.messages(conns)]
    assert len(recorded) == len(offline)
    for msg, want in zip(recorded, offline):
        assert offline_names({s.name: {kv.key: kv.value for kv in s.values}
                              for s in msg.status}) == want
    # the node's own bag is a valid input of the offline command: the same crew strokes
    again = crew_from_bags([tmp_path / 'node_bag'], tmp_path / 'again', rerun=False)
    assert [r.name for r in again.rowers] == [f'{ns}{n}' for n in names]
    assert len(again.strokes) == len(run.strokes)
    for a, b in zip(again.strokes, run.strokes):
        assert [m.catch_offset_ms for m in a.rowers] == [m.catch_offset_ms for m in b.rowers]
