"""The rower as an OpenSim model (.osim, format 4.0), written with xml.etree (no OpenSim import).

OpenSim's convention is kept for the ground frame (X forwards, Y up, Z to the right), so the
model opens upright in the GUI: ``p_os = A p_erg`` with X_os = y, Y_os = z, Z_os = x of the
``ergometer`` frame (:data:`OS_FROM_ERGOMETER`, a rotation). A rotation about the
ergometer's x (the flexion axis of every joint of the planar model) is a rotation about
OpenSim's Z, which is the axis of a PinJoint.

The bodies and joints are those of the Pinocchio cross-check of docs/newton_euler.md with
planar arms: one pin per joint, relative angles as coordinates (:data:`COORDINATES`)

    ankle = q1, knee = q2 - q1, hip = q3 - q2, lumbar = q4 - q3,
    shoulder_r = shoulder_l = q5 - q4, elbow_r = elbow_l = q7 - q5,

so the generalised force of each coordinate is the Newton-Euler x-moment of its joint
(``NE_JOINTS``). Segments lie along +X of their body at zero angle (shank, thigh, pelvis,
head-trunk: the link vectors u1..u4) or along -Y (arms: polar angle from the downward
vertical); the centres of mass are at the equation (2) offsets r_i from the same joints as
in ``model/open_chain.py`` (the thigh's from the knee, towards the hip). Each arm is its own
chain with half the arm masses and half the arm tensors, diag(I5, I6, I6) in the body
frame (e1 the flexion axis = Z, e3 the long axis = Y), i.e. Ixx = I6/2, Iyy = I6/2,
Izz = I5/2 (I7, I8 for the forearm); sagittal segments get I_k times the identity; both arms
hang from the one shoulder point, in the plane Z = 0, like the model's.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math
import xml.etree.ElementTree as ET

import numpy as np

from ergorow_ros.model.params import SegmentParams

OS_FROM_ERGOMETER = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
"""p_opensim = A p_ergometer (X_os = y, Y_os = z, Z_os = x)."""

COORDINATES: tuple[str, ...] = (
    'ankle_angle', 'knee_angle', 'hip_angle', 'lumbar_angle',
    'shoulder_flexion_r', 'elbow_flexion_r', 'shoulder_flexion_l', 'elbow_flexion_l')
"""OpenSim coordinates, one per joint of ``NE_JOINTS`` in that order."""

COORDINATE_MAP = np.array([
    [1, 0, 0, 0, 0, 0, 0, 0],
    [-1, 1, 0, 0, 0, 0, 0, 0],
    [0, -1, 1, 0, 0, 0, 0, 0],
    [0, 0, -1, 1, 0, 0, 0, 0],
    [0, 0, 0, -1, 1, 0, 0, 0],
    [0, 0, 0, 0, -1, 0, 1, 0],
    [0, 0, 0, -1, 1, 0, 0, 0],
    [0, 0, 0, 0, -1, 0, 1, 0]], dtype=float)
"""(8, 8): OpenSim coordinates = COORDINATE_MAP @ q (also for qd, qdd; planar arms)."""

VERSION = '40000'


@dataclass(frozen=True)
class BodySpec:
    """One body: name, mass (kg), CoM in its frame (m), inertia diagonal about the CoM."""

    name: str
    mass: float
    com: tuple[float, float, float]
    inertia: tuple[float, float, float]


@dataclass(frozen=True)
class JointSpec:
    """A PinJoint: parent body ('ground' or a body), child, location in the parent frame."""

    name: str
    parent: str
    child: str
    location: tuple[float, float, float]
    coordinate: str


def bodies_and_joints(p: SegmentParams) -> tuple[list[BodySpec], list[JointSpec]]:
    """The eight bodies and eight pins of the rower built from the segment table ``p``."""
    l1, l2, l3, l4, l5, _ = (float(v) for v in p.l)
    r = [float(v) for v in p.r]
    m = [float(v) for v in p.m]
    inertia = [float(v) for v in p.inertia]
    iso = [(i, i, i) for i in inertia[:4]]
    bodies = [BodySpec('shank', m[0], (r[0], 0.0, 0.0), iso[0]),
              BodySpec('thigh', m[1], (-r[1], 0.0, 0.0), iso[1]),
              BodySpec('pelvis', m[2], (r[2], 0.0, 0.0), iso[2]),
              BodySpec('head_trunk', m[3], (r[3], 0.0, 0.0), iso[3])]
    joints = [JointSpec('ankle', 'ground', 'shank', (0.0, 0.0, 0.0), COORDINATES[0]),
              JointSpec('knee', 'shank', 'thigh', (l1, 0.0, 0.0), COORDINATES[1]),
              JointSpec('hip', 'thigh', 'pelvis', (-l2, 0.0, 0.0), COORDINATES[2]),
              JointSpec('lumbar', 'pelvis', 'head_trunk', (l3, 0.0, 0.0), COORDINATES[3])]
    for side, (c_sh, c_el) in (('r', COORDINATES[4:6]), ('l', COORDINATES[6:8])):
        upper, fore = f'upper_arm_{side}', f'forearm_hand_{side}'
        bodies.append(BodySpec(upper, m[4] / 2, (0.0, -r[4], 0.0),
                               (inertia[5] / 2, inertia[5] / 2, inertia[4] / 2)))
        bodies.append(BodySpec(fore, m[5] / 2, (0.0, -r[5], 0.0),
                               (inertia[7] / 2, inertia[7] / 2, inertia[6] / 2)))
        joints.append(JointSpec(f'shoulder_{side}', 'head_trunk', upper, (l4, 0.0, 0.0), c_sh))
        joints.append(JointSpec(f'elbow_{side}', upper, fore, (0.0, -l5, 0.0), c_el))
    return bodies, joints


HAND_BODIES = ('forearm_hand_r', 'forearm_hand_l')
"""Bodies that carry the handle's reaction, at (0, -l6, 0) in their frames."""


def hand_point(p: SegmentParams) -> tuple[float, float, float]:
    """The hand (handle) point in the frame of a forearm-hand body, m."""
    return (0.0, -float(p.l[5]), 0.0)


def _text(parent: ET.Element, tag: str, value: object) -> ET.Element:
    el = ET.SubElement(parent, tag)
    el.text = value if isinstance(value, str) else _numbers(value)
    return el


def _numbers(value: object) -> str:
    values = value if isinstance(value, Sequence | np.ndarray) else [value]
    return ' '.join(repr(float(v)) for v in values)


def _offset_frame(frames: ET.Element, name: str, parent_path: str,
                  translation: Sequence[float]) -> None:
    frame = ET.SubElement(frames, 'PhysicalOffsetFrame', name=name)
    _text(frame, 'socket_parent', parent_path)
    _text(frame, 'translation', translation)
    _text(frame, 'orientation', (0.0, 0.0, 0.0))


def model_xml(p: SegmentParams, name: str = 'ergorow_rower',
              default_q: np.ndarray | None = None) -> ET.ElementTree:
    """The .osim document of the rower for the segment table ``p``.

    ``default_q`` (8,) generalised coordinates (rad) give the coordinates' default values
    (the posture the model opens in); default all zero.
    """
    bodies, joints = bodies_and_joints(p)
    defaults = np.zeros(8) if default_q is None else COORDINATE_MAP @ np.asarray(default_q)
    doc = ET.Element('OpenSimDocument', Version=VERSION)
    model = ET.SubElement(doc, 'Model', name=name)
    _text(model, 'credits', 'ergorow export-opensim: the 8-DOF rower of Consiglieri & Pires '
          'with planar arms, each arm its own chain (docs/lab.md)')
    _text(model, 'publications', 'Consiglieri L, Pires EB. An analytical model for the '
          'ergometer rowing: inverse multibody dynamics analysis.')
    _text(model, 'length_units', 'meters')
    _text(model, 'force_units', 'N')
    ET.SubElement(model, 'Ground', name='ground')
    _text(model, 'gravity', (0.0, -float(p.g), 0.0))
    body_set = ET.SubElement(ET.SubElement(model, 'BodySet', name='bodyset'), 'objects')
    for b in bodies:
        body = ET.SubElement(body_set, 'Body', name=b.name)
        _text(body, 'mass', b.mass)
        _text(body, 'mass_center', b.com)
        _text(body, 'inertia', (*b.inertia, 0.0, 0.0, 0.0))
    joint_set = ET.SubElement(ET.SubElement(model, 'JointSet', name='jointset'), 'objects')
    for k, j in enumerate(joints):
        joint = ET.SubElement(joint_set, 'PinJoint', name=j.name)
        _text(joint, 'socket_parent_frame', f'{j.parent}_offset')
        _text(joint, 'socket_child_frame', f'{j.child}_offset')
        coords = ET.SubElement(joint, 'coordinates')
        coord = ET.SubElement(coords, 'Coordinate', name=j.coordinate)
        _text(coord, 'default_value', float(defaults[k]))
        _text(coord, 'range', (-2 * math.pi, 2 * math.pi))
        _text(coord, 'clamped', 'false')
        frames = ET.SubElement(joint, 'frames')
        parent_path = '/ground' if j.parent == 'ground' else f'/bodyset/{j.parent}'
        _offset_frame(frames, f'{j.parent}_offset', parent_path, j.location)
        _offset_frame(frames, f'{j.child}_offset', f'/bodyset/{j.child}', (0.0, 0.0, 0.0))
    tree = ET.ElementTree(doc)
    ET.indent(tree, space='\t')
    return tree
