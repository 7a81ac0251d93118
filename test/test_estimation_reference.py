"""Offline reference: zero-lag Butterworth plus central differences."""

import numpy as np
import pytest
from scipy.signal import butter, sosfreqz

from ergorow_ros.errors import ParameterError
from ergorow_ros.estimation import butterworth_estimate, reference

T0 = 1_700_000_000_000_000_000


def stamps(rng, n, period_s, jitter=0.2):
    return T0 + np.cumsum(rng.uniform(1 - jitter, 1 + jitter, n) * period_s * 1e9).astype(
        np.int64)


def test_winter_factor():
    assert reference.DUAL_PASS_FACTOR == pytest.approx(0.802, abs=5e-4)


# 1 Hz against a 6 Hz 4th-order zero-lag filter: 1 - |H| ~ 4e-4; central differences and
# linear interpolation of a 100 Hz grid add about (omega T)^2 / 8 = 5e-4. With 20 % stamp
# jitter, the linear resampling error is rough and the second difference amplifies it.
SINE_TOL = {0.0: (1e-3, 2e-3, 2e-3), 0.2: (3e-3, 4e-3, 1.5e-2)}


@pytest.mark.parametrize('jitter', sorted(SINE_TOL))
def test_low_frequency_sine_derivatives(jitter):
    rng = np.random.default_rng(0)
    t = stamps(rng, 2000, 0.01, jitter)
    s = (t - T0) * 1e-9
    w = 2 * np.pi * 1.0
    q, qd, qdd = butterworth_estimate(t, np.sin(w * s)[:, None], t)
    inner = (s > s[0] + 1.0) & (s < s[-1] - 1.0)  # away from the padded ends
    assert np.isfinite(q[inner]).all()
    tol = SINE_TOL[jitter]
    assert np.abs(q[inner, 0] - np.sin(w * s[inner])).max() < tol[0]
    assert np.abs(qd[inner, 0] - w * np.cos(w * s[inner])).max() < tol[1] * w
    assert np.abs(qdd[inner, 0] + w ** 2 * np.sin(w * s[inner])).max() < tol[2] * w ** 2


def amplitude_at(f_hz, fs_hz, dual_pass_correction):
    n = int(20 * fs_hz)
    t = T0 + np.arange(n) * round(1e9 / fs_hz)
    s = (t - T0) * 1e-9
    q, _, _ = butterworth_estimate(t, np.sin(2 * np.pi * f_hz * s)[:, None], t,
                                   cutoff_hz=6.0, dual_pass_correction=dual_pass_correction)
    mid = slice(n // 4, 3 * n // 4)
    basis = np.stack([np.sin(2 * np.pi * f_hz * s[mid]), np.cos(2 * np.pi * f_hz * s[mid])], 1)
    (a, b), *_ = np.linalg.lstsq(basis, q[mid, 0], rcond=None)
    return np.hypot(a, b), np.arctan2(b, a)


@pytest.mark.parametrize('fs_hz', [100.0, 200.0])
def test_minus_3db_at_the_cutoff_with_correction(fs_hz):
    gain, phase = amplitude_at(6.0, fs_hz, True)
    # Winter's factor is exact for the analogue prototype; the bilinear transform warps
    # the digital response by 0.8 % at 100 Hz, 0.2 % at 200 Hz
    assert gain == pytest.approx(2 ** -0.5, rel=1e-2)
    assert abs(phase) < 1e-6  # zero lag
    # the same number from scipy's frequency response of one pass, squared (two passes)
    sos = butter(2, 6.0 / reference.DUAL_PASS_FACTOR, fs=fs_hz, output='sos')
    _, h = sosfreqz(sos, worN=[6.0], fs=fs_hz)
    assert gain == pytest.approx(abs(h[0]) ** 2, abs=1e-6)


def test_minus_6db_at_the_cutoff_without_correction():
    gain, _ = amplitude_at(6.0, 200.0, False)
    assert gain == pytest.approx(0.5, abs=1e-6)  # the design frequency is exact per pass


def test_forces_at_kinematic_stamps_and_gaps():
    rng = np.random.default_rng(1)
    t_f = stamps(rng, 12000, 0.001)
    t_f[6000:] += 800_000_000  # a 0.8 s gap in the force stream
    t_k = stamps(rng, 1300, 0.01)
    s_f, s_k = (t_f - T0) * 1e-9, (t_k - T0) * 1e-9
    w = 2 * np.pi * 0.8
    f = np.stack([-500 * np.sin(w * s_f), 300 + 80 * np.cos(w * s_f)], axis=1)
    got, _, _ = butterworth_estimate(t_f, f, t_k)
    in_gap = (t_k > t_f[5999]) & (t_k < t_f[6000])
    assert in_gap.sum() > 70
    assert np.isnan(got[in_gap]).all()
    inner = ((s_k > s_f[0] + 0.5) & (s_k < s_f[5999] - 0.5)) | \
        ((s_k > s_f[6000] + 0.5) & (s_k < s_f[-1] - 0.5))
    truth = np.stack([-500 * np.sin(w * s_k), 300 + 80 * np.cos(w * s_k)], axis=1)
    np.testing.assert_allclose(got[inner], truth[inner], atol=0.5)
    # each side is filtered on its own
    right, _, _ = butterworth_estimate(t_f[6000:], f[6000:], t_k)
    after = t_k >= t_f[6000]
    np.testing.assert_allclose(got[after], right[after], rtol=0, atol=1e-9)


def test_cutoff_must_stay_below_nyquist():
    t = T0 + np.arange(100) * 10_000_000
    with pytest.raises(ParameterError, match='cutoff_hz'):
        butterworth_estimate(t, np.zeros((100, 1)), t, cutoff_hz=45.0)
    with pytest.raises(ParameterError, match='cutoff_hz'):
        butterworth_estimate(t, np.zeros((100, 1)), t, cutoff_hz=0.0)
