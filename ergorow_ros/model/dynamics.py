r"""Equations of motion (1)-(5) of the paper: the ``paper`` torque formulation.

.. math::

    I(q)\ddot q = B(q, \dot q) + C(q) + Q_{ext} + A T, \qquad
    T = A^{-1} (I(q)\ddot q - B(q, \dot q) - C(q) - Q_{ext})

with the appendix inertia matrix I, the Christoffel vector B (derived from I, section 2.2),
gravity C(q) (appendix) and the external term Q_ext of equation (4). A is the map
F1 = T1 - T2, ..., F5 = T5 - T7, F6 = T6 - T8, F7 = T7, F8 = T8 of equation (4); the
matrix printed in (5) shows row 7 as (..., 0, 1, 1), which contradicts equation (4), whose
other rows it agrees with: we follow equation (4), T7 = F7.

Shapes: ``q, qd, qdd`` are ``(..., 8)``, forces ``(...)``; everything broadcasts.
"""

from __future__ import annotations

from collections.abc import Sequence
from enum import StrEnum

import numpy as np

from ergorow_ros.errors import ParameterError, ShapeError
from ergorow_ros.model import _generated, kernel
from ergorow_ros.model.equations import external_entries, gravity_entries, inertia_entries
from ergorow_ros.model.kinematics import check_forces, check_q
from ergorow_ros.model.params import SegmentParams, params_or_paper

A = np.array([
    [1, -1, 0, 0, 0, 0, 0, 0],
    [0, 1, -1, 0, 0, 0, 0, 0],
    [0, 0, 1, -1, 0, 0, 0, 0],
    [0, 0, 0, 1, -1, 0, 0, 0],
    [0, 0, 0, 0, 1, 0, -1, 0],
    [0, 0, 0, 0, 0, 1, 0, -1],
    [0, 0, 0, 0, 0, 0, 1, 0],
    [0, 0, 0, 0, 0, 0, 0, 1],
], dtype=float)
"""Joint-torque map of equation (4): F = A T + Q_ext."""

A_INV = np.array([
    [1, 1, 1, 1, 1, 0, 1, 0],
    [0, 1, 1, 1, 1, 0, 1, 0],
    [0, 0, 1, 1, 1, 0, 1, 0],
    [0, 0, 0, 1, 1, 0, 1, 0],
    [0, 0, 0, 0, 1, 0, 1, 0],
    [0, 0, 0, 0, 0, 1, 0, 1],
    [0, 0, 0, 0, 0, 0, 1, 0],
    [0, 0, 0, 0, 0, 0, 0, 1],
], dtype=float)
"""Inverse of :data:`A` (equation 5 with row 7 corrected to follow equation 4)."""

TORQUE_NAMES: tuple[str, ...] = (
    'ankle_x', 'knee_x', 'lumbosacral_x', 'thoracolumbar_x',
    'shoulder_x', 'shoulder_z', 'elbow_x', 'elbow_z',
)
"""Names of T1..T8 on the ``joint_torques`` topic."""

_BLOCK = 4096
"""Samples per kernel call: keeps the temporaries of the fused kernel in cache."""


class Representation(StrEnum):
    """Segment representation of the paper: full 3D arms or sagittal 2D (q6 = q8 = 0)."""

    THREE_D = '3d'
    TWO_D = '2d'


def inertia_matrix(q: np.ndarray, params: SegmentParams | None = None) -> np.ndarray:
    """Symmetric positive definite inertia matrix I(q) of the appendix, shape ``(..., 8, 8)``."""
    q = check_q(q)
    p = params_or_paper(params)
    qs = [q[..., k] for k in range(8)]
    entries = inertia_entries(qs, p.m, p.r, p.l, p.inertia, np.sin, np.cos)
    out = np.zeros((*q.shape, 8))
    for (i, j), value in entries.items():
        out[..., i - 1, j - 1] = value
        out[..., j - 1, i - 1] = value
    return out


def coriolis(q: np.ndarray, qd: np.ndarray,
             params: SegmentParams | None = None) -> np.ndarray:
    """Coriolis/centrifugal vector B(q, qd), shape ``(..., 8)``.

    B_k = - sum_ij qd_i (dI_ik/dq_j - 1/2 dI_ij/dq_k) qd_j (section 2.2), evaluated by code
    generated symbolically from :func:`inertia_matrix` (no numerical differentiation).
    """
    q, qd = _broadcast_states((q, 'q'), (qd, 'qd'))
    p = params_or_paper(params)
    rows = _generated.coriolis_vector(np.moveaxis(q, -1, 0), np.moveaxis(qd, -1, 0),
                                      p.m, p.r, p.l)
    return _stack_rows(rows, q.shape[:-1])


def gravity(q: np.ndarray, params: SegmentParams | None = None) -> np.ndarray:
    """Gravity vector C(q) = -[sum_i m_i g dz_i/dq_k]_k of the appendix, shape ``(..., 8)``."""
    q = check_q(q)
    p = params_or_paper(params)
    entries = gravity_entries(np.moveaxis(q, -1, 0), p.m, p.r, p.l, p.g, np.sin, np.cos)
    return _stack_rows(entries, q.shape[:-1])


def _stack_rows(rows: dict[int, np.ndarray] | tuple, shape: tuple[int, ...]) -> np.ndarray:
    """Stack eight row expressions (dict with 1-based keys or tuple) to ``(*shape, 8)``."""
    out = np.zeros((*shape, 8))
    items = rows.items() if isinstance(rows, dict) else enumerate(rows, start=1)
    for k, value in items:
        out[..., k - 1] = value
    return out


def external_term(q: np.ndarray, seat_fz: np.ndarray | float, handle_fy: np.ndarray | float,
                  handle_fz: np.ndarray | float,
                  params: SegmentParams | None = None) -> np.ndarray:
    """External generalised-force term Q_ext of equation (4), shape ``(..., 8)``.

    Q_ext = [0, -d F_seat, d F_seat, 0, 0, 0, y7 F7z - z7 F7y, 0] with
    d = l2 cos q2 - l1 cos q1 and the hand (x7, y7, z7) from the forward kinematics.
    ``seat_fz`` is the vertical seat force on the ischia, ``handle_fy``, ``handle_fz`` the
    handle force (F7y, F7z) in the topic convention, the force of the rower on the handle
    (F7y < 0 while pulling), all in N. It enters as printed: the paper calls it the force
    on the hands but its data are the rower's force on the handle (design brief section 1),
    so this term reproduces the published numbers, sign inconsistency included; the
    physical formulations apply the reaction on the hands
    (:func:`~ergorow_ros.model.newton_euler.joint_loads`).
    """
    q = check_q(q)
    p = params_or_paper(params)
    shape = q.shape[:-1]
    fs, fy, fz = check_forces(seat_fz, handle_fy, handle_fz, shape)
    entries = external_entries(np.moveaxis(q, -1, 0), p.l, fs, fy, fz, np.sin, np.cos)
    return _stack_rows(entries, shape)


def _broadcast_states(*arrays: tuple[np.ndarray, str]) -> list[np.ndarray]:
    checked = [check_q(a, name) for a, name in arrays]
    if all(a.shape == checked[0].shape for a in checked):
        return checked
    try:
        shape = np.broadcast_shapes(*(a.shape for a in checked))
    except ValueError:
        names = ', '.join(name for _, name in arrays)
        raise ShapeError(names, 'broadcastable to one (..., 8)',
                         tuple(a.shape for a in checked)) from None
    return [np.broadcast_to(a, shape) for a in checked]


def generalized_forces(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                       params: SegmentParams | None = None) -> np.ndarray:
    """Left-hand side of equation (4): F = I(q) qdd - B(q, qd) - C(q), shape ``(..., 8)``."""
    q, qd, qdd = _broadcast_states((q, 'q'), (qd, 'qd'), (qdd, 'qdd'))
    p = params_or_paper(params)
    inertial = np.einsum('...ij,...j->...i', inertia_matrix(q, p), qdd)
    return inertial - coriolis(q, qd, p) - gravity(q, p)


def paper_torques(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                  seat_fz: np.ndarray | float, handle_fy: np.ndarray | float,
                  handle_fz: np.ndarray | float, params: SegmentParams | None = None,
                  representation: Representation | str = Representation.THREE_D
                  ) -> np.ndarray:
    """Joint torques T1..T8 of the paper's inverse dynamics, equation (5), in N m.

    Parameters
    ----------
    q, qd, qdd : (..., 8) generalised coordinates (rad), rates (rad/s), accelerations
        (rad/s^2).
    seat_fz, handle_fy, handle_fz : (...) seat force F_seat and handle force (F7y, F7z) in N.
    params : segment parameters; default Tables 1 and 2 with g = 9.81 m/s^2.
    representation : ``'3d'`` (default) or ``'2d'``; the sagittal representation sets
        q6 = q8 = 0 with their rates and accelerations, keeps the six sagittal equations and
        reports T6 = T8 = 0.

    Returns
    -------
    (..., 8) array T1 ankle, T2 knee, T3 lumbo-sacral, T4 thoraco-lumbar, T5 shoulder (x),
    T6 shoulder (z), T7 elbow (x), T8 elbow (z).

    Examples
    --------
    At rest with the forearms hanging vertically (q7 = 0) and no external force, the
    forearms' weight has no moment about the elbow, so T7 vanishes:

    >>> import numpy as np
    >>> q = np.radians([118.2, 73.4, 75.8, 75.8, 0.0, 0.0, 0.0, 0.0])
    >>> T = paper_torques(q, np.zeros(8), np.zeros(8), 0.0, 0.0, 0.0)
    >>> bool(abs(T[6]) < 1e-12)
    True

    """
    q, qd, qdd = _broadcast_states((q, 'q'), (qd, 'qd'), (qdd, 'qdd'))
    p = params_or_paper(params)
    rep = check_representation(representation)
    shape = q.shape[:-1]
    forces = [f.reshape(-1) for f in check_forces(seat_fz, handle_fy, handle_fz, shape)]
    states = [np.ascontiguousarray(a.reshape(-1, 8).T) for a in (q, qd, qdd)]
    if rep is Representation.TWO_D:
        for rows in states:
            rows[[5, 7]] = 0.0
    n = states[0].shape[1]
    T = np.empty((8, n))
    for lo in range(0, n, _BLOCK):
        sl = slice(lo, lo + _BLOCK)
        F = kernel.paper_rhs(*(a[:, sl] for a in states), *(f[sl] for f in forces), p)
        _solve_a(F, T[:, sl])
    if rep is Representation.TWO_D:
        T[[5, 7]] = 0.0
    return T.T.reshape(*shape, 8)


def _solve_a(F: Sequence[np.ndarray], T: np.ndarray) -> None:
    """T = A^-1 F by back-substitution of equation (4), written into the rows of ``T``.

    Equivalent to ``A_INV @ F`` but a NaN (a missing force) reaches only the torques that
    depend on it: a NaN seat force (rows 2, 3) leaves T4..T8 intact, a NaN handle force
    (row 7) leaves T6 and T8 intact.
    """
    T[7] = F[7]
    T[6] = F[6]
    T[5] = F[5] + T[7]
    T[4] = F[4] + T[6]
    T[3] = F[3] + T[4]
    T[2] = F[2] + T[3]
    T[1] = F[1] + T[2]
    T[0] = F[0] + T[1]


def forward_dynamics(q: np.ndarray, qd: np.ndarray, torques: np.ndarray,
                     seat_fz: np.ndarray | float, handle_fy: np.ndarray | float,
                     handle_fz: np.ndarray | float,
                     params: SegmentParams | None = None) -> np.ndarray:
    """Accelerations from torques, equation (1): qdd = I^-1 (B + C + Q_ext + A T).

    The inverse of :func:`paper_torques` (3D representation), shape ``(..., 8)``.
    """
    q, qd, torques = _broadcast_states((q, 'q'), (qd, 'qd'), (torques, 'torques'))
    p = params_or_paper(params)
    rhs = (coriolis(q, qd, p) + gravity(q, p)
           + external_term(q, seat_fz, handle_fy, handle_fz, p) + torques @ A.T)
    return np.linalg.solve(inertia_matrix(q, p), rhs[..., None])[..., 0]


def check_representation(value: str) -> Representation:
    """Parse a representation name, raising :class:`ParameterError` for unknown ones."""
    try:
        return Representation(value)
    except ValueError:
        raise ParameterError('representation', value,
                             f'must be one of {[r.value for r in Representation]}') from None
