"""Batch throughput of paper_torques and joint_loads against Pinocchio RNEA per sample.

Run: ``.venv/bin/python -m bench.bench_model [--n 20000] [--rounds 3]``. All run on one core
in the same process on the same random states; Pinocchio's model is an 8-DOF chain (four
sagittal hinges, 2-DOF shoulder, 2-DOF elbow) with the paper's segment masses. Targets:
>= 3x Pinocchio's loop for both batch paths. ``joint_loads`` (the Newton-Euler kernel,
both arms, moments, forces, points and joint angular velocities) is timed with its general
reference ``joint_loads_chain`` and with 4-row calls (a node step's chunk).

The kernel's sines and cosines are timed in two variants in the same run, interleaved over
``rounds`` rounds: the production ``np.sin`` + ``np.cos`` and the half-angle shortcut
(sin = 2t / (1 + t^2), cos = (1 - t^2) / (1 + t^2), t = tan(q / 2)), once alone on one
kernel block of 8 x 4096 angles and once inside the whole ``paper_torques`` batch (the
kernel's ``sin_cos`` swapped for the shortcut). Each figure is the best of 5 calls within a
round; the range is over rounds.
"""

import os

os.environ.setdefault('OMP_NUM_THREADS', '1')
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

import argparse

import numpy as np
import pinocchio as pin

from bench.common import best_of, load, machine
from ergorow_ros.model import kernel, paper_params, paper_torques
from ergorow_ros.model.newton_euler import joint_loads, joint_loads_chain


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


def half_angle_sin_cos(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The shortcut under test: (sin q, cos q) from one tangent of the half angle."""
    t = np.tan(0.5 * q)
    t2 = t * t
    inv = 1.0 / (1.0 + t2)
    return 2.0 * t * inv, (1.0 - t2) * inv


VARIANTS = {'np.sin + np.cos': kernel.sin_cos, 'half-angle tan': half_angle_sin_cos}


def span(values: list[float], fmt: str = '{:.0f}') -> str:
    """'lo-hi' of a list of figures (or the one figure when they agree at ``fmt``)."""
    lo, hi = fmt.format(min(values)), fmt.format(max(values))
    return lo if lo == hi else f'{lo}-{hi}'


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--n', type=int, default=20000, help='random states')
    parser.add_argument('--rounds', type=int, default=3)
    args = parser.parse_args(argv)
    n, rounds = args.n, args.rounds
    rng = np.random.default_rng(0)
    q = rng.uniform(-np.pi, np.pi, (n, 8))
    qd = rng.uniform(-3, 3, (n, 8))
    qdd = rng.uniform(-20, 20, (n, 8))
    f = rng.uniform(-1000, 1000, (n, 3))
    block = np.ascontiguousarray(q[:4096].T)  # one kernel block (or all), coordinates first

    model = pinocchio_chain()
    data = model.createData()

    def run_pin():
        for k in range(n):
            pin.rnea(model, data, q[k], qd[k], qdd[k])

    def run_ours():
        return paper_torques(q, qd, qdd, f[:, 0], f[:, 1], f[:, 2])

    n_loop = min(n, 2000)

    def run_ours_loop():
        for k in range(n_loop):
            paper_torques(q[k], qd[k], qdd[k], f[k, 0], f[k, 1], f[k, 2])

    def run_ne():
        return joint_loads(q, qd, qdd, f[:, 0], f[:, 1], f[:, 2])

    def run_ne_chain():
        return joint_loads_chain(q, qd, qdd, f[:, 0], f[:, 1], f[:, 2])

    n_small = min(n, 400) // 4 * 4

    def run_ne_small():  # 4-row calls, as a node step
        for k in range(0, n_small, 4):
            joint_loads(q[k:k + 4], qd[k:k + 4], qdd[k:k + 4], f[k:k + 4, 0], f[k:k + 4, 1],
                        f[k:k + 4, 2])

    print(f'machine: {machine()}')
    print(f'{load()} at start')
    results = {}
    try:
        for name, fn in VARIANTS.items():
            kernel.sin_cos = fn
            results[name] = run_ours()
        t_pin, t_loop, t_ne, t_chain, t_small = [], [], [], [], []
        t_trig = {name: [] for name in VARIANTS}
        t_batch = {name: [] for name in VARIANTS}
        run_pin()
        for _ in range(rounds):
            t_pin.append(best_of(run_pin))
            for name, fn in VARIANTS.items():
                t_trig[name].append(best_of(lambda fn=fn: fn(block)))
                kernel.sin_cos = fn
                t_batch[name].append(best_of(run_ours))
            kernel.sin_cos = VARIANTS['np.sin + np.cos']
            t_loop.append(best_of(run_ours_loop, repeat=3) * n / n_loop)
            t_ne.append(best_of(run_ne))
            t_chain.append(best_of(run_ne_chain, repeat=2))
            t_small.append(best_of(run_ne_small, repeat=3) / (n_small // 4))
    finally:
        kernel.sin_cos = VARIANTS['np.sin + np.cos']
    plain, half = (results[name] for name in VARIANTS)
    print(f'samples: {n}; {rounds} rounds, best of 5 calls each; ranges over rounds')
    print(f'pinocchio rnea, per-sample Python loop: {span([n / t for t in t_pin]):>17} '
          'samples/s')
    for name in VARIANTS:
        vs_pin = [p / t for p, t in zip(t_pin, t_batch[name], strict=True)]
        print(f'paper_torques, one batch call, {name + ":":16s} '
              f'{span([n / t for t in t_batch[name]]):>17} samples/s, '
              f'{span(vs_pin, "{:.1f}")}x pinocchio loop')
    print(f'paper_torques, per-sample calls:        {span([n / t for t in t_loop]):>17} '
          'samples/s')
    for name, times in (('joint_loads (kernel), one batch call', t_ne),
                        ('joint_loads_chain, one batch call', t_chain)):
        vs_pin = [p / t for p, t in zip(t_pin, times, strict=True)]
        print(f'{name + ":":40s}{span([n / t for t in times]):>17} samples/s, '
              f'{span(vs_pin, "{:.2f}")}x pinocchio loop')
    print(f'joint_loads, 4-row calls: {span([t * 1e6 for t in t_small])} us per call')
    print('sin and cos of 8 x 4096 angles (one kernel block):')
    for name in VARIANTS:
        print(f'    {name + ":":16s} {span([t * 1e6 for t in t_trig[name]]):>9} us')
    plain_name, half_name = VARIANTS
    ratios = [p / h for p, h in zip(t_batch[plain_name], t_batch[half_name], strict=True)]
    trig = [p / h for p, h in zip(t_trig[plain_name], t_trig[half_name], strict=True)]
    print(f'half-angle speed-up (time with np.sin + np.cos / time with it): '
          f'batch {span(ratios, "{:.2f}")}x, sin and cos alone {span(trig, "{:.2f}")}x')
    loads = run_ne()
    ref = run_ne_chain()
    print(f'joint_loads against joint_loads_chain: max |diff| '
          f'{np.abs(loads.moments - ref.moments).max():.1e} N m '
          f'(max |M| {np.abs(ref.moments).max():.0f} N m)')
    diff = np.abs(half - plain)
    print(f'torques, half-angle against np.sin + np.cos: {np.mean(diff > 0):.0%} differ, '
          f'max |diff| {diff.max():.1e} N m (max |T| {np.abs(plain).max():.0f} N m)')
    print(f'{load()} at end')


if __name__ == '__main__':
    main()
