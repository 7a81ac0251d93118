"""Load alerts: a joint moment magnitude above a threshold, with hysteresis and a duration.

Meant for the lumbar moment (the paper's motivation is low-back pain): feed the magnitude of
the Newton-Euler lumbar moment, ``results.moments[:, 3]`` (a 3-vector per sample, its norm is
taken), or the paper's thoraco-lumbar torque ``results.torques[:, 3]`` (its absolute value).

An *episode* starts at the first sample whose magnitude reaches ``threshold_nm`` and lasts
while the magnitude stays at or above ``release_nm`` (hysteresis, ``release_nm <=
threshold_nm``); it ends at the first sample below ``release_nm``. An episode becomes an
alert once it has lasted ``min_duration_s`` (stamp difference from its onset): a 'start'
event is emitted by that sample (detection delay ``min_duration_s``, stamped with the
onset) and an 'end' event by the sample that ends the episode (no extra delay), carrying
the peak magnitude of the whole episode. Shorter episodes produce no events. There is no
validated injury threshold for these moments; the default of 200 N m is a placeholder to be
set per subject and per formulation.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from ergorow_ros.errors import ParameterError, ShapeError


class AlertKind(StrEnum):
    """Kind of an :class:`AlertEvent` (compares equal to 'start' and 'end')."""

    START = 'start'
    END = 'end'


@dataclass(frozen=True)
class LoadAlertConfig:
    """Alert thresholds.

    Attributes
    ----------
    threshold_nm : magnitude that opens an episode, N m.
    release_nm : magnitude below which an episode closes, N m (``<= threshold_nm``).
    min_duration_s : duration an episode needs to become an alert, s (>= 0).
    name : label of the events (e.g. the joint).

    """

    threshold_nm: float = 200.0
    release_nm: float = 180.0
    min_duration_s: float = 0.05
    name: str = 'lumbar'

    def __post_init__(self) -> None:
        if not np.isfinite(self.threshold_nm) or self.threshold_nm <= 0:
            raise ParameterError('threshold_nm', self.threshold_nm, 'must be finite and > 0')
        if not 0 <= self.release_nm <= self.threshold_nm:
            raise ParameterError('release_nm', self.release_nm,
                                 f'must be in [0, threshold_nm = {self.threshold_nm}]')
        if not np.isfinite(self.min_duration_s) or self.min_duration_s < 0:
            raise ParameterError('min_duration_s', self.min_duration_s,
                                 'must be finite and >= 0')


@dataclass(frozen=True)
class AlertEvent:
    """Start or end of an alert.

    Attributes
    ----------
    kind : 'start' or 'end'.
    name : label from the configuration.
    stamp_ns : onset of the episode (start) or the first sample below release (end), ns.
    onset_ns : onset of the episode, ns.
    peak_nm : peak magnitude so far (start) or over the whole episode (end), N m.
    peak_ns : stamp of that peak, ns.
    detected_ns : stamp of the sample that produced the event, ns.

    """

    kind: AlertKind
    name: str
    stamp_ns: int
    onset_ns: int
    peak_nm: float
    peak_ns: int
    detected_ns: int


def load_magnitude(moment: np.ndarray) -> np.ndarray:
    """|M| per sample from an (N,) signed moment or an (N, 3) moment vector, N m."""
    moment = np.asarray(moment, dtype=float)
    if moment.ndim == 1:
        return np.abs(moment)
    if moment.ndim == 2 and moment.shape[1] == 3:
        return np.linalg.norm(moment, axis=1)
    raise ShapeError('moment', '(N,) or (N, 3)', moment.shape)


class LoadAlert:
    """Streaming alert detector with explicit state; chunked pushing equals one pass.

    Parameters
    ----------
    config : thresholds.

    Examples
    --------
    >>> t = np.arange(100) * 10_000_000
    >>> m = np.where((t >= 200_000_000) & (t < 500_000_000), 250.0, 50.0)
    >>> [(e.kind.value, e.stamp_ns, e.peak_nm) for e in detect_alerts(t, m)]
    [('start', 200000000, 250.0), ('end', 500000000, 250.0)]

    """

    def __init__(self, config: LoadAlertConfig | None = None) -> None:
        self.config = LoadAlertConfig() if config is None else config
        self._min_ns = round(self.config.min_duration_s * 1e9)
        self._reset()

    def _reset(self) -> None:
        self._high = False
        self._active = False
        self._onset = 0
        self._peak = (-np.inf, 0)
        self._last_ns: int | None = None

    @property
    def active(self) -> bool:
        """True while an alert is on (started and not ended)."""
        return self._active

    def push(self, stamp_ns: np.ndarray, moment: np.ndarray) -> list[AlertEvent]:
        """Process new samples (see :func:`load_magnitude`); return the alert events."""
        stamp_ns = np.asarray(stamp_ns, dtype=np.int64)
        mag = load_magnitude(moment)
        if stamp_ns.ndim != 1 or mag.shape != stamp_ns.shape:
            raise ShapeError('moment', f'({stamp_ns.shape[0]},) or ({stamp_ns.shape[0]}, 3)',
                             np.shape(moment))
        ok = np.isfinite(mag)
        t, m = stamp_ns[ok], mag[ok]
        events: list[AlertEvent] = []
        c = self.config
        k, n = 0, t.shape[0]
        while k < n:
            if not self._high:
                j = k + _first(m[k:] >= c.threshold_nm)
                if j == n:
                    break
                self._high, self._onset, self._peak = True, int(t[j]), (float(m[j]), int(t[j]))
                k = j
            e = k + _first(m[k:] < c.release_nm)
            seg_t, seg_m = t[k:e], m[k:e]
            if not self._active:
                a = _first(seg_t - self._onset >= self._min_ns)
                if a < seg_t.shape[0]:
                    i = int(np.argmax(seg_m[:a + 1]))
                    peak = max(self._peak, (float(seg_m[i]), int(seg_t[i])), key=lambda p: p[0])
                    self._active = True
                    events.append(AlertEvent(AlertKind.START, c.name, self._onset, self._onset,
                                             peak[0], peak[1], int(seg_t[a])))
            if seg_m.size:
                i = int(np.argmax(seg_m))
                if seg_m[i] > self._peak[0]:
                    self._peak = (float(seg_m[i]), int(seg_t[i]))
            if e == n:
                break
            if self._active:
                events.append(AlertEvent(AlertKind.END, c.name, int(t[e]), self._onset,
                                         self._peak[0], self._peak[1], int(t[e])))
            self._high = self._active = False
            k = e
        if n:
            self._last_ns = int(t[-1])
        return events

    def close(self) -> list[AlertEvent]:
        """End of the stream: end an active alert at the last sample and reset."""
        events = []
        if self._active and self._last_ns is not None:
            events.append(AlertEvent(AlertKind.END, self.config.name, self._last_ns,
                                     self._onset, self._peak[0], self._peak[1], self._last_ns))
        self._reset()
        return events


def _first(mask: np.ndarray) -> int:
    """Index of the first True in ``mask``, or ``len(mask)``."""
    return int(np.argmax(mask)) if mask.any() else mask.shape[0]


def detect_alerts(stamp_ns: np.ndarray, moment: np.ndarray,
                  config: LoadAlertConfig | None = None) -> list[AlertEvent]:
    """Alerts of a whole recording: one :meth:`LoadAlert.push` and :meth:`~LoadAlert.close`."""
    det = LoadAlert(config)
    return det.push(stamp_ns, moment) + det.close()
