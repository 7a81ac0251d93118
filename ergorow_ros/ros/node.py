"""``ergorow_node``: the live node around :class:`~ergorow_ros.stream.pipeline.Pipeline`.

Subscribes ``joint_states``, ``handle/wrench``, ``seat/wrench`` and the optional
``stretcher/wrench`` (relative names, raw CDR, decoded once) and publishes
``joint_torques``, ``joint_moments``, ``kinematics/filtered`` (the bytes of
:func:`~ergorow_ros.msgs.outputs.encode_results`), ``strokes`` (per-stroke summaries and
lumbar alerts of :class:`~ergorow_ros.stream.stroke_tracker.StrokeTracker`) and ``/diagnostics``
once per ``diagnostics.period_s``; optionally it records inputs and outputs into one
rosbag2 bag and logs to Rerun. Parameters: :mod:`ergorow_ros.ros.parameters`; topics, QoS
and diagnostics keys: docs/node.md.

The callbacks only decode, record and queue. A timer (``output.period_s``, 20 ms by
default) pushes the queue into the pipeline in chunks, pops and publishes. The pipeline's
cost is mostly per call, so at 200 Hz joint states with 1 kHz wrenches this takes 0.7 of
the CPU of a step after every joint state (``output.period_s = 0``), for about 6 ms more
median latency on top of ``estimator.lag_s`` (docs/benchmarks.md, "Node").
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
import rclpy
from rclpy.context import Context
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.utilities import remove_ros_args
from sensor_msgs.msg import JointState

from ergorow_ros.errors import ErgorowError
from ergorow_ros.msgs import convert
from ergorow_ros.msgs.outputs import EVENT_TOPICS, OUTPUT_TOPICS, encode_results, report_messages
from ergorow_ros.ros.node_sinks import open_node_recording, open_rerun
from ergorow_ros.ros.parameters import SPECS, NodeSettings, settings_from_values, validate
from ergorow_ros.stream.feed import InputCounters, InputQueue
from ergorow_ros.stream.health import Health, OutputCounters
from ergorow_ros.stream.pipeline import STREAMS, Pipeline
from ergorow_ros.stream.results import Results
from ergorow_ros.stream.stroke_tracker import StrokeReport, StrokeTracker
from ergorow_ros.topics import (
    DIAGNOSTICS,
    HANDLE_WRENCH,
    JOINT_STATES,
    SEAT_WRENCH,
    STRETCHER_WRENCH,
    STROKES,
)

NODE_NAME = 'ergorow'
NO_EVENTS = PublisherEventCallbacks(use_default_callbacks=False)
"""Output publishers get no QoS-event handlers: a reliable, volatile offer suits every
volatile subscriber, and each handler costs the executor time on every message (a third of
its per-message overhead with ten of them). The input subscriptions keep theirs, which warn
about incompatible publishers."""


class ErgorowNode(Node):
    """Joint torques of a rower, live, from joint states and handle and seat wrenches.

    Parameters
    ----------
    context, namespace, parameter_overrides, cli_args
        Passed to :class:`rclpy.node.Node` (node name ``ergorow``).

    Raises
    ------
    ParameterException
        A parameter value is refused (rclpy's InvalidParameterValueException and kin).
    ErgorowError
        A combination of parameters is invalid, or a sink cannot be opened.
    """

    def __init__(self, *, context: Context | None = None, namespace: str | None = None,
                 parameter_overrides: list[Parameter] | None = None,
                 cli_args: list[str] | None = None) -> None:
        super().__init__(NODE_NAME, context=context, namespace=namespace,
                         parameter_overrides=parameter_overrides, cli_args=cli_args)
        self.add_on_set_parameters_callback(validate)
        values = {spec.name: self.declare_parameter(spec.name, spec.declared_default,
                                                    spec.descriptor()).value
                  for spec in SPECS}
        self.settings: NodeSettings = settings_from_values(values)
        s = self.settings
        self.pipeline = Pipeline(s.pipeline, s.params)
        self.tracker = StrokeTracker(s.params)
        self.inputs = {stream: InputCounters() for stream in STREAMS}
        self.outputs = OutputCounters()
        self._queue = InputQueue()
        self._health = Health(self.get_fully_qualified_name(), self.pipeline.lag_s)
        self._last_diagnostics_s = time.monotonic()
        self.writer = open_node_recording(s, self.resolve_topic_name)
        try:
            self.rerun = open_rerun(s, self.pipeline.params)
        except BaseException:
            if self.writer is not None:
                self.writer.close()
            raise
        out_qos = QoSProfile(depth=s.output_depth, reliability=ReliabilityPolicy.RELIABLE)
        self._output_publishers = {
            topic: self.create_publisher(msgtype, topic, out_qos, event_callbacks=NO_EVENTS)
            for topic, msgtype in (*((t, JointState) for t in OUTPUT_TOPICS),
                                   (STROKES, DiagnosticArray))}
        self._recorded = {topic: self.resolve_topic_name(topic)
                          for topic in (*convert.INPUT_TOPICS, *OUTPUT_TOPICS, *EVENT_TOPICS)}
        self._diagnostics = self.create_publisher(DiagnosticArray, DIAGNOSTICS, out_qos,
                                                  event_callbacks=NO_EVENTS)
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=s.depth,
                         reliability=ReliabilityPolicy.RELIABLE if s.reliable_inputs
                         else ReliabilityPolicy.BEST_EFFORT,
                         durability=DurabilityPolicy.VOLATILE)
        self.create_subscription(JointState, JOINT_STATES, self.on_joint_state, qos, raw=True)
        self.create_subscription(WrenchStamped, HANDLE_WRENCH, self.on_handle_wrench, qos,
                                 raw=True)
        self.create_subscription(WrenchStamped, SEAT_WRENCH, self.on_seat_wrench, qos,
                                 raw=True)
        self.create_subscription(WrenchStamped, STRETCHER_WRENCH, self.on_stretcher_wrench,
                                 qos, raw=True)
        self._step_timer = (self.create_timer(s.output_period_s, self.on_step_timer)
                            if s.output_period_s > 0 else None)
        self._diagnostics_timer = self.create_timer(s.diagnostics_period_s,
                                                    self.on_diagnostics_timer)
        self.add_post_set_parameters_callback(self.on_parameters_set)
        self.get_logger().info(
            f'lag {self.pipeline.lag_s:.3f} s, step every {s.output_period_s:g} s, inputs '
            f"{'reliable' if s.reliable_inputs else 'best effort'}, recording "
            f"{self.writer.path if self.writer else 'off'}, rerun {s.rerun_mode}")

    def on_joint_state(self, data: bytes, info: dict) -> None:
        """Queue one joint-state message (and step the pipeline if ``output.period_s`` = 0)."""
        self._receive(JOINT_STATES, data, info)
        if self._step_timer is None:
            self._step()

    def on_handle_wrench(self, data: bytes, info: dict) -> None:
        """Queue one handle wrench message."""
        self._receive(HANDLE_WRENCH, data, info)

    def on_seat_wrench(self, data: bytes, info: dict) -> None:
        """Queue one seat wrench message."""
        self._receive(SEAT_WRENCH, data, info)

    def on_stretcher_wrench(self, data: bytes, info: dict) -> None:
        """Queue one stretcher wrench message (force and torque; optional input)."""
        self._receive(STRETCHER_WRENCH, data, info)

    def _receive(self, topic: str, data: bytes, info: dict) -> None:
        """Count, decode, record and queue one input message; an exception only counts."""
        stream, fields = convert.INPUT_SAMPLES[topic]
        counters = self.inputs[stream]
        counters.count(info.get('publication_sequence_number'))
        try:
            msg = convert.decode(data, convert.INPUT_TOPICS[topic])
            if self.writer is not None:
                self.writer.write(self._recorded[topic], data, self._now_ns(),
                                  info.get('source_timestamp') or None)
            self._queue.add(stream, fields(msg))
        except Exception as err:
            counters.error(err)

    def on_step_timer(self) -> None:
        """Step the pipeline: push the queued inputs, pop, publish."""
        self._step()

    def _step(self) -> None:
        if len(self._queue):
            self._queue.feed(self.pipeline, self.inputs)
        try:
            results = self.pipeline.pop()
            report = self.tracker.push(results)
        except Exception as err:
            self.outputs.error(err)
            return
        if len(results):
            self._while_up(self._publish, results, report)

    def _while_up(self, action: Callable[..., None], *args: object) -> None:
        """Run ``action``; if it fails because a signal shut the context down, stop quietly."""
        try:
            action(*args)
        except Exception:
            if self.context.ok():
                raise

    def _publish(self, results: Results, report: StrokeReport) -> None:
        now_ns = self._now_ns()
        messages = [(topic, data) for topic, _, data in encode_results(results)]
        messages += [(STROKES, data) for _, data in report_messages(report)]
        for topic, data in messages:
            self._output_publishers[topic].publish(data)
            if self.writer is not None:
                self.writer.write(self._recorded[topic], data, now_ns)
        self.outputs.messages += len(messages)
        self.outputs.rows += len(results)
        self.outputs.strokes += len(report.summaries)
        self.outputs.delay_s = (time.time_ns() - int(results.stamp_ns[-1])) * 1e-9
        if self.rerun is not None:
            self.rerun.log_live(results)
            marks = [(e.stamp_ns, f'{e.kind} {e.stroke_index}') for e in report.events]
            marks += [(a.stamp_ns, f'lumbar alert {a.kind} ({a.peak_nm:.0f} N m)')
                      for a in report.alerts]
            if marks:
                self.rerun.log_events(sorted(marks))

    def on_diagnostics_timer(self) -> None:
        """Publish (and record) the per-period diagnostics."""
        self._while_up(self._publish_diagnostics)

    def _publish_diagnostics(self) -> None:
        now = time.monotonic()
        extra = {'recording': str(self.writer.path) if self.writer else 'off',
                 'rerun': self.settings.rerun_mode}
        statuses = self._health.statuses(now - self._last_diagnostics_s,
                                         self.pipeline.diagnostics(), self.inputs,
                                         self.outputs, extra)
        self._last_diagnostics_s = now
        now_ns = self._now_ns()
        data = convert.encode(convert.diagnostic_array(now_ns, statuses))
        self._diagnostics.publish(data)
        if self.writer is not None:
            self.writer.write(DIAGNOSTICS, data, now_ns)

    def on_parameters_set(self, parameters: list[Parameter]) -> None:
        """Apply the one live parameter, ``diagnostics.period_s``."""
        for param in parameters:
            if param.name == 'diagnostics.period_s':
                self._diagnostics_timer.timer_period_ns = round(param.value * 1e9)

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def destroy_node(self) -> None:
        """Close the bag (summary, metadata.yaml) and the Rerun sink, then the node."""
        if self.writer is not None:
            self.writer.close()
        if self.rerun is not None:
            self.rerun.close()
        super().destroy_node()


def _parser() -> argparse.ArgumentParser:
    from ergorow_ros.offline.commands import HelpFormatter

    lines = [f'  {s.name} = {s.default!r}: {s.descriptor().description}' for s in SPECS]
    return argparse.ArgumentParser(
        prog='ergorow node', formatter_class=HelpFormatter,
        description='Live joint torques of a rower (ROS 2 node "ergorow"). ROS arguments '
                    'follow --ros-args: -p name:=value, --params-file config/ergorow_node.yaml, '
                    '-r __ns:=/erg1. See docs/node.md.',
        epilog='parameters:\n' + '\n'.join(lines))


def main(args: Sequence[str] | None = None) -> None:
    """Entry point of ``ergorow_node`` (``args``: full argv, program name first)."""
    args = list(sys.argv if args is None else args)
    _parser().parse_args(remove_ros_args(args=args)[1:])
    rclpy.init(args=args)
    node = None
    try:
        node = ErgorowNode()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:  # a signal's shutdown racing the executor's wait set (ros2cli#854)
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


def run_node(argv: Sequence[str] | None = None) -> int:
    """``ergorow node [--ros-args ...]``: run the node until shut down; the exit status.

    ``argv`` excludes the program name (default ``sys.argv[1:]``). A refused parameter or a
    sink that cannot open ends with status 2 and one line on stderr.
    """
    try:
        main(['ergorow node', *(sys.argv[1:] if argv is None else argv)])
    except (ErgorowError, ParameterException) as err:
        print(f'ergorow node: {err}', file=sys.stderr)
        return 2
    return 0
