"""Per-stroke Rerun views: force curves, the stroke over the session's mean, trends.

Fed by :class:`~ergorow_ros.viz.RerunLogger` with every row it logs (handle travel, pull,
lumbar moment) and with the stroke summaries of
:class:`~ergorow_ros.stream.stroke_tracker.StrokeTracker` as strokes complete. Each completed
stroke is logged at its end (the next catch) on ``ros_time`` and ``session``, and at its
index on ``stroke``, so scrubbing the time cursor builds the session up stroke by stroke:

* ``strokes/force_curve``: handle force -F7y (N) against handle travel from the catch (m)
  over the drive, as a PM5 force curve: ``/all/<index>`` one faint curve per stroke, and
  ``/latest`` the last completed stroke, bright;
* ``strokes/cycle_force`` and ``strokes/cycle_lumbar``: the pull and the lumbar moment
  (Newton-Euler x-moment, or the paper's T4 without Newton-Euler) of the last completed
  stroke (``/current``) over the mean (``/mean``) and mean +- 1 SD (``/sd``) of the strokes so
  far, on the paper's cycle axis (drive 0-40 %); at the session's end the mean is the
  session's mean, the same live and offline;
* ``strokes/trend/peak_force``, ``/work``, ``/lumbar``: peak pull (N), drive work (J) and
  peak lumbar moment magnitude (N m; the moment swings both ways within a stroke, so its
  signed peak can flip sign between strokes) per stroke, as time series.

The 2D plots are line strips with their own axes (:mod:`.plot2d`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import rerun as rr

from ergorow_ros.analytics import Stroke, StrokeSummary, phase_grid, phase_normalise
from ergorow_ros.model import hand_position
from ergorow_ros.model.newton_euler import NE_JOINTS
from ergorow_ros.model.params import SegmentParams
from ergorow_ros.stream.results import Results
from ergorow_ros.viz import paths
from ergorow_ros.viz.plot2d import Axis, PlotFrame

FORCE_FRAME = PlotFrame(Axis('handle travel from the catch [m]', 0.0, 1.6, 0.2, 100.0),
                        Axis('handle force [N]', 0.0, 1200.0, 200.0, 0.1))
CYCLE_FORCE_FRAME = PlotFrame(Axis('rowing cycle [%]: drive 0-40, recovery 40-100',
                                   0.0, 100.0, 20.0, 1.6),
                              Axis('handle force [N]', 0.0, 1200.0, 200.0, 0.1))
CYCLE_LUMBAR_FRAME = PlotFrame(Axis('rowing cycle [%]: drive 0-40, recovery 40-100',
                                    0.0, 100.0, 20.0, 1.6),
                               Axis('lumbar moment [N m]', -300.0, 300.0, 100.0, 0.2))
"""Default axes of the three plots; they grow (whole ticks) when the data leave them."""

DRIVE_PCT = 40.0
N_PHASE = 101
HISTORY_S = 60.0
"""Rows kept for the live path while no stroke completes, s of sensor time."""
TRIM_MARGIN_S = 1.0
"""Rows kept before the end of the last logged stroke (the next one's catch), s."""

AXIS_COLOR = (200, 200, 200, 255)
GRID_COLOR = (140, 140, 140, 90)
LABEL_COLOR = (215, 215, 215, 255)
PAST_COLOR = (90, 150, 230, 120)
CURRENT_COLOR = (255, 150, 30, 255)
MEAN_COLOR = (90, 170, 240, 255)
SD_COLOR = (90, 170, 240, 130)
TREND_COLORS = {'peak_force': (214, 39, 40), 'work': (44, 160, 44), 'lumbar': (148, 103, 189)}
LUMBAR = NE_JOINTS.index('lumbar')


def lumbar_signal(results: Results) -> tuple[np.ndarray, str]:
    """The lumbar moment of each row (N m) and its name: Newton-Euler M_x, else T4."""
    if results.moments.shape[1]:
        return np.asarray(results.moments)[:, LUMBAR, 0], 'ne_lumbar_x'
    return np.asarray(results.torques)[:, 3], 'thoracolumbar_x'


class StrokeViews:
    """The per-stroke entities of one recording (see the module docstring).

    Parameters
    ----------
    params : segment parameters (handle position from the filtered q).
    bounded : keep at most :data:`HISTORY_S` of rows (the live path); else every row until
        the strokes that use them are logged (offline, strokes come after all rows).
    """

    def __init__(self, params: SegmentParams, bounded: bool) -> None:
        self.params = params
        self.bounded = bounded
        self._stamp = np.zeros(0, dtype=np.int64)
        self._rows = np.zeros((0, 3))
        self._lumbar_name = ''
        self._cycles: list[np.ndarray] = []
        self.frames = {paths.FORCE_CURVES: FORCE_FRAME, paths.CYCLE_FORCE: CYCLE_FORCE_FRAME,
                       paths.CYCLE_LUMBAR: CYCLE_LUMBAR_FRAME}
        self._axes_logged = False

    def add(self, results: Results) -> None:
        """Keep handle travel y7 (m), pull -F7y (N) and lumbar moment (N m) of ``results``."""
        if not len(results):
            return
        y7 = hand_position(np.asarray(results.q), self.params)[:, 1]
        lumbar, self._lumbar_name = lumbar_signal(results)
        rows = np.stack([y7, -np.asarray(results.handle_fy, dtype=float), lumbar], axis=1)
        self._stamp = np.concatenate([self._stamp, np.asarray(results.stamp_ns, np.int64)])
        self._rows = np.concatenate([self._rows, rows])
        if self.bounded:
            self._trim(self._stamp[-1] - round(HISTORY_S * 1e9))

    def _trim(self, before_ns: int) -> None:
        keep = self._stamp >= before_ns
        self._stamp, self._rows = self._stamp[keep], self._rows[keep]

    def log_axes(self, rec: rr.RecordingStream, stamp_ns: int, origin_ns: int) -> None:
        """Log the three plots' axes once, at the first sample (so the views are not empty)."""
        if self._axes_logged:
            return
        self._axes_logged = True
        _set_times(rec, stamp_ns, origin_ns)
        for path, frame in self.frames.items():
            _log_frame(rec, path, frame)
        rec.reset_time()

    def log(self, rec: rr.RecordingStream, summaries: Sequence[StrokeSummary],
            origin_ns: int) -> None:
        """Log every stroke of ``summaries`` whose rows are kept (others are skipped)."""
        for s in sorted(summaries, key=lambda s: s.end_ns):
            if len(self._stamp) > 1 and self._stamp[0] <= s.catch_ns \
                    and s.end_ns <= self._stamp[-1]:
                _set_times(rec, s.end_ns, origin_ns, s.index)
                try:
                    self._log_stroke(rec, s)
                finally:
                    rec.reset_time()
        if summaries and len(self._stamp):  # the next stroke starts at the last end
            self._trim(max(s.end_ns for s in summaries) - round(TRIM_MARGIN_S * 1e9))

    def _log_stroke(self, rec: rr.RecordingStream, s: StrokeSummary) -> None:
        stamp, rows = self._stamp, self._rows
        drive = (stamp >= s.catch_ns) & (stamp <= s.finish_ns) & np.isfinite(rows).all(axis=1)
        if np.count_nonzero(drive) >= 2:
            y7, pull = rows[drive, 0], rows[drive, 1]
            travel = y7[0] - y7
            frame = self._grow(rec, paths.FORCE_CURVES, travel, pull)
            curve = frame.to_canvas(travel, pull)
            rec.log(f'{paths.FORCE_CURVES}/all/{s.index:04d}', rr.LineStrips2D(
                [curve], colors=[PAST_COLOR], radii=rr.Radius.ui_points(1.0), draw_order=10.0))
            rec.log(f'{paths.FORCE_CURVES}/latest', rr.LineStrips2D(
                [curve], colors=[CURRENT_COLOR], radii=rr.Radius.ui_points(2.5),
                draw_order=30.0))
            _log_legend(rec, paths.FORCE_CURVES, frame, [
                (f'stroke {s.index}: peak {s.peak_force_n:.0f} N, {s.work_j:.0f} J',
                 CURRENT_COLOR), ('earlier strokes', PAST_COLOR)])
        stroke = Stroke(s.index, s.catch_ns, s.finish_ns, s.end_ns, 0.0, 0.0, s.end_ns)
        finite = np.isfinite(rows[:, 1:]).all(axis=1)
        if np.count_nonzero(finite) >= 2:
            self._log_cycle(rec, s, phase_normalise(stamp[finite], rows[finite, 1:], stroke,
                                                    N_PHASE))
        lumbar = abs(s.peak_loads.get(self._lumbar_name, float('nan')))
        for name, value in (('peak_force', s.peak_force_n), ('work', s.work_j),
                            ('lumbar', lumbar)):
            rec.log(f'{paths.TRENDS}/{name}', rr.Scalars(float(value)))

    def _log_cycle(self, rec: rr.RecordingStream, s: StrokeSummary, cycle: np.ndarray) -> None:
        """The stroke's pull and lumbar moment over the mean +- SD of the strokes so far."""
        self._cycles.append(cycle)
        curves = np.stack(self._cycles)
        mean, sd = curves.mean(axis=0), curves.std(axis=0)
        pct = phase_grid(N_PHASE)
        for k, path in enumerate((paths.CYCLE_FORCE, paths.CYCLE_LUMBAR)):
            lo, hi = mean[:, k] - sd[:, k], mean[:, k] + sd[:, k]
            frame = self._grow(rec, path, np.r_[pct, pct, pct], np.r_[cycle[:, k], lo, hi])
            rec.log(f'{path}/sd', rr.LineStrips2D(
                [frame.to_canvas(pct, hi), frame.to_canvas(pct, lo)], colors=[SD_COLOR],
                radii=rr.Radius.ui_points(0.8), draw_order=10.0))
            rec.log(f'{path}/mean', rr.LineStrips2D(
                [frame.to_canvas(pct, mean[:, k])], colors=[MEAN_COLOR],
                radii=rr.Radius.ui_points(1.8), draw_order=20.0))
            rec.log(f'{path}/current', rr.LineStrips2D(
                [frame.to_canvas(pct, cycle[:, k])], colors=[CURRENT_COLOR],
                radii=rr.Radius.ui_points(2.2), draw_order=30.0))
            _log_legend(rec, path, frame, [
                (f'stroke {s.index}', CURRENT_COLOR),
                (f'mean of {len(self._cycles)} strokes', MEAN_COLOR), ('mean ± 1 SD', SD_COLOR)])

    def _grow(self, rec: rr.RecordingStream, path: str, x: np.ndarray,
              y: np.ndarray) -> PlotFrame:
        """The plot's axes grown to cover the data, re-logged now if they grew."""
        frame = self.frames[path].covering(x, y)
        if frame != self.frames[path]:
            self.frames[path] = frame
            _log_frame(rec, path, frame)
        return frame


def _set_times(rec: rr.RecordingStream, stamp_ns: int, origin_ns: int,
               stroke: int | None = None) -> None:
    rec.set_time(paths.ROS_TIME, timestamp=np.datetime64(int(stamp_ns), 'ns'))
    rec.set_time(paths.SESSION, duration=np.timedelta64(int(stamp_ns - origin_ns), 'ns'))
    if stroke is not None:
        rec.set_time(paths.STROKE, sequence=int(stroke))


def _log_legend(rec: rr.RecordingStream, path: str, frame: PlotFrame,
                entries: list[tuple[str, tuple[int, ...]]]) -> None:
    """A legend in the plot's top right corner: one coloured text per curve."""
    x = frame.x.lo + 0.74 * (frame.x.hi - frame.x.lo)
    step = 0.075 * (frame.y.hi - frame.y.lo)
    ys = frame.y.hi - step * (0.8 + np.arange(len(entries)))
    rec.log(f'{path}/legend', rr.Points2D(
        frame.to_canvas(np.full(len(entries), x), ys), labels=[t for t, _ in entries],
        colors=[c for _, c in entries], radii=rr.Radius.ui_points(0.1), show_labels=True,
        draw_order=40.0))


def _log_frame(rec: rr.RecordingStream, path: str, frame: PlotFrame) -> None:
    """Log a plot's box, grid, tick labels and titles under ``<path>/axes`` (current time)."""
    extra = []
    if path != paths.FORCE_CURVES:  # the drive / recovery boundary of the cycle axis
        extra.append(frame.to_canvas([DRIVE_PCT, DRIVE_PCT], [frame.y.lo, frame.y.hi]))
    rec.log(f'{path}/axes/frame', rr.LineStrips2D(frame.frame() + extra, colors=[AXIS_COLOR],
                                                  radii=rr.Radius.ui_points(1.0)))
    rec.log(f'{path}/axes/grid', rr.LineStrips2D(frame.grid(), colors=[GRID_COLOR],
                                                 radii=rr.Radius.ui_points(0.6)))
    pos, text = frame.tick_labels()
    rec.log(f'{path}/axes/labels', rr.Points2D(pos, labels=text, colors=[LABEL_COLOR],
                                               radii=rr.Radius.ui_points(0.1),
                                               show_labels=True))
