"""Recorded QoS profiles (:class:`ergorow_ros.bag.QosProfile`) as rclpy QoS for publishers.

A bag stores the QoS its publishers offered as discovery reported them (history
``unknown``, depth 0 and infinite durations for a ``qos_profile_sensor_data`` publisher).
A publisher cannot be created with ``unknown`` policies, so replay maps them to the system
default, depth 0 to keep-last ``default_depth`` and infinite durations to the rmw default
(unspecified, which is infinite).
"""

from __future__ import annotations

from collections.abc import Sequence

from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

from ergorow_ros.bag import INFINITE, QosDuration, QosProfile
from ergorow_ros.bag.qos_profiles import Durability, Reliability

DEFAULT_DEPTH = 10
"""Keep-last depth of a replay publisher whose recorded depth is 0 (unknown)."""


def _duration(value: QosDuration) -> Duration:
    return Duration() if value == INFINITE else Duration(seconds=value.sec,
                                                         nanoseconds=value.nsec)


def _policy(kind: type, member: object) -> object:
    """The rclpy policy of the same name; ``unknown`` (reported, not settable) -> default."""
    return kind['SYSTEM_DEFAULT' if member.name == 'UNKNOWN' else member.name]


def to_rclpy(profile: QosProfile, default_depth: int = DEFAULT_DEPTH) -> QoSProfile:
    """The rclpy QoS a publisher needs to offer ``profile`` (unknown policies: defaults)."""
    history = _policy(HistoryPolicy, profile.history)
    if history is HistoryPolicy.SYSTEM_DEFAULT:
        history = HistoryPolicy.KEEP_LAST
    return QoSProfile(
        history=history,
        depth=profile.depth or default_depth,
        reliability=_policy(ReliabilityPolicy, profile.reliability),
        durability=_policy(DurabilityPolicy, profile.durability),
        deadline=_duration(profile.deadline),
        lifespan=_duration(profile.lifespan),
        liveliness=_policy(LivelinessPolicy, profile.liveliness),
        liveliness_lease_duration=_duration(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions,
    )


def replay_qos(profiles: Sequence[QosProfile],
               default_depth: int = DEFAULT_DEPTH) -> tuple[QoSProfile, str | None]:
    """One publisher QoS for a topic recorded with ``profiles``, and a warning or None.

    All offers equal (the usual case): that offer. None recorded: reliable, volatile,
    keep-last ``default_depth``. Offers that differ: the most compatible offer, reliable and
    transient-local if any offer was (a reliable, transient-local publisher matches every
    subscriber that one of the recorded publishers matched), with a warning.
    """
    if not profiles:
        return QoSProfile(depth=default_depth), None
    first = profiles[0]
    if all(p == first for p in profiles):
        return to_rclpy(first, default_depth), None
    durable = any(p.durability is Durability.TRANSIENT_LOCAL for p in profiles)
    merged = QosProfile(depth=max(p.depth for p in profiles), reliability=Reliability.RELIABLE,
                        durability=Durability.TRANSIENT_LOCAL if durable
                        else Durability.VOLATILE)
    warning = (f'{len(profiles)} different recorded QoS offers; publishing reliable, '
               f'{merged.durability.value}, keep_last {merged.depth or default_depth}')
    return to_rclpy(merged, default_depth), warning


def _bag_duration(value: Duration) -> QosDuration:
    return QosDuration(*divmod(int(value.nanoseconds), 1_000_000_000))


def from_rclpy(profile: QoSProfile) -> QosProfile:
    """A publisher's offer as discovery reports it, as the bag stores it.

    ``profile`` is a ``TopicEndpointInfo.qos_profile``: rmw policy codes become the bag's
    enums, durations {sec, nsec} (infinite stays INT64_MAX ns, as rosbag2 records it).
    """
    return QosProfile(
        history=int(profile.history), depth=int(profile.depth),
        reliability=int(profile.reliability), durability=int(profile.durability),
        deadline=_bag_duration(profile.deadline), lifespan=_bag_duration(profile.lifespan),
        liveliness=int(profile.liveliness),
        liveliness_lease_duration=_bag_duration(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions))


def subscription_qos(offers: Sequence[QoSProfile], depth: int) -> QoSProfile:
    """The QoS a recorder subscribes with to match every offer in ``offers`` (rosbag2's rule).

    Reliable if every publisher offers reliable, else best effort (which matches both);
    transient-local if every publisher offers it (to get the latched messages), else
    volatile; keep-last ``depth``.
    """
    reliable = bool(offers) and all(
        o.reliability == ReliabilityPolicy.RELIABLE for o in offers)
    durable = bool(offers) and all(
        o.durability == DurabilityPolicy.TRANSIENT_LOCAL for o in offers)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if durable else DurabilityPolicy.VOLATILE)
