"""External forces of the synthetic strokes (section 3.2): handle pull and seat support.

The forces follow the motion family (:mod:`~ergorow_ros.synth.families`) and its phase:
the profile phase of :func:`~ergorow_ros.synth.motion.phase_jet`, in which the drive is
0-40 % whatever ``drive_share`` is.
"""

from __future__ import annotations

import numpy as np

from ergorow_ros.synth import families
from ergorow_ros.synth.config import DRIVE_FRACTION, SynthConfig
from ergorow_ros.synth.families import MotionFamily
from ergorow_ros.synth.jets import Jet


def _phase(t_s: np.ndarray, cfg: SynthConfig) -> np.ndarray:
    phase = np.mod(np.asarray(t_s, dtype=float) / cfg.period_s, 1.0)
    if cfg.drive_share == DRIVE_FRACTION:
        return phase
    return families.warp_phase(Jet(phase), cfg.drive_share).v


def _bell(x: np.ndarray, peak: float, a: float = 2.0) -> np.ndarray:
    """Skewed bell x^a (1 - x)^b on [0, 1] with its maximum 1 at ``peak``; 0 outside."""
    b = a * (1.0 - peak) / peak
    xc = np.clip(x, 0.0, 1.0)
    return (xc / peak) ** a * ((1.0 - xc) / (1.0 - peak)) ** b


def _pull_shapes(phase: np.ndarray, cfg: SynthConfig) -> tuple[np.ndarray, np.ndarray]:
    """Drive bells (maximum 1) of F7y and F7z of the motion family at profile ``phase``."""
    if cfg.motion == MotionFamily.SMOOTH:
        k = families.SMOOTH_FORCE_POWER
        return tuple(families.raised_cosine(Jet(phase), at * DRIVE_FRACTION, k).v
                     for at in (cfg.pull_peak_at, cfg.vertical_peak_at))
    x = phase / DRIVE_FRACTION
    if cfg.motion == MotionFamily.SHARP:
        a = families.SHARP_RISE_EXPONENT
        return _bell(x, cfg.pull_peak_at, a), _bell(x, cfg.vertical_peak_at, a)
    return _bell(x, cfg.pull_peak_at), _bell(x, cfg.vertical_peak_at)


def handle_force(t_s: np.ndarray, cfg: SynthConfig) -> tuple[np.ndarray, np.ndarray]:
    """(F7y, F7z) in N at ``t_s``: drive bells, recoil tension in the recovery (sec. 3.2).

    The force of the rower on the handle: F7y < 0 while pulling, F7z <= 0 (pulling down).
    """
    pull, vertical = _pull_shapes(_phase(t_s, cfg), cfg)
    fy = -(cfg.recoil_force_n + (cfg.peak_handle_force_n - cfg.recoil_force_n) * pull)
    fz = -cfg.peak_vertical_force_n * vertical
    return fy, fz


def seat_force(t_s: np.ndarray, cfg: SynthConfig) -> np.ndarray:
    """F_seat in N at ``t_s``: a bell peaking as legs and trunk reach full extension."""
    offset = np.mod(_phase(t_s, cfg) - cfg.seat_peak_phase + 0.5, 1.0) - 0.5
    return cfg.seat_base_n + cfg.seat_peak_n * np.exp(-0.5 * (offset / cfg.seat_width) ** 2)
