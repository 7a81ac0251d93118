"""Entity paths, timelines and series labels of the Rerun recording (no rerun import).

Shared by the logger and the blueprint, so the two cannot disagree.
"""

from __future__ import annotations

from ergorow_ros.model.newton_euler import NE_JOINTS

APPLICATION_ID = 'ergorow'
"""Rerun application id of every ergorow recording (the viewer groups recordings by it)."""

ROS_TIME = 'ros_time'
"""Timestamp timeline: the sensor stamp of each kinematic sample (datetime64[ns])."""
SAMPLE = 'sample'
"""Sequence timeline: running index of the kinematic samples logged by one logger."""

ERGOMETER = 'ergometer'
RAIL = 'ergometer/rail'
STRETCHER = 'ergometer/stretcher'
ROWER = 'rower'
SEGMENTS = 'rower/segments'
HANDLE = 'rower/handle'
SEAT = 'rower/seat'
FORCE_ARROWS = 'rower/forces'

Q_ANGLES = 'angles/q'
ANATOMICAL_ANGLES = 'angles/anatomical'
FORCES = 'forces'
TORQUES = 'torques/paper'
MOMENTS = 'moments/newton_euler'
EVENT_LOG = 'events/log'
EVENT_MARKERS = 'events/markers'

Q_LABELS: tuple[str, ...] = (
    'q1 shank', 'q2 thigh', 'q3 pelvis', 'q4 head-trunk',
    'q5 upper arm polar', 'q6 upper arm azimuth', 'q7 forearm polar', 'q8 forearm azimuth',
)
"""Generalised coordinates (absolute angles, paper section 2.1), logged in degrees."""

FORCE_NAMES: tuple[str, ...] = ('handle_fy', 'handle_fz', 'seat_fz')
"""Force series, N: handle on the hands (F7y, F7z) and the seat on the ischia (F_seat)."""

MOMENT_JOINTS: tuple[str, ...] = NE_JOINTS
"""Joints of the Newton-Euler moments, rows of ``Results.moments`` (both arms)."""
