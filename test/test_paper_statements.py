"""The paper's published statements (section 3.2, Figs. 5-13, conclusions) on scenarios A, B.

Two sources: the synthesiser's noiseless truth (exact q, qd, qdd, forces, paper torques, one
stroke at 1 kHz) and the bundled bags run through the whole offline pipeline (noise, jitter,
filtering, stroke detection, phase normalisation). Measured values are quoted in the
comments (``pytest -q -s`` prints them too); docs/report.md discusses them.
"""

import numpy as np
import pytest

from ergorow_ros.analytics import StrokeConfig, phase_profile
from ergorow_ros.model import hand_position, paper_params, paper_torques
from ergorow_ros.model.reconstruction import anatomical_angles
from ergorow_ros.ros.process import process_bag
from ergorow_ros.synth import SCENARIO_HEIGHTS, SynthConfig, noiseless, synthesize

P = paper_params()
BAGS = {'A': 'bags/scenario_a', 'B': 'bags/scenario_b'}
PAPER_PEAK_NM = {'A': 150.0, 'B': 300.0}        # conclusions: T4, T5, T7 maxima
PAPER_Y7_0_M = {'A': 0.20, 'B': 0.33}           # section 3.2 / conclusions
T6_BOUND_NM, T8_BOUND_NM = 0.013, 0.1           # Fig. 10 scales
DRIVE_SHARE = 0.4
UPPER = [3, 4, 6]                               # T4, T5, T7 (0-based columns)
LOWER = [0, 1, 2]                               # T1, T2, T3


def _truth(scenario, flare_deg=0.0):
    cfg = noiseless(SynthConfig(scenario=scenario, strokes=1, kin_rate_hz=1000.0,
                                flare_deg=flare_deg))
    t = synthesize(cfg).truth
    phase = (t.stamp_ns - cfg.start_ns) * 1e-9 / cfg.period_s * 100.0
    return cfg, t, phase


@pytest.fixture(scope='module')
def truth():
    return {sc: _truth(sc) for sc in 'AB'}


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    """Pipeline results, strokes and phase profiles of the two bundled bags."""
    out = {}
    for sc, bag in BAGS.items():
        s = process_bag(bag, tmp_path_factory.mktemp(f'bag_{sc}'), rerun=False, progress=False)
        r = s.results
        ang = anatomical_angles(r.q, P)
        signals = np.column_stack([np.degrees(ang['elbow']), hand_position(r.q, P)[:, 1],
                                   r.torques])
        out[sc] = (s, phase_profile(r.stamp_ns, signals, s.strokes))
    return out


def _force_window(phase, handle_fy, level=0.8):
    """Phases (%) where the pull -F7y is at least ``level`` of its peak: 'at the peak'."""
    pull = -handle_fy
    inside = phase[pull >= level * pull.max()]
    return inside.min(), inside.max()


# --- T6, T8 (Fig. 10, conclusions) -----------------------------------------------------------

@pytest.mark.parametrize('scenario', 'AB')
def test_planar_arms_give_zero_t6_t8(truth, bags, scenario):
    # Default arms are planar (flare 0, q6 = q8 = 0): the rows 6, 8 of I qdd - B - C vanish
    # identically, so T6 = T8 = 0 exactly, in the truth and through the pipeline.
    _, t, _ = truth[scenario]
    assert np.abs(t.torques[:, [5, 7]]).max() == 0.0
    s, _ = bags[scenario]
    assert np.abs(s.results.torques[:, 5]).max() < T6_BOUND_NM
    assert np.abs(s.results.torques[:, 7]).max() < T8_BOUND_NM


def test_flared_arms_t6_t8_against_the_paper_bounds_scenario_a():
    # 3D variant: the elbows swivel out of the sagittal plane by up to ``flare_deg`` (0 over
    # 0-20 % and from 58 %, peak over 40-45 %). T6 and T8 are then inertial only (Q_ext and
    # C have no rows 6, 8), so they scale linearly with a small flare.
    peaks = {}
    for flare in (0.05, 1.0, 5.0):
        _, t, phase = _truth('A', flare)
        T = t.torques
        # paper: over 0-20 % the arms are straight and in the sagittal plane, so T6 = T8 = 0
        assert np.abs(T[phase <= 20.0][:, [5, 7]]).max() < 1e-12
        peaks[flare] = (np.abs(T[:, 5]).max(), np.abs(T[:, 7]).max(),
                        phase[np.argmax(np.abs(T[:, 5]))])
    t6_per_deg, t8_per_deg = peaks[1.0][0], peaks[1.0][1]          # 0.188, 0.0182 N m / deg
    # linear in the flare to 2 % between 0.05 and 1 deg (quadratic terms are O(flare^2))
    assert peaks[0.05][0] / 0.05 == pytest.approx(t6_per_deg, rel=0.02)
    assert peaks[0.05][1] / 0.05 == pytest.approx(t8_per_deg, rel=0.02)
    flare_max_t6 = T6_BOUND_NM / t6_per_deg                         # 0.069 deg
    flare_max_t8 = T8_BOUND_NM / t8_per_deg                         # 5.5 deg
    print(f'\nA flare: T6 {t6_per_deg:.4f} N m/deg (bound met below {flare_max_t6:.3f} deg, '
          f'peak at {peaks[1.0][2]:.1f} %), T8 {t8_per_deg:.4f} N m/deg (below '
          f'{flare_max_t8:.2f} deg)')
    # What is true: the paper's T6 scale needs a flare under 0.1 deg, far below anything a
    # rower holds or a sensor resolves; the T8 scale holds up to several degrees.
    assert 0.03 < flare_max_t6 < 0.1
    assert 3.0 < flare_max_t8 < 10.0
    assert peaks[0.05][0] < T6_BOUND_NM and peaks[0.05][1] < T8_BOUND_NM
    assert peaks[1.0][0] > 10 * T6_BOUND_NM and peaks[1.0][1] < T8_BOUND_NM
    assert peaks[5.0][0] > 50 * T6_BOUND_NM


def test_flared_arms_scenario_b_cross_the_pole_of_the_spherical_coordinates(truth):
    # In B (h = 0.30 m) the upper arm swings through the downward vertical near the finish:
    # the planar q5 changes sign (+53.8 deg at the catch, -2.9 deg at 40 %). There the
    # azimuth q6 is undefined, so any flare makes q6 swing by tens of degrees and T6 (a
    # generalised force on q6, not a physical moment) is unbounded: the paper's bounds cannot
    # be checked in B with our motion. Assert that, rather than a bound.
    _, t, _ = truth['B']
    q5 = np.degrees(t.q[:, 4])
    assert q5.min() < 0.0 < q5.max()
    _, tf, _ = _truth('B', 1.0)
    assert np.degrees(np.abs(tf.q[:, 5])).max() > 45.0
    assert np.abs(tf.torques[:, 5]).max() > 1e2 * T6_BOUND_NM


# --- T4, T5, T7 peaks (conclusions: ~150 N m in A, ~300 N m in B) ----------------------------

@pytest.mark.parametrize('scenario', 'AB')
def test_handle_force_enters_t1_to_t5_t7_as_its_moment_about_the_ankle(truth, scenario):
    # Q_ext row 7 is y7 F7z - z7 F7y and column 7 of A^-1 has ones in rows 1-5 and 7: so the
    # handle force adds z7 F7y - y7 F7z to T1..T5, T7 and nothing to T6, T8 (closed form with
    # the hand point from the forward kinematics).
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


PEAK_TOL = 0.25
# Tolerance of the comparison with the paper's "~150" and "~300" N m: the paper's values are
# read off its Figs. 11-13 and come from a force record (Colloud et al. 2006) we do not have.
# If T ~ h |F7y|, they imply a peak pull of 150/0.17 = 880 N (A) and 300/0.30 = 1000 N (B);
# ours is 950 N, within 8 % of either. Our pull also has an 80 N downward component whose
# moment about the ankle, |y7 F7z| <= 0.3 m x 80 N = 24 N m, adds up to 16 % of 150 N m.
# 8 % + 16 % -> 25 %.


@pytest.mark.parametrize('scenario', 'AB')
def test_t5_t7_peak_near_the_paper_values(truth, bags, scenario):
    # truth: A T5 -173.6, T7 -186.6 (+16 %, +24 %); B T5 -284.7, T7 -296.9 (-5 %, -1 %)
    paper = PAPER_PEAK_NM[scenario]
    _, t, _ = truth[scenario]
    _, prof = bags[scenario]
    for j in (4, 6):
        peak = np.abs(t.torques[:, j]).max()
        assert peak == pytest.approx(paper, rel=PEAK_TOL), f'T{j + 1} {scenario}: {peak:.1f}'
        # through the pipeline the stroke-mean peak stays within 3 % of the truth (noise is
        # averaged over 4 strokes; the 0.15 s filter window barely rounds the 0.9 s bell)
        piped = np.abs(prof.mean[:, 2 + j]).max()
        assert piped == pytest.approx(peak, rel=0.03), f'T{j + 1} {scenario} pipeline'


def test_t4_peak_against_the_paper_values(truth):
    # B: T4 peaks at -327.6 N m (+9 %): within the tolerance. A: -225.4 N m, 50 % above
    # the paper's ~150: NOT reproduced. T4 = F4 + F5 + F7 also carries the head-trunk's own
    # inertial and gravity moment, -40 N m at that instant (the trunk is accelerating back-
    # wards, I44 ~ 3.3 kg m^2), on top of the handle moment z7 F7y - y7 F7z = -186 N m. What
    # is true: the handle part alone is within the tolerance, the total is not.
    for scenario, within in (('A', False), ('B', True)):
        _, t, _ = truth[scenario]
        paper = PAPER_PEAK_NM[scenario]
        k = np.argmax(np.abs(t.torques[:, 3]))
        hand = hand_position(t.q[k], P)
        handle_part = hand[2] * t.handle_fy[k] - hand[1] * t.handle_fz[k]
        body_part = t.torques[k, 3] - handle_part
        assert bool(abs(abs(t.torques[k, 3]) / paper - 1.0) <= PEAK_TOL) is within
        assert abs(handle_part) == pytest.approx(paper, rel=PEAK_TOL)
        assert np.sign(body_part) == np.sign(handle_part) and 20.0 < abs(body_part) < 60.0


def test_b_over_a_ratio_of_the_upper_body_peaks(truth):
    # h_B / h_A = 1.765 (the paper's own numbers give 300 / 150 = 2.0). Ours: T4 1.45,
    # T5 1.64, T7 1.59. The handle moment about the ankle alone, z7 F7y - y7 F7z, peaks at
    # -190 (A) and -300 N m (B): ratio 1.58 = 0.89 h_B / h_A, because the vertical-force
    # term is larger in A (the hand is further back at the force peak: y7 = -0.29 m vs
    # -0.15 m). The body's own dynamics then add nearly the same N m in A and B (same
    # motion): -40 / -33 N m to T4 (same sign: lowers the ratio), +15 N m to T5 (the arms'
    # weight, opposite sign: raises it), +3 N m to T7. Hence [0.8, 1.0] x h_B / h_A.
    h_ratio = SCENARIO_HEIGHTS['B'] / SCENARIO_HEIGHTS['A']
    peaks = {sc: np.abs(truth[sc][1].torques[:, UPPER]).max(axis=0) for sc in 'AB'}
    ratio = peaks['B'] / peaks['A']
    print(f'\nB/A peak ratios T4, T5, T7: {np.round(ratio, 3)} (h_B/h_A = {h_ratio:.3f})')
    assert np.all(ratio <= h_ratio) and np.all(ratio >= 0.8 * h_ratio)
    # the horizontal-force moment h F7y alone scales exactly with h
    fy = {sc: truth[sc][1].handle_fy.min() for sc in 'AB'}
    horizontal = {sc: SCENARIO_HEIGHTS[sc] * fy[sc] for sc in 'AB'}
    assert horizontal['B'] / horizontal['A'] == pytest.approx(h_ratio, rel=1e-12)


# --- timing of the extrema (conclusions) --------------------------------------------------

@pytest.mark.parametrize('scenario', 'AB')
def test_drive_extrema_of_the_torques_at_the_handle_force_peak(truth, bags, scenario):
    # "At the peak of the handle force" = while the pull is at least 80 % of its peak, the top
    # of the bell: 10.4-22.1 % of the cycle (the pull peaks at 16.0 %). The paper's figures
    # cannot be read more finely than that (ticks every 10-20 %). Truth: T1-T3 drive extrema
    # at 20.6-21.1 % (both scenarios), T4, T5, T7 at 16.9-19.9 %.
    _, t, phase = truth[scenario]
    lo, hi = _force_window(phase, t.handle_fy)
    drive = phase <= 100 * DRIVE_SHARE
    T = t.torques[drive]
    for j in LOWER + UPPER:
        at = phase[drive][np.argmax(np.abs(T[:, j]))]
        assert lo <= at <= hi, f'T{j + 1} {scenario}: extremum at {at:.1f} %'
    # Through the pipeline only the sharp T4, T5, T7 peaks are located reliably (the T1-T3
    # drive minima are flat plateaus, T3 about -530 to -560 N m over 20-55 % in A). The phase
    # axis of detected strokes is shifted by up to 3 % (the detected catch is ~50 ms late).
    _, prof = bags[scenario]
    for j in UPPER:
        at = prof.phase_pct[np.argmax(np.abs(prof.mean[:, 2 + j]))]
        assert lo - 3.0 <= at <= hi + 3.0, f'T{j + 1} {scenario} pipeline: {at:.1f} %'


@pytest.mark.parametrize('scenario', 'AB')
def test_t5_t7_quiet_in_the_recovery(truth, scenario):
    # "In the recovery phase, T5 and T7 show no significant activity": taken as below 15 % of
    # the drive peak (an order of magnitude down). Measured: T5 22 N m (A, 13 %) and 30 N m
    # (B, 11 %), T7 9 and 12 N m (4 %): the 30 N recoil at h, the arms' weight
    # (c5 + c6) g = 15 N m and their inertia as they extend.
    _, t, phase = truth[scenario]
    rec = phase > 100 * DRIVE_SHARE
    for j in (4, 6):
        assert np.abs(t.torques[rec, j]).max() < 0.15 * np.abs(t.torques[~rec, j]).max()


# --- drive, straight arms, y7(0) ----------------------------------------------------------

@pytest.mark.parametrize('scenario', 'AB')
def test_drive_is_0_to_40_percent_with_straight_arms_over_0_to_20(truth, scenario):
    cfg, t, phase = truth[scenario]
    assert np.all(t.finish_ns - t.catch_ns == round(DRIVE_SHARE * cfg.period_s * 1e9))
    y7 = hand_position(t.q, P)[:, 1]
    drive = phase <= 100 * DRIVE_SHARE
    assert np.all(np.diff(y7[drive]) <= 1e-12)                    # pulled back throughout
    assert y7[drive][-1] == pytest.approx(y7.min(), abs=1e-6)      # nearest the body at 40 %
    elbow = np.degrees(anatomical_angles(t.q, P)['elbow'])
    # straight to 1e-3 deg (arccos near 1 loses half the digits: 1e-5 deg measured)
    assert np.all(elbow[phase <= 20.0] > 180.0 - 1e-3)
    assert elbow[(phase > 25.0) & drive].max() < 179.0            # bent after 20 %
    assert elbow[drive][-1] == pytest.approx(elbow.min(), abs=1e-2)  # most bent at 40 %


def _expected_drive_share(t_s, v, period_s, cfg: StrokeConfig):
    """Drive share the stroke detector's rule gives on an exact handle velocity.

    Catch: the first downward crossing of -B extrapolated with the next crossing of -M;
    finish: the last upward crossing of -B extrapolated with the crossing of -M before it
    (module notes of ergorow_ros.analytics.strokes), B = turn speed, M = move speed.
    """
    B, M = cfg.turn_speed_mps, cfg.move_speed_mps

    def cross(level, first):
        below = v < -level
        k = np.flatnonzero(below[1:] != below[:-1])
        k = k[0] if first else k[-1]
        return t_s[k] + (-level - v[k]) / (v[k + 1] - v[k]) * (t_s[k + 1] - t_s[k])

    t_b, t_m = cross(B, True), cross(M, True)
    catch = t_b - (t_m - t_b) * B / (M - B)
    t_b2, t_m2 = cross(B, False), cross(M, False)
    finish = t_b2 + (t_b2 - t_m2) * B / (M - B)
    return (finish - catch) / period_s


@pytest.mark.parametrize('scenario', 'AB')
def test_straight_arms_and_drive_through_the_pipeline(truth, bags, scenario):
    s, prof = bags[scenario]
    # Straight arms over 0-20 %: the elbow angle implied by |S - H| is hypersensitive near
    # 180 deg (15 deg of bend shortens the shoulder-hand distance by only 5 mm, and the
    # shoulder carries the noise of four angles on 0.68 m of trunk), so 165 deg is 'straight'.
    assert prof.mean[prof.phase_pct <= 20.0, 0].min() > 165.0
    assert prof.mean[np.searchsorted(prof.phase_pct, 40.0), 0] < 140.0     # bent at 40 %
    # The detected drive is shorter than the synthesiser's 40 %: the handle creeps below the
    # detector's turn speed (0.05 m/s) for ~75 ms after the catch and before the finish, both
    # ends being C-infinity plateaus. On the exact velocity the detector's rule gives 0.342.
    # The pipeline's smoothing rounds the velocity through the turns and can only spread
    # them back towards the true ends, so the detected share lies between that and 0.40,
    # +-0.02 for velocity noise and the 5 % stamp jitter (measured 0.34-0.38).
    cfg, t, phase = truth[scenario]
    ts = (t.stamp_ns - t.stamp_ns[0]) * 1e-9
    vy = np.gradient(hand_position(t.q, P)[:, 1], ts)
    expected = _expected_drive_share(ts, vy, cfg.period_s, StrokeConfig())
    assert expected == pytest.approx(0.342, abs=0.01)
    shares = np.array([x.drive_s / (x.drive_s + x.recovery_s) for x in s.strokes])
    assert len(shares) >= 3
    assert np.all(shares >= expected - 0.02) and np.all(shares <= DRIVE_SHARE + 0.02), shares


@pytest.mark.parametrize('scenario', 'AB')
def test_y7_at_the_catch(truth, bags, scenario):
    # y7(0) = 0.20 / 0.33 m (paper, section 3.2). Truth 0.19997 / 0.33004 m: 2 mm covers the
    # design brief's shoulder anchor (Y4, Z4) = (-0.154, 0.654) m, rounded to the mm.
    paper = PAPER_Y7_0_M[scenario]
    _, t, _ = truth[scenario]
    assert hand_position(t.q[0], P)[1] == pytest.approx(paper, abs=2e-3)
    # Pipeline: stroke mean at 0 % (the detected catch, ~50 ms after the true one, when the
    # handle has crept < 1 mm) and the most forward point of the mean profile: 1 mm handle
    # noise averaged over 4 strokes and the filter -> 3 mm.
    _, prof = bags[scenario]
    assert prof.mean[0, 1] == pytest.approx(paper, abs=3e-3)
    assert prof.mean[:, 1].max() == pytest.approx(paper, abs=3e-3)
