"""The 8-DOF Lagrangian rower model of Consiglieri & Pires, pure numpy.

Public entry point for outside checks: :func:`paper_torques` (equation 5).
"""

from ergorow_ros.model.dynamics import (
    A_INV,
    SAGITTAL_DOFS,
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
from ergorow_ros.model.params import SegmentParams, load_params, paper_params, params_from_dict

__all__ = [
    'A_INV',
    'JOINTS',
    'SAGITTAL_DOFS',
    'TORQUE_NAMES',
    'A',
    'Representation',
    'SegmentParams',
    'com_positions',
    'coriolis',
    'external_term',
    'forward_dynamics',
    'generalized_forces',
    'gravity',
    'hand_position',
    'hip_constraint_residual',
    'inertia_matrix',
    'joint_positions',
    'load_params',
    'paper_params',
    'paper_torques',
    'params_from_dict',
    'sagittal_points',
    'shoulder_position',
]
