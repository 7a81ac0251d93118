"""Estimation suite: the adaptive estimator against the 6 Hz reference and the hindsight best.

Run: ``nice -n 10 .venv/bin/python -m bench.bench_estimation`` (the full suite, markdown on
stdout, progress on stderr); ``--quick`` for a few configurations and one seed;
``--compare`` adds the alternative rules and variants (on the tuning configurations);
``--cost`` measures the processing cost instead.

Data: :func:`ergorow_ros.synth.synthesize` recordings of about :data:`DURATION_S` s with
exact truth, over the configurations of :data:`TUNING` (developed on) and
:data:`HELD_OUT` (never tuned on): the paper's scenarios A and B and the ``smooth``,
``sharp`` and fast-drive/slow-recovery motion families, 18-36 spm, angle noise
0.05-0.5 deg, handle noise 0.5-2 mm, force noise 1-10 N, kinematics 100-500 Hz, forces
500-2000 Hz, 5-20 % stamp jitter, planar arms (with an elbow flare the synthesiser's
varying swivel differs from the pipeline's constant closure, so T6 and T8 would measure
that mismatch, not the estimator). Tuning configurations run on seed :data:`TUNING_SEED`;
every configuration also runs on the held-out seeds :data:`HELD_OUT_SEEDS`.

Estimators, all ending in the same inverse dynamics (``paper_torques``):

* ``ref``: the field's offline reference, the zero-lag 6 Hz 2nd-order Butterworth (Winter-
  corrected, central differences) on q (converted from the joint states exactly as the
  pipeline does) and on both force streams at their own rates, evaluated at the kinematic
  stamps (:func:`~ergorow_ros.estimation.butterworth_estimate`);
* ``best BW``: the hindsight-best Butterworth, the cutoff per channel (each q, each force)
  of :data:`CUTOFFS_HZ` that minimises that channel's error knowing the truth: qdd RMSE for
  the coordinates (qdd carries most of the torque error), value RMSE for the forces; then
  the torques from those channels. The honest ceiling of a per-channel Butterworth;
* ``fixed online`` / ``fixed offline``: the pipeline with today's defaults
  (``PipelineConfig()``, 0.20 s cubic, 60 ms lag; ``PipelineConfig.offline()``, centred
  0.15 s cubic);
* ``adaptive online`` / ``adaptive offline``: ``PipelineConfig.adaptive()`` (60 ms lag) and
  ``PipelineConfig.adaptive_offline()`` (zero phase), fed the whole recording in 0.5 s
  chunks as ``ergorow process`` does.

Errors are RMSE against the exact torques per joint on the stamps where every estimator has
a value, minus ``EDGE_S`` at both ends (online, the warm-up is scored too), pooled over
seeds. Ratios < 1 beat the reference. Joints whose true torque is identically 0 (T6, T8 with
planar arms) are not scored.
"""

import os

os.environ.setdefault('OMP_NUM_THREADS', '1')
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

import argparse
from collections.abc import Callable
from dataclasses import dataclass, replace
import sys
import time

import numpy as np

from bench.common import load, machine
from ergorow_ros.estimation import AdaptiveFilter, butterworth_estimate
from ergorow_ros.model import paper_params, paper_torques
from ergorow_ros.stream.inputs import InputConfig, resolve_layout, to_generalized
from ergorow_ros.stream.pipeline import Pipeline, PipelineConfig
from ergorow_ros.stream.results import Results
from ergorow_ros.synth import SensorStreams, SynthConfig, synthesize

DURATION_S = 40.0
"""Length of every recording (whole strokes, at least this long)."""

EDGE_S = 0.5
"""Stamps within this many s of either end of a recording are not scored."""

WARM_S = 10.0
"""Online scores are also given from this many s on (after the warm-up and the first move)."""

CHUNK_S = 0.5
"""The pipeline is fed in chunks of this much stamp time (as ``ergorow process``)."""

REFERENCE_HZ = 6.0
CUTOFFS_HZ = tuple(float(f) for f in np.round(np.geomspace(1.5, 24.0, 25), 3))
"""Cutoffs searched by the hindsight-best Butterworth."""

TUNING_SEED = 1
HELD_OUT_SEEDS = (101,)
P = paper_params()
CHANNELS = ('q1', 'q2', 'q3', 'q4', 'q5', 'q6', 'q7', 'q8', 'handle_fy', 'handle_fz', 'seat_fz')


@dataclass(frozen=True)
class Config:
    """One suite configuration (everything but the seed)."""

    name: str
    motion: str = 'paper'
    scenario: str = 'A'
    drive_share: float = 0.40
    spm: float = 26.0
    kin_hz: float = 100.0
    force_hz: float = 500.0
    angle_deg: float = 0.3
    handle_mm: float = 1.0
    force_n: float = 3.0
    jitter: float = 0.05
    flare_deg: float = 0.0

    def synth(self, seed: int, duration_s: float = DURATION_S) -> SynthConfig:
        """The synthesiser settings of this configuration and seed."""
        strokes = int(np.ceil(duration_s * self.spm / 60.0))
        return SynthConfig(
            scenario=self.scenario, motion=self.motion, drive_share=self.drive_share,
            stroke_rate_spm=self.spm, strokes=strokes, kin_rate_hz=self.kin_hz,
            handle_rate_hz=self.force_hz, seat_rate_hz=self.force_hz,
            angle_noise_deg=self.angle_deg, handle_noise_m=self.handle_mm * 1e-3,
            force_noise_n=self.force_n, jitter=self.jitter, flare_deg=self.flare_deg,
            seed=seed)

    def label(self) -> str:
        """Readable one-line description."""
        family = self.motion + (f' {self.drive_share:.0%} drive' if self.drive_share != 0.4
                                else '')
        flare = f', flare {self.flare_deg:g}°' if self.flare_deg else ''
        return (f'{family} {self.scenario}, {self.spm:g} spm, {self.kin_hz:g}/'
                f'{self.force_hz:g} Hz, {self.angle_deg:g}°, {self.handle_mm:g} mm, '
                f'{self.force_n:g} N, jitter {self.jitter:.0%}{flare}')


TUNING = (
    Config('T1', 'paper', 'A', 0.40, 26, 100, 500, 0.2, 1.0, 3.0),
    Config('T2', 'paper', 'A', 0.40, 26, 200, 1000, 0.5, 1.0, 3.0),
    Config('T3', 'paper', 'B', 0.40, 30, 200, 1000, 0.1, 0.5, 2.0),
    Config('T4', 'paper', 'B', 0.40, 20, 100, 500, 0.3, 1.0, 5.0),
    Config('T5', 'smooth', 'A', 0.40, 24, 100, 500, 0.2, 1.0, 2.0),
    Config('T6', 'smooth', 'B', 0.40, 22, 200, 1000, 0.05, 0.5, 1.0),
    Config('T7', 'sharp', 'A', 0.40, 32, 200, 2000, 0.2, 1.0, 5.0),
    Config('T8', 'sharp', 'B', 0.40, 24, 500, 1000, 0.5, 2.0, 10.0),
    Config('T9', 'paper', 'A', 0.30, 30, 200, 1000, 0.5, 1.0, 5.0),
    Config('T10', 'smooth', 'A', 0.33, 36, 200, 2000, 0.1, 1.0, 3.0),
    Config('T11', 'sharp', 'A', 0.28, 18, 100, 1000, 0.3, 1.0, 2.0),
    Config('T12', 'paper', 'A', 0.40, 36, 500, 2000, 0.05, 0.5, 1.0, 0.10),
    Config('T13', 'paper', 'A', 0.50, 18, 200, 500, 0.4, 1.5, 8.0),
    Config('T14', 'sharp', 'A', 0.40, 28, 100, 500, 0.1, 1.0, 10.0, 0.20),
)
"""Configurations the estimator was developed on (seed :data:`TUNING_SEED`)."""

HELD_OUT = (
    Config('H1', 'smooth', 'A', 0.40, 27, 200, 1000, 0.3, 1.0, 3.0),
    Config('H2', 'paper', 'A', 0.30, 32, 100, 500, 0.5, 1.0, 5.0),
    Config('H3', 'sharp', 'B', 0.40, 34, 250, 1500, 0.25, 1.0, 6.0, 0.08),
    Config('H4', 'smooth', 'B', 0.45, 20, 150, 750, 0.15, 0.7, 4.0),
    Config('H5', 'paper', 'A', 0.40, 22, 400, 2000, 0.35, 1.2, 1.5),
    Config('H6', 'sharp', 'A', 0.35, 30, 120, 600, 0.45, 1.5, 7.0, 0.12),
    Config('H7', 'paper', 'B', 0.55, 36, 300, 1200, 0.08, 0.6, 2.5),
    Config('H8', 'smooth', 'A', 0.40, 33, 500, 500, 0.5, 2.0, 9.0),
)
"""Configurations never tuned on (H1, H2: the two motions of issue 11's table)."""

QUICK = ('T1', 'T7', 'H2')

LAGGED_WINDOWS_S = (0.16, 0.18, 0.2, 0.22, 0.25, 0.28, 0.32, 0.36, 0.4, 0.45)
"""Windows of the hindsight-best lagged (60 ms) triweight cubic, one for every channel."""


@dataclass(frozen=True)
class Recording:
    """Sensor streams, q as the pipeline computes it, and the truth at the q stamps."""

    streams: SensorStreams
    stamp_ns: np.ndarray
    q: np.ndarray
    truth_q: np.ndarray
    truth_qdd: np.ndarray
    truth_forces: np.ndarray
    truth_torques: np.ndarray


@dataclass(frozen=True)
class Estimate:
    """What one estimator gives at the recording's q stamps (NaN where nothing)."""

    qdd: np.ndarray
    forces: np.ndarray
    torques: np.ndarray
    windows: dict | None = None
    elapsed_s: float = 0.0


Estimator = Callable[[Recording], Estimate]


def record(cfg: Config, seed: int, duration_s: float = DURATION_S) -> Recording:
    """Synthesise one recording and convert its joint states to q like the pipeline."""
    s = synthesize(cfg.synth(seed, duration_s))
    conv = to_generalized(s.joint_stamp_ns, s.joint_position,
                          resolve_layout(s.joint_names, {}), InputConfig(), P)
    idx = np.searchsorted(s.truth.stamp_ns, conv.stamp_ns)
    tr = s.truth
    forces = np.stack([tr.handle_fy, tr.handle_fz, tr.seat_fz], axis=1)[idx]
    return Recording(s, conv.stamp_ns, conv.q, tr.q[idx], tr.qdd[idx], forces, tr.torques[idx])


def _at_rows(rec: Recording, stamps: np.ndarray, values: np.ndarray) -> np.ndarray:
    out = np.full((rec.stamp_ns.shape[0], *values.shape[1:]), np.nan)
    rows = np.searchsorted(rec.stamp_ns, stamps)
    if not np.array_equal(rec.stamp_ns[np.minimum(rows, len(rec.stamp_ns) - 1)], stamps):
        raise RuntimeError('pipeline rows are not at the converted q stamps')
    out[rows] = values
    return out


def pipeline(config: PipelineConfig) -> Estimator:
    """The pipeline with ``config``, fed in ``CHUNK_S`` chunks of every stream."""
    def run(rec: Recording) -> Estimate:
        s = rec.streams
        t0 = time.process_time()
        pipe = Pipeline(replace(config, formulations=('paper',)))
        zh, zs = np.zeros_like(s.handle_fy), np.zeros_like(s.seat_fz)
        handle = np.stack([zh, s.handle_fy, s.handle_fz], 1)
        seat = np.stack([zs, zs, s.seat_fz], 1)
        step = round(CHUNK_S * 1e9)
        parts, windows = [], []
        t_lo = min(s.joint_stamp_ns[0], s.handle_stamp_ns[0], s.seat_stamp_ns[0])
        t_hi = max(s.joint_stamp_ns[-1], s.handle_stamp_ns[-1], s.seat_stamp_ns[-1])
        for lo in range(int(t_lo), int(t_hi) + 1, step):
            j, h, e = ((t >= lo) & (t < lo + step) for t in (s.joint_stamp_ns,
                                                              s.handle_stamp_ns,
                                                              s.seat_stamp_ns))
            pipe.push_joint_states(s.joint_stamp_ns[j], s.joint_names, s.joint_position[j])
            pipe.push_handle(s.handle_stamp_ns[h], 'ergometer', handle[h])
            pipe.push_seat(s.seat_stamp_ns[e], 'ergometer', seat[e])
            parts.append(pipe.pop())
            windows.append(pipe.windows_at(parts[-1].stamp_ns))
        parts.append(pipe.flush())
        windows.append(pipe.windows_at(parts[-1].stamp_ns))
        elapsed = time.process_time() - t0
        res = Results.concatenate(parts)
        forces = np.stack([res.handle_fy, res.handle_fz, res.seat_fz], axis=1)
        win = None
        if pipe.adaptive:
            win = {k: _at_rows(rec, res.stamp_ns, np.concatenate([w[k] for w in windows]))
                   for k in windows[0]}
        return Estimate(_at_rows(rec, res.stamp_ns, res.qdd), _at_rows(rec, res.stamp_ns, forces),
                        _at_rows(rec, res.stamp_ns, res.torques), win, elapsed)
    return run


def butterworth_channels(rec: Recording, cutoff_hz: float) -> tuple[np.ndarray, ...]:
    """(q, qd, qdd, forces) of the zero-lag Butterworth at ``cutoff_hz``, at the q stamps."""
    s, t = rec.streams, rec.stamp_ns
    q, qd, qdd = butterworth_estimate(t, rec.q, t, cutoff_hz)
    handle = butterworth_estimate(s.handle_stamp_ns, np.stack([s.handle_fy, s.handle_fz], 1),
                                  t, cutoff_hz)[0]
    seat = butterworth_estimate(s.seat_stamp_ns, s.seat_fz[:, None], t, cutoff_hz)[0]
    return q, qd, qdd, np.concatenate([handle, seat], axis=1)


def _torques(q, qd, qdd, forces) -> np.ndarray:
    return paper_torques(q, qd, qdd, forces[:, 2], forces[:, 0], forces[:, 1], P)


def reference_and_best(rec: Recording, scored: np.ndarray) -> tuple[Estimate, Estimate]:
    """The 6 Hz reference, the hindsight-best per-channel and common-cutoff Butterworths."""
    fits = {fc: butterworth_channels(rec, fc) for fc in (*CUTOFFS_HZ, REFERENCE_HZ)}
    ref = fits[REFERENCE_HZ]
    q, qd, qdd, forces = (a.copy() for a in ref)
    chosen = {}
    for c in range(8):
        err = [np.nanmean((fits[fc][2][scored, c] - rec.truth_qdd[scored, c]) ** 2)
               for fc in CUTOFFS_HZ]
        fc = CUTOFFS_HZ[int(np.nanargmin(err))] if np.any(np.isfinite(err)) else REFERENCE_HZ
        chosen[CHANNELS[c]] = fc
        q[:, c], qd[:, c], qdd[:, c] = (fits[fc][k][:, c] for k in range(3))
    for c in range(3):
        err = [np.nanmean((fits[fc][3][scored, c] - rec.truth_forces[scored, c]) ** 2)
               for fc in CUTOFFS_HZ]
        fc = CUTOFFS_HZ[int(np.nanargmin(err))]
        chosen[CHANNELS[8 + c]] = fc
        forces[:, c] = fits[fc][3][:, c]
    # the single cutoff for every channel with the smallest worst-joint error
    moving = np.abs(rec.truth_torques).max(axis=0) > 1e-9
    ref_err = np.mean((_torques(*ref)[scored] - rec.truth_torques[scored]) ** 2, axis=0)
    common = min(CUTOFFS_HZ, key=lambda fc: float(np.max(
        np.mean((_torques(*fits[fc])[scored] - rec.truth_torques[scored]) ** 2, axis=0)[moving]
        / ref_err[moving])))
    cf = fits[common]
    return (Estimate(ref[2], ref[3], _torques(*ref)),
            Estimate(qdd, forces, _torques(q, qd, qdd, forces), chosen),
            Estimate(cf[2], cf[3], _torques(*cf), {'common': common}))


@dataclass
class Scores:
    """Mean squared errors of one estimator on one recording (scored stamps)."""

    torques: np.ndarray
    qdd: np.ndarray
    forces: np.ndarray


def scored_stamps(rec: Recording, estimates: list[Estimate]) -> np.ndarray:
    """Stamps every estimate has, minus the edges."""
    t = rec.stamp_ns
    edge = round(EDGE_S * 1e9)
    mask = (t >= t[0] + edge) & (t <= t[-1] - edge)
    for e in estimates:
        mask &= np.isfinite(e.torques).all(axis=1)
    return mask


def mse(rec: Recording, e: Estimate, mask: np.ndarray) -> Scores:
    """Per-column mean squared errors on ``mask``."""
    return Scores(np.mean((e.torques[mask] - rec.truth_torques[mask]) ** 2, axis=0),
                  np.mean((e.qdd[mask] - rec.truth_qdd[mask]) ** 2, axis=0),
                  np.mean((e.forces[mask] - rec.truth_forces[mask]) ** 2, axis=0))


def estimators(compare: bool) -> dict[str, Estimator]:
    """The estimators of the suite (with ``compare``: the alternative rules too)."""
    out = {
        'fixed online': pipeline(PipelineConfig()),
        'adaptive online': pipeline(PipelineConfig.adaptive()),
        'fixed offline': pipeline(PipelineConfig.offline()),
        'adaptive offline': pipeline(PipelineConfig.adaptive_offline()),
    }
    if compare:
        online = PipelineConfig.adaptive().filt
        offline = PipelineConfig.adaptive_offline().filt
        variants = {
            'gcv': {'method': 'gcv'},
            'winter': {'method': 'winter'},
            'uniform kernel': {'kernel': 'uniform'},
            'no arm group': {'groups': ()},
            'arm group, summed risk': {'group_rule': 'sum'},
            'body and arm groups': {'groups': (('q1', 'q2', 'q3', 'q4'),
                                               ('q5', 'q6', 'q7', 'q8'))},
        }
        for label, change in variants.items():
            out[f'online {label}'] = pipeline(PipelineConfig.adaptive(
                filt=replace(online, **change)))
            out[f'offline {label}'] = pipeline(PipelineConfig.adaptive_offline(
                filt=replace(offline, **change)))
        out['offline order 3'] = pipeline(PipelineConfig.adaptive_offline(
            filt=replace(offline, order=3)))
        out['online order 2'] = pipeline(PipelineConfig.adaptive(filt=replace(online, order=2)))
    return out


def run_case(cfg: Config, seed: int, ests: dict[str, Estimator],
             duration_s: float, compare_ceiling: bool = False) -> tuple[dict[str, Scores], dict]:
    """Every estimator on one recording: MSEs and extras (chosen windows, cutoffs, times)."""
    rec = record(cfg, seed, duration_s)
    results = {name: est(rec) for name, est in ests.items()}
    mask = scored_stamps(rec, list(results.values()))
    if mask.sum() < 0.5 * rec.stamp_ns.shape[0]:
        raise RuntimeError(f'{cfg.name} seed {seed}: only {mask.sum()} common stamps')
    ref, best, common = reference_and_best(rec, mask)
    for e in (ref, best, common):
        mask &= np.isfinite(e.torques).all(axis=1)
    out = {'ref': mse(rec, ref, mask), 'best BW': mse(rec, best, mask),
           'best common BW': mse(rec, common, mask)}
    out |= {name: mse(rec, e, mask) for name, e in results.items()}
    late = mask & (rec.stamp_ns >= rec.stamp_ns[0] + round(WARM_S * 1e9))
    out['ref (after warm-up)'] = mse(rec, ref, late)
    if 'adaptive online' in results:
        out['adaptive online (after warm-up)'] = mse(rec, results['adaptive online'], late)
    if compare_ceiling:
        # hindsight-best lagged window: one window for every channel, the least worst joint
        moving = np.abs(rec.truth_torques).max(0) > 1e-9
        best_name, best_worst = None, np.inf
        for w in LAGGED_WINDOWS_S:
            e = pipeline(PipelineConfig(filt=AdaptiveFilter(start_window_s=w, adapt=False)))(rec)
            sc = mse(rec, e, mask & np.isfinite(e.torques).all(axis=1))
            worst = float(ratios(sc, out['ref'], moving).max())
            if worst < best_worst:
                best_name, best_worst, out['best lagged LP'] = w, worst, sc
        lagged_window = best_name
    else:
        lagged_window = None
    extra = {'cutoffs': best.windows | common.windows, 'lagged window': lagged_window,
             'moving': np.abs(rec.truth_torques).max(0) > 1e-9,
             'cpu_s': {name: e.elapsed_s for name, e in results.items()}}
    for name, e in results.items():
        if e.windows is not None:
            settled = rec.stamp_ns >= rec.stamp_ns[-1] - round(5e9)   # the last 5 s
            extra[f'windows {name}'] = {k: float(np.nanmedian(v[settled]))
                                        for k, v in e.windows.items()}
    return out, extra


def pooled(scores: list[Scores]) -> Scores:
    """MSEs pooled over seeds."""
    return Scores(*(np.mean([getattr(s, f) for s in scores], axis=0)
                    for f in ('torques', 'qdd', 'forces')))


def ratios(a: Scores, b: Scores, moving: np.ndarray) -> np.ndarray:
    """Per-joint torque RMSE ratio a / b over the moving joints."""
    return np.sqrt(a.torques[moving] / b.torques[moving])


def progress(msg: str, t0: float) -> None:
    """One progress line on stderr with the elapsed time."""
    print(f'[{time.perf_counter() - t0:7.1f} s] {msg}', file=sys.stderr, flush=True)


TORQUES = tuple(f'T{k}' for k in range(1, 9))
MAIN = ('fixed online', 'adaptive online', 'fixed offline', 'adaptive offline')


def suite_table(rows: list[tuple[str, dict, np.ndarray]], columns: tuple[str, ...]
                ) -> list[str]:
    """Worst-joint ratio to the reference per configuration and estimator, plus to best BW."""
    head = ['configuration', 'best BW / ref', 'best common BW / ref',
            *(f'{c} / ref' for c in columns), 'adaptive online after 10 s / ref',
            'adaptive offline / best BW']
    lines = ['| ' + ' | '.join(head) + ' |', '|---' * len(head) + '|']
    worst = np.full(len(head) - 1, -np.inf)
    where = [''] * (len(head) - 1)
    for label, s, moving in rows:
        vals = [ratios(s['best BW'], s['ref'], moving),
                ratios(s['best common BW'], s['ref'], moving)]
        vals += [ratios(s[c], s['ref'], moving) for c in columns]
        vals.append(ratios(s['adaptive online (after warm-up)'], s['ref (after warm-up)'],
                           moving))
        vals.append(ratios(s['adaptive offline'], s['best BW'], moving))
        joints = [t for t, m in zip(TORQUES, moving, strict=True) if m]
        cells = []
        for k, v in enumerate(vals):
            i = int(np.argmax(v))
            cells.append(f'{v[i]:.2f} ({joints[i]})')
            if v[i] > worst[k]:
                worst[k], where[k] = v[i], f'{label.split(":")[0]} {joints[i]}'
        lines.append(f'| {label} | ' + ' | '.join(cells) + ' |')
    lines.append('| **worst** | ' + ' | '.join(f'**{w:.2f}** ({p})'
                                                 for w, p in zip(worst, where, strict=True))
                 + ' |')
    return lines


def joint_table(rows: list[tuple[str, dict, np.ndarray]], name: str) -> list[str]:
    """Per-joint ratios to the reference of one estimator."""
    lines = ['| configuration | ' + ' | '.join(TORQUES) + ' |', '|---' * 9 + '|']
    for label, s, moving in rows:
        r = np.full(8, np.nan)
        r[moving] = ratios(s[name], s['ref'], moving)
        lines.append(f'| {label.split(":")[0]} | '
                     + ' | '.join('' if np.isnan(v) else f'{v:.2f}' for v in r) + ' |')
    return lines


def compare_table(rows: list[tuple[str, dict, np.ndarray]], names: list[str]) -> list[str]:
    """Worst and median (over configurations) of the worst-joint ratio to the reference."""
    lines = ['| estimator | worst | median | worst / best BW |', '|---|---|---|---|']
    for name in names:
        w = [ratios(s[name], s['ref'], m).max() for _, s, m in rows]
        b = [ratios(s[name], s['best BW'], m).max() for _, s, m in rows]
        lines.append(f'| {name} | {max(w):.2f} | {np.median(w):.2f} | {max(b):.2f} |')
    return lines


def _feed(config: PipelineConfig, s: SensorStreams, step_s: float) -> float:
    """CPU s of the pipeline fed ``s`` in chunks of ``step_s`` of stamp time, popped each."""
    pipe = Pipeline(config)
    zh, zs = np.zeros_like(s.handle_fy), np.zeros_like(s.seat_fz)
    handle, seat = np.stack([zh, s.handle_fy, s.handle_fz], 1), np.stack([zs, zs, s.seat_fz], 1)
    step = round(step_s * 1e9)
    edges = np.arange(s.joint_stamp_ns[0], s.seat_stamp_ns[-1] + step, step)
    cuts = [np.searchsorted(t, edges) for t in (s.joint_stamp_ns, s.handle_stamp_ns,
                                                 s.seat_stamp_ns)]
    t0 = time.process_time()
    for k in range(edges.shape[0] - 1):
        (j0, j1), (h0, h1), (e0, e1) = ((c[k], c[k + 1]) for c in cuts)
        pipe.push_joint_states(s.joint_stamp_ns[j0:j1], s.joint_names, s.joint_position[j0:j1])
        pipe.push_handle(s.handle_stamp_ns[h0:h1], 'ergometer', handle[h0:h1])
        pipe.push_seat(s.seat_stamp_ns[e0:e1], 'ergometer', seat[e0:e1])
        pipe.pop()
    pipe.flush()
    return time.process_time() - t0


def cost(quick: bool) -> None:
    """CPU of the adaptive estimator against the fixed one, in the same run (interleaved).

    Pipeline alone at 200 Hz + 2 x 1 kHz (60 s of scenario A): in 0.5 s chunks as
    ``ergorow process`` feeds it, and in 20 ms chunks with a pop each, as the node steps
    (``ergorow_ros/ros/feed.py``); then ``process_bag`` on the same recording as a bag
    (``rerun=False``), with the offline settings and with the live ones (``--online``).
    """
    from pathlib import Path
    import shutil
    import tempfile

    from ergorow_ros.offline.process import process_bag
    from ergorow_ros.offline.synth_bag import write_synth_bag

    repeat = 1 if quick else 3
    cfg = SynthConfig(strokes=8 if quick else 26, kin_rate_hz=200, handle_rate_hz=1000,
                      seat_rate_hz=1000)
    s = synthesize(cfg)
    pairs = {'offline': (PipelineConfig.offline(), PipelineConfig.adaptive_offline()),
             'online': (PipelineConfig(), PipelineConfig.adaptive())}
    print(f'machine: {machine()}')
    print(f'recording: {cfg.duration_s:.0f} s, joint states 200 Hz, wrenches 2 x 1 kHz')
    for feed, step in (('chunks of 0.5 s', 0.5), ('chunks of 20 ms (as the node steps)', 0.02)):
        for mode, (fixed, adaptive_cfg) in pairs.items():
            if step < 0.1 and mode == 'offline':
                continue
            times = {'fixed': [], 'adaptive': []}
            for _ in range(repeat):
                times['fixed'].append(_feed(fixed, s, step))
                times['adaptive'].append(_feed(adaptive_cfg, s, step))
            a, f = min(times['adaptive']), min(times['fixed'])
            print(f'pipeline, {mode}, {feed}: fixed {f:.2f} s, adaptive {a:.2f} s CPU '
                  f'(best of {repeat}): {100 * (a / f - 1):+.0f} %; all runs fixed '
                  + ', '.join(f'{v:.2f}' for v in times['fixed']) + '; adaptive '
                  + ', '.join(f'{v:.2f}' for v in times['adaptive']))
    work = Path(tempfile.mkdtemp(prefix='ergorow-bench-'))
    try:
        bag = write_synth_bag(s, work / 'bag')
        for mode, (fixed, adaptive_cfg) in pairs.items():
            times = {'fixed': [], 'adaptive': []}
            for k in range(repeat):
                for name, config in (('fixed', fixed), ('adaptive', adaptive_cfg)):
                    out = work / f'out_{mode}_{name}_{k}'
                    t0 = time.perf_counter()
                    process_bag(bag, out, config=config, rerun=False, progress=False)
                    times[name].append(time.perf_counter() - t0)
                    shutil.rmtree(out)
            a, f = min(times['adaptive']), min(times['fixed'])
            print(f'process_bag, {mode} settings: fixed {f:.2f} s, adaptive {a:.2f} s wall '
                  f'(best of {repeat}): {100 * (a / f - 1):+.0f} %; all runs fixed '
                  + ', '.join(f'{v:.2f}' for v in times['fixed']) + '; adaptive '
                  + ', '.join(f'{v:.2f}' for v in times['adaptive']))
    finally:
        shutil.rmtree(work, ignore_errors=True)
    print(f'{load()} at the end')


def scenario_a(ests: dict[str, Estimator]) -> list[str]:
    """Windows chosen on the bundled scenario A (``ergorow synth --scenario A --seed 1``)."""
    s = synthesize(SynthConfig(scenario='A', seed=1))
    conv = to_generalized(s.joint_stamp_ns, s.joint_position,
                          resolve_layout(s.joint_names, {}), InputConfig(), P)
    idx = np.searchsorted(s.truth.stamp_ns, conv.stamp_ns)
    tr = s.truth
    rec = Recording(s, conv.stamp_ns, conv.q, tr.q[idx], tr.qdd[idx],
                    np.stack([tr.handle_fy, tr.handle_fz, tr.seat_fz], axis=1)[idx],
                    tr.torques[idx])
    results = {name: est(rec) for name, est in ests.items() if name.startswith('adaptive')}
    mask = scored_stamps(rec, list(results.values()))
    ref, best, _ = reference_and_best(rec, mask)
    lines = ['### Chosen bandwidths on scenario A', '',
             'The bundled `bags/scenario_a` settings (`ergorow synth --scenario A --seed 1`: '
             f'{s.config.strokes} strokes at {s.config.stroke_rate_spm:g} spm, '
             f'{s.config.duration_s:.1f} s, joint states 100 Hz, wrenches 500 Hz, 0.3°, 1 mm, '
             '3 N). Windows in s at the last stamp (live: the warm-up ends at 8 s) and the '
             'cutoff of the centred value response in Hz; the hindsight-best Butterworth '
             'cutoff per channel for comparison.', '',
             '| channel | ' + ' | '.join(CHANNELS) + ' |', '|---' * 12 + '|']
    last = {}
    for name, e in results.items():
        ok = np.flatnonzero(np.isfinite(e.torques).all(axis=1))
        w = {k: float(v[ok[-1]]) for k, v in e.windows.items()}
        last[name] = w
        lines.append(f'| {name}: window (s) | ' + ' | '.join(f'{w[c]:.3f}' for c in CHANNELS)
                     + ' |')
    f_on, f_off = PipelineConfig.adaptive().filt, PipelineConfig.adaptive_offline().filt
    for name, f in (('adaptive online', f_on), ('adaptive offline', f_off)):
        if name in last:
            lines.append(f'| {name}: cutoff (Hz) | ' + ' | '.join(
                f'{f.cutoff_product / last[name][c]:.1f}' for c in CHANNELS) + ' |')
    lines.append('| best BW cutoff (Hz) | ' + ' | '.join(
        f'{best.windows[c]:g}' for c in CHANNELS) + ' |')
    moving = np.abs(rec.truth_torques).max(axis=0) > 1e-9
    sc = {n: mse(rec, e, mask) for n, e in results.items()}
    sc['ref'] = mse(rec, ref, mask)
    lines += ['', 'Torque RMSE ratio to the reference per joint on this recording: ' + '; '.join(
        f'{n} ' + ', '.join(f'{t} {v:.2f}' for t, v in zip(
            [t for t, m in zip(TORQUES, moving, strict=True) if m],
            ratios(sc[n], sc['ref'], moving), strict=True))
        for n in results) + '.', '']
    return lines


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--quick', action='store_true', help='3 configurations, 1 seed, 20 s')
    ap.add_argument('--compare', action='store_true', help='alternative rules and variants')
    ap.add_argument('--cost', action='store_true', help='processing cost instead')
    ap.add_argument('--only', nargs='*', default=None, help='configuration names')
    args = ap.parse_args(argv)
    if args.cost:
        cost(args.quick)
        return
    t0 = time.perf_counter()
    duration = 20.0 if args.quick else DURATION_S
    ests = estimators(args.compare)
    configs = [c for c in (*TUNING, *HELD_OUT)
               if (args.only is None or c.name in args.only)
               and (not args.quick or c.name in QUICK)]
    sets: dict[str, list] = {'tuning': [], 'held-out seeds': [], 'held-out configurations': []}
    extras = {}
    for cfg in configs:
        tuned = cfg in TUNING
        seeds = [TUNING_SEED] if tuned else []
        seeds += [] if args.quick and tuned else list(HELD_OUT_SEEDS)
        if args.compare and not tuned:
            continue
        for seed in seeds:
            scores, extra = run_case(cfg, seed, ests, duration, args.compare)
            key = ('tuning' if seed == TUNING_SEED else
                   'held-out seeds' if tuned else 'held-out configurations')
            sets[key].append((f'{cfg.name}: {cfg.label()}', scores, extra['moving']))
            extras[cfg.name, seed] = extra
            cpu = ', '.join(f'{k} {v:.1f}' for k, v in extra['cpu_s'].items())
            progress(f'{cfg.name} seed {seed} ({cfg.label()}): CPU s {cpu}', t0)

    out = ['## Estimation accuracy', '',
           f'Command: `nice -n 10 .venv/bin/python -m bench.bench_estimation'
           f'{" --quick" if args.quick else ""}{" --compare" if args.compare else ""}`  ',
           f'Machine: {machine()}; {load()} at the end  ',
           f'Run time {time.perf_counter() - t0:.0f} s; recordings of {duration:g} s.', '']
    for key, rows in sets.items():
        if not rows:
            continue
        out += [f'### {key.capitalize()}', '',
                'Worst joint (in brackets) of the torque RMSE ratio per configuration.', '',
                *suite_table(rows, MAIN), '']
        out += ['<details><summary>Per joint: adaptive online / ref</summary>', '',
                *joint_table(rows, 'adaptive online'), '', '</details>', '',
                '<details><summary>Per joint: adaptive offline / ref</summary>', '',
                *joint_table(rows, 'adaptive offline'), '', '</details>', '']
        if args.compare:
            names = [n for n in ests if n not in MAIN] + ['best lagged LP']
            out += ['Alternatives (worst joint per configuration, over the configurations):',
                    '', *compare_table(rows, [*MAIN, *names]), '',
                    'Hindsight-best lagged window (s) per configuration: ' + ', '.join(
                        f'{k[0]} {e["lagged window"]:g}' for k, e in extras.items()), '']
    if not args.compare:
        out += scenario_a(ests)
    for (name, seed), extra in extras.items():
        if name in ('T1',) or args.quick:
            out += [f'Windows (s, median over the last 5 s) and hindsight cutoffs (Hz), '
                    f'{name} seed {seed}:', '',
                    '| channel | ' + ' | '.join(CHANNELS) + ' |', '|---' * 12 + '|']
            for key in [k for k in extra if k.startswith('windows ')]:
                out.append(f'| {key[8:]} | ' + ' | '.join(
                    f'{extra[key].get(c, float("nan")):.3f}' for c in CHANNELS) + ' |')
            out.append('| best BW cutoff (Hz) | ' + ' | '.join(
                f'{extra["cutoffs"][c]:g}' for c in CHANNELS) + ' |')
            out.append(f'| best common BW cutoff (Hz) | {extra["cutoffs"]["common"]:g} |'
                       + ' |' * 10)
            out.append('')
    progress('done', t0)
    print('\n'.join(out))


if __name__ == '__main__':
    main()
