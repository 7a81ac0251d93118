"""Pipeline results as ROS messages: one encoder for the live node and the offline processor.

Output topics (relative names, so a namespace per ergometer works):

* ``joint_torques`` (sensor_msgs/JointState): names ``ankle_x .. elbow_z``, effort = paper
  T1..T8 in N m;
* ``joint_moments`` (sensor_msgs/JointState): Newton-Euler net joint moments, names
  ``<joint>_<axis>`` for the joints of ``NE_JOINTS`` and axes x, y, z (ergometer frame),
  effort in N m;
* ``kinematics/filtered`` (sensor_msgs/JointState): names ``q1..q8``, position = q (rad),
  velocity = qd (rad/s), effort = qdd (rad/s^2).

Every header stamp is the stamp of the kinematic sample. Unused ``position``/``velocity``
arrays are filled with NaN rather than left empty: rosbags 0.11.9 cannot deserialise the CDR
that rclpy writes for an empty float64 sequence. Rows whose forces are missing (a stalled
force stream) publish kinematics only.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from ergorow_ros.model.dynamics import TORQUE_NAMES
from ergorow_ros.model.newton_euler import NE_JOINTS
from ergorow_ros.ros import convert
from ergorow_ros.stream.results import Results
from ergorow_ros.topics import (
    GENERALIZED_NAMES,
    JOINT_MOMENTS,
    JOINT_STATE_TYPE,
    JOINT_TORQUES,
    KINEMATICS,
)

MOMENT_NAMES: tuple[str, ...] = tuple(f'{j}_{a}' for j in NE_JOINTS for a in 'xyz')
"""JointState names of the ``joint_moments`` topic."""

OUTPUT_TOPICS: dict[str, str] = {
    JOINT_TORQUES: JOINT_STATE_TYPE,
    JOINT_MOMENTS: JOINT_STATE_TYPE,
    KINEMATICS: JOINT_STATE_TYPE,
}
"""Output topic -> message type."""

_NAN8 = [float('nan')] * 8
_NAN_MOMENTS = [float('nan')] * len(MOMENT_NAMES)


def encode_results(results: Results) -> Iterator[tuple[str, int, bytes]]:
    """Yield (topic, stamp_ns, CDR bytes) for every output message of ``results``."""
    torques_ok = np.isfinite(results.torques).all(axis=1)
    has_moments = results.moments.shape[1] > 0
    for k in range(len(results)):
        t = int(results.stamp_ns[k])
        yield KINEMATICS, t, convert.encode(convert.joint_state(
            t, GENERALIZED_NAMES, results.q[k], results.qd[k], results.qdd[k]))
        if not torques_ok[k]:
            continue
        yield JOINT_TORQUES, t, convert.encode(convert.joint_state(
            t, TORQUE_NAMES, _NAN8, _NAN8, results.torques[k]))
        if has_moments:
            yield JOINT_MOMENTS, t, convert.encode(convert.joint_state(
                t, MOMENT_NAMES, _NAN_MOMENTS, _NAN_MOMENTS, results.moments[k].ravel()))
