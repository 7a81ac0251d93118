"""Stroke analytics on the pipeline's results: events, per-stroke summaries, lumbar alerts.

Feeds :class:`ergorow_ros.analytics.StrokeDetector` with the handle displacement y7 and its
velocity computed from the filtered q and qd, and :class:`ergorow_ros.analytics.LoadAlert`
with the Newton-Euler lumbar moment. When a stroke completes, its summary is computed from
the buffered results (bounded to ``history_s``). Used unchanged by the node and offline.

:func:`stroke_summaries` is the one builder of per-stroke summaries (the node's ``strokes``
topic, ``ergorow process``, the report's ``summary.csv``), and :func:`load_channels` names
their load channels, one naming everywhere:

* the paper torques T1..T8 under their ``joint_torques`` names, ``ankle_x`` ..
  ``elbow_z`` (:data:`~ergorow_ros.model.dynamics.TORQUE_NAMES`);
* when the results hold them, the Newton-Euler x-moments ``ne_<joint>_x`` for the joints of
  :data:`~ergorow_ros.model.newton_euler.NE_JOINTS` (``ne_ankle_x`` .. ``ne_elbow_left_x``),
  and the two arms summed, ``ne_shoulder_x`` and ``ne_elbow_x``, which compare with T5, T7.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
import itertools

import numpy as np

from ergorow_ros.analytics import (
    AlertEvent,
    Channels,
    LoadAlert,
    LoadAlertConfig,
    PartialStroke,
    Stroke,
    StrokeConfig,
    StrokeDetector,
    StrokeEvent,
    StrokeSummary,
    summarise,
)
from ergorow_ros.errors import ParameterError
from ergorow_ros.model.dynamics import TORQUE_NAMES
from ergorow_ros.model.kinematics import hand_position
from ergorow_ros.model.newton_euler import NE_JOINTS
from ergorow_ros.model.params import SegmentParams
from ergorow_ros.stream.results import Results

LUMBAR = NE_JOINTS.index('lumbar')
_DIRECTIONAL_STEP = 1e-6
BOTH_ARMS: dict[str, tuple[str, str]] = {'shoulder': ('shoulder_right', 'shoulder_left'),
                                         'elbow': ('elbow_right', 'elbow_left')}
"""Joints whose moments are also summed over the two arms, and the two joints summed."""


def handle_motion(results: Results, p: SegmentParams) -> tuple[np.ndarray, np.ndarray]:
    """Handle displacement y7 (m) and velocity (m/s) from the filtered q and qd.

    The velocity is the directional derivative of the forward kinematics along qd,
    J_hand(q) qd, by a central difference of step 1e-6 (exact to ~1e-10 m/s).
    """
    h = _DIRECTIONAL_STEP
    q, step = results.q, h * results.qd
    y7, ahead, behind = np.split(hand_position(np.concatenate([q, q + step, q - step]),
                                               p)[:, 1], 3)  # one evaluation of all three
    return y7, (ahead - behind) / (2 * h)


def load_channels(results: Results) -> Channels:
    """The load channels of the stroke summaries, named as in the module notes, (N, k)."""
    names, columns = list(TORQUE_NAMES), [results.torques]
    if results.moments.shape[1]:
        mx = results.moments[:, :, 0]
        names += [f'ne_{j}_x' for j in NE_JOINTS]
        columns.append(mx)
        for joint, (right, left) in BOTH_ARMS.items():
            names.append(f'ne_{joint}_x')
            r, k = NE_JOINTS.index(right), NE_JOINTS.index(left)
            columns.append(mx[:, r, None] + mx[:, k, None])
    return Channels(tuple(names), np.concatenate(columns, axis=1))


def stroke_summaries(results: Results, strokes: Sequence[Stroke],
                     params: SegmentParams) -> list[StrokeSummary]:
    """Per-stroke metrics of ``strokes`` (inside ``results``), with :func:`load_channels`."""
    y7, vy7 = handle_motion(results, params)
    return summarise(results.stamp_ns, strokes, y7, results.handle_fy, vy7,
                     loads=load_channels(results))


@dataclass
class StrokeReport:
    """What the tracker produced for one chunk of results."""

    events: list[StrokeEvent] = field(default_factory=list)
    summaries: list[StrokeSummary] = field(default_factory=list)
    partials: list[PartialStroke] = field(default_factory=list)
    alerts: list[AlertEvent] = field(default_factory=list)

    def extend(self, other: StrokeReport) -> None:
        """Append the contents of ``other``."""
        self.events += other.events
        self.summaries += other.summaries
        self.partials += other.partials
        self.alerts += other.alerts


def sessions(results: Results, last_epoch: int | None,
             last_ns: int | None) -> list[tuple[slice, bool]]:
    """Split ``results`` into runs of one clock epoch with increasing stamps.

    Returns ``(rows, restart)`` pairs: ``restart`` is True when the run does not continue
    the rows before it (the previous chunk's last row, ``last_epoch`` and ``last_ns``, for
    the first run): the epoch changed (:attr:`Results.epoch`, a clock jump) or the stamp
    did not increase (rows of another recording pushed without an epoch).

    >>> z = np.zeros((4, 8))
    >>> r = Results(np.array([5, 6, 1, 2]), z, z, z, z[:, 0], z[:, 0], z[:, 0], z,
    ...             epoch=np.array([0, 0, 1, 1]))
    >>> sessions(r, 0, 4)
    [(slice(0, 2, None), False), (slice(2, 4, None), True)]
    """
    n = len(results)
    if not n:
        return []
    epoch, t = results.row_epoch, results.stamp_ns
    prev_e = np.r_[epoch[0] if last_epoch is None else last_epoch, epoch[:-1]]
    prev_t = np.r_[t[0] - 1 if last_ns is None else last_ns, t[:-1]]
    starts = np.flatnonzero((epoch != prev_e) | (t <= prev_t)).tolist()
    edges = [0, *[k for k in starts if k], n]
    return [(slice(a, b), a in starts) for a, b in itertools.pairwise(edges)]


class StrokeTracker:
    """Online strokes and lumbar alerts from successive :class:`Results` chunks.

    Parameters
    ----------
    params : segment parameters (for the hand kinematics).
    strokes : segmentation settings.
    alert : lumbar-load alert settings (on |M_lumbar|, Newton-Euler).
    history_s : results kept for the summary of the stroke in progress.
    max_history : most entries kept in each of ``summaries``, ``events``, ``partials`` and
        ``alerts`` (the newest), or None to keep all (offline runs read them). Every
        :meth:`push` returns what it produced anyway; a live node needs no history, and
        keeping it costs about 5 kB per stroke.

    Notes
    -----
    Rows of a new clock epoch (a looped replay, a sensor clock reset: :attr:`Results.epoch`
    changes, or a stamp does not increase) restart the tracker: the stroke in progress is
    reported as partial (``end_of_data``), open alerts end, and the detector, its
    drive-length history and the buffer start over, so every pass of a looped replay gives
    the summaries of the first (stroke indices keep counting). ``restarts`` counts them.

    :meth:`push` never raises on its data: a step that fails (an exception inside the
    detector, the alert or the metrics) is counted in ``errors`` by exception type, with
    the text in ``last_error``, and the tracker restarts; the rows themselves are the
    caller's and stay valid (publish them regardless).
    """

    def __init__(self, params: SegmentParams, strokes: StrokeConfig | None = None,
                 alert: LoadAlertConfig | None = None, history_s: float = 20.0,
                 max_history: int | None = None) -> None:
        self.params = params
        self._alert = LoadAlert(alert or LoadAlertConfig())
        self._detector = StrokeDetector(strokes)
        self._history_ns = int(history_s * 1e9)
        if max_history is not None and (isinstance(max_history, bool) or max_history < 0):
            raise ParameterError('max_history', max_history, 'must be None or an integer >= 0')
        self._max_history = max_history
        self._buffer: list[Results] = []
        self._last: tuple[int, int] | None = None
        self.summaries: list[StrokeSummary] = []
        self.partials: list[PartialStroke] = []
        self.events: list[StrokeEvent] = []
        self.alerts: list[AlertEvent] = []
        self.restarts = 0
        self.errors: dict[str, int] = {}
        self.last_error = ''

    def _buffered(self) -> Results:
        """The results of the last ``history_s``, joined (only when a summary needs them)."""
        joined = Results.concatenate(self._buffer)
        if len(joined):
            keep = joined.stamp_ns >= joined.stamp_ns[-1] - self._history_ns
            joined = joined.take(keep)
        self._buffer = [joined]
        return joined

    def _forget(self) -> None:
        """Drop the chunks that lie wholly before the last ``history_s``."""
        buffer = self._buffer
        if len(buffer) > 1:
            oldest = int(buffer[-1].stamp_ns[-1]) - self._history_ns
            k = 0
            while k < len(buffer) - 1 and (not len(buffer[k])
                                           or buffer[k].stamp_ns[-1] < oldest):
                k += 1
            del buffer[:k]

    def _summaries(self, strokes: list, buffered: Results) -> list[StrokeSummary]:
        if len(buffered):
            first, last = buffered.stamp_ns[0], buffered.stamp_ns[-1]
            strokes = [s for s in strokes if first <= s.catch_ns and s.end_ns <= last]
        if not strokes:
            return []
        return stroke_summaries(buffered, strokes, self.params)

    def _record(self, update: object, alerts: list[AlertEvent],
                buffered: Results | None = None) -> StrokeReport:
        """Report and keep one step's outcome; the buffer is joined only for a summary."""
        strokes = list(update.strokes)
        summaries = []
        if strokes:
            summaries = self._summaries(strokes,
                                        self._buffered() if buffered is None else buffered)
        report = StrokeReport(events=list(update.events), partials=list(update.partials),
                              alerts=alerts, summaries=summaries)
        self._forget()
        for kept, new in ((self.events, report.events), (self.partials, report.partials),
                          (self.alerts, report.alerts), (self.summaries, report.summaries)):
            kept += new
            if self._max_history is not None and len(kept) > self._max_history:
                del kept[:len(kept) - self._max_history]
        return report

    def push(self, results: Results) -> StrokeReport:
        """Process one chunk of results (any length, stamp order within each epoch)."""
        report = StrokeReport()
        for rows, restart in sessions(results, *(self._last or (None, None))):
            if restart:
                report.extend(self._guarded(self._restart))
            part = results.take(rows)
            report.extend(self._guarded(self._step, part))
            self._last = (int(part.row_epoch[-1]), int(part.stamp_ns[-1]))
        return report

    def close(self) -> StrokeReport:
        """End of data: report the stroke in progress as partial, close open alerts."""
        return self._guarded(lambda: self._record(self._detector.close(),
                                                  list(self._alert.close())))

    def diagnostics(self) -> dict[str, int | str]:
        """Counters for a diagnostics status: restarts and failed steps by exception type."""
        out: dict[str, int | str] = {'stroke_restarts': self.restarts,
                                     'stroke_errors': sum(self.errors.values())}
        out.update({f'stroke_errors.{kind}': n for kind, n in self.errors.items()})
        out['stroke_last_error'] = self.last_error
        return out

    def _step(self, results: Results) -> StrokeReport:
        self._buffer.append(results)
        y7, vy7 = handle_motion(results, self.params)
        finite = np.isfinite(y7) & np.isfinite(vy7)
        update = self._detector.push(results.stamp_ns[finite], y7[finite], vy7[finite])
        alerts: list[AlertEvent] = []
        if results.moments.shape[1]:
            lumbar = results.moments[:, LUMBAR, :]
            ok = np.isfinite(lumbar).all(axis=1)
            alerts = list(self._alert.push(results.stamp_ns[ok], lumbar[ok]))
        return self._record(update, alerts)

    def _restart(self) -> StrokeReport:
        """A new epoch: close the old one's stroke and alerts, start the state over."""
        report = self._record(self._detector.close(forget=True), list(self._alert.close()),
                              Results.empty())
        self._buffer = []
        self.restarts += 1
        return report

    def _guarded(self, step: Callable[..., StrokeReport], *args: object) -> StrokeReport:
        """Run one step; if it raises, count the error and start the state over."""
        try:
            return step(*args)
        except Exception as err:
            kind = type(err).__name__
            self.errors[kind] = self.errors.get(kind, 0) + 1
            self.last_error = f'{kind}: {err}'
            self._buffer = []
            self._detector.close(forget=True)
            self._alert.close()
            return StrokeReport()
