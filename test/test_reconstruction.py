"""Arm reconstruction of section 3.1: round trips, the paper's closed forms, and bad poses."""

import numpy as np
import pytest

from ergorow_ros.model import hand_position, paper_params, shoulder_position
from ergorow_ros.model.reconstruction import (
    ReconstructionFlag,
    anatomical_angles,
    elbow_flare,
    paper_arm_angles,
    reconstruct,
)

P = paper_params()
RNG = np.random.default_rng(7)


def plausible_q(n):
    """Random postures over the stroke with the hand in the sagittal plane (x7 = 0)."""
    m = 3 * n
    q = np.zeros((m, 8))
    q[:, 0] = RNG.uniform(np.radians(115), np.radians(170), m)
    q[:, 1] = np.arcsin(P.l[0] / P.l[1] * np.sin(q[:, 0]))  # hip constraint
    q[:, 2] = RNG.uniform(np.radians(60), np.radians(110), m)
    q[:, 3] = q[:, 2] + RNG.uniform(-0.3, 0.1, m)
    q[:, 4] = RNG.uniform(0.2, 1.4, m)
    q[:, 5] = RNG.uniform(0.0, 0.6, m)
    q[:, 6] = RNG.uniform(0.6, 2.0, m)
    s8 = -P.l[4] * np.sin(q[:, 4]) * np.sin(q[:, 5]) / (P.l[5] * np.sin(q[:, 6]))
    keep = np.abs(s8) < 0.95
    q[:, 7] = np.arcsin(np.clip(s8, -1, 1))
    assert keep.sum() >= n
    return q[keep][:n]


def inputs(q):
    ang = anatomical_angles(q, P)
    hand = hand_position(q, P)
    return ang, (ang['ankle'], ang['knee'], ang['lumbosacral'], ang['thoracolumbar'],
                 hand[..., 1], hand[..., 2])


def test_round_trip_with_flare_closure():
    q = plausible_q(200)
    ang, args = inputs(q)
    rec = reconstruct(*args, P, flare=elbow_flare(q, P), elbow_measured=ang['elbow'])
    assert np.all(rec.valid)
    np.testing.assert_allclose(rec.q, q, atol=1e-10)
    np.testing.assert_allclose(rec.elbow_residual, 0.0, atol=1e-10)
    np.testing.assert_allclose(rec.hip_residual, 0.0, atol=1e-12)


def test_round_trip_with_measured_q5_and_paper_closed_forms():
    q = plausible_q(200)
    _, args = inputs(q)
    rec = reconstruct(*args, P, q5=q[:, 4])
    assert np.all(rec.valid)
    np.testing.assert_allclose(rec.q, q, atol=1e-9)
    paper = paper_arm_angles(q[:, :4], q[:, 4], args[4], args[5], P)
    np.testing.assert_allclose(paper, q[:, [5, 6, 7]], atol=1e-9)


def test_zero_flare_is_the_sagittal_model():
    q = plausible_q(50)
    _, args = inputs(q)
    rec = reconstruct(*args, P, flare=0.0)
    np.testing.assert_allclose(np.sin(rec.q[:, [5, 7]]), 0.0, atol=1e-12)
    np.testing.assert_allclose(hand_position(rec.q, P)[:, 1:], np.stack(args[4:], -1),
                               atol=1e-12)


def test_straight_arms_follow_equations_8_and_9():
    q14 = np.radians([118.2, 73.4, 75.8, 75.8])
    full = np.r_[q14, 0, 0, 0, 0]
    Y4, Z4 = shoulder_position(full, P)[1:]
    reach = P.l[4] + P.l[5]
    for h in (0.17, 0.30):
        y7 = Y4 + np.sqrt(reach**2 - (Z4 - h)**2)  # eq. 9
        ang = anatomical_angles(full, P)
        rec = reconstruct(ang['ankle'], ang['knee'], ang['lumbosacral'], ang['thoracolumbar'],
                          y7, h, P)
        q5 = np.arccos((Z4 - h) / reach)  # eq. 8
        assert rec.q[4] == pytest.approx(q5, abs=1e-7)
        assert rec.q[6] == pytest.approx(q5, abs=1e-7)
        assert rec.elbow_angle == pytest.approx(np.pi, abs=1e-6)


def test_bad_poses_are_flagged_not_raised_and_spare_neighbours():
    q = plausible_q(6)
    ang, args = inputs(q)
    hy, hz = args[4].copy(), args[5].copy()
    hy[1] += 1.0                       # out of reach
    hz[3] = np.nan                     # sensor dropout
    theta = [a.copy() for a in args[:4]]
    q5 = q[:, 4].copy()
    q5[4] = 0.0                        # upper arm straight down cannot reach a forward hand
    rec = reconstruct(*theta, hy, hz, P, q5=q5)
    assert rec.flags[1] & ReconstructionFlag.UNREACHABLE
    assert rec.flags[3] & ReconstructionFlag.NONFINITE
    assert rec.flags[4] & ReconstructionFlag.DOMAIN
    for k in (1, 3, 4):
        assert np.all(np.isnan(rec.q[k, 4:]))
    good = [0, 2, 5]
    np.testing.assert_allclose(rec.q[good], q[good], atol=1e-9)
    assert list(rec.valid) == [True, False, True, False, False, True]


def test_slight_overreach_within_tolerance_is_clipped():
    q = plausible_q(1)
    _, args = inputs(q)
    full = q[0].copy()
    Y4, Z4 = shoulder_position(full, P)[1:]
    reach = P.l[4] + P.l[5]
    h = float(args[5][0])
    y7 = Y4 + np.sqrt(reach**2 - (Z4 - h)**2) + 5e-4
    rec = reconstruct(*(a[0] for a in args[:4]), y7, h, P, tolerance=1e-3)
    assert rec.valid
    assert rec.elbow_angle == pytest.approx(np.pi)


def test_seat_projection_lands_on_constraint_and_keeps_relative_angles():
    from ergorow_ros.model.reconstruction import project_seat_constraint

    q = plausible_q(300)
    _, args = inputs(q)
    noisy = [a + RNG.normal(0, np.radians(0.5), a.shape) for a in args[:4]]
    raw = reconstruct(*noisy, *args[4:], P)
    fixed = reconstruct(*noisy, *args[4:], P, enforce_seat=True)
    np.testing.assert_array_equal(fixed.hip_residual, raw.hip_residual)  # measured, reported
    assert np.abs(raw.hip_residual).max() > 1e-3
    np.testing.assert_allclose(P.l[0] * np.sin(fixed.q[:, 0]) - P.l[1] * np.sin(fixed.q[:, 1]),
                               0.0, atol=1e-12)
    # the nearest point: the correction is along the constraint gradient and small
    dq = fixed.q[:, :2] - raw.q[:, :2]
    grad = np.stack([P.l[0] * np.cos(raw.q[:, 0]), -P.l[1] * np.cos(raw.q[:, 1])], axis=1)
    cross = dq[:, 0] * grad[:, 1] - dq[:, 1] * grad[:, 0]
    assert np.abs(cross).max() < 1e-5
    np.testing.assert_allclose(fixed.q[:, 2] - fixed.q[:, 1], raw.q[:, 2] - raw.q[:, 1])
    np.testing.assert_allclose(fixed.q[:, 3] - fixed.q[:, 2], raw.q[:, 3] - raw.q[:, 2])
    q1, q2 = project_seat_constraint(q[:, 0], q[:, 1], P)          # already on it: unchanged
    np.testing.assert_allclose(np.stack([q1, q2], 1), q[:, :2], atol=1e-12)
