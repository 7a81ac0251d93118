r"""A lab's C3D file (motion capture and analog forces) to an input bag: ``ergorow import-c3d``.

The markers of each segment (:mod:`~ergorow_ros.lab.c3d_mapping`) are turned into the
ergometer frame (``p_erg = s R p_lab``, s the marker unit in m, R from the mapping's axes)
and projected on the sagittal (y, z) plane. A segment's coordinate is the angle of its line
``from -> to`` (v = to - from):

.. math::

    q_k = \operatorname{atan2}(v_z, v_y) \ (k = 1..4), \qquad
    q_5, q_7 = \operatorname{atan2}(v_y, -v_z) \ \text{(polar from the downward vertical)},

plus the segment's ``offset_deg``, unwrapped over time; q6 = q8 = 0 (planar arms: a
sagittal projection has no azimuth). The bag gets ``joint_states`` with the generalised
coordinates ``q1..q8`` at the marker frames, and ``handle/wrench``, ``seat/wrench`` at the
analog samples, frame ``ergometer``, log time = stamp. Absolute angles are what markers
give directly, so no anatomical layout or arm reconstruction is involved; the pipeline's
seat constraint projection (``input.enforce_seat_constraint``) still applies to q1, q2.

Gaps: a marker that is missing in a frame (NaN, as ezc3d reads a negative residual, or
exactly (0, 0, 0), as some systems write dropouts) makes that frame's q NaN. The sample is
still written, so ``ergorow process`` counts it as rejected (``nonfinite``) and a dropout
longer than the gap rule (3 frame periods) resets the estimator; nothing is interpolated.
Non-finite analog samples are left out. Every dropout is listed in the
:class:`ImportSummary`.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
import heapq
from pathlib import Path

import numpy as np

from ergorow_ros.bag import SENSOR_DATA, BagWriter
from ergorow_ros.errors import C3DError
from ergorow_ros.lab.c3d_mapping import (
    SEGMENT_NAMES,
    UNITS,
    C3DMapping,
    SegmentMarkers,
)
from ergorow_ros.model.open_chain import chain_state
from ergorow_ros.model.params import SegmentParams, paper_params
from ergorow_ros.msgs import convert
from ergorow_ros.topics import (
    GENERALIZED_NAMES,
    HANDLE_WRENCH,
    JOINT_STATE_TYPE,
    JOINT_STATES,
    SEAT_WRENCH,
    WRENCH_STAMPED_TYPE,
)

DEFAULT_START_NS = 1_000_000_000
"""Stamp of the C3D's first frame unless given: a C3D has no wall-clock time, and a zero
stamp means 'unset' in ROS (the pipeline rejects it), so the recording starts 1 s after the
epoch."""

SEGMENT_Q = {'shank': 0, 'thigh': 1, 'pelvis': 2, 'trunk': 3, 'upper_arm': 4, 'forearm': 6}
"""Column of q set by each segment (0-based)."""


@dataclass(frozen=True)
class Dropout:
    """Frames in which one marker is missing: count, runs and the longest run."""

    frames: int
    runs: int
    longest_frames: int
    first_s: float
    """C3D time of the first missing frame in s."""


@dataclass(frozen=True)
class C3DData:
    """What a C3D holds for the model, in SI units and the ``ergometer`` frame.

    Attributes
    ----------
    stamp_ns : (N,) stamps of the marker frames.
    q : (N, 8) generalised coordinates in rad, NaN where a marker is missing.
    handle : (N, 3) handle position relative to the ankle point (the shank's ``from``), m.
    lengths : measured sagittal segment lengths (median over frames), m, per segment.
    analog_stamp_ns : (M,) stamps of the kept analog samples.
    handle_fy, handle_fz, seat_fz : (M,) forces in N (the brief's convention).
    point_rate_hz, analog_rate_hz : the C3D's rates.
    units : the marker unit used ('mm', 'cm' or 'm') and where it came from.
    dropouts : marker -> :class:`Dropout`, for the markers with missing frames.
    analog_dropped : analog samples left out for being non-finite.
    notes : things the user should know (assumed zero force, for instance).
    """

    stamp_ns: np.ndarray
    q: np.ndarray
    handle: np.ndarray
    lengths: dict[str, float]
    analog_stamp_ns: np.ndarray
    handle_fy: np.ndarray
    handle_fz: np.ndarray
    seat_fz: np.ndarray
    point_rate_hz: float
    analog_rate_hz: float
    units: str
    dropouts: dict[str, Dropout] = field(default_factory=dict)
    analog_dropped: int = 0
    notes: list[str] = field(default_factory=list)


def _value(params: dict, group: str, name: str) -> object:
    try:
        return params[group][name]['value']
    except KeyError:
        return None


def _find(label: str, labels: list[str], kind: str, where: str, path: Path) -> int:
    """Index of ``label`` among ``labels``; a 'Subject:' prefix may be left out."""
    if label in labels:
        return labels.index(label)
    prefixed = [i for i, name in enumerate(labels) if name.rsplit(':', 1)[-1] == label]
    if len(prefixed) == 1:
        return prefixed[0]
    if len(prefixed) > 1:
        raise C3DError(path, f'{kind} {label!r} ({where}) matches several labels '
                       f'{[labels[i] for i in prefixed]}; name one of them in the mapping')
    raise C3DError(path, f'{kind} {label!r} ({where}) is not in the C3D; its {kind}s are '
                   f'{labels}')


def _units(mapping: C3DMapping, params: dict, path: Path) -> str:
    if mapping.units != 'auto':
        return mapping.units
    value = _value(params, 'POINT', 'UNITS')
    unit = str(value[0]).strip().lower() if value else ''
    if unit not in UNITS:
        raise C3DError(path, f'POINT:UNITS is {value!r}, not one of {list(UNITS)}; set '
                       "'units' in the mapping file")
    return unit


def _dropout(missing: np.ndarray, rate_hz: float, first_frame: int) -> Dropout:
    edges = np.diff(np.concatenate([[0], missing.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return Dropout(int(missing.sum()), len(starts), int((ends - starts).max()),
                   float((first_frame + starts[0]) / rate_hz))


def _point(points: np.ndarray, index: dict[str, int], labels: tuple[str, ...]) -> np.ndarray:
    """(N, 3) mean of the markers ``labels`` (NaN where any is missing)."""
    return np.mean([points[index[m]] for m in labels], axis=0)


def _segment_angle(name: str, seg: SegmentMarkers, pts: np.ndarray,
                   index: dict[str, int]) -> tuple[np.ndarray, np.ndarray]:
    """Angle (N,) of one segment (NaN where a marker is missing) and its sagittal length."""
    v = _point(pts, index, seg.end) - _point(pts, index, seg.start)
    vy, vz = v[:, 1], v[:, 2]
    angle = np.arctan2(vy, -vz) if name in ('upper_arm', 'forearm') else np.arctan2(vz, vy)
    finite = np.isfinite(angle)
    angle[finite] = np.unwrap(angle[finite]) + seg.offset_rad
    return angle, np.hypot(vy, vz)


def read_c3d(path: str | Path, mapping: C3DMapping,
             start_ns: int = DEFAULT_START_NS) -> C3DData:
    """Read ``path`` with ezc3d and apply ``mapping``; see the module docstring.

    Raises
    ------
    C3DError
        If the file cannot be read, a marker or channel of the mapping is not in it (the
        message names it and lists the file's labels), or the units are unknown.
    """
    import ezc3d

    path = Path(path)
    if not path.is_file():
        raise C3DError(path, 'no such file')
    try:
        c3d = ezc3d.c3d(str(path))
    except Exception as err:  # ezc3d raises bare RuntimeError/IOError on bad input
        raise C3DError(path, f'not a readable C3D file ({err})') from None
    params, header = c3d['parameters'], c3d['header']
    labels = [str(s).strip() for s in (_value(params, 'POINT', 'LABELS') or [])]
    index = {}
    for name, seg in mapping.segments.items():
        for end, markers in (('from', seg.start), ('to', seg.end)):
            for m in markers:
                index[m] = _find(m, labels, 'marker', f'segments.{name}.{end}', path)
    for m in mapping.handle:
        index[m] = _find(m, labels, 'marker', 'handle', path)
    rate = float(header['points']['frame_rate'])
    if not rate > 0:
        raise C3DError(path, f'has no marker frame rate (POINT:RATE = {rate})')
    first = int(header['points']['first_frame'])
    unit = _units(mapping, params, path)
    raw = np.asarray(c3d['data']['points'], dtype=float)[:3]          # (3, n_markers, N)
    n = raw.shape[2]
    if n < 2:
        raise C3DError(path, f'has {n} marker frame(s); at least 2 are needed')
    pts = np.einsum('ij,jmn->mni', mapping.rotation, raw) * UNITS[unit]  # (n_markers, N, 3)
    zero = np.all(raw == 0.0, axis=0)
    pts[zero] = np.nan
    dropouts = {}
    for m in mapping.markers:
        missing = ~np.all(np.isfinite(pts[index[m]]), axis=1)
        if missing.any():
            dropouts[m] = _dropout(missing, rate, first)
    q = np.zeros((n, 8))
    lengths = {}
    for name in SEGMENT_NAMES:
        angle, length = _segment_angle(name, mapping.segments[name], pts, index)
        q[:, SEGMENT_Q[name]] = angle
        lengths[name] = float(np.nanmedian(length)) if np.isfinite(length).any() else np.nan
    q[~np.all(np.isfinite(q), axis=1)] = np.nan
    ankle = _point(pts, index, mapping.segments['shank'].start)
    handle = _point(pts, index, mapping.handle) - ankle
    stamp_ns = start_ns + np.round((first + np.arange(n)) / rate * 1e9).astype(np.int64)

    analog_labels = [str(s).strip() for s in (_value(params, 'ANALOG', 'LABELS') or [])]
    channels = {name: _find(ch.channel, analog_labels, 'analog channel', f'forces.{name}', path)
                for name, ch in mapping.forces.items()}
    analog_rate = float(header['analogs']['frame_rate'])
    analogs = np.asarray(c3d['data']['analogs'], dtype=float)[0]
    forces = {name: mapping.forces[name].newtons(analogs[i]) for name, i in channels.items()}
    notes = []
    if 'handle_fz' not in forces:
        forces['handle_fz'] = np.zeros(analogs.shape[1])
        notes.append('no handle_fz channel in the mapping: the vertical handle force is 0 N')
    keep = np.all(np.isfinite(np.stack(list(forces.values()))), axis=0)
    analog_ns = start_ns + np.round((first / rate + np.arange(analogs.shape[1]) / analog_rate)
                                    * 1e9).astype(np.int64)
    return C3DData(stamp_ns=stamp_ns, q=q, handle=handle, lengths=lengths,
                   analog_stamp_ns=analog_ns[keep], handle_fy=forces['handle_fy'][keep],
                   handle_fz=forces['handle_fz'][keep], seat_fz=forces['seat_fz'][keep],
                   point_rate_hz=rate, analog_rate_hz=analog_rate,
                   units=unit if mapping.units != 'auto' else f'{unit} (POINT:UNITS)',
                   dropouts=dropouts, analog_dropped=int((~keep).sum()), notes=notes)


@dataclass(frozen=True)
class ImportSummary:
    """What :func:`import_c3d` wrote, and the checks a lab should look at."""

    bag: Path
    data: C3DData
    params_name: str
    table_lengths: dict[str, float]
    hip_residual_m: float
    """Median |l1 sin q1 - l2 sin q2| with the segment table: how far the measured thigh
    and shank are from the seat constraint (projected away by the pipeline)."""
    reach_residual_m: float
    """Median distance between the model's hand (q and the segment table) and the handle."""
    warnings: list[str]

    def lines(self) -> list[str]:
        """The summary printed by ``ergorow import-c3d``."""
        d = self.data
        usable = int(np.isfinite(d.q).all(axis=1).sum())
        out = [f'wrote {self.bag}',
               f'markers: {len(d.stamp_ns)} frames at {d.point_rate_hz:g} Hz '
               f'({(d.stamp_ns[-1] - d.stamp_ns[0]) * 1e-9:.2f} s), units {d.units}; '
               f'{usable} frames complete',
               f'analog: {len(d.analog_stamp_ns)} samples at {d.analog_rate_hz:g} Hz'
               + (f', {d.analog_dropped} non-finite left out' if d.analog_dropped else '')]
        for m, drop in d.dropouts.items():
            out.append(f'  dropout: marker {m} missing in {drop.frames} frames ({drop.runs} '
                       f'run(s), longest {drop.longest_frames}, first at {drop.first_s:.3f} '
                       's): written as NaN, rejected by the pipeline, never interpolated')
        out.append(f'segment lengths from the markers vs the table ({self.params_name}):')
        out.append('  ' + ', '.join(f'{k} {d.lengths[k]:.3f}/{self.table_lengths[k]:.3f} m'
                                    for k in SEGMENT_NAMES))
        out.append(f'seat constraint residual |l1 sin q1 - l2 sin q2|: median '
                   f'{self.hip_residual_m * 1e3:.1f} mm; model hand to handle marker: median '
                   f'{self.reach_residual_m * 1e3:.1f} mm')
        out += [f'  note: {n}' for n in d.notes]
        out += [f'  warning: {w}' for w in self.warnings]
        return out


def _checks(d: C3DData, p: SegmentParams) -> tuple[dict[str, float], float, float, list[str]]:
    table = dict(zip(SEGMENT_NAMES, (float(v) for v in p.l), strict=True))
    ok = np.isfinite(d.q).all(axis=1)
    warnings = []
    if not ok.any():
        return table, np.nan, np.nan, ['no frame has every marker: nothing to process']
    q = d.q[ok]
    hip = np.abs(p.l[0] * np.sin(q[:, 0]) - p.l[1] * np.sin(q[:, 1]))
    hand = chain_state(q, np.zeros_like(q), np.zeros_like(q), p).points[:, 6]
    reach = np.linalg.norm((hand - d.handle[ok])[:, 1:], axis=1)
    ratio = np.nanmedian([d.lengths[k] / table[k] for k in SEGMENT_NAMES])
    if not 0.5 < ratio < 2.0:
        warnings.append(f'the markers make the segments {ratio:.3g} times the table lengths: '
                        f"check the units ({d.units}) or the 'units' of the mapping")
    if len(d.handle_fy):
        peak = d.handle_fy[np.argmax(np.abs(d.handle_fy))]
        if peak > 0:
            warnings.append(f'the largest handle force is F7y = {peak:+.0f} N (away from the '
                            'flywheel); the rower pulls with F7y < 0: check forces.handle_fy.'
                            'sign')
        if np.median(d.seat_fz) < 0:
            warnings.append(f'the seat force is mostly negative (median '
                            f'{np.median(d.seat_fz):.0f} N); check forces.seat_fz.sign')
    return table, float(np.median(hip)), float(np.median(reach)), warnings


def _messages(d: C3DData) -> Iterator[tuple[int, str, bytes]]:
    nan8 = [float('nan')] * 8

    def joints():
        for t, q in zip(d.stamp_ns, d.q, strict=True):
            yield int(t), JOINT_STATES, convert.encode(
                convert.joint_state(t, GENERALIZED_NAMES, q, nan8, nan8))

    def wrenches(topic, fy, fz):
        for t, y, z in zip(d.analog_stamp_ns, fy, fz, strict=True):
            yield int(t), topic, convert.encode(convert.wrench(t, (0.0, y, z)))

    zeros = np.zeros_like(d.seat_fz)
    yield from heapq.merge(joints(), wrenches(HANDLE_WRENCH, d.handle_fy, d.handle_fz),
                           wrenches(SEAT_WRENCH, zeros, d.seat_fz), key=lambda m: m[0])


def import_c3d(path: str | Path, out: str | Path, mapping: C3DMapping,
               params: SegmentParams | None = None, start_ns: int = DEFAULT_START_NS,
               namespace: str = '') -> ImportSummary:
    """Write the input bag ``out`` from the C3D ``path``; see the module docstring.

    ``params`` (default Tables 1-2) only serves the checks of the summary: the angles do not
    depend on it.
    """
    p = params or paper_params()
    if not start_ns > 0:
        raise C3DError(path, f'the start stamp must be positive, got {start_ns} ns')
    d = read_c3d(path, mapping, start_ns)
    table, hip, reach, warnings = _checks(d, p)
    out = Path(out)
    with BagWriter(out) as writer:
        for topic, msgtype in ((JOINT_STATES, JOINT_STATE_TYPE),
                               (HANDLE_WRENCH, WRENCH_STAMPED_TYPE),
                               (SEAT_WRENCH, WRENCH_STAMPED_TYPE)):
            writer.add_topic(f'{namespace}/{topic}', msgtype, SENSOR_DATA)
        for stamp, topic, data in _messages(d):
            writer.write(f'{namespace}/{topic}', data, stamp)
    return ImportSummary(out, d, p.name, table, hip, reach, warnings)
