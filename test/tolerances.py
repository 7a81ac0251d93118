"""Tolerances for two routes to the same floating-point result, derived from the arithmetic.

Chunked against batch, streaming against offline, node against pipeline: these routes run
the same local-polynomial fits, but not on arrays of the same shape. The batch estimator pads
the windows of a block to a common length and a streaming one fits fewer windows per call, so
the sums inside the QR factorisation (LAPACK, through whatever BLAS kernel OpenBLAS picks for
the CPU at run time) are associated differently. On the development machine the default
kernels happen to agree bit for bit; with OpenBLAS's Nehalem, Sandybridge or Prescott kernels
(``OPENBLAS_CORETYPE=Nehalem``) one-window-at-a-time and batch estimates of unit-size data
differ by up to 1.3e-13, and exact comparisons of such routes fail. So they are compared with
the bounds below: a few orders of magnitude above the rounding they allow for, and many orders
below any error a wrong window, sample or reset would cause (1e-3 and up).
"""

import math

import numpy as np

EPS = np.finfo(float).eps


def window_samples(window_s: float, rate_hz: float, jitter: float) -> int:
    """Most samples a window can hold when intervals are at least (1 - jitter) / rate_hz."""
    return math.floor(window_s * rate_hz / (1.0 - jitter)) + 1


def localpoly_atol(filt, rate_hz: float, x_max: float, jitter: float = 0.3) -> np.ndarray:
    """Bounds (x, xd, xdd) on the difference between two evaluations of the same fits.

    A Householder least-squares fit of m samples and p + 1 coefficients has a forward error
    below about m (p + 1) cond(V) eps relative to the size of the data (Higham, Accuracy and
    Stability of Numerical Algorithms, 2nd ed., sections 19-20; the residual term is of the
    same order or smaller for smooth data with little noise). V is the Vandermonde matrix of
    the window in tau = (t - t_eval) / h, h = W / 2, tau in [lag / h - 2, lag / h]; its
    condition number is taken for m evenly spaced samples. Two evaluations differ by at most
    twice that, and the derivatives are c_1 / h and 2 c_2 / h^2. An adaptive filter
    (``grid_filter``) takes the largest bound over its grid windows, any of which a channel
    may use (blends of two grid fits add at most the larger of their two errors).
    """
    if hasattr(filt, 'grid_filter'):
        return np.max([localpoly_atol(filt.grid_filter(k), rate_hz, x_max, jitter)
                       for k in range(filt.n_grid)], axis=0)
    h = filt.window_s / 2
    m = window_samples(filt.window_s, rate_hz, jitter)
    lo = filt.lag_s / h - 2.0
    tau = np.linspace(lo, lo + 2.0, m)
    kappa = np.linalg.cond(tau[:, None] ** np.arange(filt.order + 1))
    base = 2.0 * m * (filt.order + 1) * kappa * EPS * x_max
    return np.array([base, base / h, 2.0 * base / h ** 2])


def propagated_atol(fn, args, atols, rel_step: float = 1e-6) -> float:
    """Bound on |fn(args') - fn(args)| over inputs args' within ``atols`` of ``args``.

    First order: sum over input columns of |d fn / d column| * atol, the sensitivities taken
    by forward differences at the data (rows are independent samples), doubled for the
    second-order terms and the finite-difference error. ``args`` are (N, C) or (N,) arrays;
    ``fn`` returns an (N, ...) array. NaN rows (a missing force) are left out.
    """
    args = [np.asarray(a, dtype=float) for a in args]
    base = np.asarray(fn(*args), dtype=float)
    bound = np.zeros_like(base)
    for i, (a, tol) in enumerate(zip(args, atols, strict=True)):
        if not tol:
            continue
        columns = [None] if a.ndim == 1 else range(a.shape[1])
        for c in columns:
            step = rel_step * max(1.0, float(np.nanmax(np.abs(a))))
            moved = a.copy()
            if c is None:
                moved += step
            else:
                moved[:, c] += step
            shifted = [moved if k == i else b for k, b in enumerate(args)]
            bound += np.abs(np.asarray(fn(*shifted), dtype=float) - base) / step * tol
    return 2.0 * float(np.nanmax(bound))


def results_atols(res, filt, params, kin_rate_hz: float, handle_rate_hz: float,
                  seat_rate_hz: float, jitter: float = 0.3) -> dict[str, float]:
    """Per-field bounds for two pipeline routes (``Results``) to the same samples.

    q, qd, qdd and the forces carry the estimator's bound (:func:`localpoly_atol`, with the
    rate of their stream and the size of their data); the paper torques and the
    Newton-Euler moments carry it through the model (:func:`propagated_atol`).
    """
    from ergorow_ros.model import joint_loads, paper_torques

    def size(*arrays):
        return max(float(np.nanmax(np.abs(a))) for a in arrays)

    q, qd, qdd = localpoly_atol(filt, kin_rate_hz, size(res.q), jitter)
    handle = localpoly_atol(filt, handle_rate_hz, size(res.handle_fy, res.handle_fz), jitter)[0]
    seat = localpoly_atol(filt, seat_rate_hz, size(res.seat_fz), jitter)[0]
    inputs = (res.q, res.qd, res.qdd, res.seat_fz, res.handle_fy, res.handle_fz)
    atols = (q, qd, qdd, seat, handle, handle)
    out = {'q': q, 'qd': qd, 'qdd': qdd, 'handle_fy': handle, 'handle_fz': handle,
           'seat_fz': seat,
           'torques': propagated_atol(lambda *a: paper_torques(*a, params), inputs, atols)}
    if res.moments.size:
        out['moments'] = propagated_atol(lambda *a: joint_loads(*a, params).moments, inputs,
                                         atols)
    return out


def assert_results_close(got, want, atols: dict[str, float], err_msg: str = '') -> None:
    """Every field of ``atols`` within its bound (NaN where the other has NaN)."""
    for name, atol in atols.items():
        np.testing.assert_allclose(getattr(got, name), getattr(want, name), rtol=0,
                                   atol=atol, err_msg=f'{err_msg} {name}'.strip())
