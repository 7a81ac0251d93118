"""Subject scaling: de Leva (1996) segment parameters mapped to the six segments of the model.

Mapping (brief section 5.4 of the biomechanics notes), bilateral segments combined as the
paper does: shank <- 2 shanks, thigh <- 2 thighs, pelvis <- lower trunk (LPT, omphalion to
mid-hip), head-trunk <- head + upper + middle trunk (UPT, MPT), upper arm <- 2 upper arms,
forearm-hand <- 2 (forearm + hand). The feet (2.74 % / 2.58 % of the body mass) stay on the
stretcher and are not modelled, so the six masses sum to 97.3 % (male) of the subject.

Lengths are de Leva's mean segment lengths scaled by height / (his mean stature: 1.741 m
male, 1.735 m female). Joint placement along the trunk axis (all centres of mass assumed on
it): hip = mid-hip joint centre, lumbar = omphalion, shoulder = mid-shoulder (de Leva's
MIDS-MIDH trunk length), C7 above the suprasternale by the difference of his CERV-MIDH and
SUPR-MIDH trunk lengths. The handle is held at the hand's centre of mass, so
l6 = forearm + hand CoM distance (this gives l5 + l6 = 0.604 m at 1.70 m, the paper has
0.60 m). ``r_i`` is measured as equation (2) does: shank from the ankle, thigh from the knee,
pelvis from the hip, head-trunk from the lumbar joint (distal ends, converted from de Leva's
proximal fractions), upper arm from the shoulder and forearm-hand from the elbow.

Inertias about the centres of mass from the radii of gyration (parallel-axis theorem for the
composites). Flexion-extension (x, I1..I5, I7) uses de Leva's "transverse" radius, read as
the medio-lateral axis (his "sagittal" axis being antero-posterior); I6 and I8 use the
"sagittal" one, the arm's other transverse axis. The longitudinal radii are not used: the
paper's Lagrangian (and the arm tensors diag(I5, I6, I6) that reproduce it) has no
separate long-axis term.

References
----------
.. [1] P. de Leva, "Adjustments to Zatsiorsky-Seluyanov's segment inertia parameters",
   J. Biomech. 29(9):1223-1230, 1996, Table 4.
"""

from __future__ import annotations

from enum import StrEnum
import math
from typing import NamedTuple

import numpy as np

from ergorow_ros.errors import ParameterError
from ergorow_ros.model.params import SegmentParams, paper_params


class Sex(StrEnum):
    """Sex of the de Leva table."""

    MALE = 'male'
    FEMALE = 'female'


class Preset(StrEnum):
    """Source of the segment table: the paper's Tables 1-2 or de Leva scaling."""

    PAPER = 'paper'
    DE_LEVA = 'de_leva'


class DeLevaSegment(NamedTuple):
    """One row of de Leva's Table 4 (end-points in the comment of each row).

    Length in mm; mass as a fraction of the body mass; CoM as a fraction of the length from
    the first end-point named (the proximal one); radii of gyration about the "sagittal" and
    "transverse" axes as fractions of the length.
    """

    length_mm: float
    mass: float
    com: float
    r_sag: float
    r_trans: float


DE_LEVA: dict[Sex, dict[str, DeLevaSegment]] = {
    Sex.MALE: {
        'head': DeLevaSegment(242.9, 0.0694, 0.5002, 0.303, 0.315),       # VERT-CERV
        'trunk': DeLevaSegment(603.3, 0.4346, 0.5138, 0.328, 0.306),      # CERV-MIDH
        'upper_trunk': DeLevaSegment(170.7, 0.1596, 0.2999, 0.716, 0.454),   # SUPR-XYPH
        'middle_trunk': DeLevaSegment(215.5, 0.1633, 0.4502, 0.482, 0.383),  # XYPH-OMPH
        'lower_trunk': DeLevaSegment(145.7, 0.1117, 0.6115, 0.615, 0.551),   # OMPH-MIDH
        'upper_arm': DeLevaSegment(281.7, 0.0271, 0.5772, 0.285, 0.269),  # SJC-EJC
        'forearm': DeLevaSegment(268.9, 0.0162, 0.4574, 0.276, 0.265),    # EJC-WJC
        'hand': DeLevaSegment(86.2, 0.0061, 0.7900, 0.628, 0.513),        # WJC-MET3
        'thigh': DeLevaSegment(422.2, 0.1416, 0.4095, 0.329, 0.329),      # HJC-KJC
        'shank': DeLevaSegment(434.0, 0.0433, 0.4459, 0.255, 0.249),      # KJC-LMAL
        'foot': DeLevaSegment(258.1, 0.0137, 0.4415, 0.257, 0.245),       # HEEL-TTIP
    },
    Sex.FEMALE: {
        'head': DeLevaSegment(243.7, 0.0668, 0.4841, 0.271, 0.295),
        'trunk': DeLevaSegment(614.8, 0.4257, 0.4964, 0.307, 0.292),
        'upper_trunk': DeLevaSegment(142.5, 0.1545, 0.2077, 0.746, 0.502),
        'middle_trunk': DeLevaSegment(205.3, 0.1465, 0.4512, 0.433, 0.354),
        'lower_trunk': DeLevaSegment(181.5, 0.1247, 0.4920, 0.433, 0.402),
        'upper_arm': DeLevaSegment(275.1, 0.0255, 0.5754, 0.278, 0.260),
        'forearm': DeLevaSegment(264.3, 0.0138, 0.4559, 0.261, 0.257),
        'hand': DeLevaSegment(78.0, 0.0056, 0.7474, 0.531, 0.454),
        'thigh': DeLevaSegment(368.5, 0.1478, 0.3612, 0.369, 0.364),
        'shank': DeLevaSegment(432.3, 0.0481, 0.4416, 0.271, 0.267),
        'foot': DeLevaSegment(228.3, 0.0129, 0.4014, 0.299, 0.279),
    },
}
"""de Leva (1996) Table 4, adjusted Zatsiorsky-Seluyanov values."""

BILATERAL: tuple[str, ...] = ('upper_arm', 'forearm', 'hand', 'thigh', 'shank', 'foot')
"""Segments present twice in the body (their mass fractions are per side)."""

TRUNK_LENGTHS_MM: dict[Sex, dict[str, float]] = {
    Sex.MALE: {'supr_midh': 531.9, 'mids_midh': 515.5},
    Sex.FEMALE: {'supr_midh': 529.3, 'mids_midh': 497.9},
}
"""de Leva's alternative trunk lengths: suprasternale and mid-shoulder to mid-hip, in mm."""

STATURE_M: dict[Sex, float] = {Sex.MALE: 1.741, Sex.FEMALE: 1.735}
"""Mean stature of de Leva's reference samples, in m."""

MASS_RANGE_KG = (20.0, 250.0)
HEIGHT_RANGE_M = (1.0, 2.5)


def _checked(value: float | None, field: str, bounds: tuple[float, float]) -> float:
    if (value is None or isinstance(value, bool) or not isinstance(value, int | float)
            or not math.isfinite(value) or not bounds[0] <= value <= bounds[1]):
        raise ParameterError(field, value, f'must be a number in [{bounds[0]}, {bounds[1]}]')
    return float(value)


def _sex(sex: Sex | str) -> Sex:
    try:
        return Sex(sex)
    except ValueError:
        raise ParameterError('sex', sex, f'must be one of {[s.value for s in Sex]}') from None


def de_leva_params(mass_kg: float, height_m: float, sex: Sex | str = Sex.MALE,
                   g: float = 9.81) -> SegmentParams:
    """Segment parameters of a subject from de Leva (1996), mapped to the six segments.

    Parameters
    ----------
    mass_kg : body mass in kg, in [20, 250].
    height_m : stature in m, in [1.0, 2.5].
    sex : ``'male'`` or ``'female'``.
    g : gravitational acceleration in m/s^2.

    Returns
    -------
    SegmentParams
        Masses (feet excluded), lengths, CoM distances as in equation (2) and inertias.

    Raises
    ------
    ParameterError
        Naming ``mass_kg``, ``height_m`` or ``sex``.

    """
    mass = _checked(mass_kg, 'mass_kg', MASS_RANGE_KG)
    height = _checked(height_m, 'height_m', HEIGHT_RANGE_M)
    sx = _sex(sex)
    tab, trunk = DE_LEVA[sx], TRUNK_LENGTHS_MM[sx]
    scale = height / STATURE_M[sx] / 1000.0

    def seg(name: str) -> tuple[float, float, DeLevaSegment]:
        row = tab[name]
        return row.mass * mass, row.length_mm * scale, row

    m, r, l, inertia = [], [], [], []
    for name in ('shank', 'thigh'):                 # both sides; r from the distal joint
        ms, L, row = seg(name)
        m.append(2 * ms)
        l.append(L)
        r.append(L * (1 - row.com))
        inertia.append(2 * ms * (row.r_trans * L) ** 2)
    ms, L3, row = seg('lower_trunk')                # pelvis, r3 from the hip
    m.append(ms)
    l.append(L3)
    r.append(L3 * (1 - row.com))
    inertia.append(ms * (row.r_trans * L3) ** 2)

    m_mid, L_mid, mid = seg('middle_trunk')         # head-trunk, distances from OMPH
    m_up, L_up, up = seg('upper_trunk')
    m_head, L_head, head = seg('head')
    cerv_omph = tab['trunk'].length_mm * scale - L3
    parts = [(m_mid, L_mid * (1 - mid.com), mid.r_trans * L_mid),
             (m_up, L_mid + L_up * (1 - up.com), up.r_trans * L_up),
             (m_head, cerv_omph + L_head * (1 - head.com), head.r_trans * L_head)]
    m4 = sum(p[0] for p in parts)
    r4 = sum(p[0] * p[1] for p in parts) / m4
    m.append(m4)
    l.append(trunk['mids_midh'] * scale - L3)
    r.append(r4)
    inertia.append(sum(mp * (k**2 + (d - r4) ** 2) for mp, d, k in parts))

    m_ua, L5, ua = seg('upper_arm')                 # r5 from the shoulder
    m.append(2 * m_ua)
    l.append(L5)
    r.append(L5 * ua.com)
    inertia += [2 * m_ua * (ua.r_trans * L5) ** 2, 2 * m_ua * (ua.r_sag * L5) ** 2]

    m_fa, L_fa, fa = seg('forearm')                 # grip at the hand CoM, r6 from the elbow
    m_h, L_h, hd = seg('hand')
    L6 = L_fa + hd.com * L_h
    r6 = (m_fa * fa.com * L_fa + m_h * L6) / (m_fa + m_h)
    m.append(2 * (m_fa + m_h))
    l.append(L6)
    r.append(r6)
    offsets = m_fa * (fa.com * L_fa - r6) ** 2 + m_h * (L6 - r6) ** 2
    inertia += [2 * (m_fa * (fa.r_trans * L_fa) ** 2 + m_h * (hd.r_trans * L_h) ** 2 + offsets),
                2 * (m_fa * (fa.r_sag * L_fa) ** 2 + m_h * (hd.r_sag * L_h) ** 2 + offsets)]
    return SegmentParams(m=m, r=r, l=l, inertia=inertia, g=g,
                         name=f'de_leva_1996_{sx.value}_{mass:g}kg_{height:g}m')


def subject_params(preset: Preset | str = Preset.PAPER, mass_kg: float | None = None,
                   height_m: float | None = None,
                   sex: Sex | str = Sex.MALE) -> SegmentParams:
    """Select the segment table for a subject (the ``subject`` configuration).

    Parameters
    ----------
    preset : ``'paper'`` for Tables 1-2 (70 kg, 1.70 m male), scaled when mass or height are
        given (masses by mass / 70 kg, lengths by height / 1.70 m, inertias by both:
        mass * height^2); ``'de_leva'`` for :func:`de_leva_params` (mass and height
        required).
    mass_kg, height_m : body mass in kg and stature in m.
    sex : ``'male'`` or ``'female'``; the paper preset is a male table.

    Raises
    ------
    ParameterError
        Naming ``preset``, ``mass_kg``, ``height_m`` or ``sex``.

    """
    try:
        kind = Preset(preset)
    except ValueError:
        raise ParameterError('preset', preset,
                             f'must be one of {[p.value for p in Preset]}') from None
    sx = _sex(sex)
    if kind is Preset.DE_LEVA:
        return de_leva_params(mass_kg, height_m, sx)
    if sx is not Sex.MALE:
        raise ParameterError('sex', sx.value, "must be 'male' for preset 'paper' "
                             "(use preset 'de_leva')")
    base = paper_params()
    if mass_kg is None and height_m is None:
        return base
    km = 1.0 if mass_kg is None else _checked(mass_kg, 'mass_kg', MASS_RANGE_KG) / 70.0
    kh = 1.0 if height_m is None else _checked(height_m, 'height_m', HEIGHT_RANGE_M) / 1.70
    return SegmentParams(m=base.m * km, r=base.r * kh, l=base.l * kh,
                         inertia=np.asarray(base.inertia) * km * kh**2, g=base.g,
                         foot_angle=base.foot_angle,
                         name=f'{base.name}_scaled_{70 * km:g}kg_{1.70 * kh:g}m')
