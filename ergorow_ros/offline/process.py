"""Offline processing of a bag through the very same pipeline, without middleware.

``ergorow process BAG -o OUTDIR`` reads the bag's messages in log-time order, feeds the
input topics (``joint_states``, ``handle/wrench``, ``seat/wrench`` under any namespace)
to :class:`~ergorow_ros.stream.pipeline.Pipeline` in chunks, and writes ``OUTDIR/<name>/``:
a rosbag2 bag holding every input message (raw bytes, recorded log times) and the outputs
(the node's topics plus the rower drawn as ``rower/markers``, decimated to
``marker_rate_hz``), zstd-compressed by default, plus ``OUTDIR/<name>.rrd`` for Rerun. A
damaged or truncated bag is processed as far as it is intact; what was wrong is listed in
the summary.

Memory stays flat in the bag's length: messages are read, decoded (in one batch per topic
and chunk, :mod:`ergorow_ros.msgs.cdr`), processed and written chunk by chunk, the .rrd is
streamed to its file in batches of 10 s of rows, and what is kept for the printed summary
(stroke summaries, the mean torque over the cycle) grows with the strokes, not the rows.
Only ``keep_results=True`` (library callers that want the arrays) keeps every row.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
import os
from pathlib import Path
import time

import numpy as np
from tqdm import tqdm

from ergorow_ros.analytics import StrokeSummary, phase_normalise
from ergorow_ros.bag import BagMessage, BagReader, BagWriter
from ergorow_ros.errors import BagError, OutputError, ParameterError
from ergorow_ros.model.params import SegmentParams
from ergorow_ros.msgs import cdr, convert
from ergorow_ros.msgs.markers import DEFAULT_RATE_HZ, MarkerEncoder
from ergorow_ros.msgs.outputs import EVENT_TOPICS, OUTPUT_TOPICS, encode_results, report_messages
from ergorow_ros.msgs.recording import open_recording
from ergorow_ros.stream import bandwidth_report as bw
from ergorow_ros.stream.feed import InputCounters, InputQueue, count_refused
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
CYCLE_POINTS = 101
"""Points of the cycle axis (0..100 %) of :attr:`ProcessSummary.cycle_torques`."""
_CYCLE_MARGIN_NS = 1_000_000_000
"""Rows kept before the end of the last complete stroke (the next one's catch), ns."""


@dataclass
class ProcessSummary:
    """What :func:`process_bag` did."""

    bag: Path
    rrd: Path | None
    namespace: str
    inputs: dict[str, int] = field(default_factory=dict)
    outputs: int = 0
    results: Results = field(default_factory=Results.empty)
    """Every row, with ``keep_results=True`` only (else empty; see :attr:`rows`)."""
    rows: int = 0
    """Kinematic samples (rows) the pipeline produced."""
    torque_rows: int = 0
    """Rows with at least one finite paper torque."""
    cycle_torques: np.ndarray | None = None
    """(CYCLE_POINTS, 8) paper torques T1..T8 (N m) on the cycle axis (drive 0-40 %),
    mean over the complete strokes (:func:`~ergorow_ros.analytics.phase_profile`); None
    without a complete stroke."""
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
    if not summary.rows:
        problems.append('no result rows')
    elif not summary.torque_rows:
        problems.append(f'all {summary.rows} result rows have NaN torques')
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
    """Decodes input messages into an :class:`InputQueue` and feeds it, as the node does.

    Each chunk's messages are decoded per topic in one batch
    (:func:`cdr.decode_joint_states`, :func:`cdr.decode_wrenches`), with their log times as
    arrival times.
    """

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
        taken: dict[str, tuple[list[bytes], list[int]]] = {}
        for msg in chunk:
            role = self.topics.get(msg.topic)
            if role is None:
                continue
            if msg.msgtype != convert.INPUT_TOPICS[role]:
                self.counters[convert.INPUT_SAMPLES[role][0]].count(None)
                self.counters[convert.INPUT_SAMPLES[role][0]].error(
                    f'TypeError: {msg.topic} is {msg.msgtype}, not {convert.INPUT_TOPICS[role]}')
                continue
            datas, log_ns = taken.setdefault(role, ([], []))
            datas.append(msg.data)
            log_ns.append(msg.log_time_ns)
        for role, (datas, log_ns) in taken.items():
            self._queue(role, datas, np.asarray(log_ns, dtype=np.int64))
        self.queue.feed(self.pipeline, self.counters)

    def _queue(self, role: str, datas: list[bytes], log_ns: np.ndarray) -> None:
        """Count and decode one topic's messages; queue them, arriving at their log times.

        The batch decoders give, bit for bit, what rclpy's ``deserialize_message`` and the
        field readers of :mod:`~ergorow_ros.msgs.convert` give message by message
        (``test/test_process.py``); a message that does not decode is a callback error, a
        header nanosec >= 1e9 an ``invalid_stamp`` rejection, as in the node
        (:func:`~ergorow_ros.stream.feed.count_refused`).
        """
        stream = convert.INPUT_SAMPLES[role][0]
        counters = self.counters[stream]
        counters.count_many([None] * len(datas))
        batch = cdr.decode_inputs(role, datas)
        count_refused(self.pipeline, stream, counters, batch.errors, batch.invalid_stamps)
        stamps = batch.stamp_ns
        if batch.keep is not None:
            log_ns = log_ns[batch.keep]
        self.queue.add_batch(stream, stamps, batch.labels, batch.values, log_ns)
        if role == JOINT_STATES and len(stamps):
            self.clock_offset_ns = int(log_ns[-1] - stamps[-1])


class _CycleMean:
    """The mean of the paper torques over the complete strokes on the cycle axis, online.

    Keeps the rows since the last complete stroke's end (at most ``history_s``) and adds
    each stroke's curve (:func:`phase_normalise`) to a sum as its summary comes.
    """

    def __init__(self, history_s: float = 60.0) -> None:
        self._stamp = np.zeros(0, dtype=np.int64)
        self._torques = np.zeros((0, 8))
        self._history_ns = round(history_s * 1e9)
        self.sum = np.zeros((CYCLE_POINTS, 8))
        self.count = 0

    def push(self, results: Results, summaries: list[StrokeSummary]) -> None:
        """Add the rows of ``results``, then the curves of the strokes just completed."""
        stamp = np.concatenate([self._stamp, results.stamp_ns])
        torques = np.concatenate([self._torques, results.torques])
        back = np.flatnonzero(np.diff(stamp) <= 0)  # a new clock epoch starts over
        start = int(back[-1]) + 1 if back.size else 0
        stamp, torques = stamp[start:], torques[start:]
        for s in summaries:
            if len(stamp) > 1 and stamp[0] <= s.catch_ns and s.end_ns <= stamp[-1]:
                self.sum += phase_normalise(stamp, torques, s, CYCLE_POINTS)
                self.count += 1
        if len(stamp):
            keep = stamp >= max([int(stamp[-1]) - self._history_ns,
                                 *(s.end_ns - _CYCLE_MARGIN_NS for s in summaries)])
            stamp, torques = stamp[keep], torques[keep]
        self._stamp, self._torques = stamp, torques

    @property
    def mean(self) -> np.ndarray | None:
        """(CYCLE_POINTS, 8) mean curve, or None before the first complete stroke."""
        return self.sum / self.count if self.count else None


class _RrdStream:
    """The .rrd, written as the rows come (:class:`~ergorow_ros.viz.RerunLogger`).

    Rows, events and strokes are sent in batches of at least ``batch_s`` of rows (Rerun's
    cost is mostly per send), so at most that much is held; opened at the first rows, so a
    run without rows writes no file.
    """

    def __init__(self, path: Path, params: SegmentParams, recording_id: str | None,
                 spawn: bool, connect_url: str | None, footer: bool,
                 batch_s: float = 10.0) -> None:
        self.path = path
        self._params = params
        self._sinks = {'recording_id': recording_id, 'spawn': spawn,
                       'connect_url': connect_url, 'rrd_footer': footer}
        self._batch_ns = round(batch_s * 1e9)
        self._rows: list[Results] = []
        self._windows: list[Mapping[str, np.ndarray]] = []
        self._report = StrokeReport()
        self._log = None

    def push(self, results: Results, report: StrokeReport,
             windows: Mapping[str, np.ndarray]) -> None:
        """Queue one chunk's rows, windows and tracker report; send once a batch is full.

        ``windows``: the estimator's, per channel, one per row (empty for a fixed filter).
        """
        if len(results):
            self._rows.append(results)
            if windows:
                self._windows.append(windows)
        self._report.extend(report)
        if self._rows and (self._rows[-1].stamp_ns[-1] - self._rows[0].stamp_ns[0]
                           >= self._batch_ns):
            self._send()

    def _send(self) -> None:
        """Log the queued rows, their stroke events and alerts, and the complete strokes."""
        rows, report = Results.concatenate(self._rows), self._report
        parts, self._windows = self._windows, []
        windows = {name: np.concatenate([w[name] for w in parts]) for name in parts[0]} \
            if parts else {}
        self._rows, self._report = [], StrokeReport()
        if self._log is None:
            if not len(rows):
                return
            from ergorow_ros.viz import RerunLogger

            self._log = RerunLogger(rrd_path=self.path, **self._sinks)
            self._log.log_static(self._params)
        self._log.log_results(rows)
        self._log.log_bandwidths(rows.stamp_ns, windows)
        events = [(e.stamp_ns, f'{e.kind} {e.stroke_index}') for e in report.events]
        events += [(a.stamp_ns, f'lumbar alert {a.kind} ({a.peak_nm:.0f} N m)')
                   for a in report.alerts]
        if events:
            self._log.log_events(events)
        self._log.log_strokes(report.summaries)

    def close(self) -> Path | None:
        """Send what is queued, flush and close; the file's path, or None if no rows came."""
        self._send()
        if self._log is None:
            return None
        self._log.close()
        return self.path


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

    def __init__(self, pipeline: Pipeline, writer: BagWriter, keep: bool) -> None:
        self.pipeline = pipeline
        self.writer = writer
        self.keep = keep
        self.windows: list[dict] = []

    def record(self, results: Results, log_offset_ns: int) -> tuple[int, dict]:
        """Write the updates since the last call; the messages written, ``results``' windows.

        The windows (per channel, one per row) are kept with ``keep``.
        """
        windows = bw.windows_now(self.pipeline, results.stamp_ns)
        if self.keep:
            self.windows.append(windows)
        count = 0
        for updates in bw.group_updates(self.pipeline.pop_bandwidth_updates()):
            stamp = int(updates[0].stamp_ns)
            msg = convert.diagnostic_array(
                stamp, [bw.update_status(updates, 'ergorow process: estimator')])
            self.writer.write(DIAGNOSTICS, convert.encode(msg), stamp + log_offset_ns)
            count += 1
        return count, windows

    def joined(self) -> dict:
        """Per channel, the windows of every row recorded, in order."""
        import numpy as np

        parts = [w for w in self.windows if w]
        return {name: np.concatenate([w[name] for w in parts]) for name in parts[0]} \
            if parts else {}


def _write_outputs(writer: BagWriter, namespace: str, results: Results, report: StrokeReport,
                   log_offset_ns: int, lag_ns: int, markers: MarkerEncoder | None) -> int:
    """Write one chunk's outputs, logged when the node would have published them."""
    batch = []
    shift = lag_ns + log_offset_ns
    batch += [(f'{namespace}/{topic}', data, stamp + shift)
              for topic, stamp, data in encode_results(results)]
    if markers is not None:
        batch += [(f'{namespace}/{MARKERS}', data, stamp + shift)
                  for stamp, data in markers.encode(results)]
    batch += [(f'{namespace}/{STROKES}', data, stamp + log_offset_ns)
              for stamp, data in report_messages(report)]
    writer.write_batch(batch)
    return len(batch)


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
    kept = [(msg.topic, msg.data, msg.log_time_ns) for msg in chunk
            if msg.topic not in replaced]
    summary.replaced += len(chunk) - len(kept)
    writer.write_batch(kept)
    for topic, _, _ in kept:
        summary.inputs[topic] = summary.inputs.get(topic, 0) + 1


def _run(reader: BagReader, writer: BagWriter, replaced: set[str], feeder: _Feeder,
         tracker: StrokeTracker, markers: MarkerEncoder | None, summary: ProcessSummary,
         bar: tqdm, rrd: _RrdStream | None, keep_results: bool) -> None:
    """Copy, feed and track every message chunk by chunk, write and log what comes out.

    The run's counters go in last, as one ``/diagnostics`` message.
    """
    pipeline = feeder.pipeline
    lag_ns = pipeline.config.filt.lag_ns  # the windows' look-ahead (not the adaptive wait)
    parts: list[Results] = []
    bandwidths = _Bandwidths(pipeline, writer, keep_results)
    cycle = _CycleMean()
    last = None

    def write(results: Results, report: StrokeReport) -> None:
        nonlocal last
        summary.outputs += _write_outputs(writer, summary.namespace, results, report,
                                          feeder.clock_offset_ns, lag_ns, markers)
        count, windows = bandwidths.record(results, feeder.clock_offset_ns)
        summary.outputs += count
        summary.rows += len(results)
        summary.torque_rows += int(np.isfinite(results.torques).any(axis=1).sum())
        if len(results):
            last = int(results.stamp_ns[-1])
        cycle.push(results, report.summaries)
        if rrd is not None:
            rrd.push(results, report, windows)
        if keep_results:
            parts.append(results)

    for chunk in _chunks(reader.messages()):
        _copy_inputs(writer, chunk, replaced, summary)
        feeder.feed(chunk)
        res = pipeline.pop()
        write(res, tracker.push(res))
        bar.update(len(chunk))
    res = pipeline.flush()
    write(res, tracker.push(res))
    write(Results.empty(), tracker.close())
    summary.results = Results.concatenate(parts)
    summary.cycle_torques = cycle.mean
    summary.windows = bandwidths.joined()
    if last is not None:
        writer.write(DIAGNOSTICS, _diagnostics_message(last, pipeline, feeder),
                     last + lag_ns + feeder.clock_offset_ns)
        summary.outputs += 1
    writer.update_custom_data(bw.bag_metadata(pipeline))


def process_bag(bag_path: str | Path, out_dir: str | Path, *,
                config: PipelineConfig | None = None, params: SegmentParams | None = None,
                rerun: bool = True, progress: bool = True,
                recording_id: str | None = None, rerun_spawn: bool = False,
                rerun_connect: str | None = None, marker_rate_hz: float = DEFAULT_RATE_HZ,
                compression: str | None = 'zstd', keep_results: bool = True,
                rrd_footer: bool = True) -> ProcessSummary:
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
    ``keep_results`` keeps every row in :attr:`ProcessSummary.results` (memory grows with
    the bag, about 0.5 kB a row); ``ergorow process`` does not. ``rrd_footer`` ends the
    .rrd with Rerun's chunk manifest; with it Rerun's file sink grows in memory until the
    end (:func:`~ergorow_ros.viz.rerun_sinks.make_sinks`).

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
    rrd = (_RrdStream(out_dir / f'{name}.rrd', pipeline.params, recording_id, rerun_spawn,
                      rerun_connect, rrd_footer) if rerun else None)
    try:
        with writer:
            _run(reader, writer, replaced, feeder, tracker, markers, summary, bar, rrd,
                 keep_results)
    finally:
        bar.close()
        if rrd is not None:
            summary.rrd = rrd.close()
    summary.replaced -= sum(reader.topics[t].message_count for t in wrong_types)
    summary.strokes = tracker.summaries
    summary.partial_strokes = len(tracker.partials)
    summary.alerts = sum(1 for a in tracker.alerts if a.kind == 'start')
    summary.diagnostics = pipeline.diagnostics()
    summary.decode_errors = feeder.decode_errors
    summary.estimator = bw.estimator_settings(pipeline.config.filt)
    summary.bandwidths = bw.channel_states(pipeline)
    summary.elapsed_s = time.perf_counter() - started
    return summary
