"""``ergorow crew``: the crew node (``--ergometers``) or the offline crew metrics (``BAG...``).

:class:`CrewNode` (node name ``ergorow_crew``) subscribes ``<namespace>/strokes`` of every
ergometer (the per-stroke summaries each ``ergorow_node`` publishes), decodes the
``ergorow/stroke`` statuses (:func:`~ergorow_ros.msgs.crew.stroke_summaries`) and feeds them
to a :class:`~ergorow_ros.analytics.crew.CrewMatcher`. Each completed crew stroke goes out
on ``crew/strokes`` (relative to the node's namespace; :func:`~ergorow_ros.msgs.crew.
crew_message`), into the node's bag (the ergometers' ``strokes`` messages as received and the
crew strokes as published) and to the Rerun crew view (:mod:`ergorow_ros.viz.crew_view`).
The node needs nothing but the ergometers' outputs, so it runs on any host of the DDS domain
(docs/crew.md). On SIGINT or SIGTERM it stops spinning; the crew strokes still waiting go to
the bag and the view (not published: the context is down), then both are closed.

With bags instead of ``--ergometers``, ``ergorow crew`` runs
:func:`ergorow_ros.offline.crew.crew_from_bags`.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import functools
import sys

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.utilities import remove_ros_args

from ergorow_ros.analytics.crew import CrewConfig, CrewMatcher, CrewStroke
from ergorow_ros.bag import BagWriter
from ergorow_ros.errors import ErgorowError, ParameterError
from ergorow_ros.msgs.crew import (
    crew_message,
    open_crew_recording,
    stroke_summaries,
    strokes_topic,
)
from ergorow_ros.offline.commands import add_pipeline_options
from ergorow_ros.offline.crew import add_crew_options, crew_config, run_crew_offline
from ergorow_ros.ros.node_sinks import run_path
from ergorow_ros.ros.signals import ros_session, spin
from ergorow_ros.topics import CREW_STROKES
from ergorow_ros.viz.crew_view import CrewView

NODE_NAME = 'ergorow_crew'
RERUN_MODES = ('off', 'file', 'spawn', 'connect', 'serve')
DEFAULT_RERUN_URL = 'rerun+http://127.0.0.1:9876/proxy'
DEFAULT_RERUN_PORT = 9878
DEFAULT_DEPTH = 100


class CrewNode(Node):
    """Crew metrics, live, from the ergometers' ``strokes`` topics.

    Parameters
    ----------
    ergometers : the ergometers' namespaces in crew order (``/erg1``; a relative one
        resolves in this node's namespace); they name the rowers.
    config : crew matching and metrics.
    record_path : '' = no bag; an existing directory gets ``ergorow_<YYYYmmdd_HHMMSS>/``,
        another path is the bag itself.
    rerun_mode : 'off', 'file', 'spawn', 'connect' or 'serve'.
    rerun_path, rerun_url, rerun_port : the sink of ``rerun_mode`` (file: an .rrd, or a
        directory for ``ergorow_<stamp>.rrd``).
    depth : keep-last depth of the reliable subscriptions and of the publisher.
    context, namespace, cli_args : passed to :class:`rclpy.node.Node`.

    """

    def __init__(self, ergometers: Sequence[str], config: CrewConfig | None = None, *,
                 record_path: str = '', rerun_mode: str = 'off', rerun_path: str = '',
                 rerun_url: str = DEFAULT_RERUN_URL, rerun_port: int = DEFAULT_RERUN_PORT,
                 depth: int = DEFAULT_DEPTH, context: Context | None = None,
                 namespace: str | None = None, cli_args: list[str] | None = None) -> None:
        if rerun_mode not in RERUN_MODES:
            raise ParameterError('rerun_mode', rerun_mode, f'must be one of {RERUN_MODES}')
        super().__init__(NODE_NAME, context=context, namespace=namespace, cli_args=cli_args)
        self.matcher = CrewMatcher(ergometers, config)
        self.published = 0
        self.received = 0
        self.errors = 0
        self._topics = {r: self.resolve_topic_name(strokes_topic(r)) for r in ergometers}
        self._output = self.resolve_topic_name(CREW_STROKES)
        self.writer: BagWriter | None = None
        self.view: CrewView | None = None
        try:  # a signal during start-up must not leave the bag unclosed
            if record_path:
                self.writer = open_crew_recording(run_path(record_path), self._topics.values(),
                                                  self._output)
            if rerun_mode != 'off':
                sink = {'file': {'rrd_path': run_path(rerun_path, '.rrd')},
                        'spawn': {'spawn': True}, 'connect': {'connect_url': rerun_url},
                        'serve': {'serve_port': rerun_port}}[rerun_mode]
                self.view = CrewView(self.matcher.rowers, **sink)
            qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE)
            self._publisher = self.create_publisher(DiagnosticArray, CREW_STROKES, qos)
            self.subscriptions_by_rower = {
                r: self.create_subscription(DiagnosticArray, strokes_topic(r),
                                            functools.partial(self.on_strokes, r), qos, raw=True)
                for r in self.matcher.rowers}
            self.get_logger().info(
                f'crew {", ".join(self._topics.values())} -> {self._output}, reference '
                f'{self.matcher.seat or "mean"}, recording '
                f'{self.writer.path if self.writer else "off"}, rerun {rerun_mode}')
        except BaseException:
            self._close_sinks()
            raise

    def on_strokes(self, rower: str, data: bytes, info: dict) -> None:
        """One ``strokes`` message of ``rower``: record it, match it, publish what completes."""
        self.received += 1
        if self.writer is not None:
            self.writer.write(self._topics[rower], data, self._now_ns(),
                              info.get('source_timestamp') or None)
        try:
            done = [c for s in stroke_summaries(data) for c in self.matcher.push(rower, s)]
        except Exception as err:   # an undecodable message must not stop the node
            self.errors += 1
            self.get_logger().warning(f'{self._topics[rower]}: {err}')
            return
        for c in done:
            self._emit(c, publish=True)

    def _emit(self, c: CrewStroke, publish: bool) -> None:
        _, data = crew_message(c)
        if publish:
            self._publisher.publish(data)
            self.published += 1
        if self.writer is not None:
            self.writer.write(self._output, data, self._now_ns())
        if self.view is not None:
            self.view.log_crew_stroke(c)

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _close_sinks(self) -> None:
        if self.writer is not None:
            self.writer.close()
        if self.view is not None:
            self.view.close()

    def destroy_node(self) -> None:
        """Record and log the crew strokes still waiting, close the bag and the view."""
        for c in self.matcher.close():
            self._emit(c, publish=False)
        self._close_sinks()
        super().destroy_node()


def _parser() -> argparse.ArgumentParser:
    from ergorow_ros.offline.commands import HelpFormatter

    p = argparse.ArgumentParser(
        prog='ergorow crew', formatter_class=HelpFormatter,
        description='Crew synchronisation, stroke by stroke: catch and finish offsets '
                    'against the stroke seat or the crew mean, rate and ratio spread, '
                    'force-curve similarity, work and power shares (docs/crew.md). Live: '
                    '--ergometers NS... runs the node "ergorow_crew" on <NS>/strokes and '
                    'publishes crew/strokes. Offline: BAG... -o OUTDIR (a bag of the '
                    'crew strokes, crew.csv and crew.rrd). Units: offsets in ms (positive = '
                    'late), catches timed at the drive onset (the handle 5 cm into the '
                    'drive), finishes 5 cm before the finish position; shares as fractions '
                    'of 1; peak positions in % of the drive.',
        epilog='examples:\n'
               '  ergorow crew --ergometers /erg1 /erg2 /erg3 --record out/ --rerun spawn\n'
               '  ergorow crew out/erg1 out/erg2 out/erg3 -o out/crew --reference mean\n'
               'ROS arguments follow --ros-args (-r __ns:=/boat1 puts crew/strokes under '
               '/boat1).')
    p.add_argument('bags', nargs='*', metavar='BAG',
                   help='offline: bags with <ns>/strokes (processed outputs, node '
                        'recordings) or input bags (processed first)')
    p.add_argument('-o', '--output', help='offline: output directory')
    p.add_argument('--no-rerun', action='store_true', help='offline: no .rrd')
    p.add_argument('-q', '--quiet', action='store_true', help='offline: no progress bar')
    live = p.add_argument_group('live (the node)')
    live.add_argument('--ergometers', nargs='+', metavar='NS',
                      help='the ergometers\' namespaces, stroke seat first by default '
                           '(e.g. /erg1 /erg2)')
    live.add_argument('--record', default='', metavar='PATH',
                      help="bag of the strokes received and the crew strokes; '' = off "
                           '(default); a directory gets ergorow_<stamp>/')
    live.add_argument('--rerun', choices=RERUN_MODES, default='off',
                      help='Rerun crew view: file, spawn a viewer, connect, serve on '
                           '127.0.0.1 (default %(default)s)')
    live.add_argument('--rerun-path', default='', metavar='PATH',
                      help='--rerun file: the .rrd, or a directory (default: the current one)')
    live.add_argument('--rerun-url', default=DEFAULT_RERUN_URL,
                      help='--rerun connect: the viewer (default %(default)s)')
    live.add_argument('--rerun-port', type=int, default=DEFAULT_RERUN_PORT,
                      help='--rerun serve: the gRPC port on 127.0.0.1, a number, '
                           'dimensionless (default %(default)s)')
    live.add_argument('--depth', type=int, default=DEFAULT_DEPTH,
                      help='keep-last depth of the reliable subscriptions and publisher, '
                           'messages (default %(default)s)')
    add_crew_options(p)
    add_pipeline_options(p)
    return p


def main(args: Sequence[str] | None = None) -> int:
    """Entry point (``args``: full argv, program name first); the exit status."""
    args = list(sys.argv if args is None else args)
    opts = _parser().parse_args(remove_ros_args(args=args)[1:])
    if bool(opts.bags) == bool(opts.ergometers):
        raise ParameterError('arguments', opts.bags or opts.ergometers,
                             'must be either bags (offline) or --ergometers (live)')
    if opts.bags:
        return run_crew_offline(opts)
    config = crew_config(opts)
    with ros_session(args) as stop:
        node = None
        try:
            node = CrewNode(opts.ergometers, config, record_path=opts.record,
                            rerun_mode=opts.rerun, rerun_path=opts.rerun_path,
                            rerun_url=opts.rerun_url, rerun_port=opts.rerun_port,
                            depth=opts.depth)
            spin([node], stop)
        except ExternalShutdownException:
            pass
        finally:
            if node is not None:
                node.destroy_node()
    return 0


def run_crew(argv: Sequence[str] | None = None) -> int:
    """``ergorow crew ...``; ``argv`` excludes the program name. The exit status."""
    try:
        return main(['ergorow crew', *(sys.argv[1:] if argv is None else argv)])
    except ErgorowError as err:
        print(f'ergorow crew: {err}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(run_crew())
