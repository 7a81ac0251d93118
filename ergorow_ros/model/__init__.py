"""The 8-DOF Lagrangian rower model of Consiglieri & Pires, pure numpy.

Public entry point for outside checks: :func:`paper_torques` (equation 5). Beyond the paper:
:func:`joint_loads` (Newton-Euler net joint moments), :func:`virtual_work_torques` and the
subject scaling :func:`subject_params` / :func:`de_leva_params`.
"""

from ergorow_ros.model.dynamics import (
    A_INV,
    TORQUE_NAMES,
    A,
    Representation,
    coriolis,
    external_term,
    forward_dynamics,
    generalized_forces,
    gravity,
    inertia_matrix,
    paper_torques,
)
from ergorow_ros.model.kinematics import (
    JOINTS,
    com_positions,
    hand_position,
    hip_constraint_residual,
    joint_positions,
    sagittal_points,
    shoulder_position,
)
from ergorow_ros.model.newton_euler import NE_JOINTS, JointLoads, joint_loads
from ergorow_ros.model.params import SegmentParams, load_params, paper_params, params_from_dict
from ergorow_ros.model.scaling import de_leva_params, subject_params
from ergorow_ros.model.virtual_work import virtual_work_torques

__all__ = [
    'A_INV',
    'JOINTS',
    'NE_JOINTS',
    'TORQUE_NAMES',
    'A',
    'JointLoads',
    'Representation',
    'SegmentParams',
    'com_positions',
    'coriolis',
    'de_leva_params',
    'external_term',
    'forward_dynamics',
    'generalized_forces',
    'gravity',
    'hand_position',
    'hip_constraint_residual',
    'inertia_matrix',
    'joint_loads',
    'joint_positions',
    'load_params',
    'paper_params',
    'paper_torques',
    'params_from_dict',
    'sagittal_points',
    'shoulder_position',
    'subject_params',
    'virtual_work_torques',
]
