"""Arm reconstruction of section 3.1: anatomical angles and handle to q1..q8.

An ergometer gives leg and trunk angles, the handle displacement y7, the handle height h and
usually the elbow angle. With the shoulder S (eq. 7) and the hand H = (0, y7, h) known, the
elbow angle follows from |S - H| (law of cosines), so a measured elbow angle only yields a
residual; one degree of freedom is left, the swivel of the elbow about the S-H axis. It is
closed explicitly by either

* a measured upper-arm polar angle q5 (the paper's choice: "q5 is given"), or
* an elbow-flare angle: the swivel away from the sagittal plane (0 gives the 2D model,
  q6 = q8 = 0, with the elbow below the S-H line).

Samples where the hand is out of reach, or an arccos argument leaves [-1, 1] beyond the
tolerance, are flagged with a reason and get NaN arm angles; they never raise.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntFlag

import numpy as np

from ergorow_ros.errors import ShapeError
from ergorow_ros.model.kinematics import (
    check_q,
    joint_positions,
    shoulder_position,
    spherical_direction,
)
from ergorow_ros.model.params import SegmentParams


class ReconstructionFlag(IntFlag):
    """Per-sample reasons why a reconstruction is invalid (bit flags, 0 = valid)."""

    OK = 0
    UNREACHABLE = 1
    """The hand is farther from the shoulder than l5 + l6 (or nearer than |l5 - l6|)."""
    DOMAIN = 2
    """An arccos/arcsin argument (q5 closure) left [-1, 1] beyond the tolerance."""
    NONFINITE = 4
    """An input was NaN or infinite."""


@dataclass(frozen=True)
class Reconstruction:
    """Result of :func:`reconstruct`, vectorised over samples.

    Attributes
    ----------
    q : (..., 8) generalised coordinates; arm angles are NaN where ``flags != 0``.
    elbow_angle : (...) elbow angle implied by S and H (pi = straight), rad.
    elbow_residual : (...) measured minus implied elbow angle (NaN when not measured), rad.
    hip_residual : (...) seat constraint l1 sin q1 - l2 sin q2, m.
    flags : (...) :class:`ReconstructionFlag` bits.
    """

    q: np.ndarray
    elbow_angle: np.ndarray
    elbow_residual: np.ndarray
    hip_residual: np.ndarray
    flags: np.ndarray

    @property
    def valid(self) -> np.ndarray:
        """Boolean mask of samples reconstructed without a flag."""
        return self.flags == 0


def body_angles(theta_ankle: np.ndarray, theta_knee: np.ndarray,
                theta_lumbosacral: np.ndarray, theta_thoracolumbar: np.ndarray,
                p: SegmentParams) -> np.ndarray:
    """Absolute angles q1..q4 from the anatomical angles (Fig. 4 caption), shape ``(..., 4)``.

    q1 = theta_ankle + alpha, q2 = q1 - theta_knee, q3 = q2 + theta_ls,
    q4 = q3 - pi + theta_tl.
    """
    q1 = np.asarray(theta_ankle, dtype=float) + p.foot_angle
    q2 = q1 - theta_knee
    q3 = q2 + theta_lumbosacral
    q4 = q3 - np.pi + theta_thoracolumbar
    return np.stack(np.broadcast_arrays(q1, q2, q3, q4), axis=-1)


def project_seat_constraint(q1: np.ndarray, q2: np.ndarray, p: SegmentParams,
                            iterations: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Nearest (q1, q2) on the seat constraint l1 sin q1 = l2 sin q2 (section 2.1).

    Minimum-norm Gauss-Newton steps dq = -c g / |g|^2 with c = l1 sin q1 - l2 sin q2 and
    g = (l1 cos q1, -l2 cos q2); quadratic convergence, three steps reach rounding for
    sensor-size residuals. Measured angles rarely satisfy the constraint exactly; without
    the projection, the hip-height error would be differentiated into false vertical
    accelerations of the upper body in the open-chain (Newton-Euler) dynamics.
    """
    q1 = np.array(q1, dtype=float, copy=True)
    q2 = np.array(q2, dtype=float, copy=True)
    l1, l2 = p.l[0], p.l[1]
    for _ in range(iterations):
        c = l1 * np.sin(q1) - l2 * np.sin(q2)
        g1, g2 = l1 * np.cos(q1), -l2 * np.cos(q2)
        scale = c / (g1 * g1 + g2 * g2)
        q1 -= scale * g1
        q2 -= scale * g2
    return q1, q2


def anatomical_angles(q: np.ndarray, p: SegmentParams) -> dict[str, np.ndarray]:
    """Anatomical angles of the Fig. 4 caption and the elbow angle from q, each ``(...)``.

    theta_ankle = q1 - alpha, theta_knee = q1 - q2, theta_lumbosacral = q3 - q2,
    theta_thoracolumbar = q4 - q3 + pi; theta_elbow = pi - angle(u5, u7), the included angle
    between upper arm and forearm (pi for straight arms), computed with arctan2 so that it
    stays accurate near full extension.
    """
    q = check_q(q)
    u5 = spherical_direction(q[..., 4], q[..., 5])
    u7 = spherical_direction(q[..., 6], q[..., 7])
    bend = np.arctan2(np.linalg.norm(np.cross(u5, u7), axis=-1), np.sum(u5 * u7, axis=-1))
    return {
        'ankle': q[..., 0] - p.foot_angle,
        'knee': q[..., 0] - q[..., 1],
        'lumbosacral': q[..., 2] - q[..., 1],
        'thoracolumbar': q[..., 3] - q[..., 2] + np.pi,
        'elbow': np.pi - bend,
    }


def elbow_flare(q: np.ndarray, p: SegmentParams) -> np.ndarray:
    """Swivel of the elbow out of the sagittal plane (the inverse of the flare closure)."""
    q = check_q(q)
    pts = joint_positions(q, p)
    s, e, h = pts[..., 4, :], pts[..., 5, :], pts[..., 6, :]
    u, w0 = _axis_frame(h - s)
    along = np.sum((e - s) * u, axis=-1)[..., None]
    radial = e - s - along * u
    return np.arctan2(radial[..., 0], np.sum(radial * w0, axis=-1))


def _axis_frame(sh: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit S->H axis u and the in-plane perpendicular w0 = (0, u_z, -u_y) (elbow 'below')."""
    norm = np.linalg.norm(sh, axis=-1, keepdims=True)
    u = sh / np.where(norm > 0, norm, 1.0)
    w0 = np.stack([np.zeros(u.shape[:-1]), u[..., 2], -u[..., 1]], axis=-1)
    return u, w0


def _polar_azimuth(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signed polar angle from the downward vertical and azimuth in [-pi/2, pi/2] of v.

    The azimuth is folded into [-pi/2, pi/2] and the polar angle carries the sign, so a
    segment swinging through the vertical in the sagittal plane keeps q6 = 0 (or q8 = 0)
    instead of jumping to pi: the 2D model is exactly q6 = q8 = 0.
    """
    azimuth = np.arctan2(v[..., 0], v[..., 1])
    azimuth = np.where(azimuth > np.pi / 2, azimuth - np.pi,
                       np.where(azimuth < -np.pi / 2, azimuth + np.pi, azimuth))
    horizontal = v[..., 0] * np.sin(azimuth) + v[..., 1] * np.cos(azimuth)
    return np.arctan2(horizontal, -v[..., 2]), azimuth


def reconstruct(theta_ankle: np.ndarray, theta_knee: np.ndarray,
                theta_lumbosacral: np.ndarray, theta_thoracolumbar: np.ndarray,
                handle_y: np.ndarray, handle_z: np.ndarray, p: SegmentParams, *,
                q5: np.ndarray | None = None, flare: np.ndarray | float = 0.0,
                elbow_measured: np.ndarray | None = None,
                tolerance: float = 1e-3, domain_tolerance: float = 1e-3,
                enforce_seat: bool = False) -> Reconstruction:
    """Reconstruct q1..q8 from anatomical angles and the handle (section 3.1).

    Parameters
    ----------
    theta_ankle, theta_knee, theta_lumbosacral, theta_thoracolumbar : (...) rad.
    handle_y, handle_z : (...) handle position y7 and height h = z7 in m (x7 = 0).
    p : segment parameters.
    q5 : (...) measured upper-arm polar angle; when given it closes the swivel (the paper's
        closure) and ``flare`` is ignored.
    flare : elbow swivel out of the sagittal plane, rad (>= 0 puts the right elbow lateral).
    elbow_measured : (...) measured elbow angle, used only for ``elbow_residual``.
    tolerance : slack of the reach in m, within which the hand is clipped onto the reachable
        shell instead of flagged.
    domain_tolerance : slack of the arccos argument of the q5 closure (dimensionless),
        within which it is clipped instead of flagged.
    enforce_seat : project (q1, q2) on the seat constraint (:func:`project_seat_constraint`)
        and carry the change of q2 into q3, q4 (the measured relative angles are kept);
        ``hip_residual`` then reports the measured inconsistency before the projection.

    Notes
    -----
    With D = |H - S|, the elbow lies at E = S + a u + rho w, a = (l5^2 - l6^2 + D^2) / 2D,
    rho = sqrt(l5^2 - a^2), u the unit S->H axis and w = cos(phi) w0 + sin(phi) e_x. With
    straight arms this reduces to equations (8)-(9); with the q5 closure the z component
    fixes cos(phi), which is the paper's closed form for q6 (end of section 3.1).
    """
    arrays = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (
        theta_ankle, theta_knee, theta_lumbosacral, theta_thoracolumbar, handle_y, handle_z)))
    shape = arrays[0].shape
    ta, tk, tls, ttl, hy, hz = (a.reshape(-1) for a in arrays)
    n = ta.shape[0]
    l1, l2, l3, l4, l5, l6 = p.l
    # body_angles, component by component (same arithmetic, rows instead of stacks)
    q1 = ta + p.foot_angle
    q2 = q1 - tk
    q3 = q2 + tls
    q4 = q3 - np.pi + ttl
    hip = l1 * np.sin(q1) - l2 * np.sin(q2)
    if enforce_seat:
        p1, p2 = project_seat_constraint(q1, q2, p)
        q3, q4 = q3 + (p2 - q2), q4 + (p2 - q2)
        q1, q2 = p1, p2
    angles = np.stack([q1, q2, q3, q4])
    sn, cs = np.sin(angles), np.cos(angles)
    Y4 = l1 * cs[0] - l2 * cs[1] + l3 * cs[2] + l4 * cs[3]  # the shoulder, equation (7)
    Z4 = l3 * sn[2] + l4 * sn[3]
    flags = np.zeros(n, dtype=np.int64)
    finite = np.isfinite(angles).all(axis=0) & np.isfinite(hy) & np.isfinite(hz)
    flags[~finite] |= ReconstructionFlag.NONFINITE
    vy, vz = hy - Y4, hz - Z4                  # H - S; its x component is 0
    d = np.sqrt(vy * vy + vz * vz)
    reach_bad = finite & ((d > l5 + l6 + tolerance) | (d < abs(l5 - l6) - tolerance))
    flags[reach_bad] |= ReconstructionFlag.UNREACHABLE
    dc = np.clip(d, abs(l5 - l6), l5 + l6)
    safe = np.where(d > 0, d, 1.0)
    uy, uz = vy / safe, vz / safe              # the unit S->H axis u; w0 = (0, uz, -uy)
    a = (l5**2 - l6**2 + dc**2) / (2 * np.where(dc > 0, dc, 1.0))
    rho = np.sqrt(np.clip(l5**2 - a**2, 0.0, None))
    if q5 is not None:
        q5 = np.broadcast_to(np.asarray(q5, dtype=float), shape).reshape(-1)
        denom = rho * -uy
        with np.errstate(divide='ignore', invalid='ignore'):
            cos_phi = (-l5 * np.cos(q5) - a * uz) / denom
        cos_phi = np.where(np.abs(denom) > 1e-12, cos_phi,
                           np.where(rho > 1e-9, np.nan, 1.0))
        bad = finite & ~reach_bad & ~(np.abs(cos_phi) <= 1.0 + domain_tolerance)
        flags[bad] |= ReconstructionFlag.DOMAIN
        phi = np.arccos(np.clip(np.nan_to_num(cos_phi, nan=1.0), -1.0, 1.0))
    else:
        phi = np.broadcast_to(np.asarray(flare, dtype=float), shape).reshape(-1)
    cos_phi, sin_phi = np.cos(phi), np.sin(phi)
    wx, wy, wz = cos_phi * 0.0 + sin_phi, cos_phi * uz, cos_phi * -uy
    ex = (0.0 + a * 0.0) + rho * wx            # E = S + a u + rho w
    ey = (Y4 + a * uy) + rho * wy
    ez = (Z4 + a * uz) + rho * wz
    q = np.empty((n, 8))
    q[:, 0], q[:, 1], q[:, 2], q[:, 3] = q1, q2, q3, q4
    q[:, 4], q[:, 5] = _polar_azimuth_rows(ex, ey - Y4, ez - Z4)
    q[:, 6], q[:, 7] = _polar_azimuth_rows(0.0 - ex, hy - ey, hz - ez)
    q[flags != 0, 4:] = np.nan
    cos_e = (l5**2 + l6**2 - dc**2) / (2 * l5 * l6)
    elbow_angle = np.where(finite, np.arccos(np.clip(cos_e, -1.0, 1.0)), np.nan)
    if elbow_measured is None:
        residual = np.full(shape, np.nan)
    else:
        residual = np.asarray(elbow_measured, dtype=float) - elbow_angle.reshape(shape)
    return Reconstruction(q=q.reshape(*shape, 8), elbow_angle=elbow_angle.reshape(shape),
                          elbow_residual=residual, hip_residual=hip.reshape(shape),
                          flags=flags.reshape(shape))


def _polar_azimuth_rows(vx: np.ndarray, vy: np.ndarray,
                        vz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_polar_azimuth` of a vector given as three components."""
    azimuth = np.arctan2(vx, vy)
    azimuth = np.where(azimuth > np.pi / 2, azimuth - np.pi,
                       np.where(azimuth < -np.pi / 2, azimuth + np.pi, azimuth))
    horizontal = vx * np.sin(azimuth) + vy * np.cos(azimuth)
    return np.arctan2(horizontal, -vz), azimuth


def paper_arm_angles(q14: np.ndarray, q5: np.ndarray, handle_y: np.ndarray,
                     h: np.ndarray | float, p: SegmentParams) -> np.ndarray:
    """The paper's closed forms of section 3.1 for (q6, q7, q8) given q5, y7 and h.

    q7 = arccos((Z4 - l5 cos q5 - h) / l6), q8 = arcsin(-l5 sin q5 sin q6 / (l6 sin q7)) and
    q6 = arccos(((l6 sin q7)^2 - (l5 sin q5)^2 - (Y4 - y7)^2) / (2 l5 (Y4 - y7) sin q5)).
    Arguments outside [-1, 1] give NaN. Kept as an independent check of :func:`reconstruct`.

    Returns
    -------
    (..., 3) array (q6, q7, q8).
    """
    q14 = np.asarray(q14, dtype=float)
    if q14.shape[-1] != 4:
        raise ShapeError('q14', '(..., 4)', q14.shape)
    full = np.zeros((*q14.shape[:-1], 8))
    full[..., :4] = q14
    s = shoulder_position(full, p)
    Y4, Z4 = s[..., 1], s[..., 2]
    l5, l6 = p.l[4], p.l[5]
    with np.errstate(invalid='ignore', divide='ignore'):
        q7 = np.arccos((Z4 - l5 * np.cos(q5) - h) / l6)
        dy = Y4 - handle_y
        q6 = np.arccos(((l6 * np.sin(q7))**2 - (l5 * np.sin(q5))**2 - dy**2)
                       / (2 * l5 * dy * np.sin(q5)))
        q8 = np.arcsin(-l5 * np.sin(q5) * np.sin(q6) / (l6 * np.sin(q7)))
    return np.stack([q6, q7, q8], axis=-1)
