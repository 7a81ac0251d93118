"""Multi-rate synchronisation of joint states, handle wrench and seat wrench by header stamp.

Every output row describes one accepted kinematic sample stamped ``t``: its filtered
q, qd, qdd and the handle and seat forces fitted with the same window, order and lag and
evaluated at ``t`` (Bisseling & Hof: same filter, same delay). A row is emitted once

* the joint stream has reached ``t + lag_s`` (its estimate is final), and
* each force stream has reached ``t + lag_s`` (the force data covering ``t`` is there), or
  has stalled: it has truly stopped, or the row waited as long as the buffer allows. Then
  the row carries NaN for that stream and its ``*_STALLED`` flag.

**Stalls are judged on the arrival clock.** Every push carries the time its samples
arrived (``arrival_ns``: the node's clock when it took them, a bag's log times offline; by
default the sample stamps, so that a stream fed in stamp order stalls as it would live). A
force stream has stopped at an *instant* (the arrival of a joint-state chunk) when none of
its samples arrived in the ``stall_timeout_s`` before it. Data that arrives late, in a
burst, or held up by the scheduler never makes a stall as long as it keeps arriving: rows
wait for it. A row is released without a force stream's data

* at the first instant, at or after the row became final, at which the stream had stopped
  (reason ``no_arrival``), or
* at the arrival of the joint sample that puts it ``max_buffer_s`` (stamp time) behind the
  newest final row, or beyond ``max_buffer_count`` pending rows (reason ``buffer_bound``),

whichever comes first, unless the data covering it arrived before. These instants are
functions of the arrival times alone, so the outputs do not depend on how the pushes are
chunked or when :meth:`Synchroniser.pop_ready` is called: replaying a recording with its
log times as arrivals gives the rows the node emitted (``test/test_node.py``). Only the
count bound, a safety net, is evaluated when popping.

A force window that is not inside one gap-free segment (a gap, a reset, the start or the
end of the stream) gives NaN with the ``*_MISSING`` flag. Rows whose kinematic window is not
inside one segment are not emitted (``unestimated`` in the joint counters). Within a stream,
an older stamp is rejected as ``backwards_stamp``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from enum import IntFlag

import numpy as np
from numpy.typing import ArrayLike

from ergorow_ros.errors import ParameterError, ShapeError
from ergorow_ros.estimation.adaptive import AdaptiveFilter, BandwidthTracker
from ergorow_ros.estimation.config import GapPolicy, LocalPolyFilter
from ergorow_ros.estimation.diagnostics import StreamDiagnostics
from ergorow_ros.estimation.streaming import Estimates, OwnStampEstimator, StreamEstimator
from ergorow_ros.rows import KinematicRows


class SyncFlag(IntFlag):
    """Per-row flags of a synchronised output (bitwise OR)."""

    NONE = 0
    HANDLE_STALLED = 1
    SEAT_STALLED = 2
    HANDLE_MISSING = 4
    SEAT_MISSING = 8


SYNC_STREAMS = ('joint_states', 'handle', 'seat')
"""Stream keys of :attr:`Synchroniser.diagnostics` and :attr:`Synchroniser.buffered`."""

FORCE_CHANNELS = {'handle': ('handle_fy', 'handle_fz'), 'seat': ('seat_fz',)}
"""Channel names of the force streams (adaptive start windows, bandwidth reports)."""


@dataclass(frozen=True)
class SyncConfig:
    """Settings of the synchroniser.

    Parameters
    ----------
    filt : LocalPolyFilter or AdaptiveFilter
        The one filter of all three streams: fixed, or adaptive (one window per channel,
        one order, kernel and lag for all, :mod:`~ergorow_ros.estimation.adaptive`).
    joint_gaps, handle_gaps, seat_gaps : GapPolicy
        Gap rule per stream (nominal periods differ between streams).
    stall_timeout_s : float
        A force stream none of whose samples arrived for this long (s of arrival time) has
        stopped, ``> 0``: rows waiting for it go out without it. It must exceed the longest
        pause in the arrivals of a live stream (a burst held back, a descheduled sender).
    max_buffer_s, max_buffer_count : float, int
        Bounds of every buffer (samples per stream, rows waiting for forces); must exceed
        ``window_s + stall_timeout_s``.

    """

    filt: LocalPolyFilter | AdaptiveFilter = field(default_factory=LocalPolyFilter)
    joint_gaps: GapPolicy = field(default_factory=GapPolicy)
    handle_gaps: GapPolicy = field(default_factory=GapPolicy)
    seat_gaps: GapPolicy = field(default_factory=GapPolicy)
    stall_timeout_s: float = 0.5
    max_buffer_s: float = 10.0
    max_buffer_count: int = 100_000

    def __post_init__(self) -> None:
        stall = self.stall_timeout_s
        if isinstance(stall, bool) or not np.isfinite(stall) or stall <= 0:
            raise ParameterError('stall_timeout_s', stall, 'must be positive and finite (s)')
        if isinstance(self.filt, AdaptiveFilter):
            need = (self.filt.reach_ns + self.filt.readiness_lag_ns) * 1e-9 + stall
            what = 'the widest window, the readiness lag and stall_timeout_s'
        else:
            need = self.filt.window_s + stall
            what = 'window_s + stall_timeout_s'
        if not np.isfinite(self.max_buffer_s) or self.max_buffer_s <= need:
            raise ParameterError('max_buffer_s', self.max_buffer_s,
                                 f'must exceed {what} = {need}')


@dataclass(frozen=True)
class SyncOutput(KinematicRows):
    """Synchronised rows, time on axis 0.

    The fields of :class:`~ergorow_ros.rows.KinematicRows`: q, qd, qdd (n, C) are the
    filtered joint-state channels and their first and second time derivatives (units of the
    inputs per s, per s^2); the forces are NaN when flagged. Then:

    Attributes
    ----------
    flags : (n,) uint8 :class:`SyncFlag` bits.

    """

    flags: np.ndarray

    @classmethod
    def empty(cls, n_channels: int) -> SyncOutput:
        """Return an output with no rows."""
        zc = np.zeros((0, n_channels))
        z = np.zeros(0)
        return cls(np.zeros(0, dtype=np.int64), zc, zc, zc, z, z, z, np.zeros(0, np.uint8))


NEVER = np.iinfo(np.int64).max
"""Arrival time of what has not arrived."""

StallReasons = dict[str, int]


class _Arrivals:
    """Stamps and arrival times (ns) of the accepted samples of one stream, oldest first.

    Arrival times never decrease along a stream (each is clamped to the one before).
    """

    def __init__(self) -> None:
        self.t = np.zeros(0, dtype=np.int64)
        self.a = np.zeros(0, dtype=np.int64)

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def add(self, t: np.ndarray, arrival: np.ndarray) -> None:
        if not t.shape[0]:
            return
        if (self.a.shape[0] and arrival[0] < self.a[-1]) or \
                (arrival.shape[0] > 1 and (arrival[1:] < arrival[:-1]).any()):
            start = self.a[-1:] if self.a.shape[0] else arrival[:1]
            arrival = np.maximum.accumulate(np.concatenate([start, arrival]))[1:]
        self.t = np.concatenate([self.t, t])
        self.a = np.concatenate([self.a, arrival])

    def first_at_or_after(self, stamps: np.ndarray) -> np.ndarray:
        """Arrival of the first sample stamped at or after each of ``stamps`` (or NEVER)."""
        n = self.t.shape[0]
        if not n:
            return np.full(stamps.shape, NEVER, dtype=np.int64)
        k = np.searchsorted(self.t, stamps, side='left')
        return np.where(k < n, self.a[np.minimum(k, n - 1)], NEVER)

    def latest_until(self, instants: np.ndarray, start: int) -> np.ndarray:
        """Latest arrival at or before each instant (``start`` when none)."""
        k = np.searchsorted(self.a, instants, side='right')
        if not self.a.shape[0]:
            return np.full(instants.shape, start, dtype=np.int64)
        return np.where(k > 0, self.a[np.maximum(k - 1, 0)], start)

    def trim(self, t_keep: int, a_keep: int) -> None:
        """Drop samples stamped before ``t_keep``, but keep the latest arrival by ``a_keep``."""
        by_stamp = int(np.searchsorted(self.t, t_keep, side='left'))
        by_arrival = int(np.searchsorted(self.a, a_keep, side='right')) - 1
        k = min(by_stamp, max(by_arrival, 0))
        if k:
            self.t, self.a = self.t[k:], self.a[k:]

    def clear(self) -> None:
        self.__init__()


def arrivals_of(accepted: np.ndarray, t: np.ndarray, arrival: ArrayLike | None) -> np.ndarray:
    """Arrival times of the ``accepted`` stamps of a chunk stamped ``t`` (None: the stamps).

    ``arrival`` is one time for the whole chunk or one per sample of ``t``; a stamp that
    occurs more than once takes the arrival of its first occurrence.
    """
    if arrival is None:
        return accepted.copy()
    arrival = np.asarray(arrival, dtype=np.int64)
    if arrival.ndim == 0:
        return np.full(accepted.shape, int(arrival), dtype=np.int64)
    t = np.atleast_1d(np.asarray(t, dtype=np.int64))
    if arrival.shape != t.shape:
        raise ShapeError('arrival_ns', f'{t.shape} like the stamps', arrival.shape)
    order = np.argsort(t, kind='stable')
    return arrival[order[np.searchsorted(t[order], accepted, side='left')]]


class Synchroniser:
    """Fixed-lag estimation and synchronisation of the three input streams.

    Parameters
    ----------
    n_joint : int
        Channel count ``C`` of the joint-state stream (8 generalised coordinates, or the
        anatomical inputs: the caller maps them to q before or after estimation).
    config : SyncConfig, optional
        Filter, gap rules, stall timeout and buffer bounds; default ``SyncConfig()``.
    joint_names : sequence of str, optional
        Names of the joint channels; default ``q1``..``qC``.
    joint_sensitivity : callable, optional
        Output sensitivities of the joint channels for grouped adaptive windows (the
        pipeline passes the torques' dependence on qdd).

    Every push takes an optional ``arrival_ns`` (module notes): a scalar for the whole
    chunk or one value per sample, ns on any clock shared by the three streams; None uses
    the stamps.

    Examples
    --------
    >>> sync = Synchroniser(1)
    >>> for k in range(40):  # 100 Hz joint, 1 kHz forces, 0.4 s
    ...     sync.push_joint(k * 10_000_000, [0.0])
    ...     for j in range(10):
    ...         t = k * 10_000_000 + j * 1_000_000
    ...         sync.push_handle(t, -500.0, 10.0)
    ...         sync.push_seat(t, 300.0)
    >>> out = sync.pop_ready()  # a constant force comes back to rounding (the BLAS decides)
    >>> int(out.stamp_ns[0]), round(float(out.handle_fy[0]), 9), len(out)
    (100000000, -500.0, 20)

    """

    def __init__(self, n_joint: int, config: SyncConfig | None = None,
                 joint_names: tuple[str, ...] | None = None,
                 joint_sensitivity: Callable[[np.ndarray], np.ndarray] | None = None) -> None:
        self.config = SyncConfig() if config is None else config
        c = self.config
        limits = (c.max_buffer_s, c.max_buffer_count)
        names = tuple(f'q{k + 1}' for k in range(n_joint)) if joint_names is None \
            else joint_names
        self._joint = OwnStampEstimator(c.filt, n_joint, c.joint_gaps, *limits, names, 2,
                                        joint_sensitivity)
        self._handle = StreamEstimator(c.filt, 2, c.handle_gaps, *limits,
                                       FORCE_CHANNELS['handle'], 0)
        self._seat = StreamEstimator(c.filt, 1, c.seat_gaps, *limits, FORCE_CHANNELS['seat'], 0)
        self._stall_ns = round(c.stall_timeout_s * 1e9)
        self._max_buffer_ns = round(c.max_buffer_s * 1e9)
        self._lag_ns = c.filt.readiness_lag_ns if isinstance(c.filt, AdaptiveFilter) \
            else c.filt.lag_ns
        """Rows wait for data this far beyond their stamp (an adaptive filter's readiness)."""
        self._window_lag_ns = c.filt.lag_ns
        """At the end of the data a window is complete this far beyond its stamp."""
        self._arrivals = {stream: _Arrivals() for stream in SYNC_STREAMS}
        self.stall_reasons: dict[str, StallReasons] = {
            stream: {'no_arrival': 0, 'buffer_bound': 0} for stream in SYNC_STREAMS[1:]}
        """Stalled rows per force stream and reason (module notes), cumulative."""
        self._clear()

    def _clear(self) -> None:
        self._pending = Estimates.empty(self.n_joint)
        self._due = np.zeros(0, dtype=np.int64)
        self._start_ns: int | None = None
        self._now_ns: int | None = None
        for arrivals in self._arrivals.values():
            arrivals.clear()

    @property
    def n_joint(self) -> int:
        """Channel count of the joint-state stream."""
        return self._joint.n_channels

    @property
    def lag_s(self) -> float:
        """Output lag in s: a row for ``t`` needs every stream to reach ``t + lag_s``."""
        return self._joint.lag_s

    @property
    def trackers(self) -> dict[str, BandwidthTracker]:
        """The adaptive windows per stream (keys of :data:`SYNC_STREAMS`); empty when fixed."""
        found = zip(SYNC_STREAMS, (self._joint.tracker, self._handle.tracker, self._seat.tracker),
                    strict=True)
        return {k: t for k, t in found if t is not None}

    @property
    def diagnostics(self) -> dict[str, StreamDiagnostics]:
        """Counters per stream, keyed by :data:`SYNC_STREAMS`."""
        return dict(zip(SYNC_STREAMS, (self._joint.diagnostics, self._handle.diagnostics,
                                  self._seat.diagnostics), strict=True))

    @property
    def buffered(self) -> dict[str, int]:
        """Buffered samples per stream (joint: samples, pending stamps and estimates)."""
        return dict(zip(SYNC_STREAMS, (len(self._joint) + len(self._pending), len(self._handle),
                                  len(self._seat)), strict=True))

    def waiting(self) -> tuple[int, float, tuple[str, ...]]:
        """Rows whose kinematics are final but that wait for forces.

        Returns (count, how long the oldest has waited in s of arrival time, the force
        streams it waits for).
        """
        n = len(self._pending)
        if not n or self._now_ns is None:
            return n, 0.0, ()
        t = self._pending.stamp_ns[:1] + self._lag_ns
        missing = tuple(s for s in SYNC_STREAMS[1:]
                        if self._arrivals[s].first_at_or_after(t)[0] == NEVER)
        return n, (self._now_ns - int(self._due[0])) * 1e-9, missing

    def _arrive(self, stream: str, accepted: np.ndarray, t: ArrayLike,
                arrival_ns: ArrayLike | None) -> None:
        arrival = arrivals_of(accepted, t, arrival_ns)
        self._arrivals[stream].add(accepted, arrival)
        if arrival.shape[0]:
            last = int(arrival[-1])
            self._now_ns = last if self._now_ns is None else max(self._now_ns, last)

    def push_joint(self, t_ns: ArrayLike, values: ArrayLike,
                   arrival_ns: ArrayLike | None = None) -> None:
        """Push one joint-state sample (stamp ns, ``(C,)``) or a chunk (``(n,)``, ``(n, C)``)."""
        accepted = self._joint.push(t_ns, values)
        self._arrive('joint_states', accepted, t_ns, arrival_ns)
        if self._start_ns is None and accepted.shape[0]:
            self._start_ns = int(self._arrivals['joint_states'].a[0])

    def push_handle(self, t_ns: ArrayLike, fy: ArrayLike, fz: ArrayLike,
                    arrival_ns: ArrayLike | None = None) -> None:
        """Push handle force F7y, F7z in N: scalars for one sample, ``(n,)`` for a chunk."""
        fy, fz = np.asarray(fy, float), np.asarray(fz, float)
        if fz.shape != fy.shape:
            raise ShapeError('fz', f'{fy.shape} like fy', fz.shape)
        accepted = self._handle.push(t_ns, np.stack([fy, fz], axis=-1))
        self._arrive('handle', accepted, t_ns, arrival_ns)

    def push_seat(self, t_ns: ArrayLike, fz: ArrayLike,
                  arrival_ns: ArrayLike | None = None) -> None:
        """Push the vertical seat force F_seat in N: scalar (one sample) or ``(n,)`` (chunk)."""
        accepted = self._seat.push(t_ns, np.asarray(fz, float)[..., None])
        self._arrive('seat', accepted, t_ns, arrival_ns)

    def _admit(self) -> None:
        """Move the newly final kinematic rows to the pending ones, with their due times."""
        ready = self._joint.pop_ready()
        if not len(ready):
            return
        due = self._arrivals['joint_states'].first_at_or_after(ready.stamp_ns + self._lag_ns)
        self._pending = Estimates.concatenate([self._pending, ready], self.n_joint)
        self._due = np.concatenate([self._due, due])

    def _releases(self) -> tuple[np.ndarray, dict[str, np.ndarray], np.ndarray]:
        """When each pending row goes out, when each force covered it, and by which bound.

        Returns ``(release, covered, bound)``: arrival instants (NEVER: not yet), per force
        stream the arrival of the data covering the row, and whether the buffer bound
        released it.
        """
        stamps = self._pending.stamp_ns + self._lag_ns
        joint = self._arrivals['joint_states']
        instants = np.unique(joint.a)
        start = self._start_ns if self._start_ns is not None else int(instants[0])
        covered, latest = {}, None
        for stream in SYNC_STREAMS[1:]:
            arrivals = self._arrivals[stream]
            cover = arrivals.first_at_or_after(stamps)
            stopped = instants[instants > arrivals.latest_until(instants, start)
                               + self._stall_ns]
            if stopped.shape[0]:
                k = np.searchsorted(stopped, self._due, side='left')
                stall = np.where(k < stopped.shape[0],
                                 stopped[np.minimum(k, stopped.shape[0] - 1)], NEVER)
                cover_or_stall = np.minimum(cover, stall)
            else:
                cover_or_stall = cover
            covered[stream] = cover
            latest = cover_or_stall if latest is None else np.maximum(latest, cover_or_stall)
        bound = joint.first_at_or_after(stamps + self._max_buffer_ns + 1)
        excess = len(self._pending) - self.config.max_buffer_count
        if excess > 0 and self._now_ns is not None:
            bound[:excess] = np.minimum(bound[:excess], self._now_ns)
        release = np.maximum(self._due, np.minimum(latest, bound))
        return release, covered, (bound <= latest) & (release < NEVER)

    def _emit(self, count: int, covered: dict[str, np.ndarray], release: np.ndarray | None,
              bound: np.ndarray | None) -> SyncOutput:
        """Emit the first ``count`` pending rows (``release`` None: the end of the stream)."""
        rows = self._pending.take(slice(0, count))
        self._pending = self._pending.take(slice(count, None))
        self._due = self._due[count:]
        forces, flags = {}, np.zeros(count, dtype=np.uint8)
        for stream, est, stalled_flag, missing_flag in (
                ('handle', self._handle, SyncFlag.HANDLE_STALLED, SyncFlag.HANDLE_MISSING),
                ('seat', self._seat, SyncFlag.SEAT_STALLED, SyncFlag.SEAT_MISSING)):
            value = est.estimate_at(rows.stamp_ns)[0]
            cover = covered[stream][:count]
            if release is None:                 # the end: what is not there is missing
                absent = cover == NEVER
                is_stalled = np.zeros(count, dtype=bool)
            else:
                absent = is_stalled = cover > release[:count]
                if is_stalled.any():
                    by_bound = is_stalled & bound[:count]
                    reasons = self.stall_reasons[stream]
                    reasons['buffer_bound'] += int(by_bound.sum())
                    reasons['no_arrival'] += int((is_stalled & ~by_bound).sum())
            value[absent] = np.nan
            is_missing = ~np.isfinite(value).all(axis=1) & ~is_stalled
            est.diagnostics.stalled_outputs += int(is_stalled.sum())
            est.diagnostics.missing_outputs += int(is_missing.sum())
            flags |= np.where(is_stalled, stalled_flag, 0).astype(np.uint8)
            flags |= np.where(is_missing, missing_flag, 0).astype(np.uint8)
            forces[stream] = value
        handle, seat = forces['handle'], forces['seat']
        return SyncOutput(rows.stamp_ns, rows.x, rows.xd, rows.xdd, seat[:, 0],
                          handle[:, 0], handle[:, 1], flags)

    def _trim(self) -> None:
        """Drop samples and arrival history no later row needs."""
        pending = self._pending.stamp_ns
        t_min = int(pending[0]) if pending.shape[0] else self._joint.next_stamp_ns
        self._handle.trim(t_min)
        self._seat.trim(t_min)
        if t_min is None:
            return
        joint = self._arrivals['joint_states']
        a_min = int(self._due[0]) if pending.shape[0] else (
            int(joint.a[-1]) if len(joint) else NEVER)
        for arrivals in self._arrivals.values():
            arrivals.trim(t_min + self._lag_ns, a_min)

    def pop_ready(self) -> SyncOutput:
        """Return the rows released since the last call, in stamp order (module notes).

        Call it once everything that arrived up to the newest arrival pushed is pushed (the
        node takes all it has received, then pops): a row is released at that instant.
        """
        self._admit()
        count = len(self._pending)
        out = SyncOutput.empty(self.n_joint)
        if count:
            release, covered, bound = self._releases()
            waiting = np.flatnonzero(release == NEVER)
            count = int(waiting[0]) if waiting.shape[0] else count
            if count:
                out = self._emit(count, covered, release, bound)
        self._trim()
        return out

    def flush(self) -> SyncOutput:
        """End of stream: emit every row whose kinematics are estimable, then reset.

        Force windows that the data present cannot fill give NaN with ``*_MISSING``; joint
        samples within ``lag_s`` of the end (or whose window spans a gap) get no row.
        """
        first = self.pop_ready()
        self._pending = Estimates.concatenate([self._pending, self._joint.flush()],
                                              self.n_joint)
        n = len(self._pending)
        self._due = np.full(n, NEVER, dtype=np.int64)
        stamps = self._pending.stamp_ns + self._window_lag_ns
        covered = {s: self._arrivals[s].first_at_or_after(stamps) for s in SYNC_STREAMS[1:]}
        rest = self._emit(n, covered, None, None)
        self.reset()
        return SyncOutput.concatenate([first, rest], self.n_joint)

    def restart_joint(self) -> None:
        """Restart the joint stream alone (a discontinuity, e.g. a new joint-state layout).

        Its final estimates stay pending for their forces, the rest count as unestimated;
        the force streams keep their samples.
        """
        self._pending = Estimates.concatenate([self._pending, self._joint.flush()],
                                              self.n_joint)

    def reset(self) -> None:
        """Forget every buffer and the stamp order of every stream; keep counters."""
        self._joint.reset()
        self._handle.reset()
        self._seat.reset()
        self._clear()
