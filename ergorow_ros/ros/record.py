"""``ergorow record``: record topics of the ROS graph to a rosbag2 MCAP bag, without the node.

For raw sensor sessions: the topics named (or every topic, or every topic under a
namespace) are recorded as the raw CDR bytes their publishers send, into the same bag
layout as the node's recording (:class:`ergorow_ros.bag.BagWriter`: metadata.yaml v9,
``ros2msg`` schemas, type hashes, chunks flushed about once a second). The graph is polled
every ``--polling-interval`` seconds; a topic is subscribed as soon as it has a publisher,
its type taken from the graph and its publishers' offered QoS recorded in the bag (what
``ergorow replay`` and ``ros2 bag play`` publish with). The subscription matches every
offer (rosbag2's rule: reliable only if every publisher is, transient-local likewise).
Log time is the receive time, publish time the publisher's source timestamp. SIGINT and
SIGTERM (and ``--duration``) end the recording with a complete bag.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass
from functools import partial
import re
import sys
import time

from rclpy.context import Context
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from ergorow_ros.bag import BagWriter
from ergorow_ros.bag.writer import COMPRESSIONS, MIN_BAG_SIZE
from ergorow_ros.errors import ErgorowError, ParameterError
from ergorow_ros.ros.node_sinks import run_path
from ergorow_ros.ros.rclpy_qos import from_rclpy, subscription_qos
from ergorow_ros.ros.replay import message_class, split_ros_args
from ergorow_ros.ros.signals import ros_session, spin

NODE_NAME = 'ergorow_record'
DEFAULT_EXCLUDED = ('/rosout', '/parameter_events')
"""Left out of ``--all`` and ``--namespace`` (every node publishes them); name them to record."""


@dataclass(frozen=True)
class TopicSelection:
    """Which topics to record: named ones, every one, or every one under a namespace.

    Names are absolute (a relative name gets a leading ``/``); ``exclude`` is a regular
    expression matched against the whole name, applied to ``all_topics`` and ``namespace``
    (together with :data:`DEFAULT_EXCLUDED` and hidden topics, a ``/_`` in the name).
    """

    topics: tuple[str, ...] = ()
    all_topics: bool = False
    namespace: str | None = None
    exclude: str | None = None

    def __post_init__(self) -> None:
        if not (self.topics or self.all_topics or self.namespace):
            raise ParameterError('topics', list(self.topics),
                                 'name topics, or give --all or --namespace')
        object.__setattr__(self, 'topics', tuple(_absolute(t) for t in self.topics))
        if self.namespace is not None:
            object.__setattr__(self, 'namespace', _absolute(self.namespace).rstrip('/'))
        if self.exclude is not None:
            try:
                re.compile(self.exclude)
            except re.error as err:
                raise ParameterError('--exclude', self.exclude,
                                     f'must be a regular expression ({err})') from None

    def wants(self, name: str) -> bool:
        """Whether ``name`` (absolute) is to be recorded."""
        if name in self.topics:
            return True
        if not self.all_topics and not (self.namespace is not None
                                        and name.startswith(self.namespace + '/')):
            return False
        if name in DEFAULT_EXCLUDED or '/_' in name:
            return False
        return self.exclude is None or re.fullmatch(self.exclude, name) is None


def _absolute(name: str) -> str:
    return name if name.startswith('/') else '/' + name


class BagRecorder(Node):
    """Subscribes the selected topics as they appear and writes their raw bytes to a bag.

    Parameters
    ----------
    writer : the open bag (closed by the caller).
    selection : which topics.
    depth : keep-last depth of every subscription (messages queued per topic while the
        executor is busy).
    polling_interval_s : period of the graph discovery, s.
    context, cli_args : passed to :class:`rclpy.node.Node` (node name ``ergorow_record``).
    """

    def __init__(self, writer: BagWriter, selection: TopicSelection, *, depth: int = 1000,
                 polling_interval_s: float = 0.5, context: Context | None = None,
                 cli_args: list[str] | None = None) -> None:
        super().__init__(NODE_NAME, context=context, cli_args=cli_args)
        self.writer = writer
        self.selection = selection
        self.depth = depth
        self.counts: dict[str, int] = {}
        self.skipped: dict[str, str] = {}
        self._recorded = {}
        self.create_timer(polling_interval_s, self.on_discovery_timer)
        self.discover()

    def on_discovery_timer(self) -> None:
        """Look for new topics to record."""
        self.discover()

    def discover(self) -> list[str]:
        """Subscribe every selected topic that has publishers now; the topics subscribed."""
        new = []
        for name, types in self.get_topic_names_and_types():
            if name in self._recorded or name in self.skipped:
                continue
            if not self.selection.wants(name):
                continue
            offers = self.get_publishers_info_by_topic(name)
            if not offers:
                continue  # known from a subscription only: wait for a publisher (its QoS)
            if self._subscribe(name, types, offers):
                new.append(name)
        return new

    def _subscribe(self, name: str, types: list[str], offers: list) -> bool:
        msgtype = types[0]
        if len(types) > 1:
            self.get_logger().warning(f'{name} has several types {types}; recording {msgtype}')
        try:
            cls = message_class(msgtype)
            self.writer.add_topic(name, msgtype, [from_rclpy(o.qos_profile) for o in offers])
        except (ImportError, AttributeError, ValueError, ErgorowError) as err:
            self.skipped[name] = f'{msgtype}: {err}'
            self.get_logger().error(f'not recording {name} ({msgtype}): {err}')
            return False
        qos = subscription_qos([o.qos_profile for o in offers], self.depth)
        self._recorded[name] = self.create_subscription(
            cls, name, partial(self.on_message, name), qos, raw=True)
        self.counts[name] = 0
        print(f'ergorow record: recording {name} ({msgtype}, {len(offers)} publisher(s), '
              f'{qos.reliability.name.lower()}, {qos.durability.name.lower()})', flush=True)
        return True

    def on_message(self, topic: str, data: bytes, info: dict) -> None:
        """Write one received message: log time = now, publish time = source timestamp."""
        self.writer.write(topic, data, self.get_clock().now().nanoseconds,
                          info.get('source_timestamp') or None)
        self.counts[topic] += 1


def _parser() -> argparse.ArgumentParser:
    from ergorow_ros.offline.commands import HelpFormatter

    p = argparse.ArgumentParser(
        prog='ergorow record', formatter_class=HelpFormatter,
        description='Record topics of the ROS graph (raw CDR bytes, offered QoS) into a '
                    'rosbag2 MCAP bag, without the node: for raw sensor sessions. Ends with '
                    'a complete bag on Ctrl-C (SIGINT), SIGTERM or --duration. ROS '
                    'arguments may follow --ros-args.')
    p.add_argument('topics', nargs='*', metavar='TOPIC',
                   help='topics to record (absolute, or relative to /)')
    p.add_argument('-a', '--all', action='store_true',
                   help=f'record every topic but hidden ones and {", ".join(DEFAULT_EXCLUDED)}')
    p.add_argument('-n', '--namespace', metavar='NS', default=None,
                   help="record every topic under NS, e.g. '/erg1'")
    p.add_argument('-x', '--exclude', metavar='REGEX', default=None,
                   help='leave out the topics of --all/--namespace whose whole name matches')
    p.add_argument('-o', '--output', default=None,
                   help='bag directory to create (default: ergorow_<date>_<time> here)')
    p.add_argument('--compression', choices=[c or 'none' for c in COMPRESSIONS], default='zstd',
                   help='MCAP chunk compression')
    p.add_argument('-b', '--max-bag-size', type=int, default=None, metavar='BYTES',
                   help=f'split the bag into files of this size, bytes (>= {MIN_BAG_SIZE}; '
                        'default: no split)')
    p.add_argument('-d', '--max-bag-duration', type=float, default=None, metavar='S',
                   help='split the bag into files of this duration, s (default: no split)')
    p.add_argument('--duration', type=float, default=None, metavar='S',
                   help='stop after this many s of wall time (default: until SIGINT/SIGTERM)')
    p.add_argument('--polling-interval', type=float, default=0.5, metavar='S',
                   help='period of the topic discovery, s')
    p.add_argument('--qos-depth', type=int, default=1000, metavar='N',
                   help='keep-last depth of every subscription, messages')
    return p


def _options(argv: Sequence[str]) -> argparse.Namespace:
    opts = _parser().parse_args(argv)
    for name in ('duration', 'polling_interval', 'max_bag_duration'):
        value = getattr(opts, name)
        if value is not None and not value > 0:
            raise ParameterError(f'--{name.replace("_", "-")}', value, 'must be positive')
    if opts.qos_depth < 1:
        raise ParameterError('--qos-depth', opts.qos_depth, 'must be at least 1')
    return opts


def main(args: Sequence[str] | None = None) -> int:
    """Entry point (``args``: full argv, program name first); the exit status."""
    user, ros = split_ros_args(list(sys.argv if args is None else args))
    opts = _options(user[1:])
    selection = TopicSelection(tuple(opts.topics), opts.all, opts.namespace, opts.exclude)
    path = run_path(opts.output) if opts.output else run_path('.')
    writer = BagWriter(path, compression=None if opts.compression == 'none' else opts.compression,
                       max_bag_size=opts.max_bag_size, max_bag_duration_s=opts.max_bag_duration)
    recorder = None
    with ros_session([user[0], *ros]) as stop:
        try:
            recorder = BagRecorder(writer, selection, depth=opts.qos_depth,
                                   polling_interval_s=opts.polling_interval)
            print(f'ergorow record: writing {path}', flush=True)
            spin([recorder], stop, deadline=None if opts.duration is None  # or a signal
                 else time.monotonic() + opts.duration)
        except ExternalShutdownException:
            pass
        finally:
            writer.close()
            if recorder is not None:
                counts = recorder.counts
                recorder.destroy_node()
                print(f'ergorow record: {sum(counts.values())} messages on {len(counts)} '
                      f'topics in {path}', flush=True)
    return 0


def run_record(argv: Sequence[str] | None = None) -> int:
    """``ergorow record [TOPIC ...] [options]``; ``argv`` excludes the program name."""
    try:
        return main(['ergorow record', *(sys.argv[1:] if argv is None else argv)])
    except ErgorowError as err:
        print(f'ergorow record: {err}', file=sys.stderr)
        return 2
