"""Motion families of the synthesiser: exact truth, shapes, drive share and force timing."""

import numpy as np
import pytest

from ergorow_ros.errors import ParameterError
from ergorow_ros.model import hand_position, hip_constraint_residual, paper_params
from ergorow_ros.synth import (
    SynthConfig,
    exact_q,
    exact_state,
    handle_force,
    noiseless,
    synthesize,
)
from ergorow_ros.synth.families import warp_amplitude, warp_phase
from ergorow_ros.synth.jets import Jet

P = paper_params()
FAMILIES = [('paper', 0.40), ('paper', 0.30), ('smooth', 0.40), ('smooth', 0.33),
            ('sharp', 0.40), ('sharp', 0.55)]
D2 = np.array([2, -27, 270, -490, 270, -27, 2]) / 180.0


def _cycle(cfg, n):
    return 2 * cfg.period_s + np.arange(n) / n * cfg.period_s


def harmonics(x, threshold=1e-3):
    """Harmonics whose amplitude exceeds ``threshold`` times the largest (one cycle)."""
    a = np.abs(np.fft.rfft(x - x.mean(), axis=0))
    return (a > threshold * a.max(axis=0)).sum(axis=0)


@pytest.mark.parametrize('motion,share', FAMILIES)
def test_truth_is_exact_and_the_constraints_hold(motion, share):
    cfg = noiseless(SynthConfig(motion=motion, drive_share=share, stroke_rate_spm=30.0))
    t = _cycle(cfg, 1000)
    q, _, qdd = exact_state(t, cfg)
    h = 1e-3
    taps = np.stack([exact_q(t + k * h, cfg) for k in range(-3, 4)])
    fd = np.tensordot(D2, taps, axes=1) / h**2
    taps2 = np.stack([exact_q(t + 2 * k * h, cfg) for k in range(-3, 4)])
    fd_2h = np.tensordot(D2, taps2, axes=1) / (2 * h)**2
    # Richardson estimate of the stencil's truncation error, plus its rounding
    bound = 2.0 * np.abs(fd_2h - fd).max(axis=0) / 63.0 + 1e-8
    assert np.all(np.abs(qdd - fd).max(axis=0) <= bound), motion
    np.testing.assert_allclose(hip_constraint_residual(q, P), 0.0, atol=1e-15)
    hand = hand_position(q, P)
    np.testing.assert_allclose(hand[:, 2], cfg.h, atol=1e-15)


def test_families_differ_in_their_harmonic_content():
    counts = {}
    for motion in ('smooth', 'paper', 'sharp'):
        cfg = noiseless(SynthConfig(motion=motion))
        t = _cycle(cfg, 4096)
        q = exact_q(t, cfg)
        fy = handle_force(t, cfg)[0]
        counts[motion] = (harmonics(q[:, [0, 2, 3]]).max(), harmonics(fy))  # primaries
    assert counts['smooth'][0] <= 4 and counts['smooth'][1] <= 4   # few harmonics
    assert counts['smooth'] < counts['paper'] < counts['sharp']      # both channels grow


@pytest.mark.parametrize('motion', ['paper', 'smooth', 'sharp'])
@pytest.mark.parametrize('share', [0.28, 0.40, 0.55])
def test_the_drive_takes_its_share_and_the_pull_follows_it(motion, share):
    cfg = noiseless(SynthConfig(motion=motion, drive_share=share, kin_rate_hz=500, strokes=2))
    s = synthesize(cfg)
    phase = np.mod((s.truth.stamp_ns - cfg.start_ns) * 1e-9 / cfg.period_s, 1.0)
    hand_y = hand_position(s.truth.q, P)[:, 1]
    drive, recovery = phase < share, phase >= share
    # the handle moves back (y7 falls) through most of the drive and forward in the recovery
    vy = np.gradient(hand_y, s.truth.stamp_ns * 1e-9)
    assert np.median(vy[drive]) < 0 < np.median(vy[recovery])
    np.testing.assert_array_equal(s.truth.finish_ns - s.truth.catch_ns,
                                  np.round(share * cfg.period_s * 1e9).astype(np.int64))
    # the pull happens during the drive: >= 90 % of its impulse above the recoil level
    pull = -s.truth.handle_fy - cfg.recoil_force_n
    assert pull[drive].sum() >= 0.9 * pull.sum()


def test_the_default_warp_is_the_identity_and_others_are_monotone():
    phase = Jet(np.linspace(0.0, 1.0, 1001)[:-1], np.ones(1000))
    assert warp_phase(phase, 0.40) is phase
    for share in (0.24, 0.30, 0.50, 0.59):
        w = warp_phase(phase, share)
        assert np.all(w.d > 0)
        assert abs(warp_phase(Jet(np.array([share])), share).v[0] - 0.40) < 1e-12
    for bad in (0.1, 0.7, 0.0, 1.0):
        with pytest.raises(ParameterError, match='drive_share'):
            warp_amplitude(bad)
    with pytest.raises(ParameterError, match='motion'):
        SynthConfig(motion='jerky')
