"""The node's ``/diagnostics`` statuses: one per input stream and one for the node.

Counters come from :meth:`Pipeline.diagnostics` (accepted, rejected per reason, gaps,
stalls, overflow drops, ...) and from the node's :class:`~ergorow_ros.stream.feed.InputCounters`
(received, callback errors, transport losses). Rates and levels describe the last period,
i.e. the differences since the previous call:

* ``stale``: the stream never delivered a message (and nothing stalled because of it);
* ``error``: it delivered before but not in this period, or rows went out without its force
  (stalled);
* ``warn``: samples were rejected (any reason, callback errors included), lost in transport,
  dropped on overflow, a gap or a layout switch restarted the estimator, or result rows
  were flagged implausible in this period (for the node: also a pipeline step that raised);
  or, whatever else, a publisher of another message type is on the stream's topic
  (``wrong_type_publishers``: its messages never arrive; a stale stream says so as a
  warning);
* ``ok`` otherwise.

The node status takes the worst stream level (a stale stream counts as a warning while
another stream delivers; all stale gives ``stale``, waiting for inputs). The optional
``stretcher`` stream only counts once it has delivered.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from ergorow_ros.stream.feed import InputCounters
from ergorow_ros.stream.pipeline import OPTIONAL_STREAMS, STREAMS

Status = tuple[str, str, str, dict[str, object]]
"""(name, level, message, key-values), as :func:`ergorow_ros.msgs.convert.diagnostic_array`."""

_RANK = {'ok': 0, 'stale': 1, 'warn': 1, 'error': 2}
_PROBLEMS = ('rejected', 'lost_in_transport', 'dropped_overflow', 'gaps', 'flagged_rows',
             'layout_switches')


@dataclass
class OutputCounters:
    """What the node published: result rows, messages, strokes, and step errors."""

    rows: int = 0
    messages: int = 0
    strokes: int = 0
    errors: int = 0
    last_error: str = ''
    delay_s: float = float('nan')
    """Publish time minus the stamp of the newest row, s (needs sensor stamps on this clock)."""

    def error(self, err: BaseException) -> None:
        """Count one pipeline step that raised ``err`` (its inputs are lost)."""
        self.errors += 1
        self.last_error = f'{type(err).__name__}: {err}'


def stream_values(pipeline_diag: Mapping[str, object], counters: InputCounters) -> dict:
    """Key-values of one stream: node counters first, then the pipeline's counters."""
    values: dict[str, object] = {'received': counters.received}
    values.update(pipeline_diag)
    values['rejected'] = int(pipeline_diag.get('rejected', 0)) + counters.callback_errors
    values['rejected.callback_error'] = counters.callback_errors
    values['last_error'] = counters.last_error
    values['lost_in_transport'] = counters.lost
    return values


class Health:
    """Turn cumulative counters into per-period statuses.

    Parameters
    ----------
    prefix : status name prefix, the node's fully qualified name (``/erg1/ergorow``).
    lag_s : the pipeline's output lag, reported with the node status.
    """

    def __init__(self, prefix: str, lag_s: float) -> None:
        self.prefix = prefix
        self.lag_s = lag_s
        self._previous: dict[str, dict] = {}
        self._previous_rows = 0
        self._previous_errors = 0

    def statuses(self, elapsed_s: float, pipeline_diag: Mapping[str, Mapping[str, object]],
                 inputs: Mapping[str, InputCounters], outputs: OutputCounters,
                 extra: Mapping[str, object], behind: Sequence[str] = (),
                 wrong_types: Mapping[str, Sequence[str]] | None = None) -> list[Status]:
        """Statuses of the period of ``elapsed_s`` seconds that ends now.

        ``behind`` lists why the node is falling behind (queues filling up, rows waiting
        long for forces): the node status is then at least ``warn`` and says so first.
        ``wrong_types`` lists, per stream, the publishers of another message type on its
        topic (``'std_msgs/msg/String from /talker'``).
        """
        out = []
        wrong_types = wrong_types or {}
        for stream in STREAMS:
            values = stream_values(pipeline_diag.get(stream, {}), inputs[stream])
            status = self._stream_status(stream, values, elapsed_s)
            out.append(_with_wrong_types(status, wrong_types.get(stream, ())))
        counted = [(stream, status) for stream, status in zip(STREAMS, out, strict=True)
                   if not (stream in OPTIONAL_STREAMS and status[1] == 'stale')]
        rows = outputs.rows - self._previous_rows
        errors = outputs.errors - self._previous_errors
        self._previous_rows, self._previous_errors = outputs.rows, outputs.errors
        if all(status[1] == 'stale' for _, status in counted):
            level, text = 'stale', 'waiting for inputs'
        else:
            level = max((status[1] for _, status in counted), key=_RANK.__getitem__)
            level = 'warn' if level == 'stale' else level
            bad = [f'{s}: {status[2]}' for s, status in counted if status[1] != 'ok']
            if errors:
                level = max(level, 'warn', key=_RANK.__getitem__)
                bad.append(f'{errors} pipeline steps failed ({outputs.last_error})')
            if behind:
                level = max(level, 'warn', key=_RANK.__getitem__)
                bad.insert(0, 'falling behind: ' + '; '.join(behind))
            text = '; '.join(bad) if bad else f'{rows / elapsed_s:.1f} results/s'
        values = {'output_rate_hz': round(rows / elapsed_s, 3), 'outputs': outputs.rows,
                  'published_messages': outputs.messages, 'strokes': outputs.strokes,
                  'step_errors': outputs.errors, 'last_error': outputs.last_error,
                  'lag_s': self.lag_s,
                  'delay_s': outputs.delay_s, 'period_s': round(elapsed_s, 6), **extra}
        out.append((self.prefix, level, text, values))
        return out

    def _stream_status(self, stream: str, values: dict, elapsed_s: float) -> Status:
        previous = self._previous.get(stream, {})
        self._previous[stream] = values

        def delta(key: str) -> int:
            return int(values.get(key, 0)) - int(previous.get(key, 0))

        received = delta('received')
        values = {'rate_hz': round(received / elapsed_s, 3), **values}
        if delta('stalled_outputs') > 0:
            level = 'error'
            text = f"{delta('stalled_outputs')} rows went out without this stream (stalled)"
        elif values['received'] == 0:
            level, text = 'stale', 'no message yet'
        elif received == 0:
            level, text = 'error', f'no message for {elapsed_s:.1f} s'
        elif any(delta(key) > 0 for key in _PROBLEMS):
            level = 'warn'
            reasons = ', '.join(f"{k.split('.', 1)[1]}: {delta(k)}" for k in values
                                if k.startswith('rejected.') and delta(k) > 0)
            parts = [f"{delta('rejected')} rejected ({reasons})"] if delta('rejected') else []
            parts += [f'{delta(k)} {k}' for k in _PROBLEMS[1:] if delta(k) > 0]
            text = ', '.join(parts)
        else:
            level, text = 'ok', f'{received / elapsed_s:.1f} Hz'
        return f'{self.prefix}: {stream}', level, text, values


def _with_wrong_types(status: Status, found: Sequence[str]) -> Status:
    """``status`` with the publishers of another type on its topic: keys, and a warning."""
    name, level, text, values = status
    values = {**values, 'wrong_type_publishers': len(found),
              'wrong_types': '; '.join(found)}
    if not found:
        return name, level, text, values
    said = f'{len(found)} publishers of another type on the topic ({"; ".join(found)})'
    if level in ('ok', 'stale'):  # a rate or 'no message yet': the warning replaces it
        return name, 'warn', said, values
    return name, level, f'{text}; {said}', values
