r"""Batch local-polynomial estimation of x, dx/dt and d2x/dt2 on timestamps.

For an evaluation stamp ``t`` the window is :math:`[a, b] = [t + \ell - W, t + \ell]`
(``W`` = ``window_s``, :math:`\ell` = ``lag_s``). In the centred, scaled time
:math:`\tau_i = (t_i - t) / h`, :math:`h = W / 2`, the least-squares polynomial
:math:`\hat x(\tau) = \sum_{k=0}^{p} c_k \tau^k` through the samples of the window gives

.. math::

    \hat x(t) = c_0, \qquad \dot{\hat x}(t) = c_1 / h, \qquad \ddot{\hat x}(t) = 2 c_2 / h^2.

Each estimate is a linear combination :math:`g_d^T x` of the window samples, with
:math:`g_d = Q R^{-T} e_d` from the QR factorisation :math:`V = QR` of the Vandermonde
matrix in :math:`\tau` (no normal equations: :math:`|\tau| \le 2`, so ``V`` is well
conditioned for the small orders used here). The estimate exists only when the window lies
inside one gap-free segment (the segment's first sample is at or before ``a`` and it has a
sample at or after ``b``) and holds at least ``order + 1`` samples; otherwise it is NaN.
With a weighted kernel (``LocalPolyFilter.kernel``) the fit solves the weighted normal
equations instead (:mod:`~ergorow_ros.estimation.kernels`).

One fit, two window rules: :func:`fit_windows` places time windows (the pipeline's
estimator), :func:`fit_centred` centres a fixed number of samples on each sample (the handle
velocity of the stroke detector, :mod:`~ergorow_ros.estimation.handle_velocity`); both
evaluate the same least-squares polynomial (:func:`_polyfit`).
"""

from __future__ import annotations

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from numpy.typing import ArrayLike

from ergorow_ros.errors import ParameterError, ShapeError
from ergorow_ros.estimation.config import GapPolicy, LocalPolyFilter
from ergorow_ros.estimation.kernels import kernel_weights
from ergorow_ros.estimation.screening import NO_STAMP, ScreenState, screen

_BLOCK_ELEMENTS = 1 << 18
"""Upper bound on window samples times coefficients processed per block."""
_CACHED_WINDOWS = 64
"""Calls with at most this many windows (a live step's) look their weights up first; larger
calls (a node catching up, offline batches) only while lookups keep hitting."""
_HIT_RATE = [1.0]
"""Fraction of cached lookups that hit, a running average over calls."""
_CACHE_SIZE = 512
"""Weights remembered per process; the cache is emptied when it grows beyond this."""
_WEIGHTS: dict[bytes, np.ndarray] = {}
"""Weights (3, m) per window layout: the stamps relative to the evaluation stamp, the half
window and the order (see :func:`_polyfit_cached`)."""
_WEIGHTS_EACH: dict[bytes, np.ndarray] = {}
"""Weighted-fit weights (3, m) per window layout, width, look-ahead, order and kernel (see
:func:`_weighted_cached`)."""


def as_stamps(t_ns: ArrayLike, name: str = 't_ns') -> np.ndarray:
    """Return stamps as a 1-D int64 array or raise for non-integer or non-1-D input."""
    t = np.asarray(t_ns)
    if t.ndim != 1:
        raise ShapeError(name, '(N,)', t.shape)
    if t.size and not np.issubdtype(t.dtype, np.integer):
        raise ParameterError(name, t.dtype, 'must hold integer nanoseconds')
    return t.astype(np.int64)


def fit_windows(t_ns: np.ndarray, x: np.ndarray, segment_start_ns: np.ndarray,
                t_eval_ns: np.ndarray, filt: LocalPolyFilter,
                floor_ns: int = NO_STAMP) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fit every evaluation window of screened samples.

    Parameters
    ----------
    t_ns : (N,) int64
        Accepted stamps, strictly increasing.
    x : (N, C) float
        Accepted values.
    segment_start_ns : (N,) int64
        First stamp of each sample's gap-free segment (from :func:`screen`).
    t_eval_ns : (M,) int64
        Evaluation stamps, any order.
    filt : LocalPolyFilter
        Window, order and lag.
    floor_ns : int
        Windows starting before this stamp are incomplete (samples discarded) and give NaN.

    Returns
    -------
    (x, xd, xdd) : three (M, C) arrays, NaN where no valid estimate exists.

    """
    n_eval, n_ch = t_eval_ns.shape[0], x.shape[1]
    out = np.full((3, n_eval, n_ch), np.nan)
    p = filt.order
    todo, lo, hi = _complete_windows(t_ns, segment_start_ns, t_eval_ns, filt.window_ns,
                                     filt.lag_ns, p, floor_ns)
    if todo.size == 0:
        return out[0], out[1], out[2]
    h_ns = filt.window_ns / 2
    out[:, todo] = _polyfit(t_ns, x, lo[todo], (hi - lo)[todo], t_eval_ns[todo],
                            np.full(todo.size, h_ns), p, filt.kernel,
                            h_ns / (filt.window_ns - filt.lag_ns))
    return out[0], out[1], out[2]


def _complete_windows(t_ns: np.ndarray, segment_start_ns: np.ndarray, t_eval_ns: np.ndarray,
                      window_ns: int | np.ndarray, lag_ns: int | np.ndarray, order: int,
                      floor_ns: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The evaluation stamps whose window can be fitted, and every window's sample range.

    The window of stamp ``t`` is ``[t + lag - window, t + lag]`` (scalars or one per stamp);
    it can be fitted when a sample at or after its end exists in the same gap-free segment
    that holds its start, its start is not before ``floor_ns``, and it holds more than
    ``order`` samples (module notes). Returns ``(todo, lo, hi)``: the indices of those
    stamps, and per stamp the first sample in its window and one past its last.
    """
    n = t_ns.shape[0]
    a = t_eval_ns + (lag_ns - window_ns)
    b = t_eval_ns + lag_ns
    lo = np.searchsorted(t_ns, a, side='left')
    hi = np.searchsorted(t_ns, b, side='right')
    if n == 0:
        return np.zeros(0, dtype=np.intp), lo, hi
    first_after = np.searchsorted(t_ns, b, side='left')
    covered = first_after < n
    start = segment_start_ns[np.minimum(first_after, n - 1)]
    ok = covered & (start <= a) & (a >= floor_ns) & (hi - lo >= order + 1)
    return np.flatnonzero(ok), lo, hi


def fit_centred(t_ns: np.ndarray, x: np.ndarray, window: int, order: int,
                max_step_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fit a window of ``window`` samples centred on every sample, on the samples' stamps.

    The window of sample ``c`` is the samples ``c - k .. c + k``, ``k = (window - 1) / 2``,
    scaled by half its span; the estimate of ``c`` needs sample ``c + k`` (a fixed lag of
    ``k`` samples). Unlike :func:`fit_windows`, nothing is screened: a window that contains
    a non-increasing stamp or a step longer than ``max_step_s`` gives NaN.

    Parameters
    ----------
    t_ns : (N,) int64
        Sample stamps.
    x : (N, C) float
        Sample values.
    window : int
        Odd number of samples of each fit, ``> order``.
    order : int
        Polynomial order, ``>= 2``.
    max_step_s : float
        Longest stamp step a window may contain, s.

    Returns
    -------
    (x, xd, xdd) : three (N, C) arrays, NaN for the first and last ``k`` samples and for
        invalid windows.

    """
    n, n_ch = x.shape
    out = np.full((3, n, n_ch), np.nan)
    if n < window:
        return out[0], out[1], out[2]
    k = (window - 1) // 2
    tw = sliding_window_view(t_ns, window)
    steps = np.diff(tw, axis=1)
    first = np.flatnonzero(np.all((steps > 0) & (steps <= max_step_s * 1e9), axis=1))
    centre = first + k
    out[:, centre] = _polyfit(t_ns, x, first, np.full(first.size, window), t_ns[centre],
                              (tw[first, -1] - tw[first, 0]) * 0.5, order)
    return out[0], out[1], out[2]


def _polyfit(t_ns: np.ndarray, x: np.ndarray, lo: np.ndarray, count: np.ndarray,
             t_eval_ns: np.ndarray, h_ns: np.ndarray, order: int, kernel: str = 'uniform',
             to_kernel: float = 1.0) -> np.ndarray:
    """The least-squares polynomial of every window and its derivatives at its stamp.

    Window ``i`` is the samples ``lo[i] .. lo[i] + count[i] - 1`` (``count[i] > order``),
    evaluated at ``t_eval_ns[i]`` in the scaled time ``tau = (t - t_eval_ns[i]) / h_ns[i]``
    (module notes). Windows are fitted in blocks, each padded to its longest window. A
    weighted ``kernel`` is evaluated at ``tau * to_kernel`` (its half-width is the window's
    reach from the evaluation stamp).

    Returns
    -------
    (3, M, C) array: x, dx/dt, d2x/dt2 of the ``M`` windows.

    """
    out = np.empty((3, lo.shape[0], x.shape[1]))
    if lo.shape[0] == 0:
        return out
    if kernel != 'uniform':
        return _polyfit_weighted(t_ns, x, lo, count, t_eval_ns, h_ns, order, kernel,
                                 to_kernel)
    if lo.shape[0] <= _CACHED_WINDOWS or _HIT_RATE[0] > 0.5:
        return _polyfit_cached(t_ns, x, lo, count, t_eval_ns, h_ns, order)
    per_block = max(1, _BLOCK_ELEMENTS // (int(count.max()) * (order + 1)))
    rows = np.arange(lo.shape[0])
    for block in np.array_split(rows, -(-rows.size // per_block)):
        G, idx = _weights(t_ns, lo[block], count[block], t_eval_ns[block], h_ns[block], order)
        out[:, block] = _apply(G, x[idx]) * _scale(h_ns[block])
    return out


def _weights(t_ns: np.ndarray, lo: np.ndarray, count: np.ndarray, t_eval_ns: np.ndarray,
             h_ns: np.ndarray, order: int) -> tuple[np.ndarray, np.ndarray]:
    """Weights G (b, 3, l) of a block of windows, padded to its longest, and their samples.

    (x, c_1, 2 c_2) of window i are G[i] x[idx[i]] (module notes); padded samples have
    zero weight.
    """
    j = np.arange(int(count.max()))
    mask = j < count[:, None]
    idx = np.where(mask, lo[:, None] + j, lo[:, None])
    tau = np.where(mask, (t_ns[idx] - t_eval_ns[:, None]) / h_ns[:, None], 0.0)
    V = tau[..., None] ** np.arange(order + 1) * mask[..., None]
    Q, R = np.linalg.qr(V)
    G = Q @ np.linalg.solve(np.swapaxes(R, -1, -2), np.eye(order + 1)[:, :3])
    return np.ascontiguousarray(np.swapaxes(G, 1, 2)), idx


def _apply(G: np.ndarray, windows: np.ndarray) -> np.ndarray:
    """(3, b, C) coefficients of windows (b, l, C) with weights G (b, 3, l)."""
    return np.swapaxes(G @ windows, 0, 1)


def _scale(h_ns: np.ndarray) -> np.ndarray:
    """(3, b, 1): the factors 1, 1 / h, 2 / h^2 (h in s) from (c_0, c_1, c_2) to x, xd, xdd."""
    h_s = h_ns * 1e-9
    return np.stack([np.ones_like(h_s), 1.0 / h_s, 2.0 / h_s ** 2])[:, :, None]


def _polyfit_cached(t_ns: np.ndarray, x: np.ndarray, lo: np.ndarray, count: np.ndarray,
                    t_eval_ns: np.ndarray, h_ns: np.ndarray, order: int) -> np.ndarray:
    """:func:`_polyfit` for a few windows, with weights remembered per window layout.

    A window's weights depend only on its stamps relative to its evaluation stamp (with
    the half window and the order), so sensors on a steady clock repeat a few layouts and a
    live step computes no QR once they are known. The weights are those the block route
    computes for a window of that length, and they are applied alike, so windows of one
    length give the block route's results bit for bit; windows the block route pads to a
    longer one agree to rounding.
    """
    n_win = lo.shape[0]
    his = (lo + count).tolist()
    one_h = bool((h_ns == h_ns[0]).all())  # fit_windows: the half window of every window
    if one_h:
        tail = h_ns[:1].tobytes() + bytes([order])
        keys = [(t_ns[a:b] - t).tobytes() + tail
                for a, b, t in zip(lo.tolist(), his, t_eval_ns, strict=True)]
    else:
        keys = [(t_ns[a:b] - t).tobytes() + h.tobytes() + bytes([order])
                for a, b, t, h in zip(lo.tolist(), his, t_eval_ns, h_ns, strict=True)]
    found = [_WEIGHTS.get(k) for k in keys]
    missing = [i for i, g in enumerate(found) if g is None]
    _HIT_RATE[0] = 0.8 * _HIT_RATE[0] + 0.2 * (1.0 - len(missing) / n_win)
    if missing:
        if len(_WEIGHTS) + len(missing) > _CACHE_SIZE:
            _WEIGHTS.clear()
        for size in {int(count[i]) for i in missing}:  # one length per QR: no padding
            m = np.asarray([i for i in missing if count[i] == size])
            G, _ = _weights(t_ns, lo[m], count[m], t_eval_ns[m], h_ns[m], order)
            for row, i in enumerate(m.tolist()):
                found[i] = _WEIGHTS[keys[i]] = G[row].copy()
    sizes = {g.shape[1] for g in found}
    if len(sizes) == 1:
        windows = x[lo[:, None] + np.arange(sizes.pop())]
        return _apply(np.stack(found), windows) * (_scale(h_ns[:1]) if one_h else _scale(h_ns))
    out = np.empty((3, n_win, x.shape[1]))
    scale = _scale(h_ns)
    for i, g in enumerate(found):
        out[:, i] = (g @ x[lo[i]:lo[i] + g.shape[1]]) * scale[:, i]
    return out


def _polyfit_weighted(t_ns: np.ndarray, x: np.ndarray, lo: np.ndarray, count: np.ndarray,
                      t_eval_ns: np.ndarray, h_ns: np.ndarray, order: int, kernel: str,
                      to_kernel: float) -> np.ndarray:
    """:func:`_polyfit` with a weighted kernel: the normal equations of each block."""
    out = np.empty((3, lo.shape[0], x.shape[1]))
    per_block = max(1, _BLOCK_ELEMENTS // (int(count.max()) * (order + 1)))
    rows = np.arange(lo.shape[0])
    for block in np.array_split(rows, -(-rows.size // per_block)):
        n = count[block]
        j = np.arange(int(n.max()))
        mask = j < n[:, None]
        idx = np.where(mask, lo[block][:, None] + j, lo[block][:, None])
        h = h_ns[block]
        tau = np.where(mask, (t_ns[idx] - t_eval_ns[block][:, None]) / h[:, None], 0.0)
        out[:, block] = _weighted_block(tau, mask, x[idx], to_kernel, order,
                                        kernel) * _scale(h)
    return out


def _weighted_system(tau: np.ndarray, mask: np.ndarray, to_kernel: float | np.ndarray,
                     p: int, kernel: str) -> tuple[np.ndarray, np.ndarray]:
    r"""The normal equations of a block of weighted fits: ``A`` (b, p+1, p+1), ``P`` (b, p+1, l).

    :math:`V^T K V = A` is the Hankel matrix of the weighted moments
    :math:`S_k = \sum_i w_i \tau_i^k`, :math:`k = 0 .. 2p`, so it takes ``2p`` products
    and sums per sample instead of a :math:`(p + 1)^2` matrix product; the rows
    :math:`P_k = w \tau^k` (:math:`k \le p`) also give :math:`V^T K x = P x`. The powers
    of tau by repeated multiplication (``tau ** k`` costs a ``pow`` per element).
    ``to_kernel`` scales tau to the kernel's argument: a number, or (b, 1) per fit.
    """
    weight = kernel_weights(tau * to_kernel, kernel) * mask
    b = tau.shape[0]
    P = np.empty((b, p + 1, tau.shape[1]))                         # rows w tau^k
    P[:, 0] = weight
    for k in range(1, p + 1):
        np.multiply(P[:, k - 1], tau, out=P[:, k])
    S = np.empty((b, 2 * p + 1))
    S[:, :p + 1] = P.sum(axis=2)
    power = P[:, p]
    for k in range(p + 1, 2 * p + 1):
        power = power * tau
        S[:, k] = power.sum(axis=1)
    return S[:, np.arange(p + 1)[:, None] + np.arange(p + 1)], P


def _weighted_block(tau: np.ndarray, mask: np.ndarray, xw: np.ndarray,
                    to_kernel: float | np.ndarray, p: int, kernel: str) -> np.ndarray:
    r"""(3, b, C) unscaled coefficients c0, c1, c2 of the weighted fits of one block.

    Solves the normal equations :math:`(V^T K V) c = V^T K x` of :func:`_weighted_system`
    with ``V`` in the scaled time ``tau`` (|tau| <= 2 and ``p <= 5``: well conditioned, and
    a weighted fit is smooth in its data).
    """
    A, P = _weighted_system(tau, mask, to_kernel, p, kernel)
    coef = np.linalg.solve(A, P @ xw)                              # (b, p + 1, C)
    return np.moveaxis(coef[:, :3], 1, 0)


def fit_windows_each(t_ns: np.ndarray, x: np.ndarray, segment_start_ns: np.ndarray,
                     t_eval_ns: np.ndarray, window_ns: np.ndarray, lag_ns: np.ndarray,
                     order: int, kernel: str, floor_ns: int = NO_STAMP
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Weighted fits like :func:`fit_windows`, each evaluation stamp with its own window.

    ``window_ns`` and ``lag_ns`` are (M,) int64, one window and look-ahead per stamp;
    ``kernel`` is a weighted kernel (the normal-equation path of weighted fits). One call
    serves every window an adaptive estimator uses, so its cost per call does not grow with
    the number of windows. Problems are blocked by their sample count (sorted), so narrow
    and wide windows are not padded to one width; calls with few stamps (a live step) look
    their weights up instead (:func:`_weighted_cached`, at most :data:`_CACHED_WINDOWS`
    stamps). The route depends on the call's size only, and a remembered weight is the one
    it would compute, so the results of a call do not depend on what ran before it.
    """
    n_eval, n_ch = t_eval_ns.shape[0], x.shape[1]
    out = np.full((3, n_eval, n_ch), np.nan)
    n = t_ns.shape[0]
    p = order
    todo, lo, hi = _complete_windows(t_ns, segment_start_ns, t_eval_ns, window_ns, lag_ns, p,
                                     floor_ns)
    if todo.size == 0:
        return out[0], out[1], out[2]
    count = hi - lo
    h_ns = window_ns / 2
    h_s = h_ns * 1e-9
    to_kernel = h_ns / (window_ns - lag_ns)
    scale = np.stack([np.ones(n_eval), 1.0 / h_s, 2.0 / h_s**2])      # (3, M)
    if todo.size <= _CACHED_WINDOWS:    # by the call's size alone: no history in results
        out[:, todo] = _weighted_cached(t_ns, x, lo[todo], count[todo], t_eval_ns[todo],
                                        window_ns[todo], lag_ns[todo], p, kernel)
        out[:, todo] *= scale[:, todo][..., None]
        return out[0], out[1], out[2]
    todo = todo[np.argsort(count[todo], kind='stable')]

    i = 0
    while i < todo.size:
        width = int(count[todo[min(i + 63, todo.size - 1)]])         # widest of the next 64
        per_block = max(1, _BLOCK_ELEMENTS // (width * (p + 1)))
        block = todo[i:i + per_block]
        block = block[count[block] <= width]
        if block.size == 0:                                          # the sort keeps it > 0
            block = todo[i:i + 1]
            width = int(count[block[0]])
        i += block.size
        if width > n:          # fewer samples than the block's width: pad by index
            j = np.arange(width)
            mask = j < count[block][:, None]
            idx = np.where(mask, lo[block][:, None] + j, lo[block][:, None])
            t_win, x_win = t_ns[idx], x[idx]
        else:                  # contiguous windows: a strided view, clamped at the end
            first = np.minimum(lo[block], n - width)
            offset = (lo[block] - first)[:, None]
            j = np.arange(width)
            mask = (j >= offset) & (j < offset + count[block][:, None])
            t_win = sliding_window_view(t_ns, width)[first]
            x_win = sliding_window_view(x, width, axis=0)[first].swapaxes(1, 2)
        # samples outside the mask are real, finite neighbours: their weight is zeroed
        tau = (t_win - t_eval_ns[block][:, None]) / h_ns[block][:, None]
        out[:, block] = _weighted_block(tau, mask, x_win, to_kernel[block][:, None], p,
                                        kernel) * scale[:, block][..., None]
    return out[0], out[1], out[2]


def _weighted_cached(t_ns: np.ndarray, x: np.ndarray, lo: np.ndarray, count: np.ndarray,
                     t_eval_ns: np.ndarray, window_ns: np.ndarray, lag_ns: np.ndarray,
                     p: int, kernel: str) -> np.ndarray:
    """(3, M, C) unscaled c0, c1, c2 of :func:`fit_windows_each`'s fits, weights remembered.

    The weighted fit is linear in the data, ``c = G x`` with ``G`` the first three rows of
    :math:`(V^T K V)^{-1} V^T K` (:func:`_weighted_system`); ``G`` depends only on the
    window's stamps relative to its evaluation stamp, its width, look-ahead, order and
    kernel, so a live step on sensors with a steady clock looks it up instead of building
    and solving the normal equations (as :func:`_polyfit_cached` does for uniform fits).
    The results agree with the block route to rounding (``G`` is solved for, then applied).
    """
    tail = bytes([p]) + kernel.encode()
    his = (lo + count).tolist()
    keys = [(t_ns[a:b] - t).tobytes() + w.tobytes() + g.tobytes() + tail
            for a, b, t, w, g in zip(lo.tolist(), his, t_eval_ns, window_ns, lag_ns,
                                     strict=True)]
    found = [_WEIGHTS_EACH.get(k) for k in keys]
    missing = [i for i, g in enumerate(found) if g is None]
    if missing:
        if len(_WEIGHTS_EACH) + len(missing) > _CACHE_SIZE:
            _WEIGHTS_EACH.clear()
        for size in {int(count[i]) for i in missing}:  # one length per solve: no padding
            m = np.asarray([i for i in missing if count[i] == size])
            h = window_ns[m] / 2
            tau = (t_ns[lo[m][:, None] + np.arange(size)] - t_eval_ns[m][:, None]) / h[:, None]
            A, P = _weighted_system(tau, np.ones(tau.shape, bool),
                                    (h / (window_ns[m] - lag_ns[m]))[:, None], p, kernel)
            G = np.linalg.solve(A, P)[:, :3]                       # (b, 3, size)
            for row, i in enumerate(m.tolist()):
                found[i] = _WEIGHTS_EACH[keys[i]] = G[row].copy()
    out = np.empty((3, lo.shape[0], x.shape[1]))
    for size in set(count.tolist()):
        m = np.flatnonzero(count == size)
        windows = x[lo[m][:, None] + np.arange(size)]              # (b, size, C)
        out[:, m] = _apply(np.stack([found[i] for i in m.tolist()]), windows)
    return out


def estimate(t_ns: ArrayLike, x: ArrayLike, t_eval_ns: ArrayLike,
             filt: LocalPolyFilter | None = None,
             gaps: GapPolicy | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Estimate x, dx/dt and d2x/dt2 at ``t_eval_ns`` from one recorded stream.

    The same screening as the streaming estimator applies: bad samples are dropped (see
    :mod:`~ergorow_ros.estimation.screening`) and windows never span a gap.

    Parameters
    ----------
    t_ns : (N,) int
        Sample stamps in ns (arrival order; need not be clean).
    x : (N, C) float
        Sample values.
    t_eval_ns : (M,) int
        Stamps in ns at which to evaluate (for forces: the kinematic stamps).
    filt : LocalPolyFilter, optional
        Window, order and lag; default ``LocalPolyFilter()`` (0.2 s cubic, centred).
    gaps : GapPolicy, optional
        Gap rule; default ``GapPolicy()``.

    Returns
    -------
    (x, xd, xdd) : three (M, C) arrays in the units of x, x/s and x/s^2, NaN where the
        window ``[t + lag_s - window_s, t + lag_s]`` is not inside one gap-free segment.

    Examples
    --------
    >>> t = np.arange(0, 1_000_000_000, 10_000_000)  # 100 Hz for 1 s
    >>> q, qd, qdd = estimate(t, (2.0 * (t * 1e-9) ** 2)[:, None], np.array([500_000_000]))
    >>> [round(float(v[0, 0]), 9) for v in (q, qd, qdd)]
    [0.5, 2.0, 4.0]

    """
    filt = LocalPolyFilter() if filt is None else filt
    gaps = GapPolicy() if gaps is None else gaps
    t = as_stamps(t_ns)
    values = np.asarray(x, dtype=float)
    if values.ndim != 2 or values.shape[0] != t.shape[0]:
        raise ShapeError('x', f'({t.shape[0]}, C)', values.shape)
    screened, _ = screen(t, values, values.shape[1], ScreenState(), gaps)
    return fit_windows(screened.t_ns, screened.x, screened.segment_start_ns,
                       as_stamps(t_eval_ns, 't_eval_ns'), filt)
