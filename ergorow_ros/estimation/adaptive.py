r"""The adaptive estimator: per-channel windows chosen from the data, live and offline.

:class:`AdaptiveFilter` is the setting (a drop-in alternative to a fixed
:class:`~ergorow_ros.estimation.config.LocalPolyFilter` wherever a stream estimator takes a
filter). Each channel of each stream gets its own window on a geometric grid
:math:`W_k = W_{\mathrm{ref}}\, 2^{k / s}` (``s = steps_per_octave``); order, kernel and
look-ahead are shared, so forces keep the kinematics' lag.

Schedule (:class:`BandwidthTracker`, one per stream):

1. Updates happen at the stamps :math:`u_j = j U` (``update_s``, absolute stamp time): once
   a sample newer than :math:`u_j` has been accepted, the stretch :math:`[u_j - H, u_j]`
   (``stretch_s``) of the current gap-free segment is turned into a spectrum and a noise
   variance (:mod:`~ergorow_ros.estimation.bandwidth`) and folded into an exponentially
   forgetting average (``memory_s``).
2. After ``warmup_s`` of data each update chooses a target window per channel: the grid
   window of least estimated risk (``method='risk'``; ``'gcv'`` and ``'winter'`` are the
   classical rules, for comparison), kept unless another is better by more than
   ``hysteresis``.
3. The window of a channel at stamp ``t`` moves from its value at the latest update before
   ``t`` towards that update's target at ``max_rate`` octaves per second: a continuous,
   piecewise-linear path in :math:`\log W`, so a change of bandwidth never puts a step into
   the estimates. Between grid windows the estimate is the blend of the two adjacent grid
   fits, :math:`(1 - \alpha) \hat x_{W_k} + \alpha \hat x_{W_{k+1}}`, so channels on the same
   grid window share one least-squares factorisation.

Everything depends on stamps only (the update lattice, the stretches, the path), never on
how samples are chunked, so pushing a stream in pieces gives the same windows as one push.
Live (``lookahead_s = 0``) an update at :math:`u_j` applies from :math:`u_j` on: an
estimate at ``t`` is final once its window is (at ``t + lag``), which is after every update
at or before ``t``. Offline (``lookahead_s > 0``, zero-phase windows) updates are back-dated
by ``lookahead_s`` and estimates wait for them: every stamp gets windows chosen from data up
to ``lookahead_s`` after it, and the first target applies from the start (no warm-up).

An update is computed when a stamp it applies to is estimated, or earlier when the caller
has time (:meth:`BandwidthTracker.run_pending`): live, the data that triggers the update at
:math:`u_j` comes ``lag`` before the first estimate that uses it, so a node publishes the
rows of its step first and computes the update afterwards. Either way the windows are the
same (an update only sets windows from its own stamp on, and updates run in order).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
import math

import numpy as np

from ergorow_ros.errors import ParameterError
from ergorow_ros.estimation import bandwidth
from ergorow_ros.estimation.config import KERNELS, LocalPolyFilter
from ergorow_ros.estimation.kernels import kernel_cutoff_product, prepare_quadrature
from ergorow_ros.estimation.localpoly import fit_windows, fit_windows_each

METHODS = ('risk', 'gcv', 'winter')
"""Rules choosing a target window: the estimated risk of the scored derivative (default),
generalised cross-validation of the value scaled to the derivative, Winter's residual
analysis."""

WINTER_CUTOFFS_HZ = np.geomspace(1.0, 25.0, 60)
"""Cutoffs scanned by Winter's residual analysis."""

_SNAP = 1e-9
"""Blend fractions within this of 0 or 1 are snapped to the grid window (one fit)."""

SENSITIVITY_SAMPLES = 200
"""Samples of a stretch at which the sensitivities are averaged."""

MAX_PENDING = 3
"""Updates a tracker lets wait at most: older ones run as new data comes, so the history
they need stays a few update periods long even when no estimate asks for them."""

_ALWAYS = np.iinfo(np.int64).min
"""Stamp of a knot that applies to every stamp (the first offline target)."""


def _check(name: str, value: float, ok: bool, what: str) -> float:
    if isinstance(value, bool) or not ok:
        raise ParameterError(name, value, what)
    return float(value)


@dataclass(frozen=True)
class AdaptiveFilter:
    """Local-polynomial estimation with data-driven per-channel windows.

    Parameters
    ----------
    order : int
        Polynomial order, ``>= 2`` (3 live: lagged windows; 4 offline).
    lag_s : float or None
        Look-ahead of every window in s (the output lag): a window narrower than
        ``2 lag_s`` is centred (it needs less). None: every window centred (zero phase).
    kernel : str
        Least-squares weights (:data:`~ergorow_ros.estimation.config.KERNELS`).
    method : str
        Target rule, one of :data:`METHODS`.
    start_window_s : float
        Window of every channel until its first target (the warm-up), snapped to the grid.
    start_windows : mapping or tuple of (name, window_s) pairs
        Per-channel start windows by channel name (``q1``..``q8``, ``handle_fy``,
        ``handle_fz``, ``seat_fz``, ``stretcher_*``), e.g. the windows of an earlier run.
    adapt : bool
        False: keep the start windows (fixed per-channel settings, for reproducible runs).
    window_ref_s, steps_per_octave, min_window_s, max_window_s : float, int, float, float
        The grid ``window_ref_s * 2**(k / steps_per_octave)`` within the bounds.
    stretch_s, update_s, memory_s, warmup_s : float
        Stretch length, update period, forgetting time constant of the spectrum average and
        data needed before the first target, in s.
    max_rate : float
        Largest change of a window, in octaves per second of stamp time.
    hysteresis : float
        A target is replaced only by a window whose estimated risk is lower by more than
        this fraction.
    tolerance : float
        The target is the narrowest window whose estimated risk is within this fraction of
        the least (the risk is flat near its minimum; narrower windows cost less, need less
        data after a gap and lose less at the ends of a recording).
    lookahead_s : float
        Offline only (``lag_s`` None): updates apply this long before their stamp, and
        estimates wait for them; at least ``warmup_s``. 0: the live schedule.
    groups : tuple of tuples of channel names
        Channels that share one window, chosen by their summed risk: channels whose noise
        comes from the same sensors (the arm angles q5..q8 reconstructed from one handle
        position; q1..q4 chained through the anatomical angles), so that their correlated
        errors keep cancelling in the torques. Channels in no group are chosen alone.
    group_rule : str
        How a group's window is scored: ``'outputs'`` (the sum over outputs, e.g. torques,
        of the log of each output's estimated error from the group; needs the stream's
        sensitivities, else falls back to ``'sum'``) or ``'sum'`` (the members' own risks).

    Examples
    --------
    >>> f = AdaptiveFilter()
    >>> f.lag_s, f.n_grid, round(f.grid_window(0), 4), f.grid_window(f.grid_index(0.2))
    (0.06, 31, 0.025, 0.2)
    >>> f.grid_lag(0), f.readiness_lag_ns   # a narrow window is centred: it needs less
    (0.0125, 60000000)

    """

    order: int = 3
    lag_s: float | None = 0.06
    kernel: str = 'triweight'
    method: str = 'risk'
    start_window_s: float = 0.25
    start_windows: Mapping[str, float] | tuple[tuple[str, float], ...] = ()
    adapt: bool = True
    window_ref_s: float = 0.1
    steps_per_octave: int = 6
    min_window_s: float = 0.025
    max_window_s: float = 0.8
    stretch_s: float = 6.0
    update_s: float = 1.0
    memory_s: float = 20.0
    warmup_s: float = 8.0
    max_rate: float = 0.25
    hysteresis: float = 0.03
    tolerance: float = 0.02
    lookahead_s: float = 0.0
    groups: tuple[tuple[str, ...], ...] = ()
    group_rule: str = 'outputs'
    _grid: tuple[int, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if isinstance(self.order, bool) or not isinstance(self.order, int | np.integer) \
                or self.order < 2:
            raise ParameterError('order', self.order, 'must be an integer >= 2 (qdd needs it)')
        if self.kernel not in KERNELS:
            raise ParameterError('kernel', self.kernel, f'must be one of {list(KERNELS)}')
        if self.group_rule not in ('outputs', 'sum'):
            raise ParameterError('group_rule', self.group_rule, "must be 'outputs' or 'sum'")
        if self.method not in METHODS:
            raise ParameterError('method', self.method, f'must be one of {list(METHODS)}')
        if self.lag_s is not None:
            _check('lag_s', self.lag_s, np.isfinite(self.lag_s) and self.lag_s >= 0,
                   'must be None (centred) or a finite look-ahead >= 0 in s')
        for name in ('window_ref_s', 'min_window_s', 'max_window_s', 'stretch_s', 'update_s',
                     'memory_s', 'max_rate', 'start_window_s'):
            value = getattr(self, name)
            _check(name, value, np.isfinite(value) and value > 0, 'must be positive and finite')
        _check('steps_per_octave', self.steps_per_octave,
               isinstance(self.steps_per_octave, int) and self.steps_per_octave >= 1,
               'must be an integer >= 1')
        _check('max_window_s', self.max_window_s, self.max_window_s > self.min_window_s,
               f'must exceed min_window_s = {self.min_window_s}')
        _check('hysteresis', self.hysteresis, 0 <= self.hysteresis < 1, 'must be in [0, 1)')
        _check('tolerance', self.tolerance, 0 <= self.tolerance < 1, 'must be in [0, 1)')
        _check('warmup_s', self.warmup_s, self.warmup_s >= self.stretch_s,
               f'must be at least stretch_s = {self.stretch_s}')
        _check('lookahead_s', self.lookahead_s,
               self.lookahead_s == 0 or (self.lag_s is None and self.lookahead_s >= self.warmup_s),
               'must be 0 (live) or, with lag_s None (offline), at least warmup_s')
        s = self.steps_per_octave
        k_lo = math.ceil(s * math.log2(self.min_window_s / self.window_ref_s) - 1e-9)
        k_hi = math.floor(s * math.log2(self.max_window_s / self.window_ref_s) + 1e-9)
        object.__setattr__(self, '_grid', (k_lo, k_hi))
        starts = dict(self.start_windows)
        for name, w in starts.items():
            _check(f'start_windows[{name!r}]', w, np.isfinite(w) and w > 0,
                   'must be a positive window in s')
        object.__setattr__(self, 'start_windows', tuple(sorted(starts.items())))
        groups = tuple(tuple(str(n) for n in g) for g in self.groups)
        names = [n for g in groups for n in g]
        if len(names) != len(set(names)):
            raise ParameterError('groups', self.groups, 'must not list a channel twice')
        object.__setattr__(self, 'groups', groups)
        object.__setattr__(self, 'order', int(self.order))

    @classmethod
    def offline(cls, **overrides: object) -> AdaptiveFilter:
        """The zero-phase setting for recorded data: centred quartic windows, 10 s look-ahead."""
        return cls(**{'order': 4, 'lag_s': None, 'lookahead_s': 10.0, 'memory_s': 60.0,
                      'start_window_s': 0.3, **overrides})

    # --- the grid ----------------------------------------------------------------------

    @property
    def n_grid(self) -> int:
        """Number of grid windows."""
        return self._grid[1] - self._grid[0] + 1

    def grid_window(self, index: int) -> float:
        """Window of grid index ``index`` (0 = the narrowest), in s."""
        return self.window_ref_s * 2.0 ** ((self._grid[0] + index) / self.steps_per_octave)

    def grid_lag(self, index: int) -> float:
        """Look-ahead of grid window ``index``: ``min(lag_s, W / 2)``, or ``W / 2`` centred."""
        w = self.grid_window(index)
        return w / 2 if self.lag_s is None else min(self.lag_s, w / 2)

    @cached_property
    def grid_ns(self) -> tuple[np.ndarray, np.ndarray]:
        """Every grid window and its look-ahead in int64 ns, (n_grid,) each."""
        k = range(self.n_grid)
        return (np.array([round(self.grid_window(i) * 1e9) for i in k], dtype=np.int64),
                np.array([round(self.grid_lag(i) * 1e9) for i in k], dtype=np.int64))

    def grid_filter(self, index: int) -> LocalPolyFilter:
        """The fixed filter of grid window ``index``."""
        return LocalPolyFilter(self.grid_window(index), self.order, self.grid_lag(index),
                               self.kernel)

    def grid_index(self, window_s: float) -> int:
        """Nearest grid index (in log) of ``window_s``, clipped to the grid."""
        k = round(self.steps_per_octave * math.log2(window_s / self.window_ref_s))
        return int(min(max(k - self._grid[0], 0), self.n_grid - 1))

    def start_index(self, name: str) -> int:
        """Grid index of a channel's start window."""
        return self.grid_index(dict(self.start_windows).get(name, self.start_window_s))

    # --- what the stream estimators need (the LocalPolyFilter interface) ---------------

    @property
    def window_s(self) -> float:
        """The widest grid window (bounds the buffers)."""
        return self.grid_window(self.n_grid - 1)

    @property
    def window_ns(self) -> int:
        """The widest grid window in ns."""
        return round(self.window_s * 1e9)

    @property
    def lag_ns(self) -> int:
        """Largest look-ahead of any grid window, in ns."""
        return round(self.grid_lag(self.n_grid - 1) * 1e9)

    @property
    def reach_ns(self) -> int:
        """How far before an evaluation stamp the widest window reaches, in ns."""
        return self.window_ns - self.lag_ns

    @property
    def readiness_lag_ns(self) -> int:
        """An estimate at ``t`` is final once a sample at ``t`` + this has been accepted.

        The windows' look-ahead live; offline also the back-dating of the updates plus one
        update period (the update that may still change the windows at ``t``).
        """
        extra = round((self.lookahead_s + self.update_s) * 1e9) if self.lookahead_s else 0
        return max(self.lag_ns, extra)

    @property
    def readiness_lag_s(self) -> float:
        """:attr:`readiness_lag_ns` in s: the output lag of a pipeline using this filter."""
        return self.readiness_lag_ns * 1e-9

    @property
    def min_samples(self) -> int:
        """Fewest samples a window needs: ``order + 1``."""
        return self.order + 1

    @property
    def cutoff_product(self) -> float:
        """``f_c * W`` of the centred value response (-3 dB) of this order and kernel."""
        return kernel_cutoff_product(self.order, self.kernel)

    def trajectory_rate(self) -> float:
        """Largest change of the grid coordinate per ns."""
        return self.max_rate * self.steps_per_octave * 1e-9


@dataclass(frozen=True)
class BandwidthUpdate:
    """One update of a stream's windows.

    Attributes
    ----------
    stamp_ns : the update's stamp (the end of its stretch).
    applies_ns : from which stamp the new targets apply (``stamp_ns - lookahead``).
    names : channel names.
    target_s : (C,) target windows in s (NaN before the warm-up ends).
    window_s : (C,) windows in s at ``applies_ns``.
    noise_std : (C,) estimated noise standard deviation (units of the channel).
    """

    stamp_ns: int
    applies_ns: int
    names: tuple[str, ...]
    target_s: np.ndarray
    window_s: np.ndarray
    noise_std: np.ndarray


class BandwidthTracker:
    """The windows of one stream's channels over stamp time (see the module notes).

    Parameters
    ----------
    filt : AdaptiveFilter
        Setting.
    names : sequence of str
        Channel names (start windows are looked up by name).
    deriv : int
        Derivative whose error is scored: 2 for coordinates, 0 for forces.
    sensitivity : callable, optional
        ``sensitivity(x)`` for samples ``x`` (N, C) gives (N, J, C): how much each output
        (e.g. torque J) changes per unit of each channel's scored derivative (for the
        coordinates, the rows of :math:`A^{-1} I(q)`). With it, a group's window minimises
        the sum over outputs of the log of each output's estimated error from the group
        (every output counts in ratio terms, and correlated channel errors cancel as they
        do in the outputs); without it, the sum of the members' own risks.
    """

    def __init__(self, filt: AdaptiveFilter, names: Sequence[str], deriv: int,
                 sensitivity: Callable[[np.ndarray], np.ndarray] | None = None) -> None:
        self.filt = filt
        self.names = tuple(names)
        self.deriv = int(deriv)
        self.sensitivity = sensitivity
        c = len(self.names)
        self._start = np.array([filt.start_index(n) for n in self.names], dtype=float)
        member = {n: k for k, g in enumerate(filt.groups) for n in g}
        self._group = np.array([member.get(n, -1 - i) for i, n in enumerate(self.names)])
        """Group key per channel (channels alone get a key of their own)."""
        self._update_ns = round(filt.update_s * 1e9)
        self._stretch_ns = round(filt.stretch_s * 1e9)
        self._shift_ns = round(filt.lookahead_s * 1e9)
        self._rate = filt.trajectory_rate()
        prepare_quadrature(bandwidth.F_CAP_HZ, [filt.grid_window(k) for k in range(filt.n_grid)])
        self._average = bandwidth.SpectrumAverage(math.exp(-filt.update_s / filt.memory_s),
                                                 filt.update_s / filt.stretch_s)
        self._knot_t = np.zeros(0, dtype=np.int64)
        self._knot_g = np.zeros((0, c))
        self._knot_target = np.zeros((0, c))
        self._target = self._start.copy()
        self._stretches = 0
        self._gcv: np.ndarray | None = None
        self._updates: list[BandwidthUpdate] = []
        self._clear_history()
        self._next_ns: int | None = None
        self._pending: list[int] = []
        """Lattice stamps of updates triggered but not yet computed, in order."""
        self._running = False
        self._newest_ns: int | None = None
        self._carry: np.ndarray | None = None
        self.retain_ns = 0
        """How far before the trim stamp knots are kept (:meth:`trim`), ns."""

    def _clear_history(self) -> None:
        self._chunks_t: list[np.ndarray] = []
        self._chunks_x: list[np.ndarray] = []
        self._segment: int | None = None

    @property
    def n_channels(self) -> int:
        """Channel count."""
        return len(self.names)

    @property
    def average(self) -> bandwidth.SpectrumAverage:
        """The stretches' spectra averaged so far (the triggered updates computed first)."""
        self.run_pending()
        return self._average

    @property
    def updates(self) -> list[BandwidthUpdate]:
        """The update records not yet popped (the triggered updates computed first)."""
        self.run_pending()
        return self._updates

    @property
    def settled(self) -> bool:
        """True once targets exist (the warm-up is over; also after a reset)."""
        self.run_pending()
        return self._knot_t.shape[0] > 0 or self._carry is not None

    # --- input ---------------------------------------------------------------------------

    def observe(self, t_ns: np.ndarray, x: np.ndarray, segment_ns: np.ndarray) -> None:
        """Fold accepted samples in (stamps increasing; ``segment_ns`` from screening)."""
        if t_ns.shape[0] == 0:
            return
        if self._carry is not None:                  # first samples after a reset
            self._add_knot(int(t_ns[0]), self._carry, self._target.copy())
            self._carry = None
        cuts = np.flatnonzero(np.diff(segment_ns)) + 1
        for lo, hi in zip(np.r_[0, cuts], np.r_[cuts, t_ns.shape[0]], strict=True):
            seg = int(segment_ns[lo])
            if seg != self._segment:
                self._updates_until(int(t_ns[lo]))   # lattice points in the gap: skipped
                self.run_pending()                   # they need this segment's history
                self._clear_history()
                self._segment = seg
                if self._next_ns is None or self._next_ns < int(t_ns[lo]):
                    self._next_ns = -(-int(t_ns[lo]) // self._update_ns) * self._update_ns
            self._chunks_t.append(t_ns[lo:hi])
            self._chunks_x.append(x[lo:hi])
            self._newest_ns = int(t_ns[hi - 1])
            self._updates_until(None)

    def _updates_until(self, limit_ns: int | None) -> None:
        """Run the updates whose lattice stamp has been passed (or lies before ``limit_ns``)."""
        while self._next_ns is not None and self._newest_ns is not None \
                and self._newest_ns > self._next_ns:
            self._pending.append(self._next_ns)
            self._next_ns += self._update_ns
        if len(self._pending) > MAX_PENDING:   # a stream nothing is estimated from (yet)
            self.run_pending(most=len(self._pending) - MAX_PENDING)
        if limit_ns is not None and self._next_ns is not None and self._next_ns < limit_ns:
            self._next_ns = -(-limit_ns // self._update_ns) * self._update_ns

    def run_pending(self, before_ns: int | None = None, most: int | None = None) -> None:
        """Compute the triggered updates (those applying before ``before_ns``, if given).

        Updates run in order, so stopping at the first that applies at or after
        ``before_ns`` computes exactly those an estimate before ``before_ns`` needs.
        ``most``: at most this many (None: all). An update's own reads of the windows
        run none: it sees the updates before it, as if it had run when it was triggered.
        """
        if self._running:
            return
        self._running = True
        try:
            done = 0
            while self._pending and (most is None or done < most):
                u = self._pending[0]
                first_back_dated = self._shift_ns and self._knot_t.shape[0] == 0
                if before_ns is not None and not first_back_dated \
                        and u - self._shift_ns >= before_ns:
                    return
                self._pending.pop(0)
                self._update(u)
                done += 1
        finally:
            self._running = False

    @property
    def pending(self) -> int:
        """Updates triggered by the data but not computed yet."""
        return len(self._pending)

    @property
    def next_pending_ns(self) -> int | None:
        """Lattice stamp of the oldest update not computed yet (None: none)."""
        return self._pending[0] if self._pending else None

    def _history(self) -> tuple[np.ndarray, np.ndarray]:
        if len(self._chunks_t) > 1:
            self._chunks_t = [np.concatenate(self._chunks_t)]
            self._chunks_x = [np.concatenate(self._chunks_x)]
        return self._chunks_t[0], self._chunks_x[0]

    def _update(self, u: int) -> None:
        t, x = self._history()
        begin = u - self._stretch_ns
        if t.shape[0] < 8 or t[0] > begin:
            return                                    # not a whole stretch in this segment
        lo = max(int(np.searchsorted(t, begin, side='right')) - 1, 0)
        hi = int(np.searchsorted(t, u, side='right')) + 1
        ts, xs = t[lo:hi], x[lo:hi]
        period = float(np.median(np.diff(ts))) * 1e-9
        n = self._average.n      # keep the grid (and the average) while the period holds
        if not n or abs(period * (n - 1) / self.filt.stretch_s - 1.0) > 0.02:
            n = round(self.filt.stretch_s / period) + 1
        step = self.filt.stretch_s / (n - 1)
        spectrum = bandwidth.stretch_spectrum(ts, xs, n, step, begin)
        side = None
        if self.sensitivity is not None and any(k >= 0 for k in self._group):
            every = max(1, xs.shape[0] // SENSITIVITY_SAMPLES)
            side = np.mean(self.sensitivity(xs[::every]), axis=0)
        self._average.add(spectrum, side)
        if self.filt.method == 'gcv':
            f = self.filt
            scores = bandwidth.gcv_residuals(ts, xs, n, step, begin, tuple(
                f.grid_window(k) for k in range(f.n_grid)), f.order, f.kernel)
            b = self._average.forget
            self._gcv = scores if self._gcv is None or self._gcv.shape != scores.shape \
                else b * self._gcv + scores
        self._stretches += 1
        keep = int(np.searchsorted(t, begin + self._update_ns, side='left')) - 2
        if keep > 0:
            self._chunks_t, self._chunks_x = [t[keep:]], [x[keep:]]
        warm = (self._stretches - 1) * self.filt.update_s + self.filt.stretch_s \
            >= self.filt.warmup_s - 1e-9
        target = np.full(self.n_channels, np.nan)
        if warm and self.filt.adapt:
            target = self._choose()
            first = self._knot_t.shape[0] == 0
            applies = u - self._shift_ns
            if first and self._shift_ns:
                self._add_knot(_ALWAYS, target, target)
            else:
                self._add_knot(applies, self.coordinates(np.array([applies]))[0], target)
            self._target = target
        _, _, _, var = self._average.mean()
        self._updates.append(BandwidthUpdate(
            u, u - self._shift_ns, self.names, self._windows(target),
            self._windows(self.coordinates(np.array([u - self._shift_ns]))[0]),
            np.sqrt(var)))

    def _windows(self, g: np.ndarray) -> np.ndarray:
        f = self.filt
        return np.where(np.isfinite(g), f.grid_window(0) * 2.0 ** (g / f.steps_per_octave),
                        np.nan)

    def _add_knot(self, t_ns: int, g: np.ndarray, target: np.ndarray) -> None:
        self._knot_t = np.append(self._knot_t, np.int64(t_ns))
        self._knot_g = np.vstack([self._knot_g, g[None, :]])
        self._knot_target = np.vstack([self._knot_target, target[None, :]])

    # --- the rule ------------------------------------------------------------------------

    def _choose(self) -> np.ndarray:
        f, avg = self.filt, self._average
        idx = np.arange(f.n_grid)
        windows = tuple(f.grid_window(int(k)) for k in idx)
        lags = tuple(f.grid_lag(int(k)) for k in idx)
        current = self._target.astype(int)
        if f.method == 'risk':
            R = bandwidth.risk(avg, windows, lags, f.order, self.deriv, f.kernel)
            idle = ~(np.ptp(np.where(np.isfinite(R), R, 0.0), axis=0) > 0)
            choice = current.copy()
            for k in np.unique(self._group):
                members = self._group == k
                score, margin = self._group_score(R, members & ~idle, windows, lags)
                if score is None:
                    continue
                low = float(np.min(score))
                best = int(np.argmax(score <= low + margin(f.tolerance)))   # the narrowest
                now = int(current[members][0])
                if not score[now] <= low + margin(f.hysteresis):
                    choice[members] = best
            choice = np.where(idle, current, choice)
        else:
            if f.method == 'gcv':
                ratio = bandwidth.asymptotic_ratio(f.order, f.kernel, 2) if self.deriv else 1.0
                G = self._gcv
                w = np.array(windows)[np.argmin(G, axis=0)] * ratio
                idle = ~(np.ptp(np.where(np.isfinite(G), G, 0.0), axis=0) > 0)
            else:
                fc = bandwidth.winter_cutoff(avg, WINTER_CUTOFFS_HZ)
                w = f.cutoff_product / fc
                idle = np.zeros(self.n_channels, bool)
            proposal = np.array([f.grid_index(float(v)) for v in w])
            for k in np.unique(self._group[self._group >= 0]):
                members = (self._group == k) & ~idle
                if members.any():
                    proposal[self._group == k] = round(float(np.mean(proposal[members])))
            choice = np.where(idle | (np.abs(proposal - current) <= 1), current, proposal)
        if idle.any() and not idle.all():
            # constant channels fit exactly with any window: share the most used one
            values, counts = np.unique(choice[~idle], return_counts=True)
            choice = np.where(idle, values[np.argmax(counts)], choice)
        return choice.astype(float)

    def _group_score(self, R: np.ndarray, members: np.ndarray, windows: tuple[float, ...],
                     lags: tuple[float, ...]) -> tuple[np.ndarray | None, Callable]:
        """Score (G,) of every window for one group, and the margin of a relative tolerance.

        A channel alone, or a group without sensitivities: the (summed) risk, margin
        ``fraction`` times the least. A group with sensitivities: the sum over outputs of
        the log of the risk of the output's combination of the group, margin
        ``log(1 + fraction)`` per output.
        """
        f = self.filt
        if not members.any():
            return None, lambda fraction: 0.0
        side = self._average.side() if f.group_rule == 'outputs' else None
        if side is None or members.sum() == 1:
            score = R[:, members].sum(axis=1)
            low = float(np.min(score))
            return score, lambda fraction: fraction * low
        combos = np.where(members[None, :], side, 0.0)
        size = np.abs(combos).max(axis=1)
        combos = combos[size > 1e-9 * size.max()]
        Rc = bandwidth.risk(self._average, windows, lags, f.order, self.deriv, f.kernel, combos)
        finite = np.isfinite(Rc).all(axis=1)
        live = np.ptp(np.where(np.isfinite(Rc), Rc, 0.0), axis=0) > 0
        if not live.any():
            return None, lambda fraction: 0.0
        with np.errstate(divide='ignore'):
            logs = np.log(np.where(finite[:, None], Rc[:, live], 1.0)).sum(axis=1)
        outputs = float(live.sum())
        return np.where(finite, logs, np.inf), lambda fraction: outputs * math.log1p(fraction)

    # --- output --------------------------------------------------------------------------

    def coordinates(self, t_eval_ns: np.ndarray) -> np.ndarray:
        """Grid coordinates (M, C) of every channel's window at the stamps ``t_eval_ns``."""
        t_eval_ns = np.asarray(t_eval_ns, dtype=np.int64)
        if self._pending and t_eval_ns.shape[0]:
            self.run_pending(before_ns=int(t_eval_ns.max()) + 1)
        k = np.searchsorted(self._knot_t, t_eval_ns, side='right') - 1
        start = self._start if self._carry is None else self._carry
        out = np.broadcast_to(start, (t_eval_ns.shape[0], self.n_channels)).copy()
        has = k >= 0
        if np.any(has):
            kk = k[has]
            g0, target = self._knot_g[kk], self._knot_target[kk]
            knot = self._knot_t[kk]
            since = np.where(knot == _ALWAYS, t_eval_ns[has], knot)  # no overflow
            dt = (t_eval_ns[has] - since).astype(float)
            step = self._rate * dt[:, None]
            gap = target - g0
            out[has] = np.where(np.abs(gap) <= step, target, g0 + np.sign(gap) * step)
        return out

    def windows_at(self, t_eval_ns: np.ndarray) -> np.ndarray:
        """Windows (M, C) in s of every channel at the stamps ``t_eval_ns``."""
        return self._windows(self.coordinates(t_eval_ns))

    @property
    def knot_stamps(self) -> np.ndarray:
        """Stamps from which the retained updates apply (int64, increasing)."""
        self.run_pending()
        return self._knot_t

    def target_windows(self, knot: int) -> np.ndarray:
        """Target windows (C,) in s of retained update ``knot`` (NaN for ``knot < 0``)."""
        self.run_pending()
        if knot >= self._knot_t.shape[0]:
            return np.full(self.n_channels, np.nan)
        if knot < 0:        # before the first update: the warm-up, or carried over a reset
            return (self._windows(self._target) if self._carry is not None
                    else np.full(self.n_channels, np.nan))
        return self._windows(self._knot_target[knot])

    def trim(self, t_min_ns: int) -> None:
        """Forget knots that no stamp ``>= t_min_ns - retain_ns`` uses, and old update records.

        ``retain_ns`` (default 0) keeps the windows of stamps already estimated answerable by
        :meth:`windows_at` while their rows wait downstream (the pipeline sets it to its
        buffer bound); it changes no estimate.
        """
        k = int(np.searchsorted(self._knot_t, t_min_ns - self.retain_ns, side='right')) - 1
        if k > 0:
            self._knot_t = self._knot_t[k:]
            self._knot_g = self._knot_g[k:]
            self._knot_target = self._knot_target[k:]
        if len(self._updates) > 1000:
            del self._updates[:-1000]

    def reset(self) -> None:
        """Forget the samples (a clock jump); keep the spectra, targets and current windows."""
        self.run_pending()
        if self._newest_ns is not None and (self._knot_t.shape[0] or self._carry is not None):
            self._carry = self.coordinates(np.array([self._newest_ns]))[0]
        self._knot_t = self._knot_t[:0]
        self._knot_g = self._knot_g[:0]
        self._knot_target = self._knot_target[:0]
        self._clear_history()
        self._next_ns = None
        self._newest_ns = None

    def pop_updates(self) -> list[BandwidthUpdate]:
        """The update records since the last call."""
        self.run_pending()
        out, self._updates = self._updates, []
        return out


@dataclass(frozen=True)
class ChannelBandwidth:
    """The window of one channel at one stamp, and what the estimator knows about it.

    Attributes
    ----------
    name : channel name (``q1``..``q8``, ``handle_fy``, ``handle_fz``, ``seat_fz``, ...).
    stamp_ns : the stamp it describes.
    window_s : window in use at ``stamp_ns``, in s.
    target_s : window it is moving to (NaN during the warm-up or with ``adapt=False``).
    cutoff_hz : -3 dB frequency of the centred value response of ``window_s``.
    noise_std : estimated noise standard deviation in the channel's unit (NaN before the
        first stretch).
    settled : False during the warm-up (the start window is in use).
    """

    name: str
    stamp_ns: int
    window_s: float
    target_s: float
    cutoff_hz: float
    noise_std: float
    settled: bool


def snapshot(tracker: BandwidthTracker, stamp_ns: int) -> list[ChannelBandwidth]:
    """Every channel's :class:`ChannelBandwidth` of ``tracker`` at ``stamp_ns``."""
    f = tracker.filt
    window = tracker.windows_at(np.array([stamp_ns]))[0]
    k = int(np.searchsorted(tracker.knot_stamps, stamp_ns, side='right')) - 1
    target = tracker.target_windows(k)
    avg = tracker.average
    noise = np.sqrt(avg.mean()[3]) if avg.weight else np.full(tracker.n_channels, np.nan)
    return [ChannelBandwidth(n, int(stamp_ns), float(w), float(t), f.cutoff_product / float(w),
                             float(s), tracker.settled)
            for n, w, t, s in zip(tracker.names, window, target, noise, strict=True)]


def fit_adaptive(t_ns: np.ndarray, x: np.ndarray, segment_start_ns: np.ndarray,
                 t_eval_ns: np.ndarray, coords: np.ndarray, filt: AdaptiveFilter,
                 floor_ns: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x, xd, xdd) at ``t_eval_ns`` with per-stamp, per-channel grid coordinates ``coords``.

    Each (stamp, channel) blends the fits of the two grid windows around its coordinate;
    the fits of one grid window are done once for every channel that uses it
    (:func:`~ergorow_ros.estimation.localpoly.fit_windows`). NaN where a used fit is.
    """
    m, c = t_eval_ns.shape[0], x.shape[1]
    if m == 0:
        z = np.zeros((0, c))
        return z, z.copy(), z.copy()
    lo = np.floor(coords)
    frac = coords - lo
    lo = np.where(frac > 1.0 - _SNAP, lo + 1, lo).astype(int)
    frac = np.where((frac < _SNAP) | (frac > 1.0 - _SNAP), 0.0, frac)
    if filt.kernel == 'uniform' and not frac.any() and np.all(lo == lo[:1]):
        # every channel sits on one grid window at every stamp: one fit per window used
        out = np.empty((3, m, c))
        for g in np.unique(lo[0]):
            cols = np.flatnonzero(lo[0] == g)
            fits = fit_windows(t_ns, x[:, cols], segment_start_ns, t_eval_ns,
                               filt.grid_filter(int(g)), floor_ns)
            for d in range(3):
                out[d][:, cols] = fits[d]
        return out[0], out[1], out[2]
    out = np.zeros((3, m, c))
    hi = np.where(frac > 0, lo + 1, lo)
    if filt.kernel != 'uniform':
        return _fit_blend(t_ns, x, segment_start_ns, t_eval_ns, lo, hi, frac, filt, floor_ns)
    for g in np.unique(np.concatenate([lo.ravel(), hi.ravel()])):
        w = np.where(lo == g, 1.0 - frac, 0.0) + np.where((hi == g) & (frac > 0), frac, 0.0)
        used = w > 0
        rows = np.flatnonzero(used.any(axis=1))
        if rows.size == 0:
            continue
        cols = np.flatnonzero(used[rows].any(axis=0))
        fits = fit_windows(t_ns, x[:, cols], segment_start_ns, t_eval_ns[rows],
                           filt.grid_filter(int(g)), floor_ns)
        ix = np.ix_(rows, cols)
        wg, sel = w[ix], used[ix]
        for d in range(3):
            out[d][ix] += np.where(sel, wg * fits[d], 0.0)
    return out[0], out[1], out[2]


def _fit_blend(t_ns: np.ndarray, x: np.ndarray, segment_start_ns: np.ndarray,
               t_eval_ns: np.ndarray, lo: np.ndarray, hi: np.ndarray, frac: np.ndarray,
               filt: AdaptiveFilter, floor_ns: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Weighted kernels: every (stamp, grid window) needed, fitted in one call, then blended."""
    m, c = lo.shape
    grids = np.concatenate([lo, hi], axis=1)                       # (M, 2C)
    keys = np.unique(grids)
    # problems: the distinct (stamp, grid index) pairs
    present = np.zeros((m, keys.shape[0]), bool)
    pos = np.searchsorted(keys, grids)
    present[np.repeat(np.arange(m), 2 * c), pos.ravel()] = True
    row, col = np.nonzero(present)
    grid_window_ns, grid_lag_ns = filt.grid_ns
    window_ns, lag_ns = grid_window_ns[keys[col]], grid_lag_ns[keys[col]]
    fits = fit_windows_each(t_ns, x, segment_start_ns, t_eval_ns[row], window_ns, lag_ns,
                            filt.order, filt.kernel, floor_ns)
    table = np.full((m, keys.shape[0]), -1)
    table[row, col] = np.arange(row.shape[0])
    r = np.arange(m)[:, None]
    at_lo = table[r, np.searchsorted(keys, lo)]                     # (M, C) problem index
    at_hi = table[r, np.searchsorted(keys, hi)]
    ch = np.arange(c)[None, :]
    out = []
    for d in range(3):
        low = fits[d][at_lo, ch]
        high = np.where(frac > 0, fits[d][at_hi, ch], 0.0)
        out.append(np.where(frac > 0, (1.0 - frac) * low + frac * high, low))
    return out[0], out[1], out[2]


def start_windows_from(windows: Mapping[str, float]) -> tuple[tuple[str, float], ...]:
    """A ``start_windows`` value from a mapping of channel name to window (s)."""
    return tuple(sorted((str(k), float(v)) for k, v in windows.items()))
