"""Rerun adapter: log pipeline :class:`~ergorow_ros.stream.results.Results` for review.

One :class:`RerunLogger` owns one ``rr.RecordingStream`` (never the global one), i.e. one
recording of application ``ergorow``, and sends it to any mix of sinks (:mod:`.rerun_sinks`).
Data is indexed by the sensor stamps (timeline ``ros_time``, datetime64[ns], exact to the
nanosecond) and by the time since the first logged sample (timeline ``session``, a
duration); per-stroke entities also by the stroke index (timeline ``stroke``,
:mod:`.stroke_views`). The wall-clock ``log_time``/``log_tick``
timelines are disabled so that a recording depends on its data only. Entity paths are in
:mod:`.paths`; the layout is :func:`.blueprint.make_blueprint`.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
import logging
import math
from pathlib import Path
import time
from types import TracebackType
import uuid

import numpy as np
import pyarrow as pa
import rerun as rr
import rerun.blueprint as rrb

from ergorow_ros.analytics import StrokeSummary
from ergorow_ros.errors import ErgorowError, ParameterError, ShapeError
from ergorow_ros.model import scene
from ergorow_ros.model.params import SegmentParams
from ergorow_ros.stream.results import Results
from ergorow_ros.viz import paths
from ergorow_ros.viz.blueprint import make_blueprint
from ergorow_ros.viz.rerun_sinks import make_sinks
from ergorow_ros.viz.static import log_static_scene
from ergorow_ros.viz.stroke_views import StrokeViews

BANDWIDTH_PERIOD_NS = 100_000_000
"""Estimator windows are logged once per this much sensor time (ns): 10 values per s."""
PERIODIC_FLUSH_TIMEOUT_S = 0.05
"""Longest a periodic flush may block the caller (a file sink needs about 1 ms)."""

_log = logging.getLogger(__name__)


def _check_results(r: Results) -> np.ndarray:
    """Validate the arrays this logger reads; return the stamps as int64 ns."""
    stamp = np.asarray(r.stamp_ns)
    if stamp.ndim != 1:
        raise ShapeError('stamp_ns', '(N,)', stamp.shape)
    if not np.issubdtype(stamp.dtype, np.integer):
        raise ParameterError('stamp_ns', str(stamp.dtype), 'must hold integer nanoseconds')
    n = stamp.shape[0]
    for name in ('q', 'torques'):
        if np.shape(getattr(r, name)) != (n, 8):
            raise ShapeError(name, f'({n}, 8)', np.shape(getattr(r, name)))
    for name in paths.FORCE_NAMES:
        if np.shape(getattr(r, name)) != (n,):
            raise ShapeError(name, f'({n},)', np.shape(getattr(r, name)))
    joints = len(paths.MOMENT_JOINTS)
    if np.size(r.moments) and np.shape(r.moments) != (n, joints, 3):
        raise ShapeError('moments', f'({n}, {joints}, 3) or empty', np.shape(r.moments))
    return stamp.astype(np.int64)


def _strips(strips: np.ndarray) -> pa.Array:
    """``(S, P, 3)`` equal-length strips as a LineStrip3D arrow array, without a Python loop.

    Equal to what ``rr.LineStrips3D.columns(strips=...)`` builds from numpy, whose offsets
    come from a loop over the strips (80 % of the offline logging time at 96 000 strips).
    """
    s, p = strips.shape[:2]
    dtype = rr.components.LineStrip3DBatch([]).as_arrow_array().type
    points = pa.FixedSizeListArray.from_arrays(
        pa.array(strips.reshape(-1).astype(np.float32)), type=dtype.value_type)
    return pa.ListArray.from_arrays(pa.array(np.arange(0, s * p + 1, p, dtype=np.int32)),
                                    points, type=dtype)


def _times(stamp_ns: np.ndarray, origin_ns: int) -> list[rr.TimeColumn]:
    return [rr.TimeColumn(paths.ROS_TIME, timestamp=stamp_ns.astype('datetime64[ns]')),
            rr.TimeColumn(paths.SESSION,
                          duration=(stamp_ns - origin_ns).astype('timedelta64[ns]'))]


def event_kind(label: str) -> str:
    """The marker entity of an event label: 'catch', 'finish', or 'alert' for the rest."""
    word = label.split(maxsplit=1)[0] if label.strip() else ''
    return word if word in ('catch', 'finish') else 'alert'


class RerunLogger:
    """Log the rower, its forces, angles, torques and stroke events to Rerun.

    Parameters
    ----------
    rrd_path, spawn, connect_url, serve_port
        Sinks, any combination (at least one); see :func:`ergorow_ros.viz.rerun_sinks.make_sinks`.
        Servers bind 127.0.0.1 only.
    recording_id : str, optional
        Fixed recording id (reproducible files and tests); default a new UUID4 per run.
    blueprint : rerun.blueprint.Blueprint, optional
        Default layout sent with the recording; default :func:`make_blueprint` ``()``.
    live_hz : float
        Rate of :meth:`log_live`: the 3D rower is decimated to at most one pose per
        ``1 / live_hz`` of sensor time, and buffered rows are sent at most every
        ``1 / live_hz`` of wall time.
    force_scale_m_per_n : float
        Length of the force arrows, m per N (default 1 m per 1000 N).
    flush_period_s : float
        Minimum wall time between two flushes of the stream to its sinks (0: flush after
        every send), bounding what a crash loses.
    rrd_footer : bool
        End the .rrd with Rerun's chunk manifest (:func:`~.rerun_sinks.make_sinks`).

    Notes
    -----
    Call :meth:`log_static` once with the segment parameters before logging results;
    :meth:`log_strokes` with the stroke summaries as strokes complete (the per-stroke views);
    :meth:`close` (or the ``with`` block) flushes and disconnects. Not thread-safe: call it
    from one thread (or under one lock).

    """

    def __init__(self, *, rrd_path: str | Path | None = None, spawn: bool = False,
                 connect_url: str | None = None, serve_port: int | None = None,
                 recording_id: str | None = None, blueprint: rrb.Blueprint | None = None,
                 live_hz: float = 30.0, force_scale_m_per_n: float = 1e-3,
                 flush_period_s: float = 1.0, rrd_footer: bool = True) -> None:
        for name, value in (('live_hz', live_hz), ('force_scale_m_per_n', force_scale_m_per_n)):
            if not (math.isfinite(value) and value > 0):
                raise ParameterError(name, value, 'must be finite and positive')
        if not (math.isfinite(flush_period_s) and flush_period_s >= 0):
            raise ParameterError('flush_period_s', flush_period_s, 'must be finite and >= 0')
        sinks = make_sinks(rrd_path, spawn, connect_url, serve_port, rrd_footer)
        self.recording_id = str(uuid.uuid4()) if recording_id is None else recording_id
        self._rec = rr.RecordingStream(paths.APPLICATION_ID, recording_id=self.recording_id,
                                       send_properties=False)
        self._rec.set_log_time_enabled(False)
        self._rec.set_log_tick_enabled(False)
        self._rec.set_sinks(*sinks, default_blueprint=blueprint or make_blueprint())
        self._period_3d_ns = max(1, round(1e9 / live_hz))
        self._live_period_s = 1.0 / live_hz
        self._force_scale = float(force_scale_m_per_n)
        self._flush_period_s = float(flush_period_s)
        self._params: SegmentParams | None = None
        self._strokes: StrokeViews | None = None
        self._origin_ns: int | None = None
        self._last_bin: int | None = None
        self._last_window_bin: int | None = None
        self._pending: list[Results] = []
        self._last_send_s = -math.inf
        self._last_flush_s = time.monotonic()
        self._started = False
        self._flush_warned = False
        self._closed = False

    def log_static(self, params: SegmentParams) -> None:
        """Log what never changes (ergometer, styles, series names); keep ``params``.

        ``params`` also gives the geometry of every later pose (segment lengths, foot angle).
        """
        self._params = params
        log_static_scene(self._rec, params)

    def log_results(self, results: Results) -> None:
        """Log a whole batch (offline): every sample, 3D rower included, in columnar sends.

        Consecutive calls continue the session: its origin stays the first sample logged.
        """
        self._send(results, decimate=False)

    def log_live(self, results: Results) -> None:
        """Log a live chunk: buffered and sent at most ``live_hz`` times per second.

        The time series keep every sample; the 3D rower is decimated to ``live_hz`` in sensor
        time. Cheap enough to call for every 200 Hz sample.
        """
        if len(results):
            _check_results(results)
            self._pending.append(results)
        if time.monotonic() - self._last_send_s >= self._live_period_s:
            self._send_pending()

    def log_bandwidths(self, stamp_ns: np.ndarray, windows: Mapping[str, np.ndarray]) -> None:
        """Log the estimator's window per channel, s, at ``stamp_ns``.

        ``windows`` maps channel names to (N,) windows (:meth:`Pipeline.windows_at
        <ergorow_ros.stream.pipeline.Pipeline.windows_at>`; empty for a fixed filter: nothing
        is logged). One value per :data:`BANDWIDTH_PERIOD_NS` of sensor time goes out (the
        first of each bin, whatever the chunking): windows move by at most a fraction of an
        octave per second. Entities ``estimator/window_s/<channel>``.
        """
        self._check_open()
        stamp = np.asarray(stamp_ns, dtype=np.int64)
        if not windows or stamp.shape[0] == 0:
            return
        keep, self._last_window_bin = scene.pose_bins(stamp, BANDWIDTH_PERIOD_NS,
                                                      self._last_window_bin)
        if not keep.any():
            return
        if self._origin_ns is None:   # the session starts at the first row (as in _send)
            self._origin_ns = int(stamp[0])
        times = _times(stamp[keep], self._origin_ns)
        for name, values in windows.items():
            self._rec.send_columns(f'{paths.ESTIMATOR_WINDOWS}/{name}', times,
                                   rr.Scalars.columns(scalars=np.asarray(values)[keep]))

    def log_events(self, events: Iterable[tuple[int, str]]) -> None:
        """Log stroke events ``(stamp_ns, label)`` as text entries and as plot markers.

        Labels starting with ``catch`` or ``finish`` get their own marker, any other (the
        lumbar alerts) the alert marker (:data:`~ergorow_ros.viz.static.EVENT_STYLE`).
        """
        self._check_open()
        events = sorted((int(s), str(label)) for s, label in events)
        if not events:
            return
        stamp = np.array([s for s, _ in events], dtype=np.int64)
        origin = self._origin_ns if self._origin_ns is not None else int(stamp[0])
        self._rec.send_columns(paths.EVENT_LOG, _times(stamp, origin), rr.TextLog.columns(
            text=[label for _, label in events],
            level=['WARN' if event_kind(label) == 'alert' else 'INFO' for _, label in events]))
        kinds = np.array([event_kind(label) for _, label in events])
        for kind in dict.fromkeys(kinds):
            at = stamp[kinds == kind]
            self._rec.send_columns(f'{paths.EVENT_MARKERS}/{kind}', _times(at, origin),
                                   rr.Scalars.columns(scalars=np.zeros(len(at))))
        self._maybe_flush()

    def log_strokes(self, summaries: Iterable[StrokeSummary]) -> None:
        """Log completed strokes to the per-stroke views (:mod:`.stroke_views`).

        Call it with the summaries of :class:`~ergorow_ros.stream.stroke_tracker.StrokeTracker`
        (``report.summaries`` live, ``tracker.summaries`` offline), after the results that
        hold them were logged. Live, buffered rows are sent first.
        """
        self._check_open()
        summaries = list(summaries)
        if not summaries:
            return
        self._send_pending()
        if self._strokes is None or self._origin_ns is None:
            return
        self._strokes.log(self._rec, summaries, self._origin_ns)
        self._maybe_flush()

    def flush(self, timeout_s: float = 10.0) -> None:
        """Send buffered live rows and wait until every sink has received all data.

        Raises
        ------
        ErgorowError
            A sink did not take the data within ``timeout_s`` (e.g. no viewer listens at
            ``connect_url``); the data stays queued.

        """
        self._send_pending()
        self._last_flush_s = time.monotonic()
        try:
            self._rec.flush(timeout_sec=timeout_s)
        except RuntimeError as e:
            raise ErgorowError(f'Rerun flush did not complete within {timeout_s} s: {e}') from e

    def close(self) -> None:
        """Flush and disconnect every sink (stops a served gRPC server); safe to repeat.

        A sink that cannot take the data (viewer gone) is reported as a warning, not raised,
        so that closing never masks the caller's own exception.
        """
        if self._closed:
            return
        try:
            self.flush()
        except ErgorowError as e:
            _log.warning('%s', e)
        self._rec.disconnect()
        self._closed = True

    def __enter__(self) -> RerunLogger:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def _send_pending(self) -> None:
        self._last_send_s = time.monotonic()
        if self._pending:
            batch, self._pending = Results.concatenate(self._pending), []
            self._send(batch, decimate=True)

    def _check_open(self) -> None:
        if self._closed:
            raise ErgorowError('RerunLogger is closed')

    def _send(self, r: Results, decimate: bool) -> None:
        self._check_open()
        if self._params is None:
            raise ErgorowError('RerunLogger.log_static(params) must come before any results')
        stamp = _check_results(r)
        n = stamp.shape[0]
        if n == 0:
            return
        if not self._started:
            self._rec.send_recording_start_time_nanos(int(stamp[0]))
            self._origin_ns = int(stamp[0])
            self._strokes = StrokeViews(self._params, bounded=decimate)
            self._strokes.log_axes(self._rec, self._origin_ns, self._origin_ns)
            self._started = True
        self._send_series(r, _times(stamp, self._origin_ns))
        self._strokes.add(r)
        if decimate:
            keep, self._last_bin = scene.pose_bins(stamp, self._period_3d_ns, self._last_bin)
        else:
            keep = np.ones(n, dtype=bool)
        self._send_rower(r, keep, _times(stamp[keep], self._origin_ns))
        self._maybe_flush()

    def _send_series(self, r: Results, times: list[rr.TimeColumn]) -> None:
        send = self._rec.send_columns
        n = len(r)
        forces = np.stack([getattr(r, name) for name in paths.FORCE_NAMES], axis=-1)
        torques = np.asarray(r.torques, dtype=float)
        columns = [
            *((paths.q_path(g), np.degrees(r.q[:, list(k)])) for g, k in paths.Q_GROUPS.items()),
            (paths.ANATOMICAL_ANGLES, np.degrees(scene.anatomical_angles(r.q, self._params))),
            (paths.FORCES, forces),
            *((paths.torque_path(g), torques[:, list(k)]) for g, k in paths.TORQUE_GROUPS.items()),
        ]
        if np.size(r.moments):
            moments = np.asarray(r.moments, dtype=float).reshape(n, -1, 3)
            columns += [(paths.moment_path(axis, group), moments[:, list(rows), a])
                        for a, axis in enumerate('xyz')
                        for group, rows in paths.MOMENT_GROUPS.items()]
        for path, values in columns:
            send(path, times, rr.Scalars.columns(scalars=values))

    def _send_rower(self, r: Results, keep: np.ndarray, times: list[rr.TimeColumn]) -> None:
        m = int(np.count_nonzero(keep))
        if m == 0:
            return
        send = self._rec.send_columns
        points = scene.body_points(np.asarray(r.q)[keep], self._params)
        strips = _strips(scene.segment_strips(points).reshape(-1, 2, 3))
        send(paths.SEGMENTS, times, rr.LineStrips3D.columns(strips=strips).partition(
            np.full(m, len(scene.SEGMENT_NAMES))))
        send(paths.HANDLE, times, rr.Points3D.columns(positions=scene.handle_centre(points)))
        send(paths.SEAT, times, rr.Boxes3D.columns(centers=scene.seat_centre(points)))
        fy, fz, seat = (np.asarray(getattr(r, f))[keep] for f in paths.FORCE_NAMES)
        origins, vectors = scene.force_arrows(points, fy, fz, seat, self._force_scale)
        send(paths.FORCE_ARROWS, times, rr.Arrows3D.columns(
            origins=origins.reshape(-1, 3), vectors=vectors.reshape(-1, 3)).partition(
            np.full(m, len(scene.FORCE_ARROW_NAMES))))

    def _maybe_flush(self) -> None:
        """Flush when ``flush_period_s`` has passed; a slow sink costs a warning, not a stall."""
        now = time.monotonic()
        if now - self._last_flush_s < self._flush_period_s:
            return
        self._last_flush_s = now
        try:
            self._rec.flush(timeout_sec=PERIODIC_FLUSH_TIMEOUT_S)
        except RuntimeError as e:
            if not self._flush_warned:
                _log.warning('Rerun sink behind, logging continues: %s', e)
                self._flush_warned = True
