r"""Frequency response of the centred local-polynomial smoother; window <-> cutoff mapping.

The least-squares polynomial of order ``p`` fitted over a window of duration ``W`` and
evaluated at the window centre is, for densely sampled data, the convolution with the
continuous-time kernel

.. math::

    k(\tau) = \frac{1}{W} \sum_{j=0}^{p} (2j + 1) P_j(0) P_j(2\tau / W),
    \qquad |\tau| \le W / 2,

(orthonormal Legendre expansion of the projection onto polynomials), and with
:math:`\int_{-1}^{1} P_j(u) e^{-i\omega u} du = 2 (-i)^j j_j(\omega)` its amplitude response is

.. math::

    H(\nu) = \sum_{j \le p,\ j\ \mathrm{even}} (2j + 1) P_j(0) (-1)^{j/2} j_j(\pi \nu),
    \qquad \nu = f W,

real and even because :math:`P_j(0) = 0` for odd ``j`` (so orders 2k and 2k + 1 share one
response). The cutoff product :math:`\nu_p` solves :math:`H(\nu_p) = 1/\sqrt{2}`; the
mapping used throughout the package is ``window_s = nu_p / cutoff_hz`` (``nu_2 = nu_3 =
1.0641``, ``nu_4 = nu_5 = 1.6926``: a cubic with a 6 Hz cutoff spans 0.177 s). It is the
dense-sampling limit of the discrete Savitzky-Golay response (Schafer [1]_ gives an
empirical fit of the discrete one); a lagged (non-centred) window has the same duration but
a complex response, so the cutoff is defined by the centred window.

References
----------
.. [1] R. W. Schafer, "What is a Savitzky-Golay filter?", IEEE Signal Processing Magazine,
   vol. 28, no. 4, pp. 111-117, 2011.
"""

from __future__ import annotations

from functools import cache

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import brentq
from scipy.special import eval_legendre, spherical_jn

from ergorow_ros.errors import ParameterError

HALF_POWER = 2.0 ** -0.5
"""Amplitude at the -3 dB point."""


def _check_order(order: int) -> int:
    if isinstance(order, bool) or not isinstance(order, int | np.integer) or order < 0:
        raise ParameterError('order', order, 'must be a non-negative integer')
    return int(order)


def centred_response(nu: ArrayLike, order: int) -> np.ndarray:
    r"""Amplitude response of the centred order-``order`` smoother at ``nu = f * window_s``.

    Parameters
    ----------
    nu : array_like
        Frequency times window duration (dimensionless).
    order : int
        Polynomial order, ``>= 0``.

    Returns
    -------
    np.ndarray
        :math:`H(\nu)`, same shape as ``nu``; ``H(0) = 1``.

    Examples
    --------
    >>> round(float(centred_response(0.0, 3)), 12)
    1.0
    >>> round(float(centred_response(1.0, 0)), 12)  # boxcar: sinc(1) = 0
    0.0

    """
    p = _check_order(order)
    w = np.pi * np.asarray(nu, dtype=float)
    return sum((2 * j + 1) * eval_legendre(j, 0.0) * (-1) ** (j // 2) * spherical_jn(j, w)
               for j in range(0, p + 1, 2))


@cache
def cutoff_product(order: int) -> float:
    """Dimensionless cutoff ``nu_p = f_c * window_s`` where the centred response is -3 dB."""
    p = _check_order(order)
    grid = np.linspace(0.0, 2.0 * (p + 2), 20001)
    h = centred_response(grid, p)
    i = int(np.argmax(h < HALF_POWER))
    return float(brentq(lambda v: float(centred_response(v, p)) - HALF_POWER,
                        grid[i - 1], grid[i], xtol=1e-14))


def window_for_cutoff(cutoff_hz: float, order: int) -> float:
    """Window duration in s whose centred smoother has its -3 dB point at ``cutoff_hz``."""
    if not np.isfinite(cutoff_hz) or cutoff_hz <= 0:
        raise ParameterError('cutoff_hz', cutoff_hz, 'must be a positive finite frequency in Hz')
    return cutoff_product(order) / float(cutoff_hz)


def cutoff_for_window(window_s: float, order: int) -> float:
    """-3 dB frequency in Hz of the centred smoother of duration ``window_s``."""
    if not np.isfinite(window_s) or window_s <= 0:
        raise ParameterError('window_s', window_s, 'must be a positive finite duration in s')
    return cutoff_product(order) / float(window_s)
