"""Batch throughput of paper_torques against Pinocchio RNEA called per sample from Python.

Run: ``.venv/bin/python -m bench.bench_model``. Both run on one core in the same process on
the same random states; Pinocchio's model is an 8-DOF chain (four sagittal hinges, 2-DOF
shoulder, 2-DOF elbow) with the paper's segment masses. Target: >= 3x Pinocchio's loop.
"""

import os

os.environ.setdefault('OMP_NUM_THREADS', '1')
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

import numpy as np
import pinocchio as pin

from bench.common import best_of, machine
from ergorow_ros.model import paper_params, paper_torques


def pinocchio_chain():
    """An 8-DOF open chain with the paper's masses, lengths and CoM offsets."""
    p = paper_params()
    model = pin.Model()
    parent = 0
    joints = [('RX', 0), ('RX', 1), ('RX', 2), ('RX', 3), ('RZ', None), ('RX', 4),
              ('RZ', None), ('RX', 5)]
    offset = np.zeros(3)
    for k, (axis, seg) in enumerate(joints):
        jmodel = pin.JointModelRX() if axis == 'RX' else pin.JointModelRZ()
        placement = pin.SE3(np.eye(3), offset)
        parent = model.addJoint(parent, jmodel, placement, f'j{k}')
        if seg is None:
            offset = np.zeros(3)
            continue
        com = np.array([0.0, p.r[seg], 0.0])
        rot = np.diag([p.inertia[min(k, 7)]] * 3)
        model.appendBodyToJoint(parent, pin.Inertia(p.m[seg], com, rot), pin.SE3.Identity())
        offset = np.array([0.0, p.l[seg], 0.0])
    return model


def main(n: int = 20000) -> None:
    rng = np.random.default_rng(0)
    q = rng.uniform(-np.pi, np.pi, (n, 8))
    qd = rng.uniform(-3, 3, (n, 8))
    qdd = rng.uniform(-20, 20, (n, 8))
    f = rng.uniform(-1000, 1000, (n, 3))

    model = pinocchio_chain()
    data = model.createData()

    def run_pin():
        for k in range(n):
            pin.rnea(model, data, q[k], qd[k], qdd[k])

    def run_ours():
        paper_torques(q, qd, qdd, f[:, 0], f[:, 1], f[:, 2])

    def run_ours_loop():
        for k in range(2000):
            paper_torques(q[k], qd[k], qdd[k], f[k, 0], f[k, 1], f[k, 2])

    run_pin()
    run_ours()
    t_pin = best_of(run_pin)
    t_ours = best_of(run_ours)
    t_loop = best_of(run_ours_loop, repeat=3) * n / 2000
    print(f'machine: {machine()}')
    print(f'samples: {n}')
    print(f'pinocchio rnea, per-sample Python loop: {n / t_pin:12.0f} samples/s')
    print(f'paper_torques, one batch call:          {n / t_ours:12.0f} samples/s')
    print(f'paper_torques, per-sample calls:        {n / t_loop:12.0f} samples/s')
    print(f'ratio batch / pinocchio loop: {t_pin / t_ours:.1f}x (target >= 3x)')


if __name__ == '__main__':
    main()
