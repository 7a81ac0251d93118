r"""Data-driven bandwidth: noise level, signal spectrum and the risk of every window.

For one channel :math:`x_i = s(t_i) + n_i` (white noise of variance :math:`\sigma^2`) and a
local-polynomial fit whose ``d``-th derivative has the frequency response :math:`H_W(f)`
(:func:`~ergorow_ros.estimation.kernels.response`, complex for a lagged window), the mean
squared error of the estimate of :math:`s^{(d)}` is

.. math::

    R(W) = \int |H_W(f) - (2\pi i f)^d|^2 S(f)\, df + \sigma^2 \sum_i g_{W,i}^2,

bias from the signal spectrum :math:`S` plus noise through the discrete weights (the noise
gain, :func:`~ergorow_ros.estimation.kernels.noise_gain`). Everything in it can be
estimated from the data, which is what this module does, per stretch of a stream:

* :math:`\sigma^2` from pseudo-residuals (:func:`pseudo_residual_variance`): each sample
  minus the cubic through its four neighbours on their real stamps, normalised to unit
  noise gain (Gasser, Sroka and Jennen-Steinmetz [1]_ with a higher-order stencil; the
  signal leaks into it as :math:`x^{(4)} T^4`, far below the noise for rowing);
* the spectrum from a Hann-tapered periodogram of the stretch, linearly resampled at its
  median period (:func:`stretch_spectrum`). Interpolation from jittered stamps colours the
  noise; its expected shape :math:`\rho_0 + 2 \rho_1 \cos 2\pi f T` is computed from the
  interpolation weights, so the noise floor :math:`N(f) = \sigma^2 T (\rho_0 + 2\rho_1
  \cos 2\pi f T)` is known at every frequency;
* stretches are averaged with exponential forgetting (:class:`SpectrumAverage`) and the
  signal spectrum is :math:`\hat S = \max(\bar P - N, 0)` below the first frequency where
  the 1 Hz-smoothed :math:`\bar P` is not significantly above the floor, 0 beyond
  (:func:`signal_spectrum`). Without that cut, the :math:`(2\pi f)^4` weight of the qdd
  error turns tiny errors of the floor at high frequencies into large errors of the risk.

:func:`risk` evaluates :math:`R` over a grid of windows; :func:`choose` takes its
minimiser (the ``'risk'`` method). Two classical rules on the same spectra are there to be
compared with it: generalised cross-validation of the value fit, scaled to the derivative
by the asymptotic bandwidth ratio (``'gcv'``, :func:`gcv_residuals`,
:func:`asymptotic_ratio`), and Winter's residual analysis with the Butterworth response
(``'winter'``, :func:`winter_cutoff`).

References
----------
.. [1] T. Gasser, L. Sroka and C. Jennen-Steinmetz, "Residual variance and residual
   pattern in nonlinear regression", Biometrika, vol. 73, no. 3, pp. 625-633, 1986.
.. [2] D. A. Winter, "Biomechanics and Motor Control of Human Movement", 4th ed., Wiley,
   2009, section 3.4.4 (residual analysis).
.. [3] P. Craven and G. Wahba, "Smoothing noisy data with spline functions", Numerische
   Mathematik, vol. 31, pp. 377-403, 1979.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
import math

import numpy as np

from ergorow_ros.estimation.kernels import fit_weights, noise_gain, response_on_grid
from ergorow_ros.estimation.reference import DUAL_PASS_FACTOR

F_CAP_HZ = 40.0
"""Highest frequency kept in a stretch's spectrum; the power above it is kept as a total."""

SMOOTH_HZ = 1.0
"""Width of the moving average that decides where the signal ends."""

SIGNIFICANCE = 3.0
"""Standard deviations of the smoothed periodogram above the floor that count as signal."""

SIGNAL_FLOOR_HZ = 0.5
"""The signal band extends at least to this frequency (the stroke's fundamental)."""


def _pseudo_residuals(t_ns: np.ndarray, x: np.ndarray) -> np.ndarray:
    t = (t_ns - t_ns[0]) * 1e-9
    i = np.arange(2, t.shape[0] - 2)
    nb = np.stack([i - 2, i - 1, i + 1, i + 2], axis=1)
    tn, ti = t[nb], t[i][:, None]
    w = np.ones_like(tn)
    for k in range(4):
        for m in range(4):
            if m != k:
                w[:, k] *= (ti[:, 0] - tn[:, m]) / (tn[:, k] - tn[:, m])
    r = x[i] - np.einsum('nk,nkc->nc', w, x[nb])
    return r / np.sqrt(1.0 + np.sum(w * w, axis=1))[:, None]


def pseudo_residual_variance(t_ns: np.ndarray, x: np.ndarray) -> np.ndarray:
    r"""Noise variance per channel from leave-one-out cubic pseudo-residuals on the stamps.

    Parameters
    ----------
    t_ns : (n,) int64
        Strictly increasing stamps, ``n >= 5``.
    x : (n, C) float
        Samples.

    Returns
    -------
    (C,) float
        Mean of the squared pseudo-residuals :math:`(x_i - \sum_k w_{ik} x_k) /
        \sqrt{1 + \sum_k w_{ik}^2}`, ``k`` the two samples on each side of ``i`` and
        ``w`` the Lagrange weights of the cubic through them, evaluated at ``t_i``.
    """
    r = _pseudo_residuals(t_ns, x)
    return np.mean(r * r, axis=0)


def pseudo_residual_covariance(t_ns: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Noise covariance (C, C) from the pseudo-residuals of :func:`pseudo_residual_variance`.

    Channels computed from the same sensors (q1..q4 through the anatomical chain, q5..q8
    from one handle position) have correlated noise; its covariance decides how much noise
    a combination of them (a torque) carries.
    """
    r = _pseudo_residuals(t_ns, x)
    return r.T @ r / r.shape[0]


@dataclass(frozen=True)
class StretchSpectrum:
    """Spectrum of one stretch of a stream, resampled at ``period_s`` on ``n`` nodes.

    Attributes
    ----------
    period_s : resampling period in s (the stretch's median interval).
    n : number of nodes (the periodogram has ``n // 2 + 1`` frequencies ``k / (n T)``).
    coef : (F, C) complex scaled Fourier coefficients for ``f <= F_CAP_HZ``: the two-sided
        (cross-)periodogram density (units^2 / Hz) is ``coef[:, c] * conj(coef[:, d])``.
    tail : (C,) two-sided power above ``F_CAP_HZ`` (units^2), for residual-based rules.
    noise_shape : (F,) expected noise floor over ``sigma^2 T`` (interpolation colour).
    noise_cov : (C, C) pseudo-residual noise covariance.
    """

    period_s: float
    n: int
    coef: np.ndarray
    tail: np.ndarray
    noise_shape: np.ndarray
    noise_cov: np.ndarray

    @property
    def power(self) -> np.ndarray:
        """(F, C) periodogram density."""
        return self.coef.real**2 + self.coef.imag**2

    @property
    def noise_var(self) -> np.ndarray:
        """(C,) noise variance."""
        return np.diagonal(self.noise_cov).copy()

    @property
    def df_hz(self) -> float:
        """Frequency step of the periodogram in Hz."""
        return 1.0 / (self.n * self.period_s)


def _resample(t_ns: np.ndarray, x: np.ndarray, n: int, period_s: float, start_ns: int
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Linear interpolation at ``start_ns + k period_s`` minus a straight line; (y, j, frac)."""
    rel = (t_ns - start_ns) * 1e-9
    grid = np.arange(n) * period_s
    j = np.clip(np.searchsorted(rel, grid, side='right') - 1, 0, rel.shape[0] - 2)
    frac = (grid - rel[j]) / (rel[j + 1] - rel[j])
    y = (1.0 - frac)[:, None] * x[j] + frac[:, None] * x[j + 1]
    centred = grid - grid.mean()
    y = y - y.mean(axis=0) - np.outer(centred, centred @ y / (centred @ centred))
    return y, j, frac


def stretch_spectrum(t_ns: np.ndarray, x: np.ndarray, n: int, period_s: float,
                     start_ns: int) -> StretchSpectrum:
    """Hann-tapered periodogram of ``x`` interpolated at ``start_ns + k period_s``, k < n.

    The samples must cover ``[start_ns, start_ns + (n - 1) period_s]``. A straight line
    (least squares) is removed first: every local-polynomial fit reproduces it exactly, so
    it carries no risk, and it would leak into the low frequencies.
    """
    y, j, frac = _resample(t_ns, x, n, period_s, start_ns)
    rel = (t_ns - start_ns) * 1e-9
    grid = np.arange(n) * period_s
    taper = np.hanning(n)
    w2 = taper * taper
    coef = np.fft.rfft(y * taper[:, None], axis=0) * math.sqrt(period_s / w2.sum())
    f = np.arange(coef.shape[0]) / (n * period_s)
    keep = f <= F_CAP_HZ
    df = 1.0 / (n * period_s)
    tail = 2.0 * df * (coef.real[~keep]**2 + coef.imag[~keep]**2).sum(axis=0)
    # expected colour of interpolated white noise: lag-0 and lag-1 correlations
    a0, a1 = 1.0 - frac, frac
    rho0 = np.sum(w2 * (a0 * a0 + a1 * a1)) / w2.sum()
    same, nxt = j[1:] == j[:-1], j[1:] == j[:-1] + 1
    overlap = (np.where(same, a0[:-1] * a0[1:] + a1[:-1] * a1[1:], 0.0)
               + np.where(nxt, a1[:-1] * a0[1:], 0.0))
    rho1 = np.sum(w2[1:] * overlap) / w2[1:].sum()
    shape = rho0 + 2.0 * rho1 * np.cos(2.0 * np.pi * f[keep] * period_s)
    inside = (t_ns >= start_ns) & (rel <= grid[-1] + 1e-12)
    noise = pseudo_residual_covariance(t_ns[inside], x[inside])
    return StretchSpectrum(period_s, n, coef[keep], tail, shape, noise)


class SpectrumAverage:
    """Exponentially forgetting average of stretch spectra of one stream.

    Parameters
    ----------
    forget : float
        Weight of the average kept at each new stretch, in ``(0, 1]`` (1: a plain mean).
    stretch_step : float
        New samples per stretch over the stretch length (1 for disjoint stretches); with
        overlapping stretches the effective number of independent stretches is
        :attr:`n_independent`.

    The average holds the cross-spectral matrix (F, C, C), the noise covariance and an
    optional array of side information per stretch (e.g. torque sensitivities). Stretches
    of another length or a period more than 1 % off restart the average.
    """

    def __init__(self, forget: float, stretch_step: float) -> None:
        self.forget = float(forget)
        self.stretch_step = float(stretch_step)
        self.clear()

    def clear(self) -> None:
        """Forget every stretch."""
        self.period_s = float('nan')
        self.n = 0
        self.weight = 0.0
        self.weight_sq = 0.0
        self._sums: dict[str, np.ndarray] = {}

    def add(self, s: StretchSpectrum, side: np.ndarray | None = None) -> None:
        """Fold one stretch (and its side information) in."""
        if s.n != self.n or not abs(s.period_s / self.period_s - 1.0) <= 0.01:
            self.clear()
            self.period_s, self.n = s.period_s, s.n
        cross = s.coef[:, :, None] * np.conj(s.coef[:, None, :])
        new = {'cross': cross, 'tail': s.tail, 'shape': s.noise_shape, 'noise': s.noise_cov}
        if side is not None:
            new['side'] = np.asarray(side, dtype=float)
        b = self.forget
        self.weight = b * self.weight + 1.0
        self.weight_sq = b * b * self.weight_sq + 1.0
        for key, value in new.items():
            old = self._sums.get(key)
            self._sums[key] = value.copy() if old is None else b * old + value

    @property
    def n_stretches(self) -> float:
        """Effective number of stretches in the average, ``(sum w)^2 / sum w^2``."""
        return self.weight**2 / self.weight_sq if self.weight_sq else 0.0

    @property
    def n_independent(self) -> float:
        """Effective number of independent stretches (overlap counted, at least 1)."""
        return max(1.0, 1.0 + (self.n_stretches - 1.0) * min(1.0, 1.5 * self.stretch_step))

    @property
    def df_hz(self) -> float:
        """Frequency step of the averaged spectra."""
        return 1.0 / (self.n * self.period_s)

    def side(self) -> np.ndarray | None:
        """Mean of the side information, or None."""
        return self._sums['side'] / self.weight if 'side' in self._sums else None

    def mean(self, combos: np.ndarray | None = None
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(power (F, K), tail (K,), noise floor (F, K) in units^2/Hz, noise variance (K,)).

        ``K = C`` channels, or the ``K`` real combinations ``combos @ x`` of them (rows of
        ``combos``, shape (K, C)): their spectra ``a^T Re S a`` and noise ``a^T Sigma a``.
        The tail of a combination is that of its channels, weighted by ``a^2`` (cross terms
        neglected; only residual rules use it).
        """
        w = self.weight
        cross, noise = self._sums['cross'].real / w, self._sums['noise'] / w
        tail = self._sums['tail'] / w
        if combos is None:
            power = np.diagonal(cross, axis1=1, axis2=2).copy()
            var = np.diagonal(noise).copy()
        else:
            power = np.einsum('kc,fcd,kd->fk', combos, cross, combos)
            var = np.einsum('kc,cd,kd->k', combos, noise, combos)
            tail = (combos**2) @ tail
        floor = (self._sums['shape'] / w)[:, None] * var[None, :] * self.period_s
        return power, tail, floor, var


def signal_spectrum(power: np.ndarray, floor: np.ndarray, df_hz: float,
                    n_independent: float) -> np.ndarray:
    """Estimated signal spectrum ``max(P - N, 0)``, cut where it sinks into the noise.

    The periodogram is smoothed over :data:`SMOOTH_HZ`; the signal band ends at the first
    frequency above :data:`SIGNAL_FLOOR_HZ` where the smoothed value is less than
    :data:`SIGNIFICANCE` standard deviations above the floor (a Hann periodogram bin has
    about 1.5 bins of correlation, so ``m = k / 1.5 * n_independent`` averaged bins).
    """
    k = max(1, round(SMOOTH_HZ / df_hz))
    kernel = np.ones(k) / k
    smooth = np.stack([np.convolve(power[:, c], kernel, mode='same')
                       for c in range(power.shape[1])], axis=1)
    m = max(1.0, k / 1.5 * n_independent)
    threshold = (1.0 + SIGNIFICANCE / math.sqrt(m)) * floor
    f = np.arange(power.shape[0]) * df_hz
    below = (smooth <= threshold) & (f > SIGNAL_FLOOR_HZ)[:, None]
    first = np.where(below.any(axis=0), np.argmax(below, axis=0), power.shape[0])
    inside = np.arange(power.shape[0])[:, None] < first[None, :]
    return np.where(inside, np.maximum(smooth - floor, 0.0), 0.0)


@lru_cache(maxsize=64)
def _bias_table(n: int, period_key: int, windows: tuple[float, ...], lags: tuple[float, ...],
                  order: int, deriv: int, kernel: str) -> np.ndarray:
    """(G, F) table of |H_W(f) - (2 pi i f)^d|^2 on a stretch's frequency grid."""
    period_s = period_key * 1e-9
    f = np.arange(n // 2 + 1) / (n * period_s)
    f = f[f <= F_CAP_HZ]
    ideal = (2j * np.pi * f) ** deriv
    df = 1.0 / (n * period_s)
    return np.stack([np.abs(response_on_grid(df, f.shape[0], w, lag, order, deriv, kernel)
                            - ideal) ** 2
                     for w, lag in zip(windows, lags, strict=True)])


@lru_cache(maxsize=256)
def _noise_gains(period_key: int, windows: tuple[float, ...], lags: tuple[float, ...],
                 order: int, deriv: int, kernel: str) -> np.ndarray:
    return np.array([noise_gain(period_key * 1e-9, w, lag, order, deriv, kernel)
                     for w, lag in zip(windows, lags, strict=True)])


def _period_key(period_s: float) -> int:
    """The period rounded to 100 ns: the key of the cached response tables."""
    return round(period_s * 1e7) * 100


def risk(avg: SpectrumAverage, windows: tuple[float, ...], lags: tuple[float, ...],
         order: int, deriv: int, kernel: str, combos: np.ndarray | None = None) -> np.ndarray:
    """Estimated mean squared error (G, K) of every window for every channel.

    ``lags[g]`` is the look-ahead of ``windows[g]``; ``deriv`` the derivative scored (2 for
    coordinates, whose qdd dominates the torques; 0 for forces). With ``combos`` (K, C) the
    risk of the combinations ``combos @ x`` estimated with one window for all their channels
    (e.g. a torque's dependence on a group of coordinates), else of each channel (K = C).
    Windows that hold fewer than ``order + 2`` samples at the stream's period get ``inf``.
    """
    power, _, floor, var = avg.mean(combos)
    df = avg.df_hz
    key = _period_key(avg.period_s)
    signal = signal_spectrum(power, floor, df, avg.n_independent)
    E = _bias_table(avg.n, key, windows, lags, order, deriv, kernel)
    bias = 2.0 * df * (E @ signal)
    gains = _noise_gains(key, windows, lags, order, deriv, kernel)
    with np.errstate(invalid='ignore'):
        out = bias + gains[:, None] * var[None, :]
    out[~np.isfinite(gains)] = np.inf
    return out


def gcv_residuals(t_ns: np.ndarray, x: np.ndarray, n: int, period_s: float, start_ns: int,
                  windows: tuple[float, ...], order: int, kernel: str) -> np.ndarray:
    r"""Generalised cross-validation (G, C) of the centred value fit of every window.

    :math:`\mathrm{GCV}(W) = \overline{(x - \hat x_W)^2} / (1 - g_W(0))^2` [3]_ on the
    stretch resampled as in :func:`stretch_spectrum`, with the discrete centred weights
    ``g_W`` at its period (``g_W(0)``: a sample's weight on its own fit) and the mean over
    the samples a window of 0.8 s fits inside. Windows with fewer than ``order + 2`` samples
    get ``inf``.
    """
    y = _resample(t_ns, x, n, period_s, start_ns)[0]
    edge = round(0.4 / period_s)
    out = np.full((len(windows), x.shape[1]), np.inf)
    for k, w in enumerate(windows):
        half = math.floor(w / 2 / period_s + 1e-9)
        if 2 * half + 1 < order + 2 or 2 * edge >= n:
            continue
        tau = np.arange(-half, half + 1) * period_s
        g = fit_weights(tau, w, w / 2, order, 0, kernel)
        fit = np.stack([np.convolve(y[:, c], g[::-1], mode='same') for c in range(y.shape[1])],
                       axis=1)
        rss = np.mean((y[edge:n - edge] - fit[edge:n - edge]) ** 2, axis=0)
        out[k] = rss / (1.0 - g[half]) ** 2
    return out


@lru_cache(maxsize=32)
def asymptotic_ratio(order: int, kernel: str, deriv: int) -> float:
    r"""Ratio of the AMISE-optimal windows of the ``deriv``-th derivative and of the value.

    For the centred equivalent kernels :math:`g_\nu` (window 1), the optimal window of
    :math:`\nu` is :math:`[(2\nu + 1) V_\nu \sigma^2 T / (2 (m - \nu) B_\nu^2 \theta)]
    ^{1/(2m+1)}`, :math:`V_\nu = \int g_\nu^2`, :math:`B_\nu = \int g_\nu \tau^m / m!`,
    ``m`` the first order above ``order`` the fit does not reproduce (the same for both
    here), :math:`\theta = \int (s^{(m)})^2`; the data-dependent factors cancel in the ratio.
    """
    x, wq = np.polynomial.legendre.leggauss(256)
    tau, q = 0.5 * x, 0.5 * wq

    def constants(nu: int) -> tuple[int, float, float]:
        g = fit_weights(tau, 1.0, 0.5, order, nu, kernel, q)
        V = float(np.sum(g * g / q))
        for m in range(order + 1, order + 4):
            B = float(np.sum(g * tau**m)) / math.factorial(m)
            if abs(B) > 1e-10:
                return m, V, B
        raise ValueError('no bias moment found')

    m0, V0, B0 = constants(0)
    m, Vd, Bd = constants(deriv)
    if m != m0:
        raise ValueError(f'bias orders differ: {m0} and {m}')
    ratio = ((2 * deriv + 1) * Vd * (m - 0) * B0**2) / (V0 * (m - deriv) * Bd**2)
    return float(ratio ** (1.0 / (2 * m + 1)))


def winter_cutoff(avg: SpectrumAverage, cutoffs_hz: np.ndarray) -> np.ndarray:
    """Winter's residual analysis [2]_: one cutoff (Hz) per channel.

    The residual RMS between the data and its zero-lag 2nd-order Butterworth (Winter-
    corrected, :mod:`~ergorow_ros.estimation.reference`) at each cutoff, from the spectrum;
    a straight line through the residuals at the highest third of ``cutoffs_hz`` (where
    they are noise) extrapolated to 0 Hz gives the noise RMS, and the chosen cutoff is the
    lowest at which the residual falls to it.
    """
    power, tail, _, _ = avg.mean()
    df = 1.0 / (avg.n * avg.period_s)
    f = np.arange(power.shape[0]) * df
    design = cutoffs_hz / DUAL_PASS_FACTOR
    gain = 1.0 / (1.0 + (f[None, :] / design[:, None]) ** 4)       # |H|^2 of each pass
    residual = np.sqrt(2.0 * df * ((1.0 - gain) ** 2 @ power) + tail[None, :])
    top = cutoffs_hz >= cutoffs_hz[-1] - (cutoffs_hz[-1] - cutoffs_hz[0]) / 3.0
    out = np.empty(power.shape[1])
    for c in range(power.shape[1]):
        _, intercept = np.polyfit(cutoffs_hz[top], residual[top, c], 1)
        below = np.flatnonzero(residual[:, c] <= intercept)
        out[c] = cutoffs_hz[below[0]] if below.size else cutoffs_hz[-1]
    return out
