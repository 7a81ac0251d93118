"""Synthesiser of the paper's scenarios A and B (section 3.2) with exact ground truth.

Both scenarios share one body motion; only the handle height h differs (A: h = 0.17 m,
y7(0) = 0.20 m; B: h = 0.30 m, y7(0) = 0.33 m, eq. 9 with straight arms at the catch). One
stroke cycle, in phase phi in [0, 1):

* drive 0-40 %: legs extend (0-30 %), the trunk swings back (5-35 %), the arms stay straight
  over 0-20 % (eqs. 6, 8, 9) and then bend until the hand reaches the torso at 40 %;
* recovery 40-100 %: arms extend (45-58 %), trunk forward (50-70 %), legs compress (62-100 %).

Every channel moves between key postures with a C-infinity transition, the hip constraint
l1 sin q1 = l2 sin q2 holds exactly (q2 from q1) and the hand stays at height h (the arms are
reconstructed with :func:`ergorow_ros.model.reconstruction.reconstruct`). Forces follow
section 3.2: a bell in F7y peaking near 950 N (F7y < 0 while pulling), a reverse bell in F7z,
a constant recoil tension in the recovery and a bell-shaped seat force peaking when legs and
trunk are extended. Ground truth q, qd, qdd comes from the exact trajectory function,
differentiated by a sixth-order central stencil (step 0.1 ms, error below 1e-6 rad/s^2), and
the exact torques from :func:`ergorow_ros.model.paper_torques`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import itertools

import numpy as np

from ergorow_ros.errors import ParameterError
from ergorow_ros.model.dynamics import paper_torques
from ergorow_ros.model.kinematics import hand_position
from ergorow_ros.model.params import SegmentParams, paper_params
from ergorow_ros.model.reconstruction import anatomical_angles, reconstruct

SCENARIO_HEIGHTS = {'A': 0.17, 'B': 0.30}
"""Handle height h (m) of the paper's scenarios."""

DRIVE_FRACTION = 0.40
"""The drive occupies 0-40 % of the cycle, as in the paper's figures."""

_DEG = np.pi / 180.0
# Key postures (phase, value) per channel; between knots a smooth transition.
_Q1 = ((0.0, 118.2 * _DEG), (0.30, 170.0 * _DEG), (0.62, 170.0 * _DEG), (1.0, 118.2 * _DEG))
_Q3 = ((0.0, 75.8 * _DEG), (0.05, 75.8 * _DEG), (0.35, 108.0 * _DEG), (0.50, 108.0 * _DEG),
       (0.70, 75.8 * _DEG), (1.0, 75.8 * _DEG))
_Q4 = ((0.0, 75.8 * _DEG), (0.05, 75.8 * _DEG), (0.35, 112.0 * _DEG), (0.50, 112.0 * _DEG),
       (0.70, 75.8 * _DEG), (1.0, 75.8 * _DEG))
# Arm extension: fraction of the way from straight (0) to the finish reach (1).
_ARM = ((0.0, 0.0), (0.20, 0.0), (0.40, 1.0), (0.45, 1.0), (0.58, 0.0), (1.0, 0.0))
_FLARE = ((0.0, 0.0), (0.20, 0.0), (0.40, 1.0), (0.45, 1.0), (0.58, 0.0), (1.0, 0.0))

_STENCIL_STEP_S = 1e-4
_D1 = np.array([-1, 9, -45, 0, 45, -9, 1]) / 60.0
_D2 = np.array([2, -27, 270, -490, 270, -27, 2]) / 180.0


@dataclass(frozen=True)
class SynthConfig:
    """What to synthesise; every field has a realistic default.

    Attributes
    ----------
    scenario : 'A' or 'B' (sets the handle height), or use ``handle_height`` directly.
    stroke_rate_spm : strokes per minute.
    strokes : number of strokes.
    kin_rate_hz, handle_rate_hz, seat_rate_hz : sensor rates.
    jitter : timestamp jitter as a fraction of each stream's period (uniform +-).
    angle_noise_deg, handle_noise_m, force_noise_n : white measurement noise (std).
    peak_handle_force_n, recoil_force_n, peak_vertical_force_n : handle force profile.
    seat_base_n, seat_peak_n : seat force profile (base plus bell).
    flare_deg : peak elbow flare out of the sagittal plane (0 = the 2D arms).
    finish_clearance_m : hand distance in front of the trunk line at the finish.
    start_ns : stamp of the first catch (ns).
    seed : random seed of the noise and jitter.
    """

    scenario: str = 'A'
    handle_height: float | None = None
    stroke_rate_spm: float = 26.0
    strokes: int = 6
    kin_rate_hz: float = 100.0
    handle_rate_hz: float = 500.0
    seat_rate_hz: float = 500.0
    jitter: float = 0.05
    angle_noise_deg: float = 0.3
    handle_noise_m: float = 0.001
    force_noise_n: float = 3.0
    peak_handle_force_n: float = 950.0
    recoil_force_n: float = 30.0
    peak_vertical_force_n: float = 80.0
    seat_base_n: float = 300.0
    seat_peak_n: float = 300.0
    flare_deg: float = 0.0
    finish_clearance_m: float = 0.12
    start_ns: int = 1_765_500_000_000_000_000
    seed: int = 0
    params: SegmentParams = field(default_factory=paper_params)

    def __post_init__(self) -> None:
        if self.handle_height is None and self.scenario not in SCENARIO_HEIGHTS:
            raise ParameterError('scenario', self.scenario,
                                 f'must be one of {sorted(SCENARIO_HEIGHTS)}')
        for name in ('stroke_rate_spm', 'kin_rate_hz', 'handle_rate_hz', 'seat_rate_hz'):
            if not getattr(self, name) > 0:
                raise ParameterError(name, getattr(self, name), 'must be positive')
        if self.strokes < 1:
            raise ParameterError('strokes', self.strokes, 'must be at least 1')
        if not 0 <= self.jitter < 0.5:
            raise ParameterError('jitter', self.jitter, 'must be in [0, 0.5)')

    @property
    def h(self) -> float:
        """Handle height in m."""
        return SCENARIO_HEIGHTS[self.scenario] if self.handle_height is None \
            else float(self.handle_height)

    @property
    def period_s(self) -> float:
        """Stroke period in s."""
        return 60.0 / self.stroke_rate_spm

    @property
    def duration_s(self) -> float:
        """Length of the recording in s."""
        return self.strokes * self.period_s


def _smooth_step(x: np.ndarray) -> np.ndarray:
    """C-infinity step from 0 (x <= 0) to 1 (x >= 1): f(x) / (f(x) + f(1 - x))."""
    x = np.clip(x, 0.0, 1.0)
    with np.errstate(divide='ignore', over='ignore'):
        a = np.where(x > 0, np.exp(-1.0 / np.where(x > 0, x, 1.0)), 0.0)
        b = np.where(x < 1, np.exp(-1.0 / np.where(x < 1, 1.0 - x, 1.0)), 0.0)
    return a / (a + b)


def _profile(knots: tuple[tuple[float, float], ...], phase: np.ndarray) -> np.ndarray:
    """Channel value at ``phase`` in [0, 1), moving smoothly between the key postures."""
    out = np.full(phase.shape, knots[0][1])
    for (p0, v0), (p1, v1) in itertools.pairwise(knots):
        out = out + (v1 - v0) * _smooth_step((phase - p0) / (p1 - p0))
    return out


def _bell(x: np.ndarray, peak: float) -> np.ndarray:
    """Skewed bell x^a (1 - x)^b on [0, 1] with its maximum 1 at ``peak``; 0 outside."""
    a, b = 2.0, 2.0 * (1.0 - peak) / peak
    xc = np.clip(x, 0.0, 1.0)
    return (xc / peak) ** a * ((1.0 - xc) / (1.0 - peak)) ** b


def body_posture(phase: np.ndarray, p: SegmentParams) -> np.ndarray:
    """q1..q4 over the cycle (hip constraint exact), shape ``(..., 4)``."""
    q1 = _profile(_Q1, phase)
    q2 = np.arcsin(p.l[0] / p.l[1] * np.sin(q1))
    return np.stack([q1, q2, _profile(_Q3, phase), _profile(_Q4, phase)], axis=-1)


def _finish_reach(cfg: SynthConfig) -> float:
    """Shoulder-hand distance at the finish: the hand at h, ``clearance`` before the trunk."""
    p = cfg.params
    q = np.zeros(8)
    q[:4] = body_posture(np.array(DRIVE_FRACTION), p)
    hip_y = p.l[0] * np.cos(q[0]) - p.l[1] * np.cos(q[1])
    lumbar = np.array([hip_y + p.l[2] * np.cos(q[2]), p.l[2] * np.sin(q[2])])
    trunk_y = lumbar[0] + (cfg.h - lumbar[1]) / np.tan(q[3])
    shoulder = lumbar + p.l[3] * np.array([np.cos(q[3]), np.sin(q[3])])
    hand = np.array([trunk_y + cfg.finish_clearance_m, cfg.h])
    reach = float(np.linalg.norm(shoulder - hand))
    if not abs(p.l[4] - p.l[5]) < reach < p.l[4] + p.l[5]:
        raise ParameterError('finish_clearance_m', cfg.finish_clearance_m,
                             f'puts the hand out of reach at the finish (|S-H| = {reach:.3f} m)')
    return reach


def exact_q(t_s: np.ndarray, cfg: SynthConfig) -> np.ndarray:
    """Exact generalised coordinates at times ``t_s`` (s from the first catch), ``(..., 8)``."""
    p = cfg.params
    phase = np.mod(np.asarray(t_s, dtype=float) / cfg.period_s, 1.0)
    q14 = body_posture(phase, p)
    full = np.zeros((*phase.shape, 8))
    full[..., :4] = q14
    ang = anatomical_angles(full, p)
    Y4 = p.l[0] * np.cos(q14[..., 0]) - p.l[1] * np.cos(q14[..., 1]) \
        + p.l[2] * np.cos(q14[..., 2]) + p.l[3] * np.cos(q14[..., 3])
    Z4 = p.l[2] * np.sin(q14[..., 2]) + p.l[3] * np.sin(q14[..., 3])
    straight = p.l[4] + p.l[5]
    reach = straight + (_finish_reach(cfg) - straight) * _profile(_ARM, phase)
    rise = np.sqrt(np.clip(reach**2 - (Z4 - cfg.h) ** 2, 0.0, None))
    rec = reconstruct(ang['ankle'], ang['knee'], ang['lumbosacral'], ang['thoracolumbar'],
                      Y4 + rise, np.full(phase.shape, cfg.h), p,
                      flare=cfg.flare_deg * _DEG * _profile(_FLARE, phase), tolerance=1e-9)
    if not np.all(rec.valid):
        raise ParameterError('handle_height', cfg.h, 'makes the synthetic arm pose unreachable')
    return rec.q


def exact_state(t_s: np.ndarray, cfg: SynthConfig) -> tuple[np.ndarray, np.ndarray,
                                                             np.ndarray]:
    """q, qd, qdd at ``t_s`` from the exact trajectory (sixth-order central stencil)."""
    t_s = np.asarray(t_s, dtype=float)
    h = _STENCIL_STEP_S
    taps = np.stack([exact_q(t_s + k * h, cfg) for k in range(-3, 4)])
    q = taps[3]
    qd = np.tensordot(_D1, taps, axes=1) / h
    qdd = np.tensordot(_D2, taps, axes=1) / h**2
    return q, qd, qdd


def handle_force(t_s: np.ndarray, cfg: SynthConfig) -> tuple[np.ndarray, np.ndarray]:
    """(F7y, F7z) in N at ``t_s``: drive bells, recoil tension in the recovery (sec. 3.2)."""
    phase = np.mod(np.asarray(t_s, dtype=float) / cfg.period_s, 1.0)
    x = phase / DRIVE_FRACTION
    fy = -(cfg.recoil_force_n
           + (cfg.peak_handle_force_n - cfg.recoil_force_n) * _bell(x, 0.4))
    fz = -cfg.peak_vertical_force_n * _bell(x, 0.45)
    return fy, fz


def seat_force(t_s: np.ndarray, cfg: SynthConfig) -> np.ndarray:
    """F_seat in N at ``t_s``: a bell peaking as legs and trunk reach full extension."""
    phase = np.mod(np.asarray(t_s, dtype=float) / cfg.period_s, 1.0)
    offset = np.mod(phase - 0.42 + 0.5, 1.0) - 0.5
    return cfg.seat_base_n + cfg.seat_peak_n * np.exp(-0.5 * (offset / 0.09) ** 2)


@dataclass(frozen=True)
class Truth:
    """Exact values at the kinematic sample stamps."""

    stamp_ns: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    seat_fz: np.ndarray
    handle_fy: np.ndarray
    handle_fz: np.ndarray
    torques: np.ndarray
    catch_ns: np.ndarray
    """Stamps of the catches (drive starts)."""
    finish_ns: np.ndarray
    """Stamps of the finishes (drive ends)."""


@dataclass(frozen=True)
class SensorStreams:
    """Noisy sensor samples as an ergometer would publish them, plus the truth."""

    joint_stamp_ns: np.ndarray
    joint_names: tuple[str, ...]
    joint_position: np.ndarray
    """(N, len(joint_names)) anatomical angles (rad), handle y7 and height (m)."""
    handle_stamp_ns: np.ndarray
    handle_fy: np.ndarray
    handle_fz: np.ndarray
    seat_stamp_ns: np.ndarray
    seat_fz: np.ndarray
    truth: Truth
    config: SynthConfig


ANATOMICAL_INPUT_NAMES = ('ankle', 'knee', 'lumbosacral', 'thoracolumbar', 'elbow', 'handle',
                          'handle_height')
"""JointState names written by the synthesiser (an ergometer without arm tracking)."""


def _stamps(rate_hz: float, cfg: SynthConfig, rng: np.random.Generator) -> np.ndarray:
    period = 1.0 / rate_hz
    n = int(np.floor(cfg.duration_s * rate_hz))
    t = np.arange(n) * period + rng.uniform(-cfg.jitter, cfg.jitter, n) * period
    t = np.clip(t, 0.0, None)
    return np.unique(np.round(t * 1e9).astype(np.int64))


def synthesize(cfg: SynthConfig | None = None) -> SensorStreams:
    """Synthesise noisy sensor streams and the exact truth for one recording."""
    cfg = cfg or SynthConfig()
    p = cfg.params
    rng = np.random.default_rng(cfg.seed)
    kin_ns = _stamps(cfg.kin_rate_hz, cfg, rng)
    t = kin_ns * 1e-9
    q, qd, qdd = exact_state(t, cfg)
    fy, fz = handle_force(t, cfg)
    fs = seat_force(t, cfg)
    torques = paper_torques(q, qd, qdd, fs, fy, fz, p)
    ang = anatomical_angles(q, p)
    hand = hand_position(q, p)
    angles = np.stack([ang[k] for k in ('ankle', 'knee', 'lumbosacral', 'thoracolumbar',
                                        'elbow')], axis=-1)
    angles = angles + rng.normal(0.0, cfg.angle_noise_deg * _DEG, angles.shape)
    handle = hand[:, 1:] + rng.normal(0.0, cfg.handle_noise_m, (len(t), 2))
    h_ns = _stamps(cfg.handle_rate_hz, cfg, rng)
    s_ns = _stamps(cfg.seat_rate_hz, cfg, rng)
    hy, hz = handle_force(h_ns * 1e-9, cfg)
    noise = cfg.force_noise_n
    cycles = np.arange(cfg.strokes)
    truth = Truth(
        stamp_ns=kin_ns + cfg.start_ns, q=q, qd=qd, qdd=qdd, seat_fz=fs, handle_fy=fy,
        handle_fz=fz, torques=torques,
        catch_ns=cfg.start_ns + np.round(cycles * cfg.period_s * 1e9).astype(np.int64),
        finish_ns=cfg.start_ns + np.round((cycles + DRIVE_FRACTION) * cfg.period_s
                                          * 1e9).astype(np.int64))
    return SensorStreams(
        joint_stamp_ns=kin_ns + cfg.start_ns, joint_names=ANATOMICAL_INPUT_NAMES,
        joint_position=np.concatenate([angles, handle], axis=1),
        handle_stamp_ns=h_ns + cfg.start_ns,
        handle_fy=hy + rng.normal(0.0, noise, len(h_ns)),
        handle_fz=hz + rng.normal(0.0, noise, len(h_ns)),
        seat_stamp_ns=s_ns + cfg.start_ns,
        seat_fz=seat_force(s_ns * 1e-9, cfg) + rng.normal(0.0, noise, len(s_ns)),
        truth=truth, config=cfg)


def noiseless(cfg: SynthConfig) -> SynthConfig:
    """The same configuration without noise or jitter (for exactness tests)."""
    return replace(cfg, jitter=0.0, angle_noise_deg=0.0, handle_noise_m=0.0, force_noise_n=0.0)
