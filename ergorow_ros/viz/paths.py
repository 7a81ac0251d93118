"""Entity paths, timelines and series labels of the Rerun recording (no rerun import).

Shared by the logger and the blueprint, so the two cannot disagree.
"""

from __future__ import annotations

from ergorow_ros.model.newton_euler import NE_JOINTS

APPLICATION_ID = 'ergorow'
"""Rerun application id of every ergorow recording (the viewer groups recordings by it)."""

ROS_TIME = 'ros_time'
"""Timestamp timeline: the sensor stamp of each kinematic sample (datetime64[ns])."""
SESSION = 'session'
"""Duration timeline: time since the first sample the logger logged (the session's start)."""
STROKE = 'stroke'
"""Sequence timeline of the per-stroke entities: the stroke index."""

ERGOMETER = 'ergometer'
RAIL = 'ergometer/rail'
STRETCHER = 'ergometer/stretcher'
ROWER = 'rower'
SEGMENTS = 'rower/segments'
HANDLE = 'rower/handle'
SEAT = 'rower/seat'
FORCE_ARROWS = 'rower/forces'

Q_ANGLES = 'angles/q'
Q_GROUPS: dict[str, tuple[int, ...]] = {'lower': (0, 1, 2, 3), 'arms': (4, 5, 6, 7)}
"""``angles/q/<group>``: q1..q4 (shank, thigh, pelvis, head-trunk) and q5..q8 (arms)."""
ANATOMICAL_ANGLES = 'angles/anatomical'
FORCES = 'forces'
TORQUES = 'torques/paper'
TORQUE_GROUPS: dict[str, tuple[int, ...]] = {'lower': (0, 1, 2, 3), 'upper': (4, 5, 6, 7)}
"""``torques/paper/<group>``: T1..T4 (ankle, knee, lower torso, lumbar) and T5..T8 (arms)."""
MOMENTS = 'moments/newton_euler'
MOMENT_GROUPS: dict[str, tuple[int, ...]] = {'lower': (0, 1, 2, 3), 'arms': (4, 5, 6, 7)}
"""``moments/newton_euler/<axis>/<group>``: rows of ``Results.moments`` (:data:`NE_JOINTS`),
ankle .. lumbar and the two arms, for each axis x, y, z."""
ESTIMATOR_WINDOWS = 'estimator/window_s'
"""``estimator/window_s/<channel>``: the estimator's window per channel (s), q1..q8 and the
forces (``handle_fy``, ``handle_fz``, ``seat_fz``), adaptive filters only."""
WINDOW_GROUPS: dict[str, tuple[str, ...]] = {
    'q1..q4': ('q1', 'q2', 'q3', 'q4'), 'q5..q8': ('q5', 'q6', 'q7', 'q8'),
    'forces': ('handle_fy', 'handle_fz', 'seat_fz')}
"""Channels of each estimator-window plot (at most five legend entries each)."""
EVENT_LOG = 'events/log'
EVENT_MARKERS = 'events/markers'
EVENT_KINDS = ('catch', 'finish', 'alert')
"""``events/markers/<kind>``: a point at 0 in the force and torque plots per event."""

STROKES = 'strokes'
FORCE_CURVES = 'strokes/force_curve'
"""Handle force against handle travel in the drive: ``/all/<index>`` per stroke, ``/latest``,
``/axes`` (a 2D plot: Spatial2DView, see :mod:`.plot2d`)."""
CYCLE_FORCE = 'strokes/cycle_force'
CYCLE_LUMBAR = 'strokes/cycle_lumbar'
"""The current stroke over the mean of the strokes so far on the cycle axis (drive 0-40 %):
``/current``, ``/mean``, ``/sd`` (mean +- 1 SD), ``/axes``."""
TRENDS = 'strokes/trend'
TREND_NAMES: dict[str, str] = {'peak_force': 'peak handle force [N]', 'work': 'work [J]',
                               'lumbar': 'peak |lumbar moment| [N m]'}
"""``strokes/trend/<name>``: one value per stroke, on ``stroke`` and at the stroke's end."""

Q_LABELS: tuple[str, ...] = (
    'q1 shank', 'q2 thigh', 'q3 pelvis', 'q4 head-trunk',
    'q5 upper arm polar', 'q6 upper arm azimuth', 'q7 forearm polar', 'q8 forearm azimuth',
)
"""Generalised coordinates (absolute angles, paper section 2.1), logged in degrees."""

FORCE_NAMES: tuple[str, ...] = ('handle_fy', 'handle_fz', 'seat_fz')
"""Force series, N: the rower's force on the handle (F7y, F7z) and the seat force (F_seat)."""

TORQUE_LABELS: tuple[str, ...] = tuple(
    f'T{k + 1} {text}' for k, text in enumerate((
        'ankle', 'knee', 'lower torso', 'lumbar', 'shoulder', 'shoulder z', 'elbow',
        'elbow z')))
"""Legend names of T1..T8 (the order of ``model.TORQUE_NAMES``)."""

MOMENT_JOINTS: tuple[str, ...] = NE_JOINTS
"""Joints of the Newton-Euler moments, rows of ``Results.moments`` (both arms)."""


def q_path(group: str) -> str:
    """Entity of the generalised coordinates of ``group`` (a key of :data:`Q_GROUPS`)."""
    return f'{Q_ANGLES}/{group}'


def torque_path(group: str) -> str:
    """Entity of the paper torques of ``group`` (a key of :data:`TORQUE_GROUPS`)."""
    return f'{TORQUES}/{group}'


def moment_path(axis: str, group: str) -> str:
    """Entity of the Newton-Euler moments about ``axis`` of ``group`` (:data:`MOMENT_GROUPS`)."""
    return f'{MOMENTS}/{axis}/{group}'
