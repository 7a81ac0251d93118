r"""Fast batch kernel of the Newton-Euler joint loads, on rows (coordinate on axis 0).

The same recursion as :func:`~ergorow_ros.model.newton_euler.joint_loads_chain` (top-down
from the hands on the full open chain of :mod:`~ergorow_ros.model.open_chain`), written
out component by component, in the manner of :mod:`~ergorow_ros.model.kernel`:

* one right arm is computed; the left arm is its mirror image, exactly so, since the left
  coordinates are the mirrored right ones (q6, q8 negated) and the hand reaction
  -(0, F7y, F7z) / 2 and gravity have no x component: points and forces (-x, y, z),
  moments and angular velocities (x, -y, -z). The two arms together load the trunk with
  (0, 2 F_y, 2 F_z) and (2 M_x, 0, 0);
* the sagittal segments turn about x (omega_k = qd_k e_x, inertia I_k times the identity),
  so their loads are planar: a force (0, F_y, F_z) and a moment (M_x, 0, 0), and every
  cross product is one scalar, d_y F_z - d_z F_y;
* an arm segment with polar/azimuth angles (p, a) has omega = pd e1 - ad e_z,
  e1 = (cos a, -sin a, 0), and the inertia tensor I_az 1 + (I_flex - I_az) e1 e1^T, so

  .. math::

      J\alpha + \omega \times J\omega = I_{az}\,\alpha + (I_{flex} - I_{az})
          \left[\ddot p\, e_1 - \dot p \dot a\, (\sin a, \cos a, 0)\right].

The results equal the general routine's to rounding (``test/test_newton_euler.py``, random
3D and planar states); the general routine is checked against Pinocchio.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ergorow_ros.model import kernel
from ergorow_ros.model.params import SegmentParams


def _rows(*entries: tuple) -> np.ndarray:
    """Rows of ``out.reshape(96, n)`` (``out`` of shape (4, 8, 3, n)) named by index tuples."""
    mask = np.zeros((4, 8, 3), bool)
    for entry in entries:
        mask[entry] = True
    return np.flatnonzero(mask)


_ALL = slice(None)
UNWRITTEN = _rows((0, slice(4), slice(1, None)), (1, slice(4), 0), (2, 0),
                  (2, slice(1, 5), 0), (2, 6, 0), (3, slice(4), slice(1, None)))
"""What :func:`loads_rows` leaves to the caller, zero by the symmetry: the sagittal joints'
y, z moments, x forces and y, z rates, the ankle point (the origin) and the x of the
sagittal joint points and the right shoulder."""
UNWRITTEN_PLANAR = _rows((0, _ALL, slice(1, None)), (1, _ALL, 0), (2, 0), (2, _ALL, 0),
                         (3, _ALL, slice(1, None)))
"""What :func:`loads_rows_planar` leaves to the caller: every y, z moment and rate, every x
force and point coordinate, the ankle point."""


def _cross(a: Sequence, b: Sequence) -> tuple:
    """The cross product of two vectors given as three components (rows)."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _segment(s_p: np.ndarray, c_p: np.ndarray, s_a: np.ndarray, c_a: np.ndarray,
             pd: np.ndarray, ad: np.ndarray, pdd: np.ndarray, add: np.ndarray,
             i_flex: float, i_az: float) -> tuple[tuple, tuple, tuple, tuple]:
    """Link vector, its acceleration, omega and J alpha + omega x J omega of an arm segment.

    u = (sin p sin a, sin p cos a, -cos p); the inertia is the whole body's (both arms),
    halve it per arm.
    """
    sp_sa, sp_ca, cp_sa, cp_ca = s_p * s_a, s_p * c_a, c_p * s_a, c_p * c_a
    u = (sp_sa, sp_ca, -c_p)
    pd2_ad2 = pd * pd + ad * ad
    pa = pd * ad
    pa2 = pa + pa
    acc = (cp_sa * pdd + sp_ca * add - sp_sa * pd2_ad2 + cp_ca * pa2,
           cp_ca * pdd - sp_sa * add - sp_ca * pd2_ad2 - cp_sa * pa2,
           s_p * pdd + c_p * (pd * pd))
    omega = (pd * c_a, -pd * s_a, -ad)
    rx, ry = pdd * c_a - pa * s_a, pdd * s_a + pa * c_a    # alpha = (rx, -ry, -add)
    n = (i_flex * rx, -i_flex * ry, -i_az * add)  # I_az alpha + (I_flex - I_az)(rx, -ry, 0)
    return u, acc, omega, n


def loads_rows(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, seat_fz: np.ndarray,
               handle_fy: np.ndarray, handle_fz: np.ndarray, p: SegmentParams,
               out: np.ndarray) -> None:
    """Joint moments, forces, points and relative angular velocities of n samples.

    Parameters
    ----------
    q, qd, qdd : (8, n) rows of the coordinates (rad), rates (rad/s), accelerations.
    seat_fz, handle_fy, handle_fz : (n,) forces in the topic convention, N.
    p : segment parameters.
    out : (4, 8, 3, n), filled with moments, forces, points and relative angular
        velocities: joints on axis 1 in the order of
        :data:`~ergorow_ros.model.newton_euler.NE_JOINTS`, components x, y, z on axis 2.
        Entries that are zero by the symmetry (the sagittal joints' x forces, y and z
        moments, ...) are not written: the rows :data:`UNWRITTEN` of ``out.reshape(96, n)``.
    """
    m5, m6 = p.m[4:]
    r5, r6 = p.r[4:]
    l5, l6 = p.l[4:]
    I5, I6, I7, I8 = p.inertia[4:]
    s, c = kernel.sin_cos(q)
    moments, forces, points, relative = out
    chain = _sagittal_chain(s, c, qd, qdd, p, points)
    shoulder, (a_sy, a_sz) = chain.shoulder, chain.a_shoulder
    # the right arm: upper arm (q5, q6), forearm (q7, q8)
    u5, acc5, w5, n5 = _segment(s[4], c[4], s[5], c[5], qd[4], qd[5], qdd[4], qdd[5], I5, I6)
    u6, acc6, w6, n6 = _segment(s[6], c[6], s[7], c[7], qd[6], qd[7], qdd[6], qdd[7], I7, I8)
    ex, ey5, ez5 = l5 * acc5[0], a_sy + l5 * acc5[1], a_sz + l5 * acc5[2]  # elbow, + g
    h5, h6 = 0.5 * m5, 0.5 * m6
    f5 = (h5 * (r5 * acc5[0]), h5 * (a_sy + r5 * acc5[1]), h5 * (a_sz + r5 * acc5[2]))
    f6 = (h6 * (ex + r6 * acc6[0]), h6 * (ey5 + r6 * acc6[1]), h6 * (ez5 + r6 * acc6[2]))
    del acc5, acc6, ex, ey5, ez5  # free temporaries early: their buffers come back hot
    hy, hz = -0.5 * handle_fy, -0.5 * handle_fz  # the handle's force on one hand
    c6 = _cross(u6, f6)
    h6x = (u6[1] * hz - u6[2] * hy, -u6[0] * hz, u6[0] * hy)   # u6 x (0, hy, hz)
    M_el, F_el = moments[5], forces[5]  # computed in place: out's rows are the results
    for k in range(3):
        np.subtract(0.5 * n6[k] + r6 * c6[k], l6 * h6x[k], out=M_el[k])
    del c6, h6x, n6
    np.copyto(F_el[0], f6[0])
    np.subtract(f6[1], hy, out=F_el[1])
    np.subtract(f6[2], hz, out=F_el[2])
    M_sh, F_sh = moments[4], forces[4]
    np.add(f5, F_el, out=F_sh)
    c5 = _cross(u5, f5)
    e5 = _cross(u5, F_el)
    for k in range(3):
        np.add(0.5 * n5[k] + r5 * c5[k] + M_el[k], l5 * e5[k], out=M_sh[k])
    del c5, e5, n5, f5, f6, u6
    moments[6, 0], moments[7, 0] = M_sh[0], M_el[0]  # the left arm: the mirror image
    np.negative(M_sh[1:], out=moments[6, 1:])
    np.negative(M_el[1:], out=moments[7, 1:])
    np.negative(F_sh[0], out=forces[6, 0])
    np.negative(F_el[0], out=forces[7, 0])
    forces[6, 1:], forces[7, 1:] = F_sh[1:], F_el[1:]
    elbow = points[5]
    np.multiply(l5, u5[0], out=elbow[0])
    np.add(shoulder[0], l5 * u5[1], out=elbow[1])
    np.add(shoulder[1], l5 * u5[2], out=elbow[2])
    np.negative(elbow[0], out=points[7, 0])
    points[7, 1:] = elbow[1:]
    # trunk, pelvis, thigh, shank: planar, carrying both arms (0, 2 Fy, 2 Fz), (2 Mx, 0, 0)
    _trunk_and_legs(chain, 2.0 * F_sh[1], 2.0 * F_sh[2], 2.0 * M_sh[0], qdd, seat_fz, p,
                    moments, forces)
    relative[0, 0] = qd[0]
    np.subtract(qd[1:4], qd[0:3], out=relative[1:4, 0])
    np.subtract(w5[0], qd[3], out=relative[4, 0])
    relative[4, 1], relative[4, 2] = w5[1], w5[2]
    for k in range(3):
        np.subtract(w6[k], w5[k], out=relative[5, k])
    relative[6, 0], relative[7, 0] = relative[4, 0], relative[5, 0]  # the mirror image
    np.negative(relative[4:6, 1:], out=relative[6:8, 1:])  # (a - b = -(b - a) exactly)


def is_planar(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> bool:
    """True when every row has q6 = q8 = 0 with their rates: the arms move in the plane."""
    return not any(a[k].any() for a in (q, qd, qdd) for k in (5, 7))


def loads_rows_planar(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, seat_fz: np.ndarray,
                      handle_fy: np.ndarray, handle_fz: np.ndarray, p: SegmentParams,
                      out: np.ndarray) -> None:
    """:func:`loads_rows` for planar arms (:func:`is_planar`), without the terms that vanish.

    With sin q6 = sin q8 = 0 and cos q6 = cos q8 = 1, every term left out of
    :func:`loads_rows` is an exact zero there and every term kept is computed in the same
    order, so both give the same numbers (zeros possibly of the other sign): the planar
    sagittal arms of the 2D model and of the flare-0 reconstruction, at a third of the
    arithmetic of the arms. The rows it does not write are :data:`UNWRITTEN_PLANAR`.
    """
    m5, m6 = p.m[4:]
    r5, r6 = p.r[4:]
    l5, l6 = p.l[4:]
    I5, _, I7, _ = p.inertia[4:]  # the azimuth inertias do not enter
    s, c = kernel.sin_cos(q[[0, 1, 2, 3, 4, 6]])
    moments, forces, points, relative = out
    chain = _sagittal_chain(s, c, qd, qdd, p, points)
    shoulder, (a_sy, a_sz) = chain.shoulder, chain.a_shoulder
    # arm segments in the plane: u = (0, sin p, -cos p), omega = (pd, 0, 0)
    arms = []
    for k, (i_p, i_flex) in enumerate(((4, I5), (6, I7))):
        sp, cp, pd, pdd = s[4 + k], c[4 + k], qd[i_p], qdd[i_p]
        arms.append(((sp, -cp), (cp * pdd - sp * (pd * pd), sp * pdd + cp * (pd * pd)),
                     pd, i_flex * pdd))
    (u5, acc5, w5, n5), (u6, acc6, w6, n6) = arms
    ey5, ez5 = a_sy + l5 * acc5[0], a_sz + l5 * acc5[1]  # the elbow, + g
    h5, h6 = 0.5 * m5, 0.5 * m6
    f5 = (h5 * (a_sy + r5 * acc5[0]), h5 * (a_sz + r5 * acc5[1]))
    f6 = (h6 * (ey5 + r6 * acc6[0]), h6 * (ez5 + r6 * acc6[1]))
    hy, hz = -0.5 * handle_fy, -0.5 * handle_fz
    F_el = (f6[0] - hy, f6[1] - hz)
    M_el = 0.5 * n6 + r6 * (u6[0] * f6[1] - u6[1] * f6[0]) - l6 * (u6[0] * hz - u6[1] * hy)
    F_sh = (f5[0] + F_el[0], f5[1] + F_el[1])
    M_sh = (0.5 * n5 + r5 * (u5[0] * f5[1] - u5[1] * f5[0]) + M_el
            + l5 * (u5[0] * F_el[1] - u5[1] * F_el[0]))
    moments[4, 0] = moments[6, 0] = M_sh
    moments[5, 0] = moments[7, 0] = M_el
    forces[4, 1], forces[4, 2] = forces[6, 1], forces[6, 2] = F_sh
    forces[5, 1], forces[5, 2] = forces[7, 1], forces[7, 2] = F_el
    points[5, 1] = points[7, 1] = shoulder[0] + l5 * u5[0]
    points[5, 2] = points[7, 2] = shoulder[1] + l5 * u5[1]
    _trunk_and_legs(chain, 2.0 * F_sh[0], 2.0 * F_sh[1], 2.0 * M_sh, qdd, seat_fz, p,
                    moments, forces)
    relative[0, 0] = qd[0]
    relative[1:4, 0] = qd[1:4] - qd[0:3]
    relative[4, 0] = relative[6, 0] = w5 - qd[3]
    relative[5, 0] = relative[7, 0] = w6 - w5


@dataclass(frozen=True)
class _Chain:
    """The sagittal chain of one block: unit vectors, their accelerations, point accelerations."""

    cy: np.ndarray
    cz: np.ndarray
    ey: np.ndarray
    ez: np.ndarray
    a_knee: tuple[np.ndarray, np.ndarray]
    a_hip: tuple[np.ndarray, np.ndarray]
    a_lumbar: tuple[np.ndarray, np.ndarray]
    shoulder: tuple[np.ndarray, np.ndarray]
    a_shoulder: tuple[np.ndarray, np.ndarray]
    """The shoulder's acceleration (y, z), with g added to z."""


def _sagittal_chain(s: np.ndarray, c: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                    p: SegmentParams, points: np.ndarray) -> _Chain:
    """Shank to trunk (q1..q4) in the plane: writes the joint points, returns the rest.

    ``s``, ``c``: sines and cosines whose first four rows are those of q1..q4; u_k = (0,
    c_k, s_k), its acceleration (0, ey_k, ez_k); the open chain of open_chain.py.
    """
    l1, l2, l3, l4 = p.l[:4]
    qd2 = qd[:4] * qd[:4]
    ey = -(s[:4] * qdd[:4] + c[:4] * qd2)        # acceleration of u_k = (0, c_k, s_k)
    ez = c[:4] * qdd[:4] - s[:4] * qd2
    cy, cz = c[:4], s[:4]                        # u_k itself
    points[1, 1], points[1, 2] = knee = (l1 * cy[0], l1 * cz[0])
    points[2, 1], points[2, 2] = hip = (knee[0] - l2 * cy[1], knee[1] - l2 * cz[1])
    points[3, 1], points[3, 2] = lumbar = (hip[0] + l3 * cy[2], hip[1] + l3 * cz[2])
    shoulder = (lumbar[0] + l4 * cy[3], lumbar[1] + l4 * cz[3])
    points[4, 1], points[4, 2] = points[6, 1], points[6, 2] = shoulder
    a_knee = (l1 * ey[0], l1 * ez[0])
    a_hip = (a_knee[0] - l2 * ey[1], a_knee[1] - l2 * ez[1])
    a_lumbar = (a_hip[0] + l3 * ey[2], a_hip[1] + l3 * ez[2])
    a_shoulder = (a_lumbar[0] + l4 * ey[3], a_lumbar[1] + l4 * ez[3] + p.g)
    return _Chain(cy, cz, ey, ez, a_knee, a_hip, a_lumbar, shoulder, a_shoulder)


def _trunk_and_legs(chain: _Chain, Fy: np.ndarray, Fz: np.ndarray, Mx: np.ndarray,
                    qdd: np.ndarray, seat_fz: np.ndarray, p: SegmentParams,
                    moments: np.ndarray, forces: np.ndarray) -> None:
    """Trunk, pelvis, thigh and shank, planar, carrying the arms' (0, Fy, Fz), (Mx, 0, 0).

    Writes the x moments and the y, z forces of the lumbar, hip, knee and ankle joints.
    """
    m1, m2, m3, m4 = p.m[:4]
    r1, r2, r3, r4 = p.r[:4]
    l1, l2, l3, l4 = p.l[:4]
    I1, I2, I3, I4 = p.inertia[:4]
    g, cy, cz, ey, ez = p.g, chain.cy, chain.cz, chain.ey, chain.ez
    for mass, inertia, k, com, child, point_acc in (
            (m4, I4, 3, r4, l4, chain.a_lumbar), (m3, I3, 2, r3, l3, chain.a_hip),
            (m2, I2, 1, -r2, -l2, chain.a_knee), (m1, I1, 0, r1, l1, None)):
        if point_acc is None:
            fy, fz = (mass * com) * ey[k], (mass * com) * ez[k] + mass * g
        else:
            fy = mass * (point_acc[0] + com * ey[k])
            fz = mass * (point_acc[1] + com * ez[k] + g)
        Mx = np.add(inertia * qdd[k] + com * (cy[k] * fz - cz[k] * fy) + Mx,
                    child * (cy[k] * Fz - cz[k] * Fy), out=moments[k, 0])
        Fy = np.add(fy, Fy, out=forces[k, 1])
        if k == 2:
            Fz = np.subtract(fz + Fz, seat_fz, out=forces[k, 2])
        else:
            Fz = np.add(fz, Fz, out=forces[k, 2])
