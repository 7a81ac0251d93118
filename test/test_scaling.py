"""de Leva (1996) subject scaling to the six segments, against hand arithmetic and Table 1."""

import numpy as np
import pytest

from ergorow_ros.errors import ParameterError
from ergorow_ros.model.params import SEGMENTS, paper_params
from ergorow_ros.model.scaling import (
    BILATERAL,
    DE_LEVA,
    TRUNK_LENGTHS_MM,
    Sex,
    de_leva_params,
    subject_params,
)

TABLE1_MASS_TOLERANCE_KG = {
    'shank': 2.0, 'thigh': 5.0, 'pelvis': 3.0, 'head_trunk': 4.5,
    'upper_arm': 0.5, 'forearm_hand': 1.0,
}
"""How far the 70 kg / 1.70 m male de Leva preset may land from Table 1 (McConville-based).
Measured differences (de Leva - Table 1, kg): shank -1.44, thigh +4.62, pelvis -2.68,
head-trunk -3.84, upper arm +0.29, forearm-hand +0.82; the six sum to 68.08 kg against
70.3 kg (de Leva's feet, 1.92 kg, are not modelled)."""


@pytest.mark.parametrize('sex, expected', [(Sex.MALE, 1.0), (Sex.FEMALE, 0.9999)])
def test_de_leva_fractions_sum_to_one(sex, expected):
    tab = DE_LEVA[sex]
    total = tab['head'].mass + tab['trunk'].mass + 2 * sum(tab[s].mass for s in BILATERAL)
    assert total == pytest.approx(expected, abs=1e-9)
    assert total == pytest.approx(1.0, abs=2e-4)
    sub = tab['upper_trunk'].mass + tab['middle_trunk'].mass + tab['lower_trunk'].mass
    assert sub == pytest.approx(tab['trunk'].mass, abs=1e-12)
    # the subdivided trunk spans suprasternale to mid-hip
    length = sum(tab[s].length_mm for s in ('upper_trunk', 'middle_trunk', 'lower_trunk'))
    assert length == pytest.approx(TRUNK_LENGTHS_MM[sex]['supr_midh'], abs=1e-9)


@pytest.mark.parametrize('sex', list(Sex))
def test_six_masses_plus_feet_are_the_body(sex):
    p = de_leva_params(65.0, 1.75, sex)
    feet = 2 * DE_LEVA[sex]['foot'].mass * 65.0
    head, trunk = DE_LEVA[sex]['head'].mass, DE_LEVA[sex]['trunk'].mass
    whole = (head + trunk + 2 * sum(DE_LEVA[sex][s].mass for s in BILATERAL)) * 65.0
    assert p.total_mass + feet == pytest.approx(whole, rel=1e-12)


def test_male_70kg_170m_against_table1_masses():
    p = de_leva_params(70.0, 1.70, 'male')
    # hand arithmetic from de Leva's percentages
    expected = [2 * 0.0433 * 70, 2 * 0.1416 * 70, 0.1117 * 70,
                (0.0694 + 0.1596 + 0.1633) * 70, 2 * 0.0271 * 70, 2 * (0.0162 + 0.0061) * 70]
    np.testing.assert_allclose(p.m, expected, rtol=1e-12)
    np.testing.assert_allclose(p.m, [6.062, 19.824, 7.819, 27.461, 3.794, 3.122], atol=1e-12)
    table1 = paper_params().m
    diffs = p.m - table1
    print('de Leva 70 kg 1.70 m male minus Table 1 (kg):',
          dict(zip(SEGMENTS, np.round(diffs, 3))))
    for name, d in zip(SEGMENTS, diffs):
        assert abs(d) <= TABLE1_MASS_TOLERANCE_KG[name], name
    assert p.total_mass == pytest.approx(68.082, abs=1e-9)
    # arm reach l5 + l6 lands on the paper's 0.60 m
    assert p.l[4] + p.l[5] == pytest.approx(0.60, abs=0.01)


def test_lengths_and_distal_com_conversion_at_reference_stature():
    p = de_leva_params(73.0, 1.741, 'male')  # scale factor 1: de Leva's own lengths
    assert p.l[0] == pytest.approx(0.4340) and p.r[0] == pytest.approx(0.4340 * (1 - 0.4459))
    assert p.l[1] == pytest.approx(0.4222) and p.r[1] == pytest.approx(0.4222 * (1 - 0.4095))
    assert p.l[2] == pytest.approx(0.1457) and p.r[2] == pytest.approx(0.1457 * (1 - 0.6115))
    assert p.l[3] == pytest.approx(0.5155 - 0.1457)
    assert p.l[4] == pytest.approx(0.2817) and p.r[4] == pytest.approx(0.2817 * 0.5772)
    assert p.l[5] == pytest.approx(0.2689 + 0.79 * 0.0862)
    f = de_leva_params(61.9, 1.735, 'female')
    assert f.l[1] == pytest.approx(0.3685) and f.r[1] == pytest.approx(0.3685 * (1 - 0.3612))
    assert f.l[3] == pytest.approx(0.4979 - 0.1815)


def test_head_trunk_composite_from_the_hip_upwards():
    """Independent bookkeeping: heights above the mid-hip, trunk parts measured top-down."""
    p = de_leva_params(80.0, 1.80, 'male')
    k = 1.80 / 1.741 / 1000
    lpt, mpt, upt, head = 145.7 * k, 215.5 * k, 170.7 * k, 242.9 * k
    supr, cerv = 531.9 * k, 603.3 * k
    heights = np.array([supr - upt - mpt * 0.4502,   # MPT CoM, 45.02 % below the xiphoid
                        supr - upt * 0.2999,         # UPT CoM, 29.99 % below SUPR
                        cerv + head * (1 - 0.5002)])  # head CoM, 50.02 % below the vertex
    masses = 80.0 * np.array([0.1633, 0.1596, 0.0694])
    com = np.average(heights, weights=masses)
    assert p.r[3] == pytest.approx(com - lpt, rel=1e-12)
    radii = np.array([0.383 * mpt, 0.454 * upt, 0.315 * head])
    inertia = np.sum(masses * (radii**2 + (heights - com) ** 2))
    assert p.inertia[3] == pytest.approx(inertia, rel=1e-12)


def test_forearm_hand_composite():
    p = de_leva_params(70.0, 1.735, 'female')  # female reference stature: scale 1
    m_fa, m_h = 0.0138 * 70, 0.0056 * 70
    fa, hand = 0.2643, 0.0780
    x = np.array([0.4559 * fa, fa + 0.7474 * hand])   # from the elbow
    com = (m_fa * x[0] + m_h * x[1]) / (m_fa + m_h)
    assert p.m[5] == pytest.approx(2 * (m_fa + m_h))
    assert p.r[5] == pytest.approx(com) and p.l[5] == pytest.approx(x[1])
    offsets = m_fa * (x[0] - com) ** 2 + m_h * (x[1] - com) ** 2
    assert p.inertia[6] == pytest.approx(
        2 * (m_fa * (0.257 * fa) ** 2 + m_h * (0.454 * hand) ** 2 + offsets))
    assert p.inertia[7] == pytest.approx(
        2 * (m_fa * (0.261 * fa) ** 2 + m_h * (0.531 * hand) ** 2 + offsets))


@pytest.mark.parametrize('sex', list(Sex))
@pytest.mark.parametrize('mass, height', [(45.0, 1.50), (70.0, 1.70), (110.0, 2.05)])
def test_scaling_laws_and_physical_arm_tensors(sex, mass, height):
    p = de_leva_params(mass, height, sex)
    ref = de_leva_params(70.0, 1.70, sex)
    km, kh = mass / 70.0, height / 1.70
    np.testing.assert_allclose(p.m, ref.m * km, rtol=1e-12)
    np.testing.assert_allclose(p.l, ref.l * kh, rtol=1e-12)
    np.testing.assert_allclose(p.r, ref.r * kh, rtol=1e-12)
    np.testing.assert_allclose(p.inertia, ref.inertia * km * kh**2, rtol=1e-12)
    # diag(I5, I6, I6) and diag(I7, I8, I8) satisfy the triangle inequality
    assert p.inertia[4] <= 2 * p.inertia[5] and p.inertia[6] <= 2 * p.inertia[7]


def test_subject_params_selector():
    assert subject_params() == paper_params()
    assert subject_params('paper') == paper_params()
    assert subject_params('de_leva', 70.0, 1.70, 'female') == de_leva_params(70.0, 1.70,
                                                                            'female')
    big = subject_params('paper', mass_kg=84.0, height_m=1.87)
    base = paper_params()
    np.testing.assert_allclose(big.m, base.m * 1.2)
    np.testing.assert_allclose(big.l, base.l * 1.1)
    np.testing.assert_allclose(big.inertia, base.inertia * 1.2 * 1.1**2)
    tall = subject_params('paper', height_m=1.87)
    np.testing.assert_allclose(tall.m, base.m)


@pytest.mark.parametrize('call, field', [
    (lambda: de_leva_params(-70.0, 1.70), 'mass_kg'),
    (lambda: de_leva_params(float('nan'), 1.70), 'mass_kg'),
    (lambda: de_leva_params(70.0, 17.0), 'height_m'),
    (lambda: de_leva_params(70.0, '1.7'), 'height_m'),
    (lambda: de_leva_params(70.0, 1.70, 'unknown'), 'sex'),
    (lambda: subject_params('mcconville'), 'preset'),
    (lambda: subject_params('de_leva', height_m=1.7), 'mass_kg'),
    (lambda: subject_params('paper', sex='female'), 'sex'),
    (lambda: subject_params('paper', mass_kg=True), 'mass_kg'),
])
def test_invalid_inputs_name_the_field(call, field):
    with pytest.raises(ParameterError, match=field) as info:
        call()
    assert info.value.field == field
