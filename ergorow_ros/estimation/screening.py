"""Sample screening: rejection of bad samples and gap segmentation, batch plus explicit state.

A sample is rejected, with a :class:`Rejection` reason, when its channel count is wrong, a
value is NaN or infinite, or its stamp is not newer than every accepted stamp before it
(equal: duplicate, older: backwards). A rejected sample leaves no trace: the accepted
samples, their segments and the nominal period are exactly those obtained with the sample
never present. An accepted interval longer than ``gap_factor`` times the nominal period
starts a new segment: windows never span it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

from ergorow_ros.estimation.config import GapPolicy

NO_STAMP = np.iinfo(np.int64).min
"""Sentinel below every stamp."""


class Rejection(StrEnum):
    """Reason codes of rejected samples, as reported in ``/diagnostics``."""

    WRONG_CHANNEL_COUNT = 'wrong_channel_count'
    NONFINITE = 'nonfinite'
    DUPLICATE_STAMP = 'duplicate_stamp'
    BACKWARDS_STAMP = 'backwards_stamp'


@dataclass(frozen=True)
class ScreenState:
    """What :func:`screen` carries from one chunk to the next.

    Attributes
    ----------
    newest_ns : newest accepted stamp, or None before the first one.
    intervals_ns : (<= period_history,) int64, the latest accepted intervals.
    segment_start_ns : stamp of the first sample of the current segment, or None.

    """

    newest_ns: int | None = None
    intervals_ns: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    segment_start_ns: int | None = None


@dataclass(frozen=True)
class Screened:
    """Result of :func:`screen` for one chunk of ``n`` samples, ``k`` of them accepted.

    Attributes
    ----------
    t_ns : (k,) int64 accepted stamps, strictly increasing.
    x : (k, C) accepted values.
    segment_start_ns : (k,) int64, stamp of the first sample of each sample's segment.
    rejected : count of rejected samples per reason (every reason present).
    gap_s : durations in s of the gaps detected in this chunk.
    period_s : nominal period in s behind the latest gap decision (NaN if none was made).

    """

    t_ns: np.ndarray
    x: np.ndarray
    segment_start_ns: np.ndarray
    rejected: dict[Rejection, int]
    gap_s: np.ndarray
    period_s: float


def _running_period_ns(hist: np.ndarray, first: int, count: int,
                       gaps: GapPolicy) -> np.ndarray:
    """Nominal period for intervals ``hist[first:first + count]`` from the ones before each."""
    if gaps.nominal_period_s is not None:
        return np.full(count, gaps.nominal_period_s * 1e9)
    k = gaps.period_history
    padded = np.concatenate([np.full(k, np.nan), hist.astype(float)])
    rows = np.sort(padded[first + np.arange(count)[:, None] + np.arange(k)])
    n = (~np.isnan(rows)).sum(axis=1)
    i = np.arange(count)
    mid = 0.5 * (rows[i, np.maximum(n - 1, 0) // 2] + rows[i, n // 2 - (n == 0)])
    return np.where(n > 0, mid, np.nan)


def _screen_clean(t_ns: np.ndarray, x: np.ndarray, n_channels: int, state: ScreenState,
                  gaps: GapPolicy, rejected: dict) -> tuple[Screened, ScreenState] | None:
    """:func:`screen` of a clean chunk of a running stream, or None when it is not one.

    Clean: the right channel count, finite values, stamps strictly increasing from the
    newest accepted one, a full interval history, and every interval at most
    ``gap_factor`` times the smallest interval any of its running medians can see (so no
    gap is possible). The result is the general route's; only the sorting is skipped.
    """
    k = gaps.period_history
    hist0 = state.intervals_ns
    if (state.newest_ns is None or state.segment_start_ns is None or not t_ns.shape[0]
            or x.shape[1] != n_channels or hist0.shape[0] != k):
        return None
    d = np.empty_like(t_ns)
    d[0] = t_ns[0] - state.newest_ns
    np.subtract(t_ns[1:], t_ns[:-1], out=d[1:])
    if d.min() <= 0 or not np.isfinite(x).all():
        return None
    hist = np.concatenate([hist0, d])
    floor = (gaps.nominal_period_s * 1e9 if gaps.nominal_period_s is not None
             else float(hist[:-1].min()))
    if d.max() > gaps.gap_factor * floor:
        return None
    count = d.shape[0]
    if gaps.nominal_period_s is not None:
        period = gaps.nominal_period_s * 1e9
    else:  # the running median of the last interval, as _running_period_ns takes it
        last = np.sort(hist[-k - 1:-1].astype(float))
        period = 0.5 * (last[(k - 1) // 2] + last[k // 2])
    seg = np.full(count, state.segment_start_ns, dtype=np.int64)
    new_state = ScreenState(newest_ns=int(t_ns[-1]), intervals_ns=hist[-k:].astype(np.int64),
                            segment_start_ns=state.segment_start_ns)
    return Screened(t_ns, x, seg, rejected, np.zeros(0), float(period) * 1e-9), new_state


def screen(t_ns: np.ndarray, x: np.ndarray, n_channels: int, state: ScreenState,
           gaps: GapPolicy) -> tuple[Screened, ScreenState]:
    """Screen one chunk of samples; ``screen`` over chunks equals ``screen`` over their union.

    Parameters
    ----------
    t_ns : (n,) int64
        Stamps in ns, in arrival order.
    x : (n, Cx) float
        Values; ``Cx != n_channels`` rejects the whole chunk (wrong channel count).
    n_channels : int
        Expected channel count ``C``.
    state : ScreenState
        State after the previous chunk (``ScreenState()`` at the start of a stream).
    gaps : GapPolicy
        Gap rule.

    Returns
    -------
    (Screened, ScreenState)

    Notes
    -----
    Accepted stamps are strictly increasing, so a sample with finite values is accepted iff
    its stamp exceeds the running maximum of the finite-valued stamps before it (a rejected
    finite-valued sample never raises that maximum): no sequential loop is needed.

    """
    n = t_ns.shape[0]
    rejected = dict.fromkeys(Rejection, 0)
    fast = _screen_clean(t_ns, x, n_channels, state, gaps, rejected)
    if fast is not None:
        return fast
    if x.shape[1] != n_channels:
        rejected[Rejection.WRONG_CHANNEL_COUNT] = n
        finite = np.zeros(n, dtype=bool)
    else:
        finite = np.isfinite(x).all(axis=1)
        rejected[Rejection.NONFINITE] = int(n - finite.sum())
    newest = NO_STAMP if state.newest_ns is None else state.newest_ns
    running = np.maximum.accumulate(np.concatenate([[newest], np.where(finite, t_ns, NO_STAMP)]))
    before = running[:-1]
    accepted = finite & (t_ns > before)
    rejected[Rejection.DUPLICATE_STAMP] = int((finite & (t_ns == before)).sum())
    rejected[Rejection.BACKWARDS_STAMP] = int((finite & (t_ns < before)).sum())

    ta = t_ns[accepted]
    xa = x[accepted] if x.shape[1] == n_channels else np.zeros((0, n_channels))
    k = ta.shape[0]
    starts = np.zeros(k, dtype=bool)
    if state.newest_ns is None:
        starts[:1] = True
        d = np.diff(ta)
        offset = 1
    else:
        d = np.diff(np.concatenate([[state.newest_ns], ta]))
        offset = 0
    hist = np.concatenate([state.intervals_ns, d])
    period = _running_period_ns(hist, state.intervals_ns.shape[0], d.shape[0], gaps)
    gap = d > gaps.gap_factor * period  # False while the period is unknown (NaN)
    starts[offset:] |= gap
    initial = NO_STAMP if state.segment_start_ns is None else state.segment_start_ns
    seg = np.maximum.accumulate(np.concatenate([[initial], np.where(starts, ta, NO_STAMP)]))[1:]

    new_state = ScreenState(
        newest_ns=int(ta[-1]) if k else state.newest_ns,
        intervals_ns=hist[-gaps.period_history:].astype(np.int64),
        segment_start_ns=int(seg[-1]) if k else state.segment_start_ns,
    )
    period_s = float(period[-1]) * 1e-9 if period.shape[0] else float('nan')
    return Screened(ta, xa, seg, rejected, d[gap] * 1e-9, period_s), new_state
