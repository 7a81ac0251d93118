"""Multi-rate synchronisation: batch equivalence, arrival order, stalls, bounds, flush."""

import doctest
from pathlib import Path
import sys

import numpy as np
import pytest

from ergorow_ros.errors import ParameterError
from ergorow_ros.estimation import LocalPolyFilter, Rejection, estimate
from ergorow_ros.stream import sync as sync_module
from ergorow_ros.stream.sync import SyncConfig, SyncFlag, Synchroniser, SyncOutput

sys.path.insert(0, str(Path(__file__).parent))
from tolerances import localpoly_atol

T0 = 1_700_000_000_000_000_000
FILT = LocalPolyFilter(0.2, 3, 0.05)
JOINT, HANDLE, SEAT = 0, 1, 2


def stamps(rng, n, period_s, jitter=0.25, start=T0):
    return start + np.cumsum(rng.uniform(1 - jitter, 1 + jitter, n) * period_s * 1e9).astype(
        np.int64)


def make_streams(seed=0, duration_s=6.0, n_joint=8):
    """Joint states at 100 Hz, handle at 1 kHz, seat at 500 Hz, jittered, rowing-like."""
    rng = np.random.default_rng(seed)
    tj = stamps(rng, int(duration_s * 100), 0.01)
    th = stamps(rng, int(duration_s * 1000), 0.001)
    ts = stamps(rng, int(duration_s * 500), 0.002)

    def wave(t, k=1.0):
        s = (t - T0) * 1e-9
        return np.sin(2 * np.pi * 0.5 * s * k) + 0.3 * np.sin(2 * np.pi * 1.0 * s + k)

    q = np.stack([wave(tj, 1 + 0.1 * c) for c in range(n_joint)], axis=1)
    q += rng.normal(scale=1e-3, size=q.shape)
    handle = np.stack([-500 * wave(th), 30 * wave(th, 1.3)], axis=1) + rng.normal(size=(th.size, 2))
    seat = 400 + 100 * wave(ts, 0.7) + rng.normal(size=ts.size)
    return {JOINT: (tj, q), HANDLE: (th, handle), SEAT: (ts, seat)}


def events(streams, latency_s=None, seed=1):
    """(arrival, stream, index) in arrival order; latency per stream in s (default none)."""
    latency_s = latency_s or {}
    rng = np.random.default_rng(seed)
    out = []
    for key, (t, _) in streams.items():
        lat = latency_s.get(key, 0.0)
        # random extra delay, but never reordering a stream: cumulative max of arrivals
        arrival = np.maximum.accumulate(t + (lat * rng.uniform(0, 1, t.size) * 1e9).astype(int))
        out += [(int(a), key, i) for i, a in enumerate(arrival)]
    return sorted(out)


def deliver(sync, streams, order, pop_every=1):
    parts, pops = [], []
    for n, (_, key, i) in enumerate(order):
        t, v = streams[key]
        if key == JOINT:
            sync.push_joint(t[i], v[i])
        elif key == HANDLE:
            sync.push_handle(t[i], v[i, 0], v[i, 1])
        else:
            sync.push_seat(t[i], v[i])
        if n % pop_every == 0:
            out = sync.pop_ready()
            parts.append(out)
            pops.append((sync._joint.newest_ns, out))
    parts.append(sync.flush())
    return SyncOutput.concatenate(parts, sync.n_joint), pops


def batch(streams, filt=FILT):
    """Independent route: batch estimates of each stream at the joint stamps."""
    tj, q = streams[JOINT]
    kin = estimate(tj, q, tj, filt)
    ok = np.isfinite(kin[0][:, 0])
    th, hv = streams[HANDLE]
    ts, sv = streams[SEAT]
    handle = estimate(th, hv, tj[ok], filt)[0]
    seat = estimate(ts, sv[:, None], tj[ok], filt)[0][:, 0]
    return tj[ok], [k[ok] for k in kin], handle, seat


def rounding_atols(streams, filt=FILT):
    """Bounds on the estimator's rounding for each output field (tolerances.py).

    Routes that pop or push in different pieces fit the same windows in blocks of different
    shapes: equal up to rounding, not bit for bit on every BLAS kernel.
    """
    (_, q), (_, hv), (_, sv) = streams[JOINT], streams[HANDLE], streams[SEAT]
    kin = localpoly_atol(filt, 100.0, np.abs(q).max(), jitter=0.25)
    handle = localpoly_atol(filt, 1000.0, np.abs(hv).max(), jitter=0.25)[0]
    seat = localpoly_atol(filt, 500.0, np.abs(sv).max(), jitter=0.25)[0]
    return {'q': kin[0], 'qd': kin[1], 'qdd': kin[2], 'handle_fy': handle, 'handle_fz': handle,
            'seat_fz': seat}


def assert_outputs_match(a, b, atols):
    """Stamps and flags (integer stamp logic) exactly; values within the rounding bounds."""
    for name in ('stamp_ns', 'flags'):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    for name, atol in atols.items():
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0, atol=atol,
                                   err_msg=name)


def test_doctests():
    assert doctest.testmod(sync_module).failed == 0


def test_in_order_stream_equals_batch_estimates():
    streams = make_streams()
    sync = Synchroniser(8, SyncConfig(filt=FILT))
    out, _ = deliver(sync, streams, events(streams))
    stamp, (q, qd, qdd), handle, seat = batch(streams)
    np.testing.assert_array_equal(out.stamp_ns, stamp)
    atol = rounding_atols(streams)
    for name, want in (('q', q), ('qd', qd), ('qdd', qdd), ('handle_fy', handle[:, 0]),
                       ('handle_fz', handle[:, 1]), ('seat_fz', seat)):
        np.testing.assert_allclose(getattr(out, name), want, rtol=0, atol=atol[name],
                                   err_msg=name)
    # the last joint rows' force windows reach past the end of a force stream: MISSING
    no_handle = np.isnan(handle[:, 0])
    no_seat = np.isnan(seat)
    assert no_handle.sum() + no_seat.sum() > 0
    np.testing.assert_array_equal(out.flags & SyncFlag.HANDLE_MISSING > 0, no_handle)
    np.testing.assert_array_equal(out.flags & SyncFlag.SEAT_MISSING > 0, no_seat)
    assert not (out.flags & (SyncFlag.HANDLE_STALLED | SyncFlag.SEAT_STALLED)).any()
    diag = sync.diagnostics
    assert diag['joint_states'].unestimated == streams[JOINT][0].size - stamp.size
    assert diag['seat'].missing_outputs == no_seat.sum()
    assert diag['handle'].accepted == streams[HANDLE][0].size
    assert sync.lag_s == FILT.lag_s


def test_arrival_order_across_streams_does_not_matter():
    streams = make_streams(seed=2, duration_s=3.0)
    cfg = SyncConfig(filt=FILT, stall_timeout_s=0.4)
    reference, _ = deliver(Synchroniser(8, cfg), streams, events(streams))
    for latency, pop_every in (({HANDLE: 0.15, SEAT: 0.3}, 1), ({JOINT: 0.25, SEAT: 0.05}, 1),
                               ({JOINT: 0.1, HANDLE: 0.3, SEAT: 0.2}, 17),
                               ({HANDLE: 0.3}, 10**9)):
        out, _ = deliver(Synchroniser(8, cfg), streams, events(streams, latency), pop_every)
        assert_outputs_match(out, reference, rounding_atols(streams))


def test_chunked_pushes_equal_single_samples():
    streams = make_streams(seed=3)
    reference, _ = deliver(Synchroniser(8, SyncConfig(filt=FILT)), streams, events(streams))
    sync = Synchroniser(8, SyncConfig(filt=FILT))
    (tj, q), (th, hv), (ts, sv) = streams[JOINT], streams[HANDLE], streams[SEAT]
    parts = []
    for lo in np.arange(T0, tj[-1] + 1, 370_000_000):  # 0.37 s pieces of every stream
        hi = lo + 370_000_000
        j, h, s = ((t >= lo) & (t < hi) for t in (tj, th, ts))
        sync.push_handle(th[h], hv[h, 0], hv[h, 1])
        sync.push_joint(tj[j], q[j])
        sync.push_seat(ts[s], sv[s])
        parts.append(sync.pop_ready())
    parts.append(sync.flush())
    assert_outputs_match(SyncOutput.concatenate(parts, 8), reference, rounding_atols(streams))


def test_bad_samples_in_any_stream_change_nothing():
    streams = make_streams(seed=4)
    reference, _ = deliver(Synchroniser(8, SyncConfig(filt=FILT)), streams, events(streams))
    sync = Synchroniser(8, SyncConfig(filt=FILT))
    parts = []
    for n, (_, key, i) in enumerate(events(streams)):
        t, v = streams[key]
        if key == JOINT:
            if i % 50 == 7:
                sync.push_joint(t[i - 3], v[i])  # backwards
                sync.push_joint(t[i - 1] + 1, np.full(8, np.nan))  # nonfinite
                sync.push_joint(t[i - 1] + 2, v[i][:7])  # wrong channel count
            sync.push_joint(t[i], v[i])
        elif key == HANDLE:
            sync.push_handle(t[i], v[i, 0], v[i, 1])
            if i % 100 == 3:
                sync.push_handle(t[i], 0.0, 0.0)  # duplicate
                sync.push_handle(t[i] + 10, np.inf, 1.0)  # nonfinite
        else:
            sync.push_seat(t[i], v[i])
            if i % 100 == 5:
                sync.push_seat(t[i] - 5, -1e4)  # backwards
        if n % 5 == 0:
            parts.append(sync.pop_ready())
    parts.append(sync.flush())
    assert_outputs_match(SyncOutput.concatenate(parts, 8), reference, rounding_atols(streams))
    d = sync.diagnostics
    n_joint_bad = sum(1 for i in range(streams[JOINT][0].size) if i % 50 == 7)
    assert d['joint_states'].rejected == {Rejection.WRONG_CHANNEL_COUNT: n_joint_bad,
                                          Rejection.NONFINITE: n_joint_bad,
                                          Rejection.DUPLICATE_STAMP: 0,
                                          Rejection.BACKWARDS_STAMP: n_joint_bad}
    assert d['handle'].rejected[Rejection.DUPLICATE_STAMP] == 60
    assert d['handle'].rejected[Rejection.NONFINITE] == 60
    assert d['seat'].rejected[Rejection.BACKWARDS_STAMP] == 30


def test_stalled_force_stream_gives_flagged_nan_rows_then_recovers():
    streams = make_streams(seed=5, duration_s=8.0)
    ts, sv = streams[SEAT]
    stall = (ts > T0 + 3_000_000_000) & (ts < T0 + 5_000_000_000)
    streams[SEAT] = (ts[~stall], sv[~stall])
    last, resume = ts[np.flatnonzero(stall)[0] - 1], ts[np.flatnonzero(stall)[-1] + 1]
    cfg = SyncConfig(filt=FILT, stall_timeout_s=0.3)
    sync = Synchroniser(8, cfg)
    out, pops = deliver(sync, streams, events(streams))
    stamp, (q, _, _), handle, seat = batch(streams)
    np.testing.assert_array_equal(out.stamp_ns, stamp)
    atol = rounding_atols(streams)
    np.testing.assert_allclose(out.q, q, rtol=0, atol=atol['q'])
    np.testing.assert_allclose(out.handle_fy, handle[:, 0], rtol=0, atol=atol['handle_fy'])

    b = out.stamp_ns + FILT.lag_ns
    a = b - FILT.window_ns
    healthy = ((b <= last) | (a >= resume)) & np.isfinite(seat)
    np.testing.assert_allclose(out.seat_fz[healthy], seat[healthy], rtol=0,
                               atol=atol['seat_fz'])
    affected = (b > last) & (a < resume)
    assert np.isnan(out.seat_fz[affected]).all()
    stalled = (out.flags & SyncFlag.SEAT_STALLED) > 0
    missing = (out.flags & SyncFlag.SEAT_MISSING) > 0
    np.testing.assert_array_equal(stalled | missing, affected | ~np.isfinite(seat))
    # stalled rows come first, during the stall; missing rows while the window refills
    first_missing = np.flatnonzero(missing & affected)[0]
    assert stalled.sum() > 100 and stalled[:first_missing].sum() == stalled.sum()
    assert np.all(b[missing & affected] > resume - FILT.window_ns)
    assert not (out.flags & (SyncFlag.HANDLE_STALLED | SyncFlag.HANDLE_MISSING))[affected].any()
    # nothing was released as stalled before the joint stream led by the timeout
    for joint_newest, part in pops:
        if (part.flags & SyncFlag.SEAT_STALLED).any():
            assert joint_newest - last > 300_000_000
    d = sync.diagnostics['seat']
    assert d.stalled_outputs == stalled.sum()
    assert d.missing_outputs == missing.sum()
    assert d.gaps == 1


def test_buffers_stay_bounded_when_a_stream_never_arrives():
    streams = make_streams(seed=6, duration_s=20.0)
    del streams[SEAT]
    cfg = SyncConfig(filt=FILT, stall_timeout_s=0.25)
    sync = Synchroniser(8, cfg)
    largest = {}
    parts = []
    for n, (_, key, i) in enumerate(events(streams)):
        t, v = streams[key]
        if key == JOINT:
            sync.push_joint(t[i], v[i])
        else:
            sync.push_handle(t[i], v[i, 0], v[i, 1])
        if n % 10 == 0:
            parts.append(sync.pop_ready())
            for k, size in sync.buffered.items():
                largest[k] = max(largest.get(k, 0), size)
    out = SyncOutput.concatenate(parts, 8)
    # joint: the window plus the stall timeout at 100 Hz, plus the 10 messages between pops
    assert largest['joint_states'] < (0.2 + 0.25 + 0.05) * 100 + 20
    assert largest['handle'] < (0.2 + 0.25) * 1000 + 20
    assert largest['seat'] == 0
    assert len(out) > 1900
    assert (out.flags == SyncFlag.SEAT_STALLED).mean() > 0.99
    assert np.isnan(out.seat_fz).all()
    assert np.isfinite(out.handle_fy[out.flags == SyncFlag.SEAT_STALLED]).all()


def test_pending_rows_are_capped_and_released_stalled_not_dropped():
    """A safety net: only a count bound this small can overflow the pending rows, and the
    rows beyond it go out without the force they wait for (reason buffer_bound)."""
    streams = make_streams(seed=9, duration_s=4.0)
    ts, sv = streams[SEAT]
    hole = (ts > T0 + 1_500_000_000) & (ts < T0 + 3_000_000_000)
    streams[SEAT] = (ts[~hole], sv[~hole])
    cfg = SyncConfig(filt=FILT, stall_timeout_s=0.5, max_buffer_count=30)
    sync = Synchroniser(8, cfg)
    out, _ = deliver(sync, streams, events(streams), pop_every=5)
    d = sync.diagnostics
    # during the seat stall rows would wait 0.5 s (50 rows): about 20 go out early
    assert d['joint_states'].dropped_overflow == 0
    reasons = sync.stall_reasons['seat']
    assert 10 < reasons['buffer_bound'] < 40 and reasons['no_arrival'] > 50
    assert d['seat'].stalled_outputs == reasons['buffer_bound'] + reasons['no_arrival']
    assert d['handle'].dropped_overflow > 1000  # 30 samples cannot hold a 1 kHz window
    assert len(out) + d['joint_states'].unestimated == streams[JOINT][0].size
    assert np.all(np.diff(out.stamp_ns) > 0)


def test_force_buffers_are_capped_without_joint_states():
    streams = make_streams(seed=7, duration_s=6.0)
    cfg = SyncConfig(filt=FILT, stall_timeout_s=0.25, max_buffer_s=1.0)
    sync = Synchroniser(8, cfg)
    th, hv = streams[HANDLE]
    for lo in range(0, th.size, 100):
        sync.push_handle(th[lo:lo + 100], hv[lo:lo + 100, 0], hv[lo:lo + 100, 1])
        assert len(sync.pop_ready()) == 0
        assert sync.buffered['handle'] <= 1.0 * 1000 * 1.3 + 1
    assert sync.diagnostics['handle'].dropped_overflow > 4000


def test_flush_emits_what_the_data_can_give_and_resets():
    streams = make_streams(seed=8, duration_s=3.0)
    tj, q = streams[JOINT]
    th, hv = streams[HANDLE]
    ts, sv = streams[SEAT]
    sync = Synchroniser(8, SyncConfig(filt=FILT))
    sync.push_joint(tj, q)
    sync.push_handle(th[th < tj[-1] - 300_000_000], *hv[th < tj[-1] - 300_000_000].T)
    sync.push_seat(ts, sv)
    first = sync.pop_ready()
    rest = sync.flush()
    out = SyncOutput.concatenate([first, rest], 8)
    stamp, _, _, _ = batch(streams)
    np.testing.assert_array_equal(out.stamp_ns, stamp)
    tail = out.stamp_ns + FILT.lag_ns > th[th < tj[-1] - 300_000_000][-1]
    assert tail.sum() > 20
    np.testing.assert_array_equal((out.flags & SyncFlag.HANDLE_MISSING) > 0, tail)
    assert np.isnan(out.handle_fy[tail]).all() and np.isfinite(out.handle_fy[~tail]).all()
    assert sync.buffered == {'joint_states': 0, 'handle': 0, 'seat': 0}
    sync.push_joint(tj[:10] - 10**9, q[:10])  # after the reset, older stamps are accepted
    assert sync.diagnostics['joint_states'].rejected_total == 0


def test_config_checks():
    with pytest.raises(ParameterError, match='stall_timeout_s'):
        SyncConfig(stall_timeout_s=0.0)
    with pytest.raises(ParameterError, match='max_buffer_s'):
        SyncConfig(stall_timeout_s=1.0, max_buffer_s=1.1)
    with pytest.raises(ParameterError, match='n_channels'):
        Synchroniser(0)


def deliver_at(sync, streams, arrivals, pop_at=None, chunk=1):
    """Push every sample with its arrival time, in arrival order, ``chunk`` samples of a
    stream per push; pop after the last push of an instant, at every instant or at those
    after each of ``pop_at`` (the node pops after taking all it has received).

    ``arrivals`` maps a stream to the arrival times (ns) of its samples.
    """
    order = sorted((int(a), key, i) for key, arr in arrivals.items() for i, a in enumerate(arr))
    parts, pops = [], list(pop_at) if pop_at is not None else None
    k = 0
    while k < len(order):
        a, key, _ = order[k]
        run = [order[k]]
        while (k + len(run) < len(order) and len(run) < chunk
               and order[k + len(run)][1] == key):
            run.append(order[k + len(run)])
        k += len(run)
        index = np.array([i for _, _, i in run])
        when = np.array([a for a, _, _ in run])
        t, v = streams[key]
        if key == JOINT:
            sync.push_joint(t[index], v[index], when)
        elif key == HANDLE:
            sync.push_handle(t[index], v[index, 0], v[index, 1], when)
        else:
            sync.push_seat(t[index], v[index], when)
        if k < len(order) and order[k][0] == run[-1][0]:
            continue  # more arrived at this instant
        if pops is None or (pops and k < len(order) and order[k][0] > pops[0]):
            parts.append(sync.pop_ready())
            if pops:
                pops.pop(0)
    parts.append(sync.flush())
    return SyncOutput.concatenate(parts, sync.n_joint)


def own_stamps(streams):
    return {key: t.copy() for key, (t, _) in streams.items()}


def test_late_and_bursty_forces_that_all_arrive_lose_no_row():
    """Issue 13 item 3: wrenches late in wall-clock time are waited for, not stalled."""
    streams = make_streams(seed=10, duration_s=6.0)
    cfg = SyncConfig(filt=FILT, stall_timeout_s=2.0)
    reference = deliver_at(Synchroniser(8, cfg), streams, own_stamps(streams))
    assert not (reference.flags & (SyncFlag.HANDLE_STALLED | SyncFlag.SEAT_STALLED)).any()
    held = own_stamps(streams)
    for key in (HANDLE, SEAT):  # held back 1 s from t0 + 2 s, then sent at 10x
        t = held[key]
        late = t >= T0 + 2_000_000_000
        held[key] = np.where(late, np.maximum(t, T0 + 3_000_000_000
                                              + (t - T0 - 2_000_000_000) // 10), t)
    slow = own_stamps(streams)
    behind = np.minimum(slow[HANDLE] - T0, 800_000_000)  # falls 0.8 s behind, continuously
    slow[HANDLE] = slow[HANDLE] + behind               # (a loaded sender), never pausing
    for arrivals, chunk in ((held, 1), (held, 37), (slow, 1)):
        for stall_s in (2.0, 0.5):
            if arrivals is held and stall_s < 1.0:
                continue  # a 1 s hold is a stop for a 0.5 s bound
            sync = Synchroniser(8, SyncConfig(filt=FILT, stall_timeout_s=stall_s))
            out = deliver_at(sync, streams, arrivals, chunk=chunk)
            assert_outputs_match(out, reference, rounding_atols(streams))
            assert sync.stall_reasons == {'handle': {'no_arrival': 0, 'buffer_bound': 0},
                                          'seat': {'no_arrival': 0, 'buffer_bound': 0}}


def test_a_stopped_force_stream_releases_rows_after_the_arrival_bound():
    streams = make_streams(seed=11, duration_s=6.0)
    ts, sv = streams[SEAT]
    keep = ts < T0 + 2_000_000_000  # the seat stops at t0 + 2 s and never comes back
    streams[SEAT] = (ts[keep], sv[keep])
    arrivals = own_stamps(streams)
    arrivals[JOINT] = arrivals[JOINT] + 30_000_000  # arrival clock 30 ms behind the stamps
    sync = Synchroniser(8, SyncConfig(filt=FILT, stall_timeout_s=0.7))
    parts = []
    last_seat_arrival = int(arrivals[SEAT][-1])
    order = sorted((int(a), key, i) for key, arr in arrivals.items() for i, a in enumerate(arr))
    for a, key, i in order:
        t, v = streams[key]
        if key == JOINT:
            sync.push_joint(t[i], v[i], a)
        elif key == HANDLE:
            sync.push_handle(t[i], v[i, 0], v[i, 1], a)
        else:
            sync.push_seat(t[i], v[i], a)
        out = sync.pop_ready()
        if (out.flags & SyncFlag.SEAT_STALLED).any():
            assert a > last_seat_arrival + 700_000_000  # never before the bound
        parts.append(out)
    out = SyncOutput.concatenate(parts, 8)
    stalled = (out.flags & SyncFlag.SEAT_STALLED) > 0
    assert stalled.sum() > 300 and np.isnan(out.seat_fz[stalled]).all()
    assert np.isfinite(out.handle_fy[stalled]).all()
    assert sync.stall_reasons['seat'] == {'no_arrival': int(stalled.sum()), 'buffer_bound': 0}
    count, waited_s, missing = sync.waiting()
    assert count < 10 and waited_s < 0.05 and missing in ((), ('seat',))


def test_outputs_depend_on_arrival_times_only_not_on_chunks_or_pops():
    """The property `ergorow process` relies on to reproduce the node from its bag."""
    streams = make_streams(seed=12, duration_s=8.0)
    ts, sv = streams[SEAT]
    gap = (ts > T0 + 2_000_000_000) & (ts < T0 + 3_500_000_000)
    streams[SEAT] = (ts[~gap], sv[~gap])
    rng = np.random.default_rng(0)
    arrivals = own_stamps(streams)
    steps = T0 + np.arange(0, 9_000_000_000, 20_000_000)  # a 20 ms step clock
    for key, t in arrivals.items():  # each sample taken at a step after it (0-100 ms late)
        late = t + rng.integers(0, 100_000_000, t.size)
        late[(t > T0 + 5_000_000_000) & (t < T0 + 5_600_000_000)] += 900_000_000
        arrivals[key] = steps[np.searchsorted(steps, np.maximum.accumulate(late))]
    cfg = SyncConfig(filt=FILT, stall_timeout_s=0.6)
    reference = deliver_at(Synchroniser(8, cfg), streams, arrivals, chunk=10**9)
    flags = reference.flags
    assert ((flags & SyncFlag.SEAT_STALLED) > 0).sum() > 50  # the gap: stalled, then missing
    assert not (flags & SyncFlag.HANDLE_STALLED).any()  # the 0.9 s delay is below the bound
    for chunk, pop_at in ((1, None), (7, None), (10**9, steps[::3]), (50, steps[::25])):
        out = deliver_at(Synchroniser(8, cfg), streams, arrivals, pop_at, chunk)
        assert_outputs_match(out, reference, rounding_atols(streams))


def test_rows_too_far_behind_go_out_at_the_buffer_bound():
    streams = make_streams(seed=13, duration_s=8.0)
    arrivals = own_stamps(streams)
    th, hv = streams[HANDLE]
    streams[HANDLE] = (th - 1_500_000_000, hv)  # a handle clock 1.5 s behind: data arrives,
    arrivals[HANDLE] = th                        # but never covers the newest rows in time
    sync = Synchroniser(8, SyncConfig(filt=FILT, stall_timeout_s=0.5, max_buffer_s=1.0))
    out = deliver_at(sync, streams, arrivals, chunk=5)
    stalled = (out.flags & SyncFlag.HANDLE_STALLED) > 0
    reasons = sync.stall_reasons['handle']
    assert stalled.sum() == reasons['buffer_bound'] > 200 and reasons['no_arrival'] == 0
    assert sync.diagnostics['joint_states'].dropped_overflow == 0
