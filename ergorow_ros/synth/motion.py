r"""The synthetic body motion and its exact q, qd, qdd.

One stroke cycle, in phase phi in [0, 1): drive 0-40 % (legs extend 0-30 %, trunk swings back
5-35 %, arms straight over 0-20 % then bending until 40 %, eqs. 6, 8, 9 at the catch);
recovery 40-100 % (arms extend 45-58 %, trunk forward 50-70 %, legs compress 62-100 %).
Every primary variable moves between key postures with a C-infinity step. That is the
``paper`` motion family; ``smooth`` and ``sharp`` (:mod:`~ergorow_ros.synth.families`)
change the shapes of the primary variables, and ``SynthConfig.drive_share`` warps the
phase, but everything below applies to all of them.

Primary variables, each smooth by construction: q1, q3, q4 (q2 = arcsin(l1/l2 sin q1), the
hip constraint exactly), the elbow bend beta = pi - theta_elbow (exactly 0 over 0-20 %) and
the elbow swivel (flare) about the shoulder-hand line. With the shoulder S from the model's
kinematics, the arm follows in closed form, smooth in beta (no square root at full reach):

.. math::

    R = \sqrt{l_5^2 + l_6^2 + 2 l_5 l_6 \cos\beta}, \quad
    a = l_5 (l_5 + l_6 \cos\beta) / R, \quad \rho = l_5 l_6 \sin\beta / R,

the hand H = (0, Y4 + sqrt(R^2 - (Z4 - h)^2), h), the elbow E = S + a u + rho w (u the unit
S->H axis, w = cos(flare) w0 + sin(flare) e_x, w0 = (0, u_z, -u_y): the convention of
:func:`ergorow_ros.model.reconstruction.reconstruct`), and q5..q8 the signed polar angles
and folded azimuths of E - S and H - E (``reconstruction._polar_azimuth``).

Derivatives: second-order forward-mode jets (:mod:`ergorow_ros.synth.jets`). The whole
chain (smooth steps, arcsin, the arm construction, arctan2 of the spherical angles) is
evaluated once on (value, d/dt, d^2/dt^2) triples, so qd and qdd are exact up to rounding
and need no hand-derived formula per coordinate (the chain rule through five nested
functions of the arm is where hand-written derivatives go wrong) and no step size (a
finite-difference stencil multiplies the rounding of q by 1/h^2). The shoulder's velocity
and acceleration are the model's own open-chain point kinematics
(:func:`ergorow_ros.model.open_chain.chain_state`), fed with the jets of q1..q4.
"""

from __future__ import annotations

from functools import cache
import itertools

import numpy as np

from ergorow_ros.errors import ParameterError
from ergorow_ros.model.kinematics import joint_positions
from ergorow_ros.model.open_chain import chain_state
from ergorow_ros.model.params import SegmentParams
from ergorow_ros.synth import families, jets
from ergorow_ros.synth.config import SynthConfig
from ergorow_ros.synth.families import MotionFamily
from ergorow_ros.synth.jets import Jet

_DEG = np.pi / 180.0
# Key postures (phase, value) per channel; between knots a smooth transition.
_Q1 = ((0.0, 118.2 * _DEG), (0.30, 170.0 * _DEG), (0.62, 170.0 * _DEG), (1.0, 118.2 * _DEG))
_Q3 = ((0.0, 75.8 * _DEG), (0.05, 75.8 * _DEG), (0.35, 108.0 * _DEG), (0.50, 108.0 * _DEG),
       (0.70, 75.8 * _DEG), (1.0, 75.8 * _DEG))
_Q4 = ((0.0, 75.8 * _DEG), (0.05, 75.8 * _DEG), (0.35, 112.0 * _DEG), (0.50, 112.0 * _DEG),
       (0.70, 75.8 * _DEG), (1.0, 75.8 * _DEG))
# Elbow bend and flare: fraction of their finish values (straight arms, no flare: 0).
_ARM = ((0.0, 0.0), (0.20, 0.0), (0.40, 1.0), (0.45, 1.0), (0.58, 0.0), (1.0, 0.0))
_FLARE = _ARM

_FLAT_EDGE = 1.0 / 700.0
"""Below this, exp(-1/x) (< 1e-304) and its derivatives are taken as 0."""
_MIN_ARM_TILT = np.sin(5.0 * _DEG)
"""Least sine of the shoulder-hand line's angle from the vertical (dy7 ~ 1/sine there)."""


def _flat_exp(x: Jet) -> Jet:
    """exp(-1/x) for x > 0, 0 for x <= 0: C-infinity, all derivatives 0 at x = 0."""
    inside = x.v > _FLAT_EDGE
    safe = jets.where(inside, x, 1.0)
    return jets.where(inside, jets.exp(-1.0 / safe), 0.0)


def smooth_step(x: Jet) -> Jet:
    """C-infinity step from 0 (x <= 0) to 1 (x >= 1): f(x) / (f(x) + f(1 - x))."""
    a, b = _flat_exp(x), _flat_exp(1.0 - x)
    step = a / (a + b)                        # a + b >= exp(-2) on [0, 1]
    return jets.where(x.v <= 0.0, 0.0, jets.where(x.v >= 1.0, 1.0, step))


def profile(knots: tuple[tuple[float, float], ...], phase: Jet) -> Jet:
    """Channel value along ``phase`` in [0, 1), moving smoothly between the key postures."""
    out = Jet(np.full(phase.shape, knots[0][1]))
    for (p0, v0), (p1, v1) in itertools.pairwise(knots):
        out = out + (v1 - v0) * smooth_step((phase - p0) / (p1 - p0))
    return out


def phase_jet(t_s: np.ndarray, cfg: SynthConfig) -> Jet:
    """Profile phase in [0, 1) at ``t_s`` (s from the first catch): the drive is 0-40 %.

    The cycle phase ``t / period`` (mod 1, d/dt = 1 / period), warped when the drive takes
    another share of the period than 40 % (:func:`~ergorow_ros.synth.families.warp_phase`).
    """
    t_s = np.asarray(t_s, dtype=float)
    phase = Jet(np.mod(t_s / cfg.period_s, 1.0), np.full(t_s.shape, 1.0 / cfg.period_s))
    return families.warp_phase(phase, cfg.drive_share)


@cache
def _smooth_coefficients(n: int = 4096) -> tuple[np.ndarray, ...]:
    """Fourier coefficients of the ``smooth`` family's q1, q3, q4 (paper profiles, truncated)."""
    grid = Jet(np.arange(n) / n)
    return tuple(families.truncated_fourier(profile(knots, grid).v, families.SMOOTH_HARMONICS)
                 for knots in (_Q1, _Q3, _Q4))


def _body(phase: Jet, p: SegmentParams, motion: str = MotionFamily.PAPER) -> list[Jet]:
    if motion == MotionFamily.SMOOTH:
        q1, q3, q4 = (families.fourier_series(c, phase) for c in _smooth_coefficients())
    else:
        knots = ((_Q1, _Q3, _Q4) if motion == MotionFamily.PAPER
                 else (families.SHARP_Q1, families.SHARP_Q3, families.SHARP_Q4))
        q1, q3, q4 = (profile(k, phase) for k in knots)
    q2 = jets.arcsin(p.l[0] / p.l[1] * jets.sin(q1))
    return [q1, q2, q3, q4]


def body_posture(phase: np.ndarray, p: SegmentParams,
                 motion: str = MotionFamily.PAPER) -> np.ndarray:
    """q1..q4 over the profile phase (hip constraint exact), shape ``(..., 4)``."""
    return jets.stack(_body(Jet(phase), p, motion)).v


def finish_phase(motion: str) -> float:
    """Profile phase of the finish (largest elbow bend) of a motion family."""
    return families.SMOOTH_ARM_PEAK if motion == MotionFamily.SMOOTH else families.PROFILE_DRIVE


def _finish_bend(cfg: SynthConfig) -> float:
    """Elbow bend beta at the finish: the hand at h, ``clearance`` in front of the trunk line."""
    p = cfg.params
    q = np.zeros(8)
    q[:4] = body_posture(np.array(finish_phase(cfg.motion)), p, cfg.motion)
    pts = joint_positions(q, p)
    lumbar, shoulder = pts[3, 1:], pts[4, 1:]
    trunk_y = lumbar[0] + (cfg.h - lumbar[1]) / np.tan(q[3])
    hand = np.array([trunk_y + cfg.finish_clearance_m, cfg.h])
    reach = float(np.linalg.norm(shoulder - hand))
    l5, l6 = p.l[4], p.l[5]
    if not abs(l5 - l6) < reach < l5 + l6:
        raise ParameterError('finish_clearance_m', cfg.finish_clearance_m,
                             f'puts the hand out of reach at the finish (|S-H| = {reach:.3f} m)')
    return float(np.arccos((reach**2 - l5**2 - l6**2) / (2.0 * l5 * l6)))


def _polar_azimuth(v: Jet) -> tuple[Jet, Jet]:
    """Signed polar angle from the downward vertical and folded azimuth of v (..., 3)."""
    az = jets.arctan2(v[..., 0], v[..., 1])
    az = az.shift(np.where(az.v > np.pi / 2, -np.pi, np.where(az.v < -np.pi / 2, np.pi, 0.0)))
    horizontal = v[..., 0] * jets.sin(az) + v[..., 1] * jets.cos(az)
    return jets.arctan2(horizontal, -v[..., 2]), az


def _shoulder(q14: list[Jet], p: SegmentParams) -> Jet:
    """Shoulder point (..., 3) with its exact velocity and acceleration (open chain)."""
    body = jets.stack(q14)
    arms = np.zeros((*body.shape[:-1], 4))
    q, qd, qdd = (np.concatenate([x, arms], axis=-1) for x in (body.v, body.d, body.dd))
    ch = chain_state(q, qd, qdd, p)
    return Jet(ch.points[..., 4, :], ch.velocities[..., 4, :], ch.accelerations[..., 4, :])


def _arms(s: Jet, beta: Jet, flare: Jet, cfg: SynthConfig) -> list[Jet]:
    """q5..q8 from the shoulder, the elbow bend and the flare, the hand at (0, y7, h)."""
    l5, l6 = cfg.params.l[4], cfg.params.l[5]
    cb, sb = jets.cos(beta), jets.sin(beta)
    R = jets.sqrt(l5**2 + l6**2 + 2.0 * l5 * l6 * cb)
    a = l5 * (l5 + l6 * cb) / R
    rho = l5 * l6 * sb / R
    dz = cfg.h - s[..., 2]
    tilt2 = 1.0 - (dz / R) * (dz / R)          # sin^2 of the S-H line's angle from vertical
    if not np.all(tilt2.v > _MIN_ARM_TILT**2):
        raise ParameterError('handle_height', cfg.h,
                             'puts the shoulder-hand line (nearly) vertical or the hand '
                             'out of reach')
    uy, uz = jets.sqrt(tilt2), dz / R           # u = (H - S) / R, the hand in front (uy > 0)
    cf, sf = jets.cos(flare), jets.sin(flare)
    upper = jets.stack([rho * sf, a * uy + rho * cf * uz, a * uz - rho * cf * uy])
    fore = jets.stack([-(rho * sf), (R - a) * uy - rho * cf * uz,
                       (R - a) * uz + rho * cf * uy])
    q5, q6 = _polar_azimuth(upper)
    q7, q8 = _polar_azimuth(fore)
    return [q5, q6, q7, q8]


def arm_inputs(t_s: np.ndarray, cfg: SynthConfig) -> tuple[Jet, Jet]:
    """Jets of the elbow bend beta = pi - theta_elbow and of the flare at ``t_s`` (rad)."""
    phase = phase_jet(t_s, cfg)
    if cfg.motion == MotionFamily.SMOOTH:
        arm = families.raised_cosine(phase, families.SMOOTH_ARM_PEAK, families.SMOOTH_ARM_POWER)
        return _finish_bend(cfg) * arm, cfg.flare_deg * _DEG * arm
    return (_finish_bend(cfg) * profile(_ARM, phase),
            cfg.flare_deg * _DEG * profile(_FLARE, phase))


def exact_jets(t_s: np.ndarray, cfg: SynthConfig) -> Jet:
    """Jets of q1..q8 at ``t_s`` (s from the first catch), arrays of shape ``(..., 8)``."""
    q14 = _body(phase_jet(t_s, cfg), cfg.params, cfg.motion)
    beta, flare = arm_inputs(t_s, cfg)
    return jets.stack(q14 + _arms(_shoulder(q14, cfg.params), beta, flare, cfg))


def exact_state(t_s: np.ndarray, cfg: SynthConfig) -> tuple[np.ndarray, np.ndarray,
                                                             np.ndarray]:
    """q, qd, qdd at ``t_s``, each ``(..., 8)``: exact (analytic) derivatives."""
    q = exact_jets(t_s, cfg)
    return q.v, q.d, q.dd


def exact_q(t_s: np.ndarray, cfg: SynthConfig) -> np.ndarray:
    """Exact generalised coordinates at times ``t_s`` (s from the first catch), ``(..., 8)``."""
    return exact_jets(t_s, cfg).v
