"""Multi-rate synchronisation of joint states, handle wrench and seat wrench by header stamp.

Every output row describes one accepted kinematic sample stamped ``t``: its filtered
q, qd, qdd and the handle and seat forces fitted with the same window, order and lag and
evaluated at ``t`` (Bisseling & Hof: same filter, same delay). A row is emitted once

* the joint stream has reached ``t + lag_s`` (its estimate is final), and
* each force stream has reached ``t + lag_s``, or has stalled: the newest joint stamp is
  more than ``stall_timeout_s`` ahead of the newest force stamp (stamp time, so replay speed
  does not matter). Then the row carries NaN for that stream and its ``*_STALLED`` flag.

A force window that is not inside one gap-free segment (a gap, a reset, the start or the
end of the stream) gives NaN with the ``*_MISSING`` flag. Rows whose kinematic window is not
inside one segment are not emitted (``unestimated`` in the joint counters). Arrival order
across streams does not matter as long as no stream trails the joint stream by more than
``stall_timeout_s``; within a stream, an older stamp is rejected as ``backwards_stamp``.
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
        A force stream whose newest stamp trails the newest joint stamp by more than this
        (in s of stamp time) is stalled, ``> 0``. It must exceed the worst arrival latency
        of a force stream relative to the joint stream.
    max_buffer_s, max_buffer_count : float, int
        Bounds of every buffer (samples per stream, pending outputs); must exceed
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
        self._clear()

    def _clear(self) -> None:
        self._pending = Estimates.empty(self.n_joint)
        self._joint_first_ns: int | None = None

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

    def push_joint(self, t_ns: ArrayLike, values: ArrayLike) -> None:
        """Push one joint-state sample (stamp ns, ``(C,)``) or a chunk (``(n,)``, ``(n, C)``)."""
        accepted = self._joint.push(t_ns, values)
        if self._joint_first_ns is None and accepted.shape[0]:
            self._joint_first_ns = int(accepted[0])

    def push_handle(self, t_ns: ArrayLike, fy: ArrayLike, fz: ArrayLike) -> None:
        """Push handle force F7y, F7z in N: scalars for one sample, ``(n,)`` for a chunk."""
        fy, fz = np.asarray(fy, float), np.asarray(fz, float)
        if fz.shape != fy.shape:
            raise ShapeError('fz', f'{fy.shape} like fy', fz.shape)
        self._handle.push(t_ns, np.stack([fy, fz], axis=-1))

    def push_seat(self, t_ns: ArrayLike, fz: ArrayLike) -> None:
        """Push the vertical seat force F_seat in N: scalar (one sample) or ``(n,)`` (chunk)."""
        self._seat.push(t_ns, np.asarray(fz, float)[..., None])

    @staticmethod
    def _force_at(stream: StreamEstimator, stamps: np.ndarray, final: np.ndarray,
                  at_end: bool, stalled: SyncFlag,
                  missing: SyncFlag) -> tuple[np.ndarray, np.ndarray]:
        """Force values at ``stamps`` (NaN unless ``final``) and the flags of this stream.

        While streaming, rows that are not final were released by a stall; at the end of
        the stream they are missing, like final rows whose window is not inside a segment.
        """
        value = stream.estimate_at(stamps)[0]
        value[~final] = np.nan
        is_stalled = ~final & (not at_end)
        is_missing = ~np.isfinite(value).all(axis=1) & ~is_stalled
        stream.diagnostics.stalled_outputs += int(is_stalled.sum())
        stream.diagnostics.missing_outputs += int(is_missing.sum())
        flags = np.where(is_stalled, stalled, 0) | np.where(is_missing, missing, 0)
        return value, flags.astype(np.uint8)

    def _emit(self, count: int, finals: list[np.ndarray], at_end: bool) -> SyncOutput:
        """Emit the first ``count`` pending rows; ``finals`` marks final force estimates."""
        rows = self._pending.take(slice(0, count))
        self._pending = self._pending.take(slice(count, None))
        handle, hflags = self._force_at(self._handle, rows.stamp_ns, finals[0][:count], at_end,
                                        SyncFlag.HANDLE_STALLED, SyncFlag.HANDLE_MISSING)
        seat, sflags = self._force_at(self._seat, rows.stamp_ns, finals[1][:count], at_end,
                                      SyncFlag.SEAT_STALLED, SyncFlag.SEAT_MISSING)
        return SyncOutput(rows.stamp_ns, rows.x, rows.xd, rows.xdd, seat[:, 0],
                          handle[:, 0], handle[:, 1], hflags | sflags)

    def _finals(self, at_end: bool = False) -> list[np.ndarray]:
        """Per force stream: which pending rows have a final force estimate.

        At the end of the stream every estimate whose window is complete is final.
        """
        stamps = self._pending.stamp_ns
        streams = (self._handle, self._seat)
        until = [s.complete_until_ns if at_end else s.ready_until_ns for s in streams]
        return [stamps <= ready if ready is not None else np.zeros(stamps.shape[0], bool)
                for ready in until]

    def _stalled(self, stream: StreamEstimator) -> bool:
        """True when the newest joint stamp leads the stream's newest stamp by the timeout."""
        newest = stream.newest_ns if stream.newest_ns is not None else self._joint_first_ns
        joint_newest = self._joint.newest_ns
        return (newest is not None and joint_newest is not None
                and joint_newest - newest > self._stall_ns)

    def _trim(self) -> None:
        """Drop samples no later row needs, then enforce the buffer bounds."""
        pending = self._pending.stamp_ns
        t_min = int(pending[0]) if pending.shape[0] else self._joint.next_stamp_ns
        self._handle.trim(t_min)
        self._seat.trim(t_min)
        if pending.shape[0]:
            excess = max(pending.shape[0] - self.config.max_buffer_count,
                         int(np.searchsorted(pending, pending[-1] - self._max_buffer_ns)))
            if excess > 0:
                self._joint.diagnostics.dropped_overflow += excess
                self._pending = self._pending.take(slice(excess, None))

    def pop_ready(self) -> SyncOutput:
        """Return the rows that became ready since the last call, in stamp order."""
        self._pending = Estimates.concatenate([self._pending, self._joint.pop_ready()],
                                              self.n_joint)
        finals = self._finals()
        count = len(self._pending)
        for final, stream in zip(finals, (self._handle, self._seat), strict=True):
            if not self._stalled(stream):
                count = min(count, int(final.sum()))
        out = self._emit(count, finals, at_end=False) if count else SyncOutput.empty(self.n_joint)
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
        rest = self._emit(len(self._pending), self._finals(at_end=True), at_end=True)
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
