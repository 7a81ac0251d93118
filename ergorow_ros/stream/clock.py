"""Stamp outliers and clock jumps across the input streams (a looped replay, a clock reset).

Every stream keeps its newest stamp. A sample more than ``jump_s`` behind its stream's
newest stamp, or more than ``jump_s`` ahead of the newest stamp of every stream, is a
*candidate*: it is held, not pushed, until the stream decides what it was.

* The stream goes on from its old time: the held samples were outliers and are rejected,
  ``future_stamp`` (ahead) or ``past_stamp`` (behind). Nothing else is touched, so one
  outlier costs only itself.
* The stream goes on from the new time for ``confirm_samples`` samples (the candidate
  included), or a second stream has a candidate or a jump within ``jump_s`` of it: the
  stream has jumped. A jump ahead is only a pause of that stream (the estimator sees a
  gap); its samples are pushed. A jump back starts a new *epoch*: the stream's samples are
  held until every stream that delivered in the old epoch has jumped too (a looped replay
  moves all of them), or until a held stream spans ``wait_s`` of its new time (the others
  have stalled), or holds ``max_held`` samples. Then :data:`CUTOVER` tells the pipeline to
  finish the old epoch (flush it, so its last rows are not lost) and reset, and the held
  samples follow, in the new epoch.

Samples of the old epoch that arrive after a cut-over that did not wait for their stream
are stale (``stale_after_clock_jump``): they lie within ``jump_s`` of where the old epoch
ended, or later, and more than ``jump_s`` ahead of everything accepted since. The very
first sample of an epoch defines its time.

:meth:`ClockJumps.push` returns what to do, in order: :class:`Push` samples of a stream
(any stream: held samples are released when another one completes a cut-over),
:class:`Reject` a count with a reason, or :data:`CUTOVER`. The normal path (no candidate)
is vectorised; only candidates and stale screening go sample by sample.

:func:`stamp_ns` turns a header stamp into nanoseconds, refusing a ``nanosec`` field of
1e9 or more (the message decoder calls it).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

from ergorow_ros.errors import ParameterError, StampError

NS_PER_S = 1_000_000_000


def stamp_ns(sec: int, nanosec: int) -> int:
    """Nanoseconds of a header stamp (builtin_interfaces/Time ``sec``, ``nanosec``).

    A ``nanosec`` field outside [0, 1e9) is not a time: it raises
    :class:`~ergorow_ros.errors.StampError` (reason ``invalid_stamp``) rather than
    silently moving the stamp by whole seconds.

    >>> stamp_ns(3, 500)
    3000000500
    >>> stamp_ns(3, 1_500_000_000)  # doctest: +IGNORE_EXCEPTION_DETAIL
    Traceback (most recent call last):
    StampError: header stamp nanosec must be in [0, 1000000000), got sec=3, ...
    """
    sec, nanosec = int(sec), int(nanosec)
    if not 0 <= nanosec < NS_PER_S:
        raise StampError(sec, nanosec)
    return sec * NS_PER_S + nanosec


class StampRejection(StrEnum):
    """Reason codes of samples the clock screening drops."""

    FUTURE = 'future_stamp'
    """More than ``jump_s`` ahead of every stream, and the stream did not go on from it."""
    PAST = 'past_stamp'
    """More than ``jump_s`` behind its stream, and the stream did not go on from it."""
    STALE = 'stale_after_clock_jump'
    """A sample of the old epoch that arrived after the cut-over to a new one."""


@dataclass(frozen=True)
class Push:
    """Push samples ``t`` (n,) int64 ns and ``x`` (n, ...) of ``stream``."""

    stream: str
    t: np.ndarray
    x: np.ndarray


@dataclass(frozen=True)
class Reject:
    """Count ``count`` samples of ``stream`` as rejected with ``reason``."""

    stream: str
    reason: StampRejection
    count: int


class _Cutover:
    def __repr__(self) -> str:
        return 'CUTOVER'


CUTOVER = _Cutover()
"""Finish the current epoch (flush it) and reset: the samples that follow start a new one."""

Action = Push | Reject | _Cutover


@dataclass
class _Held:
    """Samples of one stream held back: a candidate run, or a confirmed jump back."""

    ahead: bool
    t: list[np.ndarray] = field(default_factory=list)
    x: list[np.ndarray] = field(default_factory=list)
    count: int = 0
    first: int = 0
    last: int = 0

    def add(self, t: np.ndarray, x: np.ndarray) -> None:
        newest = int(t.max())
        if self.count:
            self.last = max(self.last, newest)
        else:
            self.first, self.last = int(t[0]), newest
        self.t.append(t)
        self.x.append(x)
        self.count += int(t.shape[0])

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        return np.concatenate(self.t), np.concatenate(self.x)


class ClockJumps:
    """Per-stream stamp screening and epoch cut-overs; explicit state, no pipeline inside.

    Parameters
    ----------
    jump_s : how far a stamp must leave its stream's time to be a candidate, s (> 0).
    confirm_samples : samples continuing from a candidate's time that confirm a jump, the
        candidate included (>= 2, so that a single outlier is never a jump).
    wait_s : how much new time a stream that jumped back may hold while waiting for the
        others, s (> 0); the pipeline uses its stall timeout.
    max_held : most samples held per stream while waiting (>= confirm_samples).
    """

    def __init__(self, jump_s: float, confirm_samples: int = 3, wait_s: float = 0.5,
                 max_held: int = 100_000) -> None:
        if not np.isfinite(jump_s) or jump_s <= 0:
            raise ParameterError('clock_jump_s', jump_s, 'must be positive and finite (s)')
        if isinstance(confirm_samples, bool) or not isinstance(confirm_samples, int) \
                or confirm_samples < 2:
            raise ParameterError('clock_confirm_samples', confirm_samples,
                                 'must be an integer >= 2')
        if not np.isfinite(wait_s) or wait_s <= 0:
            raise ParameterError('wait_s', wait_s, 'must be positive and finite (s)')
        if max_held < confirm_samples:
            raise ParameterError('max_held', max_held,
                                 f'must be >= confirm_samples = {confirm_samples}')
        self.jump_ns = round(jump_s * 1e9)
        self.confirm_samples = confirm_samples
        self.wait_ns = round(wait_s * 1e9)
        self.max_held = max_held
        self.reset()

    def reset(self) -> None:
        """Forget every stamp, candidate and held sample (the pipeline was reset)."""
        self._newest: dict[str, int] = {}
        self._runs: dict[str, _Held] = {}
        self._jumped: dict[str, _Held] = {}
        self._old_end: int | None = None

    @property
    def held(self) -> int:
        """Samples held back right now (candidates and jumps waiting for a cut-over)."""
        return sum(h.count for h in (*self._runs.values(), *self._jumped.values()))

    def push(self, stream: str, t: np.ndarray, x: np.ndarray) -> list[Action]:
        """Screen samples ``t`` (n,) int64 and ``x`` (n, ...) of one stream, in arrival order."""
        out: list[Action] = []
        self._route(stream, np.asarray(t, dtype=np.int64), np.asarray(x), out)
        return out

    def finish(self) -> list[Action]:
        """End of the data: complete a pending cut-over, reject unconfirmed candidates."""
        out: list[Action] = []
        if self._jumped:
            self._cutover(out)
        for stream, run in self._runs.items():
            out.append(Reject(stream, self._reason(run), run.count))
        self._runs = {}
        return out

    @staticmethod
    def _reason(run: _Held) -> StampRejection:
        return StampRejection.FUTURE if run.ahead else StampRejection.PAST

    def _route(self, stream: str, t: np.ndarray, x: np.ndarray, out: list[Action]) -> None:
        if not t.shape[0]:
            return
        if stream in self._jumped:
            self._jumped[stream].add(t, x)
            self._maybe_cutover(out)
            return
        keep = self._not_stale(t)
        if not keep.all():
            out.append(Reject(stream, StampRejection.STALE, int((~keep).sum())))
            t, x = t[keep], x[keep]
        i, n = 0, t.shape[0]
        while i < n:
            run = self._runs.get(stream)
            if run is not None:
                if run.last <= t[i] <= run.last + self.jump_ns:
                    run.add(t[i:i + 1], x[i:i + 1])
                    i += 1
                    if run.count >= self.confirm_samples or self._agrees(stream, run):
                        self._confirm(stream, out)
                        if stream in self._jumped:  # later samples are held with it
                            self._route(stream, t[i:], x[i:], out)
                            return
                    continue
                out.append(Reject(stream, self._reason(run), run.count))
                del self._runs[stream]
            k = self._first_candidate(stream, t[i:])
            if k:
                out.append(Push(stream, t[i:i + k], x[i:i + k]))
                self._newest[stream] = max(self._newest.get(stream, int(t[i])),
                                           int(t[i:i + k].max()))
            i += k
            if i < n:
                self._start_run(stream, t[i:i + 1], x[i:i + 1], out)
                i += 1
                if stream in self._jumped:
                    self._route(stream, t[i:], x[i:], out)
                    return

    def _first_candidate(self, stream: str, t: np.ndarray) -> int:
        """Index of the first candidate in ``t`` (``len(t)`` if none), the stream as it is."""
        newest = self._newest.get(stream)
        first = int(t[0]) if newest is None else newest
        running = np.maximum.accumulate(np.concatenate(([first], t[:-1])))
        candidate = t < running - self.jump_ns
        others = max(self._newest.values(), default=None)
        if others is not None:
            candidate |= t > np.maximum(running, others) + self.jump_ns
        return int(np.argmax(candidate)) if candidate.any() else int(t.shape[0])

    def _start_run(self, stream: str, t: np.ndarray, x: np.ndarray, out: list[Action]) -> None:
        newest = self._newest.get(stream)
        run = _Held(ahead=newest is None or int(t[0]) > newest)
        run.add(t, x)
        self._runs[stream] = run
        if self._agrees(stream, run):
            self._confirm(stream, out)

    def _agrees(self, stream: str, run: _Held) -> bool:
        """True when another stream jumped, or holds a candidate, to the same time."""
        return any(s != stream and self._same_time(h, run)
                   for s, h in (*self._jumped.items(), *self._runs.items()))

    def _same_time(self, a: _Held, b: _Held) -> bool:
        return a.ahead == b.ahead and abs(a.first - b.first) <= self.jump_ns

    def _confirm(self, stream: str, out: list[Action]) -> None:
        """The run of ``stream`` is a jump, and so are the runs of the streams agreeing."""
        run = self._runs.pop(stream)
        group = [(stream, run)] + [(s, self._runs.pop(s)) for s in list(self._runs)
                                   if self._same_time(self._runs[s], run)]
        for s, held in group:
            if held.ahead:
                out.append(Push(s, *held.arrays()))
                self._newest[s] = max(self._newest.get(s, held.last), held.last)
            else:
                self._jumped[s] = held
        self._maybe_cutover(out)

    def _maybe_cutover(self, out: list[Action]) -> None:
        if not self._jumped:
            return
        waiting = [s for s in self._newest if s not in self._jumped]
        patience = any(h.last - h.first > self.wait_ns or h.count > self.max_held
                       for h in self._jumped.values())
        if waiting and not patience:
            return
        self._cutover(out)

    def _cutover(self, out: list[Action]) -> None:
        old_end = max(self._newest.values(), default=None)
        jumped, runs = self._jumped, self._runs
        self.reset()
        self._old_end = old_end
        out.append(CUTOVER)
        for stream, held in (*jumped.items(), *runs.items()):
            self._route(stream, *held.arrays(), out)

    def _not_stale(self, t: np.ndarray) -> np.ndarray:
        """Mask of the samples that are not stale (see the module notes).

        Only samples within ``jump_s`` of the old end or later can be stale; the loop starts
        at the first of them (the others only raise the newest accepted stamp).
        """
        keep = np.ones(t.shape[0], dtype=bool)
        base = max(self._newest.values(), default=None)
        if self._old_end is not None and base is not None and base >= self._old_end:
            self._old_end = None
        if self._old_end is None:
            return keep
        old_end, jump = self._old_end, self.jump_ns
        late = np.flatnonzero(t > old_end - jump)
        if not late.shape[0]:
            return keep
        start = int(late[0])
        if start:
            base = int(t[:start].max()) if base is None else max(base, int(t[:start].max()))
        for k, tk in enumerate(t[start:].tolist(), start):
            if base is not None and tk > old_end - jump and tk > base + jump:
                keep[k] = False
                continue
            base = tk if base is None else max(base, tk)
            if base >= old_end:
                self._old_end = None
                break
        return keep
