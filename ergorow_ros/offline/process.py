"""Offline processing of a bag through the very same pipeline, without middleware.

``ergorow process BAG -o OUTDIR`` reads the bag's messages in log-time order, feeds the
input topics (``joint_states``, ``handle/wrench``, ``seat/wrench`` under any namespace)
to :class:`~ergorow_ros.stream.pipeline.Pipeline` in chunks, and writes ``OUTDIR/<name>/``:
a rosbag2 bag holding every input message (raw bytes, recorded log times) and the outputs
(the node's topics plus the rower drawn as ``rower/markers``, decimated to
``marker_rate_hz``), zstd-compressed by default, plus ``OUTDIR/<name>.rrd`` for Rerun. A
damaged or truncated bag is processed as far as it is intact; what was wrong is listed in
the summary.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
import os
from pathlib import Path
import time

import numpy as np
from tqdm import tqdm

from ergorow_ros.analytics import StrokeSummary
from ergorow_ros.bag import BagMessage, BagReader, BagWriter
from ergorow_ros.errors import BagError, OutputError, ParameterError
from ergorow_ros.model.params import SegmentParams
from ergorow_ros.msgs import convert
from ergorow_ros.msgs.markers import DEFAULT_RATE_HZ, MarkerEncoder
from ergorow_ros.msgs.outputs import EVENT_TOPICS, OUTPUT_TOPICS, encode_results, report_messages
from ergorow_ros.msgs.recording import open_recording
from ergorow_ros.stream import bandwidth_report as bw
from ergorow_ros.stream.feed import InputCounters, InputQueue
from ergorow_ros.stream.pipeline import STREAMS, Pipeline, PipelineConfig
from ergorow_ros.stream.results import Results
from ergorow_ros.stream.stroke_tracker import StrokeReport, StrokeTracker
from ergorow_ros.topics import (
    DIAGNOSTICS,
    JOINT_STATE_TYPE,
    JOINT_STATES,
    MARKER_ARRAY_TYPE,
    MARKERS,
    STROKES,
    WRENCH_STAMPED_TYPE,
)

CHUNK_NS = 500_000_000
"""Inputs are pushed to the pipeline in chunks of this much log time."""


@dataclass
class ProcessSummary:
    """What :func:`process_bag` did."""

    bag: Path
    rrd: Path | None
    namespace: str
    inputs: dict[str, int] = field(default_factory=dict)
    outputs: int = 0
    results: Results = field(default_factory=Results.empty)
    strokes: list[StrokeSummary] = field(default_factory=list)
    partial_strokes: int = 0
    alerts: int = 0
    diagnostics: dict = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)
    decode_errors: int = 0
    replaced: int = 0
    """Messages on output topics of an earlier run, dropped (they are recomputed)."""
    elapsed_s: float = 0.0
    estimator: dict = field(default_factory=dict)
    """The estimator settings (:func:`~ergorow_ros.stream.bandwidth_report.estimator_settings`)."""
    bandwidths: dict = field(default_factory=dict)
    """Per channel, the window, target, cutoff, noise and state at the last row
    (:func:`~ergorow_ros.stream.bandwidth_report.channel_states`)."""
    windows: dict = field(default_factory=dict)
    """Per channel, the window (s) of every row of ``results`` (adaptive filters; else {})."""


def find_namespace(topics: Iterable[str]) -> str:
    """The namespace of the input topics in a bag ('' for the root), by their suffixes.

    Raises
    ------
    BagError
        If no topic, or several namespaces, end in ``joint_states`` (one ergometer per bag).
    """
    found = sorted(t[: -len(JOINT_STATES) - 1] for t in topics
                   if t.endswith('/' + JOINT_STATES))
    if len(found) != 1:
        what = 'no' if not found else f'several ({found})'
        raise BagError('bag', f'has {what} {JOINT_STATES} topics; process one ergometer per '
                       f'bag (topics: {sorted(topics)})')
    return found[0]


def output_dir(out_dir: str | Path, inputs: Iterable[str | Path]) -> Path:
    """Create ``out_dir`` (parents too) for outputs made from the bags ``inputs``.

    Raises
    ------
    OutputError
        ``out_dir`` is one of the inputs or inside one (the outputs would be written into
        the bag they are read from), is a regular file, or cannot be created or written
        (read-only, under ``/proc``, ...); the message names the path and the reason.
    """
    out = Path(out_dir)
    resolved = out.resolve()
    for bag in map(Path, inputs):
        bag = bag.resolve()
        if resolved == bag or bag in resolved.parents:
            raise OutputError(out, f'it is the input bag {bag} or inside it; choose another '
                                   'directory')
    if out.exists() and not out.is_dir():
        raise OutputError(out, 'it is a file, not a directory')
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OutputError(out, err.strerror or str(err)) from None
    system = [top for top in (Path('/proc'), Path('/sys'))
              if resolved == top or top in resolved.parents]
    if system:
        raise OutputError(out, f'{system[0]} holds no files of ours')
    if not os.access(out, os.W_OK | os.X_OK):
        raise OutputError(out, 'the directory is not writable')
    return out


def _input_types(reader: BagReader, topics: Mapping[str, str]) -> list[str]:
    """Check the types of the bag's input topics; the wrench topics of another type.

    ``topics`` maps the bag's input topic names to their relative names. Those of another
    type than their role's are returned (and are not fed: the problem is listed).

    Raises
    ------
    BagError
        The joint-state topic is of another type: nothing can be computed.
    """
    wrong = []
    for topic, role in topics.items():
        info = reader.topics.get(topic)
        want = JOINT_STATE_TYPE if role == JOINT_STATES else WRENCH_STAMPED_TYPE
        if info is None or info.msgtype == want:
            continue
        if role == JOINT_STATES:
            raise BagError(reader.path, f'{topic} is {info.msgtype}, not {want}; nothing to '
                                        'compute')
        wrong.append(topic)
    return wrong


def summary_problems(summary: ProcessSummary) -> list[str]:
    """What makes a run partial, one line each (empty: a complete run).

    The bag's damage and unused topics, undecodable input messages, input streams without
    a message, and rows whose torques are all NaN (joint states without forces, say).
    """
    problems = list(summary.problems)
    if summary.decode_errors:
        problems.append(f'{summary.decode_errors} input messages could not be decoded')
    missing = [stream for stream in ('handle', 'seat')
               if not summary.diagnostics.get(stream, {}).get('accepted')]
    if missing:
        problems.append(f"no accepted {' or '.join(missing)} forces: the torques that need "
                        'them are NaN')
    res = summary.results
    if not len(res):
        problems.append('no result rows')
    elif not np.isfinite(res.torques).any():
        problems.append(f'all {len(res)} result rows have NaN torques')
    return problems


def _chunks(messages: Iterator[BagMessage]) -> Iterator[list[BagMessage]]:
    """Group messages into runs of at most ``CHUNK_NS`` of log time."""
    chunk: list[BagMessage] = []
    start = None
    for msg in messages:
        if start is None:
            start = msg.log_time_ns
        if msg.log_time_ns - start >= CHUNK_NS:
            yield chunk
            chunk, start = [], msg.log_time_ns
        chunk.append(msg)
    if chunk:
        yield chunk


class _Feeder:
    """Decodes input messages into an :class:`InputQueue` and feeds it, as the node does."""

    def __init__(self, pipeline: Pipeline, namespace: str) -> None:
        self.pipeline = pipeline
        self.topics = {f'{namespace}/{t}': t for t in convert.INPUT_TOPICS}
        self.queue = InputQueue()
        self.counters = {stream: InputCounters() for stream in STREAMS}
        self.clock_offset_ns = 0

    @property
    def decode_errors(self) -> int:
        """Input messages that could not be decoded."""
        return sum(c.callback_errors for c in self.counters.values())

    def feed(self, chunk: list[BagMessage]) -> None:
        """Decode the input messages of ``chunk`` and push them to the pipeline."""
        for msg in chunk:
            role = self.topics.get(msg.topic)
            if role is None:
                continue
            stream, fields = convert.INPUT_SAMPLES[role]
            self.counters[stream].count(None)
            try:
                sample = fields(convert.decode(msg.data, msg.msgtype))
            except Exception as err:
                self.counters[stream].error(err)
                continue
            self.queue.add(stream, sample, msg.log_time_ns)  # log time = when it arrived
            if role == JOINT_STATES:
                self.clock_offset_ns = msg.log_time_ns - sample[0]
        self.queue.feed(self.pipeline, self.counters)


def _diagnostics_message(stamp_ns: int, pipeline: Pipeline, feeder: _Feeder) -> bytes:
    """One DiagnosticArray with the run's counters per input stream.

    The node reports these once a second; the offline run once, at the end.
    """
    statuses = []
    for stream, values in pipeline.diagnostics().items():
        values = {**values, 'callback_error': feeder.counters[stream].callback_errors}
        level = 'warn' if values['rejected'] or values['callback_error'] else 'ok'
        statuses.append((f'ergorow process: {stream}', level,
                         f'accepted {values["accepted"]}, rejected {values["rejected"]}',
                         values))
    statuses.append(bw.estimator_status(pipeline, 'ergorow process: estimator'))
    return convert.encode(convert.diagnostic_array(stamp_ns, statuses))


class _Bandwidths:
    """The windows of every row and the update history, collected as rows come out.

    Each update goes into the output bag as a ``/diagnostics`` status (the history; the
    node's recorded ``/diagnostics`` carries the same keys once a period), logged at its
    stamp on the bag's log clock.
    """

    def __init__(self, pipeline: Pipeline, writer: BagWriter) -> None:
        self.pipeline = pipeline
        self.writer = writer
        self.windows: list[dict] = []

    def record(self, results: Results, log_offset_ns: int) -> int:
        """Keep the windows of ``results``; write the updates since the last call."""
        self.windows.append(bw.windows_now(self.pipeline, results.stamp_ns))
        count = 0
        for updates in bw.group_updates(self.pipeline.pop_bandwidth_updates()):
            stamp = int(updates[0].stamp_ns)
            msg = convert.diagnostic_array(
                stamp, [bw.update_status(updates, 'ergorow process: estimator')])
            self.writer.write(DIAGNOSTICS, convert.encode(msg), stamp + log_offset_ns)
            count += 1
        return count

    def joined(self) -> dict:
        """Per channel, the windows of every row recorded, in order."""
        import numpy as np

        parts = [w for w in self.windows if w]
        return {name: np.concatenate([w[name] for w in parts]) for name in parts[0]} \
            if parts else {}


def _write_outputs(writer: BagWriter, namespace: str, results: Results, report: StrokeReport,
                   log_offset_ns: int, lag_ns: int, markers: MarkerEncoder | None) -> int:
    """Write one chunk's outputs, logged when the node would have published them."""
    count = 0
    for topic, stamp, data in encode_results(results):
        writer.write(f'{namespace}/{topic}', data, stamp + lag_ns + log_offset_ns)
        count += 1
    for stamp, data in markers.encode(results) if markers is not None else ():
        writer.write(f'{namespace}/{MARKERS}', data, stamp + lag_ns + log_offset_ns)
        count += 1
    for stamp, data in report_messages(report):
        writer.write(f'{namespace}/{STROKES}', data, stamp + log_offset_ns)
        count += 1
    return count


def _open_output(reader: BagReader, path: Path, namespace: str,
                 input_topics: Mapping[str, str], markers: bool,
                 compression: str | None) -> tuple[BagWriter, set[str]]:
    """The output bag with every topic declared, and the input topics it does not copy.

    ``input_topics`` maps the bag's input topics to their relative names. Inputs keep the
    QoS they were recorded with; the outputs of an earlier run (markers included) are
    replaced (recomputed), not copied next to the new ones; every other topic is copied as
    it is.
    """
    input_qos = {role: reader.topics[topic].qos for topic, role in input_topics.items()
                 if topic in reader.topics}
    replaced = {f'{namespace}/{t}' for t in (*OUTPUT_TOPICS, *EVENT_TOPICS, MARKERS)}
    replaced.add(DIAGNOSTICS)
    writer = open_recording(path, resolve=lambda t: f'{namespace}/{t}', input_qos=input_qos,
                            extra_topics={MARKERS: MARKER_ARRAY_TYPE} if markers else None,
                            compression=compression)
    for topic, info in reader.topics.items():
        if topic not in input_topics and topic not in replaced:
            writer.add_topic(topic, info.msgtype, info.qos)
    return writer, replaced


def _copy_inputs(writer: BagWriter, chunk: list[BagMessage], replaced: set[str],
                 summary: ProcessSummary) -> None:
    """Copy ``chunk`` into the output bag (raw bytes, recorded log times) but ``replaced``."""
    for msg in chunk:
        if msg.topic in replaced:
            summary.replaced += 1
            continue
        writer.write(msg.topic, msg.data, msg.log_time_ns)
        summary.inputs[msg.topic] = summary.inputs.get(msg.topic, 0) + 1


def _run(reader: BagReader, writer: BagWriter, replaced: set[str], feeder: _Feeder,
         tracker: StrokeTracker, markers: MarkerEncoder | None, summary: ProcessSummary,
         bar: tqdm) -> Results:
    """Copy, feed and track every message chunk by chunk, write what comes out; the results.

    The run's counters go in last, as one ``/diagnostics`` message.
    """
    pipeline = feeder.pipeline
    lag_ns = pipeline.config.filt.lag_ns  # the windows' look-ahead (not the adaptive wait)
    parts: list[Results] = []
    bandwidths = _Bandwidths(pipeline, writer)

    def write(results: Results, report: StrokeReport) -> None:
        parts.append(results)
        summary.outputs += _write_outputs(writer, summary.namespace, results, report,
                                          feeder.clock_offset_ns, lag_ns, markers)
        summary.outputs += bandwidths.record(results, feeder.clock_offset_ns)

    for chunk in _chunks(reader.messages()):
        _copy_inputs(writer, chunk, replaced, summary)
        feeder.feed(chunk)
        res = pipeline.pop()
        write(res, tracker.push(res))
        bar.update(len(chunk))
    res = pipeline.flush()
    write(res, tracker.push(res))
    write(Results.empty(), tracker.close())
    results = Results.concatenate(parts)
    summary.windows = bandwidths.joined()
    if len(results):
        last = int(results.stamp_ns[-1])
        writer.write(DIAGNOSTICS, _diagnostics_message(last, pipeline, feeder),
                     last + lag_ns + feeder.clock_offset_ns)
        summary.outputs += 1
    writer.update_custom_data(bw.bag_metadata(pipeline))
    return results


def process_bag(bag_path: str | Path, out_dir: str | Path, *,
                config: PipelineConfig | None = None, params: SegmentParams | None = None,
                rerun: bool = True, progress: bool = True,
                recording_id: str | None = None, rerun_spawn: bool = False,
                rerun_connect: str | None = None, marker_rate_hz: float = DEFAULT_RATE_HZ,
                compression: str | None = 'zstd') -> ProcessSummary:
    """Process ``bag_path`` into ``out_dir``; see the module docstring.

    ``config`` defaults to :meth:`PipelineConfig.adaptive_offline` (the adaptive estimator
    at zero lag; ``ergorow process --online`` passes the node's settings). Outputs are
    logged at their stamp plus the windows' look-ahead (``config.filt.lag_ns``), not the
    adaptive estimator's wait for its updates; the estimator's settings and final windows
    go into the bag's ``custom_data`` and its updates onto ``/diagnostics``
    (:mod:`~ergorow_ros.stream.bandwidth_report`). With ``rerun`` the
    .rrd is written; ``rerun_spawn`` also opens a viewer and ``rerun_connect`` (a
    ``rerun+http://`` URL) also streams to a running one. ``marker_rate_hz`` is the rate
    of ``rower/markers`` in poses per second of sensor time (0: no markers);
    ``compression`` the output bag's chunk compression (``'zstd'``, ``'lz4'`` or None).

    A wrench topic of another type than WrenchStamped is neither fed (its force is missing)
    nor copied, and is listed in ``problems``.

    Raises
    ------
    BagError
        If the input is not a bag at all, has no joint-state topic, its joint states are
        of another type, or the output exists.
    OutputError
        If ``out_dir`` is the input or inside it, a file, or cannot be written.
    """
    started = time.perf_counter()
    reader = BagReader(bag_path)
    namespace = find_namespace(reader.topics)
    name = Path(bag_path).name.removesuffix('.mcap')
    pipeline = Pipeline(config or PipelineConfig.adaptive_offline(), params)
    tracker = StrokeTracker(pipeline.params)
    feeder = _Feeder(pipeline, namespace)
    wrong_types = _input_types(reader, feeder.topics)
    out_dir = output_dir(out_dir, [bag_path])
    if not (marker_rate_hz >= 0):
        raise ParameterError('marker_rate_hz', marker_rate_hz, 'must be >= 0 (0: no markers)')
    markers = MarkerEncoder(pipeline.params, marker_rate_hz) if marker_rate_hz else None
    writer, replaced = _open_output(reader, out_dir / name, namespace, feeder.topics,
                                    markers is not None, compression)
    for topic in wrong_types:  # neither decoded nor copied (the output declares the type)
        del feeder.topics[topic]
        replaced.add(topic)
    summary = ProcessSummary(bag=out_dir / name, rrd=None, namespace=namespace,
                             problems=[*reader.problems, *(
                                 f'{t} is {reader.topics[t].msgtype}, not '
                                 f'{WRENCH_STAMPED_TYPE}: not used, not copied'
                                 for t in wrong_types)])
    bar = tqdm(total=reader.message_count, unit='msg', disable=not progress,
               desc=f'ergorow process {name}')
    with writer:
        summary.results = _run(reader, writer, replaced, feeder, tracker, markers, summary,
                               bar)
    bar.close()
    summary.replaced -= sum(reader.topics[t].message_count for t in wrong_types)
    summary.strokes = tracker.summaries
    summary.partial_strokes = len(tracker.partials)
    summary.alerts = sum(1 for a in tracker.alerts if a.kind == 'start')
    summary.diagnostics = pipeline.diagnostics()
    summary.decode_errors = feeder.decode_errors
    summary.estimator = bw.estimator_settings(pipeline.config.filt)
    summary.bandwidths = bw.channel_states(pipeline)
    if rerun and len(summary.results):
        summary.rrd = _write_rrd(out_dir / f'{name}.rrd', summary.results, pipeline.params,
                                 tracker, recording_id, rerun_spawn, rerun_connect,
                                 summary.windows)
    summary.elapsed_s = time.perf_counter() - started
    return summary


def _write_rrd(path: Path, results: Results, params: SegmentParams, tracker: StrokeTracker,
               recording_id: str | None, spawn: bool, connect_url: str | None,
               windows: Mapping) -> Path:
    from ergorow_ros.viz import RerunLogger

    with RerunLogger(rrd_path=path, recording_id=recording_id, spawn=spawn,
                     connect_url=connect_url) as log:
        log.log_static(params)
        log.log_results(results)
        log.log_bandwidths(results.stamp_ns, windows)
        events = [(e.stamp_ns, f'{e.kind} {e.stroke_index}') for e in tracker.events]
        events += [(a.stamp_ns, f'lumbar alert {a.kind} ({a.peak_nm:.0f} N m)')
                   for a in tracker.alerts]
        if events:
            log.log_events(sorted(events))
        log.log_strokes(tracker.summaries)
    return path
