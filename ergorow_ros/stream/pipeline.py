"""The stream pipeline: inputs -> q -> fixed-lag estimation -> inverse dynamics -> Results.

One object serves the live node, bag replay and offline processing, so they cannot disagree.
It takes plain arrays (no ROS types):

1. joint states (generalised coordinates or anatomical angles plus the handle) are checked
   and turned into q (:mod:`ergorow_ros.stream.inputs`, paper section 3.1);
2. q, the handle force and the seat force go through one local-polynomial filter with one
   lag and are evaluated at the kinematic stamps (:mod:`ergorow_ros.stream.sync`);
3. the paper torques T1..T8 (equation 5) and, when enabled, the Newton-Euler joint moments
   are computed in batch for the rows that became ready.

Every output row carries the stamp of the kinematic sample it describes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

from ergorow_ros.errors import ParameterError, ShapeError
from ergorow_ros.estimation.adaptive import (
    AdaptiveFilter,
    BandwidthTracker,
    BandwidthUpdate,
    ChannelBandwidth,
    snapshot,
)
from ergorow_ros.estimation.config import GapPolicy, LocalPolyFilter
from ergorow_ros.estimation.streaming import StreamEstimator
from ergorow_ros.model.dynamics import (
    A_INV,
    Representation,
    check_representation,
    inertia_matrix,
    paper_torques,
)
from ergorow_ros.model.kinematics import hand_position
from ergorow_ros.model.newton_euler import JointLoads, joint_loads, stretcher_residual
from ergorow_ros.model.params import SegmentParams, paper_params
from ergorow_ros.stream import plausibility as plaus
from ergorow_ros.stream.clock import CUTOVER, ClockJumps, Push, Reject
from ergorow_ros.stream.inputs import (
    InputConfig,
    InputRejection,
    handle_force_to_topic,
    to_generalized,
)
from ergorow_ros.stream.layouts import SWITCH, Accept, LayoutCache, LayoutGate, layout_key
from ergorow_ros.stream.plausibility import PlausibilityLimits
from ergorow_ros.stream.results import Results
from ergorow_ros.stream.sync import (
    SYNC_STREAMS,
    SyncConfig,
    Synchroniser,
    SyncOutput,
    arrivals_of,
)
from ergorow_ros.topics import FRAME_ID

OPTIONAL_STREAMS = ('stretcher',)
"""Input streams that may be absent: never having delivered is not a problem."""
STREAMS = (*SYNC_STREAMS, *OPTIONAL_STREAMS)
"""Keys of every input stream, as in :meth:`Pipeline.diagnostics` and ``Pipeline.rejected``."""


class Formulation(StrEnum):
    """Torque formulations the pipeline can compute."""

    PAPER = 'paper'
    NEWTON_EULER = 'newton_euler'


class WrenchRejection(StrEnum):
    """Reason codes for wrench samples rejected before the estimator."""

    FRAME = 'wrong_frame'
    ZERO_STAMP = 'zero_stamp'


@dataclass(frozen=True)
class PipelineConfig:
    """Everything the pipeline needs besides the segment parameters.

    Attributes
    ----------
    filt : the one local-polynomial filter of kinematics and forces (window, order, lag);
        default a 0.20 s cubic with a 60 ms lag (selection in docs/benchmarks.md). An
        :class:`~ergorow_ros.estimation.adaptive.AdaptiveFilter` instead chooses a window
        per channel from the data (:meth:`adaptive`, :meth:`adaptive_offline`).
    gap_factor : a pause longer than this many nominal periods resets a stream.
    stall_timeout_s : a force stream none of whose samples arrived for this long (s of
        arrival time) has stopped: rows waiting for it go out without it (stalled).
    max_buffer_s : bound of every buffer, in s of stamp time; rows waiting this long for a
        force go out without it.
    inputs : name map, handle height and swivel closure of the joint-state inputs.
    representation : :class:`~ergorow_ros.model.dynamics.Representation`, 3D or the sagittal
        2D (paper section 2, q6 = q8 = 0); its value ('3d', '2d') is accepted too.
    formulations : which torques to compute, :class:`Formulation` members or their values
        ('paper' always; 'newton_euler' optional).
    frame_id : the frame wrench messages must be expressed in.
    clock_jump_s : a sample older than the newest stamp of its stream by more than this,
        or newer than every stream by more than this, is a candidate clock jump (a looped
        replay, a sensor clock reset) or a stamp outlier (:mod:`.clock`).
    confirm_samples : samples that confirm a clock jump or a joint-state layout switch
        (:mod:`.clock`, :mod:`.layouts`); fewer are outliers, rejected alone (>= 2).
    plausibility : :class:`~ergorow_ros.stream.plausibility.PlausibilityLimits` of the
        inputs and the result rows, or None to check nothing.
    """

    filt: LocalPolyFilter | AdaptiveFilter = field(
        default_factory=lambda: LocalPolyFilter(0.20, 3, 0.06))
    gap_factor: float = 3.0
    stall_timeout_s: float = 2.0
    max_buffer_s: float = 10.0
    inputs: InputConfig = field(default_factory=InputConfig)
    representation: Representation = Representation.THREE_D
    formulations: tuple[Formulation, ...] = (Formulation.PAPER, Formulation.NEWTON_EULER)
    frame_id: str = FRAME_ID
    clock_jump_s: float = 2.0
    confirm_samples: int = 3
    plausibility: PlausibilityLimits | None = field(default_factory=PlausibilityLimits)

    def __post_init__(self) -> None:
        LayoutGate(self.confirm_samples)  # validates it
        object.__setattr__(self, 'representation', check_representation(self.representation))
        known = {f.value for f in Formulation}
        bad = [f for f in self.formulations if f not in known]
        if bad or Formulation.PAPER not in self.formulations:
            raise ParameterError('formulations', list(self.formulations),
                                 f"must include 'paper' and be among {sorted(known)}")
        object.__setattr__(self, 'formulations', tuple(map(Formulation, self.formulations)))

    @classmethod
    def offline(cls, **overrides: object) -> PipelineConfig:
        """The zero-lag setting for recorded data: a centred 0.15 s cubic (docs/benchmarks.md).

        Offline nothing waits for the lag, so the centred window (the estimator's most
        accurate placement) is used; live, the default 60 ms lag applies.
        """
        return cls(**{'filt': LocalPolyFilter(0.15, 3, None), **overrides})

    @classmethod
    def adaptive(cls, **overrides: object) -> PipelineConfig:
        """Live adaptive setting: per-channel windows, 60 ms lag (docs/benchmarks.md)."""
        return cls(**{'filt': AdaptiveFilter(groups=(ARM_GROUP,)), **overrides})

    @classmethod
    def adaptive_offline(cls, **overrides: object) -> PipelineConfig:
        """Zero-phase adaptive setting for recorded data (:meth:`AdaptiveFilter.offline`).

        Its updates look 10 s ahead, so rows are released about 11 s after their stamp and
        the buffers hold 20 s.
        """
        return cls(**{'filt': AdaptiveFilter.offline(groups=(ARM_GROUP,)), 'max_buffer_s': 20.0,
                      **overrides})

    def sync_config(self) -> SyncConfig:
        """The synchroniser settings derived from this configuration."""
        gaps = GapPolicy(gap_factor=self.gap_factor)
        return SyncConfig(filt=self.filt, joint_gaps=gaps, handle_gaps=gaps, seat_gaps=gaps,
                          stall_timeout_s=self.stall_timeout_s, max_buffer_s=self.max_buffer_s)


ARM_GROUP = ('q5', 'q6', 'q7', 'q8')
"""Coordinates that share one adaptive window: the arm angles, reconstructed together from
one handle position (paper section 3.1), whose strongly correlated errors cancel in the
torques only with equal windows. The body chain q1..q4 is chosen per coordinate: grouping
it smooths q1 too much (docs/benchmarks.md, "Estimation accuracy")."""

STRETCHER_CHANNELS = ('stretcher_fx', 'stretcher_fy', 'stretcher_fz', 'stretcher_mx',
                      'stretcher_my', 'stretcher_mz')
"""Channel names of the optional stretcher wrench."""


def torque_sensitivity(q: np.ndarray, params: SegmentParams) -> np.ndarray:
    """(N, 8, 8) change of the paper torques T1..T8 per unit qdd: ``A^-1 I(q)`` (eq. 5)."""
    return A_INV @ inertia_matrix(q, params)


class Pipeline:
    """Push samples, pop :class:`~ergorow_ros.stream.results.Results`.

    Parameters
    ----------
    config : pipeline settings; default :class:`PipelineConfig`.
    params : segment parameters; default the paper's Tables 1 and 2.

    Examples
    --------
    >>> import numpy as np
    >>> pipe = Pipeline()
    >>> q = np.radians([118.2, 73.4, 75.8, 75.8, 30.0, 0.0, 30.0, 0.0])
    >>> q[1] = np.arcsin(0.435 / 0.4 * np.sin(q[0]))  # on the seat constraint (l1, l2)
    >>> names = [f'q{k}' for k in range(1, 9)]
    >>> for k in range(40):
    ...     t = 1_000_000_000 + k * 10_000_000
    ...     pipe.push_joint_state(t, names, q)
    ...     for j in range(5):
    ...         pipe.push_handle(t + j * 2_000_000, 'ergometer', [0.0, -500.0, 0.0])
    ...         pipe.push_seat(t + j * 2_000_000, 'ergometer', [0.0, 0.0, 400.0])
    >>> res = pipe.pop()
    >>> len(res) > 0, bool(np.allclose(res.q, q)), bool(np.allclose(res.handle_fy, -500.0))
    (True, True, True)
    """

    def __init__(self, config: PipelineConfig | None = None,
                 params: SegmentParams | None = None) -> None:
        self.config = config or PipelineConfig()
        self.params = params or paper_params()
        sync = self.config.sync_config()
        params = self.params
        self._sync = Synchroniser(8, sync,
                                  joint_sensitivity=lambda q: torque_sensitivity(q, params))
        self._stretcher = StreamEstimator(sync.filt, 6, sync.seat_gaps, sync.max_buffer_s,
                                          names=STRETCHER_CHANNELS, deriv=0)
        self._layouts = LayoutCache(self.config.inputs.name_map)
        self._gate = LayoutGate(self.config.confirm_samples)
        self.rejected: dict[str, dict[str, int]] = {stream: {} for stream in STREAMS}
        self._clock = ClockJumps(self.config.clock_jump_s, self.config.confirm_samples,
                                 min(self.config.stall_timeout_s, self.config.clock_jump_s / 2),
                                 sync.max_buffer_count)
        self._arrival_base: int | None = None
        self.clock_jumps = 0
        self.epoch = 0
        """Clock epochs completed: ``Results.epoch`` of the rows that come next."""
        self.layout_switches = 0
        self.flagged_rows = 0
        self.flagged: dict[str, int] = {}
        """Result rows flagged implausible, per reason (:mod:`.plausibility`)."""
        self._stashed: list[Results] = []
        limits = self.config.plausibility
        self._rates = {} if limits is None else {
            'joint_states': plaus.joint_rate_screen(limits),
            **{s: plaus.force_rate_screen(limits) for s in ('handle', 'seat', 'stretcher')}}
        self._push = {'joint_states': self._push_joint, 'handle': self._push_handle,
                      'seat': self._push_seat, 'stretcher': self._push_stretcher}
        self._residual_sq = {'elbow': 0.0, 'hip': 0.0}
        self._residual_n = {'elbow': 0, 'hip': 0}
        self._last_row_ns: int | None = None
        retain_ns = round((sync.max_buffer_s + self._sync.lag_s) * 1e9)
        for tracker in (*self._sync.trackers.values(), self._stretcher.tracker):
            if tracker is not None:   # rows wait up to the buffer bound: keep their windows
                tracker.retain_ns = retain_ns

    @property
    def lag_s(self) -> float:
        """Output lag in s: results for stamp t are ready once inputs reach t + lag_s."""
        return self._sync.lag_s

    def _rms(self, key: str) -> float:
        n = self._residual_n[key]
        return float(np.sqrt(self._residual_sq[key] / n)) if n else float('nan')

    @property
    def elbow_residual_rms(self) -> float:
        """RMS of measured minus implied elbow angle (rad) over every accepted sample."""
        return self._rms('elbow')

    @property
    def hip_residual_rms(self) -> float:
        """RMS of the measured seat-constraint residual (m) over every accepted sample."""
        return self._rms('hip')

    def reset(self) -> None:
        """Forget every buffer and the stamp order (held samples included); keep counters."""
        self._sync.reset()
        self._stretcher.reset()
        self._clock.reset()
        self._gate.reset()
        for screen in self._rates.values():
            screen.reset()

    def _route(self, stream: str, t: np.ndarray, x: np.ndarray) -> None:
        """Pass ``(t, x)`` of one stream through the clock screening (:mod:`.clock`)."""
        self._apply(self._clock.push(stream, t, x))

    def _apply(self, actions: list) -> None:
        for action in actions:
            if action is CUTOVER:
                self._cutover()
            elif isinstance(action, Reject):
                self._reject(action.stream, action.reason.value, action.count)
            elif isinstance(action, Push):
                self._push[action.stream](action.t, action.x)

    def _cutover(self) -> None:
        """End of a clock epoch: finish its rows (kept for the next pop), then reset."""
        self._stashed.append(self._results(self._sync.flush(), at_end=True))
        self._stretcher.reset()
        for screen in self._rates.values():
            screen.reset()
        self.epoch += 1
        self.clock_jumps += 1

    def _rate_screen(self, stream: str, t: np.ndarray, x: np.ndarray,
                     channels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The samples of ``stream`` that pass its rate screen (:mod:`.plausibility`)."""
        screen = self._rates.get(stream)
        if screen is None:
            return t, x
        keep, counts = screen.screen(t, channels)
        for reason, count in counts.items():
            self._reject(stream, reason, count)
        return t[keep], x[keep]

    def _with_arrival(self, x: np.ndarray, t: np.ndarray, arrival: object) -> np.ndarray:
        """``x`` with the samples' arrival times appended as a last column.

        The column holds ns after the first arrival the pipeline saw (exact in float64 for
        104 days), so the arrivals travel with their samples through the clock and layout
        screening; NaN means "use the stamp" (``arrival`` None).
        """
        if arrival is None:
            column = np.full(t.shape[0], np.nan)
        else:
            a = np.asarray(arrival, dtype=np.int64)
            a = np.full(t.shape[0], int(a), dtype=np.int64) if a.ndim == 0 else a
            if a.shape != t.shape:
                raise ShapeError('arrival_ns', f'{t.shape} like the stamps', a.shape)
            if self._arrival_base is None and a.shape[0]:
                self._arrival_base = int(a[0])
            column = (a - (self._arrival_base or 0)).astype(float)
        return np.concatenate([x, column[:, None]], axis=1)

    def _arrivals(self, t: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """Split the arrival column of :meth:`_with_arrival` off: ``(x, arrival_ns)``."""
        column = x[:, -1]
        known = column == column  # not NaN
        if not known.any():
            return x[:, :-1], None
        base = self._arrival_base or 0
        if known.all():
            return x[:, :-1], column.astype(np.int64) + base
        return x[:, :-1], np.where(known, np.where(known, column, 0.0).astype(np.int64) + base,
                                   t)

    def _push_joint(self, t: np.ndarray, x: np.ndarray) -> None:
        """Joint samples ``x``: q, the elbow and hip residuals, the rate channels, arrival."""
        if self._rates:
            t, x = self._rate_screen('joint_states', t, x, x[:, 10:-1])
        x, arrival = self._arrivals(t, x)
        q = x[:, :8]
        for key, values in (('elbow', x[:, 8]), ('hip', x[:, 9])):
            finite = values[np.isfinite(values)]
            self._residual_sq[key] += float(np.sum(finite**2))
            self._residual_n[key] += int(finite.size)
        self._sync.push_joint(t, q, arrival)

    def _push_handle(self, t: np.ndarray, f: np.ndarray) -> None:
        t, f = self._rate_screen('handle', t, f, f[:, :3])
        f, arrival = self._arrivals(t, f)
        self._sync.push_handle(t, f[:, 1], f[:, 2], arrival)

    def _push_seat(self, t: np.ndarray, f: np.ndarray) -> None:
        t, f = self._rate_screen('seat', t, f, f[:, :3])
        f, arrival = self._arrivals(t, f)
        self._sync.push_seat(t, f[:, 2], arrival)

    def _push_stretcher(self, t: np.ndarray, w: np.ndarray) -> None:
        t, w = self._rate_screen('stretcher', t, w, w[:, :3])
        self._stretcher.push(t, w[:, :-1])

    @property
    def stream_diagnostics(self) -> dict:
        """Estimator and synchroniser counters per stream."""
        return self._sync.diagnostics

    def reject(self, stream: str, reason: str, count: int = 1) -> None:
        """Count ``count`` samples of ``stream`` refused before the pipeline for ``reason``.

        For checks made where the messages are decoded (a header stamp that is not a time,
        ``invalid_stamp``), so that they are counted as the pipeline's own rejections.
        """
        self._reject(stream, reason, count)

    def _reject(self, stream: str, reason: str, count: int = 1) -> None:
        if count:
            bucket = self.rejected[stream]
            bucket[reason] = bucket.get(reason, 0) + count

    def _reject_all(self, stream: str, counts: dict[str, int]) -> None:
        for reason, count in counts.items():
            self._reject(stream, reason, count)

    def push_joint_state(self, stamp_ns: int, names: Sequence[str],
                         position: Sequence[float], arrival_ns: int | None = None) -> None:
        """Push one joint-state sample (a JointState's header stamp, names and positions)."""
        self.push_joint_states(np.array([stamp_ns], dtype=np.int64), names,
                               np.asarray(position, dtype=float).reshape(1, -1), arrival_ns)

    def push_joint_states(self, stamp_ns: np.ndarray, names: Sequence[str],
                          position: np.ndarray, arrival_ns: np.ndarray | int | None = None
                          ) -> None:
        """Push a chunk of joint states sharing one name layout, shape ``(n, len(names))``.

        ``arrival_ns``, here and in every push: when the samples arrived, ns on a clock
        shared by the streams (the node's clock when it took them; a bag's log times), one
        value for the chunk or one per sample; None uses the stamps. Stalls are judged on
        it (:mod:`~ergorow_ros.stream.sync`).
        """
        position = np.asarray(position, dtype=float)
        n = len(np.atleast_1d(stamp_ns))
        layout = self._layouts.get(names)
        if position.ndim != 2 or position.shape != (n, len(names)):
            self._reject('joint_states', InputRejection.LENGTH.value, n)
            return
        if isinstance(layout, InputRejection):
            self._reject('joint_states', layout.value, n)
            return
        conv = to_generalized(stamp_ns, position, layout, self.config.inputs, self.params)
        self._reject_all('joint_states', conv.rejected)
        t = conv.stamp_ns
        columns = [conv.q, conv.elbow_residual[:, None], conv.hip_residual[:, None]]
        if self.config.plausibility is not None:
            hand = hand_position(conv.q, self.params)
            keep, counts = plaus.joint_ranges(conv.q, self.config.plausibility, self.params,
                                              hand)
            self._reject_all('joint_states', counts)
            columns.append(plaus.joint_rate_channels(conv.q, hand))
        if arrival_ns is not None and np.ndim(arrival_ns) == 1:
            arrival_ns = arrivals_of(t, stamp_ns, arrival_ns)
        x = self._with_arrival(np.concatenate(columns, axis=1), t, arrival_ns)
        if self.config.plausibility is not None:
            t, x = t[keep], x[keep]
        for action in self._gate.push(layout_key(layout), t, x):
            if action is SWITCH:
                self.layout_switches += 1
                self._sync.restart_joint()
                if 'joint_states' in self._rates:
                    self._rates['joint_states'].reset()
            elif isinstance(action, Accept):
                self._route('joint_states', action.t, action.x)
            else:
                self._reject('joint_states', action.reason.value, action.count)

    def _screen_wrench(self, stream: str, stamp_ns: np.ndarray, frames: Sequence[str] | str,
                       force: np.ndarray, width: int = 3, arrival_ns: object = None
                       ) -> tuple[np.ndarray, np.ndarray]:
        """Samples in the configured frame with a stamp, their arrivals in a last column.

        ``force`` has ``width`` columns (:meth:`_with_arrival`).
        """
        stamp_ns = np.atleast_1d(np.asarray(stamp_ns, dtype=np.int64))
        force = np.asarray(force, dtype=float)
        if force.size != len(stamp_ns) * width:
            raise ShapeError(f'{stream} force', f'({len(stamp_ns)}, {width})', force.shape)
        force = self._with_arrival(force.reshape(len(stamp_ns), width), stamp_ns, arrival_ns)
        frame_id = self.config.frame_id
        if isinstance(frames, str):
            good_frame = np.full(stamp_ns.shape, frames == frame_id)
        else:
            good_frame = np.fromiter((f == frame_id for f in frames), bool, len(frames))
            if good_frame.shape != stamp_ns.shape:
                raise ShapeError(f'{stream} frame_id', str(stamp_ns.shape), good_frame.shape)
        self._reject(stream, WrenchRejection.FRAME.value, int((~good_frame).sum()))
        nonzero = stamp_ns > 0
        self._reject(stream, WrenchRejection.ZERO_STAMP.value,
                     int((good_frame & ~nonzero).sum()))
        keep = good_frame & nonzero
        stamp_ns, force = stamp_ns[keep], force[keep]
        if self.config.plausibility is not None:
            keep, counts = plaus.force_ranges(stream, force[:, :width],
                                              self.config.plausibility, self.params)
            self._reject_all(stream, counts)
            stamp_ns, force = stamp_ns[keep], force[keep]
        return stamp_ns, force

    def push_handle(self, stamp_ns: int | np.ndarray, frame_id: Sequence[str] | str,
                    force: np.ndarray, arrival_ns: np.ndarray | int | None = None) -> None:
        """Push handle wrench force(s) (x, y, z) in N: one sample or a chunk ``(n, 3)``.

        Converted once here to the topic convention, the rower's force on the handle
        (``config.inputs.handle_force_sense``, design brief section 1).
        """
        t, f = self._screen_wrench('handle', stamp_ns, frame_id, force, arrival_ns=arrival_ns)
        f[:, :3] = handle_force_to_topic(f[:, :3], self.config.inputs.handle_force_sense)
        self._route('handle', t, f)

    def push_seat(self, stamp_ns: int | np.ndarray, frame_id: Sequence[str] | str,
                  force: np.ndarray, arrival_ns: np.ndarray | int | None = None) -> None:
        """Push seat wrench force(s) (x, y, z) in N: one sample or a chunk ``(n, 3)``."""
        self._route('seat', *self._screen_wrench('seat', stamp_ns, frame_id, force,
                                                 arrival_ns=arrival_ns))

    def push_stretcher(self, stamp_ns: int | np.ndarray, frame_id: Sequence[str] | str,
                       force: np.ndarray, torque: np.ndarray,
                       arrival_ns: np.ndarray | int | None = None) -> None:
        """Push the optional stretcher wrench, one sample or a chunk ``(n, 3)`` each.

        ``force`` is the force of the stretcher ON the feet (N), ``torque`` its moment about
        the ankle (N m), both in frame ``ergometer``.

        When present, results carry the residual measured minus predicted (the Newton-Euler
        ankle load, :func:`ergorow_ros.model.newton_euler.stretcher_residual`), the stretcher
        filtered like every other force and evaluated at the kinematic stamps.
        """
        n = len(np.atleast_1d(stamp_ns))
        force, torque = np.asarray(force, dtype=float), np.asarray(torque, dtype=float)
        for name, value in (('stretcher force', force), ('stretcher torque', torque)):
            if value.size != 3 * n:
                raise ShapeError(name, f'({n}, 3)', value.shape)
        wrench = np.concatenate([force.reshape(n, 3), torque.reshape(n, 3)], 1)
        self._route('stretcher', *self._screen_wrench('stretcher', stamp_ns, frame_id, wrench,
                                                      width=6, arrival_ns=arrival_ns))

    def _stretcher_residual(self, out: SyncOutput, loads: object, at_end: bool) -> np.ndarray:
        if self._stretcher.newest_ns is None or loads is None:
            return np.zeros((len(out), 0))
        measured = self._stretcher.estimate_at(out.stamp_ns)[0]
        final = self._stretcher.complete_until_ns if at_end else self._stretcher.ready_until_ns
        measured[out.stamp_ns > final] = np.nan
        res = stretcher_residual(loads, measured[:, :3], measured[:, 3:])
        self._stretcher.trim(int(out.stamp_ns[-1]))
        return np.concatenate([res.force, res.moment], axis=1)

    def run_pending_updates(self, most: int | None = None) -> None:
        """Compute the adaptive windows' triggered updates now, when the caller has time.

        An update otherwise runs when the first row that uses it is estimated, a lag after
        the data that triggered it; a live node computes one after publishing each step's
        rows (``most=1``, the oldest first), so the updates of its streams, due together
        once a second, hold up neither these rows nor, all at once, the next step's. The
        results are the same either way
        (:meth:`~ergorow_ros.estimation.adaptive.BandwidthTracker.run_pending`).
        """
        done = 0
        while most is None or done < most:
            tracker = self._oldest_pending()
            if tracker is None:
                return
            tracker.run_pending(most=1)
            done += 1

    @property
    def next_update_ns(self) -> int | None:
        """Lattice stamp of the oldest window update not computed yet (None: none)."""
        tracker = self._oldest_pending()
        return None if tracker is None else tracker.next_pending_ns

    def _oldest_pending(self) -> BandwidthTracker | None:
        """The tracker whose oldest pending update is the oldest of all (None: none)."""
        waiting = [t for t in self._trackers().values() if t.next_pending_ns is not None]
        return min(waiting, key=lambda t: t.next_pending_ns, default=None)

    def _trackers(self) -> dict:
        out = dict(self._sync.trackers)
        if self._stretcher.tracker is not None and self._stretcher.newest_ns is not None:
            out['stretcher'] = self._stretcher.tracker
        return out

    @property
    def adaptive(self) -> bool:
        """True when the estimator chooses its windows (an AdaptiveFilter)."""
        return isinstance(self.config.filt, AdaptiveFilter)

    def bandwidths(self, stamp_ns: int | None = None) -> dict[str, ChannelBandwidth]:
        """Per channel, the window in use at ``stamp_ns`` and its target, noise and state.

        ``stamp_ns`` defaults to the newest row returned so far. Empty for a fixed filter
        (its one window is ``config.filt``) and before the first row.
        """
        stamp = self._last_row_ns if stamp_ns is None else int(stamp_ns)
        if stamp is None:
            return {}
        return {b.name: b for tracker in self._trackers().values()
                for b in snapshot(tracker, stamp)}

    def windows_at(self, stamp_ns: np.ndarray) -> dict[str, np.ndarray]:
        """Window (s) of every channel at each of ``stamp_ns`` (adaptive filters; else {})."""
        stamps = np.asarray(stamp_ns, dtype=np.int64)
        out = {}
        for tracker in self._trackers().values():
            w = tracker.windows_at(stamps)
            out.update({name: w[:, k] for k, name in enumerate(tracker.names)})
        return out

    def pop_bandwidth_updates(self) -> dict[str, list[BandwidthUpdate]]:
        """Per stream, the window updates since the last call (adaptive filters; else {})."""
        return {stream: tracker.pop_updates() for stream, tracker in self._trackers().items()}

    def _model(self, out: SyncOutput) -> tuple[np.ndarray, JointLoads | None]:
        """The paper torques and (with Newton-Euler) the joint loads of the rows ``out``."""
        p = self.params
        args = (out.q, out.qd, out.qdd, out.seat_fz, out.handle_fy, out.handle_fz, p)
        torques = paper_torques(*args, representation=self.config.representation)
        loads = (joint_loads(*args) if Formulation.NEWTON_EULER in self.config.formulations
                 else None)
        return torques, loads

    def _model_key(self) -> tuple:
        return (self.params, self.config.representation, self.config.formulations)

    def _results(self, out: SyncOutput, at_end: bool = False,
                 model: tuple[np.ndarray, JointLoads | None] | None = None) -> Results:
        """Results of the synchronised rows ``out`` (``model``: their :meth:`_model`)."""
        if not len(out):
            return Results.empty()
        self._last_row_ns = int(out.stamp_ns[-1])
        p = self.params
        torques, loads = self._model(out) if model is None else model
        moments = np.zeros((len(out), 0, 3)) if loads is None else loads.moments
        res = Results(stamp_ns=out.stamp_ns, q=out.q, qd=out.qd, qdd=out.qdd,
                      seat_fz=out.seat_fz, handle_fy=out.handle_fy, handle_fz=out.handle_fz,
                      torques=torques, moments=moments, flags=out.flags,
                      stretcher_residual=self._stretcher_residual(out, loads, at_end),
                      epoch=np.full(len(out), self.epoch, dtype=np.int64),
                      quality=np.zeros(len(out), dtype=np.uint16))
        if self.config.plausibility is None:
            return res
        res, counts = plaus.check_rows(res, self.config.plausibility, p)
        self.flagged_rows += int(np.count_nonzero(res.quality))
        for reason, count in counts.items():
            self.flagged[reason] = self.flagged.get(reason, 0) + count
        return res

    def _with_stashed(self, res: Results) -> Results:
        if self._stashed:
            res, self._stashed = Results.concatenate([*self._stashed, res]), []
        return res

    def pop(self) -> Results:
        """Results for every kinematic sample that became ready, in stamp order per epoch.

        After a clock jump the rows of the old epoch come first, then those of the new one
        (``Results.epoch`` tells them apart; the stamps start over).
        """
        return self._with_stashed(self._results(self._sync.pop_ready()))

    def flush(self) -> Results:
        """End of stream: results for everything estimable from the data present.

        Held samples are resolved first: a pending clock jump completes, candidates and an
        unconfirmed layout switch that the data never confirmed are rejected.
        """
        for action in self._gate.finish():
            self._reject('joint_states', action.reason.value, action.count)
        self._apply(self._clock.finish())
        return self._with_stashed(self._results(self._sync.flush(), at_end=True))

    def diagnostics(self) -> dict[str, dict[str, float | int]]:
        """Flat counters per stream: input rejections plus estimator counters."""
        def merged(stream: str, values: dict) -> dict:
            for reason, count in self.rejected[stream].items():
                key = f'rejected.{reason}'
                values[key] = int(values.get(key, 0)) + count
            values['rejected'] = int(values['rejected']) + sum(self.rejected[stream].values())
            return values

        out = {stream: merged(stream, diag.as_dict())
               for stream, diag in self._sync.diagnostics.items()}
        js = out['joint_states']
        js['elbow_residual_rms_rad'] = self.elbow_residual_rms
        js['hip_residual_rms_m'] = self.hip_residual_rms
        js['clock_jumps'] = self.clock_jumps
        js['layout_switches'] = self.layout_switches
        js['held_samples'] = self._clock.held
        js['flagged_rows'] = self.flagged_rows
        js.update({f'flagged.{reason}': n for reason, n in self.flagged.items()})
        waiting, waited_s, _ = self._sync.waiting()
        js['waiting_rows'] = waiting
        js['waited_s'] = round(waited_s, 6)
        for stream, reasons in self._sync.stall_reasons.items():
            out[stream].update({f'stalled.{reason}': n for reason, n in reasons.items()})
        if self._stretcher.newest_ns is not None or self.rejected['stretcher']:
            out['stretcher'] = merged('stretcher', self._stretcher.diagnostics.as_dict())
        return out


def pop_all(pipelines: Sequence[Pipeline]) -> list[Results]:
    """:meth:`Pipeline.pop` of several pipelines (the ergometers of one process).

    The pipelines that share segment parameters, representation and formulations have their
    rows' torques and joint loads computed in one call of each model: the kernels work row by
    row, so the results are those of one call per pipeline, bit for bit, for a fraction of
    the per-call cost.
    """
    outs = [pipe._sync.pop_ready() for pipe in pipelines]
    models: list[tuple[np.ndarray, JointLoads | None] | None] = [None] * len(outs)
    groups: list[tuple[tuple, list[int]]] = []
    for k, (pipe, out) in enumerate(zip(pipelines, outs, strict=True)):
        if not len(out):
            continue
        key = pipe._model_key()
        for known, members in groups:
            if known == key:
                members.append(k)
                break
        else:
            groups.append((key, [k]))
    for _, members in groups:
        if len(members) == 1:
            continue
        joined = SyncOutput.concatenate([outs[k] for k in members], 8)
        torques, loads = pipelines[members[0]]._model(joined)
        lo = 0
        for k in members:
            hi = lo + len(outs[k])
            models[k] = (torques[lo:hi], None if loads is None else JointLoads(
                loads.moments[lo:hi], loads.forces[lo:hi], loads.points[lo:hi],
                loads.relative_omega[lo:hi]))
            lo = hi
    return [pipe._with_stashed(pipe._results(out, model=model))
            for pipe, out, model in zip(pipelines, outs, models, strict=True)]
