"""The adaptive estimator: what it chooses, how it moves, chunking, gaps, fixed settings.

docs/benchmarks.md ("Estimation accuracy") has its accuracy on the benchmark suite; these
tests check behaviour: the direction of the choices (more high-frequency content: a
narrower window; more noise: a wider one), the warm-up and the bounded rate, that a change
of window puts no step into the torques, that chunked pushes give the same windows and
estimates as one push, gaps and resets, and that the fixed settings are unchanged.
"""

import doctest
import math
from pathlib import Path
import sys

import numpy as np
import pytest

from ergorow_ros.errors import ParameterError
from ergorow_ros.estimation import adaptive, bandwidth, kernels, localpoly
from ergorow_ros.estimation.adaptive import AdaptiveFilter, BandwidthTracker
from ergorow_ros.estimation.config import LocalPolyFilter
from ergorow_ros.estimation.localpoly import estimate
from ergorow_ros.estimation.streaming import Estimates, OwnStampEstimator, StreamEstimator
from ergorow_ros.stream.pipeline import Pipeline, PipelineConfig
from ergorow_ros.synth import SynthConfig, synthesize

sys.path.insert(0, str(Path(__file__).parent))
from tolerances import localpoly_atol

T0 = 1_700_000_000_000_000_000
RATE_HZ = 200.0


def stamps(rng, duration_s, rate_hz=RATE_HZ, jitter=0.05, start=T0):
    n = int(duration_s * rate_hz)
    t = np.arange(n) / rate_hz + rng.uniform(-jitter, jitter, n) / rate_hz
    return start + np.round(t * 1e9).astype(np.int64)


def rowing_like(t_ns, harmonics, f0=0.45, decay=0.6, seed=0):
    """A periodic signal of ``harmonics`` harmonics whose amplitudes fall by ``decay``."""
    rng = np.random.default_rng(seed)
    s = (t_ns - T0) * 1e-9
    phases = rng.uniform(0, 2 * np.pi, harmonics)
    return sum(0.5 * decay**k * np.cos(2 * np.pi * (k + 1) * f0 * s + phases[k])
               for k in range(harmonics))


def run_tracker(filt, t, x, deriv=2, chunk=None):
    tracker = BandwidthTracker(filt, [f'c{k}' for k in range(x.shape[1])], deriv)
    seg = np.full(t.shape[0], t[0])
    step = chunk or t.shape[0]
    for lo in range(0, t.shape[0], step):
        tracker.observe(t[lo:lo + step], x[lo:lo + step], seg[lo:lo + step])
    return tracker


def test_doctests():
    for module in (adaptive, kernels):
        assert doctest.testmod(module).failed == 0, module.__name__


def test_more_high_frequency_content_gives_a_narrower_window():
    rng = np.random.default_rng(1)
    t = stamps(rng, 30.0)
    noise = np.radians(0.2) * rng.normal(size=(t.shape[0], 2))
    x = np.stack([rowing_like(t, 3), rowing_like(t, 12)], axis=1) + noise
    for filt in (AdaptiveFilter(), AdaptiveFilter.offline()):
        for deriv in (2, 0):
            w = run_tracker(filt, t, x, deriv).windows_at(t[-1:])[0]
            # live, the 60 ms look-ahead keeps both near 0.2 s; offline they part widely
            assert w[1] < w[0] / (1.0 if filt.lag_s else 1.4), (filt.lag_s, deriv, w)


def test_more_noise_gives_a_wider_window():
    rng = np.random.default_rng(2)
    t = stamps(rng, 30.0)
    signal = rowing_like(t, 8)
    x = np.stack([signal + np.radians(0.05) * rng.normal(size=t.shape),
                  signal + np.radians(0.5) * rng.normal(size=t.shape)], axis=1)
    for filt in (AdaptiveFilter(), AdaptiveFilter.offline()):
        w = run_tracker(filt, t, x, 2).windows_at(t[-1:])[0]
        assert w[1] > 1.2 * w[0], (filt.lag_s, w)


def test_the_risk_estimate_tracks_the_measured_error():
    """The estimated qdd risk of each window is within a factor 2 of the measured one where
    it matters (near its minimum), and its minimiser is within one grid step of the best."""
    rng = np.random.default_rng(3)
    t = stamps(rng, 40.0)
    s = rowing_like(t, 8, seed=4)
    x = (s + np.radians(0.2) * rng.normal(size=t.shape))[:, None]
    filt = AdaptiveFilter.offline()
    tracker = run_tracker(filt, t, x, 2)
    idx = range(8, 24)                                        # 0.063 - 0.63 s
    windows = tuple(filt.grid_window(k) for k in idx)
    predicted = bandwidth.risk(tracker.average, windows, tuple(w / 2 for w in windows),
                               filt.order, 2, filt.kernel)[:, 0]
    f0, sec = 0.45, (t - T0) * 1e-9
    rng4 = np.random.default_rng(4)
    phases = rng4.uniform(0, 2 * np.pi, 8)
    truth = sum(-0.5 * 0.6**k * (2 * np.pi * (k + 1) * f0) ** 2
                * np.cos(2 * np.pi * (k + 1) * f0 * sec + phases[k]) for k in range(8))
    measured = []
    for w in windows:
        qdd = estimate(t, x, t, LocalPolyFilter(w, filt.order, None, filt.kernel))[2][:, 0]
        ok = np.isfinite(qdd) & (sec > 1) & (sec < sec[-1] - 1)
        measured.append(np.mean((qdd[ok] - truth[ok]) ** 2))
    measured = np.array(measured)
    best = int(np.argmin(measured))
    assert abs(int(np.argmin(predicted)) - best) <= 1, (predicted, measured)
    near = slice(max(best - 3, 0), best + 4)
    ratio = predicted[near] / measured[near]
    assert np.all((ratio > 0.5) & (ratio < 2.0)), ratio


def test_warm_up_then_bounded_rate():
    rng = np.random.default_rng(5)
    t = stamps(rng, 30.0)
    x = (rowing_like(t, 14) + np.radians(0.05) * rng.normal(size=t.shape))[:, None]
    filt = AdaptiveFilter(start_window_s=0.4)
    tracker = run_tracker(filt, t, x, 2)
    dense = np.arange(t[0], t[-1], 10_000_000)
    w = tracker.windows_at(dense)[:, 0]
    sec = (dense - t[0]) * 1e-9
    warm = sec < filt.warmup_s - filt.update_s
    np.testing.assert_allclose(w[warm], filt.grid_window(filt.grid_index(0.4)))
    assert w[-1] < 0.25                              # it did move, a long way
    slope = np.abs(np.diff(np.log2(w))) / np.diff(sec)
    assert slope.max() <= filt.max_rate * (1 + 1e-9), slope.max()
    updates = tracker.pop_updates()
    assert np.isnan(updates[0].target_s).all() and np.isfinite(updates[-1].target_s).all()
    assert tracker.settled


def run_pipeline(s, filt):
    pipe = Pipeline(PipelineConfig(filt=filt, formulations=('paper',)))
    zh, zs = np.zeros_like(s.handle_fy), np.zeros_like(s.seat_fz)
    pipe.push_joint_states(s.joint_stamp_ns, s.joint_names, s.joint_position)
    pipe.push_handle(s.handle_stamp_ns, 'ergometer', np.stack([zh, s.handle_fy, s.handle_fz],
                                                               1))
    pipe.push_seat(s.seat_stamp_ns, 'ergometer', np.stack([zs, zs, s.seat_fz], 1))
    res = pipe.pop()
    return res, pipe.windows_at(res.stamp_ns)


def test_a_change_of_window_puts_no_step_into_the_torques():
    """While the windows move (from a 0.5 s start to about 0.15 s), the largest sample-to-
    sample torque change is not larger than with either fixed end of the move, beyond 5 %:
    the move itself adds nothing a fixed filter would not show."""
    s = synthesize(SynthConfig(motion='sharp', strokes=12, kin_rate_hz=200.0,
                               handle_rate_hz=1000.0, seat_rate_hz=1000.0,
                               angle_noise_deg=0.05, force_noise_n=1.0, seed=6))
    arms = (('q5', 'q6', 'q7', 'q8'),)
    moving, windows = run_pipeline(s, AdaptiveFilter(start_window_s=0.5, groups=arms))
    assert windows['q1'][-1] < 0.3 < windows['q1'][0] - 0.1      # the windows did move
    final = {name: float(w[-1]) for name, w in windows.items()}
    ends = [run_pipeline(s, AdaptiveFilter(start_window_s=0.5, adapt=False))[0],
            run_pipeline(s, AdaptiveFilter(start_windows=final, adapt=False))[0]]
    sec = (moving.stamp_ns - moving.stamp_ns[0]) * 1e-9
    ramp = moving.stamp_ns[sec > 6.0]                            # from the first update on
    for other in ends:
        ramp = np.intersect1d(ramp, other.stamp_ns)

    def largest_step(res):
        T = res.torques[np.searchsorted(res.stamp_ns, ramp)]
        return np.abs(np.diff(T, axis=0)).max(axis=0)

    step_moving = largest_step(moving)
    step_fixed = np.maximum(*(largest_step(r) for r in ends))
    live = step_fixed > 0
    assert np.all(step_moving[live] <= 1.05 * step_fixed[live]), (step_moving, step_fixed)


@pytest.mark.parametrize('lag', [0.06, None])
def test_chunked_pushes_give_the_same_windows_and_estimates(lag):
    rng = np.random.default_rng(7)
    t = stamps(rng, 20.0, rate_hz=100.0, jitter=0.2)
    x = np.stack([rowing_like(t, 6), rowing_like(t, 10, seed=3)], axis=1) \
        + np.radians(0.2) * rng.normal(size=(t.shape[0], 2))
    filt = AdaptiveFilter(lag_s=lag, order=3, lookahead_s=8.0 if lag is None else 0.0)
    runs = []
    for sizes in ([t.shape[0]], [1] * 300 + [37] * 1000, list(rng.integers(1, 400, 200))):
        est = OwnStampEstimator(filt, 2)
        parts, i = [], 0
        for size in sizes:
            est.push(t[i:i + size], x[i:i + size])
            parts.append(est.pop_ready())
            i += size
            if i >= t.shape[0]:
                break
        windows = est.tracker.windows_at(t)
        parts.append(est.flush())
        runs.append((Estimates.concatenate(parts, 2), windows))
    (ref, ref_windows), others = runs[0], runs[1:]
    atol = localpoly_atol(filt.grid_filter(filt.n_grid - 1), 100.0, np.abs(x).max(), 0.2)
    for out, windows in others:
        np.testing.assert_array_equal(windows, ref_windows)      # exactly: stamps only
        np.testing.assert_array_equal(out.stamp_ns, ref.stamp_ns)
        for got, want, tol in zip((out.x, out.xd, out.xdd), (ref.x, ref.xd, ref.xdd),
                                  10 * atol, strict=True):
            np.testing.assert_allclose(got, want, rtol=0, atol=tol)


def test_a_gap_restarts_the_stretches_and_keeps_the_windows():
    rng = np.random.default_rng(8)
    t1 = stamps(rng, 15.0)
    t2 = stamps(rng, 15.0, start=t1[-1] + 3_000_000_000)          # a 3 s pause
    t = np.concatenate([t1, t2])
    x = (rowing_like(t, 14) + np.radians(0.05) * rng.normal(size=t.shape))[:, None]
    est = StreamEstimator(AdaptiveFilter(start_window_s=0.4), 1, deriv=2)
    est.push(t, x)
    tracker = est.tracker
    before = tracker.windows_at(t1[-1:])[0, 0]
    after = tracker.windows_at(t2[:1])[0, 0]
    assert after == pytest.approx(before, rel=0.25)              # no jump over the gap
    updates = tracker.pop_updates()
    gap_lo, gap_hi = t1[-1], t2[0] + round(6e9)                   # no whole stretch there
    assert not any(gap_lo < u.stamp_ns < gap_hi for u in updates)
    assert est.diagnostics.gaps == 1
    q, _, _ = est.estimate_at(t2[:3])                         # 10 ms after the gap
    assert np.isnan(q).all()                                     # windows never span a gap


def test_a_reset_carries_the_windows_over():
    rng = np.random.default_rng(9)
    t = stamps(rng, 20.0)
    x = (rowing_like(t, 14) + np.radians(0.05) * rng.normal(size=t.shape))[:, None]
    est = StreamEstimator(AdaptiveFilter(start_window_s=0.4), 1, deriv=2)
    est.push(t, x)
    w = est.tracker.windows_at(t[-1:])[0, 0]
    est.reset()
    assert est.tracker.windows_at(t[:1])[0, 0] == w              # the loop starts over
    est.push(t[:500], x[:500])
    np.testing.assert_allclose(est.tracker.windows_at(t[:400])[:, 0], w)


def test_offline_estimates_every_stamp_with_its_first_target():
    s = synthesize(SynthConfig(strokes=8, seed=10))
    pipe = Pipeline(PipelineConfig.adaptive_offline(formulations=('paper',)))
    assert pipe.lag_s == pytest.approx(11.0)
    zh, zs = np.zeros_like(s.handle_fy), np.zeros_like(s.seat_fz)
    pipe.push_joint_states(s.joint_stamp_ns, s.joint_names, s.joint_position)
    pipe.push_handle(s.handle_stamp_ns, 'ergometer', np.stack([zh, s.handle_fy, s.handle_fz],
                                                               1))
    pipe.push_seat(s.seat_stamp_ns, 'ergometer', np.stack([zs, zs, s.seat_fz], 1))
    early = pipe.pop()
    res = pipe.flush()
    assert len(early) == 0 or early.stamp_ns[-1] < s.joint_stamp_ns[-1] - 10e9
    rows = len(early) + len(res)
    assert rows > 0.95 * len(s.joint_stamp_ns)
    assert np.isfinite(res.torques).all()
    windows = pipe.windows_at(s.joint_stamp_ns[[0, -1]])
    first = windows['q1'][0]
    assert first != pytest.approx(pipe.config.filt.grid_window(
        pipe.config.filt.start_index('q1')))                      # no warm-up offline
    bw = pipe.bandwidths()
    assert set(bw) == {'q1', 'q2', 'q3', 'q4', 'q5', 'q6', 'q7', 'q8', 'handle_fy',
                       'handle_fz', 'seat_fz'}
    assert bw['q5'].window_s == bw['q7'].window_s                # the arm group
    assert all(b.settled and np.isfinite(b.noise_std) for b in bw.values())


def test_fixed_settings_reproduce_the_results_before_the_adaptive_estimator():
    """PipelineConfig() and PipelineConfig.offline() give what they gave at commit 08c3c56
    (before this estimator): the values below were printed there, on this machine kind."""
    s = synthesize(SynthConfig(strokes=3, seed=5))
    zh, zs = np.zeros_like(s.handle_fy), np.zeros_like(s.seat_fz)
    expected = {
        'online': (672, [[-70.302135559861, -105.524076353779, -162.564917612103,
                          -71.971078603411, -133.713607753198, 0.0, -129.527756632502, 0.0],
                         [152.150765682512, -29.491421623322, 81.072921385842,
                          80.92402631585, -0.113066007109, 0.0, -4.133806511979, 0.0],
                         [-412.416839043576, -269.923764494291, -522.714392289213,
                          -199.037800423187, -144.936800443548, 0.0, -159.954727508571, 0.0]],
                   338038.7073391767),
        'offline': (676, [[122.634666469588, -123.150414325185, 30.891565632711,
                           20.204766475967, -94.504605823017, 0.0, -90.512786551419, 0.0],
                          [104.358781786392, -24.397924468466, 24.59154293086,
                           61.089286490689, -9.216007882459, 0.0, -5.682127712875, 0.0],
                          [-433.063091780518, -273.703244188642, -542.360998600296,
                           -227.707026342156, -163.071200893774, 0.0, -181.411701031138,
                           0.0]],
                    337176.46238518006),
    }
    for name, cfg in (('online', PipelineConfig()), ('offline', PipelineConfig.offline())):
        pipe = Pipeline(cfg)
        pipe.push_joint_states(s.joint_stamp_ns, s.joint_names, s.joint_position)
        pipe.push_handle(s.handle_stamp_ns, 'ergometer', np.stack([zh, s.handle_fy,
                                                                   s.handle_fz], 1))
        pipe.push_seat(s.seat_stamp_ns, 'ergometer', np.stack([zs, zs, s.seat_fz], 1))
        res = pipe.flush()
        rows, torques, moments = expected[name]
        assert len(res) == rows
        np.testing.assert_allclose(res.torques[[10, 200, 500]], torques, rtol=1e-11,
                                   atol=1e-9, err_msg=name)
        assert float(np.abs(res.moments).sum()) == pytest.approx(moments, rel=1e-12)
        assert pipe.bandwidths() == {} and not pipe.adaptive


def test_fixed_per_channel_windows_equal_the_fixed_filter():
    """adapt=False with one window for every channel is the fixed filter of that window."""
    s = synthesize(SynthConfig(strokes=3, seed=12))
    filt = AdaptiveFilter(start_window_s=0.2, adapt=False, kernel='uniform', lag_s=0.06)
    fixed = LocalPolyFilter(filt.grid_window(filt.grid_index(0.2)), 3, 0.06)
    out = []
    for f in (filt, fixed):
        pipe = Pipeline(PipelineConfig(filt=f, formulations=('paper',)))
        zh, zs = np.zeros_like(s.handle_fy), np.zeros_like(s.seat_fz)
        pipe.push_joint_states(s.joint_stamp_ns, s.joint_names, s.joint_position)
        pipe.push_handle(s.handle_stamp_ns, 'ergometer', np.stack([zh, s.handle_fy,
                                                                   s.handle_fz], 1))
        pipe.push_seat(s.seat_stamp_ns, 'ergometer', np.stack([zs, zs, s.seat_fz], 1))
        out.append(pipe.flush())
    np.testing.assert_array_equal(out[0].stamp_ns, out[1].stamp_ns)
    np.testing.assert_array_equal(out[0].torques, out[1].torques)


def test_weighted_fits_reproduce_polynomials_and_match_a_slow_reference():
    rng = np.random.default_rng(13)
    t = stamps(rng, 3.0, rate_hz=100.0, jitter=0.3)
    sec = (t - t[150]) * 1e-9
    coef = rng.normal(size=5)
    x = np.polynomial.polynomial.polyval(sec, coef)[:, None]
    noisy = x + 0.01 * rng.normal(size=x.shape)
    for order, lag in ((3, 0.06), (4, None), (2, 0.0)):
        filt = LocalPolyFilter(0.3, order, lag, 'triweight')
        if order == 4:
            got = estimate(t, x, t, filt)
            ok = np.isfinite(got[0][:, 0])
            for d, est in enumerate(got):
                want = np.polynomial.polynomial.polyval(sec, np.polynomial.polynomial.polyder(
                    coef, d))
                np.testing.assert_allclose(est[ok, 0], want[ok], rtol=0,
                                           atol=1e-7 * np.abs(want).max())
        got = estimate(t, noisy, t[200:210], filt)
        for i, te in enumerate(t[200:210]):
            a, b = te + filt.lag_ns - filt.window_ns, te + filt.lag_ns
            sel = (t >= a) & (t <= b)
            tau = (t[sel] - te) * 1e-9
            w = kernels.kernel_weights(tau / (filt.window_s - filt.lag_s), 'triweight')
            c = np.polynomial.polynomial.polyfit(tau, noisy[sel, 0], order, w=np.sqrt(w))
            for d in range(3):
                want = np.polynomial.polynomial.polyder(c, d)[0] if d else c[0]
                np.testing.assert_allclose(got[d][i, 0], want, rtol=1e-8, atol=1e-8,
                                           err_msg=f'order={order} lag={lag} d={d}')


def test_a_live_step_reuses_weighted_fit_weights_and_keeps_the_block_routes_results():
    """A few stamps per call (a live step) take the remembered-weights route of
    ``fit_windows_each``: on a steady clock the second step of the same layouts solves
    nothing new, a remembered weight gives the bits a fresh one does, and every route gives the weighted least-squares fit (a slow reference per
    window, numpy's ``polyfit``) within the rounding of a fit of its size."""
    rng = np.random.default_rng(21)
    period = 1_000_000                                             # 1 kHz, steady
    t = T0 + period * np.arange(3000, dtype=np.int64)
    sec = (t - t[0]) * 1e-9
    x = np.stack([np.sin(2 * np.pi * 1.3 * sec), np.cos(2 * np.pi * 0.7 * sec)], 1)
    x += 1e-3 * rng.normal(size=x.shape)
    seg = np.full(t.shape, t[0])
    windows = np.array([141_421_356, 317_480_210, 224_492_410])
    lag = 60_000_000
    localpoly._WEIGHTS_EACH.clear()

    def step(k):
        te = t[k:k + 4].repeat(3)                                  # 4 stamps x 3 windows
        w = np.tile(windows, 4)
        return te, w, np.array(localpoly.fit_windows_each(t, x, seg, te, w, np.full(12, lag),
                                                          3, 'triweight'))

    te, w, first = step(1000)
    solved = len(localpoly._WEIGHTS_EACH)
    assert solved == 3                   # one layout per window: the four stamps share it
    _, _, again = step(1500)
    assert len(localpoly._WEIGHTS_EACH) == solved                 # nothing new solved
    localpoly._WEIGHTS_EACH.clear()
    np.testing.assert_array_equal(step(1500)[2], again)      # what ran before: no matter
    saved = localpoly._CACHED_WINDOWS
    localpoly._CACHED_WINDOWS = -1                                   # the block route
    try:
        _, _, block = step(1500)
    finally:
        localpoly._CACHED_WINDOWS = saved
    # the rounding of a cubic fit of the widest window's 318 samples of unit-size data
    bound = localpoly_atol(LocalPolyFilter(0.3175, 3, 0.06, 'triweight'), 1000.0, 1.0, 0.0)
    for d in range(3):
        np.testing.assert_allclose(again[d], block[d], rtol=0, atol=bound[d])
    for i, (te_i, w_i) in enumerate(zip(te, w, strict=True)):
        sel = (t >= te_i + lag - w_i) & (t <= te_i + lag)
        tau = (t[sel] - te_i) * 1e-9
        kw = kernels.kernel_weights(tau / ((w_i - lag) * 1e-9), 'triweight')
        for ch in range(2):
            c = np.polynomial.polynomial.polyfit(tau, x[sel, ch], 3, w=np.sqrt(kw))
            for d, want in enumerate((c[0], c[1], 2 * c[2])):
                assert abs(first[d][i, ch] - want) <= bound[d], (i, ch, d)


@pytest.mark.parametrize('filt', [AdaptiveFilter(), AdaptiveFilter.offline()],
                         ids=['live', 'offline'])
def test_updates_wait_for_the_first_estimate_that_needs_them(filt):
    """An update is computed when a stamp it applies to is estimated, or when the caller
    asks (a node after publishing): the windows are the same either way, every update is
    recorded once, and live no estimate before the update's stamp computes it."""
    rng = np.random.default_rng(22)
    t = stamps(rng, 30.0)
    x = np.stack([rowing_like(t, 6), rowing_like(t, 10, seed=1)], 1)
    x += np.radians(0.1) * rng.normal(size=x.shape)
    seg = np.full(t.shape, t[0])
    eager = BandwidthTracker(filt, ['a', 'b'], 2)
    lazy = BandwidthTracker(filt, ['a', 'b'], 2)
    got = {id(eager): [], id(lazy): []}
    for lo in range(0, t.shape[0], 7):
        for tracker in (eager, lazy):
            tracker.observe(t[lo:lo + 7], x[lo:lo + 7], seg[lo:lo + 7])
        eager.run_pending()
        assert eager.pending == 0
        ask = t[max(lo - 40, 0):lo + 1]                      # stamps a lag behind the data
        for tracker in (eager, lazy):
            got[id(tracker)].append(tracker.coordinates(ask))
    np.testing.assert_array_equal(np.concatenate(got[id(lazy)]), np.concatenate(got[id(eager)]))
    recorded = [u.stamp_ns for u in eager.pop_updates()]
    assert [u.stamp_ns for u in lazy.pop_updates()] == recorded
    if filt.lookahead_s == 0:
        # the data has just passed an update's stamp u: estimates before u leave it pending
        fresh = BandwidthTracker(filt, ['a', 'b'], 2)
        u = T0 + 12 * round(filt.update_s * 1e9)
        k = int(np.searchsorted(t, u, side='right')) + 1
        fresh.observe(t[:k], x[:k], seg[:k])
        assert fresh.pending >= 1
        fresh.coordinates(t[k - 20:k - 2])
        assert fresh.pending >= 1
        fresh.coordinates(t[k - 1:k])                        # a stamp after u needs it
        assert fresh.pending == 0
    # with no estimate at all, at most MAX_PENDING wait: the history they need stays short
    idle = BandwidthTracker(filt, ['a', 'b'], 2)
    for lo in range(0, t.shape[0], 7):
        idle.observe(t[lo:lo + 7], x[lo:lo + 7], seg[lo:lo + 7])
        assert idle.pending <= adaptive.MAX_PENDING
    assert [u.stamp_ns for u in idle.pop_updates()] == recorded   # popping runs the rest


def test_a_pipeline_that_updates_after_each_pop_gives_the_same_rows():
    """What a node does (the window updates after publishing) changes no result."""
    s = synthesize(SynthConfig(strokes=6, seed=23))
    out = []
    for idle in (False, True):
        pipe = Pipeline(PipelineConfig.adaptive())
        rows, pending = [], 0
        step = 4_000_000_000 // 200                          # 20 ms of each stream
        for k in range(0, int((s.joint_stamp_ns[-1] - s.joint_stamp_ns[0]) // step) + 1):
            lo, hi = s.joint_stamp_ns[0] + k * step, s.joint_stamp_ns[0] + (k + 1) * step
            j = (s.joint_stamp_ns >= lo) & (s.joint_stamp_ns < hi)
            h = (s.handle_stamp_ns >= lo) & (s.handle_stamp_ns < hi)
            e = (s.seat_stamp_ns >= lo) & (s.seat_stamp_ns < hi)
            pipe.push_joint_states(s.joint_stamp_ns[j], s.joint_names, s.joint_position[j])
            zh, zs = np.zeros(h.sum()), np.zeros(e.sum())
            pipe.push_handle(s.handle_stamp_ns[h], 'ergometer',
                             np.stack([zh, s.handle_fy[h], s.handle_fz[h]], 1))
            pipe.push_seat(s.seat_stamp_ns[e], 'ergometer', np.stack([zs, zs, s.seat_fz[e]], 1))
            rows.append(pipe.pop())
            pending += sum(t.pending for t in pipe._sync.trackers.values())
            if idle:
                pipe.run_pending_updates(most=1)          # what a node does
        rows.append(pipe.flush())
        out.append((np.concatenate([r.stamp_ns for r in rows]),
                    np.concatenate([r.torques for r in rows]), pending))
    assert out[0][2] > 0                                    # pops did leave updates pending
    np.testing.assert_array_equal(out[0][0], out[1][0])
    np.testing.assert_array_equal(out[0][1], out[1][1])


def test_noise_gain_is_the_sum_of_squared_least_squares_weights():
    """The noise gain (its phases solved together) against each window and phase fitted on
    its own with numpy's weighted least squares (``pinv``): the estimator's weights are the
    rows of the pseudo-inverse, and their sum of squares is the gain. rel 1e-9: the gain
    solves the normal equations in tau / h (|tau / h| <= 2, condition about 1e3, squared
    1e6, times eps: 1e-10 at worst), the reference an SVD in seconds."""
    for period, deriv, kernel in ((0.005, 2, 'triweight'), (0.001, 0, 'triweight'),
                                  (0.004, 1, 'uniform')):
        windows, lags = np.array([0.05, 0.2, 0.8]), np.array([0.025, 0.06, 0.06])
        for g, (w, lag) in enumerate(zip(windows, lags, strict=True)):
            got = kernels.noise_gain(period, w, lag, 3, deriv, kernel, phases=4)
            gains = []
            for phase in np.arange(4) / 4:
                i = np.arange(np.ceil((lag - w) / period + phase - 1e-9),
                              np.floor(lag / period + phase + 1e-9) + 1)
                tau = (i - phase) * period
                kw = kernels.kernel_weights(tau / (w - lag), kernel)
                V = tau[:, None] ** np.arange(4)
                pinv = np.linalg.pinv(np.sqrt(kw)[:, None] * V) * np.sqrt(kw)   # (4, n)
                weights = pinv[deriv] * math.factorial(deriv)
                gains.append(weights @ weights)
            assert got == pytest.approx(np.mean(gains), rel=1e-9), (period, deriv, g)
    assert kernels.noise_gain(0.05, 0.1, 0.05, 3, 2) == np.inf   # 3 samples: no fit


def test_the_response_on_a_frequency_grid_is_the_response():
    """The bias tables' route (phase factors as products of powers) against ``response``
    (a cosine and sine per frequency and node): the same sum to a few ulp of its terms."""
    for df, count, window, lag, deriv in ((1 / 6.0, 241, 0.8, 0.06, 0), (1 / 6.0, 241, 0.025,
                                          0.0125, 2), (0.37, 1, 0.2, 0.1, 1), (0.5, 97, 0.3,
                                                                               0.06, 1)):
        f = np.arange(count) * df
        want = kernels.response(f, window, lag, 3, deriv, 'triweight')
        got = kernels.response_on_grid(df, count, window, lag, 3, deriv, 'triweight')
        # the terms' size: the response, or the ideal derivative's gain (2 pi f)^d at the
        # highest frequency or the window's own (a derivative's response vanishes at 0 Hz)
        scale = np.abs(want).max() + (2 * np.pi * max(f[-1], 1 / window)) ** deriv
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-13 * scale)


def test_settings_are_checked():
    with pytest.raises(ParameterError, match='lookahead_s'):
        AdaptiveFilter(lookahead_s=5.0)
    with pytest.raises(ParameterError, match='method'):
        AdaptiveFilter(method='magic')
    with pytest.raises(ParameterError, match='groups'):
        AdaptiveFilter(groups=(('q1', 'q2'), ('q2',)))
    with pytest.raises(ParameterError, match='kernel'):
        LocalPolyFilter(kernel='gauss')
    with pytest.raises(ParameterError, match='max_buffer_s'):
        PipelineConfig(filt=AdaptiveFilter.offline()).sync_config()


def test_the_smallest_benchmark_configuration_runs():
    """bench/bench_estimation.py's smallest configuration, short (no timing asserted)."""
    from bench import bench_estimation as bench
    cfg = bench.TUNING[0]
    scores, extra = bench.run_case(cfg, 1, bench.estimators(False), 12.0)
    moving = extra['moving']
    for name in ('ref', 'best BW', *bench.MAIN):
        r = bench.ratios(scores[name], scores['ref'], moving)
        assert np.all(np.isfinite(r)) and np.all(r > 0.1) and np.all(r < 3.0), (name, r)
    assert set(extra['windows adaptive online']) == set(bench.CHANNELS)
