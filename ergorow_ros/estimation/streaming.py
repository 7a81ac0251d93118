"""Streaming local-polynomial estimation: the batch fit plus explicit, bounded state.

:class:`StreamEstimator` buffers one stream and evaluates it at any stamps (the force
streams, evaluated at the kinematic stamps). :class:`OwnStampEstimator` evaluates a stream
at its own sample stamps (the kinematics) and hands out each estimate once it is final.
Pushing a stream in any chunking gives the same estimates as :func:`estimate` on the whole
array: screening carries its state across chunks and every estimate is computed from the
same window samples. With an :class:`~ergorow_ros.estimation.adaptive.AdaptiveFilter` each
estimator also tracks its channels' windows (:class:`~ergorow_ros.estimation.adaptive.
BandwidthTracker`), which depend on stamps only, not on the chunking either.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ergorow_ros.errors import ParameterError, ShapeError
from ergorow_ros.estimation.adaptive import AdaptiveFilter, BandwidthTracker, fit_adaptive
from ergorow_ros.estimation.config import GapPolicy, LocalPolyFilter
from ergorow_ros.estimation.diagnostics import StreamDiagnostics
from ergorow_ros.estimation.localpoly import as_stamps, fit_windows
from ergorow_ros.estimation.screening import NO_STAMP, ScreenState, screen
from ergorow_ros.rows import RowTable


@dataclass(frozen=True)
class Estimates(RowTable):
    """Estimates at ``n`` stamps: ``stamp_ns`` (n,) int64; ``x``, ``xd``, ``xdd`` (n, C)."""

    stamp_ns: np.ndarray
    x: np.ndarray
    xd: np.ndarray
    xdd: np.ndarray

    @classmethod
    def empty(cls, n_channels: int) -> Estimates:
        """Return estimates with no rows."""
        z = np.zeros((0, n_channels))
        return cls(np.zeros(0, dtype=np.int64), z, z, z)


def as_samples(t_ns: ArrayLike, x: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """One sample (scalar stamp, ``(C,)`` values) or a chunk (``(n,)``, ``(n, C)``) as arrays."""
    t = np.asarray(t_ns)
    values = np.asarray(x, dtype=float)
    if t.ndim == 0:
        if values.ndim != 1:
            raise ShapeError('x', '(C,) for one sample', values.shape)
        t, values = t[None], values[None]
    elif values.ndim != 2 or values.shape[0] != t.shape[0]:
        raise ShapeError('x', f'({t.shape[0]}, C) for {t.shape[0]} stamps', values.shape)
    return as_stamps(t), values


def _check_limits(n_channels: int, max_buffer_s: float, max_buffer_count: int) -> None:
    if isinstance(n_channels, bool) or not isinstance(n_channels, int | np.integer) \
            or n_channels < 1:
        raise ParameterError('n_channels', n_channels, 'must be an integer >= 1')
    if not np.isfinite(max_buffer_s) or max_buffer_s <= 0:
        raise ParameterError('max_buffer_s', max_buffer_s, 'must be positive and finite (s)')
    if isinstance(max_buffer_count, bool) or not isinstance(max_buffer_count, int | np.integer) \
            or max_buffer_count < 1:
        raise ParameterError('max_buffer_count', max_buffer_count, 'must be an integer >= 1')


class StreamEstimator:
    """Buffered estimator of one stream, evaluated at arbitrary stamps.

    Parameters
    ----------
    filt : LocalPolyFilter or AdaptiveFilter
        Window, order and lag (shared with the other streams), or the adaptive setting.
    n_channels : int
        Channel count ``C``; samples with another count are rejected.
    gaps : GapPolicy, optional
        Gap rule of this stream; default ``GapPolicy()``.
    max_buffer_s, max_buffer_count : float, int
        Buffer bounds, enforced by :meth:`trim`: beyond them the oldest samples are dropped
        (counted in ``dropped_overflow``) and windows reaching them give NaN.
    names : sequence of str, optional
        Channel names (adaptive start windows and reports); default ``x0``, ``x1``, ...
    deriv : int
        Derivative whose error decides an adaptive window: 2 (coordinates) or 0 (forces).
    sensitivity : callable, optional
        Output sensitivities of the channels, for grouped adaptive windows
        (:class:`~ergorow_ros.estimation.adaptive.BandwidthTracker`).

    Notes
    -----
    Estimates at ``t`` are final once ``t <= ready_until_ns``: every later sample is newer
    than ``t + lag_s``, so it can no longer enter the window (a gap after the window only
    decides that the estimate is NaN).

    """

    def __init__(self, filt: LocalPolyFilter | AdaptiveFilter, n_channels: int,
                 gaps: GapPolicy | None = None, max_buffer_s: float = 10.0,
                 max_buffer_count: int = 100_000, names: Sequence[str] | None = None,
                 deriv: int = 0,
                 sensitivity: Callable[[np.ndarray], np.ndarray] | None = None) -> None:
        _check_limits(n_channels, max_buffer_s, max_buffer_count)
        self.filt = filt
        self.gaps = GapPolicy() if gaps is None else gaps
        self.n_channels = int(n_channels)
        self.max_buffer_ns = round(max_buffer_s * 1e9)
        self.max_buffer_count = int(max_buffer_count)
        self.diagnostics = StreamDiagnostics()
        names = tuple(f'x{k}' for k in range(self.n_channels)) if names is None else names
        if len(names) != self.n_channels:
            raise ShapeError('names', f'({self.n_channels},)', (len(names),))
        self.tracker = (BandwidthTracker(filt, names, deriv, sensitivity)
                        if isinstance(filt, AdaptiveFilter) else None)
        """Windows of the channels over time (adaptive filters only, else None)."""
        self._clear()

    def _clear(self) -> None:
        self._state = ScreenState()
        self._t = np.zeros(0, dtype=np.int64)
        self._x = np.zeros((0, self.n_channels))
        self._seg = np.zeros(0, dtype=np.int64)
        self._floor = NO_STAMP

    def reset(self) -> None:
        """Forget all samples and the stamp order (e.g. after a clock jump); keep counters.

        An adaptive tracker keeps its spectra and carries its current windows over.
        """
        if self._state.newest_ns is not None:
            self.diagnostics.resets += 1
        if self.tracker is not None:
            self.tracker.reset()
        self._clear()

    def __len__(self) -> int:
        return int(self._t.shape[0])

    @property
    def lag_s(self) -> float:
        """Output lag in s: ``filt.lag_s`` (fixed) or the adaptive readiness lag."""
        if self.tracker is not None:
            return self.filt.readiness_lag_s
        return self.filt.lag_s

    @property
    def newest_ns(self) -> int | None:
        """Newest accepted stamp since the last reset, or None."""
        return self._state.newest_ns

    @property
    def ready_until_ns(self) -> int | None:
        """Estimates at stamps ``<=`` this are final (``newest_ns - lag_ns``), or None."""
        newest = self._state.newest_ns
        return None if newest is None else newest - self.filt.readiness_lag_ns

    @property
    def complete_until_ns(self) -> int | None:
        """Windows of stamps ``<=`` this hold all their samples (``newest_ns - lag_ns``).

        The same as :attr:`ready_until_ns` for a fixed filter; offline adaptive estimates
        are final later (their windows may still change), except at the end of the stream.
        """
        newest = self._state.newest_ns
        return None if newest is None else newest - self.filt.lag_ns

    def push(self, t_ns: ArrayLike, x: ArrayLike) -> np.ndarray:
        """Screen and buffer one sample (stamp, ``(C,)``) or a chunk (``(n,)``, ``(n, C)``).

        Returns
        -------
        (k,) int64 stamps of the accepted samples.

        """
        t, values = as_samples(t_ns, x)
        screened, self._state = screen(t, values, self.n_channels, self._state, self.gaps)
        self.diagnostics.record(screened)
        self.diagnostics.newest_stamp_ns = self._state.newest_ns
        if np.isfinite(screened.period_s):
            self.diagnostics.nominal_period_s = screened.period_s
        if screened.t_ns.shape[0]:
            self._t = np.concatenate([self._t, screened.t_ns])
            self._x = np.concatenate([self._x, screened.x])
            self._seg = np.concatenate([self._seg, screened.segment_start_ns])
            if self.tracker is not None:
                self.tracker.observe(screened.t_ns, screened.x, screened.segment_start_ns)
        return screened.t_ns

    def estimate_at(self, t_eval_ns: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x, xd, xdd) at ``t_eval_ns``, each (M, C); NaN where not (yet) estimable."""
        stamps = as_stamps(t_eval_ns, 't_eval_ns')
        if self.tracker is not None:
            return fit_adaptive(self._t, self._x, self._seg, stamps,
                                self.tracker.coordinates(stamps), self.filt, self._floor)
        return fit_windows(self._t, self._x, self._seg, stamps, self.filt, self._floor)

    def _drop(self, k: int) -> None:
        self._floor = max(self._floor, int(self._t[k - 1]) + 1)
        self._t, self._x, self._seg = self._t[k:], self._x[k:], self._seg[k:]

    def trim(self, t_min_ns: int | None) -> None:
        """Drop samples unneeded for stamps ``>= t_min_ns`` (None: keep), then enforce bounds."""
        if t_min_ns is not None:
            if self.tracker is not None:
                self.tracker.trim(t_min_ns)
            start = t_min_ns + self.filt.lag_ns - self.filt.window_ns
            k = int(np.searchsorted(self._t, start, side='left'))
            self._floor = max(self._floor, start)
            self._t, self._x, self._seg = self._t[k:], self._x[k:], self._seg[k:]
        excess = max(len(self) - self.max_buffer_count,
                     int(np.searchsorted(self._t, self._t[-1] - self.max_buffer_ns, 'left'))
                     if len(self) else 0)
        if excess > 0:
            self.diagnostics.dropped_overflow += excess
            self._drop(excess)


class OwnStampEstimator:
    """Estimator of a stream at its own sample stamps (the kinematics).

    Same parameters as :class:`StreamEstimator`. Each accepted sample stamped ``t`` yields
    one estimate once a sample at or after ``t + lag_s`` has been accepted; samples whose
    window is not inside one gap-free segment yield none (counted in ``unestimated``).
    """

    def __init__(self, filt: LocalPolyFilter | AdaptiveFilter, n_channels: int,
                 gaps: GapPolicy | None = None, max_buffer_s: float = 10.0,
                 max_buffer_count: int = 100_000, names: Sequence[str] | None = None,
                 deriv: int = 2,
                 sensitivity: Callable[[np.ndarray], np.ndarray] | None = None) -> None:
        self._stream = StreamEstimator(filt, n_channels, gaps, max_buffer_s, max_buffer_count,
                                       names, deriv, sensitivity)
        self._pending = np.zeros(0, dtype=np.int64)
        self._ready: list[Estimates] = []

    @property
    def diagnostics(self) -> StreamDiagnostics:
        """Counters of this stream."""
        return self._stream.diagnostics

    @property
    def n_channels(self) -> int:
        """Channel count ``C``."""
        return self._stream.n_channels

    @property
    def tracker(self) -> BandwidthTracker | None:
        """Windows of the channels over time (adaptive filters only, else None)."""
        return self._stream.tracker

    @property
    def lag_s(self) -> float:
        """Look-ahead in s: the estimate for ``t`` is final at ``t + lag_s``."""
        return self._stream.lag_s

    @property
    def newest_ns(self) -> int | None:
        """Newest accepted stamp since the last reset, or None."""
        return self._stream.newest_ns

    @property
    def next_stamp_ns(self) -> int | None:
        """Smallest stamp a later estimate can have (None after a reset: any)."""
        if self._pending.shape[0]:
            return int(self._pending[0])
        newest = self._stream.newest_ns
        return None if newest is None else newest + 1

    def __len__(self) -> int:
        return len(self._stream) + int(self._pending.shape[0]) + sum(map(len, self._ready))

    def push(self, t_ns: ArrayLike, x: ArrayLike) -> np.ndarray:
        """Push one sample or a chunk, as :meth:`StreamEstimator.push`; return accepted stamps."""
        accepted = self._stream.push(t_ns, x)
        self._pending = np.concatenate([self._pending, accepted])
        self._estimate_until(self._stream.ready_until_ns)
        self._stream.trim(self.next_stamp_ns)
        return accepted

    def _estimate_until(self, until_ns: int | None) -> None:
        """Estimate the pending stamps ``<= until_ns`` and queue the valid ones."""
        if until_ns is None:
            return
        k = int(np.searchsorted(self._pending, until_ns, side='right'))
        if k:
            stamps, self._pending = self._pending[:k], self._pending[k:]
            q, qd, qdd = self._stream.estimate_at(stamps)
            valid = np.isfinite(q).all(axis=1)
            self.diagnostics.unestimated += int((~valid).sum())
            self._ready.append(Estimates(stamps[valid], q[valid], qd[valid], qdd[valid]))

    def pop_ready(self) -> Estimates:
        """Return the estimates that became final since the last call, in stamp order."""
        out = Estimates.concatenate(self._ready, self.n_channels)
        self._ready = []
        return out

    def flush(self) -> Estimates:
        """End of stream: return what is estimable, count the rest as unestimated, and reset.

        Estimable: every stamp whose window holds all its samples (an offline adaptive
        estimator's schedule is as final as it gets at the end).
        """
        self._estimate_until(self._stream.complete_until_ns)
        out = self.pop_ready()
        self.diagnostics.unestimated += int(self._pending.shape[0])
        self.reset()
        return out

    def reset(self) -> None:
        """Forget samples, pending stamps and unpopped estimates; keep counters."""
        self._stream.reset()
        self._pending = np.zeros(0, dtype=np.int64)
        self._ready = []
