r"""Online stroke segmentation from the handle displacement y7: catches, finishes, partials.

The handle moves along y of the ``ergometer`` frame (positive towards the flywheel). The
drive pulls it towards the body (y7 decreases, v < 0), the recovery returns it. With the
speeds M = ``move_speed_mps`` (the handle is moving) and B = ``turn_speed_mps`` (it is
turning or at rest; B sits above the velocity noise):

* **catch** (the drive begins): the velocity's last downward crossing of -B before the
  drive is confirmed, at :math:`t_B`, extrapolated linearly to zero speed with the next
  crossing of -M at :math:`t_M`: :math:`t_c = t_B - (t_M - t_B) B / (M - B)`. That is the
  most forward point of a continuous stroke, and the end of any pause at the catch.
* **finish** (the drive ends, the recovery begins): the first upward crossing of -B after
  the last sample moving backward at M, extrapolated the same way from the crossing of -M
  before it: :math:`t_f = t_B + (t_B - t_M) B / (M - B)`. That is the most backward point
  of a continuous stroke, and the start of any pause at the finish (pauses belong to the
  recovery, as on a PM5).

Crossings are interpolated linearly between samples. Zero crossings themselves are not
used: at rest the velocity wanders around zero and its first or last crossing is set by the
noise; the band [-B, B] keeps the noise out and the extrapolation removes the bias B / a of
a level crossing (a = acceleration through the turn). Confirmation (hysteresis):

* a drive is confirmed when the handle is ``hysteresis_m`` below the running maximum since
  the previous phase **and** moves backward at M or faster;
* a drive ends when the handle is ``hysteresis_m`` above the running minimum **and** moves
  forward at M or faster (reversal), or when no sample has moved backward at M for
  ``finish_hold_s`` (the handle stopped).

A stroke (catch to next catch) is counted only if its drive lasts ``min_drive_s``, travels
``min_drive_length_m`` and ``min_drive_fraction`` of the median of the previous
``length_history`` drives, and its recovery lasts ``min_recovery_s`` (these act as
refractory periods: no phase boundary of a counted stroke follows another sooner).
Everything else is a :class:`PartialStroke` with a :class:`PartialReason`: short drive,
short recovery, a recovery without movement for ``stall_timeout_s``, a data gap longer than
``max_gap_s`` (or a stamp that goes back), or the end of the data. Motion before the first
observed turn of the handle is ignored, so a stream that starts mid-drive produces no
stroke. The handle at rest gives no event at all (noise stays inside the hysteresis).

Delay: an event is known at ``detected_ns``, the stamp of the newest sample when it was
confirmed. A catch is confirmed once the handle has travelled ``hysteresis_m`` into the
drive, about sqrt(2 hysteresis / a): 80-160 ms for catch accelerations of 2-10 m/s^2. A
finish is confirmed by the reversal (about as long) or at most ``finish_hold_s`` after the
last fast backward sample, whichever comes first. When the velocity is derived from the
position, add the differentiator's fixed lag of ``(velocity_window - 1) / 2`` samples.
"""

from __future__ import annotations

from collections import deque
import itertools
from typing import NamedTuple

import numpy as np

from ergorow_ros.analytics.stroke_config import StrokeConfig
from ergorow_ros.analytics.stroke_events import (
    EventKind,
    PartialReason,
    PartialStroke,
    Phase,
    Stroke,
    StrokeEvent,
    StrokeUpdate,
)
from ergorow_ros.errors import ParameterError, ShapeError
from ergorow_ros.estimation.handle_velocity import HandleDifferentiator

_NEVER = np.iinfo(np.int64).min // 4
"""Stamp sentinel for 'no such sample yet' (far in the past, differences cannot overflow)."""

_BLOCK = 4096
"""Samples scanned at once: bounds the cost of each phase search on long recordings."""


class _Block(NamedTuple):
    """One gap-free block of samples and, in ``tp``, ``yp``, ``vp``, the one before each.

    Stamps ``t`` (ns), y7 ``y`` (m), velocity ``v`` (m/s), and ``avail``, the stamp of the
    newest sample each estimate needed.
    """

    t: np.ndarray
    y: np.ndarray
    v: np.ndarray
    avail: np.ndarray
    tp: np.ndarray
    yp: np.ndarray
    vp: np.ndarray


def _first(mask: np.ndarray) -> int:
    """Index of the first True in ``mask``, or ``len(mask)``."""
    return int(np.argmax(mask)) if mask.any() else mask.shape[0]


class StrokeDetector:
    """Streaming stroke segmentation with explicit state (see the module notes).

    Push the handle samples chunk by chunk; pushing a recording in any number of pieces
    gives exactly the events of one pass. Give the velocity in every push (e.g. the
    estimator's, on the same stamps) or in none (it is then derived by a centred quadratic
    fit, :class:`~ergorow_ros.estimation.handle_velocity.HandleDifferentiator`).

    Parameters
    ----------
    config : detector thresholds.

    Examples
    --------
    >>> t = np.arange(0, 12_000_000_000, 10_000_000)
    >>> y = -0.4 + 0.6 * np.cos(2 * np.pi * t * 1e-9 / 2.4)
    >>> up = detect_strokes(t, y)
    >>> [e.kind.value for e in up.events][:3], len(up.strokes)
    (['catch', 'finish', 'catch'], 3)

    """

    def __init__(self, config: StrokeConfig | None = None) -> None:
        self.config = StrokeConfig() if config is None else config
        c = self.config
        self._hyst = c.hysteresis_m
        self._move = c.move_speed_mps
        self._turn = c.turn_speed_mps
        self._extrap = c.turn_speed_mps / (c.move_speed_mps - c.turn_speed_mps)
        self._hold_ns = round(c.finish_hold_s * 1e9)
        self._stall_ns = round(c.stall_timeout_s * 1e9)
        self._gap_ns = round(c.max_gap_s * 1e9)
        self._diff = HandleDifferentiator(c.velocity_window, c.velocity_max_step_s)
        self._derive: bool | None = None
        self._next_index = 0
        self._lengths: deque[float] = deque(maxlen=c.length_history)
        self._reset_phase()
        self._prev: tuple[int, float, float] | None = None

    @property
    def phase(self) -> Phase:
        """Current state: seeking a catch, in a drive or in a recovery."""
        return self._phase

    def _reset_phase(self) -> None:
        self._phase = Phase.SEEK
        self._run_max = -np.inf  # highest y7 since the last boundary: the catch search
        self._run_min = np.inf   # lowest y7 since the catch: the finish search
        self._cross: tuple[float, float] | None = None
        self._cross_m: float | None = None
        self._floor_ns = _NEVER
        self._moving_ns = _NEVER
        self._fast: tuple[int, float] = (_NEVER, np.nan)
        self._index = -1
        self._catch: tuple[int, float] = (_NEVER, np.nan)
        self._finish: tuple[int, float] | None = None

    def push(self, stamp_ns: np.ndarray, position_m: np.ndarray,
             velocity_mps: np.ndarray | None = None) -> StrokeUpdate:
        """Process new samples and return the events, strokes and partials they complete.

        Parameters
        ----------
        stamp_ns : (N,) int64 sample stamps, ns (increasing; a repeated stamp is dropped, a
            step back is a reset).
        position_m : (N,) handle displacement y7, m.
        velocity_mps : (N,) handle velocity dy7/dt, m/s, or None to derive it.

        Returns
        -------
        StrokeUpdate
            Non-finite samples are skipped.

        """
        stamp_ns = np.asarray(stamp_ns, dtype=np.int64)
        position_m = np.asarray(position_m, dtype=float)
        if stamp_ns.ndim != 1:
            raise ShapeError('stamp_ns', '(N,)', stamp_ns.shape)
        if position_m.shape != stamp_ns.shape:
            raise ShapeError('position_m', f'{stamp_ns.shape!r}', position_m.shape)
        derive = velocity_mps is None
        if self._derive is not None and derive != self._derive:
            raise ParameterError('velocity_mps', 'None' if derive else 'an array',
                                 'must be given in every push or in none')
        self._derive = derive
        if derive:
            est = self._diff.push(stamp_ns, position_m)
            t, y, v, avail = est.stamp_ns, est.position_m, est.velocity_mps, est.available_ns
        else:
            v = np.asarray(velocity_mps, dtype=float)
            if v.shape != stamp_ns.shape:
                raise ShapeError('velocity_mps', f'{stamp_ns.shape!r}', v.shape)
            t, y, avail = stamp_ns, position_m, stamp_ns
        ok = np.isfinite(y) & np.isfinite(v)
        t, y, v, avail = t[ok], y[ok], v[ok], avail[ok]
        if t.shape[0]:
            unique = np.diff(t, prepend=t[0] - 1 if self._prev is None else self._prev[0]) != 0
            t, y, v, avail = t[unique], y[unique], v[unique], avail[unique]
        out = StrokeUpdate()
        if t.shape[0] == 0:
            return out
        steps = np.diff(t, prepend=t[0] - 1 if self._prev is None else self._prev[0])
        breaks = np.flatnonzero((steps > self._gap_ns) | (steps < 0))
        edges = [0, *breaks.tolist(), t.shape[0]]
        for a, b in itertools.pairwise(edges):
            if a in breaks:
                self._break(int(avail[a]), out)
            for k in range(a, b, _BLOCK):
                e = min(k + _BLOCK, b)
                self._process(t[k:e], y[k:e], v[k:e], avail[k:e], out)
        return out

    def close(self, *, forget: bool = False) -> StrokeUpdate:
        """End of the stream: report a stroke in progress as partial and reset the state.

        The stroke index keeps counting, so a detector can serve consecutive streams. With
        ``forget`` the drive lengths of ``min_drive_fraction`` are forgotten too, so the
        next stream is segmented exactly as by a new detector (a new clock epoch, e.g. the
        next pass of a looped replay).
        """
        out = StrokeUpdate()
        if forget:
            self._lengths.clear()
        if self._phase is not Phase.SEEK and self._prev is not None:
            last = self._prev[0]
            out.partials.append(self._partial(PartialReason.END_OF_DATA, last, last))
        self._reset_phase()
        self._prev = None
        self._diff.reset()
        self._derive = None
        return out

    def _partial(self, reason: PartialReason, end_ns: int, detected_ns: int) -> PartialStroke:
        finish = None if self._finish is None else self._finish[0]
        return PartialStroke(self._index, reason, self._catch[0], finish, end_ns, detected_ns)

    def _break(self, detected_ns: int, out: StrokeUpdate) -> None:
        """A gap or a stamp going back: abandon the stroke in progress, forget the turn."""
        if self._phase is not Phase.SEEK:
            out.partials.append(self._partial(PartialReason.DATA_GAP, self._prev[0],
                                              detected_ns))
        self._reset_phase()
        self._prev = None

    def _process(self, t: np.ndarray, y: np.ndarray, v: np.ndarray, avail: np.ndarray,
                 out: StrokeUpdate) -> None:
        """Scan one gap-free block, phase after phase."""
        if self._prev is None:
            tp = np.concatenate((t[:1], t[:-1]))
            yp = np.concatenate((y[:1], y[:-1]))
            vp = np.concatenate(([np.nan], v[:-1]))
        else:
            tp = np.concatenate(([self._prev[0]], t[:-1]))
            yp = np.concatenate(([self._prev[1]], y[:-1]))
            vp = np.concatenate(([self._prev[2]], v[:-1]))
        blk = _Block(t, y, v, avail, tp, yp, vp)
        k = 0
        n = t.shape[0]
        while k < n:
            k = self._scan_drive(k, blk, out) if self._phase is Phase.DRIVE \
                else self._scan_catch(k, blk, out)
        self._prev = (int(t[-1]), float(y[-1]), float(v[-1]))

    @staticmethod
    def _level(j: int, level: float, b: _Block) -> tuple[float, float]:
        """Stamp (ns, float) and position where v crosses ``level`` between samples j-1, j."""
        f = float((b.vp[j] - level) / (b.vp[j] - b.v[j]))
        return (float(b.tp[j]) + f * float(b.t[j] - b.tp[j]),
                float(b.yp[j] + f * (b.y[j] - b.yp[j])))

    def _moving(self, ts: np.ndarray, vs: np.ndarray) -> np.ndarray:
        """Stamp of the last sample moving at ``move_speed_mps``, for every sample."""
        last = np.where(np.abs(vs) >= self._move, ts, _NEVER)
        return np.maximum(self._moving_ns, np.maximum.accumulate(last))

    def _scan_catch(self, k0: int, blk: _Block, out: StrokeUpdate) -> int:
        """SEEK or RECOVERY from sample k0: look for the catch (and, in RECOVERY, a stall)."""
        t, y, avail = blk.t, blk.y, blk.avail
        ts, ys, vs, vps = t[k0:], y[k0:], blk.v[k0:], blk.vp[k0:]
        runmax = np.maximum(self._run_max, np.maximum.accumulate(ys))
        down_b = (vps > -self._turn) & (vs <= -self._turn)
        down_m = (vps > -self._move) & (vs <= -self._move)
        cond = (runmax - ys >= self._hyst) & (vs <= -self._move)
        if self._phase is Phase.SEEK and self._cross is None:
            cond &= np.cumsum(down_b) > 0
        moving = self._moving(ts, vs)
        kc = _first(cond)
        ks = _first(ts - moving > self._stall_ns) if self._phase is Phase.RECOVERY \
            else ts.shape[0]
        if ks < kc:
            K = k0 + ks
            out.partials.append(self._partial(PartialReason.STALLED, int(moving[ks]),
                                              int(avail[K])))
            self._reset_phase()
            self._moving_ns = self._floor_ns = int(moving[ks])
            return K + 1
        last = min(kc, ts.shape[0] - 1)
        bands = np.flatnonzero(down_b[:last + 1])
        if bands.size:
            self._cross = self._level(k0 + int(bands[-1]), -self._turn, blk)
            self._cross_m = None
        if self._cross_m is None:
            start = int(bands[-1]) if bands.size else 0
            moves = np.flatnonzero(down_m[start:last + 1])
            if moves.size:
                self._cross_m = self._level(k0 + start + int(moves[0]), -self._move, blk)[0]
        if kc == ts.shape[0]:
            self._run_max = float(runmax[-1])
            self._moving_ns = int(moving[-1])
            return t.shape[0]
        K = k0 + kc
        t_b, catch_y = self._cross
        t_m = t_b if self._cross_m is None else self._cross_m
        catch_ns = round(max(t_b - (t_m - t_b) * self._extrap, self._floor_ns))
        if self._phase is Phase.RECOVERY:
            finish_ns, finish_y = self._finish
            if (catch_ns - finish_ns) * 1e-9 < self.config.min_recovery_s:
                out.partials.append(self._partial(PartialReason.SHORT_RECOVERY_TIME, catch_ns,
                                                  int(avail[K])))
            else:
                out.strokes.append(Stroke(self._index, self._catch[0], finish_ns, catch_ns,
                                          self._catch[1], finish_y, int(avail[K])))
        self._reset_phase()
        self._phase = Phase.DRIVE
        self._index = self._next_index
        self._next_index += 1
        self._catch = (catch_ns, catch_y)
        self._floor_ns = catch_ns
        out.events.append(StrokeEvent(catch_ns, EventKind.CATCH, self._index, catch_y,
                                      int(avail[K])))
        self._run_min = float(y[K])
        self._fast = (int(t[K]), float(y[K]))
        self._moving_ns = int(t[K])
        return K + 1

    def _scan_drive(self, k0: int, blk: _Block, out: StrokeUpdate) -> int:
        """DRIVE from sample k0: look for the end of the drive and validate it."""
        t, y, avail = blk.t, blk.y, blk.avail
        ts, ys, vs, vps = t[k0:], y[k0:], blk.v[k0:], blk.vp[k0:]
        m = ts.shape[0]
        runmin = np.minimum(self._run_min, np.minimum.accumulate(ys))
        fidx = np.maximum.accumulate(np.where(vs <= -self._move, np.arange(m), -1))
        fast_ns = np.where(fidx >= 0, ts[np.maximum(fidx, 0)], self._fast[0])
        up_b = (vps < -self._turn) & (vs >= -self._turn)
        moving = self._moving(ts, vs)
        reversal = (ys - runmin >= self._hyst) & (vs >= self._move)
        kf = _first(reversal | (ts - fast_ns >= self._hold_ns))
        last = min(kf, m - 1)
        f = int(fidx[last])
        if f >= 0:
            self._fast = (int(ts[f]), float(ys[f]))
            self._cross = None
            self._cross_m = None
        start = f + 1
        if self._cross_m is None and start <= last:
            self._cross_m = self._level(k0 + start, -self._move, blk)[0]
        if self._cross is None:
            bands = np.flatnonzero(up_b[start:last + 1])
            if bands.size:
                self._cross = self._level(k0 + start + int(bands[0]), -self._turn, blk)
        if kf == m:
            self._run_min = float(runmin[-1])
            self._moving_ns = int(moving[-1])
            return t.shape[0]
        K = k0 + kf
        if self._cross is not None:
            t_b, finish_y = self._cross
            finish = t_b + (t_b - self._cross_m) * self._extrap
        else:
            finish, finish_y = self._cross_m, self._fast[1]
        finish_ns = round(min(max(finish, self._floor_ns), float(t[K])))
        catch_ns, catch_y = self._catch
        length = catch_y - finish_y
        min_length = self.config.min_drive_length_m
        if self._lengths:
            min_length = max(min_length,
                             self.config.min_drive_fraction * float(np.median(self._lengths)))
        self._lengths.append(length)
        self._finish = (finish_ns, finish_y)
        if (finish_ns - catch_ns) * 1e-9 < self.config.min_drive_s:
            reason = PartialReason.SHORT_DRIVE_TIME
        elif length < min_length:
            reason = PartialReason.SHORT_DRIVE_LENGTH
        else:
            reason = None
        if reason is not None:
            out.partials.append(self._partial(reason, finish_ns, int(avail[K])))
            self._reset_phase()
            self._floor_ns = finish_ns
        else:
            out.events.append(StrokeEvent(finish_ns, EventKind.FINISH, self._index, finish_y,
                                          int(avail[K])))
            self._phase = Phase.RECOVERY
            self._cross = (float(finish_ns), finish_y)
            self._cross_m = None
            self._floor_ns = finish_ns
        self._run_max = float(y[K])
        self._moving_ns = int(moving[kf])
        return K + 1


def detect_strokes(stamp_ns: np.ndarray, position_m: np.ndarray,
                   velocity_mps: np.ndarray | None = None,
                   config: StrokeConfig | None = None) -> StrokeUpdate:
    """Segment a whole recording: one :meth:`StrokeDetector.push` and :meth:`~.close`.

    A stroke still in progress at the end of the data is reported as partial
    (``end_of_data``).
    """
    det = StrokeDetector(config)
    out = det.push(stamp_ns, position_m, velocity_mps)
    out.extend(det.close())
    return out
