"""Results to OpenSim's inputs: model, coordinates, external loads, inverse-dynamics setup.

``ergorow export-opensim BAG -o DIR`` writes into DIR:

* ``rower.osim``: the model of :mod:`~ergorow_ros.lab.opensim_model` for the segment table
  in use;
* ``coordinates.mot``: the coordinates (degrees, OpenSim's convention for .mot), time in s
  from the first exported sample, at :data:`UPSAMPLE` times the kinematic rate: between the
  samples, the quintic through the pipeline's q, qd and qdd of both ends
  (:func:`quintic_hermite`). OpenSim's tool differentiates the coordinates itself (a
  quintic spline); through the samples alone it would differentiate the smoothed q twice,
  which is not the estimator's qdd (on the synthetic scenario the two give ankle moments up
  to 8 % of the peak apart), whereas through this curve it recovers the pipeline's qd and
  qdd. ``--upsample 1`` writes the samples alone;
* ``external_loads.mot`` and ``external_loads.xml``: the handle's reaction on each hand,
  -(0, F7y, F7z) / 2 (DESIGN.md section 1), at the hand point of each forearm-hand body, and
  the seat force (0, 0, F_seat) on the pelvis at the hip (the pelvis origin); forces in
  ground, points in the body they act on (so they stay at the model's hand and hip);
* ``setup_inverse_dynamics.xml``: OpenSim's InverseDynamicsTool on those files, writing
  ``inverse_dynamics.sto`` into DIR, by default without a further low-pass filter (the
  coordinates are already the pipeline's filtered ones; ``lowpass_hz`` sets one);
* ``ergorow_moments.sto``: our Newton-Euler flexion (x) moments under the column names of
  the tool's output (``<coordinate>_moment``), to compare with it directly.

All files are plain text; OpenSim is not needed to write them. Only gap-free runs can be
differentiated by the tool, so one run is exported (the longest by default).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
import xml.etree.ElementTree as ET

import numpy as np

from ergorow_ros.errors import ParameterError
from ergorow_ros.lab.opensim_model import (
    COORDINATE_MAP,
    COORDINATES,
    HAND_BODIES,
    OS_FROM_ERGOMETER,
    VERSION,
    hand_point,
    model_xml,
)
from ergorow_ros.model.newton_euler import hand_reaction
from ergorow_ros.model.params import SegmentParams
from ergorow_ros.stream.results import Results

PLANAR_TOLERANCE_RAD = 1e-6
"""Largest |q6|, |q8| accepted: far below any real arm flare, far above rounding."""

UPSAMPLE = 10
"""Default rate factor of ``coordinates.mot`` over the kinematic samples."""

GAP_FACTOR = 3.0
"""An interval longer than this many median intervals splits the results into runs (the
pipeline's gap rule)."""

FILES = {'model': 'rower.osim', 'coordinates': 'coordinates.mot',
         'loads': 'external_loads.mot', 'loads_xml': 'external_loads.xml',
         'setup': 'setup_inverse_dynamics.xml', 'moments': 'ergorow_moments.sto'}
ID_OUTPUT = 'inverse_dynamics.sto'

LOADS = (('hand_r', HAND_BODIES[0]), ('hand_l', HAND_BODIES[1]), ('seat', 'pelvis'))
"""External forces: (name, body it acts on)."""


def write_storage(path: Path, name: str, labels: Sequence[str], data: np.ndarray,
                  in_degrees: bool) -> None:
    """An OpenSim storage file (.mot/.sto): header, tab-separated columns, time first."""
    data = np.asarray(data, dtype=float)
    lines = [name, 'version=1', f'nRows={data.shape[0]}', f'nColumns={data.shape[1]}',
             f'inDegrees={"yes" if in_degrees else "no"}', 'endheader', '\t'.join(labels)]
    lines += ['\t'.join(f'{v:.15g}' for v in row) for row in data]
    path.write_text('\n'.join(lines) + '\n', encoding='utf-8')


def read_storage(path: str | Path) -> tuple[list[str], np.ndarray]:
    """Labels and data of a storage file written by OpenSim or :func:`write_storage`."""
    lines = Path(path).read_text(encoding='utf-8').splitlines()
    start = next(i for i, line in enumerate(lines) if line.strip() == 'endheader') + 1
    labels = lines[start].split('\t')
    rows = [[float(v) for v in line.split()] for line in lines[start + 1:] if line.strip()]
    return [s.strip() for s in labels], np.array(rows, dtype=float)


def quintic_hermite(t: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                    factor: int) -> tuple[np.ndarray, np.ndarray]:
    r"""Resample (q, qd, qdd) at ``factor`` times the rate, by quintic Hermite interpolation.

    Between samples i and i + 1 (h = t_{i+1} - t_i, s = (t - t_i) / h) the curve is the one
    quintic with the values, rates and accelerations of both ends:

    .. math::

        q(s) = H_0 q_i + H_1 h \dot q_i + H_2 h^2 \ddot q_i + H_3 h^2 \ddot q_{i+1}
               + H_4 h \dot q_{i+1} + H_5 q_{i+1},

    H0 = 1 - 10 s^3 + 15 s^4 - 6 s^5, H1 = s - 6 s^3 + 8 s^4 - 3 s^5,
    H2 = (s^2 - 3 s^3 + 3 s^4 - s^5) / 2, H3 = (s^3 - 2 s^4 + s^5) / 2,
    H4 = -4 s^3 + 7 s^4 - 3 s^5, H5 = 10 s^3 - 15 s^4 + 6 s^5.

    Returns the times (n - 1) factor + 1 and the values; every ``factor``-th row is a sample.

    >>> t = np.array([0.0, 1.0]); x = np.array([[0.0], [1.0]])
    >>> tt, qq = quintic_hermite(t, x ** 2, 2 * x, np.full((2, 1), 2.0), 4)
    >>> bool(np.allclose(qq[:, 0], tt ** 2))
    True
    """
    if factor == 1:
        return t, q
    s = np.arange(factor) / factor
    s2, s3, s4, s5 = s**2, s**3, s**4, s**5
    H = np.stack([1 - 10 * s3 + 15 * s4 - 6 * s5, s - 6 * s3 + 8 * s4 - 3 * s5,
                  (s2 - 3 * s3 + 3 * s4 - s5) / 2, (s3 - 2 * s4 + s5) / 2,
                  -4 * s3 + 7 * s4 - 3 * s5, 10 * s3 - 15 * s4 + 6 * s5])   # (6, factor)
    h = np.diff(t)[:, None, None]
    ends = np.stack([q[:-1], h[..., 0] * qd[:-1], h[..., 0] ** 2 * qdd[:-1],
                     h[..., 0] ** 2 * qdd[1:], h[..., 0] * qd[1:], q[1:]])     # (6, n-1, c)
    values = np.einsum('kf,kic->ifc', H, ends).reshape(-1, q.shape[1])
    times = (t[:-1, None] + h[..., 0] * s).reshape(-1)
    return np.append(times, t[-1]), np.vstack([values, q[-1:]])


def gap_free_runs(stamp_ns: np.ndarray, usable: np.ndarray) -> list[np.ndarray]:
    """Index arrays of the runs of usable rows without a gap (:data:`GAP_FACTOR`)."""
    idx = np.flatnonzero(usable)
    if len(idx) < 2:
        return [idx] if len(idx) else []
    dt = np.diff(stamp_ns[idx])
    breaks = (dt > GAP_FACTOR * np.median(dt)) | (np.diff(idx) > 1)
    return np.split(idx, np.flatnonzero(breaks) + 1)


@dataclass(frozen=True)
class OpenSimExport:
    """What :func:`export_opensim` wrote."""

    directory: Path
    files: dict[str, Path]
    t0_ns: int
    """Stamp of time 0 in the files."""
    rows: np.ndarray
    """Indices of the exported rows in the results."""
    runs: list[tuple[float, float]] = field(default_factory=list)
    """(start, end) in s (file time) of every gap-free run; one was exported."""


def _loads_xml(path: Path, p: SegmentParams) -> None:
    doc = ET.Element('OpenSimDocument', Version=VERSION)
    loads = ET.SubElement(doc, 'ExternalLoads', name='externalloads')
    objects = ET.SubElement(loads, 'objects')
    for name, body in LOADS:
        force = ET.SubElement(objects, 'ExternalForce', name=name)
        for tag, text in (('applied_to_body', body), ('force_expressed_in_body', 'ground'),
                          ('point_expressed_in_body', body),
                          ('force_identifier', f'{name}_force_v'),
                          ('point_identifier', f'{name}_force_p'),
                          ('data_source_name', FILES['loads'])):
            ET.SubElement(force, tag).text = text
    ET.SubElement(loads, 'datafile').text = FILES['loads']
    tree = ET.ElementTree(doc)
    ET.indent(tree, space='\t')
    tree.write(path, encoding='UTF-8', xml_declaration=True)


def _setup_xml(path: Path, t_start: float, t_end: float, lowpass_hz: float) -> None:
    doc = ET.Element('OpenSimDocument', Version=VERSION)
    tool = ET.SubElement(doc, 'InverseDynamicsTool', name='ergorow')
    for tag, text in (('results_directory', '.'), ('model_file', FILES['model']),
                      ('time_range', f'{t_start!r} {t_end!r}'), ('forces_to_exclude', 'Muscles'),
                      ('external_loads_file', FILES['loads_xml']),
                      ('coordinates_file', FILES['coordinates']),
                      ('lowpass_cutoff_frequency_for_coordinates', repr(float(lowpass_hz))),
                      ('output_gen_force_file', ID_OUTPUT)):
        ET.SubElement(tool, tag).text = text
    tree = ET.ElementTree(doc)
    ET.indent(tree, space='\t')
    tree.write(path, encoding='UTF-8', xml_declaration=True)


def load_columns(p: SegmentParams, handle_fy: np.ndarray, handle_fz: np.ndarray,
                 seat_fz: np.ndarray) -> tuple[list[str], np.ndarray]:
    """Column labels and (N, 18) values of the external loads in OpenSim's ground frame."""
    hand = hand_reaction(handle_fy, handle_fz) @ OS_FROM_ERGOMETER.T
    zero = np.zeros_like(seat_fz)
    seat = np.stack([zero, zero, seat_fz], axis=-1) @ OS_FROM_ERGOMETER.T
    points = {'hand_r': hand_point(p), 'hand_l': hand_point(p), 'seat': (0.0, 0.0, 0.0)}
    labels, columns = [], []
    for (name, _), force in zip(LOADS, (hand, hand, seat), strict=True):
        labels += [f'{name}_force_v{a}' for a in 'xyz'] + [f'{name}_force_p{a}' for a in 'xyz']
        columns += [force, np.broadcast_to(points[name], force.shape)]
    return labels, np.concatenate(columns, axis=1)


def export_opensim(results: Results, params: SegmentParams, out_dir: str | Path,
                   run: int | None = None, upsample: int = UPSAMPLE,
                   lowpass_hz: float = -1.0) -> OpenSimExport:
    """Write the files of the module docstring for one gap-free run of ``results``.

    Parameters
    ----------
    results : pipeline results with Newton-Euler moments; arms must be planar
        (|q6|, |q8| <= :data:`PLANAR_TOLERANCE_RAD`: the model's arms are pins).
    params : the segment table the results were computed with.
    out_dir : directory to create or fill (existing files of the same names are replaced).
    run : index of the gap-free run to export (in time order), default the longest.
    upsample : rate factor of ``coordinates.mot`` (:func:`quintic_hermite`); 1 writes the
        filtered q at the kinematic stamps only.
    lowpass_hz : the setup's ``lowpass_cutoff_frequency_for_coordinates`` (OpenSim's own
        zero-phase low-pass before it differentiates); negative (default) for none.

    Raises
    ------
    ParameterError
        No usable row, no moments, non-planar arms (naming q6/q8 and the largest value), or
        ``run`` or ``upsample`` out of range.
    """
    if not (np.isfinite(lowpass_hz) and (lowpass_hz < 0 or lowpass_hz > 0.1)):
        raise ParameterError('lowpass_hz', lowpass_hz, 'must be negative (none) or above '
                             '0.1 Hz')
    if not (isinstance(upsample, int) and 1 <= upsample <= 100):
        raise ParameterError('upsample', upsample, 'must be an integer in 1..100')
    if results.moments.shape[1:] != (8, 3):
        raise ParameterError('results.moments', results.moments.shape,
                             'must hold the Newton-Euler moments (N, 8, 3); process without '
                             '--paper-only')
    q = results.q
    usable = (np.isfinite(q).all(1) & np.isfinite(results.qd).all(1)
              & np.isfinite(results.qdd).all(1) & np.isfinite(results.handle_fy)
              & np.isfinite(results.handle_fz) & np.isfinite(results.seat_fz)
              & np.isfinite(results.moments[:, :, 0]).all(1))
    if usable.any():
        flare = np.abs(q[usable][:, [5, 7]]).max(axis=0)
        if flare.max() > PLANAR_TOLERANCE_RAD:
            k = 6 if flare[0] >= flare[1] else 8
            raise ParameterError(f'q{k}', float(flare.max()),
                                 'must stay 0: the OpenSim model has planar arms; process '
                                 'with --representation 2d or without elbow flare')
    runs = gap_free_runs(results.stamp_ns, usable)
    if not runs or max(len(r) for r in runs) < 2:
        raise ParameterError('results', len(results), 'must hold at least 2 consecutive '
                             'samples with finite kinematics, forces and moments')
    choice = int(np.argmax([len(r) for r in runs])) if run is None else run
    if not 0 <= choice < len(runs):
        raise ParameterError('run', run, f'must be in 0..{len(runs) - 1}')
    rows = runs[choice]
    t0 = int(results.stamp_ns[rows[0]])
    time = (results.stamp_ns[rows] - t0) * 1e-9
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = {k: out / v for k, v in FILES.items()}

    model_xml(params, default_q=q[rows[0]]).write(files['model'], encoding='UTF-8',
                                                  xml_declaration=True)
    M = COORDINATE_MAP.T
    dense_t, dense_q = quintic_hermite(time, q[rows] @ M, results.qd[rows] @ M,
                                       results.qdd[rows] @ M, upsample)
    write_storage(files['coordinates'], 'coordinates', ['time', *COORDINATES],
                  np.column_stack([dense_t, np.degrees(dense_q)]), in_degrees=True)
    labels, loads = load_columns(params, results.handle_fy[rows], results.handle_fz[rows],
                                 results.seat_fz[rows])
    write_storage(files['loads'], 'external_loads', ['time', *labels],
                  np.column_stack([time, loads]), in_degrees=False)
    _loads_xml(files['loads_xml'], params)
    _setup_xml(files['setup'], float(time[0]), float(time[-1]), lowpass_hz)
    write_storage(files['moments'], 'ergorow_newton_euler_moments',
                  ['time', *(f'{c}_moment' for c in COORDINATES)],
                  np.column_stack([time, results.moments[rows, :, 0]]), in_degrees=False)
    spans = [(float((results.stamp_ns[r[0]] - t0) * 1e-9),
              float((results.stamp_ns[r[-1]] - t0) * 1e-9)) for r in runs]
    return OpenSimExport(out, files, t0, rows, spans)
