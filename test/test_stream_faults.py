"""Bad input at the pipeline level (issue 13): looped replays, stamp outliers, implausible
values, layout switches and unbounded caches, on real Pipeline and StrokeTracker objects.

The rule throughout: the valid data around a bad sample give exactly the rows that the
valid data alone give, and the bad sample is counted with its reason in
``Pipeline.diagnostics()``.
"""

from dataclasses import fields, replace
import gc
from pathlib import Path
import tracemalloc

import numpy as np
import pytest

from ergorow_ros.bag import BagReader
from ergorow_ros.errors import StampError
from ergorow_ros.estimation import localpoly
from ergorow_ros.model import hand_position, paper_params
from ergorow_ros.msgs import convert
from ergorow_ros.stream import plausibility as plaus
from ergorow_ros.stream.clock import CUTOVER, ClockJumps, stamp_ns
from ergorow_ros.stream.feed import InputCounters, InputQueue
from ergorow_ros.stream.layouts import LAYOUT_CACHE_SIZE
from ergorow_ros.stream.pipeline import STREAMS, Pipeline, PipelineConfig
from ergorow_ros.stream.plausibility import PlausibilityLimits, RowQuality
from ergorow_ros.stream.results import Results
from ergorow_ros.stream.stroke_tracker import StrokeTracker, sessions
from ergorow_ros.synth import SynthConfig, synthesize
from ergorow_ros.topics import GENERALIZED_NAMES

ROOT = Path(__file__).resolve().parents[1]
P = paper_params()
SEC = 1_000_000_000


@pytest.fixture(scope='module')
def synth():
    """Two strokes, joint states at 100 Hz and wrenches at 200 Hz: message by message."""
    return synthesize(SynthConfig(strokes=2, handle_rate_hz=200, seat_rate_hz=200, seed=5))


@pytest.fixture(scope='module')
def reference(synth):
    """The rows of the valid anatomical messages alone, pushed one by one."""
    return run(messages(synth))[1]


@pytest.fixture(scope='module')
def generalized(synth):
    """The same recording with q1..q8 joint states (the exact q), and its rows alone."""
    msgs = messages(synth, GENERALIZED_NAMES, synth.truth.q)
    return msgs, run(msgs)[1]


@pytest.fixture(scope='module')
def strokes4():
    return synthesize(SynthConfig(strokes=4, seed=6))


@pytest.fixture(scope='module')
def bag_messages():
    """The input samples of bags/scenario_a in log-time order, as ``ergorow replay`` sends."""
    out = []
    for msg in BagReader(ROOT / 'bags' / 'scenario_a').messages():
        role = msg.topic.lstrip('/')
        if role in convert.INPUT_SAMPLES:
            stream, decode = convert.INPUT_SAMPLES[role]
            out.append((msg.log_time_ns, stream, decode(convert.decode(msg.data, msg.msgtype))))
    return out


def messages(s, names=None, position=None):
    """(stamp, stream, payload) of synthetic streams merged by stamp, as a node gets them."""
    names = s.joint_names if names is None else tuple(names)
    position = s.joint_position if position is None else position
    out = [(int(t), 'joint_states', (names, position[k]))
           for k, t in enumerate(s.joint_stamp_ns)]
    out += [(int(t), 'handle', np.array([0.0, s.handle_fy[k], s.handle_fz[k]]))
            for k, t in enumerate(s.handle_stamp_ns)]
    out += [(int(t), 'seat', np.array([0.0, 0.0, s.seat_fz[k]]))
            for k, t in enumerate(s.seat_stamp_ns)]
    return sorted(out, key=lambda m: m[0])


def push(pipe, msg):
    t, stream, payload = msg
    if stream == 'joint_states':
        pipe.push_joint_state(t, *payload)
    elif stream == 'stretcher':
        pipe.push_stretcher(t, 'ergometer', payload[:3], payload[3:])
    else:
        getattr(pipe, f'push_{stream}')(t, 'ergometer', payload)


def run(msgs, config=None):
    """Push message by message, pop after every joint state, flush: (pipeline, results)."""
    pipe = Pipeline(config)
    parts = []
    for msg in msgs:
        push(pipe, msg)
        if msg[1] == 'joint_states':
            parts.append(pipe.pop())
    parts.append(pipe.flush())
    return pipe, Results.concatenate(parts)


def assert_same_rows(got, want, exact=True, skip=()):
    np.testing.assert_array_equal(got.stamp_ns, want.stamp_ns)
    for f in fields(Results):
        if f.name in skip:
            continue
        a, b = getattr(got, f.name), getattr(want, f.name)
        if exact:
            np.testing.assert_array_equal(a, b, err_msg=f.name)
        else:
            np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9, err_msg=f.name)


def pipeline_rejections(pipe):
    """Every nonzero ``rejected.<reason>`` and ``flagged.<reason>`` of the diagnostics."""
    return {f'{stream}.{k}': v for stream, d in pipe.diagnostics().items()
            for k, v in d.items()
            if k.startswith(('rejected.', 'flagged.')) and v}


# --- 1. looped replay -----------------------------------------------------------------

def replay(msgs, loops, step_ns, pipe=None, tracker=None, offset_ns=0):
    """Feed ``msgs`` ``loops`` times in steps of ``step_ns`` of log time, as the node does
    (decoded samples queued, pushed in chunks, one pop and tracker push per step). Pass k
    has its stamps moved by ``k * offset_ns`` (0: a looped replay repeats them)."""
    pipe = pipe or Pipeline()
    tracker = tracker or StrokeTracker(pipe.params)
    counters = {s: InputCounters() for s in STREAMS}
    queue = InputQueue()
    parts, summaries = [], []
    for k in range(loops):
        start = None
        for log_ns, stream, sample in msgs:
            if start is None:
                start = log_ns
            if log_ns - start >= step_ns:
                queue.feed(pipe, counters)
                res = pipe.pop()
                parts.append(res)
                summaries += tracker.push(res).summaries
                start = log_ns
            queue.add(stream, (sample[0] + k * offset_ns, *sample[1:]))
        queue.feed(pipe, counters)
    res = pipe.flush()
    parts.append(res)
    summaries += tracker.push(res).summaries
    summaries += tracker.close().summaries
    assert not any(c.callback_errors for c in counters.values())
    return pipe, tracker, Results.concatenate(parts), summaries


def queued(msgs):
    """Synthetic messages as the node's queue holds them: (log time, stream, sample)."""
    return [(t, stream, (t, *payload) if stream == 'joint_states' else (t, 'ergometer', payload))
            for t, stream, payload in msgs]


def summary_values(s):
    """The values of a stroke summary, without its index and stamps."""
    skip = {'index', 'catch_ns', 'finish_ns', 'end_ns', 'catch_onset_ns', 'finish_approach_ns'}
    return {f.name: getattr(s, f.name) for f in fields(s) if f.name not in skip}


def assert_same_summaries(got, want):
    assert len(got) == len(want)
    for a, b in zip(got, want, strict=True):
        va, vb = summary_values(a), summary_values(b)
        for key, value in va.items():
            if isinstance(value, dict):
                assert value.keys() == vb[key].keys()
                np.testing.assert_allclose(list(value.values()), list(vb[key].values()),
                                           rtol=1e-9, atol=1e-9, err_msg=key)
            else:
                np.testing.assert_allclose(value, vb[key], rtol=1e-9, atol=1e-9, err_msg=key)


def test_looped_bag_every_pass_gives_the_rows_and_strokes_of_the_first(bag_messages):
    pipe, tracker, res, summaries = replay(bag_messages, 3, 100_000_000)
    _, _, once, once_summaries = replay(bag_messages, 1, 100_000_000)
    assert pipe.clock_jumps == 2 and tracker.restarts == 2 and not tracker.errors
    assert len(once_summaries) == 4
    epochs = res.row_epoch
    assert sorted(set(epochs.tolist())) == [0, 1, 2]
    for k in range(3):
        # the stamps repeat, so every pass is the single pass, row for row (each pass is
        # flushed at the jump as the single pass is at its end)
        assert_same_rows(res.take(epochs == k), once, exact=False, skip=('epoch',))
        assert_same_summaries(summaries[4 * k:4 * k + 4], once_summaries)
    assert [s.index for s in summaries] == sorted(s.index for s in summaries)
    diag = pipe.diagnostics()
    assert not pipeline_rejections(pipe), pipeline_rejections(pipe)
    assert diag['joint_states']['held_samples'] == 0


def test_looped_synthetic_pass_with_a_clock_reset_back_gives_the_same_values(strokes4):
    """A sensor clock reset: the second pass starts 100 s earlier, not at the same stamps."""
    msgs = queued(messages(strokes4))
    pipe, tracker, res, summaries = replay(msgs, 2, 20_000_000, offset_ns=-100 * SEC)
    assert pipe.clock_jumps == 1
    first, second = res.take(res.row_epoch == 0), res.take(res.row_epoch == 1)
    np.testing.assert_array_equal(second.stamp_ns + 100 * SEC, first.stamp_ns)
    np.testing.assert_allclose(second.torques, first.torques, rtol=1e-9, atol=1e-9)
    half = len(summaries) // 2
    assert half >= 1
    assert_same_summaries(summaries[half:], summaries[:half])


@pytest.mark.parametrize('max_history', [None, 0])
def test_looped_replay_memory_stays_flat(strokes4, max_history):
    """Before issue 13 the tracker kept every result of every pass (its history window
    was measured from the newest stamp, which the loop had moved back)."""
    msgs = queued(messages(strokes4))
    pipe = Pipeline()
    tracker = StrokeTracker(pipe.params, max_history=max_history)
    tracemalloc.start()
    try:
        replay(msgs, 2, 500_000_000, pipe, tracker)      # warm up: caches, first epochs
        localpoly._WEIGHTS.clear()  # the fit-weight memos: bounded (_CACHE_SIZE), not state
        localpoly._WEIGHTS_EACH.clear()
        gc.collect()
        before = tracemalloc.get_traced_memory()[0]
        n_rows = len(replay(msgs, 4, 500_000_000, pipe, tracker)[2])  # the same state later
        localpoly._WEIGHTS.clear()
        localpoly._WEIGHTS_EACH.clear()
        gc.collect()
        grown = tracemalloc.get_traced_memory()[0] - before
    finally:
        tracemalloc.stop()
    # Before the fix the buffer kept every row of every pass, about 450 B per row. What may
    # stay now: the tracker's history of summaries and events (about 6 kB per stroke, none
    # with max_history=0) and numpy's cache of freed small blocks, which tracemalloc counts
    # as allocated (a few kB that vary with the allocation pattern, bounded). A tenth of
    # the leak's rate separates the two by a wide margin either way.
    strokes = 4 * len(strokes4.truth.catch_ns)
    allowed = 0.1 * 450 * n_rows + (6_000 * strokes if max_history is None else 0)
    assert grown < allowed, f'{grown} B over {n_rows} rows and {strokes} strokes'
    assert len(Results.concatenate(tracker._buffer)) < 25 * 100  # history_s at 100 Hz
    if max_history == 0:
        assert not tracker.summaries and not tracker.events


def test_a_failing_tracker_step_counts_and_keeps_going(strokes4, monkeypatch):
    _, res = batch(strokes4, PipelineConfig())
    tracker = StrokeTracker(P)
    import ergorow_ros.stream.stroke_tracker as module

    real = module.stroke_summaries

    def broken(*args):
        raise FloatingPointError('injected')

    monkeypatch.setattr(module, 'stroke_summaries', broken)
    report = tracker.push(res)                            # does not raise
    assert tracker.errors == {'FloatingPointError': 1}
    assert 'injected' in tracker.diagnostics()['stroke_last_error']
    assert report.summaries == []
    monkeypatch.setattr(module, 'stroke_summaries', real)
    again = tracker.push(res)                             # the same rows again: a restart
    assert tracker.restarts == 1 and tracker.diagnostics()['stroke_errors'] == 1
    assert len(again.summaries) == len(StrokeTracker(P).push(res).summaries) > 0


def test_sessions_split_at_epochs_and_stamps_going_back():
    z = np.zeros((6, 8))
    r = Results(np.array([5, 6, 1, 2, 3, 1]), z, z, z, z[:, 0], z[:, 0], z[:, 0], z)
    assert sessions(r, None, None) == [(slice(0, 2), False), (slice(2, 5), True),
                                       (slice(5, 6), True)]
    assert sessions(r.take(slice(0, 2)), 0, 4) == [(slice(0, 2), False)]
    assert sessions(r.take(slice(0, 2)), 0, 5) == [(slice(0, 2), True)]
    assert sessions(r.take(slice(0, 2)), 1, 4) == [(slice(0, 2), True)]


# --- 4. stamps --------------------------------------------------------------------------

def inserted(msgs, k, extra):
    """``msgs`` with ``extra`` messages inserted before message ``k``."""
    return msgs[:k] + list(extra) + msgs[k:]


@pytest.mark.parametrize('shift_s, reason', [(3600.0, 'future_stamp'), (5.0, 'future_stamp'),
                                             (-30.0, 'past_stamp')])
def test_a_single_outlier_stamp_costs_only_itself(synth, reference, shift_s, reason):
    """One outlier on each stream, at different places: rejected, nothing reset."""
    msgs = messages(synth)
    bad = []
    for stream, k in (('joint_states', len(msgs) // 4), ('handle', len(msgs) // 2),
                      ('seat', 3 * len(msgs) // 4)):
        t, _, payload = next(m for m in msgs[k:] if m[1] == stream)
        bad.append((k, (t + round(shift_s * SEC), stream, payload)))
    for k, msg in sorted(bad, key=lambda b: -b[0]):
        msgs = inserted(msgs, k, [msg])
    pipe, got = run(msgs)
    assert_same_rows(got, reference)
    assert pipe.clock_jumps == 0
    assert pipeline_rejections(pipe) == {f'{stream}.rejected.{reason}': 1
                                         for stream in ('joint_states', 'handle', 'seat')}


def test_two_outliers_in_a_row_are_still_outliers(synth, reference):
    msgs = messages(synth)
    want = reference
    k = len(msgs) // 2
    t, _, payload = next(m for m in msgs[k:] if m[1] == 'handle')
    bad = [(t + 3600 * SEC, 'handle', payload), (t + 3600 * SEC + 2_000_000, 'handle', payload)]
    pipe, got = run(inserted(msgs, k, bad))
    assert_same_rows(got, want)
    assert pipeline_rejections(pipe) == {'handle.rejected.future_stamp': 2}


def test_one_stream_jumping_alone_waits_then_cuts_over(synth):
    """Only the joint states jump back (their sensor clock reset): the forces, still on
    the old time, are stale; nothing raises and the epoch changes once."""
    msgs = messages(synth)
    mid = synth.joint_stamp_ns[len(synth.joint_stamp_ns) // 2]
    moved = [(t - 60 * SEC, s, p) if s == 'joint_states' and t > mid else (t, s, p)
             for t, s, p in msgs]
    pipe, res = run(moved)
    assert pipe.clock_jumps == 1
    diag = pipe.diagnostics()
    assert diag['handle']['rejected.stale_after_clock_jump'] > 0
    assert set(res.row_epoch.tolist()) == {0, 1}
    assert np.isfinite(res.take(res.row_epoch == 0).torques).any()


def test_clock_candidates_are_decided_by_their_stream_or_a_second_one():
    def t(*seconds):
        return np.array([round(v * SEC) for v in seconds], dtype=np.int64)

    def kinds(actions):
        return [a if a is CUTOVER else (type(a).__name__, a.stream, len(getattr(a, 't', ())) or
                                        a.count) for a in actions]

    clock = ClockJumps(2.0, confirm_samples=3, wait_s=0.5)
    assert kinds(clock.push('a', t(100, 100.01), np.zeros((2, 1)))) == [('Push', 'a', 2)]
    assert kinds(clock.push('b', t(100, 100.02), np.zeros((2, 1)))) == [('Push', 'b', 2)]
    assert clock.push('a', t(10), np.zeros((1, 1))) == [] and clock.held == 1
    # the second stream going to the same time confirms both at once: every stream that
    # delivered has jumped, so the epoch is cut over and the held samples start the new one
    actions = kinds(clock.push('b', t(10.005), np.zeros((1, 1))))
    assert actions[0] is CUTOVER and sorted(actions[1:]) == [('Push', 'a', 1), ('Push', 'b', 1)]
    # one stream alone: three samples confirm the jump, then it waits for the other...
    assert clock.push('a', t(1.0, 1.01, 1.02), np.zeros((3, 1))) == []
    assert clock.held == 3
    # ...until it holds more than wait_s of its new time: the other has stalled
    assert kinds(clock.push('a', t(1.6), np.zeros((1, 1))))[0] is CUTOVER
    # the other stream's old-epoch samples are then stale
    assert kinds(clock.push('b', t(10.1), np.zeros((1, 1)))) == [('Reject', 'b', 1)]
    # (until the new epoch reaches the old end, anything beyond it is stale)
    assert kinds(clock.push('a', t(500), np.zeros((1, 1)))) == [('Reject', 'a', 1)]
    # an outlier that the data end on is rejected by finish()
    clock = ClockJumps(2.0)
    clock.push('a', t(100, 100.01), np.zeros((2, 1)))
    assert clock.push('a', t(500), np.zeros((1, 1))) == []
    assert [(a.stream, a.reason.value, a.count) for a in clock.finish()] == [
        ('a', 'future_stamp', 1)]


def test_header_stamps_with_nanosec_beyond_a_second_are_refused():
    assert stamp_ns(2, 999_999_999) == 2_999_999_999
    with pytest.raises(StampError, match='nanosec=1000000000') as err:
        stamp_ns(2, 1_000_000_000)
    assert err.value.reason == 'invalid_stamp'
    msg = convert.wrench(5 * SEC, [0.0, -300.0, 0.0])
    msg.header.stamp.nanosec = 4_000_000_000
    decoded = convert.decode(convert.encode(msg), 'geometry_msgs/msg/WrenchStamped')
    with pytest.raises(StampError):
        convert.wrench_fields(decoded)


# --- 2. plausibility --------------------------------------------------------------------

def column(s, name):
    return list(s.joint_names).index(name)


def bad_messages(s, msgs, k, gen_msgs=None):
    """One implausible message per kind, each between valid ones near message ``k``.

    With ``gen_msgs`` (the generalised-coordinate stream) the joint-state faults are q1..q8
    samples, so that a glitch of the trunk is not first an unreachable handle.
    """
    t = next(m[0] for m in msgs[k:] if m[1] == 'joint_states') + 1_000_000
    i = int(np.searchsorted(s.joint_stamp_ns, t))
    out = {
        'force_out_of_range': [(t, 'handle', np.array([0.0, -1e12, 0.0])),
                               (t + 10, 'seat', np.array([0.0, 0.0, -500.0])),
                               (t + 20, 'seat', np.array([0.0, 0.0, 1e5]))],
        'force_rate_out_of_range': [(t, 'handle', np.array([0.0, -1900.0, 0.0]))],
    }
    if gen_msgs is None:
        knee = s.joint_position[i].copy()
        knee[column(s, 'knee')] = 20.0
        out['angle_out_of_range'] = [(t, 'joint_states', (s.joint_names, knee))]
        out['layout_switch'] = [(t, 'joint_states', (GENERALIZED_NAMES, s.truth.q[i]))]
    else:
        q = s.truth.q[i].copy()
        q[2] += 1.0                                   # the pelvis 1 rad off for 1 ms
        out['angle_rate_out_of_range'] = [(t, 'joint_states', (GENERALIZED_NAMES, q))]
        far = s.truth.q[i].copy()
        far[3] = 20.0
        out['angle_out_of_range'] = [(t, 'joint_states', (GENERALIZED_NAMES, far))]
        out['layout_switch'] = [(t, 'joint_states', (s.joint_names, s.joint_position[i]))]
    return out


@pytest.mark.parametrize('layout', ['anatomical', 'generalized'])
def test_implausible_samples_are_rejected_with_their_reason_and_cost_nothing_else(
        synth, reference, generalized, layout):
    """Every kind of implausible message, each at its own place in the valid stream."""
    msgs, want = (messages(synth), reference) if layout == 'anatomical' else generalized
    kinds = bad_messages(synth, msgs, 0, None if layout == 'anatomical' else msgs)
    places = np.linspace(len(msgs) // 8, 7 * len(msgs) // 8, len(kinds)).astype(int)
    expected: dict[str, int] = {}
    bad = []
    for reason, k in zip(kinds, places, strict=True):
        extra = bad_messages(synth, msgs, k, None if layout == 'anatomical' else msgs)[reason]
        bad += extra
        for m in extra:
            key = f'{m[1]}.rejected.{reason}'
            expected[key] = expected.get(key, 0) + 1
    pipe, got = run(sorted(msgs + bad, key=lambda m: m[0]))
    assert_same_rows(got, want)
    assert pipeline_rejections(pipe) == expected
    assert pipe.flagged_rows == 0 and pipe.layout_switches == 0 and pipe.clock_jumps == 0


def test_the_stretcher_force_is_screened_too(synth):
    pipe = Pipeline()
    for t in synth.handle_stamp_ns[:50]:
        pipe.push_stretcher(int(t) + 1, 'ergometer', [0.0, 1e6, 0.0], [0.0, 0.0, 0.0])
    assert pipe.diagnostics()['stretcher']['rejected.force_out_of_range'] == 50


def test_the_handle_must_stay_inside_the_ergometer(synth):
    q = synth.truth.q[:40]
    limits = PlausibilityLimits(handle_y_m=(-1.5, 0.0))       # the catch reaches y7 = 0.2
    keep, counts = plaus.joint_ranges(q, limits, P)
    ahead = hand_position(q, P)[:, 1] > 0.0
    assert ahead.any()
    np.testing.assert_array_equal(keep, ~ahead)
    assert counts == {'handle_out_of_range': int(ahead.sum())}
    assert plaus.joint_ranges(q, PlausibilityLimits(), P)[0].all()


def test_a_step_that_persists_is_accepted_after_the_rate_allows_it():
    screen = plaus.RateScreen([10.0], [0.1], plaus.Implausible.ANGLE_RATE)
    t = np.arange(0, 200) * 10_000_000                  # 100 Hz
    y = np.where(t >= 500_000_000, 2.0, 0.0)[:, None]   # a 2 rad step at 0.5 s
    y[20] = 1.0                                          # and one glitch before it
    keep, counts = screen.screen(t, y)
    # the glitch alone; the step until 10 rad/s * dt + 0.1 reaches 2 rad: dt >= 0.19 s
    assert not keep[20] and keep[:20].all() and keep[21:50].all()
    assert not keep[50:68].any() and keep[68:].all()
    assert counts == {'angle_rate_out_of_range': 1 + 18}
    # chunked screening equals one pass
    again = plaus.RateScreen([10.0], [0.1], plaus.Implausible.ANGLE_RATE)
    parts = [again.screen(t[a:a + 7], y[a:a + 7])[0] for a in range(0, 200, 7)]
    np.testing.assert_array_equal(np.concatenate(parts), keep)


def test_rows_beyond_the_limits_are_marked_not_published_as_valid(synth, reference):
    limits = PlausibilityLimits(torque_nm=300.0)
    msgs = messages(synth)
    plain = reference
    pipe, res = run(msgs, PipelineConfig(plausibility=limits))
    np.testing.assert_array_equal(res.stamp_ns, plain.stamp_ns)
    big = (np.abs(plain.torques) > 300).any(axis=1) | (
        np.linalg.norm(plain.moments, axis=2) > 300).any(axis=1)
    assert big.any()
    np.testing.assert_array_equal(res.quality != 0, big)
    assert (res.quality[big] & RowQuality.TORQUE).all()
    assert np.isnan(res.torques[big]).all() and np.isnan(res.moments[big]).all()
    np.testing.assert_array_equal(res.torques[~big], plain.torques[~big])
    np.testing.assert_array_equal(res.qd, plain.qd)
    assert pipe.diagnostics()['joint_states']['flagged.torque_out_of_range'] == big.sum()
    assert pipe.flagged_rows == big.sum()


def test_row_check_marks_rates_accelerations_and_forces():
    n = 4
    z = np.zeros((n, 8))
    q = np.tile(np.radians([118.2, 73.4, 75.8, 75.8, 30.0, 0.0, 30.0, 0.0]), (n, 1))
    qd, qdd = z.copy(), z.copy()
    qd[1, 2] = 80.0                    # pelvis at 80 rad/s
    qdd[2, 6] = 9000.0                 # forearm at 9000 rad/s^2
    seat = np.array([400.0, 400.0, 400.0, -300.0])
    res = Results(np.arange(1, n + 1), q, qd, qdd, seat, np.full(n, -500.0), np.zeros(n),
                  np.full((n, 8), 10.0), np.zeros((n, 8, 3)), np.zeros(n, np.uint8),
                  np.zeros((n, 0)), np.zeros(n, np.int64), np.zeros(n, np.uint16))
    got, counts = plaus.check_rows(res, PlausibilityLimits(), P)
    assert got.quality.tolist() == [0, RowQuality.ANGLE_RATE, RowQuality.ANGLE_ACCEL,
                                    RowQuality.FORCE]
    assert counts == {'angle_rate_out_of_range': 1, 'angle_accel_out_of_range': 1,
                      'force_out_of_range': 1}
    assert np.isnan(got.qd[1]).all() and np.isfinite(got.qd[[0, 2, 3]]).all()
    assert np.isnan(got.qdd[2]).all() and np.isnan(got.seat_fz[3])
    assert np.isnan(got.torques[1:]).all() and (got.torques[0] == 10.0).all()


def batch(s, config):
    """The whole recording in one push per stream and one flush (fast)."""
    pipe = Pipeline(config)
    pipe.push_joint_states(s.joint_stamp_ns, s.joint_names, s.joint_position)
    z = np.zeros_like(s.handle_fy)
    pipe.push_handle(s.handle_stamp_ns, 'ergometer', np.stack([z, s.handle_fy, s.handle_fz], 1))
    z = np.zeros_like(s.seat_fz)
    pipe.push_seat(s.seat_stamp_ns, 'ergometer', np.stack([z, z, s.seat_fz], 1))
    return pipe, pipe.flush()


@pytest.mark.parametrize('scenario', ['A', 'B'])
@pytest.mark.parametrize('rates', [(100, 500, 4), (200, 1000, 3), (1000, 1000, 2)])
def test_valid_data_is_plausible_and_unchanged(scenario, rates):
    """Both scenarios, low to high rates, online and offline filters: nothing is flagged,
    and the results equal those of a pipeline without checks, bit for bit."""
    s = synthesize(SynthConfig(scenario=scenario, strokes=rates[2], kin_rate_hz=rates[0],
                               handle_rate_hz=rates[1], seat_rate_hz=rates[1], seed=7))
    for config in (PipelineConfig(), PipelineConfig.offline()):
        pipe, res = batch(s, config)
        _, unchecked = batch(s, replace(config, plausibility=None))
        assert not pipeline_rejections(pipe), pipeline_rejections(pipe)
        assert pipe.flagged_rows == 0 and not res.quality.any()
        assert_same_rows(res, unchecked)


def test_limits_are_validated():
    with pytest.raises(ValueError, match='knee_rad'):
        PlausibilityLimits(knee_rad=(2.0, 1.0))
    with pytest.raises(ValueError, match='torque_nm'):
        PlausibilityLimits(torque_nm=-1.0)
    with pytest.raises(ValueError, match='seat_force_min_n'):
        PlausibilityLimits(seat_force_min_n=10.0)
    assert PlausibilityLimits().seat_force_max_n(P) == pytest.approx(3 * 70.3 * 9.81)


def test_a_real_layout_switch_restarts_the_kinematics_once(synth):
    """Anatomical angles, then q1..q8 from the middle on: one switch, no window mixes the
    two, the torques after it are those of the generalised input alone."""
    s = synth
    mid = len(s.joint_stamp_ns) // 2
    t_mid = int(s.joint_stamp_ns[mid])
    anat = [m for m in messages(s) if not (m[1] == 'joint_states' and m[0] >= t_mid)]
    gen = [m for m in messages(s, GENERALIZED_NAMES, s.truth.q)
           if m[1] == 'joint_states' and m[0] >= t_mid]
    pipe, res = run(sorted(anat + gen, key=lambda m: m[0]))
    assert pipe.layout_switches == 1
    assert pipeline_rejections(pipe) == {}
    assert pipe.diagnostics()['joint_states']['resets'] >= 1
    before, after = res.stamp_ns < t_mid, res.stamp_ns > t_mid
    assert before.sum() > 100 and after.sum() > 100
    # no row is estimated across the switch: the window (0.2 s) of each side stays inside
    window = PipelineConfig().filt.window_s * 1e9
    gap = res.stamp_ns[after][0] - res.stamp_ns[before][-1]
    assert gap >= window - 2 * 10_000_000
    assert np.isfinite(res.torques[after]).all() and pipe.flagged_rows == 0


# --- 5. bounded layout cache ----------------------------------------------------------------

def test_ten_thousand_random_name_sets_cost_bounded_memory(synth):
    rng = np.random.default_rng(0)
    pipe = Pipeline()
    pipe.push_joint_states(synth.joint_stamp_ns[:50], synth.joint_names,
                           synth.joint_position[:50])
    names = [[f'j{v}' for v in rng.integers(0, 1 << 40, 7)] for _ in range(10_000)]
    for n in names[:LAYOUT_CACHE_SIZE]:                  # fill the cache once
        pipe.push_joint_state(1, n, np.zeros(7))
    tracemalloc.start()
    try:
        before = tracemalloc.take_snapshot()
        for k, n in enumerate(names[LAYOUT_CACHE_SIZE:]):
            pipe.push_joint_state(int(synth.joint_stamp_ns[50]) + k, n, np.zeros(7))
        after = tracemalloc.take_snapshot()
    finally:
        tracemalloc.stop()
    grown = sum(s.size_diff for s in after.compare_to(before, 'filename'))
    assert grown < 64_000, grown
    assert len(pipe._layouts) == LAYOUT_CACHE_SIZE
    js = pipe.diagnostics()['joint_states']
    assert js['rejected.unknown_names'] == 10_000
    # the valid layout still works (resolved again after it was evicted)
    pipe.push_joint_states(synth.joint_stamp_ns[50:60], synth.joint_names,
                           synth.joint_position[50:60])
    assert pipe.diagnostics()['joint_states']['accepted'] == 60


@pytest.mark.parametrize('module', ['clock', 'layouts', 'plausibility', 'stroke_tracker',
                                    'pipeline'])
def test_docstring_examples(module):
    import doctest
    import importlib

    result = doctest.testmod(importlib.import_module(f'ergorow_ros.stream.{module}'))
    assert result.attempted > 0 and result.failed == 0


def test_soak_bench_smallest_configuration():
    """``bench/bench_soak.py`` at its smallest: two passes (no timing asserted)."""
    import sys

    sys.path.insert(0, str(ROOT))
    from bench.bench_soak import main

    out = main(['--loops', '2', '--step-ms', '100'])
    assert out['same_summaries'] and out['clock_jumps'] == 1
    assert out['tracker']['stroke_errors'] == 0 and out['callback_errors'] == 0
    assert [len(p['summaries']) for p in out['passes']] == [4, 4]
