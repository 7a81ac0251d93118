r"""Full open-chain kinematics of the rower, shared by the Newton-Euler and virtual-work routes.

Unlike the seat-simplified equation (2), the hip keeps its height
:math:`z_{hip} = l_1 \sin q_1 - l_2 \sin q_2`, which then enters the pelvis, trunk and arm
positions. Every point is a linear combination of six link unit vectors

.. math::

    u_k = (0, \cos q_k, \sin q_k)\ (k = 1..4), \quad
    u_5 = u(q_5, q_6), \quad u_6 = u(q_7, q_8), \quad
    u(p, a) = (\sin p \sin a, \sin p \cos a, -\cos p),

knee = l1 u1, hip = knee - l2 u2, lumbar = hip + l3 u3, shoulder = lumbar + l4 u4,
elbow = shoulder + l5 u5, hand = elbow + l6 u6, and the centres of mass sit at the
equation (2) offsets r_i from the same joints (the thigh's from the knee, along -u2).

Segment orientations: the sagittal segments are rotated by q_k about x, so
omega_k = qd_k e_x. An arm segment with polar/azimuth angles (p, a) has the orientation
R = Rz(-a) Rx(p) (body axes e1 = (cos a, -sin a, 0), e2, e3 = -u), hence
omega = pd e1 - ad e_z. The left arm is the right one evaluated at the mirrored coordinates
(q6, q8) -> (-q6, -q8) (:func:`mirror_coordinates`): its points are (-x, y, z) of the right
ones and its angular velocity is (wx, -wy, -wz).

Inertia tensors (about the centre of mass, world frame): I_k times the identity for the
sagittal segments (only I_xx enters, omega being along the principal axis x), and
``I_flex e1 e1^T + I_az (1 - e1 e1^T)``, i.e. diag(I5, I6, I6) in the body frame, for the
upper arms (I7, I8 for the forearms). That is the only tensor whose rotational energy is the
Lagrangian's 1/2 (I5 qd5^2 + I6 qd6^2) for every posture; it is a physical rigid body when
I5 <= 2 I6.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ergorow_ros.errors import ShapeError
from ergorow_ros.model.kinematics import check_q
from ergorow_ros.model.params import SegmentParams

N_POINTS = 13
"""Rows of the point table: seven joints (ankle..hand) then the six centres of mass."""

E_X = np.array([1.0, 0.0, 0.0])
E_Z = np.array([0.0, 0.0, 1.0])


def mirror_coordinates(x: np.ndarray) -> np.ndarray:
    """Return q (or qd, qdd) with the azimuths q6, q8 negated: the left arm's coordinates."""
    out = np.array(x, dtype=float, copy=True)
    out[..., [5, 7]] *= -1.0
    return out


def check_state(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> list[np.ndarray]:
    """Return q, qd, qdd as float arrays broadcast to one shape ``(..., 8)``."""
    arrays = [check_q(q, 'q'), check_q(qd, 'qd'), check_q(qdd, 'qdd')]
    if arrays[0].shape == arrays[1].shape == arrays[2].shape:
        return arrays
    try:
        shape = np.broadcast_shapes(*(a.shape for a in arrays))
    except ValueError:
        raise ShapeError('q, qd, qdd', 'broadcastable to one (..., 8)',
                         tuple(a.shape for a in arrays)) from None
    return [np.broadcast_to(a, shape) for a in arrays]


def point_coefficients(p: SegmentParams) -> np.ndarray:
    """Table C (13, 6): point_n = sum_k C[n, k] u_k; rows ankle..hand, then com1..com6."""
    sign = np.array([1.0, -1.0, 1.0, 1.0, 1.0, 1.0])
    C = np.zeros((N_POINTS, 6))
    for i in range(6):
        C[i + 1] = C[i]
        C[i + 1, i] = sign[i] * p.l[i]
        C[7 + i] = C[i]
        C[7 + i, i] = sign[i] * p.r[i]
    return C


def _links(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Link unit vectors u (..., 6, 3) and their derivatives du/dq (..., 6, 3, 8)."""
    c, s = np.cos(q), np.sin(q)
    zero = np.zeros(q.shape[:-1])
    u = np.zeros((*q.shape[:-1], 6, 3))
    du = np.zeros((*q.shape[:-1], 6, 3, 8))
    for k in range(4):
        u[..., k, :] = np.stack([zero, c[..., k], s[..., k]], axis=-1)
        du[..., k, :, k] = np.stack([zero, -s[..., k], c[..., k]], axis=-1)
    for k, (ip, ia) in ((4, (4, 5)), (5, (6, 7))):
        sp, cp, sa, ca = s[..., ip], c[..., ip], s[..., ia], c[..., ia]
        u[..., k, :] = np.stack([sp * sa, sp * ca, -cp], axis=-1)
        du[..., k, :, ip] = np.stack([cp * sa, cp * ca, sp], axis=-1)
        du[..., k, :, ia] = np.stack([sp * ca, -sp * sa, zero], axis=-1)
    return u, du


def _link_convective(q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """Convective accelerations sum_ij d2u/dq_i dq_j qd_i qd_j of the links, (..., 6, 3)."""
    c, s = np.cos(q), np.sin(q)
    zero = np.zeros(q.shape[:-1])
    out = np.zeros((*q.shape[:-1], 6, 3))
    for k in range(4):
        out[..., k, :] = -qd[..., k, None] ** 2 * np.stack([zero, c[..., k], s[..., k]], -1)
    for k, (ip, ia) in ((4, (4, 5)), (5, (6, 7))):
        sp, cp, sa, ca = s[..., ip], c[..., ip], s[..., ia], c[..., ia]
        pd, ad = qd[..., ip, None], qd[..., ia, None]
        u_pp = np.stack([-sp * sa, -sp * ca, cp], axis=-1)
        u_pa = np.stack([cp * ca, -cp * sa, zero], axis=-1)
        u_aa = np.stack([-sp * sa, -sp * ca, zero], axis=-1)
        out[..., k, :] = u_pp * pd**2 + 2.0 * u_pa * pd * ad + u_aa * ad**2
    return out


def point_jacobians(q: np.ndarray, p: SegmentParams) -> np.ndarray:
    """Jacobians d(point)/dq of the 13 points (joints, then CoMs), shape ``(..., 13, 3, 8)``."""
    _, du = _links(check_q(q))
    flat = point_coefficients(p) @ du.reshape(*du.shape[:-3], 6, 24)
    return flat.reshape(*du.shape[:-3], N_POINTS, 3, 8)


def point_convective(q: np.ndarray, qd: np.ndarray, p: SegmentParams) -> np.ndarray:
    """Convective accelerations (dJ/dt) qd of the 13 points, shape ``(..., 13, 3)``."""
    q, qd, _ = check_state(q, qd, qd)
    return point_coefficients(p) @ _link_convective(q, qd)


def angular_jacobians(q: np.ndarray) -> np.ndarray:
    """W (..., 6, 3, 8) with omega_i = W_i qd for the six (right-side) segments."""
    q = check_q(q)
    W = np.zeros((*q.shape[:-1], 6, 3, 8))
    for k in range(4):
        W[..., k, :, k] = E_X
    for k, (ip, ia) in ((4, (4, 5)), (5, (6, 7))):
        W[..., k, :, ip] = _flexion_axis(q[..., ia])
        W[..., k, :, ia] = -E_Z
    return W


def _flexion_axis(azimuth: np.ndarray) -> np.ndarray:
    """Body axis e1 = (cos a, -sin a, 0) of an arm segment, shape ``(..., 3)``."""
    return np.stack([np.cos(azimuth), -np.sin(azimuth), np.zeros_like(azimuth)], axis=-1)


def inertia_tensors(q: np.ndarray, p: SegmentParams) -> np.ndarray:
    """World-frame inertia tensors about the CoMs, both arms together, ``(..., 6, 3, 3)``.

    Sagittal segments: I_k times the identity. Arm segments: diag(I_flex, I_az, I_az) in the
    body frame (e1, e2, e3), i.e. ``I_az 1 + (I_flex - I_az) e1 e1^T``; halve them per arm.
    """
    q = check_q(q)
    J = np.zeros((*q.shape[:-1], 6, 3, 3))
    eye = np.eye(3)
    for k in range(4):
        J[..., k, :, :] = p.inertia[k] * eye
    for k, ia in ((4, 5), (5, 7)):
        i_flex, i_az = p.inertia[4 + 2 * (k - 4)], p.inertia[5 + 2 * (k - 4)]
        e1 = _flexion_axis(q[..., ia])
        J[..., k, :, :] = i_az * eye + (i_flex - i_az) * e1[..., :, None] * e1[..., None, :]
    return J


def _apply(D: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Contract a Jacobian stack (..., k, 3, 8) with rates (..., 8): (..., k, 3)."""
    return (D @ x[..., None, :, None])[..., 0]


@dataclass(frozen=True)
class ChainState:
    """Positions, velocities and accelerations of the right-side open chain.

    Attributes
    ----------
    points, velocities, accelerations : (..., 13, 3) in m, m/s, m/s^2; rows ankle, knee,
        hip, lumbar, shoulder, elbow, hand, then the CoMs of segments 1..6.
    omega, alpha : (..., 6, 3) segment angular velocities (rad/s) and accelerations (rad/s^2).

    """

    points: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    omega: np.ndarray
    alpha: np.ndarray


def chain_state(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                p: SegmentParams) -> ChainState:
    """Analytic open-chain kinematics of the right side from q, qd, qdd of shape (..., 8).

    Pass mirrored coordinates (:func:`mirror_coordinates`) to get the left arm.

    Notes
    -----
    Point accelerations are J qdd plus the convective terms of the link vectors; the arm
    angular accelerations are alpha = pdd e1 + pd ad de1/da - add e_z (no Python loop over
    samples).

    """
    q, qd, qdd = check_state(q, qd, qdd)
    C = point_coefficients(p)
    u, du = _links(q)
    link_vel = _apply(du, qd)
    link_acc = _apply(du, qdd) + _link_convective(q, qd)
    W = angular_jacobians(q)
    omega, alpha = _apply(W, qd), _apply(W, qdd)
    for k, (ip, ia) in ((4, (4, 5)), (5, (6, 7))):
        a = q[..., ia]
        de1 = np.stack([-np.sin(a), -np.cos(a), np.zeros_like(a)], axis=-1)
        alpha[..., k, :] += (qd[..., ip] * qd[..., ia])[..., None] * de1
    return ChainState(points=C @ u, velocities=C @ link_vel, accelerations=C @ link_acc,
                      omega=omega, alpha=alpha)
