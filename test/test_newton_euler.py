"""Newton-Euler joint loads and the virtual-work route, checked against Pinocchio.

The Pinocchio rower is built here, independently of the package's kinematics: revolute
joints about x for shank (at the ankle), knee, hip and lumbar (relative angles q1, q2 - q1,
q3 - q2, q4 - q3), and per arm two chains of three revolutes at the shoulder and at the
elbow. The shoulder chain RX(-q4) RZ(-s q6) RX(q5) undoes the trunk tilt and then applies the
polar/azimuth orientation Rz(-s q6) Rx(q5) of the upper arm (s = +1 right, -1 left); the
elbow chain RX(-q5) RZ(s (q6 - q8)) RX(q7) gives the forearm Rz(-s q8) Rx(q7). The
intermediate bodies are massless and sit at the joint point, so the joint-space map is the
constant matrix P (q_pin = P q, v_pin = P qd, a_pin = P qdd) and generalised forces map back
as Q = P^T tau. The joint loads are compared directly: ``data.f[j]`` is the wrench the parent
transmits to joint j's subtree, in the joint frame, about the joint origin; it is rotated to
the world with ``data.oMi[j]``.
"""

import doctest

import numpy as np
import pinocchio as pin
import pytest

from ergorow_ros.errors import ShapeError
from ergorow_ros.model import newton_euler, virtual_work
from ergorow_ros.model.dynamics import paper_torques
from ergorow_ros.model.energy import external_power, mechanical_energy
from ergorow_ros.model.kinematics import hand_position, joint_positions
from ergorow_ros.model.newton_euler import (
    NE_JOINTS,
    generalized_from_loads,
    joint_loads,
    stretcher_residual,
)
from ergorow_ros.model.open_chain import angular_jacobians, inertia_tensors
from ergorow_ros.model.params import SegmentParams, paper_params
from ergorow_ros.model.virtual_work import joint_generalized_forces, virtual_work_torques
from ergorow_ros.synth import SynthConfig, noiseless, synthesize

P = paper_params()
ANISOTROPIC = SegmentParams(
    m=[6.1, 19.8, 7.8, 27.5, 3.8, 3.1], r=[0.24, 0.24, 0.055, 0.28, 0.16, 0.18],
    l=[0.42, 0.41, 0.14, 0.36, 0.27, 0.33],
    inertia=[0.07, 0.3, 0.05, 0.9, 0.021, 0.013, 0.016, 0.0095], g=9.80665, name='anisotropic')
"""Arm tensors diag(I5, I6, I6) and diag(I7, I8, I8) that are not isotropic, so the test
exercises the orientation of the arm body frames, not only |omega|."""


def build_rower(p):
    """Pinocchio model, map matrix P (nv x 8), ids of the NE joints and hand/seat bodies."""
    model = pin.Model()
    model.gravity.linear = np.array([0.0, 0.0, -p.g])
    l1, l2, l3, l4, l5, l6 = p.l
    r1, r2, r3, r4, r5, r6 = p.r
    rows = []

    def add(parent, kind, offset, coeffs, name, body=None):
        jid = model.addJoint(parent, kind(), pin.SE3(np.eye(3), np.array(offset, float)), name)
        rows.append(coeffs)
        if body is not None:
            mass, com, inertia = body
            model.appendBodyToJoint(jid, pin.Inertia(mass, np.array(com, float), inertia),
                                    pin.SE3.Identity())
        return jid

    def e(k, sign=1.0):
        row = np.zeros(8)
        row[k] = sign
        return row

    eye = np.eye(3)
    ids = {}
    ids['ankle'] = add(0, pin.JointModelRX, (0, 0, 0), e(0), 'ankle',
                       (p.m[0], (0, r1, 0), p.inertia[0] * eye))
    ids['knee'] = add(ids['ankle'], pin.JointModelRX, (0, l1, 0), e(1) - e(0), 'knee',
                      (p.m[1], (0, -r2, 0), p.inertia[1] * eye))
    ids['hip'] = add(ids['knee'], pin.JointModelRX, (0, -l2, 0), e(2) - e(1), 'hip',
                     (p.m[2], (0, r3, 0), p.inertia[2] * eye))
    ids['lumbar'] = add(ids['hip'], pin.JointModelRX, (0, l3, 0), e(3) - e(2), 'lumbar',
                        (p.m[3], (0, r4, 0), p.inertia[3] * eye))
    hands = {}
    for side, s in (('right', 1.0), ('left', -1.0)):
        upper = (0.5 * p.m[4], (0, 0, -r5),
                 0.5 * np.diag([p.inertia[4], p.inertia[5], p.inertia[5]]))
        fore = (0.5 * p.m[5], (0, 0, -r6),
                0.5 * np.diag([p.inertia[6], p.inertia[7], p.inertia[7]]))
        j = add(ids['lumbar'], pin.JointModelRX, (0, l4, 0), -e(3), f'shoulder_{side}')
        ids[f'shoulder_{side}'] = j
        j = add(j, pin.JointModelRZ, (0, 0, 0), -s * e(5), f'shoulder_az_{side}')
        j = add(j, pin.JointModelRX, (0, 0, 0), e(4), f'shoulder_polar_{side}', upper)
        j = add(j, pin.JointModelRX, (0, 0, -l5), -e(4), f'elbow_{side}')
        ids[f'elbow_{side}'] = j
        j = add(j, pin.JointModelRZ, (0, 0, 0), s * (e(5) - e(7)), f'elbow_az_{side}')
        hands[side] = add(j, pin.JointModelRX, (0, 0, 0), e(6), f'elbow_polar_{side}', fore)
    Pmap = np.zeros((model.nv, 8))
    for jid, row in zip(range(1, model.njoints), rows):
        Pmap[model.joints[jid].idx_v] = row
    return model, Pmap, ids, hands


ROWERS = {p.name: build_rower(p) for p in (P, ANISOTROPIC)}


def pinocchio_loads(q, qd, qdd, seat, fy, fz, p):
    """RNEA with external forces for one sample: moments, forces (8, 3), tau, energy."""
    model, Pmap, ids, hands = ROWERS[p.name]
    data = model.createData()
    qp, vp, ap = Pmap @ q, Pmap @ qd, Pmap @ qdd
    pin.forwardKinematics(model, data, qp)
    fext = pin.StdVec_Force()
    for _ in range(model.njoints):
        fext.append(pin.Force.Zero())
    # fy, fz: the rower's force ON the handle (topic convention, design brief section 1); the
    # hands receive its reaction, half at each
    half = -0.5 * np.array([0.0, fy, fz])
    for jid in hands.values():
        R = data.oMi[jid].rotation
        f_local = R.T @ half
        fext[jid] = pin.Force(f_local, np.cross([0.0, 0.0, -p.l[5]], f_local))
    R = data.oMi[ids['hip']].rotation
    fext[ids['hip']] = pin.Force(R.T @ np.array([0.0, 0.0, seat]), np.zeros(3))
    tau = pin.rnea(model, data, qp, vp, ap, fext)
    moments, forces = [], []
    for name in NE_JOINTS:
        jid = ids[name]
        R = data.oMi[jid].rotation
        moments.append(R @ data.f[jid].angular)
        forces.append(R @ data.f[jid].linear)
    energy = (pin.computeKineticEnergy(model, data, qp, vp)
              + pin.computePotentialEnergy(model, data, qp))
    return np.array(moments), np.array(forces), tau.copy(), energy


def random_motion(rng, n):
    """Random postures in sensible ranges, random rates, accelerations and forces."""
    low = np.radians([100, 20, 60, 60, 10, -40, 10, -40])
    high = np.radians([170, 80, 120, 120, 110, 40, 110, 40])
    q = rng.uniform(low, high, (n, 8))
    qd = rng.normal(0.0, 2.0, (n, 8))
    qdd = rng.normal(0.0, 20.0, (n, 8))
    seat = rng.uniform(0, 800, n)
    fy = rng.uniform(-1200, 0, n)
    fz = rng.uniform(-200, 200, n)
    return q, qd, qdd, seat, fy, fz


def assert_close_rel(actual, desired, rtol, what):
    scale = np.max(np.abs(desired))
    np.testing.assert_allclose(actual, desired, rtol=0, atol=rtol * scale, err_msg=what)


@pytest.mark.parametrize('p', [P, ANISOTROPIC], ids=lambda p: p.name)
def test_joint_loads_match_pinocchio_rnea_on_random_3d_motions(p):
    rng = np.random.default_rng(7)
    q, qd, qdd, seat, fy, fz = random_motion(rng, 25)
    loads = joint_loads(q, qd, qdd, seat, fy, fz, p)
    assert loads.moments.shape == (25, 8, 3) and loads.forces.shape == (25, 8, 3)
    for i in range(25):
        M, F, _, _ = pinocchio_loads(q[i], qd[i], qdd[i], seat[i], fy[i], fz[i], p)
        assert_close_rel(loads.moments[i], M, 1e-8, f'moments, sample {i}')
        assert_close_rel(loads.forces[i], F, 1e-8, f'forces, sample {i}')
    # non-planar arms: the out-of-plane arm moments are real and mirrored between the sides
    arms = loads.moments[:, 4:6]
    assert np.max(np.abs(arms[..., 1:])) > 1.0
    mirrored = loads.moments[:, 6:8] * np.array([1.0, -1.0, -1.0])
    np.testing.assert_allclose(mirrored, arms, atol=1e-9)
    # trunk and legs see the sum of mirrored arms: planar loads only
    np.testing.assert_allclose(loads.moments[:, :4, 1:], 0.0, atol=1e-9)
    np.testing.assert_allclose(loads.forces[:, :4, 0], 0.0, atol=1e-9)


@pytest.mark.parametrize('p', [P, ANISOTROPIC], ids=lambda p: p.name)
@pytest.mark.parametrize('planar', [False, True], ids=['3d', 'planar'])
def test_the_fast_kernel_equals_the_general_chain_to_rounding(p, planar):
    """joint_loads (ne_kernel: one arm mirrored, planar trunk and legs) against
    joint_loads_chain (both arms on the general open-chain state, checked above against
    Pinocchio through the same recursion), on random states of every size of state."""
    rng = np.random.default_rng(3 + planar)
    n = 5000  # more than one kernel block
    q = rng.uniform(-np.pi, np.pi, (n, 8))
    qd, qdd = rng.uniform(-4, 4, (n, 8)), rng.uniform(-40, 40, (n, 8))
    if planar:
        q[:, [5, 7]] = qd[:, [5, 7]] = qdd[:, [5, 7]] = 0.0
    seat, fy, fz = rng.uniform(-1500, 1500, (3, n))
    fast = joint_loads(q, qd, qdd, seat, fy, fz, p)
    chain = newton_euler.joint_loads_chain(q, qd, qdd, seat, fy, fz, p)
    for name in ('moments', 'forces', 'points', 'relative_omega'):
        got, want = getattr(fast, name), getattr(chain, name)
        assert got.shape == want.shape == (n, 8, 3)
        bound = 64 * np.finfo(float).eps * np.abs(want).max()  # rounding of the largest
        assert np.abs(got - want).max() < bound, name
    # one sample, broadcast states and scalar forces, no rows
    one = joint_loads(q[7], qd[7], qdd[7], seat[7], fy[7], fz[7], p)
    np.testing.assert_allclose(one.moments, fast.moments[7], rtol=0, atol=1e-9)
    grid = joint_loads(q[:6].reshape(2, 3, 8), qd[0], qdd[:6].reshape(2, 3, 8), 400.0,
                       fy[:6].reshape(2, 3), -50.0, p)
    ref = newton_euler.joint_loads_chain(q[:6].reshape(2, 3, 8), qd[0],
                                         qdd[:6].reshape(2, 3, 8), 400.0,
                                         fy[:6].reshape(2, 3), -50.0, p)
    np.testing.assert_allclose(grid.moments, ref.moments, rtol=0, atol=1e-9)
    assert joint_loads(q[:0], qd[:0], qdd[:0], seat[:0], fy[:0], fz[:0], p).moments.shape \
        == (0, 8, 3)


def test_the_planar_kernel_is_the_general_one_without_its_zeros():
    """On planar arms the shortcut drops only exact zeros: the same numbers, bit for bit."""
    from ergorow_ros.model import ne_kernel

    rng = np.random.default_rng(8)
    for p in (P, ANISOTROPIC):
        q = rng.uniform(-np.pi, np.pi, (8, 700))
        qd, qdd = rng.uniform(-4, 4, (8, 700)), rng.uniform(-40, 40, (8, 700))
        for a in (q, qd, qdd):
            a[[5, 7]] = 0.0
        forces = rng.uniform(-1500, 1500, (3, 700))
        assert ne_kernel.is_planar(q, qd, qdd)
        general, planar = np.zeros((4, 8, 3, 700)), np.zeros((4, 8, 3, 700))
        ne_kernel.loads_rows(q, qd, qdd, *forces, p, general)
        ne_kernel.loads_rows_planar(q, qd, qdd, *forces, p, planar)
        np.testing.assert_array_equal(planar, general)
        qd[7, 3] = 1e-9
        assert not ne_kernel.is_planar(q, qd, qdd)


def test_the_kernels_leave_exactly_their_unwritten_rows():
    """joint_loads zeroes UNWRITTEN (UNWRITTEN_PLANAR) itself instead of a memset of all:
    a kernel on NaN-filled output writes every other row in full and none of those."""
    from ergorow_ros.model import ne_kernel

    rng = np.random.default_rng(9)
    q, qd, qdd = (rng.uniform(-3, 3, (8, 50)) for _ in range(3))
    forces = rng.uniform(-1500, 1500, (3, 50))
    for kernel, unwritten in ((ne_kernel.loads_rows, ne_kernel.UNWRITTEN),
                              (ne_kernel.loads_rows_planar, ne_kernel.UNWRITTEN_PLANAR)):
        out = np.full((4, 8, 3, 50), np.nan)
        kernel(q, qd, qdd, *forces, P, out)
        rows = np.isnan(out.reshape(96, 50))
        assert (rows.all(axis=1) | ~rows.any(axis=1)).all()  # a row is written in full
        np.testing.assert_array_equal(np.flatnonzero(rows.all(axis=1)), unwritten)


def test_blocks_give_the_one_block_numbers():
    """Above one kernel block the rows go through a reused buffer and the output is not
    memset: the same numbers, bit for bit, as block-sized calls on the same rows."""
    rng = np.random.default_rng(10)
    n = newton_euler._BLOCK + 777
    q, qd, qdd, seat, fy, fz = random_motion(rng, n)
    for planar in (False, True):
        if planar:
            for a in (q, qd, qdd):
                a[:, [5, 7]] = 0.0
        whole = joint_loads(q, qd, qdd, seat, fy, fz, P)
        cut = newton_euler._BLOCK - 5
        parts = [joint_loads(q[sl], qd[sl], qdd[sl], seat[sl], fy[sl], fz[sl], P)
                 for sl in (slice(0, cut), slice(cut, None))]
        for name in ('moments', 'forces', 'points', 'relative_omega'):
            np.testing.assert_array_equal(
                getattr(whole, name), np.concatenate([getattr(x, name) for x in parts]))


def test_missing_forces_make_the_same_moments_nan_in_both_routes():
    """A NaN force (a stalled stream) reaches the loads that depend on it alike; the
    components that vanish by the arms' symmetry stay 0 in the kernel (NaN x 0 in the
    chain's cross products)."""
    rng = np.random.default_rng(5)
    q, qd, qdd, seat, fy, fz = random_motion(rng, 40)
    seat[:10] = np.nan
    fy[10:20] = fz[10:20] = np.nan
    fast = joint_loads(q, qd, qdd, seat, fy, fz, P)
    chain = newton_euler.joint_loads_chain(q, qd, qdd, seat, fy, fz, P)
    structural = np.zeros((8, 3), dtype=bool)
    structural[:4, 1:] = True  # sagittal y, z moments
    for got, want in ((fast.moments, chain.moments), (fast.forces, chain.forces)):
        if got is fast.forces:
            structural = np.zeros((8, 3), dtype=bool)
            structural[:4, 0] = True  # sagittal x forces
        np.testing.assert_array_equal(np.isnan(got), np.isnan(want) & ~structural)
        assert (got[:, structural] == 0).all()
        finite = np.isfinite(want)
        np.testing.assert_allclose(got[finite], want[finite], rtol=0, atol=1e-9)


@pytest.mark.parametrize('p', [P, ANISOTROPIC], ids=lambda p: p.name)
def test_virtual_work_route_matches_pinocchio_generalized_forces(p):
    rng = np.random.default_rng(11)
    q, qd, qdd, seat, fy, fz = random_motion(rng, 25)
    Q = joint_generalized_forces(q, qd, qdd, seat, fy, fz, p)
    Q_ne = generalized_from_loads(joint_loads(q, qd, qdd, seat, fy, fz, p), q)
    Pmap = ROWERS[p.name][1]
    for i in range(25):
        _, _, tau, _ = pinocchio_loads(q[i], qd[i], qdd[i], seat[i], fy[i], fz[i], p)
        assert_close_rel(Q[i], Pmap.T @ tau, 1e-8, f'virtual work, sample {i}')
        assert_close_rel(Q_ne[i], Pmap.T @ tau, 1e-8, f'NE projected, sample {i}')


@pytest.mark.parametrize('p', [P, ANISOTROPIC], ids=lambda p: p.name)
def test_energy_matches_pinocchio(p):
    rng = np.random.default_rng(3)
    q, qd, *_ = random_motion(rng, 10)
    E = mechanical_energy(q, qd, p)
    for i in range(10):
        *_, E_pin = pinocchio_loads(q[i], qd[i], np.zeros(8), 0.0, 0.0, 0.0, p)
        assert E[i] == pytest.approx(E_pin, rel=1e-12)


def test_arm_tensors_reproduce_the_lagrangian_rotational_terms():
    rng = np.random.default_rng(5)
    q = rng.uniform(-3, 3, (50, 8))
    W = angular_jacobians(q)
    J = inertia_tensors(q, P)
    rotational = np.einsum('nkai,nkab,nkbj->nij', W, J, W)
    np.testing.assert_allclose(rotational, np.broadcast_to(np.diag(P.inertia), (50, 8, 8)),
                               atol=1e-15)


def test_planar_virtual_work_equals_newton_euler_x_moments():
    rng = np.random.default_rng(13)
    q, qd, qdd, seat, fy, fz = random_motion(rng, 40)
    for x in (q, qd, qdd):
        x[:, [5, 7]] = 0.0
    T = virtual_work_torques(q, qd, qdd, seat, fy, fz)
    ne = joint_loads(q, qd, qdd, seat, fy, fz).paper_layout()
    assert_close_rel(T[:, [0, 1, 2, 3, 4, 6]], ne[:, [0, 1, 2, 3, 4, 6]], 1e-10, 'T1..T5, T7')


def test_3d_virtual_work_z_slots_equal_newton_euler():
    rng = np.random.default_rng(17)
    q, qd, qdd, seat, fy, fz = random_motion(rng, 20)
    T = virtual_work_torques(q, qd, qdd, seat, fy, fz)
    ne = joint_loads(q, qd, qdd, seat, fy, fz).paper_layout()
    assert_close_rel(T[:, [5, 7]], ne[:, [5, 7]], 1e-10, 'T6, T8')


def worked_example_pose():
    """Static mid-drive pose of design brief section 3.

    q1 = 150 deg, q2 from the hip constraint l1 sin q1 = l2 sin q2 (acute root), straight
    trunk q3 = q4 = 95 deg, straight arms in the sagittal plane (q7 = q5, q6 = q8 = 0) with
    the hands on the handle at z = h = 0.17 m: cos q5 = (Z4 - h) / (l5 + l6), and then
    y7 = Y4 + sqrt((l5 + l6)^2 - (Z4 - h)^2) (equation 9).
    """
    l1, l2, l3, l4, l5, l6 = P.l
    q1, q34, h = np.radians(150.0), np.radians(95.0), 0.17
    q2 = np.arcsin(l1 * np.sin(q1) / l2)
    Y4 = l1 * np.cos(q1) - l2 * np.cos(q2) + (l3 + l4) * np.cos(q34)
    Z4 = (l3 + l4) * np.sin(q34)
    q5 = np.arccos((Z4 - h) / (l5 + l6))
    y7 = Y4 + np.sqrt((l5 + l6) ** 2 - (Z4 - h) ** 2)
    return np.array([q1, q2, q34, q34, q5, 0.0, q5, 0.0]), y7, h


# Design brief section 3, printed to the N m: Newton-Euler x-moments at the static mid-drive
# pose with the handle reaction on the hands, ankle, knee, hip, lumbar, shoulder, elbow
# (per arm), with and without the handle force.
WORKED_NE_NM = {'loaded': (110.0, -65.0, 135.0, -49.0, -248.0, -113.0),
                'no_handle': (-87.0, -25.0, -5.0, 2.0, 4.0, 1.0)}
PRINTED_NM = 0.5 + 0.05   # half a unit of the printed digit, plus margin for its rounding


def test_worked_example_paper_versus_newton_euler():
    q, y7, h = worked_example_pose()
    hand = hand_position(q, P)
    assert hand[1] == pytest.approx(y7, abs=1e-12) and hand[2] == pytest.approx(h, abs=1e-12)
    zero = np.zeros(8)
    forces = (500.0, -950.0, -80.0)
    T = paper_torques(q, zero, zero, *forces)
    assert T[2] == pytest.approx(-558.0, abs=PRINTED_NM)
    assert T[3] == pytest.approx(-195.0, abs=PRINTED_NM)
    loads = joint_loads(q, zero, zero, *forces)
    idle = joint_loads(q, zero, zero, 500.0, 0.0, 0.0)
    rows = [NE_JOINTS.index(j) for j in
            ('ankle', 'knee', 'hip', 'lumbar', 'shoulder_right', 'elbow_right')]
    np.testing.assert_allclose(loads.flexion[rows], WORKED_NE_NM['loaded'], atol=PRINTED_NM)
    np.testing.assert_allclose(idle.flexion[rows], WORKED_NE_NM['no_handle'], atol=PRINTED_NM)
    # on the seat constraint the open chain's joints coincide with the paper's
    np.testing.assert_allclose(loads.points[:6], joint_positions(q, P)[:6], atol=1e-12)
    # the static lumbar moment by hand: weights above the lumbar joint and the handle's
    # reaction -F on the hands, whose moment the lumbar joint balances: + (r x F)_x
    L = loads.points[3]
    com4 = L + P.r[3] * np.array([0.0, np.cos(q[3]), np.sin(q[3])])
    S = loads.points[4]
    u = np.array([0.0, np.sin(q[4]), -np.cos(q[4])])
    arm_moment_y = (P.m[4] * P.r[4] + P.m[5] * (P.l[4] + P.r[5])) * u[1] + (
        P.m[4] + P.m[5]) * (S - L)[1]
    lumbar = (P.g * (P.m[3] * (com4 - L)[1] + arm_moment_y)
              + ((hand - L)[1] * forces[2] - (hand - L)[2] * forces[1]))
    assert loads.flexion[3] == pytest.approx(lumbar, abs=1e-9)


def test_handle_reaction_extends_the_hip_and_flexes_the_arms():
    """Physics of the sign (design brief section 1), not the code's own output.

    The chain pulls the hands towards the flywheel (+y). At the static mid-drive pose the hip
    must then hold the upper body back: an extension moment, positive x (it turns the
    upright trunk from +z towards -y). The same pull opens the elbows and shoulders forward,
    so they must pull back: negative x (flexion), as printed in the brief.
    """
    q, *_ = worked_example_pose()
    zero = np.zeros(8)
    handle_only = (joint_loads(q, zero, zero, 0.0, -950.0, 0.0).flexion
                   - joint_loads(q, zero, zero, 0.0, 0.0, 0.0).flexion)
    hip, shoulder, elbow = (NE_JOINTS.index(j) for j in ('hip', 'shoulder_right',
                                                          'elbow_right'))
    assert handle_only[hip] > 100.0            # 950 N on a lever of ~0.15 m: 140 N m
    assert handle_only[shoulder] < 0.0 and handle_only[elbow] < 0.0
    # lever arm check: the horizontal pull 950 N at height z7 acts about the hip (z = 0)
    hand = hand_position(q, P)
    assert handle_only[hip] == pytest.approx(950.0 * hand[2], rel=1e-12)


def test_power_on_the_handle_is_positive_in_the_drive_and_leaves_the_body():
    """The rower's power on the handle F7y dy7/dt > 0 through the drive; the body loses it."""
    cfg = noiseless(SynthConfig(strokes=1, kin_rate_hz=200.0))
    t = synthesize(cfg).truth
    phase = (t.stamp_ns - t.stamp_ns[0]) * 1e-9 / cfg.period_s
    hand_v = np.einsum('nak,nk->na', _hand_jacobian(t.q), t.qd)
    # the drive, away from the catch and finish turns where the handle is at rest
    moving = (phase < 0.4) & (np.abs(hand_v[:, 1]) > 0.05)
    assert moving.sum() > 0.3 * 0.4 * len(phase)
    assert np.all(t.handle_fy[moving] * hand_v[moving, 1] > 0.0)
    # the handle's power on the body (seat excluded) is minus the rower's power on the handle
    body = external_power(t.q, t.qd, np.zeros_like(t.seat_fz), t.handle_fy, t.handle_fz)
    rower = t.handle_fy * hand_v[:, 1] + t.handle_fz * hand_v[:, 2]
    # central differences with step 1e-6 rad: truncation ~1e-12 relative (hand ~1 m)
    np.testing.assert_allclose(body, -rower, rtol=0, atol=1e-6 * np.abs(rower).max())


def _hand_jacobian(q, dq=1e-6):
    """d(hand)/dq by central differences (independent of the package's Jacobians)."""
    cols = []
    for k in range(8):
        step = np.zeros(8)
        step[k] = dq
        cols.append((hand_position(q + step, P) - hand_position(q - step, P)) / (2 * dq))
    return np.stack(cols, axis=-1)


def smooth_motion(t):
    """Analytic trajectory q(t), qd(t) and forces, t of shape (n,)."""
    t = np.asarray(t, dtype=float)[:, None]
    k = np.arange(8)
    mean = np.radians([135, 50, 90, 95, 60, 10, 80, 15])
    amp = np.radians([20, 15, 15, 15, 30, 10, 35, 12])
    w = 2 * np.pi * (0.5 + 0.1 * k)
    phase = 0.3 * k
    q = mean + amp * np.sin(w * t + phase)
    qd = amp * w * np.cos(w * t + phase)
    qdd = -amp * w**2 * np.sin(w * t + phase)
    s = t[:, 0]
    return q, qd, qdd, 400 + 200 * np.sin(3 * s), -600 + 300 * np.cos(2 * s), 50 * np.sin(s)


def test_power_balance_on_a_smooth_3d_motion():
    t = np.linspace(0.0, 2.0, 41)
    q, qd, qdd, seat, fy, fz = smooth_motion(t)
    loads = joint_loads(q, qd, qdd, seat, fy, fz)
    power = loads.powers.sum(axis=-1) + external_power(q, qd, seat, fy, fz)
    dt = 1e-3
    E = [mechanical_energy(*smooth_motion(t + k * dt)[:2]) for k in (-2, -1, 1, 2)]
    dE = (E[0] - 8 * E[1] + 8 * E[2] - E[3]) / (12 * dt)
    scale = np.max(np.abs(loads.powers))
    assert scale > 100.0
    np.testing.assert_allclose(power, dE, rtol=0, atol=1e-8 * scale)
    # the generalised forces carry the same power
    Q = joint_generalized_forces(q, qd, qdd, seat, fy, fz)
    np.testing.assert_allclose(np.sum(Q * qd, axis=-1), loads.powers.sum(axis=-1),
                               rtol=0, atol=1e-9 * scale)


def test_stretcher_residual():
    q, qd, qdd, seat, fy, fz = smooth_motion(np.linspace(0, 1, 5))
    loads = joint_loads(q, qd, qdd, seat, fy, fz)
    offset = np.array([0.0, 12.0, -3.0])
    res = stretcher_residual(loads, loads.forces[:, 0] + offset, loads.moments[:, 0] - offset)
    np.testing.assert_allclose(res.force, np.broadcast_to(offset, (5, 3)), atol=1e-9)
    np.testing.assert_allclose(res.moment, np.broadcast_to(-offset, (5, 3)), atol=1e-9)
    assert np.isnan(stretcher_residual(loads, loads.forces[:, 0]).moment).all()
    with pytest.raises(ShapeError, match='force'):
        stretcher_residual(loads, np.zeros((4, 3)))
    # static check: the stretcher carries all weights and external forces of the rower
    q0, *_ = worked_example_pose()
    zero = np.zeros(8)
    static = joint_loads(q0, zero, zero, 500.0, -950.0, -80.0)
    # the stretcher balances weight, seat and the handle's reaction (0, 950, 80) on the hands:
    # it pushes the feet back (-y) while the legs drive the stretcher towards the flywheel
    expected = np.array([0.0, -950.0, -80.0 - 500.0 + P.g * P.total_mass])
    np.testing.assert_allclose(static.forces[0], expected, atol=1e-9)


def test_open_chain_joints_are_the_forward_kinematics_joints_on_the_seat():
    q, *_ = worked_example_pose()
    q = q + np.array([0, 0, 0.1, -0.2, 0.3, 0.4, -0.2, -0.3])
    loads = joint_loads(q, np.zeros(8), np.zeros(8), 0.0, 0.0, 0.0)
    fk = joint_positions(q, P)
    np.testing.assert_allclose(loads.points[:6], fk[:6], atol=1e-12)
    np.testing.assert_allclose(loads.points[7], fk[5] * [-1.0, 1.0, 1.0], atol=1e-12)
    # off the seat the hip rises by l1 sin q1 - l2 sin q2 and carries the trunk with it
    q[1] += 0.1
    lifted = joint_loads(q, np.zeros(8), np.zeros(8), 0.0, 0.0, 0.0).points
    rise = P.l[0] * np.sin(q[0]) - P.l[1] * np.sin(q[1])
    seat_fk = joint_positions(q, P)[[2, 3, 4, 5, 4, 5], 2]
    np.testing.assert_allclose(lifted[2:, 2] - seat_fk, rise, atol=1e-12)


def test_shape_errors_name_the_argument():
    with pytest.raises(ShapeError, match='qd'):
        joint_loads(np.zeros(8), np.zeros(7), np.zeros(8), 0.0, 0.0, 0.0)
    with pytest.raises(ShapeError, match='handle_fy'):
        joint_loads(np.zeros((3, 8)), np.zeros(8), np.zeros(8), 0.0, np.zeros(4), 0.0)


@pytest.mark.parametrize('module', [newton_euler, virtual_work])
def test_docstring_examples(module):
    failures, tried = doctest.testmod(module)
    assert tried > 0 and failures == 0


def test_3d_virtual_work_torques_are_offset_by_the_shoulder_projection():
    rng = np.random.default_rng(19)
    q, qd, qdd, seat, fy, fz = random_motion(rng, 20)
    T = virtual_work_torques(q, qd, qdd, seat, fy, fz)
    ne = joint_loads(q, qd, qdd, seat, fy, fz).paper_layout()
    offset = T[:, 4] - ne[:, 4]
    assert np.max(np.abs(offset)) > 1.0
    assert_close_rel(T[:, :4], ne[:, :4] + offset[:, None], 1e-10, 'T1..T4')
