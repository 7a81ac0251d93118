"""The C3D mapping file: which markers define each segment, which channels carry the forces.

Layout (``config/c3d_mapping.yaml`` is a complete example)::

    units: auto            # marker units: auto (the C3D's POINT:UNITS), mm, cm or m
    axes: {x: +X, y: +Y, z: +Z}   # each ergometer axis as a signed lab axis
    segments:              # 'from' and 'to': a marker, or a list of markers (their mean)
      shank:     {from: RANK, to: RKNE}        # ankle -> knee       (q1)
      thigh:     {from: RGTR, to: RKNE}        # hip -> knee         (q2)
      pelvis:    {from: RGTR, to: L1}          # hip -> lumbar joint (q3)
      trunk:     {from: L1, to: RSHO}          # lumbar -> shoulder  (q4)
      upper_arm: {from: RSHO, to: RELB}        # shoulder -> elbow   (q5)
      forearm:   {from: RELB, to: [HDL_R, HDL_L]}   # elbow -> hand  (q7)
    handle: [HDL_R, HDL_L]
    forces:                # force = sign * scale * (value - offset), value as ezc3d reads it
      handle_fy: {channel: HANDLE_F, scale: 1.0, offset: 0.0, sign: -1}
      handle_fz: {channel: HANDLE_FZ, scale: 1.0, offset: 0.0, sign: 1}   # optional
      seat_fz:   {channel: SEAT_FZ, scale: 1.0, offset: 0.0, sign: 1}

Segments point the way the model's link vectors do (``model/open_chain.py``): shank ankle
to knee, thigh hip to knee, pelvis hip to lumbar (thoraco-lumbar) joint, trunk lumbar joint
to shoulder, upper arm shoulder to elbow, forearm elbow to hand. An optional ``offset_deg``
is added to a segment's angle, for marker lines that are not the segment's axis (an
ASIS-PSIS line for the pelvis, say). The forces are the components of the design brief's
convention in the ``ergometer`` frame: ``handle_fy``, ``handle_fz`` the force of the rower ON
the handle (pull = -y, so a chain load cell that reads tension positive needs ``sign: -1``),
``seat_fz`` the seat's upward force on the pelvis; ``scale`` (N per unit of the channel) and
``offset`` (channel units) calibrate, ``sign`` orients. Without ``handle_fz`` the vertical
handle force is taken as 0 N (a chain-tension load cell), and the import says so.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
import math
from pathlib import Path
import sys
from typing import Any

import numpy as np
import yaml

from ergorow_ros.errors import ParameterError

SEGMENT_NAMES: tuple[str, ...] = ('shank', 'thigh', 'pelvis', 'trunk', 'upper_arm', 'forearm')
"""Segments of the mapping, in the order of their coordinates q1, q2, q3, q4, q5, q7."""

SEGMENT_ENDS: dict[str, tuple[str, str]] = {
    'shank': ('ankle', 'knee'), 'thigh': ('hip', 'knee'), 'pelvis': ('hip', 'lumbar joint'),
    'trunk': ('lumbar joint', 'shoulder'), 'upper_arm': ('shoulder', 'elbow'),
    'forearm': ('elbow', 'hand')}
"""The model points a segment's ``from`` and ``to`` markers stand for."""

FORCE_NAMES: tuple[str, ...] = ('handle_fy', 'handle_fz', 'seat_fz')
"""Force components of the mapping; ``handle_fz`` is optional."""

UNITS: dict[str, float] = {'mm': 1e-3, 'cm': 1e-2, 'm': 1.0}
"""Marker units and their size in m."""

AXIS_NAMES = ('X', 'Y', 'Z')


@dataclass(frozen=True)
class SegmentMarkers:
    """The markers of one segment: its angle is that of the line ``start`` -> ``end``.

    ``start`` and ``end`` are marker labels (a point is the mean of its markers);
    ``offset_rad`` is added to the projected angle.
    """

    start: tuple[str, ...]
    end: tuple[str, ...]
    offset_rad: float = 0.0


@dataclass(frozen=True)
class ForceChannel:
    """One analog channel as a force component: ``sign * scale * (value - offset)`` N."""

    channel: str
    scale: float = 1.0
    offset: float = 0.0
    sign: int = 1

    def newtons(self, value: np.ndarray) -> np.ndarray:
        """The channel's values in N."""
        return self.sign * self.scale * (np.asarray(value, dtype=float) - self.offset)


@dataclass(frozen=True)
class C3DMapping:
    """A parsed mapping file (see the module docstring).

    Attributes
    ----------
    units : 'auto', 'mm', 'cm' or 'm'.
    rotation : (3, 3) ergometer axes in lab coordinates, rows x, y, z: p_erg = R p_lab.
    axes : the ``axes`` entry as written, for messages.
    segments : segment name -> :class:`SegmentMarkers`, every name of ``SEGMENT_NAMES``.
    handle : markers whose mean is the handle.
    forces : force name -> :class:`ForceChannel`; ``handle_fz`` may be missing.
    """

    units: str
    rotation: np.ndarray
    axes: dict[str, str]
    segments: dict[str, SegmentMarkers]
    handle: tuple[str, ...]
    forces: dict[str, ForceChannel]

    @property
    def markers(self) -> tuple[str, ...]:
        """Every marker the mapping names, each once, in the order named."""
        names = [m for s in self.segments.values() for m in (*s.start, *s.end)]
        return tuple(dict.fromkeys([*names, *self.handle]))


def _markers(value: object, where: str) -> tuple[str, ...]:
    items = [value] if isinstance(value, str) else value
    if (not isinstance(items, list | tuple) or not items
            or not all(isinstance(m, str) and m.strip() for m in items)):
        raise ParameterError(where, value, 'must be a marker label or a list of them')
    return tuple(m.strip() for m in items)


def _number(entry: Mapping[str, Any], key: str, where: str, default: float) -> float:
    value = entry.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ParameterError(f'{where}.{key}', value, 'must be a finite number')
    return float(value)


def axes_rotation(axes: Mapping[str, str]) -> np.ndarray:
    """Rotation R (rows: ergometer x, y, z in lab coordinates) from ``{x: '+X', ...}``.

    >>> axes_rotation({'x': '+X', 'y': '-Z', 'z': '+Y'}).tolist()
    [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]
    """
    if not isinstance(axes, Mapping) or sorted(axes) != ['x', 'y', 'z']:
        raise ParameterError('axes', axes, 'must map each of x, y, z to a lab axis such as +Y')
    R = np.zeros((3, 3))
    for row, name in enumerate('xyz'):
        text = str(axes[name]).strip().upper()
        sign = -1.0 if text.startswith('-') else 1.0
        axis = text.lstrip('+-')
        if axis not in AXIS_NAMES or len(text) - len(axis) > 1:
            raise ParameterError(f'axes.{name}', axes[name],
                                 "must be a signed lab axis: one of X, Y, Z with '+' or '-'")
        R[row, AXIS_NAMES.index(axis)] = sign
    if not np.isclose(np.linalg.det(R), 1.0):
        raise ParameterError('axes', dict(axes), 'must use each lab axis once and form a '
                             'right-handed frame (determinant +1)')
    return R


def mapping_from_dict(data: Mapping[str, Any]) -> C3DMapping:
    """Build :class:`C3DMapping` from the YAML layout; errors name the field."""
    if not isinstance(data, Mapping):
        raise ParameterError('mapping', data, 'must be a mapping with segments and forces')
    units = str(data.get('units', 'auto')).strip()
    if units not in ('auto', *UNITS):
        raise ParameterError('units', units, f"must be 'auto' or one of {list(UNITS)}")
    axes = data.get('axes', {'x': '+X', 'y': '+Y', 'z': '+Z'})
    rotation = axes_rotation(axes)
    segs = data.get('segments')
    if not isinstance(segs, Mapping):
        raise ParameterError('segments', segs, f'must map each of {list(SEGMENT_NAMES)}')
    unknown = sorted(set(segs) - set(SEGMENT_NAMES))
    if unknown:
        raise ParameterError('segments', unknown, f'must be among {list(SEGMENT_NAMES)}')
    segments = {}
    for name in SEGMENT_NAMES:
        entry = segs.get(name)
        if not isinstance(entry, Mapping):
            start, end = SEGMENT_ENDS[name]
            raise ParameterError(f'segments.{name}', entry,
                                 f'is required: {{from: <{start} marker>, to: <{end} marker>}}')
        for key in ('from', 'to'):
            if key not in entry:
                raise ParameterError(f'segments.{name}.{key}', None, 'is required')
        segments[name] = SegmentMarkers(
            _markers(entry['from'], f'segments.{name}.from'),
            _markers(entry['to'], f'segments.{name}.to'),
            math.radians(_number(entry, 'offset_deg', f'segments.{name}', 0.0)))
    if 'handle' not in data:
        raise ParameterError('handle', None, 'is required: the marker(s) of the handle')
    handle = _markers(data['handle'], 'handle')
    forces_in = data.get('forces')
    if not isinstance(forces_in, Mapping):
        raise ParameterError('forces', forces_in,
                             f'must map {list(FORCE_NAMES)} to analog channels')
    unknown = sorted(set(forces_in) - set(FORCE_NAMES))
    if unknown:
        raise ParameterError('forces', unknown, f'must be among {list(FORCE_NAMES)}')
    forces = {}
    for name in FORCE_NAMES:
        entry = forces_in.get(name)
        if entry is None and name == 'handle_fz':
            continue
        where = f'forces.{name}'
        if not isinstance(entry, Mapping) or not isinstance(entry.get('channel'), str):
            raise ParameterError(f'{where}.channel', None if entry is None else entry,
                                 'is required: the analog channel label')
        scale = _number(entry, 'scale', where, 1.0)
        if not scale > 0:
            raise ParameterError(f'{where}.scale', scale, 'must be positive (N per channel '
                                 "unit; the direction goes in 'sign')")
        sign = entry.get('sign', 1)
        if sign not in (1, -1) or isinstance(sign, bool):
            raise ParameterError(f'{where}.sign', sign, 'must be 1 or -1')
        forces[name] = ForceChannel(entry['channel'].strip(), scale,
                                    _number(entry, 'offset', where, 0.0), int(sign))
    return C3DMapping(units, rotation, {k: str(v) for k, v in axes.items()}, segments, handle,
                      forces)


def load_mapping(path: str | Path) -> C3DMapping:
    """Read a mapping file (YAML, the layout of the module docstring)."""
    path = Path(path)
    if not path.is_file():
        raise ParameterError('mapping', str(path), 'must be an existing YAML file')
    with open(path, encoding='utf-8') as f:
        return mapping_from_dict(yaml.safe_load(f))


def default_mapping_path() -> Path:
    """``config/c3d_mapping.yaml``: of the source tree, else of the installed package share.

    The share is found through the ament index (a colcon install) or under ``sys.prefix``
    (a pip install).
    """
    here = Path(__file__).resolve().parents[2] / 'config' / 'c3d_mapping.yaml'
    if here.is_file():
        return here
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory('ergorow_ros')) / 'config' / 'c3d_mapping.yaml'
    except Exception:  # no ament index, or the package is not in it
        return Path(sys.prefix) / 'share' / 'ergorow_ros' / 'config' / 'c3d_mapping.yaml'
