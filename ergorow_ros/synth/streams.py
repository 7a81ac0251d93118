"""Noisy sensor streams and the exact truth at their stamps: what an ergometer publishes."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ergorow_ros.model.dynamics import paper_torques
from ergorow_ros.model.kinematics import hand_position
from ergorow_ros.model.reconstruction import anatomical_angles
from ergorow_ros.rows import KinematicRows
from ergorow_ros.synth.config import SynthConfig
from ergorow_ros.synth.forces import handle_force, seat_force
from ergorow_ros.synth.motion import exact_state
from ergorow_ros.topics import ANATOMICAL_NAMES, HANDLE_HEIGHT_NAME, HANDLE_NAME

_DEG = np.pi / 180.0


@dataclass(frozen=True)
class Truth(KinematicRows):
    """Exact values at the kinematic sample stamps.

    The fields of :class:`~ergorow_ros.rows.KinematicRows` (q, qd, qdd analytic, the forces
    of the profiles), then the paper torques and the stroke phases.
    """

    torques: np.ndarray
    """(N, 8) paper torques T1..T8 of the exact state, N m."""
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


ANATOMICAL_INPUT_NAMES = (*ANATOMICAL_NAMES, HANDLE_NAME, HANDLE_HEIGHT_NAME)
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
    angles = np.stack([ang[k] for k in ANATOMICAL_NAMES], axis=-1)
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
        finish_ns=cfg.start_ns + np.round((cycles + cfg.drive_share) * cfg.period_s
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
