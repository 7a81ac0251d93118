r"""Physical plausibility of the inputs and of the result rows: limits, screens, reason codes.

A sensor fault or a bad publisher can deliver values no rower produces: a 1e12 N handle force,
a knee at 20 rad, a negative seat force, a jump of 40 degrees in one sample. Two stages
keep them out of the published torques.

1. **Input samples** (before the estimator, like NaN samples): a sample outside the ranges
   of :class:`PlausibilityLimits` (``angle_out_of_range``, ``handle_out_of_range``,
   ``force_out_of_range``) or changing from the last accepted sample of its stream faster
   than a human can (``angle_rate_out_of_range``, ``handle_rate_out_of_range``,
   ``force_rate_out_of_range``) is rejected and counted with that reason. A rejected sample
   leaves no trace: the valid samples around it give exactly the rows they give alone.
2. **Result rows** whose estimates are still implausible (a step that persisted long
   enough to be accepted, a filter fed by a bad run) get :class:`RowQuality` bits in
   ``Results.quality``; their torques, moments and stretcher residual become NaN, and so
   does the implausible quantity itself (qd for a rate, qdd for an acceleration, the forces
   for a force), so nothing implausible is published as valid. Each flagged row is counted
   once per reason (``flagged.<reason>``).

The rate test compares a sample with the last *accepted* one, over the time between them:

.. math::

    |x_k - x_r| \le \dot x_{max} (t_k - t_r) + \Delta x_{tol},

so one glitch is rejected alone, and a real step (a sensor re-zeroed) is accepted after
about :math:`(\text{step} - \Delta x_{tol}) / \dot x_{max}`, 0.1 s for a 6 rad step
(the row check then flags the rows whose window spans it). :math:`\Delta x_{tol}` covers
the sensor noise at high rates (at 1 kHz the rate term alone allows 0.06 rad).

Angles are checked in the model's conventions (design brief section 1; Fig. 4 of the paper),
computed from q after the input conversion, so both joint-state layouts are checked alike:
theta_ankle = q1 - alpha, theta_knee = q1 - q2 (pi = straight), theta_lumbosacral = q3 - q2,
theta_thoracolumbar = q4 - q3 + pi (pi = in line), the included elbow angle (pi = straight),
the polar angles q5, q7 of upper arm and forearm from the downward vertical, and the azimuths
q6, q8. The model's zeros are not the clinical ones (alpha = 0 in Tables 1-2 measures the
shank from the horizontal; the pelvis line runs from the hip to L5), so each range is the
clinical range of motion moved to the model's zero and widened by about 15 degrees for
sensor offsets, never narrower than what the paper's scenarios reach (docs/node.md,
"Plausibility limits", lists every default with its source).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from enum import IntFlag, StrEnum
import math

import numpy as np

from ergorow_ros.errors import ParameterError
from ergorow_ros.model.kinematics import hand_position
from ergorow_ros.model.params import SegmentParams
from ergorow_ros.stream.results import Results


class Implausible(StrEnum):
    """Reason codes of implausible input samples (rejected) and result rows (flagged)."""

    ANGLE = 'angle_out_of_range'
    HANDLE = 'handle_out_of_range'
    FORCE = 'force_out_of_range'
    ANGLE_RATE = 'angle_rate_out_of_range'
    HANDLE_RATE = 'handle_rate_out_of_range'
    FORCE_RATE = 'force_rate_out_of_range'
    ANGLE_ACCEL = 'angle_accel_out_of_range'
    TORQUE = 'torque_out_of_range'


class RowQuality(IntFlag):
    """Bits of ``Results.quality``: why a row is implausible (0 = plausible)."""

    NONE = 0
    ANGLE_RATE = 1
    """A joint angular speed (qd) beyond ``angle_rate_radps``: qd is NaN."""
    ANGLE_ACCEL = 2
    """A joint angular acceleration (qdd) beyond ``angle_accel_radps2``: qdd is NaN."""
    FORCE = 4
    """A filtered force outside the input ranges: the forces are NaN."""
    TORQUE = 8
    """A paper torque or Newton-Euler moment beyond ``torque_nm``."""


ROW_REASONS: dict[RowQuality, Implausible] = {
    RowQuality.ANGLE_RATE: Implausible.ANGLE_RATE,
    RowQuality.ANGLE_ACCEL: Implausible.ANGLE_ACCEL,
    RowQuality.FORCE: Implausible.FORCE,
    RowQuality.TORQUE: Implausible.TORQUE,
}
"""The reason code counted for each :class:`RowQuality` bit."""

_RANGES = ('ankle_rad', 'knee_rad', 'lumbosacral_rad', 'thoracolumbar_rad', 'elbow_rad',
           'upper_arm_polar_rad', 'forearm_polar_rad', 'handle_y_m', 'handle_z_m')
_ANATOMICAL = ('ankle', 'knee', 'lumbosacral', 'thoracolumbar', 'elbow')
_RATE_COLUMNS = [0, 1, 2, 3]
"""q columns of the angle-rate test on input: the body angles q1..q4. The arm angles are
tested through the hand they move: reconstructed from the handle near straight arms, where
the elbow angle is ill-conditioned, q5 and q7 swing by 0.2 rad between 1 kHz samples of
valid data, and the azimuths q6, q8 turn arbitrarily fast near the vertical."""


@dataclass(frozen=True)
class PlausibilityLimits:
    """Limits beyond which an input sample or a result row is not a rower's (SI units).

    Ranges are ``(low, high)`` pairs; magnitudes are upper bounds of a vector norm or an
    absolute value. Defaults and sources: docs/node.md, "Plausibility limits".

    Attributes
    ----------
    ankle_rad, knee_rad, lumbosacral_rad, thoracolumbar_rad, elbow_rad : anatomical angles
        in the model's conventions (module notes), rad.
    upper_arm_polar_rad, forearm_polar_rad : q5 and q7, from the downward vertical, rad.
    arm_azimuth_rad : bound of |q6| and |q8|, rad.
    handle_y_m, handle_z_m : handle position (y7, z7) in the ``ergometer`` frame, m.
    handle_force_n : bound of |F_handle|, N.
    seat_force_min_n : lowest vertical seat force F_seat, N (a seat cannot pull; the rest
        is load-cell offset and the seat's own inertia).
    seat_force_bw : bound of |F_seat| in body weights (model mass times g).
    stretcher_force_n, stretcher_torque_nm : bounds of the stretcher force and moment.
    angle_rate_radps, angle_step_rad : angular speed and noise allowance of the rate test
        (q1..q4 on input; the angular speed of every segment on the rows).
    handle_speed_mps, handle_step_m : the same for the hand position (y7, z7).
    force_rate_nps, force_step_n : the same for every force component.
    angle_accel_radps2 : bound of the estimated angular accelerations (rows).
    torque_nm : bound of every paper torque and Newton-Euler moment (rows).
    """

    ankle_rad: tuple[float, float] = (math.radians(30.0), math.radians(200.0))
    knee_rad: tuple[float, float] = (math.radians(20.0), math.radians(195.0))
    lumbosacral_rad: tuple[float, float] = (math.radians(-30.0), math.radians(220.0))
    thoracolumbar_rad: tuple[float, float] = (math.radians(105.0), math.radians(255.0))
    elbow_rad: tuple[float, float] = (math.radians(20.0), math.pi)
    upper_arm_polar_rad: tuple[float, float] = (-math.pi / 2, math.pi)
    forearm_polar_rad: tuple[float, float] = (-math.pi / 2, math.pi)
    arm_azimuth_rad: float = math.pi
    handle_y_m: tuple[float, float] = (-1.5, 1.0)
    handle_z_m: tuple[float, float] = (-0.5, 1.5)
    handle_force_n: float = 3000.0
    seat_force_min_n: float = -50.0
    seat_force_bw: float = 3.0
    stretcher_force_n: float = 4000.0
    stretcher_torque_nm: float = 2000.0
    angle_rate_radps: float = 60.0
    angle_step_rad: float = 0.1
    handle_speed_mps: float = 10.0
    handle_step_m: float = 0.05
    force_rate_nps: float = 50_000.0
    force_step_n: float = 200.0
    angle_accel_radps2: float = 5000.0
    torque_nm: float = 5000.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in _RANGES:
                lo, hi = (float(v) for v in value)
                if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
                    raise ParameterError(f.name, value, 'must be a finite (low, high) pair '
                                         'with low < high')
                object.__setattr__(self, f.name, (lo, hi))
            elif f.name == 'seat_force_min_n':
                if not np.isfinite(value) or value > 0:
                    raise ParameterError(f.name, value, 'must be finite and <= 0 (N)')
            elif isinstance(value, bool) or not np.isfinite(value) or value <= 0:
                raise ParameterError(f.name, value, 'must be a finite number > 0')

    def seat_force_max_n(self, params: SegmentParams) -> float:
        """Upper bound of |F_seat| in N: ``seat_force_bw`` body weights of ``params``."""
        return self.seat_force_bw * params.total_mass * params.g


def _outside(x: np.ndarray, limits: tuple[float, float]) -> np.ndarray:
    return (x < limits[0]) | (x > limits[1])


def _first_reason(checks: list[tuple[Implausible, np.ndarray]],
                  n: int) -> tuple[np.ndarray, dict[str, int]]:
    """Keep mask and counts: each rejected sample counted once, under its first reason."""
    bad = np.zeros(n, dtype=bool)
    counts: dict[str, int] = {}
    for reason, mask in checks:
        new = mask & ~bad
        if new.any():
            counts[reason.value] = counts.get(reason.value, 0) + int(new.sum())
            bad |= new
    return ~bad, counts


def joint_ranges(q: np.ndarray, limits: PlausibilityLimits, params: SegmentParams,
                 hand: np.ndarray | None = None) -> tuple[np.ndarray, dict[str, int]]:
    """Range screen of joint-state samples given as q ``(n, 8)``: keep mask, reason counts.

    ``hand`` is the hand position ``(n, 3)`` of q if already computed.

    >>> from ergorow_ros.model import paper_params
    >>> q = np.radians([[118.2, 73.4, 75.8, 75.8, 30.0, 0.0, 30.0, 0.0]] * 2)
    >>> q[1, 0] = 20.0                      # a shank at 20 rad
    >>> keep, counts = joint_ranges(q, PlausibilityLimits(), paper_params())
    >>> keep.tolist(), counts
    ([True, False], {'angle_out_of_range': 1})
    """
    # the anatomical angles of reconstruction.anatomical_angles, the elbow from the dot
    # product of the arm directions (accurate enough for a range)
    s5, c5, s7, c7 = np.sin(q[:, 4]), np.cos(q[:, 4]), np.sin(q[:, 6]), np.cos(q[:, 6])
    cos_bend = np.clip(s5 * s7 * np.cos(q[:, 5] - q[:, 7]) + c5 * c7, -1.0, 1.0)
    angles = {'ankle': q[:, 0] - params.foot_angle, 'knee': q[:, 0] - q[:, 1],
              'lumbosacral': q[:, 2] - q[:, 1], 'thoracolumbar': q[:, 3] - q[:, 2] + np.pi,
              'elbow': np.pi - np.arccos(cos_bend)}
    bad_angle = np.zeros(q.shape[0], dtype=bool)
    for name in _ANATOMICAL:
        bad_angle |= _outside(angles[name], getattr(limits, f'{name}_rad'))
    bad_angle |= _outside(q[:, 4], limits.upper_arm_polar_rad)
    bad_angle |= _outside(q[:, 6], limits.forearm_polar_rad)
    bad_angle |= (np.abs(q[:, 5]) > limits.arm_azimuth_rad) | \
        (np.abs(q[:, 7]) > limits.arm_azimuth_rad)
    hand = hand_position(q, params) if hand is None else hand
    bad_hand = _outside(hand[:, 1], limits.handle_y_m) | _outside(hand[:, 2], limits.handle_z_m)
    return _first_reason([(Implausible.ANGLE, bad_angle), (Implausible.HANDLE, bad_hand)],
                         q.shape[0])


def force_ranges(stream: str, force: np.ndarray, limits: PlausibilityLimits,
                 params: SegmentParams) -> tuple[np.ndarray, dict[str, int]]:
    """Range screen of wrench samples of ``stream``: keep mask and reason counts.

    ``force`` is ``(n, 3)`` (handle, seat: force xyz) or ``(n, 6)`` (stretcher: force and
    torque). Non-finite samples are kept: the estimator rejects them as ``nonfinite``.
    """
    # a cheap sufficient test first: a norm is at most sqrt(3) times the largest component
    size = float(np.abs(force).max(initial=0.0)) * math.sqrt(3.0)  # NaN: the full test
    bound = {'handle': limits.handle_force_n, 'seat': limits.seat_force_max_n(params),
             'stretcher': min(limits.stretcher_force_n, limits.stretcher_torque_nm)}[stream]
    if size <= bound and (stream != 'seat' or float(force[:, 2].min(initial=0.0))
                          >= limits.seat_force_min_n):
        return np.ones(force.shape[0], dtype=bool), {}
    finite = np.isfinite(force).all(axis=1)
    norm = np.linalg.norm(force[:, :3], axis=1)
    if stream == 'handle':
        bad = norm > limits.handle_force_n
    elif stream == 'seat':
        bad = (force[:, 2] < limits.seat_force_min_n) | (norm > limits.seat_force_max_n(params))
    else:
        bad = (norm > limits.stretcher_force_n) | \
            (np.linalg.norm(force[:, 3:6], axis=1) > limits.stretcher_torque_nm)
    return _first_reason([(Implausible.FORCE, bad & finite)], force.shape[0])


class RateScreen:
    """Rate-of-change screen of one stream against its last accepted sample (module notes).

    Explicit state (the last accepted stamp and channels); :meth:`screen` over chunks equals
    one pass. Non-finite samples, and samples whose stamp is not newer than every finite one
    before, are kept unchecked and never become the reference: the estimator rejects them
    (``nonfinite``, ``duplicate_stamp``, ``backwards_stamp``) by the same rule.

    Parameters
    ----------
    rate : (C,) largest plausible rate of each channel, per s.
    step : (C,) allowance added to ``rate * dt`` (noise), channel units.
    reason : the reason code of a rejection.
    """

    def __init__(self, rate: np.ndarray, step: np.ndarray, reason: Implausible) -> None:
        self.rate = np.asarray(rate, dtype=float)
        self.step = np.asarray(step, dtype=float)
        self.reason = reason
        self.reset()

    def reset(self) -> None:
        """Forget the reference sample (a new epoch, a restarted stream)."""
        self._t: int | None = None
        self._y: np.ndarray | None = None

    def _exceeds(self, dt_ns: np.ndarray, dy: np.ndarray) -> np.ndarray:
        allowed = self.rate * (dt_ns[:, None] * 1e-9) + self.step
        return (np.abs(dy) > allowed).any(axis=1)

    def screen(self, t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, dict[str, int]]:
        """Keep mask of samples ``t`` (n,) int64 ns, channels ``y`` (n, C); reason counts."""
        n = t.shape[0]
        keep = np.ones(n, dtype=bool)
        if not n:
            return keep, {}
        if self._t is not None:  # the usual chunk: increasing, finite, plausible
            prev_t = np.concatenate(([self._t], t[:-1]))
            if (t > prev_t).all() and np.isfinite(y).all():
                prev_y = np.concatenate((self._y[None], y[:-1]))
                if not self._exceeds(t - prev_t, y - prev_y).any():
                    self._t, self._y = int(t[-1]), y[-1].copy()
                    return keep, {}
        low = np.iinfo(np.int64).min
        finite = np.isfinite(y).all(axis=1)
        before = np.maximum.accumulate(np.r_[low if self._t is None else self._t,
                                             np.where(finite, t, low)[:-1]])
        chain = np.flatnonzero(finite & (t > before))
        keep[chain] = self._chain(t[chain], y[chain])
        rejected = int(n - keep.sum())
        return keep, ({self.reason.value: rejected} if rejected else {})

    def _chain(self, t: np.ndarray, y: np.ndarray) -> np.ndarray:
        """The rate test on strictly increasing stamps; updates the reference."""
        m = t.shape[0]
        keep = np.ones(m, dtype=bool)
        i = 0
        if self._t is None and m:
            self._t, self._y = int(t[0]), y[0].copy()
            i = 1
        while i < m:
            prev_t = np.r_[self._t, t[i:m - 1]]
            prev_y = np.vstack([self._y[None], y[i:m - 1]])
            bad = self._exceeds(t[i:] - prev_t, y[i:] - prev_y)
            if not bad.any():
                self._t, self._y = int(t[-1]), y[-1].copy()
                return keep
            k = i + int(np.argmax(bad))
            if k > i:
                self._t, self._y = int(t[k - 1]), y[k - 1].copy()
            after = k + 1
            ok = ~self._exceeds(t[after:] - self._t, y[after:] - self._y)
            j = after + (int(np.argmax(ok)) if ok.any() else m - after)
            keep[k:j] = False
            i = j
        return keep


def joint_rate_screen(limits: PlausibilityLimits) -> RateScreen:
    """The rate screen of the joint states: q1..q4 (rad), then the hand y7, z7 (m)."""
    n = len(_RATE_COLUMNS)
    return RateScreen(np.r_[np.full(n, limits.angle_rate_radps), [limits.handle_speed_mps] * 2],
                      np.r_[np.full(n, limits.angle_step_rad), [limits.handle_step_m] * 2],
                      Implausible.ANGLE_RATE)


def joint_rate_channels(q: np.ndarray, hand: np.ndarray) -> np.ndarray:
    """Channels of :func:`joint_rate_screen` from q ``(n, 8)`` and the hand ``(n, 3)``."""
    return np.concatenate([q[:, _RATE_COLUMNS], hand[:, 1:]], axis=1)


def force_rate_screen(limits: PlausibilityLimits) -> RateScreen:
    """The rate screen of a wrench stream's three force components (N)."""
    return RateScreen(np.full(3, limits.force_rate_nps), np.full(3, limits.force_step_n),
                      Implausible.FORCE_RATE)


def _segment_rates(q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """Angular speeds of shank, thigh, pelvis, trunk, upper arm, forearm, ``(n, 6)``.

    A spherical angle pair turns the segment at sqrt(polar'^2 + sin^2(polar) azimuth'^2).
    """
    upper = np.hypot(qd[:, 4], np.sin(q[:, 4]) * qd[:, 5])
    fore = np.hypot(qd[:, 6], np.sin(q[:, 6]) * qd[:, 7])
    return np.concatenate([np.abs(qd[:, :4]), upper[:, None], fore[:, None]], axis=1)


def _all_plausible(res: Results, limits: PlausibilityLimits, seat_max: float) -> bool:
    """A cheap sufficient test that no row is flagged (bounds of the norms by the maxima).

    A segment speed sqrt(a^2 + sin^2(p) b^2) is at most 2 max(|a|, |b|), a 3-vector norm at
    most sqrt(3) times its largest component. NaN anywhere (a stalled force) gives False:
    the full test decides.
    """
    def peak(x: np.ndarray) -> float:
        return float(np.abs(x).max(initial=0.0))

    return bool(2 * peak(res.qd) <= limits.angle_rate_radps
                and 2 * peak(res.qdd) <= limits.angle_accel_radps2
                and peak(res.torques) <= limits.torque_nm
                and math.sqrt(3.0) * peak(res.moments) <= limits.torque_nm
                and peak(res.handle_fy) + peak(res.handle_fz) <= limits.handle_force_n
                and peak(res.seat_fz) <= seat_max
                and float(res.seat_fz.min(initial=0.0)) >= limits.seat_force_min_n)


def check_rows(res: Results, limits: PlausibilityLimits,
               params: SegmentParams) -> tuple[Results, dict[str, int]]:
    """Flag implausible rows (module notes): the marked results and the rows per reason.

    Rows without a flag are returned unchanged (the same arrays when no row is flagged).
    """
    n = len(res)
    if not n:
        return res, {}
    seat_max = limits.seat_force_max_n(params)
    if _all_plausible(res, limits, seat_max):
        return res if res.quality.shape == (n,) else replace(
            res, quality=np.zeros(n, dtype=np.uint16)), {}
    with np.errstate(invalid='ignore'):
        rate = (_segment_rates(res.q, res.qd) > limits.angle_rate_radps).any(axis=1)
        accel = (_segment_rates(res.q, res.qdd) > limits.angle_accel_radps2).any(axis=1)
        force = (np.hypot(res.handle_fy, res.handle_fz) > limits.handle_force_n) \
            | (res.seat_fz < limits.seat_force_min_n) | (np.abs(res.seat_fz) > seat_max)
        torque = (np.abs(res.torques) > limits.torque_nm).any(axis=1)
        if res.moments.shape[1]:
            torque |= (np.linalg.norm(res.moments, axis=2) > limits.torque_nm).any(axis=1)
    quality = np.zeros(n, dtype=np.uint16)
    for bit, rows in ((RowQuality.ANGLE_RATE, rate), (RowQuality.ANGLE_ACCEL, accel),
                      (RowQuality.FORCE, force), (RowQuality.TORQUE, torque)):
        quality[rows] |= np.uint16(bit)
    counts = {ROW_REASONS[bit].value: int(np.count_nonzero(quality & bit))
              for bit in ROW_REASONS if np.any(quality & bit)}
    if not counts:
        return replace(res, quality=quality), counts
    flagged = quality != 0

    def nan(x: np.ndarray, rows: np.ndarray) -> np.ndarray:
        if not rows.any() or not x.size:
            return x
        x = x.copy()
        x[rows] = np.nan
        return x

    return replace(res, qd=nan(res.qd, rate), qdd=nan(res.qdd, accel),
                   seat_fz=nan(res.seat_fz, force), handle_fy=nan(res.handle_fy, force),
                   handle_fz=nan(res.handle_fz, force), torques=nan(res.torques, flagged),
                   moments=nan(res.moments, flagged),
                   stretcher_residual=nan(res.stretcher_residual, flagged),
                   quality=quality), counts
