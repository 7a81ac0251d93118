"""Offline processing and the CLI on real bags, read back with independent readers."""

import os
from pathlib import Path
import shutil
import subprocess
import sys

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'OFF')

from mcap.reader import make_reader
import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from ergorow_ros.bag import BagReader
from ergorow_ros.cli import main
from ergorow_ros.errors import BagError
from ergorow_ros.offline.process import process_bag
from ergorow_ros.offline.synth_bag import write_synth_bag
from ergorow_ros.synth import SynthConfig, synthesize

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


@pytest.fixture(scope='module')
def processed(tmp_path_factory):
    out = tmp_path_factory.mktemp('out')
    summary = process_bag(ROOT / 'bags' / 'scenario_a', out, progress=False,
                          recording_id='test-process')
    return summary


def test_output_bag_holds_inputs_and_outputs_readable_by_rosbags(processed):
    with AnyReader([processed.bag]) as reader:           # checks the RIHS01 type hashes
        topics = {c.topic: c for c in reader.connections}
        assert {'/joint_states', '/handle/wrench', '/seat/wrench', '/joint_torques',
                '/joint_moments', '/kinematics/filtered', '/truth/joint_torques'} <= set(topics)
        torques = {}
        truth = {}
        for conn, _, raw in reader.messages([topics['/joint_torques'],
                                             topics['/truth/joint_torques']]):
            msg = reader.deserialize(raw, conn.msgtype)
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            (torques if conn.topic == '/joint_torques' else truth)[stamp] = np.array(msg.effort)
            assert list(msg.name)[0] == 'ankle_x'
    assert topics['/joint_states'].msgcount == processed.inputs['/joint_states']
    common = sorted(set(torques) & set(truth))
    assert len(common) > 0.9 * len(truth)
    # rows whose force windows reach before the first force sample carry NaN forces (and
    # the torques that need them), by design: the first rows of the recording
    whole = [t for t in common if np.isfinite(torques[t]).all()]
    assert len(whole) > len(common) - 10
    err = np.array([torques[t] - truth[t] for t in whole])
    # noisy sensors (0.3 deg, 1 mm, 3 N at 100/500 Hz) through the default filter
    rmse = np.sqrt(np.mean(err**2, axis=0))
    assert rmse[[0, 1, 2, 3]].max() < 80 and rmse[[4, 6]].max() < 20, rmse
    np.testing.assert_allclose(np.array([torques[t] for t in common]),
                               processed.results.torques[
                                   np.searchsorted(processed.results.stamp_ns, common)])


def test_output_bag_read_with_mcap_library(processed):
    files = sorted(processed.bag.glob('*.mcap'))
    with open(files[0], 'rb') as f:
        reader = make_reader(f)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        channels = {c.topic: c for c in summary.channels.values()}
        assert channels['/joint_torques'].message_encoding == 'cdr'
        assert 'offered_qos_profiles' in channels['/joint_states'].metadata
        assert channels['/joint_torques'].metadata['topic_type_hash'].startswith('RIHS01_')
        stats = summary.statistics
        counts = stats.channel_message_counts
        assert counts[channels['/joint_torques'].id] == len(processed.results)


def test_strokes_and_rrd(processed):
    assert len(processed.strokes) >= 4
    for s in processed.strokes:
        assert s.rate_spm == pytest.approx(26.0, abs=1.0)
        assert s.peak_force_n == pytest.approx(950, abs=30)
    assert processed.rrd.exists()
    verify = subprocess.run([str(BIN / 'rerun'), 'rrd', 'verify', str(processed.rrd)],
                            capture_output=True, text=True, timeout=120)
    assert verify.returncode == 0, verify.stderr


def test_truncated_bag_processes_what_is_intact(tmp_path):
    streams = synthesize(SynthConfig(strokes=3, seed=5))
    bag = write_synth_bag(streams, tmp_path / 'cut')
    mcap = next(bag.glob('*.mcap'))
    data = mcap.read_bytes()
    mcap.write_bytes(data[: int(len(data) * 0.6)])
    (bag / 'metadata.yaml').unlink()
    summary = process_bag(bag, tmp_path / 'out', progress=False, rerun=False)
    assert summary.problems, 'the damage must be reported'
    assert 0 < summary.inputs['/joint_states'] < len(streams.joint_stamp_ns)
    assert len(summary.results) > 0.3 * len(streams.joint_stamp_ns)
    assert BagReader(summary.bag).problems == []


def test_not_a_bag_is_a_clear_error(tmp_path, capsys):
    junk = tmp_path / 'junk.mcap'
    junk.write_bytes(b'this is not an mcap file at all')
    with pytest.raises(BagError, match='junk.mcap'):
        process_bag(junk, tmp_path / 'out', progress=False)
    assert main(['process', str(junk), '-o', str(tmp_path / 'out2'), '-q']) == 2
    assert 'error' in capsys.readouterr().err


def test_cli_synth_process_info_recover(tmp_path, capsys):
    bag = tmp_path / 'b'
    assert main(['synth', '-o', str(bag), '--scenario', 'B', '--strokes', '3',
                 '--namespace', '/erg1']) == 0
    assert main(['info', str(bag)]) == 0
    assert '/erg1/joint_states' in capsys.readouterr().out
    assert main(['process', str(bag), '-o', str(tmp_path / 'o'), '-q', '--no-rerun',
                 '--paper-only', '--handle-height', '0.3']) == 0
    out = capsys.readouterr().out
    assert 'strokes:' in out and 'rate' in out
    reader = BagReader(tmp_path / 'o' / 'b')
    assert '/erg1/joint_torques' in reader.topics and '/erg1/joint_moments' in reader.topics
    assert main(['recover', str(tmp_path / 'o' / 'b')]) == 0


@pytest.mark.parametrize('command', ['process', 'synth', 'recover', 'info', 'demo'])
def test_cli_help(command):
    result = subprocess.run([str(BIN / 'ergorow'), command, '--help'], capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 0 and 'usage' in result.stdout


def test_demo_command_prints_stroke_table(tmp_path, capsys):
    assert main(['demo', '--bag', str(ROOT / 'bags' / 'scenario_b'),
                 '--out', str(tmp_path / 'demo'), '-q']) == 0
    out = capsys.readouterr().out
    assert 'rerun' in out and 'stroke' in out
    assert (tmp_path / 'demo' / 'scenario_b.rrd').exists()
    shutil.rmtree(tmp_path / 'demo')


def test_stroke_summaries_recorded_in_output_bag(processed):
    with AnyReader([processed.bag]) as reader:
        conns = [c for c in reader.connections if c.topic == '/strokes']
        msgs = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(conns)]
    strokes = [m.status[0] for m in msgs if m.status[0].name == 'ergorow/stroke']
    assert len(strokes) == len(processed.strokes)
    for status, summary in zip(strokes, processed.strokes):
        values = {kv.key: kv.value for kv in status.values}
        assert float(values['rate_spm']) == pytest.approx(summary.rate_spm)
        assert float(values['work_j']) == pytest.approx(summary.work_j)
        assert 'peak.thoracolumbar_x_nm' in values


def test_stretcher_topic_gives_residuals(tmp_path):
    from ergorow_ros.bag import BagWriter
    from ergorow_ros.model import joint_loads
    from ergorow_ros.msgs import convert

    streams = synthesize(SynthConfig(strokes=2, seed=8))
    src = write_synth_bag(streams, tmp_path / 'src')
    tr = streams.truth
    loads = joint_loads(tr.q, tr.qd, tr.qdd, tr.seat_fz, tr.handle_fy, tr.handle_fz)
    bag = tmp_path / 'with_stretcher'
    with BagWriter(bag) as writer:
        reader = BagReader(src)
        for name, info in reader.topics.items():
            writer.add_topic(name, info.msgtype, info.qos)
        writer.add_topic('/stretcher/wrench', 'geometry_msgs/msg/WrenchStamped')
        for m in reader.messages():
            writer.write(m.topic, m.data, m.log_time_ns)
        for k, t in enumerate(tr.stamp_ns):
            msg = convert.wrench(int(t), loads.forces[k, 0] + [0.0, 60.0, 0.0],
                                 torque=loads.moments[k, 0])
            writer.write('/stretcher/wrench', convert.encode(msg), int(t) + 2_000_000)
    summary = process_bag(bag, tmp_path / 'out', progress=False, rerun=False)
    r = summary.results.stretcher_residual
    ok = np.isfinite(r).all(axis=1)
    assert ok.mean() > 0.8
    assert np.median(r[ok, 1]) == pytest.approx(60.0, abs=10.0)   # the measured surplus
    assert summary.diagnostics['stretcher']['accepted'] == len(tr.stamp_ns)


def test_reprocessing_an_output_bag_replaces_its_outputs(processed, tmp_path):
    again = process_bag(processed.bag, tmp_path / 'again', progress=False, rerun=False)
    assert again.replaced > 0
    reader = BagReader(again.bag)
    counts = {name: t.message_count for name, t in reader.topics.items()}
    assert counts['/joint_torques'] == len(again.results)
    assert counts['/joint_states'] == processed.inputs['/joint_states']
    assert counts['/diagnostics'] == 1 + len(estimator_updates(again.bag))


def estimator_updates(bag):
    """Update stamps of the estimator's history on /diagnostics (all but the final message)."""
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic == '/diagnostics']
        msgs = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(conns)]
    stamps = []
    for msg in msgs[:-1]:
        (status,) = msg.status
        assert status.name == 'ergorow process: estimator'
        stamps.append(int({kv.key: kv.value for kv in status.values}['update_stamp_ns']))
    return stamps


def test_estimator_history_on_diagnostics(processed):
    """One update per second of stamps from the end of the first 6 s stretch to the end."""
    stamps = np.array(estimator_updates(processed.bag))
    first = int(processed.results.stamp_ns[0])
    assert np.all(np.diff(stamps) == 1_000_000_000) and np.all(stamps % 1_000_000_000 == 0)
    # the first stretch starts at the first sample, at most 0.5 s before the first row
    assert first + 5.5e9 <= stamps[0] < first + 7e9
    assert stamps[-1] > int(processed.results.stamp_ns[-1]) - 1.1e9


def test_final_diagnostics_in_output_bag(processed):
    with AnyReader([processed.bag]) as reader:
        conns = [c for c in reader.connections if c.topic == '/diagnostics']
        msgs = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(conns)]
    assert msgs[-1].status[0].name == 'ergorow process: joint_states'
    status = {s.name: {kv.key: kv.value for kv in s.values} for s in msgs[-1].status}
    joint = status['ergorow process: joint_states']
    assert int(joint['accepted']) == processed.inputs['/joint_states']
    assert 'hip_residual_rms_m' in joint


def test_chosen_bandwidths_in_bag_metadata_and_summary(processed, capsys):
    """custom_data (metadata.yaml read with yaml, the rosbag2 record read with mcap) holds the
    settings and every channel's final window, equal to the summary and on the grid."""
    import json

    import yaml

    from ergorow_ros.offline.commands import print_summary
    from ergorow_ros.stream.pipeline import PipelineConfig

    custom = yaml.safe_load((processed.bag / 'metadata.yaml').read_text())[
        'rosbag2_bagfile_information']['custom_data']
    with open(sorted(processed.bag.glob('*.mcap'))[-1], 'rb') as f:
        records = [m for m in make_reader(f).iter_metadata() if m.name == 'rosbag2']
    recorded = yaml.safe_load(records[-1].metadata['serialized_metadata'])['custom_data']
    assert recorded == custom
    settings = json.loads(custom['ergorow.estimator'])
    assert settings['mode'] == 'adaptive' and settings['lag_s'] is None and settings['order'] == 4
    channels = json.loads(custom['ergorow.bandwidths'])
    assert set(channels) == {f'q{k}' for k in range(1, 9)} | {'handle_fy', 'handle_fz', 'seat_fz'}
    assert channels == processed.bandwidths
    grid = PipelineConfig.adaptive_offline().filt
    for name, c in channels.items():
        k = grid.grid_index(c['window_s'])
        # on the grid, to the 6 decimals stored
        assert c['window_s'] == pytest.approx(grid.grid_window(k), abs=5e-7), name
        assert c['state'] == 'on_target', name
        # planar arms: q6 = q8 = 0 exactly, no noise; every other channel is noisy
        assert (c['noise_std'] == 0) == (name in ('q6', 'q8')), name
    # the arm group shares one window (ARM_GROUP; the constant q6, q8 of planar arms are
    # idle: any window fits them exactly)
    assert channels['q5']['window_s'] == channels['q7']['window_s']
    print_summary(processed)
    out = capsys.readouterr().out
    rows = {row.split()[0]: row.split()[1:] for row in out.splitlines()
            if row.strip().startswith(('channel', 'window s'))}
    assert [float(v) for v in rows['window'][1:]] == pytest.approx(
        [channels[n]['window_s'] for n in rows['channel']], abs=5e-4)


def test_chosen_bandwidths_on_the_rerun_timeline(processed):
    """estimator/window_s/<channel> in the .rrd (rerun SDK): ten values per second of the
    rows' stamps, equal to the windows the rows were estimated with."""
    from rerun.chunk import RrdReader

    values = {}
    for chunk in RrdReader(processed.rrd).stream():
        if chunk.entity_path.startswith('/estimator/window_s/') and not chunk.is_static:
            batch = chunk.to_record_batch()
            t = batch.column('ros_time').cast('int64').to_numpy()
            v = np.array(batch.column('Scalars:scalars').to_pylist(), dtype=float)[:, 0]
            values.setdefault(chunk.entity_path.rsplit('/', 1)[1], []).append((t, v))
    assert set(values) == set(processed.windows)
    stamps = processed.results.stamp_ns
    for name, parts in values.items():
        t = np.concatenate([p[0] for p in parts])
        v = np.concatenate([p[1] for p in parts])
        order = np.argsort(t)
        t, v = t[order], v[order]
        assert np.all(np.diff(t // 100_000_000) == 1)       # the first row of each 0.1 s
        k = np.searchsorted(stamps, t)
        assert np.array_equal(stamps[k], t)
        np.testing.assert_array_equal(v, processed.windows[name][k])
    q1 = processed.windows['q1']
    assert q1.shape == stamps.shape and np.all((q1 >= 0.025) & (q1 <= 0.8))


def _message_by_message(bag: Path, config):
    """The rows of the old offline path, the reference: mcap's own log-time-ordered reader,
    rclpy's ``deserialize_message`` and the field readers per message, one sample at a time
    into the queue, the same 0.5 s chunks of log time."""
    from mcap.reader import SeekingReader

    from ergorow_ros.bag.reader import BagMessage
    from ergorow_ros.msgs import convert
    from ergorow_ros.offline.process import _chunks, find_namespace
    from ergorow_ros.stream.feed import InputCounters, InputQueue
    from ergorow_ros.stream.pipeline import STREAMS, Pipeline
    from ergorow_ros.stream.results import Results

    reader = BagReader(bag)
    roles = {f'{find_namespace(reader.topics)}/{t}': t for t in convert.INPUT_TOPICS}
    messages = []
    for scan in reader.scans:
        names = {cid: (ch.topic, scan.schemas[ch.schema_id].name)
                 for cid, ch in scan.channels.items()}
        with open(scan.path, 'rb') as f:
            messages += [BagMessage(*names[ch.id], m.log_time, m.data)
                         for _, ch, m in SeekingReader(f, validate_crcs=True).iter_messages()]
    assert messages == list(reader.messages())     # the chunk-by-chunk reader: same order
    pipeline = Pipeline(config)
    queue, counters = InputQueue(), {s: InputCounters() for s in STREAMS}
    parts = []
    for chunk in _chunks(iter(messages)):
        for msg in chunk:
            if msg.topic in roles:
                stream, fields = convert.INPUT_SAMPLES[roles[msg.topic]]
                queue.add(stream, fields(convert.decode(msg.data, msg.msgtype)),
                          msg.log_time_ns)
        queue.feed(pipeline, counters)
        parts.append(pipeline.pop())
    parts.append(pipeline.flush())
    return Results.concatenate(parts)


@pytest.mark.parametrize('name', ['scenario_a', 'scenario_b'])
def test_batch_decoding_gives_the_rows_of_message_by_message_decoding(name, tmp_path):
    """Bit for bit: both decoders read the same IEEE doubles and stamps from the same bytes,
    and the pipeline sees the same samples, arrival times and chunks."""
    from ergorow_ros.stream.pipeline import PipelineConfig

    config = PipelineConfig.offline()
    reference = _message_by_message(ROOT / 'bags' / name, config)
    got = process_bag(ROOT / 'bags' / name, tmp_path, config=config, rerun=False,
                      progress=False).results
    assert len(got) == len(reference) > 1000
    for key, value in vars(reference).items():
        np.testing.assert_array_equal(getattr(got, key), value, err_msg=f'{name}: {key}')


def test_rows_not_kept_by_default_cli_path(processed, tmp_path):
    """keep_results=False keeps no row, counts them, and gives the same cycle table: the
    online mean differs from phase_profile over all rows only by the float rounding of
    stamps near 1.7e18 ns (256 ns steps) against another origin, far below 1e-3 N m."""
    from ergorow_ros.analytics import phase_profile

    lean = process_bag(ROOT / 'bags' / 'scenario_a', tmp_path, rerun=False, progress=False,
                       keep_results=False)
    assert len(lean.results) == 0 and lean.rows == len(processed.results)
    assert [s.index for s in lean.strokes] == [s.index for s in processed.strokes]
    full = phase_profile(processed.results.stamp_ns, processed.results.torques,
                         processed.strokes).mean
    np.testing.assert_allclose(lean.cycle_torques, full, rtol=0, atol=1e-3)


def test_cli_many_bags_in_parallel_with_exit_status(tmp_path):
    junk = tmp_path / 'junk'
    junk.mkdir()
    (junk / 'junk_0.mcap').write_bytes(b'not an mcap file')
    out = tmp_path / 'out'
    run = subprocess.run([str(BIN / 'ergorow'), 'process', str(ROOT / 'bags' / 'scenario_a'),
                          str(ROOT / 'bags' / 'scenario_b'), str(junk), '-o', str(out),
                          '-j', '2', '-q', '--no-rerun'], capture_output=True, text=True,
                         timeout=300)
    assert run.returncode == 1, run.stderr            # partial: one of three unusable
    lines = run.stdout.splitlines()
    assert sum(line.startswith('ok ') for line in lines) == 2
    assert any(line.startswith('unusable') and 'junk' in line for line in lines)
    assert lines[-1] == '3 bags: 2 ok, 0 partial, 1 unusable; exit status 1'
    for name in ('scenario_a', 'scenario_b'):
        assert (out / name / 'metadata.yaml').is_file()


def test_exit_status_of_many_bags():
    from ergorow_ros.offline.batch import Outcome, exit_status

    ok, partial, unusable = Outcome.OK, Outcome.PARTIAL, Outcome.UNUSABLE
    assert exit_status([ok, ok]) == 0
    assert exit_status([ok, partial]) == 1
    assert exit_status([ok, unusable]) == 1
    assert exit_status([unusable, unusable]) == 2
    assert exit_status([]) == 2


def test_a_header_nanosec_of_1e9_is_an_invalid_stamp_rejection_as_in_the_node(tmp_path):
    """A joint state whose header nanosec is 1.5e9 is refused as ``rejected.invalid_stamp``
    (the node's accounting, test_node_faults.py), not counted as undecodable; an undecodable
    message still is. Both cost no row of the valid messages around them."""
    from ergorow_ros.bag import BagWriter
    from ergorow_ros.msgs import convert

    src = write_synth_bag(synthesize(SynthConfig(strokes=2, seed=3)), tmp_path / 'src')
    bag = tmp_path / 'bad'
    reader = BagReader(src)
    joints = list(reader.messages(topics=['/joint_states']))
    with BagWriter(bag) as writer:
        for name, info in reader.topics.items():
            writer.add_topic(name, info.msgtype, info.qos)
        for m in reader.messages():
            writer.write(m.topic, m.data, m.log_time_ns)
            if m.log_time_ns == joints[100].log_time_ns and m.topic == '/joint_states':
                msg = convert.decode(m.data, m.msgtype)
                msg.header.stamp.nanosec = 1_500_000_000
                writer.write(m.topic, convert.encode(msg), m.log_time_ns)
                writer.write(m.topic, b'\x00\x01\x00\x00\x07', m.log_time_ns)
    clean = process_bag(src, tmp_path / 'clean', progress=False, rerun=False)
    summary = process_bag(bag, tmp_path / 'out', progress=False, rerun=False)
    js = summary.diagnostics['joint_states']
    assert js['rejected.invalid_stamp'] == 1
    assert summary.decode_errors == 1  # the 5 bytes: undecodable
    assert summary.rows == clean.rows and summary.torque_rows == clean.torque_rows
