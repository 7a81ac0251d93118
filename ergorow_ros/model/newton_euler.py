r"""Net joint moments and reaction forces by recursive Newton-Euler (design brief section 3).

Top-down from the hands on the full open chain of :mod:`ergorow_ros.model.open_chain`
(hip height kept, not the seat-simplified equation 2):

* the handle pulls the hands with the reaction of the rower's force on it (design brief
  section 1: the ``handle/wrench`` topic carries the force of the rower ON the handle,
  (0, F7y, F7z), F7y < 0 while pulling), so -(0, F7y, F7z) / 2 acts at each hand: the right
  one at the forward-kinematics hand point, the left one at its mirror image (x -> -x);
* each arm is its own chain (mass m5/2, m6/2 and half the arm inertia tensors), so the
  shoulder and elbow loads come per side, the left being the mirror image of the right for
  a symmetric motion: force (-Fx, Fy, Fz), moment (Mx, -My, -Mz);
* trunk, pelvis and legs are one sagittal chain; the legs are combined, both shanks and both
  thighs as one body each with the masses of Table 1 (as the paper does);
* the seat force (0, 0, F_seat) acts on the pelvis at the hip point;
* the feet are massless and fixed to the stretcher, so the ankle load is what the
  stretcher must provide (:func:`stretcher_residual`).

For every segment, with centre of mass c, joint point P towards the ankle, children joints
P_c transmitting (F_c, M_c) and external forces F_e at x_e:

.. math::

    F_P = m (a_c - g) + \sum F_c - \sum F_e, \\
    M_P = J\alpha + \omega \times J\omega + (c - P) \times m (a_c - g)
          + \sum [M_c + (P_c - P) \times F_c] - \sum (x_e - P) \times F_e .

Conventions: frame ``ergometer``; (F_P, M_P) is the load exerted ON the segment farther from
the ankle (towards the hands) BY the one nearer to it, about the joint point; at the ankle
it is the load of the foot/stretcher on the shanks. The x components then have the signs of
the paper's T1..T5, T7 (equation 4: segment k receives +T_k and -T_{k+1}).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ergorow_ros.errors import ShapeError
from ergorow_ros.model import ne_kernel
from ergorow_ros.model.kinematics import check_forces
from ergorow_ros.model.open_chain import (
    ChainState,
    angular_jacobians,
    chain_state,
    check_state,
    inertia_tensors,
    mirror_coordinates,
)
from ergorow_ros.model.params import SegmentParams, params_or_paper

NE_JOINTS: tuple[str, ...] = (
    'ankle', 'knee', 'hip', 'lumbar',
    'shoulder_right', 'elbow_right', 'shoulder_left', 'elbow_left',
)
"""Joints of :class:`JointLoads`, in this order on axis -2."""

_BLOCK = 4096
"""Rows per kernel call: keeps the temporaries in cache (as ``dynamics.paper_torques``)."""

MIRROR_RATES = np.array([1.0, 1.0, 1.0, 1.0, 1.0, -1.0, 1.0, -1.0])
"""d(mirrored qd)/d(qd): the left arm's coordinate rates are the right ones with qd6, qd8
negated."""


@dataclass(frozen=True)
class JointLoads:
    """Newton-Euler joint loads for samples of shape ``(...)``, joints :data:`NE_JOINTS`.

    Attributes
    ----------
    moments : (..., 8, 3) net joint moments in N m, about the joint points.
    forces : (..., 8, 3) joint reaction forces in N.
    points : (..., 8, 3) joint positions in m (both shoulders at the one shoulder point).
    relative_omega : (..., 8, 3) angular velocity of the distal segment relative to the
        proximal one (the ground for the ankle) in rad/s.

    """

    moments: np.ndarray
    forces: np.ndarray
    points: np.ndarray
    relative_omega: np.ndarray

    @property
    def flexion(self) -> np.ndarray:
        """Flexion-extension moments M_x in N m, shape ``(..., 8)``."""
        return self.moments[..., 0]

    @property
    def out_of_plane(self) -> np.ndarray:
        """Out-of-plane moment components (M_y, M_z) in N m, shape ``(..., 8, 2)``."""
        return self.moments[..., 1:]

    @property
    def lateral_force(self) -> np.ndarray:
        """Out-of-plane (lateral, x) reaction force in N, shape ``(..., 8)``."""
        return self.forces[..., 0]

    @property
    def sagittal_force(self) -> np.ndarray:
        """In-plane reaction force components (F_y, F_z) in N, shape ``(..., 8, 2)``."""
        return self.forces[..., 1:]

    @property
    def powers(self) -> np.ndarray:
        """Joint powers M . (omega_distal - omega_proximal) in W, shape ``(..., 8)``."""
        return np.einsum('...ji,...ji->...j', self.moments, self.relative_omega)

    def paper_layout(self) -> np.ndarray:
        """The moments arranged like T1..T8 (``TORQUE_NAMES``), shape ``(..., 8)``.

        Ankle, knee, hip, lumbar x-moments; shoulder and elbow x-moments summed over the two
        arms; for the z slots the sum of each arm's moment about its own azimuth axis
        (-z for the right arm, +z for the left), M_z,left - M_z,right, which is the paper's
        sense of q6 and q8. With planar arms (q6 = q8 = 0) this equals
        :func:`~ergorow_ros.model.virtual_work.virtual_work_torques`; the z slots equal T6,
        T8 of the virtual-work route in 3D too.
        """
        m = self.moments
        return np.stack([
            m[..., 0, 0], m[..., 1, 0], m[..., 2, 0], m[..., 3, 0],
            m[..., 4, 0] + m[..., 6, 0], m[..., 6, 2] - m[..., 4, 2],
            m[..., 5, 0] + m[..., 7, 0], m[..., 7, 2] - m[..., 5, 2],
        ], axis=-1)


def hand_reaction(handle_fy: np.ndarray, handle_fz: np.ndarray) -> np.ndarray:
    """Force of the handle on ONE hand, -(0, F7y, F7z) / 2, shape ``(..., 3)``, in N.

    ``handle_fy``, ``handle_fz`` are the rower's force on the handle (topic convention,
    design brief section 1); the chain pulls the hands towards the flywheel (+y) in the drive.

    >>> hand_reaction(np.array(-900.0), np.array(-80.0)).tolist()
    [0.0, 450.0, 40.0]
    """
    fy, fz = np.asarray(handle_fy, dtype=float), np.asarray(handle_fz, dtype=float)
    return 0.5 * np.stack([np.zeros_like(fy), -fy, -fz], axis=-1)


def _segment_load(state: ChainState, J: np.ndarray, k: int, mass: float,
                  scale: float, g_vec: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return m (a - g), J alpha + omega x J omega and the CoM of segment k (0-based)."""
    com = state.points[..., 7 + k, :]
    f = mass * (state.accelerations[..., 7 + k, :] - g_vec)
    w, a = state.omega[..., k, :], state.alpha[..., k, :]
    Jk = scale * J[..., k, :, :]
    n = (Jk @ a[..., None])[..., 0] + np.cross(w, (Jk @ w[..., None])[..., 0])
    return f, n, com


def _arm(state: ChainState, J: np.ndarray, p: SegmentParams, hand_force: np.ndarray,
         g_vec: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Elbow and shoulder (force, moment) of one arm carrying ``hand_force`` at its hand."""
    S, E, H = (state.points[..., i, :] for i in (4, 5, 6))
    f6, n6, c6 = _segment_load(state, J, 5, 0.5 * p.m[5], 0.5, g_vec)
    F_el = f6 - hand_force
    M_el = n6 + np.cross(c6 - E, f6) - np.cross(H - E, hand_force)
    f5, n5, c5 = _segment_load(state, J, 4, 0.5 * p.m[4], 0.5, g_vec)
    F_sh = f5 + F_el
    M_sh = n5 + np.cross(c5 - S, f5) + M_el + np.cross(E - S, F_el)
    return F_el, M_el, F_sh, M_sh


def joint_loads(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                seat_fz: np.ndarray | float, handle_fy: np.ndarray | float,
                handle_fz: np.ndarray | float,
                params: SegmentParams | None = None) -> JointLoads:
    """Net joint moments and reaction forces of the rower by recursive Newton-Euler.

    Parameters
    ----------
    q, qd, qdd : (..., 8) generalised coordinates (rad), rates (rad/s), accelerations
        (rad/s^2); the angular velocities and accelerations of the segments follow from
        them analytically (:func:`~ergorow_ros.model.open_chain.chain_state`).
    seat_fz, handle_fy, handle_fz : (...) F_seat (the seat's upward force on the pelvis) and
        the force (F7y, F7z) of the rower ON the handle in N, the topic convention of
        :func:`~ergorow_ros.model.dynamics.paper_torques` (F7y < 0 while pulling); its
        reaction, -(0, F7y, F7z) / 2, acts at each hand.
    params : segment parameters; default Tables 1 and 2 with g = 9.81 m/s^2.

    Returns
    -------
    JointLoads
        Moments, forces, joint points and relative angular velocities for :data:`NE_JOINTS`.

    See Also
    --------
    joint_loads_chain : the same recursion on the general open-chain state (the reference
        this one is checked against, to rounding; it is checked against Pinocchio).

    Notes
    -----
    Evaluated by :mod:`~ergorow_ros.model.ne_kernel` in blocks of 4096 rows: one arm and
    its mirror image, planar sagittal loads, closed-form arm inertia terms; when the arms
    are planar in every row (q6 = q8 = 0 with their rates), without the terms that vanish.

    Examples
    --------
    Standing still with the whole body vertical above the ankle and no external force, the
    ankle carries the whole weight and no moment:

    >>> import numpy as np
    >>> from ergorow_ros.model.params import paper_params
    >>> q = np.radians([90.0, 270.0, 90.0, 90.0, 180.0, 0.0, 180.0, 0.0])
    >>> loads = joint_loads(q, np.zeros(8), np.zeros(8), 0.0, 0.0, 0.0)
    >>> bool(np.isclose(loads.forces[0, 2], 9.81 * paper_params().total_mass))
    True
    >>> bool(np.allclose(loads.moments[0], 0.0))
    True

    """
    q, qd, qdd = check_state(q, qd, qdd)
    p = params_or_paper(params)
    shape = q.shape[:-1]
    forces = [f.reshape(-1) for f in check_forces(seat_fz, handle_fy, handle_fz, shape)]
    states = [a.reshape(-1, 8) for a in (q, qd, qdd)]
    n = states[0].shape[0]
    planar = ne_kernel.is_planar(*(a.T for a in states))
    kernel, zeros = ((ne_kernel.loads_rows_planar, ne_kernel.UNWRITTEN_PLANAR) if planar
                     else (ne_kernel.loads_rows, ne_kernel.UNWRITTEN))
    if n <= _BLOCK:  # one block (a node's step): rows transposed once, zeros from calloc
        out = np.zeros((4, 8, 3, n))
        kernel(*(np.ascontiguousarray(a.T) for a in states), *forces, p, out)
    else:  # each block's rows into one buffer, reused (stays in cache); no memset of out
        out = np.empty((4, 8, 3, n))
        out.reshape(96, n)[zeros] = 0.0
        rows = np.empty((3, 8, _BLOCK))
        for lo in range(0, n, _BLOCK):
            sl = slice(lo, lo + _BLOCK)
            block = rows[:, :, :len(states[0][sl])]
            for a, b in zip(states, block, strict=True):
                np.copyto(b, a[sl].T)
            kernel(*block, *(f[sl] for f in forces), p, out[..., sl])
    return JointLoads(*(np.moveaxis(out[k], -1, 0).reshape(*shape, 8, 3) for k in range(4)))


def joint_loads_chain(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                      seat_fz: np.ndarray | float, handle_fy: np.ndarray | float,
                      handle_fz: np.ndarray | float,
                      params: SegmentParams | None = None) -> JointLoads:
    """:func:`joint_loads` on the general open-chain state, both arms evaluated.

    Built on :func:`~ergorow_ros.model.open_chain.chain_state` and the inertia tensors of
    :mod:`~ergorow_ros.model.open_chain` (stacked 3-vectors, numpy cross products); slower
    than :func:`joint_loads`, which it checks. Same parameters and result.
    """
    q, qd, qdd = check_state(q, qd, qdd)
    p = params_or_paper(params)
    shape = q.shape[:-1]
    fs, fy, fz = check_forces(seat_fz, handle_fy, handle_fz, shape)
    zero = np.zeros(shape)
    hand_force = hand_reaction(fy, fz)
    seat_force = np.stack([zero, zero, fs], axis=-1)
    g_vec = np.array([0.0, 0.0, -p.g])

    right = chain_state(q, qd, qdd, p)
    ql, qdl, qddl = (mirror_coordinates(x) for x in (q, qd, qdd))
    left = chain_state(ql, qdl, qddl, p)
    J_right, J_left = inertia_tensors(q, p), inertia_tensors(ql, p)
    F_elr, M_elr, F_shr, M_shr = _arm(right, J_right, p, hand_force, g_vec)
    F_ell, M_ell, F_shl, M_shl = _arm(left, J_left, p, hand_force, g_vec)

    F, M = F_shr + F_shl, M_shr + M_shl
    child = right.points[..., 4, :]
    sagittal = {}
    for k in (3, 2, 1, 0):
        P = right.points[..., k, :]
        f, n, c = _segment_load(right, J_right, k, p.m[k], 1.0, g_vec)
        M = n + np.cross(c - P, f) + M + np.cross(child - P, F)
        F = f + F - (seat_force if k == 2 else 0.0)
        sagittal[k] = (F, M)
        child = P

    w_r, w_l = right.omega, left.omega
    relative = [w_r[..., 0, :], w_r[..., 1, :] - w_r[..., 0, :],
                w_r[..., 2, :] - w_r[..., 1, :], w_r[..., 3, :] - w_r[..., 2, :],
                w_r[..., 4, :] - w_r[..., 3, :], w_r[..., 5, :] - w_r[..., 4, :],
                w_l[..., 4, :] - w_r[..., 3, :], w_l[..., 5, :] - w_l[..., 4, :]]
    pts_r, pts_l = right.points, left.points
    return JointLoads(
        moments=np.stack([*(sagittal[k][1] for k in range(4)), M_shr, M_elr, M_shl, M_ell],
                         axis=-2),
        forces=np.stack([*(sagittal[k][0] for k in range(4)), F_shr, F_elr, F_shl, F_ell],
                        axis=-2),
        points=np.stack([*(pts_r[..., k, :] for k in range(6)), pts_l[..., 4, :],
                         pts_l[..., 5, :]], axis=-2),
        relative_omega=np.stack(relative, axis=-2),
    )


def generalized_from_loads(loads: JointLoads, q: np.ndarray) -> np.ndarray:
    """Project the joint moments on the generalised coordinates: Q_k = sum_j M_j . dw_j/dqd_k.

    ``w_j`` is the relative angular velocity of joint j (:attr:`JointLoads.relative_omega`),
    linear in qd; the reaction forces do no work at ideal joints. The result equals
    :func:`~ergorow_ros.model.virtual_work.joint_generalized_forces` (= A T) in 3D.

    Returns
    -------
    (..., 8) generalised forces in N m.

    """
    q = check_state(q, q, q)[0]
    W_r = angular_jacobians(q)
    W_l = angular_jacobians(mirror_coordinates(q)) * MIRROR_RATES
    segment = [W_r[..., k, :, :] for k in range(6)] + [W_l[..., 4, :, :], W_l[..., 5, :, :]]
    ground = np.zeros_like(segment[0])
    # (distal, proximal) segments of each joint in NE_JOINTS order
    pairs = ((0, None), (1, 0), (2, 1), (3, 2), (4, 3), (5, 4), (6, 3), (7, 6))
    W_rel = np.stack([segment[d] - (ground if pr is None else segment[pr]) for d, pr in pairs],
                     axis=-3)
    return np.einsum('...ji,...jik->...k', loads.moments, W_rel)


@dataclass(frozen=True)
class StretcherResidual:
    """Measured minus predicted stretcher load on the feet, about the ankle, frame ergometer.

    Attributes
    ----------
    force : (..., 3) force residual in N.
    moment : (..., 3) moment residual in N m; NaN where no moment was measured.

    """

    force: np.ndarray
    moment: np.ndarray


def stretcher_residual(loads: JointLoads, force: np.ndarray,
                       moment: np.ndarray | None = None) -> StretcherResidual:
    """Compare a measured stretcher load with the Newton-Euler ankle load.

    The feet are massless and fixed, so the load the stretcher exerts on them equals the
    ankle load ``loads.forces[..., 0, :]``, ``loads.moments[..., 0, :]`` (both legs).

    Parameters
    ----------
    loads : result of :func:`joint_loads`.
    force : (..., 3) measured force of the stretcher ON the feet (both feet) in N, i.e. minus
        what a plate reports as the feet's force on it.
    moment : (..., 3) measured moment of that load about the ankle point in N m, or None.
        Only its x component is modelled: with the legs combined in the plane x = 0 the
        predicted y and z moments vanish.

    """
    predicted_f, predicted_m = loads.forces[..., 0, :], loads.moments[..., 0, :]
    force = np.asarray(force, dtype=float)
    if force.shape != predicted_f.shape:
        raise ShapeError('force', str(predicted_f.shape), force.shape)
    if moment is None:
        moment_res = np.full(predicted_m.shape, np.nan)
    else:
        moment = np.asarray(moment, dtype=float)
        if moment.shape != predicted_m.shape:
            raise ShapeError('moment', str(predicted_m.shape), moment.shape)
        moment_res = moment - predicted_m
    return StretcherResidual(force=force - predicted_f, moment=moment_res)
