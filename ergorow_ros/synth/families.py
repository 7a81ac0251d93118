r"""Motion families of the synthesiser: how the body moves and the forces follow.

Every family has exact (analytic) truth: its primary variables are closed-form functions of
the cycle phase, evaluated on jets (:mod:`~ergorow_ros.synth.jets`). They share the arm
construction, the hip constraint and the force model of :mod:`~ergorow_ros.synth.motion`
and :mod:`~ergorow_ros.synth.forces`; what differs is the shape of the primary variables
and of the force bells.

* ``paper`` (:attr:`MotionFamily.PAPER`, the default): key postures joined by C-infinity
  steps (:func:`~ergorow_ros.synth.motion.profile`), drive bells ``x^a (1 - x)^b`` with
  ``a = 2``. The paper's scenarios A and B.
* ``smooth``: few harmonics. q1, q3 and q4 are the first :data:`SMOOTH_HARMONICS`
  harmonics of the paper's profiles, rescaled to the same extremes; the elbow bend and the
  handle-force bells are raised-cosine powers :math:`((1 + \cos 2\pi(\phi - \phi_0)) / 2)^k`
  (exactly ``k`` harmonics). Nothing is zero over an interval: the arms are straight at one
  instant only, the pull never quite stops.
* ``sharp``: a sharp catch with many harmonics. The same key postures as ``paper``, but
  the legs and trunk move over shorter transitions (legs extend over 0-20 % of the cycle
  and compress over 80-100 %, against 0-30 % and 62-100 %; the trunk swings back over
  3-25 % and forward over 55-72 %, against 5-35 % and 50-70 %), and the
  pull rises steeply (bell exponent ``a = 1.25``: the force grows like ``x^1.25`` from the
  catch, a kink in its slope).

Any family can be combined with a drive share other than the paper's 40 %
(``SynthConfig.drive_share``): the cycle phase is warped smoothly (:func:`warp_phase`) so
that the drive, 0-40 % of every profile, takes ``drive_share`` of the stroke period: a
fast drive and a slow recovery for shares below 0.4.
"""

from __future__ import annotations

from enum import StrEnum

import numpy as np

from ergorow_ros.errors import ParameterError
from ergorow_ros.synth import jets
from ergorow_ros.synth.jets import Jet


class MotionFamily(StrEnum):
    """Motion families of :class:`~ergorow_ros.synth.config.SynthConfig` (``motion``)."""

    PAPER = 'paper'
    SMOOTH = 'smooth'
    SHARP = 'sharp'


PROFILE_DRIVE = 0.40
"""The drive occupies 0-40 % of the profile phase of every family."""

SMOOTH_HARMONICS = 3
"""Harmonics of the ``smooth`` family's body profiles."""

SMOOTH_ARM_POWER = 4
"""Power k of the ``smooth`` elbow bend (k harmonics; full width at half maximum 0.26)."""

SMOOTH_ARM_PEAK = 0.43
"""Profile phase of the ``smooth`` family's finish (largest elbow bend)."""

SMOOTH_FORCE_POWER = 4
"""Power k of the ``smooth`` handle-force bells."""

SHARP_RISE_EXPONENT = 1.25
"""Exponent ``a`` of the ``sharp`` pull bell ``x^a (1 - x)^b`` (``paper``: 2)."""

_DEG = np.pi / 180.0
# sharp: the paper's postures, shorter transitions at the catch
SHARP_Q1 = ((0.0, 118.2 * _DEG), (0.20, 170.0 * _DEG), (0.80, 170.0 * _DEG),
            (1.0, 118.2 * _DEG))
SHARP_Q3 = ((0.0, 75.8 * _DEG), (0.03, 75.8 * _DEG), (0.25, 108.0 * _DEG),
            (0.55, 108.0 * _DEG), (0.72, 75.8 * _DEG), (1.0, 75.8 * _DEG))
SHARP_Q4 = ((0.0, 75.8 * _DEG), (0.03, 75.8 * _DEG), (0.25, 112.0 * _DEG),
            (0.55, 112.0 * _DEG), (0.72, 75.8 * _DEG), (1.0, 75.8 * _DEG))


def check_family(motion: str) -> MotionFamily:
    """The :class:`MotionFamily` named ``motion``, or a ParameterError naming the choices."""
    try:
        return MotionFamily(motion)
    except ValueError:
        raise ParameterError('motion', motion,
                             f'must be one of {[m.value for m in MotionFamily]}') from None


def warp_amplitude(drive_share: float) -> float:
    r"""Amplitude ``b`` of the phase warp that gives the drive ``drive_share`` of the period.

    The warp is :math:`w(\phi) = \phi + \frac{b}{2\pi}(\sin 2\pi(\phi - c) + \sin 2\pi c)`
    with ``c = drive_share / 2`` (its speed-up is centred on the drive), so that
    ``w(0) = 0``, ``w(1) = 1`` and ``w(drive_share) = 0.4``:
    :math:`b = \pi (0.4 - d) / \sin(\pi d)`. It is monotone (a valid time warp) for
    ``|b| < 1``, i.e. drive shares in about [0.22, 0.61].

    Raises
    ------
    ParameterError
        If ``drive_share`` is outside (0, 1) or the warp would not be monotone.
    """
    d = float(drive_share)
    if not 0.0 < d < 1.0:
        raise ParameterError('drive_share', drive_share, 'must be in (0, 1)')
    b = np.pi * (PROFILE_DRIVE - d) / np.sin(np.pi * d)
    if not abs(b) < 0.95:
        raise ParameterError('drive_share', drive_share,
                             'must keep the phase warp monotone (about 0.23 to 0.60)')
    return float(b)


def warp_phase(phase: Jet, drive_share: float) -> Jet:
    """Profile phase (drive = 0-40 %) of the cycle phase ``phase`` (drive = ``drive_share``).

    Returns ``phase`` itself for ``drive_share == 0.4``. See :func:`warp_amplitude`.
    """
    if drive_share == PROFILE_DRIVE:
        return phase
    b = warp_amplitude(drive_share)
    c = drive_share / 2.0
    w = phase + (b / (2.0 * np.pi)) * (jets.sin(2.0 * np.pi * (phase - c))
                                        + np.sin(2.0 * np.pi * c))
    # w(0) = 0 and w(1) = 1: fold the rounding at the ends back into [0, 1)
    return w.shift(np.where(w.v >= 1.0, -1.0, np.where(w.v < 0.0, 1.0, 0.0)))


def fourier_series(coefficients: np.ndarray, phase: Jet) -> Jet:
    r""":math:`a_0 + \sum_k a_k \cos 2\pi k \phi + b_k \sin 2\pi k \phi` on a jet.

    ``coefficients`` is ``(K + 1, 2)``: row ``k`` holds ``(a_k, b_k)`` (``b_0`` unused).
    """
    out = Jet(np.full(phase.shape, coefficients[0, 0]))
    for k in range(1, coefficients.shape[0]):
        arg = 2.0 * np.pi * k * phase
        out = out + coefficients[k, 0] * jets.cos(arg) + coefficients[k, 1] * jets.sin(arg)
    return out


def truncated_fourier(values: np.ndarray, harmonics: int) -> np.ndarray:
    """Coefficients ``(harmonics + 1, 2)`` of the first harmonics of samples over one cycle.

    ``values`` are samples at phases ``k / n``, ``k = 0..n-1``; the result is rescaled so
    that the series has the samples' minimum and maximum (checked on the same grid).
    """
    n = values.shape[0]
    spectrum = np.fft.rfft(values) / n
    coef = np.zeros((harmonics + 1, 2))
    coef[0, 0] = spectrum[0].real
    coef[1:, 0] = 2.0 * spectrum[1:harmonics + 1].real
    coef[1:, 1] = -2.0 * spectrum[1:harmonics + 1].imag
    phi = np.arange(n) / n
    series = fourier_series(coef, Jet(phi)).v
    scale = (values.max() - values.min()) / (series.max() - series.min())
    coef[1:] *= scale
    series = fourier_series(coef, Jet(phi)).v
    coef[0, 0] += values.min() - series.min()
    return coef


def raised_cosine(phase: Jet, peak: float, power: int) -> Jet:
    r""":math:`((1 + \cos 2\pi(\phi - \phi_0)) / 2)^k`: a bell of maximum 1 at ``peak``."""
    c = 0.5 * (1.0 + jets.cos(2.0 * np.pi * (phase - peak)))
    out = c
    for _ in range(power - 1):
        out = out * c
    return out
