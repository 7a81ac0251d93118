"""Estimation accuracy: the online fixed-lag local polynomial against the offline reference.

Run: ``.venv/bin/python -m bench.bench_accuracy`` (markdown report on stdout, progress on
stderr; ``--strokes`` and ``--seeds`` shrink or grow the run).

Data: :func:`ergorow_ros.synth.synthesize` recordings (anatomical joint states with angle
noise, handle noise 1 mm, handle and seat forces with 3 N noise, 5 % stamp jitter) with the
exact q, qdd and torques T1..T8 at the kinematic stamps.

Estimators, both ending in the same inverse dynamics (``paper_torques``, 3D):

* online: the :class:`~ergorow_ros.stream.pipeline.Pipeline` itself with a
  ``LocalPolyFilter(window_s, order, lag_s)`` on q and on both force streams;
* offline reference: joint states converted to q exactly as the pipeline does
  (``resolve_layout`` + ``to_generalized``), then ``butterworth_estimate`` (zero-lag
  2nd-order forward-backward Butterworth with Winter's correction, central differences) on
  q and on both force streams at their own rates, evaluated at the kinematic stamps.

Errors are RMSE against the truth on one set of stamps per recording: those where every
estimator compared on it has a finite estimate, minus ``EDGE_S`` at both ends (the
reference's padding transient and every window's start-up). Stages:

1. trade-off sweep: windows x lags x orders 2, 3 on the tuning cases (seed 0);
2. selection: lag 60 ms, windows 0.12-0.30 s in 10 ms steps, orders 2, 3 (order 4 shown for
   information); the online default is the setting with the smallest worst-case ratio of
   overall torque RMSE (RMS over T1..T8) to the 6 Hz reference over the tuning cases. The
   same rule over centred windows (zero phase, lag W/2, 0.12-0.22 s) gives the offline
   default (``ergorow process``);
3. validation on held-out seeds over the full grid of rates, noise levels and scenarios.
"""

import os

os.environ.setdefault('OMP_NUM_THREADS', '1')
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

import argparse
from collections.abc import Callable, Iterable
from dataclasses import dataclass
import datetime
import itertools
import sys
import time

import numpy as np

from bench.common import machine
from ergorow_ros.estimation import LocalPolyFilter, butterworth_estimate
from ergorow_ros.model import paper_params, paper_torques
from ergorow_ros.stream.inputs import InputConfig, resolve_layout, to_generalized
from ergorow_ros.stream.pipeline import Pipeline, PipelineConfig
from ergorow_ros.synth import SensorStreams, SynthConfig, synthesize

EDGE_S = 0.5
"""Stamps within this many s of either end of a recording are not scored."""

MAX_LAG_S = 0.06
"""Lag budget of the default setting."""

REFERENCE_HZ = 6.0
"""Cutoff of the reference every ratio is taken against."""

SWEEP_WINDOWS_S = (0.08, 0.10, 0.12, 0.15, 0.20, 0.25, 0.30)
SWEEP_LAGS_S = (0.0, 0.02, 0.04, 0.06)
SELECT_WINDOWS_S = tuple(round(0.12 + 0.01 * k, 2) for k in range(19))
CENTRED_WINDOWS_S = tuple(round(0.12 + 0.01 * k, 2) for k in range(11))
CENTRED_012 = LocalPolyFilter(0.12, 3, 0.06)
"""The 0.12 s cubic, centred: the pipeline default before this benchmark."""

P = paper_params()
TORQUES = tuple(f'T{k}' for k in range(1, 9))


@dataclass(frozen=True)
class Case:
    """One synthetic recording."""

    kin_rate_hz: float
    angle_noise_deg: float
    force_rate_hz: float
    scenario: str
    seed: int

    def label(self) -> str:
        """Short name without the seed."""
        return (f'{self.kin_rate_hz:.0f} Hz, {self.angle_noise_deg}°, '
                f'F {self.force_rate_hz:.0f} Hz, {self.scenario}')


@dataclass(frozen=True)
class Recording:
    """Sensor streams, q as the pipeline computes it, and the truth at the q stamps."""

    streams: SensorStreams
    stamp_ns: np.ndarray
    q: np.ndarray
    qdd_true: np.ndarray
    torques_true: np.ndarray
    scored: np.ndarray


@dataclass(frozen=True)
class Errors:
    """Mean squared errors of one estimator on one recording."""

    qdd: np.ndarray
    torques: np.ndarray

    @property
    def overall(self) -> float:
        """RMS over T1..T8 of the torque RMSE, N m."""
        return float(np.sqrt(np.mean(self.torques)))


Estimator = Callable[[Recording], tuple[np.ndarray, np.ndarray]]


def record(case: Case, strokes: int) -> Recording:
    """Synthesise one recording and convert its joint states to q like the pipeline."""
    s = synthesize(SynthConfig(
        scenario=case.scenario, strokes=strokes, kin_rate_hz=case.kin_rate_hz,
        handle_rate_hz=case.force_rate_hz, seat_rate_hz=case.force_rate_hz,
        angle_noise_deg=case.angle_noise_deg, handle_noise_m=0.001, force_noise_n=3.0,
        seed=case.seed))
    conv = to_generalized(s.joint_stamp_ns, s.joint_position,
                          resolve_layout(s.joint_names, {}), InputConfig(), P)
    idx = np.searchsorted(s.truth.stamp_ns, conv.stamp_ns)
    edge_ns = round(EDGE_S * 1e9)
    t = conv.stamp_ns
    scored = (t >= t[0] + edge_ns) & (t <= t[-1] - edge_ns)
    return Recording(s, t, conv.q, s.truth.qdd[idx], s.truth.torques[idx], scored)


def online(filt: LocalPolyFilter) -> Estimator:
    """The pipeline with ``filt``, fed the whole recording, rows aligned to the q stamps."""
    def run(rec: Recording) -> tuple[np.ndarray, np.ndarray]:
        s = rec.streams
        pipe = Pipeline(PipelineConfig(filt=filt, formulations=('paper',)))
        pipe.push_joint_states(s.joint_stamp_ns, s.joint_names, s.joint_position)
        zh, zs = np.zeros_like(s.handle_fy), np.zeros_like(s.seat_fz)
        pipe.push_handle(s.handle_stamp_ns, 'ergometer', np.stack([zh, s.handle_fy,
                                                                   s.handle_fz], 1))
        pipe.push_seat(s.seat_stamp_ns, 'ergometer', np.stack([zs, zs, s.seat_fz], 1))
        res = pipe.flush()
        qdd = np.full_like(rec.q, np.nan)
        torques = np.full_like(rec.q, np.nan)
        rows = np.searchsorted(rec.stamp_ns, res.stamp_ns)
        if not np.array_equal(rec.stamp_ns[rows], res.stamp_ns):
            raise RuntimeError('pipeline rows are not at the converted q stamps')
        qdd[rows], torques[rows] = res.qdd, res.torques
        return qdd, torques
    return run


def offline(cutoff_hz: float) -> Estimator:
    """Zero-lag Butterworth + central differences on q and forces, then paper_torques."""
    def run(rec: Recording) -> tuple[np.ndarray, np.ndarray]:
        s, t = rec.streams, rec.stamp_ns
        q, qd, qdd = butterworth_estimate(t, rec.q, t, cutoff_hz)
        handle = butterworth_estimate(s.handle_stamp_ns, np.stack([s.handle_fy, s.handle_fz],
                                                                  1), t, cutoff_hz)[0]
        seat = butterworth_estimate(s.seat_stamp_ns, s.seat_fz[:, None], t, cutoff_hz)[0]
        torques = paper_torques(q, qd, qdd, seat[:, 0], handle[:, 0], handle[:, 1], P)
        return qdd, torques
    return run


def score(rec: Recording, estimators: dict[str, Estimator]) -> dict[str, Errors]:
    """Run every estimator and score all of them on their common stamps."""
    out = {name: est(rec) for name, est in estimators.items()}
    mask = rec.scored.copy()
    for qdd, torques in out.values():
        mask &= np.isfinite(qdd).all(1) & np.isfinite(torques).all(1)
    if mask.sum() < 0.5 * rec.scored.sum():
        raise RuntimeError(f'only {mask.sum()} common stamps of {rec.scored.sum()}')
    return {name: Errors(np.mean((qdd[mask] - rec.qdd_true[mask]) ** 2, 0),
                         np.mean((T[mask] - rec.torques_true[mask]) ** 2, 0))
            for name, (qdd, T) in out.items()}


def pooled(errors: Iterable[Errors]) -> Errors:
    """Mean squared errors pooled over recordings (seeds)."""
    errors = list(errors)
    return Errors(np.mean([e.qdd for e in errors], 0), np.mean([e.torques for e in errors], 0))


def name_of(f: LocalPolyFilter) -> str:
    """Label of a local-polynomial setting."""
    return f'LP p{f.order} W{f.window_s:.2f} lag{f.lag_s * 1e3:.0f}ms'


def progress(msg: str, t0: float) -> None:
    """One progress line on stderr with the elapsed time."""
    print(f'[{time.perf_counter() - t0:6.1f} s] {msg}', file=sys.stderr, flush=True)


def run_stage(cases: list[Case], filters: list[LocalPolyFilter], cutoffs: Iterable[float],
              strokes: int, t0: float, stage: str) -> dict[tuple[Case, str], Errors]:
    """Errors of every filter and every Butterworth cutoff on every case."""
    estimators = {f'BW {fc:g} Hz': offline(fc) for fc in cutoffs}
    estimators |= {name_of(f): online(f) for f in filters}
    out = {}
    for k, case in enumerate(cases, 1):
        rec = record(case, strokes)
        for name, err in score(rec, estimators).items():
            out[case, name] = err
        progress(f'{stage}: case {k}/{len(cases)} ({case.label()}, seed {case.seed}), '
                 f'{len(estimators)} estimators', t0)
    return out


def ratio(errs: dict, case: Case, name: str) -> float:
    """Overall torque RMSE of ``name`` over that of the 6 Hz reference on ``case``."""
    return errs[case, name].overall / errs[case, f'BW {REFERENCE_HZ:g} Hz'].overall


def moving_joints(rec: Recording) -> np.ndarray:
    """Indices of the coordinates whose true qdd is not identically zero."""
    return np.flatnonzero(np.abs(rec.qdd_true).max(0) > 1e-9)


def tradeoff_table(errs: dict, cases: list[Case]) -> list[str]:
    """Worst / best ratio over the tuning cases per (order, window) and lag."""
    head = [f'{lag * 1e3:.0f} ms' for lag in SWEEP_LAGS_S] + ['W/2 (centred)']
    lines = ['| order | window (s) | ' + ' | '.join(head) + ' |',
             '|---|---|' + '---|' * len(head)]
    for p, W in itertools.product((2, 3), SWEEP_WINDOWS_S):
        cells = []
        for lag in (*SWEEP_LAGS_S, W / 2):
            if lag > W / 2 + 1e-12:
                cells.append('')
                continue
            r = [ratio(errs, c, name_of(LocalPolyFilter(W, p, min(lag, W / 2)))) for c in cases]
            cells.append(f'{max(r):.2f} / {min(r):.2f}')
        lines.append(f'| {p} | {W:.2f} | ' + ' | '.join(cells) + ' |')
    return lines


def absolute_table(errs: dict, cases: list[Case], names: list[tuple[str, float]],
                   joints: np.ndarray) -> list[str]:
    """Overall torque RMSE and RMS-over-moving-joints qdd RMSE per estimator and case."""
    head = ' | '.join(f'{c.kin_rate_hz:.0f} Hz {c.angle_noise_deg}°' for c in cases)
    lines = [f'| estimator | lag (ms) | torque RMSE (N m): {head} | '
             f'qdd RMSE (rad/s²): {head} |',
             '|---|---|' + '---|' * (2 * len(cases))]
    for name, lag_s in names:
        t = ' | '.join(f'{errs[c, name].overall:.2f}' for c in cases)
        a = ' | '.join(f'{np.sqrt(np.mean(errs[c, name].qdd[joints])):.2f}' for c in cases)
        lines.append(f'| {name} | {lag_s * 1e3:.0f} | {t} | {a} |')
    return lines


def selection_table(errs: dict, cases: list[Case],
                    filters: list[LocalPolyFilter]) -> list[str]:
    """Ratio per tuning case and worst case for each filter."""
    head = ' | '.join(f'{c.kin_rate_hz:.0f} Hz {c.angle_noise_deg}°' for c in cases)
    lines = [f'| order | window (s) | lag (ms) | worst | {head} |',
             '|---|---|---|---|' + '---|' * len(cases)]
    for f in filters:
        r = [ratio(errs, c, name_of(f)) for c in cases]
        lines.append(f'| {f.order} | {f.window_s:.2f} | {f.lag_s * 1e3:.0f} | '
                     f'**{max(r):.3f}** | ' + ' | '.join(f'{v:.3f}' for v in r) + ' |')
    return lines


def minimax(errs: dict, cases: list[Case], filters: list[LocalPolyFilter]) -> LocalPolyFilter:
    """The filter with the smallest worst-case ratio over ``cases`` (ties: shorter window)."""
    return min(filters, key=lambda f: (max(ratio(errs, c, name_of(f)) for c in cases),
                                       f.window_s))


def by_config(cases: list[Case]) -> dict[str, list[Case]]:
    """Cases grouped by configuration (everything but the seed), in order."""
    groups: dict[str, list[Case]] = {}
    for c in cases:
        groups.setdefault(c.label(), []).append(c)
    return groups


def shortfalls(errs: dict, cases: list[Case], name: str) -> list[tuple[float, str, str]]:
    """(ratio, configuration, torque) of ``name`` to the reference, pooled over seeds."""
    ref = f'BW {REFERENCE_HZ:g} Hz'
    out = []
    for label, group in by_config(cases).items():
        r = pooled(errs[c, ref] for c in group)
        d = pooled(errs[c, name] for c in group)
        out += [(float(np.sqrt(d.torques[k] / r.torques[k])), label, TORQUES[k])
                for k in range(8) if r.torques[k] > 0]
        out.append((d.overall / r.overall, label, 'overall'))
    return out


def shortfall_lines(errs: dict, cases: list[Case], name: str, top: int) -> list[str]:
    """How often and by how much ``name`` is worse than the reference, largest first."""
    worst = shortfalls(errs, cases, name)
    fails = sorted((w for w in worst if w[0] > 1.0), reverse=True)
    overall = [w[0] for w in worst if w[2] == 'overall']
    lines = [f'{name}: worse than the reference in {len(fails)} of {len(worst)} torque '
             f'entries (per T and overall); overall ratio {min(overall):.2f}-'
             f'{max(overall):.2f}.' + (' Largest shortfalls:' if fails else ''), '']
    lines += [f'- {lab}, {t}: {100 * (x - 1):.1f} % worse' for x, lab, t in fails[:top]]
    return lines


def validation_tables(errs: dict, cases: list[Case], default: str, others: list[str],
                      joints: np.ndarray) -> list[str]:
    """Per configuration (pooled over seeds): torque RMSE per T and overall, qdd RMSE."""
    ref = f'BW {REFERENCE_HZ:g} Hz'
    moving_t = [k for k in range(8) if any(errs[c, ref].torques[k] > 0 for c in cases)]
    tn = [TORQUES[k] for k in moving_t]
    lines = ['Torque RMSE (N m), pooled over seeds: reference / default (ratio).', '',
             '| configuration | ' + ' | '.join(tn) + ' | overall T1..T8 | '
             + ' | '.join(f'overall {o}' for o in others) + ' |',
             '|---|' + '---|' * (len(tn) + 1 + len(others))]
    groups = by_config(cases)
    for label, group in groups.items():
        r = pooled(errs[c, ref] for c in group)
        d = pooled(errs[c, default] for c in group)
        cells = []
        for k in moving_t:
            a, b = np.sqrt(r.torques[k]), np.sqrt(d.torques[k])
            cells.append(f'{a:.2f} / {b:.2f} ({b / a:.2f})')
        cells.append(f'{r.overall:.2f} / {d.overall:.2f} ({d.overall / r.overall:.2f})')
        for o in others:
            e = pooled(errs[c, o] for c in group)
            cells.append(f'{e.overall:.2f} ({e.overall / r.overall:.2f})')
        lines.append(f'| {label} | ' + ' | '.join(cells) + ' |')
    jn = [f'q{k + 1}' for k in joints]
    lines += ['', 'qdd RMSE (rad/s²), pooled over seeds: reference / default.', '',
              '| configuration | ' + ' | '.join(jn) + ' |', '|---|' + '---|' * len(jn)]
    for label, group in groups.items():
        r = pooled(errs[c, ref] for c in group)
        d = pooled(errs[c, default] for c in group)
        lines.append(f'| {label} | ' + ' | '.join(
            f'{np.sqrt(r.qdd[k]):.2f} / {np.sqrt(d.qdd[k]):.2f}' for k in joints) + ' |')
    return lines


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--strokes', type=int, default=10, help='strokes per recording')
    ap.add_argument('--seeds', type=int, default=3, help='held-out seeds for validation')
    args = ap.parse_args(argv)
    t0 = time.perf_counter()

    tuning = [Case(kin, noise, 500.0, 'A', 0) for kin in (100.0, 200.0) for noise in (0.2, 0.5)]
    sweep = [LocalPolyFilter(W, p, lag) for p, W in itertools.product((2, 3), SWEEP_WINDOWS_S)
             for lag in sorted({*(x for x in SWEEP_LAGS_S if x < W / 2 - 1e-12), W / 2})]
    errs = run_stage(tuning, sweep, (4.0, 6.0, 8.0), args.strokes, t0, 'sweep')
    done = {name_of(f) for f in sweep}
    grid_at_max_lag = [LocalPolyFilter(W, p, MAX_LAG_S)
                       for p, W in itertools.product((2, 3, 4), SELECT_WINDOWS_S)
                       if not (p == 4 and round(W * 100) % 2)]
    select = [f for f in grid_at_max_lag if name_of(f) not in done]
    errs |= run_stage(tuning, select, (REFERENCE_HZ,), args.strokes, t0, 'selection')

    centred = [LocalPolyFilter(W, p) for p, W in itertools.product((2, 3), CENTRED_WINDOWS_S)]
    done |= {name_of(f) for f in select}
    errs |= run_stage(tuning, [f for f in centred if name_of(f) not in done], (REFERENCE_HZ,),
                      args.strokes, t0, 'offline selection')

    best = minimax(errs, tuning, [f for f in (*sweep, *select)
                                  if f.lag_s <= MAX_LAG_S + 1e-12 and f.order <= 3])
    best_offline = minimax(errs, tuning, centred)
    current = PipelineConfig().filt
    progress(f'selected online {name_of(best)}, offline {name_of(best_offline)}; '
             f'PipelineConfig default is {name_of(current)}', t0)

    grid = [Case(kin, noise, force, sc, seed)
            for kin, noise, force, sc in itertools.product((100.0, 200.0), (0.2, 0.5),
                                                           (500.0, 1000.0), ('A', 'B'))
            for seed in range(1, args.seeds + 1)]
    filters = list({name_of(f): f for f in (best, current, CENTRED_012, best_offline)}.values())
    valid = run_stage(grid, filters, (4.0, 6.0, 8.0), args.strokes, t0, 'validation')
    joints = moving_joints(record(tuning[0], 1))

    sweep_names = [(f'BW {fc:g} Hz', 0.0) for fc in (4, 6, 8)]
    sweep_names += [(name_of(f), f.lag_s) for f in sweep]
    others = [n for n in ('BW 4 Hz', 'BW 8 Hz', name_of(current), name_of(CENTRED_012),
                          name_of(best_offline)) if n != name_of(best)]
    others = list(dict.fromkeys(others))
    out = [
        '## Estimation accuracy', '',
        f'Command: `.venv/bin/python -m bench.bench_accuracy --strokes {args.strokes} '
        f'--seeds {args.seeds}`  ',
        f'Machine: {machine()}  ',
        f'Date: {datetime.date.today().isoformat()}; run time '
        f'{time.perf_counter() - t0:.0f} s.', '',
        f'Tuning cases: scenario A, forces 500 Hz, seed 0, {args.strokes} strokes at 26 spm; '
        f'validation: every combination of kinematics 100/200 Hz, angle noise 0.2/0.5°, '
        f'forces 500/1000 Hz and scenarios A/B, seeds 1-{args.seeds}. Handle noise 1 mm, '
        f'force noise 3 N, stamp jitter 5 %. Scored on common stamps, {EDGE_S} s trimmed at '
        'both ends. Ratios are overall torque RMSE (RMS over T1..T8) over that of the 6 Hz '
        'zero-lag Butterworth reference (Winter-corrected) on the same case; < 1 beats it.',
        '', '### Lag versus error (tuning cases)', '',
        'Worst / best ratio over the four tuning cases.', '',
        *tradeoff_table(errs, tuning), '',
        '<details><summary>Absolute errors per tuning case</summary>', '',
        *absolute_table(errs, tuning, sweep_names, joints), '', '</details>', '',
        f'### Selection at lag {MAX_LAG_S * 1e3:.0f} ms (tuning cases)', '',
        'Ratio per tuning case; orders 2 and 3 are candidates, order 4 is shown for '
        f'information. Selected: **{name_of(best)}** (smallest worst-case ratio).', '',
        *selection_table(errs, tuning, grid_at_max_lag), '',
        '### Offline selection: centred windows (tuning cases)', '',
        'Zero-phase windows (lag W/2) for offline processing, where the lag does not matter. '
        f'Selected: **{name_of(best_offline)}**.', '',
        *selection_table(errs, tuning, centred), '',
        f'### Validation of {name_of(best)} (held-out seeds)', '',
        *validation_tables(valid, grid, name_of(best), others, joints), '',
        *shortfall_lines(valid, grid, name_of(best), 8), '',
        *shortfall_lines(valid, grid, name_of(best_offline), 8),
    ]
    progress('done', t0)
    print('\n'.join(out))


if __name__ == '__main__':
    main()
