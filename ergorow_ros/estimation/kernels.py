r"""Least-squares weights of the local polynomial and the responses of any of its windows.

A :class:`~ergorow_ros.estimation.config.LocalPolyFilter` fits, at an evaluation stamp
``t``, the polynomial of order ``p`` minimising :math:`\sum_i K(u_i) (x_i - \hat x(t_i))^2`
over its window :math:`[t + \ell - W, t + \ell]`, with :math:`u_i = (t_i - t) / (W - \ell)`
(the kernel is centred on the evaluation stamp and reaches 0 at the window's oldest edge; a
centred window, :math:`\ell = W / 2`, is symmetric). For dense sampling the estimate of the
``d``-th derivative is the convolution :math:`\hat x^{(d)}(t) = \int g_d(\tau) x(t + \tau)
d\tau` with the equivalent kernel

.. math::

    g_d(\tau) = d!\, h^{-d}\, e_d^T M^{-1} \phi(\tau / h) K(\tau / h) / h, \qquad
    M = \int \phi(v) \phi(v)^T K(v)\, dv,

:math:`\phi(v) = (1, v, \dots, v^p)`, :math:`h = W - \ell`, the integrals over the window.
Its frequency response :math:`H_d(f) = \int g_d(\tau) e^{2 \pi i f \tau} d\tau` (complex for
a lagged window) is computed here by Gauss-Legendre quadrature; the ideal is
:math:`(2 \pi i f)^d`. The variance of the estimate under white noise of variance
:math:`\sigma^2` is :math:`\sigma^2 \sum_i g_i^2` for the discrete weights, computed on a
uniform grid at the stream's period and averaged over the grid's phase relative to ``t``
(:func:`noise_gain`).
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cache
import math

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import brentq

from ergorow_ros.errors import ParameterError

QUADRATURE_NODES = 256
"""Most Gauss-Legendre nodes of a response integral: 32 plus 4 per period of the highest
frequency over the window (exact for the polynomial part), up to this."""

NOISE_PHASES = 8
"""Sub-sample offsets of the evaluation stamp averaged in :func:`noise_gain`."""


def kernel_weights(u: ArrayLike, kernel: str) -> np.ndarray:
    """Least-squares weight at normalised distance ``u`` from the evaluation stamp.

    ``uniform``: 1; ``triweight``: :math:`(1 - u^2)^3` for ``|u| < 1``, else 0.
    """
    u = np.asarray(u, dtype=float)
    if kernel == 'uniform':
        return np.ones_like(u)
    if kernel == 'triweight':
        w = np.clip(1.0 - u * u, 0.0, None)
        return w * w * w
    raise ParameterError('kernel', kernel, "must be 'uniform' or 'triweight'")


def _half_width(window_s: float, lag_s: float) -> float:
    return window_s - lag_s


def fit_weights(tau: np.ndarray, window_s: float, lag_s: float, order: int, deriv: int,
             kernel: str, quad: np.ndarray | None = None) -> np.ndarray:
    """Weights ``g_d`` of the fit at the sample offsets ``tau`` (s) from the evaluation stamp.

    With ``quad`` (quadrature weights) the continuous equivalent kernel times ``quad``;
    without, the discrete least-squares weights of samples at ``tau`` (the estimate is
    ``fit_weights(...) @ x``).
    """
    h = _half_width(window_s, lag_s)
    v = tau / h
    w = kernel_weights(v, kernel) * (1.0 if quad is None else quad / h)
    V = v[:, None] ** np.arange(order + 1)
    M = V.T @ (w[:, None] * V)
    e = np.zeros(order + 1)
    e[deriv] = math.factorial(deriv) / h**deriv
    return (V @ np.linalg.solve(M, e)) * w


@cache
def _quadrature(n: int) -> tuple[np.ndarray, np.ndarray]:
    return np.polynomial.legendre.leggauss(n)


def quadrature_nodes(f_max_hz: float, window_s: float) -> int:
    """Gauss-Legendre nodes of :func:`response` up to ``f_max_hz`` (:data:`QUADRATURE_NODES`)."""
    return min(QUADRATURE_NODES, 16 * math.ceil((4.0 * f_max_hz * window_s + 32.0) / 16.0))


def prepare_quadrature(f_max_hz: float, windows_s: Sequence[float]) -> None:
    """Compute the nodes the responses of ``windows_s`` up to ``f_max_hz`` use, now.

    They are remembered per process; an estimator that will need them computes them when
    it is built rather than in the middle of a stream (about 4 ms per node count).
    """
    for w in windows_s:
        _quadrature(quadrature_nodes(f_max_hz, w))


def response(f_hz: ArrayLike, window_s: float, lag_s: float, order: int, deriv: int,
             kernel: str = 'uniform') -> np.ndarray:
    r"""Frequency response :math:`H_d(f)` of the fit's ``deriv``-th derivative (dense limit).

    Parameters
    ----------
    f_hz : array_like
        Frequencies in Hz.
    window_s, lag_s : float
        Window duration and look-ahead in s, ``0 <= lag_s <= window_s / 2``.
    order, deriv : int
        Polynomial order and derivative (0, 1 or 2), ``deriv <= order``.
    kernel : str
        Least-squares weights (:func:`kernel_weights`).

    Returns
    -------
    np.ndarray
        Complex :math:`H_d(f)`, same shape as ``f_hz``; the ideal is :math:`(2\pi i f)^d`.

    Examples
    --------
    >>> H = response([0.0, 0.5], 0.2, 0.1, 3, 0)   # centred: real, 1 at 0 Hz
    >>> round(float(H[0].real), 12), abs(float(H[1].imag)) < 1e-12
    (1.0, True)

    """
    f = np.asarray(f_hz, dtype=float)
    tau, g = _equivalent_kernel(float(np.abs(f).max()) if f.size else 0.0, window_s, lag_s,
                                order, deriv, kernel)
    phase = (2.0 * np.pi * f)[..., None] * tau  # real cos and sin: 7x faster than a complex exp
    return (np.cos(phase) @ g) + 1j * (np.sin(phase) @ g)


def response_on_grid(df_hz: float, count: int, window_s: float, lag_s: float, order: int,
                     deriv: int, kernel: str = 'uniform') -> np.ndarray:
    r""":func:`response` at the frequencies ``k df_hz``, ``k < count`` (a periodogram's grid).

    The same quadrature sum; its phase factors :math:`e^{2 \pi i k f_1 \tau}`
    (:math:`f_1` = ``df_hz``) are built as products
    :math:`e^{2 \pi i a b f_1 \tau} e^{2 \pi i c f_1 \tau}` (``k = a b + c``, ``b`` about
    the square root of ``count``), so only about ``2 sqrt(count)`` of them are evaluated per
    node instead of ``count``, each product within a few ulp of the factor it replaces.
    """
    tau, g = _equivalent_kernel((count - 1) * df_hz, window_s, lag_s, order, deriv, kernel)
    b = math.isqrt(max(count - 1, 0)) + 1
    a = -(-count // b)
    unit = 2.0 * np.pi * df_hz * tau                                  # (Q,)
    inner = np.exp(1j * np.arange(b)[:, None] * unit)                # (b, Q)
    outer = np.exp(1j * (b * np.arange(a))[:, None] * unit)          # (a, Q)
    factors = (outer[:, None, :] * inner[None, :, :]).reshape(a * b, -1)[:count]
    return factors @ g


def _equivalent_kernel(f_max_hz: float, window_s: float, lag_s: float, order: int,
                       deriv: int, kernel: str) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes ``tau`` over the window, and the kernel's weights at them."""
    x, wq = _quadrature(quadrature_nodes(f_max_hz, window_s))
    a, b = lag_s - window_s, lag_s
    tau = 0.5 * (b - a) * x + 0.5 * (a + b)
    return tau, fit_weights(tau, window_s, lag_s, order, deriv, kernel, 0.5 * (b - a) * wq)


def noise_gain(period_s: float, window_s: float, lag_s: float, order: int, deriv: int,
               kernel: str = 'uniform', phases: int = NOISE_PHASES) -> float:
    r""":math:`\sum_i g_i^2` of the discrete fit on a uniform grid of period ``period_s``.

    Averaged over ``phases`` offsets of the evaluation stamp within one period. Infinite
    when a window holds fewer than ``order + 2`` samples at some phase (the fit is not
    defined, or exact interpolation). The fits of all phases are solved together: the
    samples of a phase are padded to the widest phase with zero weight, which adds nothing
    to its normal equations or its weights. The normal equations are the Hankel matrix of
    the weighted moments :math:`S_k = \sum_i w_i v_i^k`; the weights are the fitted
    polynomial's values times ``w``, by Horner's rule.
    """
    phase = np.arange(phases) / phases                                # (P,)
    i0 = np.ceil((lag_s - window_s) / period_s + phase - 1e-9)
    i1 = np.floor(lag_s / period_s + phase + 1e-9)
    j = i0[:, None] + np.arange(int((i1 - i0).max()) + 1)            # (P, W)
    tau = (j - phase[:, None]) * period_s
    inside = (j <= i1[:, None]) & (tau >= lag_s - window_s - 1e-12) & (tau <= lag_s + 1e-12)
    if (inside.sum(axis=1) < order + 2).any():
        return float('inf')
    h = _half_width(window_s, lag_s)
    v = np.where(inside, tau / h, 0.0)
    w = kernel_weights(v, kernel) * inside
    S, power = [], w
    for _ in range(2 * order + 1):
        S.append(power.sum(axis=1))
        power = power * v
    S = np.stack(S, axis=1)                                           # (P, 2p + 1)
    M = S[:, np.arange(order + 1)[:, None] + np.arange(order + 1)]
    e = np.zeros(order + 1)
    e[deriv] = math.factorial(deriv) / h**deriv
    c = np.linalg.solve(M, np.broadcast_to(e, (phases, order + 1))[..., None])[..., 0]
    g = np.broadcast_to(c[:, order, None], v.shape)                  # Horner: sum c_i v^i
    for i in range(order - 1, -1, -1):
        g = g * v + c[:, i, None]
    g = g * w
    return float(np.mean((g * g).sum(axis=1)))


@cache
def kernel_cutoff_product(order: int, kernel: str) -> float:
    """``f_c * window_s`` where the centred value response is -3 dB (``|H_0| = 1 / sqrt 2``).

    For ``uniform`` it equals :func:`~ergorow_ros.estimation.response.cutoff_product`.
    """
    def gain(nu: float) -> float:
        return float(abs(response(nu, 1.0, 0.5, order, 0, kernel))) - 2.0 ** -0.5

    grid = np.linspace(0.0, 4.0 * (order + 2), 4001)
    values = np.abs(response(grid, 1.0, 0.5, order, 0, kernel)) - 2.0 ** -0.5  # one call
    i = int(np.argmax(values < 0))
    return float(brentq(gain, grid[i - 1], grid[i], xtol=1e-12))
