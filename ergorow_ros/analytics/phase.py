r"""Phase normalisation: per-sample signals on a normalised stroke time axis.

The paper plots every signal against the rowing cycle in percent, the drive occupying
0-40 % and the recovery 40-100 % (Figures 4-13). A stroke (catch :math:`t_c`, finish
:math:`t_f`, next catch :math:`t_e`) is mapped piecewise linearly onto that axis,

.. math::

    t(p) = \begin{cases}
        t_c + \dfrac{p}{100 d} (t_f - t_c), & 0 \le p \le 100 d \\[1ex]
        t_f + \dfrac{p - 100 d}{100 (1 - d)} (t_e - t_f), & 100 d < p \le 100
    \end{cases}

with the drive share ``d = 0.4``, and the signal is interpolated linearly at ``t(p)``. Strokes
of different rates and drive/recovery ratios then line up phase by phase and can be averaged.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ergorow_ros.analytics._interp import interp_rows
from ergorow_ros.analytics.stroke_events import Stroke
from ergorow_ros.errors import ParameterError, ShapeError

PAPER_DRIVE_SHARE = 0.4
"""Share of the cycle the paper's figures give to the drive (0-40 %)."""


def _check(stamp_ns: np.ndarray, values: np.ndarray, drive_share: float,
           n_points: int) -> tuple[np.ndarray, np.ndarray]:
    if not 0.0 < drive_share < 1.0:
        raise ParameterError('drive_share', drive_share, 'must be in (0, 1)')
    if not isinstance(n_points, int | np.integer) or n_points < 2:
        raise ParameterError('n_points', n_points, 'must be an integer >= 2')
    stamp_ns = np.asarray(stamp_ns, dtype=np.int64)
    values = np.asarray(values, dtype=float)
    if stamp_ns.ndim != 1 or stamp_ns.shape[0] < 2:
        raise ShapeError('stamp_ns', '(N,) with N >= 2', stamp_ns.shape)
    if values.shape[:1] != stamp_ns.shape:
        raise ShapeError('values', f'({stamp_ns.shape[0]}, ...)', values.shape)
    if np.any(np.diff(stamp_ns) <= 0):
        raise ParameterError('stamp_ns', 'non-increasing stamps', 'must be strictly increasing')
    return stamp_ns, values


def phase_grid(n_points: int = 101) -> np.ndarray:
    """Normalised phase axis, 0..100 % in ``n_points`` equal steps (101 gives 1 % steps)."""
    return np.linspace(0.0, 100.0, n_points)


def phase_times(stroke: Stroke, phase_pct: np.ndarray,
                drive_share: float = PAPER_DRIVE_SHARE) -> np.ndarray:
    """Stamps t(p), in ns as floats, of the phases ``phase_pct`` (%) of ``stroke``."""
    p = np.asarray(phase_pct, dtype=float) / 100.0
    drive = np.clip(p / drive_share, 0.0, 1.0)
    rec = np.clip((p - drive_share) / (1.0 - drive_share), 0.0, 1.0)
    return (stroke.catch_ns + drive * (stroke.finish_ns - stroke.catch_ns)
            + rec * (stroke.end_ns - stroke.finish_ns))


def phase_of(stamp_ns: np.ndarray, stroke: Stroke,
             drive_share: float = PAPER_DRIVE_SHARE) -> np.ndarray:
    """Inverse map: phase (%) of stamps inside ``stroke`` (clipped to 0..100 % outside)."""
    t = np.asarray(stamp_ns, dtype=float)
    drive = np.clip((t - stroke.catch_ns) / (stroke.finish_ns - stroke.catch_ns), 0.0, 1.0)
    rec = np.clip((t - stroke.finish_ns) / (stroke.end_ns - stroke.finish_ns), 0.0, 1.0)
    return 100.0 * (drive_share * drive + (1.0 - drive_share) * rec)


def phase_normalise(stamp_ns: np.ndarray, values: np.ndarray, stroke: Stroke,
                    n_points: int = 101, drive_share: float = PAPER_DRIVE_SHARE) -> np.ndarray:
    """Resample one stroke of a signal onto :func:`phase_grid`.

    Parameters
    ----------
    stamp_ns : (N,) int64 increasing sample stamps, ns.
    values : (N, ...) signal, time on axis 0.
    stroke : the stroke, which must lie inside ``[stamp_ns[0], stamp_ns[-1]]``.
    n_points : points of the phase axis.
    drive_share : fraction of the axis given to the drive (the paper: 0.4).

    Returns
    -------
    (n_points, ...) array: the signal at the phases ``phase_grid(n_points)``.

    Examples
    --------
    >>> s = Stroke(0, 0, 1_000_000_000, 2_500_000_000, 0.2, -0.8, 0)
    >>> t = np.arange(0, 2_600_000_000, 100_000_000)
    >>> phase_normalise(t, t * 1e-9, s, n_points=6).round(3).tolist()
    [0.0, 0.5, 1.0, 1.5, 2.0, 2.5]

    """
    stamp_ns, values = _check(stamp_ns, values, drive_share, n_points)
    if stroke.catch_ns < stamp_ns[0] or stroke.end_ns > stamp_ns[-1]:
        raise ParameterError('stroke', stroke.index,
                             f'must lie inside the recording [{stamp_ns[0]}, {stamp_ns[-1]}] ns')
    t0 = stamp_ns[0]
    tq = phase_times(stroke, phase_grid(n_points), drive_share) - t0
    return interp_rows((stamp_ns - t0).astype(float), values, tq)


@dataclass(frozen=True)
class PhaseProfile:
    """A signal averaged over strokes on the normalised phase axis.

    Attributes
    ----------
    phase_pct : (P,) phase axis, %.
    curves : (S, P, ...) every stroke's resampled signal.
    mean, std : (P, ...) mean and population standard deviation (ddof = 0) over strokes.
    drive_share : fraction of the axis given to the drive.

    """

    phase_pct: np.ndarray
    curves: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    drive_share: float


def phase_profile(stamp_ns: np.ndarray, values: np.ndarray, strokes: Sequence[Stroke],
                  n_points: int = 101,
                  drive_share: float = PAPER_DRIVE_SHARE) -> PhaseProfile:
    """Resample every stroke with :func:`phase_normalise` and average them phase by phase."""
    if not strokes:
        raise ParameterError('strokes', len(strokes), 'must contain at least one stroke')
    curves = np.stack([phase_normalise(stamp_ns, values, s, n_points, drive_share)
                       for s in strokes])
    return PhaseProfile(phase_grid(n_points), curves, curves.mean(axis=0), curves.std(axis=0),
                        drive_share)
