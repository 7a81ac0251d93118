"""Forward kinematics of the rower in the ``ergometer`` frame (paper section 2.1).

Frame: origin at the ankle, x lateral (right), y antero-posterior (towards the flywheel),
z up. Generalised coordinates ``q`` have shape ``(..., 8)``: q1..q4 absolute sagittal angles
of shank, thigh, pelvis and head-trunk; (q5, q6) and (q7, q8) polar/azimuth angles of the
upper arm and forearm, the polar angle measured from the downward vertical.
Every function is vectorised over the leading sample dimensions.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ergorow_ros.errors import ShapeError
from ergorow_ros.model.params import SegmentParams

JOINTS: tuple[str, ...] = ('ankle', 'knee', 'hip', 'lumbar', 'shoulder', 'elbow', 'hand')
"""Joint points returned by :func:`joint_positions` (right arm), in chain order."""


def check_q(q: np.ndarray, name: str = 'q') -> np.ndarray:
    """Return ``q`` as a float array of shape ``(..., 8)`` or raise :class:`ShapeError`."""
    q = np.asarray(q, dtype=float)
    if q.ndim == 0 or q.shape[-1] != 8:
        raise ShapeError(name, '(..., 8)', q.shape)
    return q


def check_forces(seat_fz: np.ndarray | float, handle_fy: np.ndarray | float,
                 handle_fz: np.ndarray | float,
                 shape: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """F_seat, F7y, F7z (N) broadcast to the sample shape, or :class:`ShapeError` naming one."""
    out = []
    for value, name in ((seat_fz, 'seat_fz'), (handle_fy, 'handle_fy'), (handle_fz, 'handle_fz')):
        value = np.asarray(value, dtype=float)
        if value.shape == shape:
            out.append(value)
            continue
        try:
            out.append(np.broadcast_to(value, shape))
        except ValueError:
            raise ShapeError(name, f'{shape} (or broadcastable)', value.shape) from None
    return out[0], out[1], out[2]


def shoulder_yz(s: Sequence[np.ndarray], c: Sequence[np.ndarray],
                p: SegmentParams) -> tuple[np.ndarray, np.ndarray]:
    """Shoulder (Y4, Z4) of equation (7) from the sines ``s`` and cosines ``c`` of q1..q4.

    ``s[k]``, ``c[k]`` are the sine and cosine of coordinate k + 1 (rows, coordinate first),
    so the batch kernel reuses the ones it has computed.
    """
    l1, l2, l3, l4 = p.l[:4]
    return l1 * c[0] - l2 * c[1] + l3 * c[2] + l4 * c[3], l3 * s[2] + l4 * s[3]


def hand_xyz(s: Sequence[np.ndarray], c: Sequence[np.ndarray],
             p: SegmentParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hand (x7, y7, z7) from the sines and cosines of q1..q8 (rows, as :func:`shoulder_yz`).

    The shoulder of equation (7), then ``l5 u(q5, q6)`` and ``l6 u(q7, q8)`` with
    u(p, a) = (sin p sin a, sin p cos a, -cos p).
    """
    Y4, Z4 = shoulder_yz(s, c, p)
    l5, l6 = p.l[4], p.l[5]
    return (l5 * (s[4] * s[5]) + l6 * (s[6] * s[7]),
            Y4 + l5 * (s[4] * c[5]) + l6 * (s[6] * c[7]),
            Z4 - l5 * c[4] - l6 * c[6])


def _trig_rows(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sines and cosines of q (..., k) as rows (k, ...)."""
    rows = np.moveaxis(q, -1, 0)
    return np.sin(rows), np.cos(rows)


def shoulder_position(q: np.ndarray, p: SegmentParams) -> np.ndarray:
    """Shoulder point (0, Y4, Z4) of equation (7), shape ``(..., 3)``."""
    Y4, Z4 = shoulder_yz(*_trig_rows(check_q(q)[..., :4]), p)
    return np.stack([np.zeros_like(Y4), Y4, Z4], axis=-1)


def spherical_direction(polar: np.ndarray, azimuth: np.ndarray) -> np.ndarray:
    """Unit vector (sin p sin a, sin p cos a, -cos p) of an arm segment, shape ``(..., 3)``."""
    sp = np.sin(polar)
    return np.stack([sp * np.sin(azimuth), sp * np.cos(azimuth), -np.cos(polar)], axis=-1)


def joint_positions(q: np.ndarray, p: SegmentParams) -> np.ndarray:
    """Joint points ankle, knee, hip, lumbar, shoulder, elbow, hand (right arm).

    The hip is at z = 0 (the seat constraint l1 sin q1 = l2 sin q2 of section 2.1), as in the
    seat-simplified equation (2); the elbow is ``shoulder + l5 u(q5, q6)`` and the hand
    ``elbow + l6 u(q7, q8)``. The left arm is the mirror image x -> -x.

    Returns
    -------
    (..., 7, 3) array in m, ordered as :data:`JOINTS`.

    """
    q = check_q(q)
    l1, l2, l3 = p.l[:3]
    c, s = np.cos(q[..., :3]), np.sin(q[..., :3])
    zero = np.zeros(q.shape[:-1])
    ankle = np.stack([zero, zero, zero], axis=-1)
    knee = np.stack([zero, l1 * c[..., 0], l1 * s[..., 0]], axis=-1)
    hip = np.stack([zero, l1 * c[..., 0] - l2 * c[..., 1], zero], axis=-1)
    lumbar = hip + l3 * np.stack([zero, c[..., 2], s[..., 2]], axis=-1)
    shoulder = shoulder_position(q, p)
    elbow = shoulder + p.l[4] * spherical_direction(q[..., 4], q[..., 5])
    hand = elbow + p.l[5] * spherical_direction(q[..., 6], q[..., 7])
    return np.stack([ankle, knee, hip, lumbar, shoulder, elbow, hand], axis=-2)


def hand_position(q: np.ndarray, p: SegmentParams) -> np.ndarray:
    """Hand/handle point (x7, y7, z7) from the forward kinematics, shape ``(..., 3)``."""
    return np.stack(hand_xyz(*_trig_rows(check_q(q)), p), axis=-1)


def com_positions(q: np.ndarray, p: SegmentParams) -> np.ndarray:
    """Centres of mass (x_i, y_i, z_i), i = 1..6, exactly as printed in equation (2).

    Note z3 = r3 sin q3 and z4 = l3 sin q3 + r4 sin q4: the seat keeps the hip at z = 0.
    The arms are the right ones; the left CoMs are (-x_i, y_i, z_i).

    Returns
    -------
    (..., 6, 3) array in m.

    """
    q = check_q(q)
    l1, l2, l3, l4, l5, _ = p.l
    r1, r2, r3, r4, r5, r6 = p.r
    c, s = np.cos(q), np.sin(q)
    hip_y = l1 * c[..., 0] - l2 * c[..., 1]
    Y4 = hip_y + l3 * c[..., 2] + l4 * c[..., 3]
    Z4 = l3 * s[..., 2] + l4 * s[..., 3]
    zero = np.zeros(q.shape[:-1])
    x5 = r5 * s[..., 4] * s[..., 5]
    x6 = l5 * s[..., 4] * s[..., 5] + r6 * s[..., 6] * s[..., 7]
    com = [
        (zero, r1 * c[..., 0], r1 * s[..., 0]),
        (zero, l1 * c[..., 0] - r2 * c[..., 1], l1 * s[..., 0] - r2 * s[..., 1]),
        (zero, hip_y + r3 * c[..., 2], r3 * s[..., 2]),
        (zero, hip_y + l3 * c[..., 2] + r4 * c[..., 3], l3 * s[..., 2] + r4 * s[..., 3]),
        (x5, Y4 + r5 * s[..., 4] * c[..., 5], Z4 - r5 * c[..., 4]),
        (x6, Y4 + l5 * s[..., 4] * c[..., 5] + r6 * s[..., 6] * c[..., 7],
         Z4 - l5 * c[..., 4] - r6 * c[..., 6]),
    ]
    return np.stack([np.stack(xyz, axis=-1) for xyz in com], axis=-2)


def hip_constraint_residual(q: np.ndarray, p: SegmentParams) -> np.ndarray:
    """Seat constraint residual ``l1 sin q1 - l2 sin q2`` in m (zero when the hip is on z = 0)."""
    q = check_q(q)
    return p.l[0] * np.sin(q[..., 0]) - p.l[1] * np.sin(q[..., 1])


def sagittal_points(q: np.ndarray, p: SegmentParams) -> np.ndarray:
    """The 2D (sagittal) representation: joint points projected on the (y, z) plane.

    Returns
    -------
    (..., 7, 2) array in m, ordered as :data:`JOINTS`.

    """
    return joint_positions(q, p)[..., 1:]


def mirror_left(points: np.ndarray) -> np.ndarray:
    """Mirror right-side points (..., 3) to the left arm (x -> -x), for the 3D representation."""
    out = np.array(points, dtype=float, copy=True)
    out[..., 0] *= -1.0
    return out
