"""Estimator settings: the local-polynomial filter and the gap (reset) policy of a stream."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ergorow_ros.errors import ParameterError
from ergorow_ros.estimation.response import cutoff_for_window, window_for_cutoff

KERNELS = ('uniform', 'triweight')
"""Least-squares weights of :class:`LocalPolyFilter`: ``uniform`` (plain Savitzky-Golay) or
``triweight`` :math:`(1 - u^2)^3`, ``u`` the distance from the evaluation stamp over the
window's past extent (:func:`~ergorow_ros.estimation.kernels.kernel_weights`)."""


def _positive(name: str, value: float, unit: str) -> float:
    if isinstance(value, bool) or not np.isfinite(value) or value <= 0:
        raise ParameterError(name, value, f'must be positive and finite (in {unit})')
    return float(value)


@dataclass(frozen=True)
class LocalPolyFilter:
    """Fixed-lag local-polynomial (Savitzky-Golay style) filter on timestamps.

    The estimate at stamp ``t`` is the unweighted least-squares polynomial of order
    ``order`` through the samples whose stamps lie in the closed window
    ``[t + lag_s - window_s, t + lag_s]``, and its first and second derivatives, evaluated
    at ``t`` itself (so the estimate describes ``t`` and is stamped ``t``).

    Parameters
    ----------
    window_s : float
        Window duration in s, ``> 0``. A Savitzky-Golay window of ``n`` samples at period
        ``T`` corresponds to ``window_s = (n - 1) T``.
    order : int
        Polynomial order, ``>= 2`` (qdd needs the quadratic term).
    lag_s : float or None
        Look-ahead in s, in ``[0, window_s / 2]``: the estimate for ``t`` is available once a
        sample stamped at or after ``t + lag_s`` has arrived. ``None`` means
        ``window_s / 2``: the centred, zero-phase offline filter. ``0`` is fully causal (the
        polynomial is evaluated at the newest edge of its window).
    kernel : str
        Least-squares weights, one of :data:`KERNELS`: ``'uniform'`` (default, every sample
        of the window counts equally) or ``'triweight'``, :math:`(1 - u^2)^3` with
        ``u = (t_i - t) / (window_s - lag_s)``: largest at the evaluation stamp, falling to 0 at
        the window's oldest edge (and, centred, at both edges). Weighted fits have much
        smaller side lobes, so they pass less noise for the same bias.

    See Also
    --------
    ergorow_ros.estimation.response : the window/cutoff mapping used by :meth:`from_cutoff`.

    Notes
    -----
    The kinematics and both force streams use one instance, so forces get the same window,
    order and lag as q (Bisseling & Hof [1]_): the continuous-time kernel depends only on
    durations, not on the sampling rate of a stream.

    References
    ----------
    .. [1] R. W. Bisseling and A. L. Hof, "Handling of impact forces in inverse dynamics",
       Journal of Biomechanics, vol. 39, no. 13, pp. 2438-2444, 2006.

    Examples
    --------
    >>> f = LocalPolyFilter(window_s=0.2, order=3)
    >>> f.lag_s, f.lag_ns
    (0.1, 100000000)

    """

    window_s: float = 0.2
    order: int = 3
    lag_s: float | None = None
    kernel: str = 'uniform'

    def __post_init__(self) -> None:
        window = _positive('window_s', self.window_s, 's')
        order = self.order
        if isinstance(order, bool) or not isinstance(order, int | np.integer) or order < 2:
            raise ParameterError('order', order, 'must be an integer >= 2 (qdd needs it)')
        lag = window / 2 if self.lag_s is None else self.lag_s
        if isinstance(lag, bool) or not np.isfinite(lag) or not 0 <= lag <= window / 2:
            raise ParameterError('lag_s', self.lag_s,
                                 f'must lie in [0, window_s / 2] = [0, {window / 2}]')
        if self.kernel not in KERNELS:
            raise ParameterError('kernel', self.kernel, f'must be one of {list(KERNELS)}')
        object.__setattr__(self, 'window_s', window)
        object.__setattr__(self, 'order', int(order))
        object.__setattr__(self, 'lag_s', float(lag))

    @classmethod
    def from_cutoff(cls, cutoff_hz: float = 6.0, order: int = 3,
                    lag_s: float | None = None) -> LocalPolyFilter:
        """Filter whose centred window has its -3 dB point at ``cutoff_hz``.

        ``window_s = nu_p / cutoff_hz`` with ``nu_p`` from
        :func:`~ergorow_ros.estimation.response.cutoff_product` (1.0641 for orders 2, 3).
        ``lag_s = None`` gives the centred (offline) filter.
        """
        return cls(window_for_cutoff(cutoff_hz, order), order, lag_s)

    @property
    def window_ns(self) -> int:
        """Window duration in integer ns."""
        return round(self.window_s * 1e9)

    @property
    def lag_ns(self) -> int:
        """Look-ahead in integer ns."""
        return round(self.lag_s * 1e9)

    @property
    def cutoff_hz(self) -> float:
        """-3 dB frequency of the centred window of this duration and order, in Hz.

        For the ``uniform`` kernel (:mod:`~ergorow_ros.estimation.response`); for weighted
        kernels from their numerical response (:func:`~ergorow_ros.estimation.kernels.
        kernel_cutoff_product`).
        """
        if self.kernel == 'uniform':
            return cutoff_for_window(self.window_s, self.order)
        from ergorow_ros.estimation.kernels import kernel_cutoff_product
        return kernel_cutoff_product(self.order, self.kernel) / self.window_s

    @property
    def readiness_lag_ns(self) -> int:
        """Stamp time in ns after which an estimate is final: ``lag_ns`` for a fixed filter."""
        return self.lag_ns

    @property
    def reach_ns(self) -> int:
        """How far before an evaluation stamp its window reaches, in ns (``window - lag``)."""
        return self.window_ns - self.lag_ns

    @property
    def min_samples(self) -> int:
        """Fewest samples a window needs for an estimate: ``order + 1``."""
        return self.order + 1


@dataclass(frozen=True)
class GapPolicy:
    """When a pause in a stream resets its estimator.

    Parameters
    ----------
    gap_factor : float
        An interval longer than ``gap_factor`` times the nominal period is a gap, ``> 1``.
    nominal_period_s : float or None
        Nominal sample period in s; ``None`` estimates it as the median of the
        ``period_history`` preceding accepted intervals (robust to jitter and to isolated
        gaps). The very first interval of a stream is never a gap in that case.
    period_history : int
        Number of intervals in the running median, ``>= 1``.

    """

    gap_factor: float = 3.0
    nominal_period_s: float | None = None
    period_history: int = 16

    def __post_init__(self) -> None:
        factor = self.gap_factor
        if isinstance(factor, bool) or not np.isfinite(factor) or factor <= 1:
            raise ParameterError('gap_factor', factor, 'must be a finite number > 1')
        if self.nominal_period_s is not None:
            _positive('nominal_period_s', self.nominal_period_s, 's')
        k = self.period_history
        if isinstance(k, bool) or not isinstance(k, int | np.integer) or k < 1:
            raise ParameterError('period_history', k, 'must be an integer >= 1')
