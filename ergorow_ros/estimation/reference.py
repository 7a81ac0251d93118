r"""The field's offline reference: zero-lag Butterworth plus central differences.

Per gap-free segment (same screening and gap rule as the local-polynomial estimator), the
samples are linearly resampled onto a uniform grid at the segment's nominal period ``T``
(median interval), filtered forward and backward with a 2nd-order Butterworth
low-pass (``scipy.signal.sosfiltfilt``, odd padding: a 4th-order zero-phase filter), and
differentiated with central differences

.. math::

    \dot x_i = \frac{x_{i+1} - x_{i-1}}{2T}, \qquad
    \ddot x_i = \frac{x_{i+1} - 2 x_i + x_{i-1}}{T^2},

then linearly interpolated at the evaluation stamps (NaN at the two end nodes of each
segment and outside it). Forces take the same route at their own rate and are evaluated at
the kinematic stamps.

Dual-pass correction (Winter [1]_, p. 68): two passes of an order-``N`` Butterworth put the
-3 dB point at ``c f_design`` with :math:`c = (2^{1/n_{pass}} - 1)^{1/(2N)} = 0.802` for
``N = 2``, ``n_pass = 2``. With ``dual_pass_correction=True`` (default) the design cutoff is
``cutoff_hz / c`` so that the zero-lag filter is -3 dB at ``cutoff_hz`` (6 Hz -> 7.48 Hz
design); without it the amplitude at ``cutoff_hz`` is 1/2 (-6 dB).

References
----------
.. [1] D. A. Winter, "Biomechanics and Motor Control of Human Movement", 4th ed., Wiley,
   2009, chapter 3.
"""

from __future__ import annotations

import itertools

import numpy as np
from numpy.typing import ArrayLike
from scipy.signal import butter, sosfiltfilt

from ergorow_ros.errors import ParameterError, ShapeError
from ergorow_ros.estimation.config import GapPolicy
from ergorow_ros.estimation.localpoly import as_stamps
from ergorow_ros.estimation.screening import ScreenState, screen

BUTTER_ORDER = 2
"""Order of each pass."""

DUAL_PASS_FACTOR = (2.0 ** 0.5 - 1.0) ** (1.0 / (2 * BUTTER_ORDER))
"""Winter's correction c = 0.802 for two passes of a 2nd-order filter."""


def _interp_rows(tq: np.ndarray, t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Linear interpolation of the rows of ``y`` (at increasing ``t``) at ``tq`` inside ``t``."""
    i = np.clip(np.searchsorted(t, tq, side='right') - 1, 0, t.shape[0] - 2)
    w = ((tq - t[i]) / (t[i + 1] - t[i]))[:, None]
    return (1.0 - w) * y[i] + w * y[i + 1]


def butterworth_estimate(t_ns: ArrayLike, x: ArrayLike, t_eval_ns: ArrayLike,
                         cutoff_hz: float = 6.0, dual_pass_correction: bool = True,
                         gaps: GapPolicy | None = None,
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Zero-lag Butterworth (2nd order, forward-backward) + central differences.

    Parameters
    ----------
    t_ns : (N,) int
        Sample stamps in ns.
    x : (N, C) float
        Sample values.
    t_eval_ns : (M,) int
        Evaluation stamps in ns (the kinematic stamps, also for forces).
    cutoff_hz : float
        Cutoff in Hz, below the Nyquist frequency of the stream (after correction).
    dual_pass_correction : bool
        Design at ``cutoff_hz / 0.802`` so that the zero-lag response is -3 dB at
        ``cutoff_hz`` (see module notes).
    gaps : GapPolicy, optional
        Gap rule splitting the stream into independently filtered segments.

    Returns
    -------
    (x, xd, xdd) : three (M, C) arrays, NaN outside the segments, at their end nodes and
        for segments too short to pad (fewer than 10 grid nodes).

    """
    gaps = GapPolicy() if gaps is None else gaps
    t = as_stamps(t_ns)
    values = np.asarray(x, dtype=float)
    if values.ndim != 2 or values.shape[0] != t.shape[0]:
        raise ShapeError('x', f'({t.shape[0]}, C)', values.shape)
    if not np.isfinite(cutoff_hz) or cutoff_hz <= 0:
        raise ParameterError('cutoff_hz', cutoff_hz, 'must be a positive finite frequency in Hz')
    te = as_stamps(t_eval_ns, 't_eval_ns')
    out = np.full((3, te.shape[0], values.shape[1]), np.nan)
    design_hz = cutoff_hz / DUAL_PASS_FACTOR if dual_pass_correction else cutoff_hz
    scr, _ = screen(t, values, values.shape[1], ScreenState(), gaps)
    new_segment = np.concatenate([[True], scr.segment_start_ns[1:] != scr.segment_start_ns[:-1],
                                  [True]])
    for lo, hi in itertools.pairwise(np.flatnonzero(new_segment)):
        ts = (scr.t_ns[lo:hi] - scr.t_ns[lo]).astype(float)
        filtered = _filter_segment(ts, scr.x[lo:hi], design_hz, cutoff_hz)
        if filtered is None:
            continue
        grid, ys = filtered
        rel = te - scr.t_ns[lo]
        sel = (rel >= 0) & (rel <= grid[-1])
        tq = rel[sel].astype(float)
        for d, y in enumerate(ys):
            out[d, sel] = _interp_rows(tq, grid, y)
    return out[0], out[1], out[2]


def _filter_segment(ts: np.ndarray, xs: np.ndarray, design_hz: float, cutoff_hz: float,
                    ) -> tuple[np.ndarray, tuple[np.ndarray, ...]] | None:
    """Resample one segment (stamps ``ts`` in ns from its start) at its median period, filter.

    Returns the grid (ns from the segment start) and (x, xd, xdd) on it, or None when the
    segment is too short to pad.
    """
    if ts.shape[0] < 2:
        return None
    period_ns = float(np.median(np.diff(ts)))
    fs_hz = 1e9 / period_ns
    if design_hz >= fs_hz / 2:
        raise ParameterError('cutoff_hz', cutoff_hz,
                             f'must give a design cutoff below Nyquist {fs_hz / 2:.6g} Hz')
    sos = butter(BUTTER_ORDER, design_hz, fs=fs_hz, output='sos')
    n_grid = int(ts[-1] // period_ns) + 1
    if n_grid < 3 * (2 * sos.shape[0] + 1) + 1:
        return None
    grid = np.arange(n_grid) * period_ns
    xf = sosfiltfilt(sos, _interp_rows(grid, ts, xs), axis=0)
    period_s = period_ns * 1e-9
    xd = np.full_like(xf, np.nan)
    xdd = np.full_like(xf, np.nan)
    xd[1:-1] = (xf[2:] - xf[:-2]) / (2 * period_s)
    xdd[1:-1] = (xf[2:] - 2 * xf[1:-1] + xf[:-2]) / period_s ** 2
    return grid, (xf, xd, xdd)
