"""Conversions between ROS messages (or their CDR bytes) and the pipeline's plain arrays.

Shared by the live node and the offline processor, so both decode inputs and encode outputs
the same way. Message classes come from the Jazzy wheels; (de)serialisation uses rclpy's
type support without any node or middleware.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
import numpy as np
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from ergorow_ros.stream.clock import stamp_ns
from ergorow_ros.topics import (
    CLOCK_TYPE,
    DIAGNOSTIC_ARRAY_TYPE,
    FRAME_ID,
    HANDLE_WRENCH,
    JOINT_STATE_TYPE,
    JOINT_STATES,
    SEAT_WRENCH,
    STRETCHER_WRENCH,
    WRENCH_STAMPED_TYPE,
)

MESSAGE_TYPES = {
    JOINT_STATE_TYPE: JointState,
    WRENCH_STAMPED_TYPE: WrenchStamped,
    DIAGNOSTIC_ARRAY_TYPE: DiagnosticArray,
    CLOCK_TYPE: Clock,
}
"""Type name -> message class for every type this package reads or writes."""

LEVELS = {'ok': DiagnosticStatus.OK, 'warn': DiagnosticStatus.WARN,
          'error': DiagnosticStatus.ERROR, 'stale': DiagnosticStatus.STALE}


def stamp_to_ns(stamp: Time) -> int:
    """Header stamp to int nanoseconds; a nanosec field >= 1e9 raises StampError."""
    return stamp_ns(stamp.sec, stamp.nanosec)


def ns_to_stamp(t_ns: int) -> Time:
    """Int nanoseconds to a header stamp."""
    t_ns = int(t_ns)
    return Time(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)


def decode(data: bytes, msgtype: str) -> object:
    """Deserialise CDR bytes of a known type."""
    return deserialize_message(data, MESSAGE_TYPES[msgtype])


def joint_state_fields(msg: JointState) -> tuple[int, tuple[str, ...], np.ndarray]:
    """(stamp_ns, names, positions) of a JointState; lengths are checked by the pipeline."""
    return stamp_to_ns(msg.header.stamp), tuple(msg.name), np.asarray(msg.position, float)


def wrench_fields(msg: WrenchStamped) -> tuple[int, str, np.ndarray]:
    """(stamp_ns, frame_id, force xyz) of a WrenchStamped."""
    f = msg.wrench.force
    return stamp_to_ns(msg.header.stamp), msg.header.frame_id, np.array([f.x, f.y, f.z])


def wrench_torque(msg: WrenchStamped) -> np.ndarray:
    """The torque xyz of a WrenchStamped."""
    m = msg.wrench.torque
    return np.array([m.x, m.y, m.z])


def wrench6_fields(msg: WrenchStamped) -> tuple[int, str, np.ndarray]:
    """(stamp_ns, frame_id, force and torque (6,)) of a WrenchStamped."""
    stamp, frame, force = wrench_fields(msg)
    return stamp, frame, np.concatenate([force, wrench_torque(msg)])


INPUT_TOPICS: dict[str, str] = {
    JOINT_STATES: JOINT_STATE_TYPE,
    HANDLE_WRENCH: WRENCH_STAMPED_TYPE,
    SEAT_WRENCH: WRENCH_STAMPED_TYPE,
    STRETCHER_WRENCH: WRENCH_STAMPED_TYPE,
}
"""Input topic (relative) -> message type."""

INPUT_SAMPLES: dict[str, tuple[str, Callable[[object], tuple]]] = {
    JOINT_STATES: ('joint_states', joint_state_fields),
    HANDLE_WRENCH: ('handle', wrench_fields),
    SEAT_WRENCH: ('seat', wrench_fields),
    STRETCHER_WRENCH: ('stretcher', wrench6_fields),
}
"""Input topic (relative) -> the pipeline stream it feeds and the fields of its messages."""


def joint_state(t_ns: int, names: Sequence[str], position: Iterable[float] = (),
                velocity: Iterable[float] = (), effort: Iterable[float] = (),
                frame_id: str = FRAME_ID) -> JointState:
    """Build a JointState stamped with the kinematic sample time ``t_ns``."""
    msg = JointState()
    msg.header.stamp = ns_to_stamp(t_ns)
    msg.header.frame_id = frame_id
    msg.name = list(names)
    msg.position = [float(v) for v in position]
    msg.velocity = [float(v) for v in velocity]
    msg.effort = [float(v) for v in effort]
    return msg


def wrench(t_ns: int, force: Sequence[float], frame_id: str = FRAME_ID,
           torque: Sequence[float] = (0.0, 0.0, 0.0)) -> WrenchStamped:
    """Build a WrenchStamped with the given force and torque."""
    msg = WrenchStamped()
    msg.header.stamp = ns_to_stamp(t_ns)
    msg.header.frame_id = frame_id
    msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z = (float(v) for v in force)
    msg.wrench.torque.x, msg.wrench.torque.y, msg.wrench.torque.z = (float(v) for v in torque)
    return msg


def diagnostic_array(t_ns: int, statuses: Iterable[tuple[str, str, str, dict]],
                     hardware_id: str = 'ergometer') -> DiagnosticArray:
    """Build a DiagnosticArray from (name, level, message, key-values) tuples."""
    msg = DiagnosticArray()
    msg.header.stamp = ns_to_stamp(t_ns)
    for name, level, text, values in statuses:
        status = DiagnosticStatus(level=LEVELS[level], name=name, message=text,
                                  hardware_id=hardware_id)
        status.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
        msg.status.append(status)
    return msg


def clock(t_ns: int) -> Clock:
    """Build a /clock message."""
    return Clock(clock=ns_to_stamp(t_ns))


def encode(msg: object) -> bytes:
    """Serialise a message to CDR bytes (for publishing raw and for the bag)."""
    return serialize_message(msg)
