"""``ergorow_node``: the live node around :class:`~ergorow_ros.stream.pipeline.Pipeline`.

Subscribes ``joint_states``, ``handle/wrench``, ``seat/wrench`` and the optional
``stretcher/wrench`` (relative names, raw CDR) and publishes ``joint_torques``,
``joint_moments``, ``kinematics/filtered`` (the bytes of
:func:`~ergorow_ros.msgs.outputs.encode_results`), ``strokes`` (per-stroke summaries and
lumbar alerts of :class:`~ergorow_ros.stream.stroke_tracker.StrokeTracker`) and
``/diagnostics`` once per ``diagnostics.period_s``; optionally it records inputs and outputs
into one rosbag2 bag and logs to Rerun. Parameters: :mod:`ergorow_ros.ros.parameters`;
topics, QoS and diagnostics keys: docs/node.md.

**One wake per step, not per message.** The input subscriptions belong to a
:class:`TakenGroup`, which no executor waits on: a message never wakes the node. A timer
(``output.period_s``, 20 ms) runs the step: it takes every message each subscription holds
(``take_message`` in a loop, raw bytes), records them, decodes each topic's batch with
numpy (:mod:`ergorow_ros.msgs.cdr`), pushes one chunk per stream into the pipeline with
the step's time as their arrival time, pops, and publishes. The middleware queues what
arrives in between (``qos.depth`` per topic), so the per-step cost is fixed and the
per-message cost is the take, the copy into the bag and the decoding (docs/benchmarks.md,
"Node"). A step that finds a topic's queue half full says so in ``/diagnostics``
(``falling behind``) before the middleware drops anything. With ``output.period_s = 0``
the joint-state subscription wakes the node instead, and each joint state steps it.

Several ergometers in one process: ``ergorow node --ergometers erg1,erg2`` builds one node
per namespace behind one executor (:func:`build_nodes`, :func:`spin_nodes`), each with its
own parameters, diagnostics and recording; another node (a crew node) can share it.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.callback_groups import CallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.exceptions import ParameterException
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription
from rclpy.topic_endpoint_info import TopicEndpointInfo
from rclpy.utilities import remove_ros_args
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray

from ergorow_ros.analytics.metrics import StrokeSummary
from ergorow_ros.errors import ErgorowError
from ergorow_ros.msgs import cdr, convert
from ergorow_ros.msgs.markers import MarkerEncoder
from ergorow_ros.msgs.outputs import EVENT_TOPICS, OUTPUT_TOPICS, encode_results, report_messages
from ergorow_ros.ros.node_sinks import open_node_recording, open_rerun
from ergorow_ros.ros.parameters import (
    SPECS,
    NodeSettings,
    settings_from_values,
    unknown_parameters,
    validate,
)
from ergorow_ros.ros.signals import StopRequest, ros_session, spin
from ergorow_ros.stream.bandwidth_report import bag_metadata, estimator_status, windows_now
from ergorow_ros.stream.feed import InputCounters, InputQueue, count_refused
from ergorow_ros.stream.health import Health, OutputCounters
from ergorow_ros.stream.pipeline import STREAMS, Pipeline, pop_all
from ergorow_ros.stream.results import Results
from ergorow_ros.stream.stroke_tracker import StrokeReport, StrokeTracker
from ergorow_ros.topics import (
    DIAGNOSTICS,
    HANDLE_WRENCH,
    JOINT_STATE_TYPE,
    JOINT_STATES,
    MARKERS,
    SEAT_WRENCH,
    STRETCHER_WRENCH,
    STROKES,
    WRENCH_STAMPED_TYPE,
)

NODE_NAME = 'ergorow'
NO_EVENTS = PublisherEventCallbacks(use_default_callbacks=False)
"""Output publishers get no QoS-event handlers: a reliable, volatile offer suits every
volatile subscriber, and each handler costs the executor time on every wake. The input
subscriptions keep theirs, which warn about incompatible publishers."""
INPUTS = ((JOINT_STATES, JointState), (HANDLE_WRENCH, WrenchStamped),
          (SEAT_WRENCH, WrenchStamped), (STRETCHER_WRENCH, WrenchStamped))
"""Input topics (relative) and their message types."""
INPUT_TYPE_NAMES = {JOINT_STATES: JOINT_STATE_TYPE, HANDLE_WRENCH: WRENCH_STAMPED_TYPE,
                    SEAT_WRENCH: WRENCH_STAMPED_TYPE, STRETCHER_WRENCH: WRENCH_STAMPED_TYPE}
"""Input topics (relative) and the type names their publishers must have."""
BEHIND_FRACTION = 0.5
STEADY = Clock(clock_type=ClockType.STEADY_TIME)
"""The clock of the step and diagnostics timers: draining the middleware is wall-clock work,
so it goes on at its pace under ``use_sim_time`` too, whether ``/clock`` ticks, stalls,
runs fast (``replay --rate``) or goes back (``replay --loop``)."""
"""A step that takes this fraction of ``qos.depth`` from a topic reports falling behind."""


class TakenGroup(CallbackGroup):
    """Subscriptions an executor never waits on: their node takes the messages itself.

    :meth:`can_execute` is False, so :class:`rclpy.executors.Executor` leaves them out of
    its wait set; a message that arrives wakes nothing.
    """

    def can_execute(self, entity: object) -> bool:
        """Never: the node's step takes the messages."""
        return False

    def beginning_execution(self, entity: object) -> bool:
        """Never."""
        return False

    def ending_execution(self, entity: object) -> None:
        """Nothing to do."""


def take_all(sub: Subscription) -> tuple[list[bytes], list[dict]]:
    """Every message ``sub`` (a raw subscription) holds now: bytes and message infos."""
    datas, infos = [], []
    handle = sub.handle
    with handle:
        while (taken := handle.take_message(sub.msg_type, True)) is not None:
            datas.append(taken[0])
            infos.append(taken[1])
    return datas, infos


class ErgorowNode(Node):
    """Joint torques of a rower, live, from joint states and handle and seat wrenches.

    Parameters
    ----------
    context, namespace, parameter_overrides, cli_args
        Passed to :class:`rclpy.node.Node` (node name ``ergorow``).
    step_timer
        Create the step timer of ``output.period_s``; False when the caller steps the node
        (:func:`build_nodes` gives several nodes one timer).

    Raises
    ------
    ParameterException
        A parameter value is refused (rclpy's InvalidParameterValueException and kin).
    ErgorowError
        A combination of parameters is invalid, or a sink cannot be opened.
    """

    def __init__(self, *, context: Context | None = None, namespace: str | None = None,
                 parameter_overrides: list[Parameter] | None = None,
                 cli_args: list[str] | None = None, step_timer: bool = True) -> None:
        super().__init__(NODE_NAME, context=context, namespace=namespace,
                         parameter_overrides=parameter_overrides, cli_args=cli_args)
        self.add_on_set_parameters_callback(validate)
        values = {spec.name: self.declare_parameter(spec.name, spec.declared_default,
                                                    spec.descriptor()).value
                  for spec in SPECS}
        # rclpy keeps the overrides of the command line and params files here; one the
        # node never declares is ignored without a word (no public accessor lists them)
        for warning in unknown_parameters(self._parameter_overrides, self._parameters):
            self.get_logger().warning(warning)
        self.settings: NodeSettings = settings_from_values(values)
        s = self.settings
        self.pipeline = Pipeline(s.pipeline, s.params)
        self.tracker = StrokeTracker(s.params, max_history=0)  # each push returns its own
        self.inputs = {stream: InputCounters() for stream in STREAMS}
        self.outputs = OutputCounters()
        self._queue = InputQueue()
        self._health = Health(self.get_fully_qualified_name(), self.pipeline.lag_s)
        self._last_diagnostics_s = time.monotonic()
        self._step_s = [0.0, 0.0, 0]  # total and longest step time in the period, steps
        self.writer = open_node_recording(s, self.resolve_topic_name, self.get_namespace())
        self.rerun = None
        try:  # a signal or an error during start-up must not leave the bag unclosed
            self.rerun = open_rerun(s, self.pipeline.params, self.get_namespace())
            self._create_endpoints(s, step_timer)
        except BaseException:
            self._close_sinks()
            raise

    def _create_endpoints(self, s: NodeSettings, step_timer: bool) -> None:
        """Publishers, subscriptions and timers of :meth:`__init__` (after the sinks)."""
        out_qos = QoSProfile(depth=s.output_depth, reliability=ReliabilityPolicy.RELIABLE)
        self._output_publishers = {
            topic: self.create_publisher(msgtype, topic, out_qos, event_callbacks=NO_EVENTS)
            for topic, msgtype in (*((t, JointState) for t in OUTPUT_TOPICS),
                                   (STROKES, DiagnosticArray),
                                   *(((MARKERS, MarkerArray),) if s.marker_rate_hz else ()))}
        self.markers = (MarkerEncoder(self.pipeline.params, s.marker_rate_hz)
                        if s.marker_rate_hz else None)
        self._recorded = {topic: self.resolve_topic_name(topic)
                          for topic in (*convert.INPUT_TOPICS, *OUTPUT_TOPICS, *EVENT_TOPICS,
                                        MARKERS)}
        self._diagnostics = self.create_publisher(DiagnosticArray, DIAGNOSTICS, out_qos,
                                                  event_callbacks=NO_EVENTS)
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=s.depth,
                         reliability=ReliabilityPolicy.RELIABLE if s.reliable_inputs
                         else ReliabilityPolicy.BEST_EFFORT,
                         durability=DurabilityPolicy.VOLATILE)
        taken = TakenGroup()
        self._taken: list[tuple[str, Subscription]] = []
        for topic, msgtype in INPUTS:
            wakes = topic == JOINT_STATES and s.output_period_s == 0
            sub = self.create_subscription(
                msgtype, topic, self.on_joint_state if wakes else self.on_taken_message, qos,
                raw=True, callback_group=None if wakes else taken)
            self._taken.append((topic, sub))
        self._step_timer = (self.create_timer(s.output_period_s, self.on_step_timer,
                                              clock=STEADY)
                            if s.output_period_s > 0 and step_timer else None)
        self._diagnostics_timer = self.create_timer(s.diagnostics_period_s,
                                                    self.on_diagnostics_timer, clock=STEADY)
        self.add_post_set_parameters_callback(self.on_parameters_set)
        self.get_logger().info(
            f'lag {self.pipeline.lag_s:.3f} s, step every {s.output_period_s:g} s, inputs '
            f"{'reliable' if s.reliable_inputs else 'best effort'}, recording "
            f"{self.writer.path if self.writer else 'off'}, rerun {s.rerun_mode}")

    def on_taken_message(self, data: bytes, info: dict) -> None:
        """Never called: :meth:`step` takes these subscriptions' messages (:class:`TakenGroup`)."""

    def on_joint_state(self, data: bytes, info: dict) -> None:
        """``output.period_s`` = 0: queue one joint state, take the rest, step."""
        now_ns = self._now_ns()
        self._receive(JOINT_STATES, [data], [info], now_ns)
        self.step(now_ns)

    def on_step_timer(self) -> None:
        """Step the pipeline: take every queued input, push, pop, publish."""
        self.step()

    def step(self, now_ns: int | None = None) -> None:
        """Take the inputs waiting in the middleware, push them, pop and publish the rows.

        ``now_ns`` (default the node clock now) is the arrival time of what is taken.
        """
        started = time.perf_counter()
        self.take_inputs(now_ns)
        try:
            results = self.pipeline.pop()
        except Exception as err:
            self.outputs.error(err)
            return
        self.publish_results(results)
        self.after_publishing(started)

    def take_inputs(self, now_ns: int | None = None) -> None:
        """The first half of :meth:`step`: take, record, decode and push every input.

        Under ``use_sim_time`` nothing is taken before the first ``/clock`` message (the
        inputs stay queued in the middleware), so no input is recorded at log time 0.
        """
        now_ns = self._now_ns() if now_ns is None else now_ns
        if now_ns == 0 and self.get_clock().ros_time_is_active:
            return
        for topic, sub in self._taken:
            try:
                datas, infos = take_all(sub)
            except Exception as err:  # an invalid handle while shutting down, say
                if self.context.ok():
                    self.inputs[convert.INPUT_SAMPLES[topic][0]].error(err)
                continue
            if datas:
                self._receive(topic, datas, infos, now_ns)
        if len(self._queue):
            self._queue.feed(self.pipeline, self.inputs)

    def publish_results(self, results: Results) -> None:
        """The second half of :meth:`step`: strokes, publishing, recording."""
        try:
            report = self.tracker.push(results)
        except Exception as err:
            self.outputs.error(err)
            return
        if len(results):
            self._while_up(self._publish, results, report)

    def after_publishing(self, started: float, updates: int = 1) -> None:
        """The end of :meth:`step`: one of the estimator's window updates, then the step's time.

        An adaptive estimator's update is needed by no row of the step that triggered it
        and by none of the next two (the lag is three steps), so it runs after the rows went
        out, one per step (:meth:`~ergorow_ros.stream.pipeline.Pipeline.run_pending_updates`;
        a row that needs one sooner computes it itself). ``started`` is
        ``time.perf_counter()`` at the start of the step (for ``step_ms_*``; for nodes
        stepped together, the start of their common step); ``updates``: how many to run.
        """
        try:
            if updates:
                self.pipeline.run_pending_updates(most=updates)
        except Exception as err:
            self.outputs.error(err)
        spent = time.perf_counter() - started
        self._step_s = [self._step_s[0] + spent, max(self._step_s[1], spent),
                        self._step_s[2] + 1]

    def _receive(self, topic: str, datas: list[bytes], infos: list[dict], now_ns: int) -> None:
        """Count, decode, record and queue one topic's messages of a step."""
        stream = convert.INPUT_SAMPLES[topic][0]
        counters = self.inputs[stream]
        counters.count_many([i.get('publication_sequence_number') for i in infos])
        batch = cdr.decode_inputs(topic, datas)
        count_refused(self.pipeline, stream, counters, batch.errors, batch.invalid_stamps)
        keep = batch.keep
        if self.writer is not None:
            sent = [i.get('source_timestamp') or None for i in infos]
            if keep is None:
                self.writer.write_many(self._recorded[topic], datas, now_ns, sent)
            else:
                self.writer.write_many(self._recorded[topic], [datas[k] for k in keep], now_ns,
                                       [sent[k] for k in keep])
        self._queue.add_batch(stream, batch.stamp_ns, batch.labels, batch.values,
                              self._arrival_ns(now_ns))

    def _while_up(self, action: Callable[..., None], *args: object) -> None:
        """Run ``action``; if it fails because a signal shut the context down, stop quietly."""
        try:
            action(*args)
        except Exception:
            if self.context.ok():
                raise

    def _publish(self, results: Results, report: StrokeReport) -> None:
        now_ns = self._now_ns()
        by_topic: dict[str, list[bytes]] = {topic: [] for topic in self._output_publishers}
        for topic, _, data in encode_results(results):
            by_topic[topic].append(data)
        by_topic[STROKES] += [data for _, data in report_messages(report)]
        if self.markers is not None:
            by_topic[MARKERS] = [data for _, data in self.markers.encode(results)]
        count = 0
        for topic, datas in by_topic.items():
            if self.writer is not None:  # first: a signal between the two leaves the bag
                self.writer.write_many(self._recorded[topic], datas, now_ns)  # complete
            publish = self._output_publishers[topic].publish
            for data in datas:
                publish(data)
            count += len(datas)
        self.outputs.messages += count
        self.outputs.rows += len(results)
        self.outputs.strokes += len(report.summaries)
        for summary in report.summaries:
            self.get_logger().info(stroke_line(summary))
        self.outputs.delay_s = (now_ns - int(results.stamp_ns[-1])) * 1e-9
        if self.rerun is not None:
            self.rerun.log_live(results)
            self.rerun.log_bandwidths(results.stamp_ns,
                                      windows_now(self.pipeline, results.stamp_ns))
            marks = [(e.stamp_ns, f'{e.kind} {e.stroke_index}') for e in report.events]
            marks += [(a.stamp_ns, f'lumbar alert {a.kind} ({a.peak_nm:.0f} N m)')
                      for a in report.alerts]
            if marks:
                self.rerun.log_events(sorted(marks))
            self.rerun.log_strokes(report.summaries)

    def on_diagnostics_timer(self) -> None:
        """Publish (and record) the per-period diagnostics."""
        self._while_up(self._publish_diagnostics)

    def falling_behind(self, backlog: dict[str, int], waited_s: float) -> list[str]:
        """What says the node falls behind, before anything is dropped (module notes).

        ``backlog``: most messages taken from a topic in one step of the period;
        ``waited_s``: how long the oldest row has waited for its forces.
        """
        s = self.settings
        limit = BEHIND_FRACTION * s.depth
        out = [f'{stream}: {n} of qos.depth {s.depth} messages queued at one step'
               for stream, n in backlog.items() if n >= max(limit, 2)]
        if waited_s > BEHIND_FRACTION * s.pipeline.stall_timeout_s:
            out.append(f'rows waited {waited_s:.2f} s for forces (stall after '
                       f'{s.pipeline.stall_timeout_s:g} s without one)')
        return out

    def wrong_type_publishers(self) -> dict[str, list[str]]:
        """Publishers of another message type on an input topic, per stream (from the graph).

        DDS never matches them with the node's subscriptions, so their messages are not
        received at all; only the ROS graph shows them. One graph query per call
        (``get_topic_names_and_types``, answered from the local graph cache); the
        publishers of a topic are listed only when it carries a foreign type.
        """
        out: dict[str, list[str]] = {}
        types = dict(self.get_topic_names_and_types())
        for topic, _ in self._taken:
            name = self._recorded[topic]
            want = INPUT_TYPE_NAMES[topic]
            if all(t == want for t in types.get(name, ())):
                continue
            found = [f'{info.topic_type} from {_node_of(info)}'
                     for info in self.get_publishers_info_by_topic(name)
                     if info.topic_type != want]
            if found:
                out[convert.INPUT_SAMPLES[topic][0]] = sorted(found)
        return out

    def _publish_diagnostics(self) -> None:
        now = time.monotonic()
        total_s, longest_s, steps = self._step_s
        self._step_s = [0.0, 0.0, 0]
        backlog = {stream: c.period_backlog() for stream, c in self.inputs.items()}
        diag = self.pipeline.diagnostics()
        extra = {'recording': str(self.writer.path) if self.writer else 'off',
                 'clock': self._clock_state(),
                 'rerun': self.settings.rerun_mode,
                 'step_ms_mean': round(1e3 * total_s / steps, 3) if steps else 0.0,
                 'step_ms_max': round(1e3 * longest_s, 3),
                 **self.tracker.diagnostics(),
                 **{f'backlog.{stream}': n for stream, n in backlog.items()}}
        behind = self.falling_behind(backlog, float(diag['joint_states'].get('waited_s', 0)))
        statuses = self._health.statuses(now - self._last_diagnostics_s, diag, self.inputs,
                                         self.outputs, extra, behind,
                                         self.wrong_type_publishers())
        statuses.append(estimator_status(self.pipeline,
                                         f'{self.get_fully_qualified_name()}: estimator'))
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

    def _clock_state(self) -> str:
        """'system', 'sim' (``use_sim_time``, ``/clock`` received) or 'waiting for /clock'."""
        if not self.get_clock().ros_time_is_active:
            return 'system'
        return 'sim' if self._now_ns() else 'waiting for /clock'

    def _arrival_ns(self, now_ns: int) -> int:
        """The arrival time of inputs taken at node-clock time ``now_ns``.

        The node clock (the bag's log times), except under ``use_sim_time`` with ``/clock``
        active: simulated time stands still, runs fast or goes back with the player, while
        stalls are about whether data still arrives, so arrivals use the system clock.
        """
        return time.time_ns() if self.get_clock().ros_time_is_active else now_ns

    def shutdown_summary(self) -> str:
        """One line for the end of the run: rows, strokes, inputs, rejections, the bag."""
        diag = self.pipeline.diagnostics()
        parts = [f'{self.outputs.rows} result rows, {self.outputs.strokes} strokes']
        for stream, counters in self.inputs.items():
            if not counters.received and stream == 'stretcher':
                continue
            rejected = int(diag.get(stream, {}).get('rejected', 0))
            parts.append(f'{stream} {counters.received} received, {rejected} rejected, '
                         f'{counters.lost} lost, {counters.callback_errors} undecodable')
        if self.outputs.errors:
            parts.append(f'{self.outputs.errors} failed steps ({self.outputs.last_error})')
        parts.append(f"bag {self.writer.path if self.writer else 'off'}")
        return '; '.join(parts)

    def destroy_node(self) -> None:
        """Log the shutdown summary, close the bag, the Rerun sink, then the node.

        The bag gets its summary and metadata.yaml, with the estimator's settings and final
        windows in ``custom_data`` (:func:`~ergorow_ros.stream.bandwidth_report.bag_metadata`).
        """
        try:
            self.get_logger().info('shutting down: ' + self.shutdown_summary())
        except Exception:  # the logger of a context already shut down: print nothing
            pass
        if self.writer is not None and not self.writer.closed:
            self.writer.update_custom_data(bag_metadata(self.pipeline))
        self._close_sinks()
        super().destroy_node()

    def _close_sinks(self) -> None:
        """Close the bag (summary, metadata.yaml) and the Rerun sink."""
        if self.writer is not None:
            self.writer.close()
        if self.rerun is not None:
            self.rerun.close()


def stroke_line(s: StrokeSummary) -> str:
    """The log line of one completed stroke (the PM5's figures and the peak force)."""
    return (f'stroke {s.index}: {s.rate_spm:.1f} spm, drive {s.drive_s:.2f} s, ratio '
            f'{s.ratio:.2f}, length {s.drive_length_m:.2f} m, peak force {s.peak_force_n:.0f} N, '
            f'work {s.work_j:.0f} J, power {s.stroke_power_w:.0f} W')


def _node_of(info: TopicEndpointInfo) -> str:
    """The node of a graph endpoint, ``/ns/name`` (DDS may know the endpoint first)."""
    if info.node_name.startswith('_NODE_NAME_UNKNOWN'):
        return 'a node not yet discovered'
    return f'{info.node_namespace.rstrip("/")}/{info.node_name}'


def build_nodes(ergometers: Sequence[str] = (), *, context: Context | None = None,
                parameter_overrides: list[Parameter] | None = None) -> list[ErgorowNode]:
    """One :class:`ErgorowNode` per ergometer namespace (``erg1`` -> ``/erg1``).

    With no ``ergometers``, one node in the namespace of the command line (``-r __ns:=``).
    Every node reads its own parameters (a params file can address ``/erg1/ergorow``, or
    ``/**`` for all). Nodes of one ``output.period_s`` share one step timer (on the first
    of them), which steps them in turn: one executor wake per period for all, not one per
    node. A node that fails to build destroys the ones built before it.
    """
    namespaces = ['/' + e.strip().strip('/') for e in ergometers if e.strip()] or [None]
    shared = len(namespaces) > 1
    nodes: list[ErgorowNode] = []
    try:
        for namespace in namespaces:
            nodes.append(ErgorowNode(context=context, namespace=namespace,
                                     parameter_overrides=parameter_overrides,
                                     step_timer=not shared))
    except BaseException:
        for node in nodes:
            node.destroy_node()
        raise
    if shared:
        periods: dict[float, list[ErgorowNode]] = {}
        for node in nodes:
            if node.settings.output_period_s > 0:
                periods.setdefault(node.settings.output_period_s, []).append(node)
        for period, group in periods.items():
            group[0].create_timer(period, lambda group=group: step_all(group), clock=STEADY)
    return nodes


def step_all(nodes: Sequence[ErgorowNode]) -> None:
    """Step ``nodes`` together (the shared step timer of :func:`build_nodes`).

    Each takes and pushes its inputs, then one :func:`~ergorow_ros.stream.pipeline.pop_all`
    computes the models of all their rows at once (bit for bit each node's own), then each
    tracks strokes and publishes; then the oldest of their estimators' window updates runs
    (one per step in all: :meth:`ErgorowNode.after_publishing`). If that pop raises, each
    node pops on its own, so the error is counted by the node it belongs to.
    """
    started = time.perf_counter()
    for node in nodes:
        node.take_inputs()
    try:
        results = pop_all([node.pipeline for node in nodes])
    except Exception:
        results = []
        for node in nodes:
            try:
                results.append(node.pipeline.pop())
            except Exception as err:
                node.outputs.error(err)
                results.append(Results.empty())
    for node, res in zip(nodes, results, strict=True):
        node.publish_results(res)
    due = {node: node.pipeline.next_update_ns for node in nodes}
    due = {node: stamp for node, stamp in due.items() if stamp is not None}
    oldest = min(due, key=due.get, default=None)
    for node in nodes:  # one window update per step in all, the oldest first
        node.after_publishing(started, updates=int(node is oldest))


def spin_nodes(nodes: Sequence[Node], executor: Executor | None = None,
               stop: StopRequest | None = None) -> None:
    """Spin ``nodes`` (ergometer nodes, a crew node, ...) behind one executor until shutdown.

    The executor (default a :class:`SingleThreadedExecutor` of the nodes' context) wakes
    for the nodes' timers only: their inputs are taken in each step (:class:`TakenGroup`).
    ``stop``: the :func:`~ergorow_ros.ros.signals.ros_session`'s request, if any
    (:func:`~ergorow_ros.ros.signals.spin`).
    """
    spin(nodes, stop, executor=executor)


def _parser() -> argparse.ArgumentParser:
    from ergorow_ros.offline.commands import HelpFormatter

    lines = [f'  {s.name} = {s.default!r}: {s.descriptor().description}' for s in SPECS]
    parser = argparse.ArgumentParser(
        prog='ergorow node', formatter_class=HelpFormatter,
        description='Live joint torques of a rower (ROS 2 node "ergorow"). ROS arguments '
                    'follow --ros-args: -p name:=value, --params-file config/ergorow_node.yaml, '
                    '-r __ns:=/erg1. See docs/node.md.',
        epilog='parameters:\n' + '\n'.join(lines))
    parser.add_argument('--ergometers', default='', metavar='NS[,NS...]',
                        help='host one node per namespace in this process, e.g. '
                             'erg1,erg2 (instead of -r __ns:=/erg1)')
    return parser


def main(args: Sequence[str] | None = None) -> None:
    """Entry point of ``ergorow_node`` (``args``: full argv, program name first)."""
    args = list(sys.argv if args is None else args)
    options = _parser().parse_args(remove_ros_args(args=args)[1:])
    with ros_session(args) as stop:
        nodes: list[ErgorowNode] = []
        try:
            nodes = build_nodes(options.ergometers.split(','))
            spin_nodes(nodes, stop=stop)
        except ExternalShutdownException:
            pass
        finally:
            for node in nodes:
                node.destroy_node()


def run_node(argv: Sequence[str] | None = None) -> int:
    """``ergorow node [--ergometers NS,...] [--ros-args ...]``: run until shut down.

    ``argv`` excludes the program name (default ``sys.argv[1:]``). A refused parameter or a
    sink that cannot open ends with status 2 and one line on stderr.
    """
    try:
        main(['ergorow node', *(sys.argv[1:] if argv is None else argv)])
    except (ErgorowError, ParameterException) as err:
        print(f'ergorow node: {err}', file=sys.stderr)
        return 2
    return 0
