"""Independent symbolic derivation of the rower's equations of motion, for tests only.

Starts from equation (2) alone (transcribed here again, not imported from the package), forms
the Lagrangian of section 2.2 with sympy and differentiates it symbolically. Used to check
the package's appendix-based I(q), generated B(q, qd), C(q) and paper_torques.
"""

from functools import lru_cache

import numpy as np
import sympy as sp

PAPER = {
    'm': [7.5, 15.2, 10.5, 31.3, 3.5, 2.3],
    'r': [0.274, 0.251, 0.1, 0.143, 0.15, 0.12],
    'l': [0.435, 0.4, 0.2, 0.475, 0.33, 0.27],
    'I': [0.065, 0.126, 0.08, 1.39, 0.01, 0.01, 0.006, 0.006],
    'g': 9.81,
}


def eq2_centres(q, r, l):
    """Centres of mass of equation (2), as printed (seat-simplified z3, z4)."""
    q1, q2, q3, q4, q5, q6, q7, q8 = q
    r1, r2, r3, r4, r5, r6 = r
    l1, l2, l3, l4, l5, _ = l
    c, s = sp.cos, sp.sin
    base_y = l1 * c(q1) - l2 * c(q2)
    Y4 = base_y + l3 * c(q3) + l4 * c(q4)
    Z4 = l3 * s(q3) + l4 * s(q4)
    return [
        (0, r1 * c(q1), r1 * s(q1)),
        (0, l1 * c(q1) - r2 * c(q2), l1 * s(q1) - r2 * s(q2)),
        (0, base_y + r3 * c(q3), r3 * s(q3)),
        (0, base_y + l3 * c(q3) + r4 * c(q4), l3 * s(q3) + r4 * s(q4)),
        (r5 * s(q5) * s(q6), Y4 + r5 * s(q5) * c(q6), Z4 - r5 * c(q5)),
        (l5 * s(q5) * s(q6) + r6 * s(q7) * s(q8),
         Y4 + l5 * s(q5) * c(q6) + r6 * s(q7) * c(q8),
         Z4 - l5 * c(q5) - r6 * c(q7)),
    ]


@lru_cache(maxsize=1)
def lagrangian_functions():
    """Return numeric functions M(q), h(q, qd) = Coriolis + gravity terms, hand(q), params."""
    q = sp.Matrix(sp.symbols('q1:9'))
    qd = sp.Matrix(sp.symbols('qd1:9'))
    m, r, l, inertia, g = PAPER['m'], PAPER['r'], PAPER['l'], PAPER['I'], PAPER['g']
    coms = [sp.Matrix(c) for c in eq2_centres(list(q), r, l)]
    kinetic = 0
    potential = 0
    for mi, com in zip(m, coms):
        v = com.jacobian(q) * qd
        kinetic += sp.Rational(1, 2) * mi * (v.T * v)[0]
        potential += mi * g * com[2]
    kinetic += sum(sp.Rational(1, 2) * Ij * qdj**2 for Ij, qdj in zip(inertia, qd))
    M = sp.hessian(kinetic, list(qd))
    # d/dt dL/dqd - dL/dq = M qdd + (d(M qd)/dq) qd - dT/dq + dV/dq
    h = (M * qd).jacobian(q) * qd - sp.Matrix([kinetic]).jacobian(q).T \
        + sp.Matrix([potential]).jacobian(q).T
    q1, q2, q3, q4, q5, q6, q7, q8 = q
    l1, l2, l3, l4, l5, l6 = l
    hand = sp.Matrix([
        l5 * sp.sin(q5) * sp.sin(q6) + l6 * sp.sin(q7) * sp.sin(q8),
        l1 * sp.cos(q1) - l2 * sp.cos(q2) + l3 * sp.cos(q3) + l4 * sp.cos(q4)
        + l5 * sp.sin(q5) * sp.cos(q6) + l6 * sp.sin(q7) * sp.cos(q8),
        l3 * sp.sin(q3) + l4 * sp.sin(q4) - l5 * sp.cos(q5) - l6 * sp.cos(q7),
    ])
    f_M = sp.lambdify([list(q)], M, 'numpy', cse=True)
    f_h = sp.lambdify([list(q), list(qd)], h, 'numpy', cse=True)
    f_hand = sp.lambdify([list(q)], hand, 'numpy', cse=True)
    f_com = sp.lambdify([list(q)], sp.Matrix([list(c) for c in coms]), 'numpy', cse=True)
    return f_M, f_h, f_hand, f_com


def reference_torques(q, qd, qdd, seat_fz, handle_fy, handle_fz):
    """T1..T8 of equation (5) for one state, from the symbolic Lagrangian (paper params)."""
    f_M, f_h, f_hand, _ = lagrangian_functions()
    q, qd, qdd = (np.asarray(a, dtype=float) for a in (q, qd, qdd))
    F = np.asarray(f_M(q), dtype=float) @ qdd + np.asarray(f_h(q, qd), dtype=float).ravel()
    l1, l2 = PAPER['l'][0], PAPER['l'][1]
    d = l2 * np.cos(q[1]) - l1 * np.cos(q[0])
    hand = np.asarray(f_hand(q), dtype=float).ravel()
    q_ext = np.zeros(8)
    q_ext[1], q_ext[2] = -d * seat_fz, d * seat_fz
    q_ext[6] = hand[1] * handle_fz - hand[2] * handle_fy
    G = F - q_ext  # = A T, with F1 = T1 - T2, ..., F5 = T5 - T7, F6 = T6 - T8, F7 = T7, F8 = T8
    T = np.zeros(8)
    T[7] = G[7]
    T[6] = G[6]
    T[5] = G[5] + T[7]
    T[4] = G[4] + T[6]
    T[3] = G[3] + T[4]
    T[2] = G[2] + T[3]
    T[1] = G[1] + T[2]
    T[0] = G[0] + T[1]
    return T
