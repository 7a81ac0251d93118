"""The report's figure catalogue: stroke profiles per bag, the paper's Figures 4-13, strokes.

:func:`bag_profile` resamples a bag's signals stroke by stroke onto the paper's cycle axis
(drive 0-40 %, :func:`ergorow_ros.analytics.phase_profile`) and keeps each stroke's force
curve; :func:`paper_figures` lists the paper's figures, :func:`stroke_figures` the force
curves per bag, the per-stroke trends and, for several bags, their comparison, each with a
factory that draws it (:mod:`ergorow_ros.report.figures`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ergorow_ros.analytics import PhaseProfile, StrokeSummary, phase_profile
from ergorow_ros.model import TORQUE_NAMES, hand_position
from ergorow_ros.model.params import SegmentParams
from ergorow_ros.model.reconstruction import anatomical_angles
from ergorow_ros.report.figures import (
    COLORS,
    LINESTYLES,
    BarPanel,
    Curve,
    Panel,
    XYCurve,
    XYPanel,
    bar_figure,
    phase_figure,
    xy_figure,
)
from ergorow_ros.stream.results import Results
from ergorow_ros.stream.stroke_tracker import load_channels, stroke_summaries
from ergorow_ros.synth import SCENARIO_HEIGHTS
from ergorow_ros.topics import ANATOMICAL_NAMES

SYMBOLS = {name: f'T{k}' for k, name in enumerate(TORQUE_NAMES, start=1)}
"""The paper's symbol of each torque channel: ``ankle_x`` is T1, ..., ``elbow_z`` T8."""
NE_KEYS = ('ne_ankle_x', 'ne_knee_x', 'ne_hip_x', 'ne_lumbar_x', 'ne_shoulder_x',
           'ne_elbow_x')
"""Newton-Euler x-moments of the figures (shoulder and elbow: both arms summed)."""
PAPER_FOR_NE = ('ankle_x', 'knee_x', 'lumbosacral_x', 'thoracolumbar_x', 'shoulder_x',
                'elbow_x')
"""Paper torques (T1-T5, T7) of the joints of :data:`NE_KEYS`, in the same order."""
JOINT_TITLES = ('ankle', 'knee', 'hip = lumbo-sacral', 'lumbar = thoraco-lumbar',
                'shoulder (both arms)', 'elbow (both arms)')
TORQUE_LABELS = {name: f'{SYMBOLS[name]} {text}' for name, text in zip(TORQUE_NAMES, (
    'ankle', 'knee', 'lower torso', 'lumbar', 'shoulder', 'shoulder z', 'elbow', 'elbow z'),
    strict=True)}
HEIGHT_MATCH_M = 0.02
"""A bag whose mean handle height is this close to a scenario's h is labelled as it."""
PAPER_T6_BOUND_NM = 0.013
PAPER_T8_BOUND_NM = 0.1
"""Scales of the paper's Fig. 10: (a) T6 < 0.013 N m, (b) T8 < 0.1 N m."""


def stroke_signals(results: Results, params: SegmentParams) -> tuple[tuple[str, ...],
                                                                     np.ndarray]:
    """Per-sample signals of the figures: names and an (N, K) array (deg, m, N, N m).

    Anatomical angles of Fig. 4-5 and q5..q8 in degrees, the hand position y7, z7 (m) from
    the forward kinematics of the filtered q, the forces, and the load channels of the
    stroke summaries (:func:`~ergorow_ros.stream.stroke_tracker.load_channels`: T1..T8 as
    ``ankle_x`` .. ``elbow_z`` and, when the results hold them, the Newton-Euler x-moments,
    shoulder and elbow also summed over the two arms so that they compare with T5 and T7).
    """
    ang = anatomical_angles(results.q, params)
    columns = [np.degrees(ang[k]) for k in ANATOMICAL_NAMES]
    hand = hand_position(results.q, params)
    columns += [hand[:, 1], hand[:, 2]]
    columns += list(np.degrees(results.q[:, 4:8]).T)
    columns += [results.seat_fz, results.handle_fy, results.handle_fz]
    loads = load_channels(results)
    columns += list(loads.values.T)
    names = [*ANATOMICAL_NAMES, 'y7', 'z7', 'q5', 'q6', 'q7', 'q8', 'F_seat', 'F7y', 'F7z',
             *loads.names]
    return tuple(names), np.stack(columns, axis=1)


@dataclass(frozen=True)
class BagProfile:
    """One bag's signals averaged over its complete strokes.

    Attributes
    ----------
    label : legend and file-name label.
    path : the bag.
    strokes : per-stroke metrics of the complete strokes.
    names : signal names, one per column of ``profile``.
    profile : phase profile of the (N, K) signals of :func:`stroke_signals`.
    force_curves : per stroke, the handle travel from the catch (m) and the pull -F7y (N)
        at the samples of the drive.

    """

    label: str
    path: Path
    strokes: tuple[StrokeSummary, ...]
    names: tuple[str, ...]
    profile: PhaseProfile
    force_curves: tuple[tuple[np.ndarray, np.ndarray], ...] = ()

    def mean(self, name: str) -> np.ndarray:
        """Mean curve of signal ``name`` over the strokes."""
        return self.profile.mean[:, self.names.index(name)]

    def std(self, name: str) -> np.ndarray:
        """Standard deviation of signal ``name`` over the strokes."""
        return self.profile.std[:, self.names.index(name)]

    @property
    def legend(self) -> str:
        """Legend text: the label and the number of strokes averaged."""
        return f'{self.label} (n={len(self.strokes)})'


def bag_profile(label: str, path: Path, results: Results, strokes: Sequence[StrokeSummary],
                params: SegmentParams) -> BagProfile:
    """Average :func:`stroke_signals` over ``strokes`` (catch, finish, next catch stamps).

    The per-stroke metrics are those of the node and the processor
    (:func:`~ergorow_ros.stream.stroke_tracker.stroke_summaries`), on the same stroke
    limits over the whole recording.
    """
    names, values = stroke_signals(results, params)
    y7 = values[:, names.index('y7')]
    curves = []
    for s in strokes:
        drive = (results.stamp_ns >= s.catch_ns) & (results.stamp_ns <= s.finish_ns)
        curves.append((y7[drive][0] - y7[drive], -np.asarray(results.handle_fy)[drive]))
    return BagProfile(label, Path(path), tuple(stroke_summaries(results, strokes, params)),
                      names, phase_profile(results.stamp_ns, values, strokes), tuple(curves))


@dataclass(frozen=True)
class FigureEntry:
    """A written figure: file name, the paper figure it follows, caption and a plain note.

    ``section`` groups the index: ``paper`` (Figures 4-13 and Newton-Euler), ``strokes``
    (force curves and trends), ``comparison`` (several bags side by side).
    """

    file: str
    paper: str
    caption: str
    note: str
    section: str = 'paper'


def _per_bag(bags: Sequence[BagProfile], name: str) -> tuple[Curve, ...]:
    return tuple(Curve(b.legend, b.mean(name), b.std(name), COLORS[i % len(COLORS)])
                 for i, b in enumerate(bags))


def _per_channel(bags: Sequence[BagProfile], names: Sequence[str],
                 labels: Sequence[str]) -> tuple[Curve, ...]:
    several = len(bags) > 1
    return tuple(
        Curve(f'{label} - {b.label}' if several else label, b.mean(n), b.std(n),
              COLORS[k % len(COLORS)], LINESTYLES[i % len(LINESTYLES)])
        for i, b in enumerate(bags) for k, (n, label) in enumerate(zip(names, labels,
                                                                        strict=True)))


def _title(text: str, bags: Sequence[BagProfile]) -> str:
    return (f'{text}\nmean ± 1 SD over complete strokes: '
            f'{", ".join(b.legend for b in bags)}')


def _torque_figure(h: float) -> str:
    """The paper's torque figure for a handle height ``h`` (m): 11 for A, 12 for B."""
    for figure, cycle in (('Fig. 11', 'A'), ('Fig. 12', 'B')):
        if abs(h - SCENARIO_HEIGHTS[cycle]) <= HEIGHT_MATCH_M:
            return f'{figure} ({cycle}-cycle, h = {SCENARIO_HEIGHTS[cycle]:.2f} m)'
    return f'Figs. 11-12 (h = {h:.2f} m)'


def paper_figures(bags: Sequence[BagProfile]) -> list[tuple[FigureEntry, Callable]]:
    """The figures of the report: entries and zero-argument figure factories."""
    phase = bags[0].profile.phase_pct
    out: list[tuple[FigureEntry, Callable]] = []

    def add(file: str, paper: str, caption: str, note: str, panels: Sequence[Panel],
            title: str, ncols: int | None = None, subset: Sequence[BagProfile] = bags) -> None:
        out.append((FigureEntry(file, paper, caption, note),
                    lambda: phase_figure(phase, panels, _title(title, subset), ncols)))

    add('fig04_angles.png', 'Fig. 4',
        'Lower-limb and trunk angles: (a) ankle and knee, (b) lumbo-sacral and thoraco-lumbar.',
        'The legs open from the catch to about 30 % while the trunk swings back; both return '
        'during the recovery.',
        [Panel('(a) lower limbs', 'angle (deg)',
               _per_channel(bags, ('ankle', 'knee'), ('θ ankle', 'θ knee'))),
         Panel('(b) trunk', 'angle (deg)',
               _per_channel(bags, ('lumbosacral', 'thoracolumbar'),
                            ('θ lumbo-sacral', 'θ thoraco-lumbar')))],
        'Fig. 4 - joint angles')
    add('fig05_elbow.png', 'Fig. 5', 'Elbow angle (180 deg = straight arm).',
        'The arms stay straight over the first half of the drive, bend until the finish and '
        'straighten early in the recovery. Near 180 deg the angle is very sensitive to '
        'millimetres of noise in the shoulder-hand distance, hence the dip below 180.',
        [Panel('elbow angle', 'θ elbow (deg)', _per_bag(bags, 'elbow'))],
        'Fig. 5 - elbow angle')
    add('fig06_handle_y7.png', 'Fig. 6',
        'Antero-posterior handle displacement y7 (positive ahead of the stretcher).',
        'The handle is furthest forward at the catch (y7(0) is 0.20 m for h = 0.17 m and '
        '0.33 m for h = 0.30 m in the paper) and nearest the body at the finish.',
        [Panel('handle displacement', 'y7 (m)', _per_bag(bags, 'y7'))],
        'Fig. 6 - handle displacement y7')
    add('fig07_arm_coordinates.png', 'Fig. 7',
        'Spherical coordinates of the arms: q5, q6 (upper arm) and q7, q8 (forearm).',
        'Polar angles are measured from the downward vertical; the azimuths q6, q8 are zero '
        'while the arms stay in the sagittal plane (planar arms: zero throughout).',
        [Panel(f'({"abcd"[i]}) {n}', f'{n} (deg)', _per_bag(bags, n))
         for i, n in enumerate(('q5', 'q6', 'q7', 'q8'))],
        'Fig. 7 - arm coordinates', ncols=2)
    add('fig08_seat_force.png', 'Fig. 8', 'Vertical seat force F_seat on the rower.',
        'A bell that peaks when legs and trunk are extended, around the finish.',
        [Panel('seat force', 'F_seat (N)', _per_bag(bags, 'F_seat'))],
        'Fig. 8 - seat force')
    add('fig09_handle_forces.png', 'Fig. 9',
        'Handle forces: (a) antero-posterior F7y, (b) vertical F7z.',
        'Negative values mean the rower pulls towards the body (F7y) or downwards (F7z); the '
        'pull peaks in the first half of the drive, the recovery keeps the recoil tension.',
        [Panel('(a) antero-posterior', 'F7y (N)', _per_bag(bags, 'F7y')),
         Panel('(b) vertical', 'F7z (N)', _per_bag(bags, 'F7z'))],
        'Fig. 9 - handle forces', ncols=2)
    add('fig10_t6_t8.png', 'Fig. 10',
        'Out-of-plane torques: (a) T6 shoulder (z), (b) T8 elbow (z), with the paper\'s '
        'scales (|T6| < 0.013 N m, |T8| < 0.1 N m) as dotted lines.',
        'Both are zero when the arms move in the sagittal plane; a flare of the elbows makes '
        'them non-zero (see docs/report.md for how large).',
        [Panel('(a) shoulder, z', 'T6 (N m)', _per_bag(bags, 'shoulder_z'),
               ((PAPER_T6_BOUND_NM, 'paper scale ±0.013'), (-PAPER_T6_BOUND_NM, '_nolegend_'))),
         Panel('(b) elbow, z', 'T8 (N m)', _per_bag(bags, 'elbow_z'),
               ((PAPER_T8_BOUND_NM, 'paper scale ±0.1'), (-PAPER_T8_BOUND_NM, '_nolegend_')))],
        'Fig. 10 - T6 and T8', ncols=2)
    for b in bags:
        paper = _torque_figure(float(np.mean(b.mean('z7'))))
        add(f'fig11_12_torques_{b.label}.png', paper,
            f'Paper torques of {b.label}: (a) T1-T3 (ankle, knee, lower torso), '
            '(b) T4, T5, T7 (lumbar, shoulder, elbow), x components.',
            'T4, T5 and T7 peak with the handle force at about h |F7y| (the handle height '
            'times the pull): the paper adds the handle force\'s moment about the ankle into '
            'all of them. T3 also carries the seat force\'s moment about the ankle.',
            [Panel(title, 'torque (N m)',
                   _per_channel([b], keys, [TORQUE_LABELS[k] for k in keys]))
             for title, keys in (('(a) lower extremity', PAPER_FOR_NE[:3]),
                                 ('(b) upper body', PAPER_FOR_NE[3:]))],
            f'{paper} - paper torques, {b.label}', ncols=2, subset=[b])
    add('fig13_torques_overlay.png', 'Fig. 13',
        'The six x torques T1-T5, T7, one panel per joint, the bags overlaid.',
        'The paper shows each cycle\'s six torques together; overlaying the cycles joint by '
        'joint shows where a higher handle (B) raises the loads: mostly T4, T5, T7 at the '
        'force peak.',
        [Panel(TORQUE_LABELS[k], f'{SYMBOLS[k]} (N m)', _per_bag(bags, k)) for k in PAPER_FOR_NE],
        'Fig. 13 - paper torques T1-T5, T7', ncols=3)
    for b in bags:
        if NE_KEYS[0] not in b.names:
            continue
        add(f'ne_vs_paper_{b.label}.png', 'beyond the paper (Newton-Euler)',
            f'{b.label}: Newton-Euler net joint moments (x components, shoulder and elbow '
            'summed over both arms) beside the paper torques of the same joints.',
            'The paper\'s T are generalised forces in which the handle force acts about the '
            'ankle; the Newton-Euler moments apply its reaction where it acts, on the hands. '
            'They differ most at the hip, lumbar spine, shoulder and elbow '
            '(docs/paper_vs_newton_euler.md).',
            [Panel(title, 'moment (N m)',
                   (Curve(f'paper {SYMBOLS[t]}', b.mean(t), b.std(t), COLORS[0]),
                    Curve('Newton-Euler M_x', b.mean(n), b.std(n), COLORS[1], '--')))
             for title, t, n in zip(JOINT_TITLES, PAPER_FOR_NE, NE_KEYS, strict=True)],
            f'Paper torques vs Newton-Euler moments, {b.label}', ncols=3, subset=[b])
    return out


LUMBAR_KEYS = ('ne_lumbar_x', 'thoracolumbar_x')
"""The lumbar moment of the trends: the Newton-Euler x-moment, else the paper's T4."""
TREND_METRICS = (
    ('peak_force_n', 'peak handle force', 'N'), ('work_j', 'drive work', 'J'),
    ('lumbar', 'peak |lumbar moment|', 'N m'), ('rate_spm', 'stroke rate', 'spm'),
    ('drive_length_m', 'drive length', 'm'), ('stroke_power_w', 'stroke power', 'W'),
)
"""Per-stroke metrics of the trend and comparison figures: key, title, unit."""


def stroke_metric(s: StrokeSummary, key: str) -> float:
    """A metric of :data:`TREND_METRICS` of one stroke (``lumbar``: peak magnitude, N m).

    The lumbar moment swings both ways in a stroke, so its signed peak can flip sign from
    one stroke to the next; the magnitude is the load.
    """
    if key == 'lumbar':
        return next((abs(s.peak_loads[k]) for k in LUMBAR_KEYS if k in s.peak_loads),
                    float('nan'))
    return float(getattr(s, key))


def _lumbar_title(bags: Sequence[BagProfile]) -> str:
    kind = ('Newton-Euler M_x' if all(LUMBAR_KEYS[0] in b.strokes[0].peak_loads for b in bags)
            else 'paper T4 where Newton-Euler is missing')
    return f'peak |lumbar moment| ({kind})'


def mean_force_curve(b: BagProfile) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The mean force curve over the drive: travel (m), pull and its SD over strokes (N).

    Strokes are averaged phase by phase over the drive (0-40 % of the cycle), so travel and
    pull at each point are the means at the same phase of every stroke.
    """
    drive = b.profile.phase_pct <= 100.0 * b.profile.drive_share + 1e-9
    y7 = b.mean('y7')[drive]
    return y7[0] - y7, -b.mean('F7y')[drive], b.std('F7y')[drive]


def stroke_figures(bags: Sequence[BagProfile]) -> list[tuple[FigureEntry, Callable]]:
    """Force curves per bag, per-stroke trends, and for several bags their comparison."""
    out: list[tuple[FigureEntry, Callable]] = []
    travel, force = 'handle travel from the catch (m)', 'handle force -F7y (N)'
    for b in bags:
        n = len(b.force_curves)
        shades = [_shade(k, n) for k in range(n)]
        curves = tuple(XYCurve(f'stroke {s.index}' if n <= 8 else
                               ('_nolegend_' if 0 < k < n - 1 else f'stroke {s.index}'),
                               x, y, shades[k], linewidth=1.0, alpha=0.8)
                       for k, (s, (x, y)) in enumerate(zip(b.strokes, b.force_curves,
                                                           strict=True)))
        mx, my, sd = mean_force_curve(b)
        curves += (XYCurve(f'mean of {n} strokes (± 1 SD)', mx, my, 'black', '--',
                           linewidth=2.0, band=sd),)
        out.append((FigureEntry(
            f'force_curve_{b.label}.png', 'force curve (PM5 style)',
            f'{b.label}: handle force against handle travel over the drive, stroke by stroke '
            '(light to dark: first to last), and the mean of the strokes.',
            'A full, smooth, early-peaking curve means a well connected drive; humps or a '
            'late peak show where legs, trunk and arms hand over. The area under a curve is '
            'the drive work.', 'strokes'),
            lambda curves=curves, b=b: xy_figure(
                [XYPanel(f'{b.legend}: force curves', travel, force, curves)],
                f'Force curve, {b.label}: handle force vs handle travel, stroke by stroke',
                panel_size_in=(7.0, 4.4))))
    lumbar_title = _lumbar_title(bags)
    panels = []
    for key, title, unit in TREND_METRICS:
        title = lumbar_title if key == 'lumbar' else title
        curves = tuple(XYCurve(b.label, np.array([s.index for s in b.strokes]),
                               np.array([stroke_metric(s, key) for s in b.strokes]),
                               COLORS[i % len(COLORS)], marker='o')
                       for i, b in enumerate(bags))
        panels.append(XYPanel(title, 'stroke', f'{title.split(" (")[0]} ({unit})', curves,
                              integer_x=True, min_rel_span=0.1))
    out.append((FigureEntry(
        'stroke_trends.png', 'per-stroke trends',
        'Per stroke: peak handle force, drive work, peak lumbar moment, rate, drive length '
        'and power, one line per bag.',
        'Drifts over a session (force or work falling, lumbar load rising, the drive '
        'shortening) show fatigue or a change of technique; the y axes fit the data.',
        'strokes'),
        lambda: xy_figure(panels, 'Per-stroke trends: ' + ', '.join(b.legend for b in bags),
                          ncols=3, panel_size_in=(5.0, 3.2))))
    if len(bags) < 2:
        return out
    means = tuple(XYCurve(b.legend, *mean_force_curve(b)[:2], COLORS[i % len(COLORS)],
                          linewidth=2.0, band=mean_force_curve(b)[2])
                  for i, b in enumerate(bags))
    out.append((FigureEntry(
        'compare_force_curves.png', 'comparison',
        'Mean force curves of the bags overlaid (± 1 SD over strokes).',
        'Longer curves are longer drives; a higher or earlier peak is a harder or '
        'quicker-starting pull.', 'comparison'),
        lambda: xy_figure([XYPanel('mean force curves', travel, force, means)],
                          'Comparison: mean force curve per bag', panel_size_in=(7.0, 4.4))))
    labels = tuple(b.label for b in bags)
    bars = []
    for key, title, unit in TREND_METRICS:
        title = lumbar_title.split(' (')[0] if key == 'lumbar' else title
        values = [np.array([stroke_metric(s, key) for s in b.strokes]) for b in bags]
        bars.append(BarPanel(title, f'{title} ({unit})', labels,
                             np.array([np.mean(v) for v in values]),
                             np.array([np.std(v) for v in values])))
    for t in PAPER_FOR_NE[3:4]:
        values = [np.array([abs(s.peak_loads[t]) for s in b.strokes]) for b in bags]
        bars.append(BarPanel(f'peak |{SYMBOLS[t]}| (paper)', f'|{SYMBOLS[t]}| (N m)', labels,
                             np.array([np.mean(v) for v in values]),
                             np.array([np.std(v) for v in values])))
    out.append((FigureEntry(
        'compare_metrics.png', 'comparison',
        'Per-stroke metrics of every bag: mean over the complete strokes, error bar ± 1 SD.',
        'Subjects or sessions side by side: rate, drive length, pull, work, power and the '
        'lumbar load (Newton-Euler, and the paper\'s T4).', 'comparison'),
        lambda: bar_figure(bars, 'Comparison: ' + ', '.join(b.legend for b in bags),
                           ncols=4)))
    return out


def _shade(k: int, n: int) -> tuple[float, float, float]:
    """Light to dark blue for strokes 0..n-1."""
    f = 0.25 + 0.75 * (k / max(1, n - 1))
    return (0.85 - 0.75 * f, 0.9 - 0.55 * f, 1.0 - 0.25 * f)
