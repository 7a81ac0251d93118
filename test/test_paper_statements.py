"""The paper's published statements (section 3.2, Figs. 5-13, conclusions) on scenarios A, B.

Two sources: the synthesiser's noiseless truth (exact q, qd, qdd, forces, paper torques, one
stroke at 1 kHz) and the bundled bags run through the whole offline pipeline (noise, jitter,
filtering, stroke detection, phase normalisation), next to the same sessions without noise
(the filter's own bias, measured on the truth). Every bound says where it comes from: the
paper's rounding, the synthesiser's stated noise levels and force profile, the filter's
weights, or a bias measured on the truth. Where our model does not reproduce a statement the
test asserts the deviation and its cause, as a finding. Measured values are quoted in the
comments (``pytest -q -s`` prints them too); docs/report.md discusses them.
"""

import numpy as np
import pytest

from ergorow_ros.analytics import StrokeConfig, phase_profile
from ergorow_ros.estimation.localpoly import estimate
from ergorow_ros.model import hand_position, paper_params, paper_torques, shoulder_position
from ergorow_ros.model.dynamics import A_INV, inertia_matrix
from ergorow_ros.model.reconstruction import anatomical_angles, reconstruct
from ergorow_ros.offline.process import process_bag
from ergorow_ros.offline.synth_bag import write_synth_bag
from ergorow_ros.stream.pipeline import Pipeline, PipelineConfig
from ergorow_ros.synth import (
    DRIVE_FRACTION,
    SCENARIO_HEIGHTS,
    SynthConfig,
    noiseless,
    synthesize,
)
from ergorow_ros.topics import GENERALIZED_NAMES

P = paper_params()
BAGS = {'A': 'bags/scenario_a', 'B': 'bags/scenario_b'}
BAG_SEEDS = {'A': 1, 'B': 2}                    # bags/README.md
PAPER_PEAK_NM = {'A': 150.0, 'B': 300.0}        # conclusions: T4, T5, T7 maxima
PAPER_PEAK_ROUNDING_NM = {'A': 5.0, 'B': 50.0}
# "approx 150" and "approx 300" N m: half a unit of the last significant digit, the paper's own
# rounding (150 is given to the ten, 300 to the hundred).
PAPER_Y7_0_M = {'A': 0.20, 'B': 0.33}           # section 3.2 / conclusions
Y7_ROUNDING_M = 0.005                           # printed to the cm (0.20, 0.33 m)
SHOULDER_ANCHOR_M = (-0.154, 0.654)             # DESIGN.md section 2, printed to the mm
T6_BOUND_NM, T8_BOUND_NM = 0.013, 0.1           # Fig. 10 scales
FIGURE_READING_PCT = 5.0
# The paper's time axes (0-100 %) carry ticks every 10 % or more: a peak's position is read to
# half a tick.
ORDER_OF_MAGNITUDE = 0.1                        # "no significant activity": 10x below the peak
DRIVE_SHARE = DRIVE_FRACTION
UPPER = [3, 4, 6]                               # T4, T5, T7 (0-based columns)
LOWER = [0, 1, 2]                               # T1, T2, T3
OFFLINE = PipelineConfig.offline()
BAG_CONFIG = SynthConfig()                      # the bags' noise levels and rates (defaults)


def _truth(scenario, flare_deg=0.0):
    cfg = noiseless(SynthConfig(scenario=scenario, strokes=1, kin_rate_hz=1000.0,
                                flare_deg=flare_deg))
    t = synthesize(cfg).truth
    phase = (t.stamp_ns - cfg.start_ns) * 1e-9 / cfg.period_s * 100.0
    return cfg, t, phase


@pytest.fixture(scope='module')
def truth():
    return {sc: _truth(sc) for sc in 'AB'}


def _process(bag, out):
    # The fixed offline filter: the bounds below come from its noise gains (_filter_gains),
    # the same for the clean and the noisy bags. The adaptive default chooses other windows
    # for clean and noisy data; its accuracy is measured in bench/bench_estimation.py.
    s = process_bag(bag, out, config=OFFLINE, rerun=False, progress=False)
    r = s.results
    ang = anatomical_angles(r.q, P)
    signals = np.column_stack([np.degrees(ang['elbow']), hand_position(r.q, P)[:, 1],
                               r.torques])
    return s, phase_profile(r.stamp_ns, signals, s.strokes)


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    """Pipeline results, strokes and phase profiles of the two bundled bags."""
    return {sc: _process(bag, tmp_path_factory.mktemp(f'bag_{sc}')) for sc, bag in BAGS.items()}


@pytest.fixture(scope='module')
def clean_bags(tmp_path_factory):
    """The same sessions without noise or jitter through the same pipeline: filter bias."""
    out = {}
    for sc in 'AB':
        tmp = tmp_path_factory.mktemp(f'clean_{sc}')
        cfg = noiseless(SynthConfig(scenario=sc, seed=BAG_SEEDS[sc]))
        bag = write_synth_bag(synthesize(cfg), tmp / 'bag', compression='zstd')
        out[sc] = _process(bag, tmp / 'out')
    return out


def _filter_gains(rate_hz, filt=OFFLINE.filt, jitter=BAG_CONFIG.jitter):
    """Noise gains |g0|, |g1| (1/s), |g2| (1/s^2) of the filter's x, xd, xdd estimates.

    Least-squares weights of the centred local polynomial on a uniform grid with the fewest
    samples the window can hold under the stamp jitter (the largest gains).
    """
    n = int(np.floor(filt.window_s * rate_hz * (1.0 - 2.0 * jitter))) + 1
    h = filt.window_s / 2.0
    tau = (np.arange(n) - (n - 1) / 2.0) / rate_hz / h
    G = np.linalg.pinv(np.vander(tau, filt.order + 1, increasing=True))
    return np.linalg.norm(G[0]), np.linalg.norm(G[1]) / h, 2.0 * np.linalg.norm(G[2]) / h**2


def _force_window(phase, handle_fy, level=0.8):
    """Phases (%) where the pull -F7y is at least ``level`` of its peak."""
    pull = -handle_fy
    inside = phase[pull >= level * pull.max()]
    return inside.min(), inside.max()


# --- T6, T8 (Fig. 10, conclusions) -----------------------------------------------------------

@pytest.mark.parametrize('scenario', 'AB')
def test_planar_arms_give_zero_t6_t8(truth, scenario):
    # Default arms are planar (flare 0, q6 = q8 = 0 and their rates exactly 0): the rows 6, 8
    # of I qdd - B - C vanish identically, so T6 = T8 = 0 exactly. (Through the pipeline too,
    # by the same construction: that says nothing about the estimator; the flared session
    # below tests T6, T8 through the pipeline.)
    _, t, _ = truth[scenario]
    assert np.abs(t.torques[:, [5, 7]]).max() == 0.0


def test_flared_arms_t6_t8_against_the_paper_bounds_scenario_a():
    # 3D variant: the elbows swivel out of the sagittal plane by up to ``flare_deg`` (0 over
    # 0-20 % and from 58 %, peak over 40-45 %). T6 and T8 are then inertial only (Q_ext and
    # C have no rows 6, 8).
    peaks, series = {}, {}
    for flare in (-1.0, 0.05, 1.0, 5.0):
        _, t, phase = _truth('A', flare)
        T = t.torques
        # paper: over 0-20 % the arms are straight and in the sagittal plane, so T6 = T8 = 0
        # (q6 = q8 = 0 and their rates exactly 0 there: rounding only)
        assert np.abs(T[phase <= 20.0][:, [5, 7]]).max() < 1e-12
        peaks[flare] = (np.abs(T[:, 5]).max(), np.abs(T[:, 7]).max(),
                        phase[np.argmax(np.abs(T[:, 5]))])
        series[flare] = T
    # Mirror symmetry: a flare of -1 deg is the mirror image (x -> -x, q6, q8 -> -q6, -q8) of
    # +1 deg, so T6, T8 change sign and T1..T5, T7 stay (to rounding).
    scale = np.abs(series[1.0]).max()
    np.testing.assert_allclose(series[-1.0][:, [5, 7]], -series[1.0][:, [5, 7]],
                               atol=1e-12 * scale)
    np.testing.assert_allclose(series[-1.0][:, [0, 1, 2, 3, 4, 6]],
                               series[1.0][:, [0, 1, 2, 3, 4, 6]], atol=1e-12 * scale)
    # Hence T6, T8 are odd in the flare phi: T6 / phi = a + O(phi^2). Between 0.05 and 1 deg
    # (phi <= 0.0175 rad) the slope changes by b phi^2 / a; with b / a of order one (the
    # flare enters through sines and cosines of order-one angles) that is below 1e-3.
    t6_per_deg, t8_per_deg = peaks[1.0][0], peaks[1.0][1]          # 0.269, 0.0168 N m / deg
    assert peaks[0.05][0] / 0.05 == pytest.approx(t6_per_deg, rel=1e-3)
    assert peaks[0.05][1] / 0.05 == pytest.approx(t8_per_deg, rel=1e-3)
    flare_max_t6 = T6_BOUND_NM / t6_per_deg                         # 0.048 deg
    flare_max_t8 = T8_BOUND_NM / t8_per_deg                         # 5.9 deg
    print(f'\nA flare: T6 {t6_per_deg:.4f} N m/deg (bound met below {flare_max_t6:.3f} deg, '
          f'peak at {peaks[1.0][2]:.1f} %), T8 {t8_per_deg:.4f} N m/deg (below '
          f'{flare_max_t8:.2f} deg)')
    # Findings. The paper's T6 scale (0.013 N m) needs a flare below the angle noise of the
    # synthetic sensor (0.3 deg), i.e. below what a sensor resolves; with a flare of 1 deg T6
    # is 20 times that scale. The T8 scale (0.1 N m) holds up to several degrees.
    assert flare_max_t6 < BAG_CONFIG.angle_noise_deg
    assert peaks[1.0][0] > 10 * T6_BOUND_NM and peaks[1.0][1] < T8_BOUND_NM
    # The paper's T6 peak is "at the final instant of the stroke phase (40 %)"; ours falls in
    # the arms' extension (45-58 %), outside the reading window 40 +- 5 %: not reproduced
    # (T6 follows qdd6, largest when the swivel unwinds, not when it holds at 40-45 %).
    assert 45.0 < peaks[1.0][2] < 58.0


def test_flared_arms_scenario_b_cross_the_pole_of_the_spherical_coordinates(truth):
    # In B (h = 0.30 m) the upper arm swings through the downward vertical near the finish:
    # the planar q5 changes sign (+54.4 deg at the catch, -2.9 deg at 40 %). There the
    # azimuth q6 is undefined, so any flare makes q6 swing towards +-90 deg (measured 88.7
    # deg with 1 deg of flare) and T6 (a generalised force on q6, not a physical moment) is
    # unbounded: the paper's bounds cannot be checked in B with our motion. Assert that.
    _, t, _ = truth['B']
    q5 = np.degrees(t.q[:, 4])
    assert q5.min() < 0.0 < q5.max()
    _, tf, _ = _truth('B', 1.0)
    assert np.degrees(np.abs(tf.q[:, 5])).max() > 45.0             # tens of degrees
    assert np.abs(tf.torques[:, 5]).max() > 1e2 * T6_BOUND_NM


def _pipeline_on_q(s, q_measured):
    """The offline pipeline fed with generalised coordinates (an arm-tracking sensor)."""
    pipe = Pipeline(OFFLINE)
    pipe.push_joint_states(s.joint_stamp_ns, list(GENERALIZED_NAMES), q_measured)
    zh, zs = np.zeros_like(s.handle_fy), np.zeros_like(s.seat_fz)
    pipe.push_handle(s.handle_stamp_ns, 'ergometer', np.stack([zh, s.handle_fy, s.handle_fz], 1))
    pipe.push_seat(s.seat_stamp_ns, 'ergometer', np.stack([zs, zs, s.seat_fz], 1))
    return pipe.flush()


def _noise_sigma(q, qd, qdd, rows, sigma, gains):
    """First-order std bound of torque rows from white noise ``sigma`` on every q_k.

    The filter turns a sample noise e_k into x, xd, xdd errors g0.e, g1.e, g2.e; the torque
    row j moves by sum_k (dT_j/dq_k g0 + dT_j/dqd_k g1 + dT_j/dqdd_k g2).e_k, whose std is at
    most sigma sqrt(sum_k (|dT/dq_k| |g0| + |dT/dqd_k| |g1| + |dT/dqdd_k| |g2|)^2).
    Partials: dT/dqdd = A^-1 I(q) exactly, the others by central differences.
    """
    zero = np.zeros(len(q))

    def torques(qq, qqd):
        return paper_torques(qq, qqd, qdd, zero, zero, zero, P)[:, rows]

    dqdd = np.abs((A_INV @ inertia_matrix(q, P))[:, rows, :])
    total = np.zeros((len(q), len(rows)))
    eps = 1e-6
    for k in range(8):
        step = np.zeros(8)
        step[k] = eps
        dq = np.abs(torques(q + step, qd) - torques(q - step, qd)) / (2 * eps)
        dqd = np.abs(torques(q, qd + step) - torques(q, qd - step)) / (2 * eps)
        total += (dq * gains[0] + dqd * gains[1] + dqdd[..., k] * gains[2]) ** 2
    return sigma * np.sqrt(total)


def test_flared_arms_t6_t8_through_the_pipeline():
    # Scenario A with 10 deg of flare (T6, T8 well above zero), generalised coordinates
    # measured with the bags' angle noise (0.3 deg on each q_k), the offline pipeline.
    # Tolerance per sample = filtering + noise:
    # * filtering: the torques of the filter's estimates of the exact q (the estimator on the
    #   noiseless truth, then the model) minus the truth. T6, T8 need no force and no seat
    #   term (rows 6, 8 of Q_ext and C are zero), so this is the whole bias;
    # * noise: 5 times the first-order std bound of _noise_sigma (5 sigma: < 1e-6 per sample).
    cfg = SynthConfig(scenario='A', flare_deg=10.0, strokes=4, seed=5)
    s = synthesize(cfg)
    rng = np.random.default_rng(11)
    sigma = np.radians(cfg.angle_noise_deg)
    res = _pipeline_on_q(s, s.truth.q + rng.normal(0.0, sigma, s.truth.q.shape))
    idx = np.searchsorted(s.truth.stamp_ns, res.stamp_ns)
    assert np.array_equal(s.truth.stamp_ns[idx], res.stamp_ns) and len(idx) > 800
    tq, tqd, tqdd = (x[idx] for x in (s.truth.q, s.truth.qd, s.truth.qdd))
    truth_T = s.truth.torques[idx][:, [5, 7]]
    # the filter on the exact truth (noiseless stamps = the same jittered stamps)
    fq, fqd, fqdd = estimate(s.joint_stamp_ns, s.truth.q, res.stamp_ns, OFFLINE.filt)
    zero = np.zeros(len(idx))
    filtered_T = paper_torques(fq, fqd, fqdd, zero, zero, zero, P)[:, [5, 7]]
    bias = np.abs(filtered_T - truth_T)
    noise = 5.0 * _noise_sigma(tq, tqd, tqdd, [5, 7], sigma, _filter_gains(cfg.kin_rate_hz))
    err = np.abs(res.torques[:, [5, 7]] - truth_T)
    assert np.all(err <= bias + noise), (err - bias - noise).max(axis=0)
    # and the pipeline is the model on the filter's estimates, up to the noise alone
    off = np.abs(res.torques[:, [5, 7]] - filtered_T)
    assert np.all(off <= noise), (off / noise).max(axis=0)
    peak_truth = np.abs(truth_T).max(axis=0)
    peak_pipe = np.abs(res.torques[:, [5, 7]]).max(axis=0)
    print(f'\nA, {cfg.flare_deg:.0f} deg flare: T6 peak truth {peak_truth[0]:.2f}, pipeline {peak_pipe[0]:.2f} '
          f'N m; T8 {peak_truth[1]:.3f}, {peak_pipe[1]:.3f} N m; filter bias up to '
          f'{bias.max(axis=0).round(3)}, 5-sigma noise up to {noise.max(axis=0).round(3)}, '
          f'noise used up to {(off / noise).max(axis=0).round(2)} of it')
    # Finding: the 0.15 s window cannot follow the arms' swivel (it unwinds in 0.3 s,
    # 45-58 %): the filter alone takes T6's peak down by a fifth and puts errors of qdd5,
    # qdd7 into T8 through the inertial couplings, several times T8 itself. Through the
    # pipeline T6 still exceeds the paper's scale by two orders of magnitude.
    assert peak_pipe[0] > 1e2 * T6_BOUND_NM
    assert bias[:, 1].max() > peak_truth[1]


# --- T4, T5, T7 peaks (conclusions: ~150 N m in A, ~300 N m in B) ----------------------------

@pytest.mark.parametrize('scenario', 'AB')
def test_handle_force_enters_t1_to_t5_t7_as_its_moment_about_the_ankle(truth, scenario):
    # Q_ext row 7 is y7 F7z - z7 F7y and column 7 of A^-1 has ones in rows 1-5 and 7: so the
    # handle force adds z7 F7y - y7 F7z to T1..T5, T7 and nothing to T6, T8 (closed form with
    # the hand point from the forward kinematics; 1e-9 of the scale: rounding).
    cfg, t, _ = truth[scenario]
    bare = paper_torques(t.q, t.qd, t.qdd, t.seat_fz, 0.0 * t.handle_fy, 0.0 * t.handle_fz, P)
    hand = hand_position(t.q, P)
    moment = hand[:, 2] * t.handle_fy - hand[:, 1] * t.handle_fz
    scale = np.abs(moment).max()
    np.testing.assert_allclose(t.torques[:, [0, 1, 2, 3, 4, 6]] - bare[:, [0, 1, 2, 3, 4, 6]],
                               np.repeat(moment[:, None], 6, axis=1), atol=1e-9 * scale)
    assert np.abs(t.torques[:, [5, 7]] - bare[:, [5, 7]]).max() == 0.0
    # z7 = h throughout, so the horizontal part is exactly h F7y
    np.testing.assert_allclose(hand[:, 2], cfg.h, atol=1e-12)


def _peak_parts(t, j):
    """T_j at its peak split into h F7y, the vertical pull's -y7 F7z and the body's own part."""
    k = int(np.argmax(np.abs(t.torques[:, j])))
    hand = hand_position(t.q[k], P)
    horizontal = hand[2] * t.handle_fy[k]
    vertical = -hand[1] * t.handle_fz[k]
    return t.torques[k, j], horizontal, vertical, t.torques[k, j] - horizontal - vertical


def test_t4_t5_t7_peaks_against_the_paper(truth):
    # Reproduced when within the paper's rounding (PAPER_PEAK_ROUNDING_NM). Measured:
    # A T4 -225.4, T5 -172.7, T7 -186.6 N m (+50, +15, +24 %): NOT reproduced;
    # B T4 -327.6, T5 -283.4, T7 -296.9 N m (+9, -6, -1 %): reproduced.
    for scenario, reproduced in (('A', False), ('B', True)):
        _, t, _ = truth[scenario]
        paper, rounding = PAPER_PEAK_NM[scenario], PAPER_PEAK_ROUNDING_NM[scenario]
        for j in UPPER:
            peak, horizontal, vertical, body = _peak_parts(t, j)
            print(f'\n{scenario} T{j + 1} {peak:.1f} = h F7y {horizontal:.1f} + (-y7 F7z) '
                  f'{vertical:.1f} + body {body:.1f} N m', end='')
            assert bool(abs(abs(peak) - paper) <= rounding) is reproduced, (scenario, j, peak)
            # the vertical pull acts with the horizontal one (the hand is behind the ankle,
            # y7 < 0, while F7z < 0 pulls down)
            assert np.sign(vertical) == np.sign(horizontal)
        # Why A is not: the handle's moment about the ankle alone, the part the paper's
        # "~150" reflects, already peaks beyond the rounding: h x 950 N (our assumed pull;
        # the paper's force record, Colloud et al. 2006, is not available) is 161.5 N m, and
        # the 80 N downward pull adds up to 30 N m at the T5, T7 peaks, the hand being
        # 0.37-0.40 m behind the ankle then (B: 0.20-0.22 m, 16-18 N m). In B the same
        # moment peaks at 299.9 N m, the paper's value.
        hand = hand_position(t.q, P)
        moment = np.abs(hand[:, 2] * t.handle_fy - hand[:, 1] * t.handle_fz).max()
        assert bool(abs(moment - paper) <= rounding) is reproduced, moment
    # T4 = F4 + F5 + F7 also carries the head-trunk's own inertia, accelerating backwards
    # (about -43 N m at the T4 peak in both scenarios), with the handle's sense; T5 carries
    # the arms' weight and inertia against it (+16 N m); T7 the forearm's (+3 N m).
    for scenario in 'AB':
        _, t, _ = truth[scenario]
        bodies = {j: _peak_parts(t, j)[3] for j in UPPER}
        pull_sign = np.sign(_peak_parts(t, 3)[1])
        assert np.sign(bodies[3]) == pull_sign and np.sign(bodies[4]) == -pull_sign
        assert abs(bodies[6]) < abs(bodies[4]) < abs(bodies[3])


@pytest.mark.parametrize('scenario', 'AB')
def test_pipeline_peaks_follow_the_truth(truth, bags, clean_bags, scenario):
    # The mean over strokes of each stroke's T4, T5, T7 peak through the pipeline against the
    # truth's peak. Tolerance = filter bias (the noiseless session through the same pipeline:
    # < 0.1 %) + 3 s, s the spread of the per-stroke peaks over the 4 strokes: a maximum of
    # noisy samples is biased up by up to about their noise, and the mean of 4 strokes
    # scatters by s / 2. Measured: the pipeline is 0.2-3 % high (A T4 +3.7 N m, s = 2.2;
    # B T4 +9.4 N m, s = 8.6), the noiseless one within 0.1 %.
    _, t, _ = truth[scenario]
    _, prof = bags[scenario]
    _, clean = clean_bags[scenario]
    for j in UPPER:
        peak = np.abs(t.torques[:, j]).max()
        per_stroke = np.abs(prof.curves[:, :, 2 + j]).max(axis=1)
        bias = abs(np.abs(clean.curves[:, :, 2 + j]).max(axis=1).mean() - peak)
        spread = per_stroke.std(ddof=1)
        print(f'\n{scenario} T{j + 1}: truth {peak:.1f}, per-stroke peaks '
              f'{per_stroke.round(1)} (s = {spread:.2f}), noiseless bias {bias:.2f} N m', end='')
        assert abs(per_stroke.mean() - peak) <= bias + 3.0 * spread, (j, per_stroke, bias)


def test_b_over_a_ratio_of_the_upper_body_peaks(truth):
    # Paper: "the activity of the moments of force is lower in the A-cycle than in the
    # B-cycle": ratio > 1. Ours: T4 1.45, T5 1.64, T7 1.59, all below h_B / h_A = 1.765
    # (the paper's own 300 / 150 = 2.0 is above it): only the horizontal pull's moment h F7y
    # scales with h; the vertical pull's -y7 F7z is larger in A, where the hand is further
    # behind the ankle at the peaks, and the body's own part is the same motion in A and B.
    h_ratio = SCENARIO_HEIGHTS['B'] / SCENARIO_HEIGHTS['A']
    peaks = {sc: np.abs(truth[sc][1].torques[:, UPPER]).max(axis=0) for sc in 'AB'}
    ratio = peaks['B'] / peaks['A']
    print(f'\nB/A peak ratios T4, T5, T7: {np.round(ratio, 3)} (h_B/h_A = {h_ratio:.3f})')
    assert np.all(ratio > 1.0)
    assert np.all(ratio < h_ratio)
    for j in UPPER:
        parts = {sc: _peak_parts(truth[sc][1], j) for sc in 'AB'}
        assert abs(parts['A'][2]) > abs(parts['B'][2])            # vertical pull: A > B
    # the horizontal-force moment h F7y alone scales exactly with h
    fy = {sc: truth[sc][1].handle_fy.min() for sc in 'AB'}
    horizontal = {sc: SCENARIO_HEIGHTS[sc] * fy[sc] for sc in 'AB'}
    assert horizontal['B'] / horizontal['A'] == pytest.approx(h_ratio, rel=1e-12)


# --- timing of the extrema (conclusions) --------------------------------------------------

def _detector_ends(t_s, v, cfg: StrokeConfig):
    """Catch and finish (s) the stroke detector's rule gives on a handle velocity ``v``.

    Catch: the first downward crossing of -B extrapolated with the next crossing of -M;
    finish: the last upward crossing of -B extrapolated with the crossing of -M before it
    (module notes of ergorow_ros.analytics.stroke_detection), B = turn speed, M = move speed. Also
    the sensitivities |dt/dv| of both (s per m/s): a velocity error dv moves a crossing by
    dv / a (a = acceleration there), the catch by M / (M - B) times that of its -B crossing
    minus B / (M - B) times that of its -M crossing (added in magnitude: any correlation).
    """
    B, M = cfg.turn_speed_mps, cfg.move_speed_mps
    a = np.gradient(v, t_s)

    def cross(level, first):
        below = v < -level
        k = np.flatnonzero(below[1:] != below[:-1])
        k = k[0] if first else k[-1]
        return (t_s[k] + (-level - v[k]) / (v[k + 1] - v[k]) * (t_s[k + 1] - t_s[k]),
                1.0 / abs(a[k]))

    (t_b, s_b), (t_m, s_m) = cross(B, True), cross(M, True)
    catch = t_b - (t_m - t_b) * B / (M - B)
    (t_b2, s_b2), (t_m2, s_m2) = cross(B, False), cross(M, False)
    finish = t_b2 + (t_b2 - t_m2) * B / (M - B)
    k1, k2 = M / (M - B), B / (M - B)
    return catch, finish, k1 * s_b + k2 * s_m, k1 * s_b2 + k2 * s_m2


def _reading_window(cfg):
    """Phases (%) 'at the peaks of the handle forces': F7y's and F7z's peaks +- a reading."""
    drive = 100.0 * DRIVE_FRACTION
    return (drive * cfg.pull_peak_at - FIGURE_READING_PCT,
            drive * cfg.vertical_peak_at + FIGURE_READING_PCT)


@pytest.mark.parametrize('scenario', 'AB')
def test_drive_extrema_of_the_torques_at_the_handle_force_peak(truth, bags, scenario):
    # "The maximum and minimum values occur at the same instants as the peaks of the external
    # forces": F7y peaks at 16 %, F7z at 18 %; read to half a tick, 11-23 %. Truth: T4, T5,
    # T7 at 16.9-19.9 %, T1-T3 drive extrema at 20.7-22.0 % (both scenarios; they lag the
    # pull because the legs' and trunk's own dynamics add to the handle's moment).
    cfg, t, phase = truth[scenario]
    lo, hi = _reading_window(cfg)
    drive = phase <= 100 * DRIVE_SHARE
    T = t.torques[drive]
    for j in LOWER + UPPER:
        at = phase[drive][np.argmax(np.abs(T[:, j]))]
        assert lo <= at <= hi, f'T{j + 1} {scenario}: extremum at {at:.1f} %'
    # Through the pipeline only the sharp T4, T5, T7 peaks are located reliably (the T1-T3
    # drive extrema are flat plateaus, T3 about -530 to -560 N m over 20-55 % in A). The
    # detected strokes put the phase axis on the detector's catch and finish (the rule on
    # the exact velocity, _detector_ends): map the window onto that axis; +-1 % for the
    # profile's 1 % grid and the stroke-to-stroke scatter of the detected ends.
    ts = (t.stamp_ns - t.stamp_ns[0]) * 1e-9
    vy = np.gradient(hand_position(t.q, P)[:, 1], ts)
    catch, finish, _, _ = _detector_ends(ts, vy, StrokeConfig())

    def detected_phase(pct):
        when = pct / 100.0 * cfg.period_s
        return 100.0 * DRIVE_SHARE * (when - catch) / (finish - catch)

    _, prof = bags[scenario]
    for j in UPPER:
        at = prof.phase_pct[np.argmax(np.abs(prof.mean[:, 2 + j]))]
        assert detected_phase(lo) - 1.0 <= at <= detected_phase(hi) + 1.0, \
            f'T{j + 1} {scenario} pipeline: {at:.1f} %'


@pytest.mark.parametrize('scenario', 'AB')
def test_t5_t7_quiet_in_the_recovery(truth, scenario):
    # "In the recovery phase, T5 and T7 show no significant activity": taken as an order of
    # magnitude below the drive peak. T7: 4.5 % (A), 3.4 % (B): reproduced. T5: 13 % (A) and
    # 17 % (B), 23 and 49 N m at 47.6 %: NOT reproduced. What is true: its quasi-static part
    # (the arms' weight and the 30 N recoil at h) stays at 2.5 % of the peak; the excess is
    # the arms' inertia as they extend in 0.3 s (45-58 %, from the finish bend of 46 deg in
    # A and 93 deg in B), which the paper's description leaves out.
    _, t, phase = truth[scenario]
    rec = phase > 100 * DRIVE_SHARE
    zero = np.zeros_like(t.handle_fy)
    quasi_static = paper_torques(t.q, 0 * t.qd, 0 * t.qdd, t.seat_fz, t.handle_fy,
                                 t.handle_fz, P)
    inertial = t.torques - quasi_static
    body_only = paper_torques(t.q, t.qd, t.qdd, zero, zero, zero, P)
    np.testing.assert_allclose(inertial, body_only - paper_torques(t.q, 0 * t.qd, 0 * t.qdd,
                                                                    zero, zero, zero, P),
                               atol=1e-9)
    for j, quiet in ((4, False), (6, True)):
        peak = np.abs(t.torques[~rec, j]).max()
        assert bool(np.abs(t.torques[rec, j]).max() < ORDER_OF_MAGNITUDE * peak) is quiet
        assert np.abs(quasi_static[rec, j]).max() < ORDER_OF_MAGNITUDE * peak
    assert np.abs(inertial[rec, 4]).max() > ORDER_OF_MAGNITUDE * np.abs(t.torques[~rec, 4]).max()


# --- drive, straight arms, y7(0) ----------------------------------------------------------

@pytest.mark.parametrize('scenario', 'AB')
def test_drive_is_0_to_40_percent_with_straight_arms_over_0_to_20(truth, scenario):
    cfg, t, phase = truth[scenario]
    assert np.all(t.finish_ns - t.catch_ns == round(DRIVE_SHARE * cfg.period_s * 1e9))
    y7 = hand_position(t.q, P)[:, 1]
    drive = phase <= 100 * DRIVE_SHARE
    assert np.all(np.diff(y7[drive]) <= 1e-12)                    # pulled back throughout
    assert y7[drive][-1] == pytest.approx(y7.min(), abs=1e-12)     # nearest the body at 40 %
    elbow = anatomical_angles(t.q, P)['elbow']
    # straight to rounding (the elbow bend is a primary variable, exactly 0 over 0-20 %)
    np.testing.assert_allclose(elbow[phase <= 20.0], np.pi, atol=1e-12)
    # then bending throughout the rest of the drive (strictly: a C-infinity step is strictly
    # monotone inside its transition), most bent at 40 %
    bending = (phase > 21.0) & (phase < 39.0)
    assert np.all(np.diff(elbow[bending]) < 0.0)
    assert elbow[drive][-1] == pytest.approx(elbow.min(), abs=1e-12)


def _reach_noise(t, phase, noise_rad, noise_m):
    """Std (m) of the shoulder-hand distance |S - H| the pipeline computes, over 0-20 %.

    First order in the bags' input noise: 4 anatomical angles (noise_rad each) and the
    handle's y7 and height (noise_m each), through the reconstruction with the seat
    constraint enforced (the pipeline's default), by central differences.
    """
    sel = phase <= 20.0
    ang = anatomical_angles(t.q[sel], P)
    hand = hand_position(t.q[sel], P)
    inputs = [ang[k] for k in ('ankle', 'knee', 'lumbosacral', 'thoracolumbar')]
    inputs += [hand[:, 1], hand[:, 2]]

    def reach(x):
        rec = reconstruct(*x, P, enforce_seat=True)
        s = shoulder_position(rec.q, P)
        return np.hypot(x[4] - s[..., 1], x[5] - s[..., 2])

    var = np.zeros(sel.sum())
    for i, sigma in enumerate([noise_rad] * 4 + [noise_m] * 2):
        eps = 1e-7
        up, down = list(inputs), list(inputs)
        up[i], down[i] = inputs[i] + eps, inputs[i] - eps
        var += ((reach(up) - reach(down)) / (2 * eps) * sigma) ** 2
    return np.sqrt(var).max()


@pytest.mark.parametrize('scenario', 'AB')
def test_straight_arms_and_drive_through_the_pipeline(truth, bags, clean_bags, scenario):
    s, prof = bags[scenario]
    _, clean = clean_bags[scenario]
    cfg, t, phase = truth[scenario]
    l5, l6 = P.l[4], P.l[5]
    # Straight arms over 0-20 %: the pipeline gets the elbow from |S - H|, clipped at full
    # reach, so a reach error delta < 0 bends the arm by beta = sqrt(2 L |delta| / (l5 l6))
    # (law of cosines near 180 deg, L = l5 + l6) and delta > 0 leaves it straight: on
    # average, with delta ~ N(0, s_D), E[beta] = 0.411 sqrt(2 L s_D / (l5 l6)) (0.411 =
    # E[sqrt(max(z, 0))]). The filter and the mean over strokes are linear (bend in, bend
    # out) and keep that mean; its scatter, std(beta) / sqrt(n_strokes / |g0|^2), gets 4x.
    s_D = _reach_noise(t, phase, np.radians(BAG_CONFIG.angle_noise_deg),
                       BAG_CONFIG.handle_noise_m)
    scale = np.sqrt(2 * (l5 + l6) * s_D / (l5 * l6))
    mean_beta = 0.411 * scale
    std_beta = scale * np.sqrt(0.399 - 0.411**2)           # E[beta^2] = scale^2 E[z+]
    g0 = _filter_gains(BAG_CONFIG.kin_rate_hz)[0]
    bound = np.degrees(np.pi - mean_beta - 4.0 * std_beta * g0 / np.sqrt(len(s.strokes)))
    measured = prof.mean[prof.phase_pct <= 20.0, 0].min()
    print(f'\n{scenario}: |S-H| noise {s_D * 1e3:.1f} mm, expected mean bend '
          f'{np.degrees(mean_beta):.1f} deg: straight-arm elbow >= {bound:.1f}, '
          f'measured {measured:.1f} deg')
    assert measured > bound
    assert clean.mean[clean.phase_pct <= 20.0, 0].min() > 179.0      # no noise: straight
    assert prof.mean[np.searchsorted(prof.phase_pct, 40.0), 0] < 140.0     # bent at 40 %
    # The detected drive is shorter than the synthesiser's 40 %: the handle creeps below the
    # detector's turn speed (0.05 m/s) for ~75 ms after the catch and before the finish, both
    # ends being C-infinity plateaus. On the exact velocity the detector's rule gives 0.344
    # (A) and 0.348 (B); the filter rounds the velocity through the turns and spreads them
    # back towards the true ends (noiseless pipeline: 0.348, 0.352). Noise: the velocity
    # error, |g1| x the handle noise (15 mm/s), moves the catch and the finish by dv x
    # |dt/dv| (_detector_ends); the detected share lies within 4 sigma of the noiseless one.
    ts = (t.stamp_ns - t.stamp_ns[0]) * 1e-9
    vy = np.gradient(hand_position(t.q, P)[:, 1], ts)
    catch, finish, dt_catch, dt_finish = _detector_ends(ts, vy, StrokeConfig())
    expected = (finish - catch) / cfg.period_s

    def share(strokes):
        return np.array([x.drive_s / (x.drive_s + x.recovery_s) for x in strokes])

    shares, clean_shares = share(s.strokes), share(clean_bags[scenario][0].strokes)
    sigma_v = _filter_gains(BAG_CONFIG.kin_rate_hz)[1] * BAG_CONFIG.handle_noise_m
    sigma_share = sigma_v * np.hypot(dt_catch, dt_finish) / cfg.period_s
    print(f'{scenario}: drive share exact-velocity rule {expected:.4f}, noiseless pipeline '
          f'{clean_shares.round(4)}, bag {shares.round(4)}, sigma {sigma_share:.4f}')
    assert len(shares) >= 3
    assert np.all(expected <= clean_shares) and np.all(clean_shares < DRIVE_SHARE)
    assert np.all(np.abs(shares - clean_shares.mean()) <= 4.0 * sigma_share), shares


@pytest.mark.parametrize('scenario', 'AB')
def test_y7_at_the_catch(truth, bags, scenario):
    # y7(0) = 0.20 / 0.33 m (paper, section 3.2): truth 0.19997 / 0.33004 m, within the
    # paper's rounding; and the catch posture puts the shoulder on the design brief's anchor
    # (Y4, Z4) = (-0.154, 0.654) m, printed to the mm (measured -0.1541, 0.6544).
    paper = PAPER_Y7_0_M[scenario]
    _, t, _ = truth[scenario]
    assert hand_position(t.q[0], P)[1] == pytest.approx(paper, abs=Y7_ROUNDING_M)
    np.testing.assert_allclose(shoulder_position(t.q[0], P)[1:], SHOULDER_ANCHOR_M, atol=5e-4)
    # Pipeline: stroke mean at 0 % (the detected catch, after the true one while the handle
    # creeps) and the most forward point of the mean profile, against the truth: the creep
    # over the detector's catch delay (exact motion) + 3 x the per-stroke spread at 0 %.
    _, prof = bags[scenario]
    y7 = hand_position(t.q, P)[:, 1]
    spread = prof.curves[:, 0, 1].std(ddof=1)
    ts = (t.stamp_ns - t.stamp_ns[0]) * 1e-9
    catch, _, _, _ = _detector_ends(ts, np.gradient(y7, ts), StrokeConfig())
    creep = y7[0] - np.interp(catch, ts, y7)
    for value in (prof.mean[0, 1], prof.mean[:, 1].max()):
        assert abs(value - y7[0]) <= creep + 3.0 * spread, (value, creep, spread)
        assert value == pytest.approx(paper, abs=Y7_ROUNDING_M)
