"""The stream pipeline on synthetic scenarios: accuracy, chunking, input modes, bad input."""

import dataclasses
from pathlib import Path
import sys

import numpy as np
import pytest

from ergorow_ros.errors import ParameterError
from ergorow_ros.estimation.config import LocalPolyFilter
from ergorow_ros.model import hand_position, paper_params, paper_torques
from ergorow_ros.stream.inputs import InputConfig
from ergorow_ros.stream.pipeline import Pipeline, PipelineConfig
from ergorow_ros.stream.results import Results
from ergorow_ros.stream.sync import SyncFlag
from ergorow_ros.synth import SynthConfig, noiseless, synthesize
from ergorow_ros.topics import GENERALIZED_NAMES

sys.path.insert(0, str(Path(__file__).parent))
from tolerances import assert_results_close, results_atols

P = paper_params()


@pytest.fixture(scope='module')
def clean():
    return synthesize(noiseless(SynthConfig(strokes=2, kin_rate_hz=200, handle_rate_hz=1000,
                                            seat_rate_hz=1000)))


@pytest.fixture(scope='module')
def noisy():
    return synthesize(SynthConfig(strokes=2, seed=3))


def forces(s):
    zh, zs = np.zeros_like(s.handle_fy), np.zeros_like(s.seat_fz)
    return (np.stack([zh, s.handle_fy, s.handle_fz], 1), np.stack([zs, zs, s.seat_fz], 1))


def run_batch(s, config=None, names=None, position=None):
    pipe = Pipeline(config)
    pipe.push_joint_states(s.joint_stamp_ns, names or s.joint_names,
                           s.joint_position if position is None else position)
    handle, seat = forces(s)
    pipe.push_handle(s.handle_stamp_ns, 'ergometer', handle)
    pipe.push_seat(s.seat_stamp_ns, 'ergometer', seat)
    return pipe, pipe.flush()


def arrival_order(s):
    """Messages as a live node would receive them: merged by stamp."""
    handle, seat = forces(s)
    msgs = [(t, 0, k) for k, t in enumerate(s.joint_stamp_ns)]
    msgs += [(t, 1, k) for k, t in enumerate(s.handle_stamp_ns)]
    msgs += [(t, 2, k) for k, t in enumerate(s.seat_stamp_ns)]
    return sorted(msgs), handle, seat


def run_streaming(s, config=None, skip=()):
    pipe = Pipeline(config)
    parts = []
    msgs, handle, seat = arrival_order(s)
    for t, kind, k in msgs:
        if (kind, k) in skip:
            continue
        if kind == 0:
            pipe.push_joint_state(int(t), s.joint_names, s.joint_position[k])
            parts.append(pipe.pop())
        elif kind == 1:
            pipe.push_handle(int(t), 'ergometer', handle[k])
        else:
            pipe.push_seat(int(t), 'ergometer', seat[k])
    parts.append(pipe.flush())
    return pipe, Results.concatenate(parts)


def truth_at(s, stamps):
    idx = np.searchsorted(s.truth.stamp_ns, stamps)
    assert np.array_equal(s.truth.stamp_ns[idx], stamps)
    return idx


def test_clean_data_reproduces_ground_truth(clean):
    # a short window (60 ms at 200 Hz): on noiseless data only the cubic's bias remains,
    # ~window^2 q'''''/... largest at the fast arm swings (qdd5, qdd7 reach 90 rad/s^2)
    _, res = run_batch(clean, PipelineConfig(filt=LocalPolyFilter(0.06, 3, None)))
    assert len(res) > 0.95 * len(clean.truth.stamp_ns)
    idx = truth_at(clean, res.stamp_ns)
    tr = clean.truth
    np.testing.assert_allclose(res.q, tr.q[idx], atol=2e-3)
    np.testing.assert_allclose(res.qd, tr.qd[idx], atol=0.15)
    err = np.abs(res.torques - tr.torques[idx])
    assert np.percentile(err, 95) < 10.0 and err.max() < 16.0
    assert np.abs(res.handle_fy - tr.handle_fy[idx]).max() < 1.0
    np.testing.assert_allclose(res.torques, paper_torques(res.q, res.qd, res.qdd, res.seat_fz,
                                                          res.handle_fy, res.handle_fz))
    # outputs are stamped with the kinematic samples they describe
    assert set(res.stamp_ns) <= set(clean.joint_stamp_ns)
    assert res.moments.shape == (len(res), 8, 3)


def rounding_atols(res, s, config=None):
    """Bounds for two routes that differ only in how the estimator's sums are associated."""
    rates = [1e9 / np.median(np.diff(t)) for t in (s.joint_stamp_ns, s.handle_stamp_ns,
                                                  s.seat_stamp_ns)]
    return results_atols(res, (config or PipelineConfig()).filt, P, *rates)


def test_streaming_per_message_equals_one_batch(noisy):
    _, batch = run_batch(noisy)
    _, stream = run_streaming(noisy)
    np.testing.assert_array_equal(stream.stamp_ns, batch.stamp_ns)
    # one window per pop against blocks of padded windows: equal up to the estimator's
    # rounding, carried through the model (tolerances.py)
    assert_results_close(stream, batch, rounding_atols(batch, noisy))


def test_generalized_and_anatomical_inputs_agree(clean):
    """q1..q8 published directly gives the same results as the anatomical inputs."""
    _, anat = run_batch(clean)
    q = clean.truth.q
    _, gen = run_batch(clean, names=list(GENERALIZED_NAMES), position=q)
    np.testing.assert_array_equal(gen.stamp_ns, anat.stamp_ns)
    np.testing.assert_allclose(gen.torques, anat.torques, atol=1e-4)  # rounding x 1/dt^2


def test_name_map_adapts_sensor_names(clean):
    renamed = ['enc_' + n for n in clean.joint_names]
    cfg = PipelineConfig(inputs=InputConfig(name_map={r: n for r, n in
                                                      zip(renamed, clean.joint_names)}))
    _, mapped = run_batch(clean, config=cfg, names=renamed)
    _, plain = run_batch(clean)
    np.testing.assert_allclose(mapped.torques, plain.torques)


def test_online_lag_agrees_with_offline_up_to_the_lag(clean):
    offline = PipelineConfig(filt=LocalPolyFilter(0.12, 3, None))
    online = PipelineConfig(filt=LocalPolyFilter(0.12, 3, 0.03))
    _, off = run_batch(clean, offline)
    pipe, on = run_batch(clean, online)
    assert pipe.lag_s == pytest.approx(0.03)
    common, i_on, i_off = np.intersect1d(on.stamp_ns, off.stamp_ns, return_indices=True)
    assert len(common) > 0.9 * len(off)
    # clean data: both estimate the same signal; they differ only by the bias of the lagged
    # (asymmetric) window against the centred one, largest at the fast arm swings
    np.testing.assert_allclose(on.q[i_on], off.q[i_off], atol=8e-3)
    err = np.abs(on.torques[i_on] - off.torques[i_off])
    assert np.percentile(err, 90) < 12.0
    idx = truth_at(clean, common)
    for res, i in ((on, i_on), (off, i_off)):
        assert np.percentile(np.abs(res.torques[i] - clean.truth.torques[idx]), 90) < 9.0


def test_bad_messages_are_counted_and_spare_valid_data(noisy):
    s = noisy
    _, reference = run_streaming(s)
    pipe = Pipeline()
    parts = []
    msgs, handle, seat = arrival_order(s)
    bad_every = 97
    for n, (t, kind, k) in enumerate(msgs):
        t = int(t)
        if kind == 0:
            if n % bad_every == 0:
                pipe.push_joint_state(t + 1, ['ankle', 'knee'], [0.1, 0.2])            # names
                pipe.push_joint_state(t + 2, s.joint_names, s.joint_position[k][:3])   # length
                pipe.push_joint_state(t + 3, s.joint_names, np.full(7, np.nan))        # NaN
                pipe.push_joint_state(0, s.joint_names, s.joint_position[k])           # zero
                pipe.push_handle(t, 'base_link', handle[k % len(handle)])              # frame
            pipe.push_joint_state(t, s.joint_names, s.joint_position[k])
            if n % bad_every == 0 and k > 2:
                pipe.push_joint_state(t - 5_000_000, s.joint_names, s.joint_position[k])  # back
            parts.append(pipe.pop())
        elif kind == 1:
            pipe.push_handle(t, 'ergometer', handle[k])
        else:
            pipe.push_seat(t, 'ergometer', seat[k])
    parts.append(pipe.flush())
    res = Results.concatenate(parts)
    np.testing.assert_array_equal(res.stamp_ns, reference.stamp_ns)
    np.testing.assert_allclose(res.torques, reference.torques, rtol=1e-9, atol=1e-8)
    diag = pipe.diagnostics()
    js = diag['joint_states']
    for key in ('rejected.unknown_names', 'rejected.length_mismatch', 'rejected.nonfinite',
                'rejected.zero_stamp', 'rejected.backwards_stamp'):
        assert js[key] > 0, key
    assert diag['handle']['rejected.wrong_frame'] > 0


def test_stalled_force_stream_gives_flagged_rows_then_recovers(noisy):
    s = noisy
    t0 = s.joint_stamp_ns[0]
    stall = (s.seat_stamp_ns > t0 + 1.0e9) & (s.seat_stamp_ns < t0 + 2.5e9)
    skip = {(2, k) for k in np.flatnonzero(stall)}
    _, res = run_streaming(s, skip=skip)
    stalled = (res.flags & (SyncFlag.SEAT_STALLED | SyncFlag.SEAT_MISSING)) != 0
    assert stalled.any()
    assert np.all(np.isnan(res.seat_fz[stalled]))
    # the seat force enters rows 2 and 3 of equation (4): only T1..T3 are lost
    assert np.all(np.isnan(res.torques[stalled][:, :3]))
    assert np.isfinite(res.torques[stalled][:, 3:]).all()
    after = res.stamp_ns > t0 + 3.0e9
    assert np.isfinite(res.torques[after]).all()
    assert np.isfinite(res.q).all()


def test_unreachable_handle_is_rejected_with_reason(clean):
    pos = clean.joint_position.copy()
    pos[100:105, 5] += 0.5                      # handle 0.5 m beyond reach
    pipe, res = run_batch(clean, position=pos)
    assert pipe.diagnostics()['joint_states']['rejected.unreachable_pose'] == 5
    assert np.isfinite(res.torques).all()
    assert not set(clean.joint_stamp_ns[100:105]) & set(res.stamp_ns)


def test_two_d_representation_and_paper_only(clean):
    cfg = PipelineConfig(representation='2d', formulations=('paper',))
    _, res = run_batch(clean, cfg)
    assert res.moments.shape[1] == 0
    np.testing.assert_array_equal(res.torques[:, [5, 7]], 0.0)


def test_results_concatenate_preserves_rows(clean):
    _, res = run_batch(clean)
    half = len(res) // 2
    parts = [Results(**{f.name: getattr(res, f.name)[sl] for f in dataclasses.fields(Results)})
             for sl in (slice(0, half), slice(half, None))]
    joined = Results.concatenate(parts)
    np.testing.assert_array_equal(joined.torques, res.torques)
    y7 = hand_position(res.q, P)[:, 1]
    assert y7.max() == pytest.approx(0.20, abs=0.01)


def test_stretcher_residual_against_newton_euler_ankle_load(clean):
    """A stretcher measuring exactly the predicted load gives ~0 residual; an offset shows."""
    from ergorow_ros.model import joint_loads

    s = clean
    tr = s.truth
    loads = joint_loads(tr.q, tr.qd, tr.qdd, tr.seat_fz, tr.handle_fy, tr.handle_fz)
    force, moment = loads.forces[:, 0], loads.moments[:, 0]
    offset = np.array([0.0, 40.0, -25.0])
    for extra, expected in ((np.zeros(3), np.zeros(3)), (offset, offset)):
        pipe = Pipeline(PipelineConfig(filt=LocalPolyFilter(0.06, 3, None)))
        pipe.push_joint_states(s.joint_stamp_ns, s.joint_names, s.joint_position)
        handle, seat = forces(s)
        pipe.push_handle(s.handle_stamp_ns, 'ergometer', handle)
        pipe.push_seat(s.seat_stamp_ns, 'ergometer', seat)
        pipe.push_stretcher(tr.stamp_ns, 'ergometer', force + extra, moment)
        res = pipe.flush()
        r = res.stretcher_residual
        assert r.shape == (len(res), 6)
        ok = np.isfinite(r).all(axis=1)
        assert ok.mean() > 0.9
        # the filter's bias on the fast arm swings bounds the residual of exact data
        np.testing.assert_allclose(np.median(r[ok, :3], axis=0), expected, atol=3.0)
        assert np.percentile(np.abs(r[ok, 3]), 90) < 15.0
    assert 'stretcher' in pipe.diagnostics()


def test_clock_jump_resets_instead_of_rejecting_everything(noisy):
    """A looped replay: the second pass repeats the first pass's stamps and is processed."""
    s = noisy
    handle, seat = forces(s)
    pipe = Pipeline()
    parts = []
    for _ in range(2):
        pipe.push_joint_states(s.joint_stamp_ns, s.joint_names, s.joint_position)
        pipe.push_handle(s.handle_stamp_ns, 'ergometer', handle)
        pipe.push_seat(s.seat_stamp_ns, 'ergometer', seat)
        parts.append(pipe.pop())
    parts.append(pipe.flush())
    res = Results.concatenate(parts)
    _, once = run_batch(s)
    assert pipe.clock_jumps == 1
    assert pipe.diagnostics()['joint_states']['rejected.backwards_stamp'] == 0
    assert len(res) >= 2 * len(once) - 50
    np.testing.assert_allclose(res.torques[-len(once):], once.torques, rtol=0,
                               atol=rounding_atols(once, s)['torques'])


def test_explicit_reset_keeps_counters(noisy):
    pipe, _ = run_batch(noisy)
    accepted = pipe.diagnostics()['joint_states']['accepted']
    pipe.reset()
    pipe.push_joint_state(int(noisy.joint_stamp_ns[0]), noisy.joint_names,
                          noisy.joint_position[0])
    assert pipe.diagnostics()['joint_states']['accepted'] == accepted + 1


def test_nan_elbow_angle_costs_only_the_residual(clean):
    pos = clean.joint_position.copy()
    elbow = list(clean.joint_names).index('elbow')
    pos[50:60, elbow] = np.nan
    pipe, res = run_batch(clean, position=pos)
    _, ref = run_batch(clean)
    np.testing.assert_array_equal(res.stamp_ns, ref.stamp_ns)
    np.testing.assert_allclose(res.torques, ref.torques)
    assert pipe.diagnostics()['joint_states']['rejected'] == 0


def test_bad_force_shapes_raise_shape_errors():
    from ergorow_ros.errors import ShapeError

    pipe = Pipeline()
    with pytest.raises(ShapeError, match=r'handle force must have shape \(1, 3\)'):
        pipe.push_handle(1, 'ergometer', [0.0, -500.0])
    with pytest.raises(ShapeError, match='seat force'):
        pipe.push_seat(np.array([1, 2]), 'ergometer', np.zeros((2, 4)))
    with pytest.raises(ShapeError, match='stretcher torque'):
        pipe.push_stretcher(1, 'ergometer', np.zeros(3), np.zeros(2))


def test_clock_jump_inside_a_chunk_and_in_arrival_order(noisy):
    """A loop boundary inside 0.3 s chunks (as offline), and message by message: one jump,
    the second pass equal to the first."""
    s = noisy
    _, once = run_batch(s)
    msgs, handle, seat = arrival_order(s)
    looped = msgs + msgs
    for chunk in (97, 1):               # messages per chunk: ~0.3 s of data, or one
        pipe = Pipeline()
        parts = []
        for lo in range(0, len(looped), chunk):
            part = looped[lo:lo + chunk]
            for kind, push, values, names in (
                    (0, pipe.push_joint_states, s.joint_position, s.joint_names),
                    (1, pipe.push_handle, handle, 'ergometer'),
                    (2, pipe.push_seat, seat, 'ergometer')):
                rows = [(t, k) for t, kd, k in part if kd == kind]
                if rows:
                    push(np.array([t for t, _ in rows], dtype=np.int64), names,
                         values[[k for _, k in rows]])
            parts.append(pipe.pop())
        parts.append(pipe.flush())
        res = Results.concatenate(parts)
        assert pipe.clock_jumps == 1, chunk
        np.testing.assert_allclose(res.torques[-len(once):], once.torques, rtol=0,
                                   atol=rounding_atols(once, s)['torques'],
                                   err_msg=f'{chunk} messages per chunk')


def test_duplicate_names_and_chunk_length_mismatch_are_counted_per_sample(clean):
    pipe = Pipeline()
    names = list(clean.joint_names)
    pipe.push_joint_states(clean.joint_stamp_ns[:4], [*names[:-1], names[0]],
                           clean.joint_position[:4])
    pipe.push_joint_states(clean.joint_stamp_ns[:5], names, clean.joint_position[:3])
    js = pipe.diagnostics()['joint_states']
    assert js['rejected.duplicate_names'] == 4
    assert js['rejected.length_mismatch'] == 5


def test_a_sensor_reporting_the_force_on_the_hands_is_negated_once_at_the_input(noisy):
    # DESIGN section 1: the pipeline works with the rower's force on the handle; a sensor
    # that reports the handle's force on the hands gives the same results from negated data
    _, ref = run_batch(noisy)
    pipe = Pipeline(PipelineConfig(inputs=InputConfig(handle_force_sense='on_hands')))
    pipe.push_joint_states(noisy.joint_stamp_ns, noisy.joint_names, noisy.joint_position)
    handle, seat = forces(noisy)
    pipe.push_handle(noisy.handle_stamp_ns, 'ergometer', -handle)
    pipe.push_seat(noisy.seat_stamp_ns, 'ergometer', seat)
    got = pipe.flush()
    assert len(got) == len(ref) > 0
    # negation is exact in floating point and the rest of the computation is the same
    np.testing.assert_array_equal(got.handle_fy, ref.handle_fy)
    np.testing.assert_array_equal(got.torques, ref.torques)
    np.testing.assert_array_equal(got.moments, ref.moments)
    with pytest.raises(ParameterError, match='handle_force_sense'):
        InputConfig(handle_force_sense='on_feet')


def test_pop_all_computes_the_models_of_several_pipelines_at_once_bit_for_bit():
    from ergorow_ros.stream.pipeline import pop_all
    from ergorow_ros.synth import SynthConfig, synthesize

    def feed(pipe, s, lo, hi):
        k = (s.joint_stamp_ns >= lo) & (s.joint_stamp_ns < hi)
        pipe.push_joint_states(s.joint_stamp_ns[k], s.joint_names, s.joint_position[k])
        for t, fy, fz, fs in ((s.handle_stamp_ns, s.handle_fy, s.handle_fz, None),
                              (s.seat_stamp_ns, None, None, s.seat_fz)):
            j = (t >= lo) & (t < hi)
            if fs is None:
                pipe.push_handle(t[j], 'ergometer', np.stack(
                    [np.zeros(j.sum()), fy[j], fz[j]], axis=1))
            else:
                pipe.push_seat(t[j], 'ergometer', np.stack(
                    [np.zeros(j.sum()), np.zeros(j.sum()), fs[j]], axis=1))

    sessions = [synthesize(SynthConfig(strokes=1, seed=k)) for k in range(3)]
    configs = [PipelineConfig(), PipelineConfig(), PipelineConfig(formulations=('paper',))]
    alone = [Pipeline(c) for c in configs]
    together = [Pipeline(c) for c in configs]
    t0 = min(int(s.joint_stamp_ns[0]) for s in sessions)
    rows = np.zeros(3, dtype=int)
    for step in range(0, 2_500_000_000, 100_000_000):
        for pipes in (alone, together):
            for pipe, s in zip(pipes, sessions, strict=True):
                feed(pipe, s, t0 + step, t0 + step + 100_000_000)
        one = [p.pop() for p in alone]
        all_ = pop_all(together)
        for a, b in zip(one, all_, strict=True):
            for name in ('stamp_ns', 'torques', 'moments', 'flags', 'q'):
                np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
        rows += [len(r) for r in one]
        assert all_[2].moments.shape[1] == 0
    assert (rows > 150).all()
