"""Rerun logger: write .rrd files, read them back with the rerun SDK and the rerun CLI."""

from collections import defaultdict
import os
from pathlib import Path
import socket
import subprocess
import sys
import time

import numpy as np
import pyarrow as pa
import pytest
from rerun.chunk import RrdReader

from ergorow_ros.errors import ErgorowError, ParameterError, ShapeError
from ergorow_ros.model import TORQUE_NAMES, joint_positions, paper_params, paper_torques
from ergorow_ros.stream.results import Results
from ergorow_ros.viz import RerunLogger, make_blueprint
from ergorow_ros.viz.rerun_sinks import grpc_url

RERUN = str(Path(sys.executable).with_name('rerun'))
PARAMS = paper_params()
Q_CATCH = np.radians([118.2, 73.4, 75.8, 75.8, 30, 0, 30, 0])
T0_NS = 1_700_000_000_123_456_789  # float64 seconds cannot hold these nanoseconds


def analytic_results(n=400, rate_hz=200.0, t0_ns=T0_NS, moments=True):
    """Catch-to-finish sinusoid with the seat constraint, analytic rates, paper torques.

    q1 swings 118.2 -> 178.2 deg, q2 follows from l1 sin q1 = l2 sin q2 (hip on the rail),
    the other coordinates are sinusoids about the catch posture; forces are fixed curves.
    """
    k = np.arange(n)
    stamp = t0_ns + k * round(1e9 / rate_hz) + (k % 3)  # odd nanoseconds, uneven steps
    t = (stamp - t0_ns) * 1e-9
    w = 2 * np.pi * 0.8
    s, c = np.sin(w * t)[:, None], np.cos(w * t)[:, None]
    amp = np.radians([30, 0, 10, 8, 20, 10, 25, 15])
    q = Q_CATCH + amp * s
    qd, qdd = amp * w * c, -amp * w**2 * s
    q[:, 0] = Q_CATCH[0] + amp[0] * (1 - c[:, 0])
    qd[:, 0], qdd[:, 0] = amp[0] * w * s[:, 0], amp[0] * w**2 * c[:, 0]
    ratio = PARAMS.l[0] / PARAMS.l[1]
    q1, q1d, q1dd = q[:, 0], qd[:, 0], qdd[:, 0]
    q[:, 1] = np.arcsin(ratio * np.sin(q1))
    qd[:, 1] = ratio * np.cos(q1) * q1d / np.cos(q[:, 1])
    qdd[:, 1] = (ratio * (np.cos(q1) * q1dd - np.sin(q1) * q1d**2)
                 + np.sin(q[:, 1]) * qd[:, 1] ** 2) / np.cos(q[:, 1])
    seat = 400.0 + 150.0 * c[:, 0]
    fy = -900.0 * np.sin(w * t / 2) ** 2
    fz = -60.0 + 20.0 * np.sin(3 * w * t)
    torques = paper_torques(q, qd, qdd, seat, fy, fz, PARAMS)
    mom = (np.arange(24.0).reshape(8, 3) + 1) * s[:, :, None] if moments \
        else np.zeros((n, 0, 3))
    return Results(stamp.astype(np.int64), q, qd, qdd, seat, fy, fz, torques, mom)


def read_rrd(path):
    """Temporal chunks per entity as one table sorted by ros_time, and static chunks."""
    temporal, static = defaultdict(list), {}
    for chunk in RrdReader(path).stream():
        batch = chunk.to_record_batch()
        if chunk.is_static:
            static[chunk.entity_path] = batch
        else:
            temporal[chunk.entity_path].append(pa.Table.from_batches([batch]))
    tables = {}
    for entity, parts in temporal.items():
        table = pa.concat_tables(parts, promote_options='default')
        tables[entity] = table.sort_by('ros_time')
    return tables, static


def stamps(table):
    col = table.column('ros_time')
    assert pa.types.is_timestamp(col.type) and col.type.unit == 'ns'
    return col.cast(pa.int64()).to_numpy()


def values(table, column):
    return np.array(table.column(column).to_pylist(), dtype=float)


def torques(tables):
    """T1..T8 from the two torque entities (T1-T4, T5-T8), one row per sample."""
    return np.concatenate([values(tables['/torques/paper/lower'], 'Scalars:scalars'),
                           values(tables['/torques/paper/upper'], 'Scalars:scalars')], axis=1)


def moments(tables, n):
    """(n, 8, 3) Newton-Euler moments from the six entities (axis x, y, z; lower, arms)."""
    out = np.zeros((n, 8, 3))
    for a, axis in enumerate('xyz'):
        out[:, :4, a] = values(tables[f'/moments/newton_euler/{axis}/lower'], 'Scalars:scalars')
        out[:, 4:, a] = values(tables[f'/moments/newton_euler/{axis}/arms'], 'Scalars:scalars')
    return out


def write(path, results, events=(), **kwargs):
    with RerunLogger(rrd_path=path, recording_id='test-recording', **kwargs) as logger:
        logger.log_static(PARAMS)
        logger.log_results(results)
        logger.log_events(events)
    return path


@pytest.fixture(scope='module')
def results():
    return analytic_results()


@pytest.fixture(scope='module')
def rrd(results, tmp_path_factory):
    events = [(int(results.stamp_ns[10]), 'catch'), (int(results.stamp_ns[140]) + 1, 'finish')]
    return write(tmp_path_factory.mktemp('rrd') / 'run.rrd', results, events), events


def test_stores_and_blueprint(rrd):
    reader = RrdReader(rrd[0])
    (recording,) = reader.recordings()
    assert (recording.application_id, recording.recording_id) == ('ergorow', 'test-recording')
    (blueprint,) = reader.blueprints()
    assert blueprint.kind == 'blueprint' and blueprint.application_id == 'ergorow'


def test_rrd_verify_cli(rrd):
    out = subprocess.run([RERUN, 'rrd', 'verify', str(rrd[0])], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr


def test_time_series_values_and_timelines(rrd, results):
    tables, static = read_rrd(rrd[0])
    n = len(results)
    expected = {
        '/angles/q/lower': np.degrees(results.q[:, :4]),
        '/angles/q/arms': np.degrees(results.q[:, 4:]),
        '/forces': np.stack([results.handle_fy, results.handle_fz, results.seat_fz], axis=1),
        '/torques/paper/lower': results.torques[:, :4],
        '/torques/paper/upper': results.torques[:, 4:],
        '/moments/newton_euler/x/lower': results.moments[:, :4, 0],
        '/moments/newton_euler/z/arms': results.moments[:, 4:, 2],
    }
    start = results.stamp_ns[0]
    for entity, want in expected.items():
        table = tables[entity]
        assert table.num_rows == n, entity
        np.testing.assert_array_equal(stamps(table), results.stamp_ns, err_msg=entity)
        assert 'sample' not in table.column_names
        session = table.column('session')
        assert pa.types.is_duration(session.type) and session.type.unit == 'ns'
        np.testing.assert_array_equal(session.cast(pa.int64()).to_numpy(),
                                      results.stamp_ns - start, err_msg=entity)
        np.testing.assert_allclose(values(table, 'Scalars:scalars'), want, rtol=1e-6, atol=1e-6,
                                   err_msg=entity)
    np.testing.assert_allclose(torques(tables), results.torques, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(moments(tables, n), results.moments, rtol=1e-6, atol=1e-6)
    names = [static[f'/torques/paper/{g}'].column('SeriesLines:names').to_pylist()[0]
             for g in ('lower', 'upper')]
    assert names[0] + names[1] == ['T1 ankle', 'T2 knee', 'T3 lower torso', 'T4 lumbar',
                                   'T5 shoulder', 'T6 shoulder z', 'T7 elbow', 'T8 elbow z']
    assert len(TORQUE_NAMES) == 8
    names = static['/moments/newton_euler/x/lower'].column('SeriesLines:names').to_pylist()[0]
    assert names == ['ankle Mx', 'knee Mx', 'hip Mx', 'lumbar Mx']
    names = static['/moments/newton_euler/y/arms'].column('SeriesLines:names').to_pylist()[0]
    assert names == ['shoulder_right My', 'elbow_right My', 'shoulder_left My',
                     'elbow_left My']


def signed_angle(v):
    """Angle of a sagittal vector (y, z) from +y, the convention of q1..q4."""
    return np.arctan2(v[..., 2], v[..., 1])


def wrap(a):
    return np.angle(np.exp(1j * a))


def test_anatomical_angles_from_joint_geometry(rrd, results):
    """Angles re-derived from the joint points (included and signed angles), not from q."""
    tables, _ = read_rrd(rrd[0])
    got = np.radians(values(tables['/angles/anatomical'], 'Scalars:scalars'))
    P = joint_positions(results.q, PARAMS)
    ankle, knee, hip, lumbar, shoulder, elbow, hand = (P[:, k] for k in range(7))
    shank, thigh = signed_angle(knee - ankle), signed_angle(knee - hip)
    pelvis, trunk = signed_angle(lumbar - hip), signed_angle(shoulder - lumbar)
    a, b = shoulder - elbow, hand - elbow
    elbow_angle = np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, -1))
    want = np.stack([shank - PARAMS.foot_angle, shank - thigh, pelvis - thigh,
                     trunk - pelvis + np.pi, elbow_angle], axis=1)
    np.testing.assert_allclose(wrap(got - want), 0.0, atol=1e-9)
    knee_included = np.arccos(np.clip(np.sum((ankle - knee) * (hip - knee), -1)
                                      / PARAMS.l[0] / PARAMS.l[1], -1, 1))
    np.testing.assert_allclose(got[:, 1], knee_included, atol=1e-9)


def test_rower_geometry_and_force_arrows(rrd, results):
    tables, static = read_rrd(rrd[0])
    n = len(results)
    P = joint_positions(results.q, PARAMS)
    left = P * np.array([-1.0, 1.0, 1.0])
    ends = [(P[:, 0], P[:, 1]), (P[:, 1], P[:, 2]), (P[:, 2], P[:, 3]), (P[:, 3], P[:, 4]),
            (P[:, 4], P[:, 5]), (P[:, 5], P[:, 6]), (P[:, 4], left[:, 5]),
            (left[:, 5], left[:, 6])]
    want = np.stack([np.stack(e, axis=1) for e in ends], axis=1)  # (n, 8, 2, 3)
    seg = tables['/rower/segments']
    assert seg.num_rows == n
    np.testing.assert_array_equal(stamps(seg), results.stamp_ns)
    got = np.array(seg.column('LineStrips3D:strips').to_pylist())
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-6)
    labels = static['/rower/segments'].column('LineStrips3D:labels').to_pylist()[0]
    assert labels[0] == 'shank' and labels[-1] == 'forearm_l' and len(labels) == 8

    handle = np.array(tables['/rower/handle'].column('Points3D:positions').to_pylist())[:, 0]
    np.testing.assert_allclose(handle, P[:, 6] * [0, 1, 1], atol=1e-6)
    assert np.all(P[:, 2, 2] == 0)  # the hip rides on the rail, z = 0

    arrows = tables['/rower/forces']
    origins = np.array(arrows.column('Arrows3D:origins').to_pylist())
    vectors = np.array(arrows.column('Arrows3D:vectors').to_pylist())
    zero = np.zeros(n)
    # the handle's reaction on each hand: minus half the rower's force on the handle
    half = -0.5e-3 * np.stack([zero, results.handle_fy, results.handle_fz], axis=1)
    np.testing.assert_allclose(origins, np.stack([P[:, 6], left[:, 6], P[:, 2]], axis=1),
                               atol=1e-6)
    np.testing.assert_allclose(vectors[:, 0], half, atol=1e-6)
    np.testing.assert_allclose(vectors[:, 1], half, atol=1e-6)
    np.testing.assert_allclose(vectors[:, 2], 1e-3 * np.stack([zero, zero, results.seat_fz], 1),
                               atol=1e-6)
    rail = np.array(static['/ergometer/rail'].column('LineStrips3D:strips').to_pylist()[0][0])
    assert np.all(rail[:, [0, 2]] == 0) and rail[0, 1] < P[:, 2, 1].min() < 0 < rail[1, 1]


def test_events(rrd):
    tables, _ = read_rrd(rrd[0])
    events = rrd[1]
    log = tables['/events/log']
    np.testing.assert_array_equal(stamps(log), [s for s, _ in events])
    assert log.column('TextLog:text').to_pylist() == [['catch'], ['finish']]
    assert tables['/events/markers/catch'].num_rows == 1
    np.testing.assert_array_equal(stamps(tables['/events/markers/finish']), [events[1][0]])
    assert '/events/markers/alert' not in tables


def test_ns_precision_survives_far_from_epoch(tmp_path):
    r = analytic_results(n=5, t0_ns=2_000_000_000_999_999_999)
    tables, _ = read_rrd(write(tmp_path / 'ns.rrd', r))
    got = stamps(tables['/torques/paper/lower'])
    np.testing.assert_array_equal(got, r.stamp_ns)
    assert float(got[0] * 1e-9) * 1e9 != got[0]  # the check would fail through float seconds


def test_empty_moments_are_skipped(tmp_path):
    r = analytic_results(n=20, moments=False)
    tables, _ = read_rrd(write(tmp_path / 'nomoments.rrd', r))
    assert not any(e.startswith('/moments/') for e in tables)
    assert tables['/torques/paper/upper'].num_rows == 20


def test_session_timeline_continues_across_batches(tmp_path):
    r = analytic_results(n=30)
    first, second = (Results(*(getattr(r, f)[s] for f in r.__dataclass_fields__))
                     for s in (slice(0, 12), slice(12, 30)))
    with RerunLogger(rrd_path=tmp_path / 'two.rrd', recording_id='x') as logger:
        logger.log_static(PARAMS)
        logger.log_results(first)
        logger.log_results(second)
    tables, _ = read_rrd(tmp_path / 'two.rrd')
    session = tables['/forces'].column('session').cast(pa.int64()).to_numpy()
    np.testing.assert_array_equal(session, r.stamp_ns - r.stamp_ns[0])
    np.testing.assert_array_equal(stamps(tables['/forces']), r.stamp_ns)


def test_same_input_same_recording_and_the_compare_can_fail(tmp_path, results):
    a = write(tmp_path / 'a.rrd', results)
    b = write(tmp_path / 'b.rrd', results)
    torques = results.torques.copy()
    torques[7, 2] += 1.0
    c = write(tmp_path / 'c.rrd', Results(**{**results.__dict__, 'torques': torques}))

    def compare(x, y):
        return subprocess.run([RERUN, 'rrd', 'compare', '--unordered', str(x), str(y)],
                              capture_output=True, text=True, timeout=60).returncode

    assert compare(a, b) == 0
    assert compare(a, c) != 0


CRASH = """
import os, sys
sys.path.insert(0, {test_dir!r})
from test_viz import PARAMS, analytic_results
from ergorow_ros.viz import RerunLogger
logger = RerunLogger(rrd_path={path!r}, recording_id='crash', flush_period_s={period})
logger.log_static(PARAMS)
logger.log_results(analytic_results())
os._exit(0)  # a hard kill: no close(), no footer
"""


@pytest.mark.filterwarnings('ignore:RRD file has no footer')
def test_periodic_flush_survives_a_hard_kill(tmp_path, results):
    path = tmp_path / 'crash.rrd'
    code = CRASH.format(test_dir=str(Path(__file__).parent), path=str(path), period=0.0)
    subprocess.run([sys.executable, '-c', code], check=True, timeout=60)
    tables, _ = read_rrd(path)
    # without the flush the last entities sent (the 3D rower, force arrows last) are lost
    for entity in ('/torques/paper/lower', '/rower/segments', '/rower/forces'):
        assert tables[entity].num_rows == len(results), entity


def live_3d_stamps(results, chunk, live_hz, path):
    with RerunLogger(rrd_path=path, recording_id='live', live_hz=live_hz) as logger:
        logger.log_static(PARAMS)
        for start in range(0, len(results), chunk):
            logger.log_live(Results(*(getattr(results, f)[start:start + chunk]
                                      for f in results.__dataclass_fields__)))
    tables, _ = read_rrd(path)
    return tables, stamps(tables['/rower/segments'])


def test_live_keeps_every_scalar_and_decimates_the_rower(tmp_path, results):
    period = round(1e9 / 30.0)
    bins = [int(s) // period for s in results.stamp_ns]
    want = [int(s) for k, s in enumerate(results.stamp_ns) if k == 0 or bins[k] != bins[k - 1]]
    tables, one = live_3d_stamps(results, 1, 30.0, tmp_path / 'live1.rrd')
    _, seven = live_3d_stamps(results, 7, 30.0, tmp_path / 'live7.rrd')
    np.testing.assert_array_equal(one, want)
    np.testing.assert_array_equal(seven, want)
    assert 25 <= len(want) / ((results.stamp_ns[-1] - results.stamp_ns[0]) * 1e-9) <= 31
    np.testing.assert_array_equal(stamps(tables['/torques/paper/upper']), results.stamp_ns)
    np.testing.assert_allclose(torques(tables), results.torques, rtol=1e-6, atol=1e-6)


def listening_sockets():
    """(ip, port) of the TCP sockets in LISTEN state that this process owns."""
    inodes = set()
    for fd in os.listdir('/proc/self/fd'):
        try:
            target = os.readlink(f'/proc/self/fd/{fd}')
        except OSError:
            continue
        if target.startswith('socket:['):
            inodes.add(target[8:-1])
    found = []
    for table in ('/proc/self/net/tcp', '/proc/self/net/tcp6'):
        for line in Path(table).read_text().splitlines()[1:]:
            fields = line.split()
            if fields[3] == '0A' and fields[9] in inodes:
                ip_hex, port_hex = fields[1].split(':')
                ip = socket.inet_ntoa(bytes.fromhex(ip_hex)[::-1]) if len(ip_hex) == 8 else ip_hex
                found.append((ip, int(port_hex, 16)))
    return found


def children():
    me = str(os.getpid())
    out = []
    for pid in filter(str.isdigit, os.listdir('/proc')):
        try:
            stat = Path(f'/proc/{pid}/stat').read_text()
        except OSError:
            continue
        if stat.rsplit(')', 1)[1].split()[1] == me:
            out.append(pid)
    return out


def free_port():
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def test_serve_binds_loopback_only_and_stops_on_close(results):
    port = free_port()
    before = children()
    logger = RerunLogger(serve_port=port, recording_id='serve')
    logger.log_static(PARAMS)
    logger.log_results(results)
    deadline = time.monotonic() + 10
    while port not in [p for _, p in listening_sockets()] and time.monotonic() < deadline:
        time.sleep(0.02)
    assert ('127.0.0.1', port) in listening_sockets()
    assert [ip for ip, p in listening_sockets() if p == port] == ['127.0.0.1']
    assert grpc_url(port) == f'rerun+http://127.0.0.1:{port}/proxy'
    logger.close()
    logger.close()
    deadline = time.monotonic() + 10
    while port in [p for _, p in listening_sockets()] and time.monotonic() < deadline:
        time.sleep(0.02)
    assert port not in [p for _, p in listening_sockets()]
    assert children() == before


def blueprint_components(path):
    """Every (entity, component) -> value of the blueprint store of an .rrd file."""
    reader = RrdReader(path)
    (store,) = reader.blueprints()
    found = {}
    for chunk in reader.stream(store=store):
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            if ':' in name:
                found[(chunk.entity_path, name)] = batch.column(name).to_pylist()[-1]
    return found


def test_blueprint_store_holds_the_views(rrd, tmp_path):
    found = blueprint_components(rrd[0])
    views = {}
    for (entity, name), value in found.items():
        if name == 'ViewBlueprint:class_identifier':
            origin = found[(entity, 'ViewBlueprint:space_origin')][0]
            views.setdefault(origin, []).append((value[0], entity))
    kinds = {origin: sorted(k for k, _ in v) for origin, v in views.items()}
    assert kinds == {
        '/': ['3D', '3D'], '/events/log': ['TextLog'], '/angles/anatomical': ['TimeSeries'],
        '/angles/q/lower': ['TimeSeries'], '/angles/q/arms': ['TimeSeries'], '/forces': ['TimeSeries'],
        '/torques/paper/lower': ['TimeSeries'], '/torques/paper/upper': ['TimeSeries'],
        '/moments/newton_euler/x/lower': ['TimeSeries'],
        '/moments/newton_euler/x/arms': ['TimeSeries'],
        '/strokes/force_curve': ['2D'], '/strokes/cycle_force': ['2D'],
        '/strokes/cycle_lumbar': ['2D'], '/strokes/trend/peak_force': ['TimeSeries'],
        '/strokes/trend/work': ['TimeSeries'], '/strokes/trend/lumbar': ['TimeSeries'],
        '/estimator/window_s': ['TimeSeries'] * 3}
    for _, view in views['/']:   # side view: the camera on +x looks along -x, z up
        eye = np.array(found[(f'{view}/EyeControls3D', 'EyeControls3D:position')][0])
        target = np.array(found[(f'{view}/EyeControls3D', 'EyeControls3D:look_target')][0])
        look = (target - eye) / np.linalg.norm(target - eye)
        assert look[0] < -0.99, look
        assert found[(f'{view}/EyeControls3D', 'EyeControls3D:eye_up')][0] == [0.0, 0.0, 1.0]
    for entries in views.values():     # every time series has its legend on
        for kind, view in entries:
            if kind == 'TimeSeries':
                assert found[(f'{view}/PlotLegend', 'PlotLegend:visible')] == [True]
    tabs = {v[0] for (e, n), v in found.items() if n == 'ContainerBlueprint:display_name'}
    assert {'Session', 'Strokes'} <= tabs
    assert found[('/time_panel', 'TimePanelBlueprint:timeline')] == ['session']
    assert not any(name.startswith('VisibleTimeRanges') for _, name in found)

    with RerunLogger(rrd_path=tmp_path / 'window.rrd', blueprint=make_blueprint(10.0)):
        pass
    ranges = [v for (_, name), v in blueprint_components(tmp_path / 'window.rrd').items()
              if name == 'VisibleTimeRanges:ranges']
    assert len(ranges) == 11   # every time series but the per-stroke trends
    window = {'start': -10_000_000_000, 'end': 0}
    assert all(r == [{'timeline': 'session', 'range': window},
                     {'timeline': 'ros_time', 'range': window}] for r in ranges)


def test_legends_have_at_most_five_entries(rrd):
    _, static = read_rrd(rrd[0])
    for entity, batch in static.items():
        if 'SeriesLines:names' in batch.schema.names:
            assert len(batch.column('SeriesLines:names').to_pylist()[0]) <= 5, entity


def test_errors_name_the_problem(tmp_path):
    with pytest.raises(ParameterError, match='sinks'):
        RerunLogger()
    with pytest.raises(ParameterError, match='serve_port'):
        RerunLogger(serve_port=70000)
    with pytest.raises(ParameterError, match='connect_url'):
        RerunLogger(connect_url='http://127.0.0.1:9876')
    with pytest.raises(ParameterError, match='live_hz'):
        RerunLogger(rrd_path=tmp_path / 'x.rrd', live_hz=0.0)
    r = analytic_results(n=4)
    with RerunLogger(rrd_path=tmp_path / 'e.rrd') as logger:
        with pytest.raises(ErgorowError, match='log_static'):
            logger.log_results(r)
        logger.log_static(PARAMS)
        with pytest.raises(ShapeError, match=r'torques must have shape \(4, 8\)'):
            logger.log_results(Results(**{**r.__dict__, 'torques': r.torques[:, :6]}))
        with pytest.raises(ParameterError, match='stamp_ns'):
            logger.log_results(Results(**{**r.__dict__, 'stamp_ns': r.stamp_ns * 1.0}))
    with pytest.raises(ErgorowError, match='closed'):
        logger.log_results(r)


@pytest.fixture(scope='module')
def session(tmp_path_factory):
    """A processed synthetic session (4 strokes) with its .rrd, stroke views included."""
    from ergorow_ros.offline.process import process_bag
    from ergorow_ros.offline.synth_bag import write_synth_bag
    from ergorow_ros.synth import SynthConfig, synthesize

    tmp = tmp_path_factory.mktemp('session')
    bag = write_synth_bag(synthesize(SynthConfig(strokes=5, seed=11)), tmp / 'in')
    summary = process_bag(bag, tmp / 'out', progress=False, recording_id='session',
                          marker_rate_hz=0)
    assert len(summary.strokes) >= 3
    return summary, read_rrd(summary.rrd)


def canvas_to_data(points, x_scale, y_scale):
    p = np.asarray(points, dtype=float)
    return p[:, 0] / x_scale, -p[:, 1] / y_scale


def test_stroke_trends_on_the_stroke_timeline(session):
    summary, (tables, static) = session
    start = summary.results.stamp_ns[0]
    ends = [s.end_ns for s in summary.strokes]
    for name, want in (('peak_force', [s.peak_force_n for s in summary.strokes]),
                       ('work', [s.work_j for s in summary.strokes]),
                       ('lumbar', [abs(s.peak_loads['ne_lumbar_x']) for s in summary.strokes])):
        table = tables[f'/strokes/trend/{name}']
        np.testing.assert_allclose(values(table, 'Scalars:scalars')[:, 0], want, rtol=1e-6)
        np.testing.assert_array_equal(table.column('stroke').to_numpy(),
                                      [s.index for s in summary.strokes])
        np.testing.assert_array_equal(stamps(table), ends)
        np.testing.assert_array_equal(table.column('session').cast(pa.int64()).to_numpy(),
                                      np.array(ends) - start)
    names = static['/strokes/trend/work'].column('SeriesLines:names').to_pylist()[0]
    assert names == ['work [J]']


def test_force_curves_are_force_against_handle_travel(session):
    from ergorow_ros.model import hand_position
    from ergorow_ros.viz.stroke_views import FORCE_FRAME

    summary, (tables, _) = session
    res = summary.results
    y7 = hand_position(res.q, PARAMS)[:, 1]
    for s in summary.strokes:
        table = tables[f'/strokes/force_curve/all/{s.index:04d}']
        (strip,) = table.column('LineStrips2D:strips').to_pylist()[0]
        travel, pull = canvas_to_data(strip, FORCE_FRAME.x.scale, FORCE_FRAME.y.scale)
        drive = (res.stamp_ns >= s.catch_ns) & (res.stamp_ns <= s.finish_ns)
        np.testing.assert_allclose(pull, -res.handle_fy[drive], atol=1e-3)
        np.testing.assert_allclose(travel, y7[drive][0] - y7[drive], atol=1e-6)
        assert pull.max() == pytest.approx(s.peak_force_n, abs=1e-3)
        assert travel[-1] == pytest.approx(s.drive_length_m, abs=0.02)
        np.testing.assert_array_equal(stamps(table), [s.end_ns])
    latest = tables['/strokes/force_curve/latest']
    assert latest.num_rows == len(summary.strokes)
    labels = [r[0] for r in tables['/strokes/force_curve/legend']
              .column('Points2D:labels').to_pylist()]
    last = summary.strokes[-1]
    assert labels[-1] == f'stroke {last.index}: peak {last.peak_force_n:.0f} N, ' \
        f'{last.work_j:.0f} J'


def test_cycle_view_ends_on_the_session_mean(session):
    from ergorow_ros.analytics import phase_profile
    from ergorow_ros.viz.stroke_views import CYCLE_FORCE_FRAME, CYCLE_LUMBAR_FRAME

    summary, (tables, _) = session
    res = summary.results
    strokes = summary.strokes
    from ergorow_ros.analytics import Stroke

    limits = [Stroke(s.index, s.catch_ns, s.finish_ns, s.end_ns, 0, 0, 0) for s in strokes]
    signals = np.stack([-res.handle_fy, res.moments[:, 3, 0]], axis=1)
    profile = phase_profile(res.stamp_ns, signals, limits)
    for k, (path, frame) in enumerate((('/strokes/cycle_force', CYCLE_FORCE_FRAME),
                                       ('/strokes/cycle_lumbar', CYCLE_LUMBAR_FRAME))):
        mean = tables[f'{path}/mean'].column('LineStrips2D:strips').to_pylist()
        pct, value = canvas_to_data(mean[-1][0], frame.x.scale, frame.y.scale)
        np.testing.assert_allclose(pct, profile.phase_pct, atol=1e-4)
        np.testing.assert_allclose(value, profile.mean[:, k], atol=1e-3)
        current = tables[f'{path}/current'].column('LineStrips2D:strips').to_pylist()
        _, last = canvas_to_data(current[-1][0], frame.x.scale, frame.y.scale)
        np.testing.assert_allclose(last, profile.curves[-1, :, k], atol=1e-3)
        sd = tables[f'{path}/sd'].column('LineStrips2D:strips').to_pylist()[-1]
        _, hi = canvas_to_data(sd[0], frame.x.scale, frame.y.scale)
        np.testing.assert_allclose(hi, profile.mean[:, k] + profile.std[:, k], atol=1e-3)
        assert len(mean) == len(strokes)
        axes = tables[f'{path}/axes/labels'].column('Points2D:labels').to_pylist()[0]
        assert axes[-2].startswith('rowing cycle [%]')


def test_live_stroke_views_equal_offline(session, tmp_path):
    from ergorow_ros.stream.stroke_tracker import StrokeTracker

    summary, (offline, _) = session
    res = summary.results
    tracker = StrokeTracker(PARAMS)
    with RerunLogger(rrd_path=tmp_path / 'live.rrd', recording_id='live') as logger:
        logger.log_static(PARAMS)
        for start in range(0, len(res), 37):
            chunk = res.take(np.arange(start, min(start + 37, len(res))))
            logger.log_live(chunk)
            logger.log_strokes(tracker.push(chunk).summaries)
    live, _ = read_rrd(tmp_path / 'live.rrd')
    for name in ('peak_force', 'work', 'lumbar'):
        np.testing.assert_allclose(values(live[f'/strokes/trend/{name}'], 'Scalars:scalars'),
                                   values(offline[f'/strokes/trend/{name}'], 'Scalars:scalars'),
                                   rtol=1e-9)
    for path in ('/strokes/force_curve/latest', '/strokes/cycle_force/mean'):
        a = live[path].column('LineStrips2D:strips').to_pylist()
        b = offline[path].column('LineStrips2D:strips').to_pylist()
        np.testing.assert_allclose(np.array(a[-1][0]), np.array(b[-1][0]), atol=1e-4)


def test_plot_frames_grow_to_cover_the_data():
    from ergorow_ros.viz.plot2d import Axis, PlotFrame

    frame = PlotFrame(Axis('x [m]', 0, 1.6, 0.2, 100), Axis('F [N]', 0, 1200, 200, 0.1))
    grown = frame.covering(np.array([0.0, 1.75]), np.array([-30.0, 1450.0]))
    assert (grown.x.lo, grown.x.hi, grown.y.lo, grown.y.hi) == (0, pytest.approx(1.8), -200,
                                                                 1600)
    assert frame.covering(np.array([0.5]), np.array([500.0])) == frame
    np.testing.assert_allclose(frame.to_canvas([1.0], [1000.0]), [[100.0, -100.0]])
    pos, text = frame.tick_labels()
    assert text[:3] == ['0.0', '0.2', '0.4'] and text[-2:] == ['x [m]', 'F [N]']
    assert len(pos) == len(text) == 9 + 7 + 2
    with pytest.raises(ParameterError):
        Axis('bad', 1, 0, 1, 1)
