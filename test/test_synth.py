"""The synthesiser: constraints held exactly, the paper's anchors, profiles and noise."""

import itertools

import numpy as np
import pytest

from ergorow_ros.errors import ParameterError
from ergorow_ros.model import hand_position, hip_constraint_residual, paper_params
from ergorow_ros.model.reconstruction import anatomical_angles
from ergorow_ros.synth import (
    _Q1,
    SynthConfig,
    _profile,
    exact_state,
    handle_force,
    noiseless,
    seat_force,
    synthesize,
)

P = paper_params()


@pytest.mark.parametrize('scenario,h,y7_0', [('A', 0.17, 0.20), ('B', 0.30, 0.33)])
def test_scenarios_hold_constraints_and_catch_position(scenario, h, y7_0):
    cfg = noiseless(SynthConfig(scenario=scenario, strokes=2, kin_rate_hz=200))
    s = synthesize(cfg)
    q = s.truth.q
    hand = hand_position(q, P)
    np.testing.assert_allclose(hip_constraint_residual(q, P), 0.0, atol=1e-12)
    np.testing.assert_allclose(hand[:, 2], h, atol=1e-12)
    np.testing.assert_allclose(hand[:, 0], 0.0, atol=1e-12)
    assert hand[0, 1] == pytest.approx(y7_0, abs=2e-3)          # eq. (9) at the catch
    phase = np.mod((s.truth.stamp_ns - cfg.start_ns) * 1e-9 / cfg.period_s, 1.0)
    elbow = anatomical_angles(q, P)['elbow']
    assert np.all(elbow[phase < 0.2] > np.pi - 1e-6)              # straight arms over 0-20 %
    assert elbow[(phase > 0.35) & (phase < 0.45)].max() < np.radians(150)
    drive = phase < 0.4
    vy = np.gradient(hand[:, 1], s.truth.stamp_ns * 1e-9)
    assert np.median(vy[drive & (phase > 0.05) & (phase < 0.35)]) < -0.5  # handle pulled back
    # the joint-state stream carries the same values without noise
    np.testing.assert_allclose(s.joint_position[:, 5], hand[:, 1], atol=1e-12)
    np.testing.assert_allclose(s.joint_position[:, 4], elbow, atol=1e-9)


def _step_derivative(x):
    """Analytic derivative of the C-infinity step f(x) / (f(x) + f(1 - x)), f = exp(-1/x)."""
    f = lambda u: np.exp(-1.0 / u)                               # noqa: E731
    fp = lambda u: np.exp(-1.0 / u) / u**2                         # noqa: E731
    return (fp(x) * f(1 - x) + f(x) * fp(1 - x)) / (f(x) + f(1 - x)) ** 2


def test_ground_truth_derivatives_match_analytic_ones():
    cfg = noiseless(SynthConfig(strokes=1))
    t = np.linspace(0.05, cfg.period_s - 0.05, 400)
    q, qd, qdd = exact_state(t, cfg)
    phase = t / cfg.period_s

    def qd1_analytic(tt):
        ph = tt / cfg.period_s
        out = np.zeros_like(tt)
        for (p0, v0), (p1, v1) in itertools.pairwise(_Q1):
            x = (ph - p0) / (p1 - p0)
            inside = (x > 0) & (x < 1)
            out[inside] += (v1 - v0) * _step_derivative(x[inside]) / ((p1 - p0) * cfg.period_s)
        return out

    np.testing.assert_allclose(q[:, 0], _profile(_Q1, phase), atol=1e-15)
    np.testing.assert_allclose(qd[:, 0], qd1_analytic(t), atol=1e-7)
    eps = 1e-6
    qdd1 = (qd1_analytic(t + eps) - qd1_analytic(t - eps)) / (2 * eps)
    np.testing.assert_allclose(qdd[:, 0], qdd1, atol=1e-4)
    # the hip constraint differentiated: l1 cos q1 qd1 = l2 cos q2 qd2
    np.testing.assert_allclose(P.l[0] * np.cos(q[:, 0]) * qd[:, 0],
                               P.l[1] * np.cos(q[:, 1]) * qd[:, 1], atol=1e-8)


def test_force_profiles_follow_section_3_2():
    cfg = SynthConfig()
    t = np.linspace(0, cfg.period_s, 2001)[:-1]
    phase = t / cfg.period_s
    fy, fz = handle_force(t, cfg)
    fs = seat_force(t, cfg)
    assert fy.min() == pytest.approx(-950.0, abs=1.0)
    assert 0.1 < phase[np.argmin(fy)] < 0.25
    np.testing.assert_allclose(fy[phase > 0.4], -30.0)             # constant recoil tension
    assert np.all(fz <= 0) and fz.min() == pytest.approx(-80.0, abs=0.5)
    np.testing.assert_allclose(fz[phase > 0.4], 0.0)
    assert phase[np.argmax(fs)] == pytest.approx(0.42, abs=0.01)
    assert fs.max() == pytest.approx(600.0, abs=1.0)


def test_rates_noise_and_determinism():
    cfg = SynthConfig(kin_rate_hz=200, handle_rate_hz=1000, seat_rate_hz=800, strokes=3,
                      angle_noise_deg=0.5, force_noise_n=4.0)
    s = synthesize(cfg)
    n = cfg.duration_s
    assert len(s.joint_stamp_ns) == pytest.approx(200 * n, abs=2)
    assert len(s.handle_stamp_ns) == pytest.approx(1000 * n, abs=2)
    assert len(s.seat_stamp_ns) == pytest.approx(800 * n, abs=2)
    for stamps in (s.joint_stamp_ns, s.handle_stamp_ns, s.seat_stamp_ns):
        assert np.all(np.diff(stamps) > 0)
    ang = anatomical_angles(s.truth.q, P)
    err = s.joint_position[:, 1] - ang['knee']
    assert np.degrees(err.std()) == pytest.approx(0.5, rel=0.1)
    fy_true, _ = handle_force((s.handle_stamp_ns - cfg.start_ns) * 1e-9, cfg)
    assert (s.handle_fy - fy_true).std() == pytest.approx(4.0, rel=0.1)
    again = synthesize(cfg)
    np.testing.assert_array_equal(again.joint_position, s.joint_position)


def test_bad_configuration():
    with pytest.raises(ParameterError, match='scenario'):
        SynthConfig(scenario='C')
    with pytest.raises(ParameterError, match='stroke_rate_spm'):
        SynthConfig(stroke_rate_spm=0)
    with pytest.raises(ParameterError, match='finish_clearance_m'):
        synthesize(SynthConfig(finish_clearance_m=1.5))
