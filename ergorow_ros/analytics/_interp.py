"""Linear interpolation of per-sample signals and extraction of time windows, vectorised."""

from __future__ import annotations

import numpy as np


def interp_rows(t: np.ndarray, x: np.ndarray, tq: np.ndarray) -> np.ndarray:
    """Linear interpolation of ``x`` (N, ...) sampled at increasing ``t`` (N,) at ``tq`` (M,).

    Returns an (M, ...) array; queries outside ``[t[0], t[-1]]`` are extrapolated from the
    end segments (callers keep queries inside).
    """
    j = np.clip(np.searchsorted(t, tq, side='right'), 1, t.shape[0] - 1)
    t0, t1 = t[j - 1], t[j]
    w = ((tq - t0) / (t1 - t0)).reshape(tq.shape + (1,) * (x.ndim - 1))
    return x[j - 1] + w * (x[j] - x[j - 1])


def window(t: np.ndarray, x: np.ndarray, a: float, b: float) -> tuple[np.ndarray, np.ndarray]:
    """Samples of ``x`` strictly inside ``(a, b)`` framed by the values interpolated at a, b.

    Returns ``(tw, xw)`` with ``tw = [a, t_i..., b]``: the exact interval for trapezoidal
    integrals and extrema over a stroke phase whose limits fall between samples.
    """
    i0 = int(np.searchsorted(t, a, side='right'))
    i1 = int(np.searchsorted(t, b, side='left'))
    ends = interp_rows(t, x, np.array([a, b]))
    tw = np.concatenate(([a], t[i0:i1], [b]))
    xw = np.concatenate((ends[:1], x[i0:i1], ends[1:]))
    return tw, xw
