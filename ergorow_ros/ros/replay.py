"""``ergorow replay BAG``: publish a bag's messages on their topics with the recorded timing.

Messages go out as their recorded CDR bytes (never decoded), in log-time order, at the log
times of the bag scaled by ``--rate``, each topic through a publisher with the QoS its
recorded publishers offered (:func:`ergorow_ros.ros.rclpy_qos.replay_qos`). ``--clock [HZ]``
publishes the bag time on ``/clock`` (rosgraph_msgs/Clock) for nodes with
``use_sim_time``; ``--loop`` starts over at the end; ``--wait-for-subscribers N`` holds
the first message until every replayed topic has N matched subscriptions (and ``/clock``
one, when it is published), so a test or a pipeline of nodes can start the replay before
its subscribers. A reliable, volatile publisher keeps at least ``--min-depth`` messages
(default 1000): a burst in the bag (data held back and sent at once) then reaches a reliable
subscriber whole, where the recorded depth (often 10) lets the writer overwrite messages
not yet acknowledged. At the end the reliable publishers wait (up to ``--wait-timeout``)
for every subscriber to acknowledge.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterable, Mapping, Sequence
import importlib
import sys
import time

from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from ergorow_ros.bag import BagMessage, BagReader
from ergorow_ros.errors import ErgorowError, ParameterError
from ergorow_ros.msgs import convert
from ergorow_ros.ros.rclpy_qos import replay_qos
from ergorow_ros.ros.signals import StopRequest, ros_session
from ergorow_ros.topics import CLOCK

NODE_NAME = 'ergorow_replay'
_MAX_SLEEP_S = 0.05
"""Longest single sleep, so a signal or the next /clock tick is never missed by much."""
MIN_DEPTH = 1000
"""Default ``--min-depth``: 1 s of a 1 kHz stream (the node's ``qos.depth`` default)."""


def message_class(msgtype: str) -> type:
    """The message class of ``pkg/msg/Type``."""
    pkg, _, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{pkg}.msg'), name)


def parse_remaps(rules: Iterable[str]) -> dict[str, str]:
    """``['old:=new', ...]`` as ``{old: new}``."""
    out = {}
    for rule in rules:
        old, sep, new = rule.partition(':=')
        if not (sep and old and new):
            raise ParameterError('--remap', rule, "must be 'old:=new'")
        out[old] = new
    return out


def split_ros_args(args: Sequence[str]) -> tuple[list[str], list[str]]:
    """Split argv into this program's arguments and the ``--ros-args ... [--]`` sections.

    Unlike ``rclpy.utilities.remove_ros_args``, a bare ``old:=new`` (the deprecated rcl
    remap syntax) stays with the program, where ``--remap old:=new`` needs it.
    """
    user, ros, in_ros = [], [], False
    for arg in args:
        if arg == '--ros-args':
            in_ros = True
            ros.append(arg)
        elif in_ros and arg == '--':
            in_ros = False
        else:
            (ros if in_ros else user).append(arg)
    return user, ros


def wall_offset_s(log_time_ns: int, start_ns: int, rate: float) -> float:
    """When a message recorded at ``log_time_ns`` is due, in s after the replay started."""
    return (log_time_ns - start_ns) * 1e-9 / rate


class BagPlayer(Node):
    """Publishers for the replayed topics (and ``/clock``), and the timed publishing loop.

    Parameters
    ----------
    topics : published topic name -> (message type ``pkg/msg/Type``, QoS).
    clock : publish ``/clock`` too.
    stop : the program's :class:`~ergorow_ros.ros.signals.StopRequest`: publishing ends
        when it is requested (or the context shut down).
    context, cli_args : passed to :class:`rclpy.node.Node` (node name ``ergorow_replay``).
    """

    def __init__(self, topics: Mapping[str, tuple[str, QoSProfile]], clock: bool = False, *,
                 stop: StopRequest | None = None, context: Context | None = None,
                 cli_args: list[str] | None = None) -> None:
        super().__init__(NODE_NAME, context=context, cli_args=cli_args)
        self.stop = stop or StopRequest()
        self.topic_publishers = {name: self.create_publisher(message_class(msgtype), name, qos)
                                 for name, (msgtype, qos) in topics.items()}
        self.clock_publisher = self.create_publisher(Clock, CLOCK, 10) if clock else None
        self.published = 0

    def running(self) -> bool:
        """Neither a stop request nor a shut-down context."""
        return not self.stop.requested and self.context.ok()

    def wait_for_subscribers(self, count: int, timeout_s: float) -> list[str]:
        """Wait until every topic has ``count`` matched subscriptions; the topics that lack.

        With ``/clock`` published, it needs one subscription too (when ``count`` > 0): a
        ``use_sim_time`` node takes no input before its first ``/clock``, so data sent
        before ``/clock`` reaches it waits in its queue, and a long discovery overflows it.
        """
        deadline = time.monotonic() + timeout_s
        needed = [(name, pub, count) for name, pub in self.topic_publishers.items()]
        if self.clock_publisher is not None:
            needed.append((CLOCK, self.clock_publisher, min(count, 1)))
        while True:
            lacking = [name for name, pub, n in needed if pub.get_subscription_count() < n]
            if not lacking or time.monotonic() >= deadline or not self.running():
                return lacking
            time.sleep(0.01)

    def play(self, messages: Iterable[BagMessage], start_ns: int, rate: float,
             names: Mapping[str, str], clock_hz: float | None = None) -> float:
        """Publish ``messages`` at their scaled log times; return the wall duration in s.

        ``names`` maps each bag topic to the published name.
        """
        t0 = time.monotonic()
        period = None if clock_hz is None else 1.0 / clock_hz
        next_tick = t0
        for message in messages:
            due = t0 + wall_offset_s(message.log_time_ns, start_ns, rate)
            while (now := time.monotonic()) < due or (period and next_tick <= now):
                if not self.running():
                    return now - t0
                if period and next_tick <= now:
                    bag_ns = start_ns + round((now - t0) * rate * 1e9)
                    self.clock_publisher.publish(convert.clock(bag_ns))
                    next_tick += period
                    continue
                time.sleep(min(due - now, _MAX_SLEEP_S,
                               next_tick - now if period else _MAX_SLEEP_S))
            if not self.running():
                break
            self.topic_publishers[names[message.topic]].publish(message.data)
            self.published += 1
        return time.monotonic() - t0

    def wait_for_acks(self, timeout_s: float) -> bool:
        """Wait until the reliable publishers' subscribers acknowledged everything."""
        ok = True
        for pub in self.topic_publishers.values():
            if pub.qos_profile.reliability is ReliabilityPolicy.RELIABLE:
                ok &= pub.wait_for_all_acked(Duration(seconds=timeout_s))
        return ok


def _parser() -> argparse.ArgumentParser:
    from ergorow_ros.offline.commands import HelpFormatter

    parser = argparse.ArgumentParser(
        prog='ergorow replay', formatter_class=HelpFormatter,
        description='Publish the messages of a rosbag2 MCAP bag on their topics with the '
                    'recorded timing and QoS (raw CDR bytes). ROS arguments may follow '
                    '--ros-args.')
    parser.add_argument('bag', help='bag directory or .mcap file')
    parser.add_argument('--rate', type=float, default=1.0, metavar='FACTOR',
                        help='speed factor on the recorded timing, dimensionless (2 = twice '
                             'as fast)')
    parser.add_argument('--loop', action='store_true', help='start over at the end')
    parser.add_argument('--clock', type=float, nargs='?', const=100.0, default=None,
                        metavar='HZ', help='publish /clock with the bag time at HZ, Hz '
                                           '(default: off; 100 Hz when given without a value)')
    parser.add_argument('--topics', nargs='+', metavar='TOPIC',
                        help='bag topics to replay (default: every topic with messages)')
    parser.add_argument('--remap', action='append', default=[], metavar='OLD:=NEW',
                        help='publish bag topic OLD as NEW (repeatable)')
    parser.add_argument('--wait-for-subscribers', type=int, default=0, metavar='N',
                        help='before the first message, wait until every replayed topic has '
                             'N matched subscriptions (and /clock one), subscribers (0 = do '
                             'not wait)')
    parser.add_argument('--min-depth', type=int, default=MIN_DEPTH, metavar='N',
                        help='keep-last depth of the reliable, volatile publishers at least '
                             'this (the recorded depth if larger), so that a burst in the '
                             'bag reaches reliable subscribers whole, messages')
    parser.add_argument('--wait-timeout', type=float, default=30.0, metavar='S',
                        help='how long to wait for subscribers, and at the end for '
                             'acknowledgements, s')
    return parser


def _options(user: Sequence[str]) -> argparse.Namespace:
    """Parse and check this program's arguments (``user[0]`` is the program name)."""
    opts = _parser().parse_args(user[1:])
    if not (opts.rate > 0 and (opts.clock is None or opts.clock > 0)):
        raise ParameterError('--rate/--clock', (opts.rate, opts.clock), 'must be positive')
    if opts.min_depth < 1:
        raise ParameterError('--min-depth', opts.min_depth, 'must be at least 1')
    return opts


def select_topics(reader: BagReader, topics: Sequence[str] | None,
                  remap_rules: Iterable[str]) -> dict[str, str]:
    """Bag topic -> published name of the topics to replay (default: all with messages)."""
    selected = topics or [name for name, t in reader.topics.items() if t.message_count]
    unknown = sorted(set(selected) - set(reader.topics))
    if unknown:
        raise ParameterError('--topics', unknown, f'must be among {sorted(reader.topics)}')
    remaps = parse_remaps(remap_rules)
    return {topic: remaps.get(topic, topic) for topic in selected}


def publisher_qos(reader: BagReader, names: Mapping[str, str], min_depth: int = MIN_DEPTH
                  ) -> tuple[dict[str, tuple[str, QoSProfile]], list[str]]:
    """Published name -> (type, QoS) from the recorded offers, and the QoS warnings.

    A reliable, volatile, keep-last publisher keeps at least ``min_depth`` messages (the
    depth is the writer's own history, no part of QoS matching); a transient-local one
    keeps its recorded depth, which is what it gives a late subscriber.
    """
    topics, warnings = {}, []
    for topic, name in names.items():
        qos, warning = replay_qos(reader.topics[topic].qos)
        if (qos.reliability is ReliabilityPolicy.RELIABLE
                and qos.durability is DurabilityPolicy.VOLATILE
                and qos.history is HistoryPolicy.KEEP_LAST):
            qos.depth = max(qos.depth, min_depth)
        topics[name] = (reader.topics[topic].msgtype, qos)
        warnings += [f'{topic}: {warning}'] if warning else []
    return topics, warnings


def replay(player: BagPlayer, reader: BagReader, names: Mapping[str, str],
           opts: argparse.Namespace) -> int:
    """Wait for subscribers, publish the bag (again with ``--loop``), wait for the acks.

    Returns the exit status: 1 when the subscribers did not come, else 0.
    """
    lacking = player.wait_for_subscribers(opts.wait_for_subscribers, opts.wait_timeout)
    if lacking:
        player.get_logger().error(f'fewer than {opts.wait_for_subscribers} subscribers '
                                  f'after {opts.wait_timeout:g} s on {lacking}')
        return 1
    while True:
        player.play(reader.messages(topics=list(names)), reader.start_time_ns, opts.rate,
                    names, opts.clock)
        if not (opts.loop and player.running()):
            break
    if player.running():
        player.wait_for_acks(opts.wait_timeout)
    print(f'ergorow replay: published {player.published} messages', flush=True)
    return 0


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``python -m ergorow_ros.ros.replay`` (``args``: full argv)."""
    user, ros = split_ros_args(list(sys.argv if args is None else args))
    opts = _options(user)
    reader = BagReader(opts.bag)
    for problem in reader.problems:
        print(f'ergorow replay: {problem}', file=sys.stderr)
    names = select_topics(reader, opts.topics, opts.remap)
    with ros_session([user[0], *ros]) as stop:
        player = None
        try:
            topics, warnings = publisher_qos(reader, names, opts.min_depth)
            player = BagPlayer(topics, clock=opts.clock is not None, stop=stop)
            for warning in warnings:
                player.get_logger().warning(warning)
            return replay(player, reader, names, opts)
        except ExternalShutdownException:
            pass
        finally:
            if player is not None:
                player.destroy_node()
    return 0


def run_replay(argv: Sequence[str] | None = None) -> int:
    """``ergorow replay BAG [options]``; ``argv`` excludes the program name. Exit status."""
    try:
        return main(['ergorow replay', *(sys.argv[1:] if argv is None else argv)])
    except ErgorowError as err:
        print(f'ergorow replay: {err}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(run_replay())
