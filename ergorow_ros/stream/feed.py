"""Decoded input samples queued between pipeline steps and pushed as one chunk per stream.

The pipeline's cost is mostly per call, not per sample, so the node queues what it takes
from the middleware during a step (decoded in batches, with the time it took them) and
pushes each stream as one chunk: every wrench stream in one call, consecutive joint states
with the same names and length in one ``push_joint_states`` call. Chunked pushes give the
same results as pushing sample by sample (the estimator screens and fits per sample;
``test/test_node.py`` compares the node against single pushes). A chunk whose push raises
is retried sample by sample, so one message that makes the pipeline raise is counted as a
callback error and the others still count.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from ergorow_ros.errors import StampError
from ergorow_ros.stream.pipeline import Pipeline


@dataclass
class InputCounters:
    """What the node saw of one input stream before the pipeline.

    Attributes
    ----------
    received : messages taken from the middleware.
    callback_errors : messages whose handling raised (undecodable CDR, a pipeline error).
    last_error : text of the latest such exception.
    lost : messages missing from the publisher's sequence numbers (lost in transport;
        meaningful with one publisher per topic).
    backlog : most messages taken in one step since the last :meth:`period_backlog`.
    """

    received: int = 0
    callback_errors: int = 0
    last_error: str = ''
    lost: int = 0
    backlog: int = 0
    _last_sequence: int | None = field(default=None, repr=False)

    def count(self, sequence: int | None) -> None:
        """Count one received message with its publication sequence number (or None)."""
        self.count_many([sequence])

    def count_many(self, sequences: Sequence[int | None]) -> None:
        """Count the messages of one step with their sequence numbers (None: unknown)."""
        n = len(sequences)
        self.received += n
        self.backlog = max(self.backlog, n)
        if not n:
            return
        first, last = sequences[0], sequences[-1]
        previous = self._last_sequence
        if first and last and last - first == n - 1 and first > 0 and (
                previous is None or first == previous + 1):
            self._last_sequence = last  # consecutive: nothing lost (the usual case)
            return
        known = [s for s in sequences if s is not None and s > 0]
        if not known:
            return
        steps = np.diff(np.asarray([known[0] if previous is None else previous, *known]))
        self.lost += int(steps[steps > 1].sum() - (steps > 1).sum())
        self._last_sequence = max(known[-1], previous or 0)

    def period_backlog(self) -> int:
        """The largest step backlog since the previous call, and start a new period."""
        backlog, self.backlog = self.backlog, 0
        return backlog

    def error(self, err: BaseException | str, count: int = 1) -> None:
        """Count ``count`` messages whose handling raised ``err`` (or failed for a reason)."""
        self.callback_errors += count
        self.last_error = err if isinstance(err, str) else f'{type(err).__name__}: {err}'


def count_refused(pipeline: Pipeline, stream: str, counters: InputCounters,
                  errors: Sequence[tuple[int, str]], invalid_stamps: int) -> None:
    """Count the messages of a decoded batch that were refused (the node and ``process``).

    A header stamp that is not a time (``invalid_stamp``, nanosec >= 1e9) is the pipeline's
    own rejection (:meth:`Pipeline.reject`); any other reason (undecodable CDR) a callback
    error of ``counters``.
    """
    if invalid_stamps:
        pipeline.reject(stream, StampError.reason, invalid_stamps)
    for _, reason in errors:
        if not reason.startswith(StampError.reason):
            counters.error(reason)


@dataclass
class _Block:
    """Samples of one stream taken together: stamps (n,), names or frames, values (n, w)."""

    stamp_ns: np.ndarray
    labels: Sequence  # per sample: a frame id (wrenches) or a tuple of names (joint states)
    values: np.ndarray | list[np.ndarray]
    arrival_ns: int | np.ndarray | None


@dataclass
class InputQueue:
    """Decoded samples per stream, in arrival order, waiting for :meth:`feed`."""

    blocks: dict[str, list[_Block]] = field(default_factory=lambda: {
        'joint_states': [], 'handle': [], 'seat': [], 'stretcher': []})
    """Stream key (as the pipeline's ``STREAMS``) -> queued blocks."""

    def __len__(self) -> int:
        return sum(len(b.stamp_ns) for blocks in self.blocks.values() for b in blocks)

    def add(self, stream: str, sample: tuple, arrival_ns: int | None = None) -> None:
        """Queue one decoded sample (stamp, names or frame, values) of ``stream``.

        Wrench values are the force (3,), or force and torque (6,) for the stretcher.
        """
        stamp, label, values = sample
        self.blocks[stream].append(_Block(np.array([stamp], dtype=np.int64), [label],
                                          [np.asarray(values, dtype=float)], arrival_ns))

    def add_batch(self, stream: str, stamp_ns: np.ndarray, labels: Sequence,
                  values: np.ndarray | list[np.ndarray],
                  arrival_ns: int | np.ndarray | None = None) -> None:
        """Queue samples taken together, with one arrival time or one per sample.

        ``labels`` and ``values`` per sample: wrenches have frame ids and an (n, 3) array,
        (n, 6) for the stretcher; joint states have name tuples and a list of arrays.
        """
        if len(stamp_ns):
            self.blocks[stream].append(_Block(np.asarray(stamp_ns, dtype=np.int64), labels,
                                              values, arrival_ns))

    def feed(self, pipe: Pipeline, counters: dict[str, InputCounters]) -> None:
        """Push everything queued into ``pipe`` (wrenches first) and empty the queue.

        Pushes that raise are retried one sample at a time; samples that still raise are
        counted in ``counters[stream]`` as callback errors.
        """
        def stretcher(t: np.ndarray, frames: list[str], w: np.ndarray, a: object) -> None:
            pipe.push_stretcher(t, frames, w[:, :3], w[:, 3:], a)

        for stream, push in (('handle', pipe.push_handle), ('seat', pipe.push_seat),
                             ('stretcher', stretcher)):
            blocks = self.blocks[stream]
            if blocks:
                t, labels, values, arrival = _join(blocks)
                values = np.atleast_2d(np.asarray(values, dtype=float).reshape(len(t), -1))
                _push(len(t), lambda k, push=push, t=t, f=labels, v=values, a=arrival: push(
                    t[k], f[k], v[k], _take(a, k)), counters[stream])
        blocks = self.blocks['joint_states']
        if blocks:
            t, names, values, arrival = _join(blocks)
            for lo, hi in _runs(names, values):
                run = np.arange(lo, hi)
                rows = (np.vstack(values[lo:hi]) if hi - lo > 1
                        else np.asarray(values[lo], float)[None])
                _push(hi - lo, lambda k, run=run, rows=rows, name=names[lo]:
                      pipe.push_joint_states(t[run[k]], name, rows[k], _take(arrival, run[k])),
                      counters['joint_states'])
        for blocks in self.blocks.values():
            blocks.clear()


def _join(blocks: list[_Block]) -> tuple[np.ndarray, list, list | np.ndarray, object]:
    """The samples of several blocks of one stream as one (arrival per sample if needed)."""
    if len(blocks) == 1:
        b = blocks[0]
        return b.stamp_ns, list(b.labels), b.values, b.arrival_ns
    t = np.concatenate([b.stamp_ns for b in blocks])
    labels = [label for b in blocks for label in b.labels]
    values = [v for b in blocks for v in b.values]
    arrivals = [b.arrival_ns for b in blocks]
    if all(a is None for a in arrivals):
        arrival = None
    elif all(np.ndim(a) == 0 and a == arrivals[0] for a in arrivals):
        arrival = arrivals[0]
    else:
        arrival = np.concatenate([np.broadcast_to(np.asarray(
            b.stamp_ns if b.arrival_ns is None else b.arrival_ns, np.int64), b.stamp_ns.shape)
            for b in blocks])
    return t, labels, values, arrival


def _take(arrival: object, k: np.ndarray | slice) -> object:
    """The arrival times of samples ``k`` (one time for all stays one)."""
    return arrival[k] if arrival is not None and np.ndim(arrival) == 1 else arrival


def _runs(names: list[tuple[str, ...]], values: list) -> list[tuple[int, int]]:
    """(start, stop) of the runs of consecutive joint states with equal names and length."""
    runs: list[tuple[int, int]] = []
    key = None
    for k, (name, value) in enumerate(zip(names, values, strict=True)):
        here = (name, np.shape(value))
        if here != key:
            runs.append((k, k + 1))
            key = here
        else:
            runs[-1] = (runs[-1][0], k + 1)
    return runs


def _push(n: int, push: Callable[[np.ndarray | slice], None], counters: InputCounters) -> None:
    """Push ``n`` samples at once; if that raises, one by one, counting those that raise."""
    try:
        push(slice(0, n))
    except Exception:
        for k in range(n):
            try:
                push(slice(k, k + 1))
            except Exception as err:
                counters.error(err)
