"""Per-stream counters of the estimator and the synchroniser, read by the node."""

from __future__ import annotations

from dataclasses import dataclass, field

from ergorow_ros.estimation.screening import Rejection, Screened


@dataclass
class StreamDiagnostics:
    """Counters of one input stream since construction (a reset does not clear them).

    Attributes
    ----------
    accepted : samples accepted.
    rejected : rejected samples per :class:`Rejection` value.
    gaps : gaps detected (each one resets the estimator).
    resets : estimator restarts: gaps plus explicit ``reset()`` calls.
    longest_gap_s : longest detected gap in s.
    unestimated : own-stamp samples that got no estimate because their window was not
        inside one gap-free segment (near a gap, the start or the end of the stream).
    dropped_overflow : samples or pending outputs dropped because a buffer was full.
    stalled_outputs : outputs emitted with NaN for this stream because it had stalled.
    missing_outputs : outputs emitted with NaN for this stream because its window was not
        inside one gap-free segment.
    newest_stamp_ns : newest accepted stamp, or None.
    nominal_period_s : nominal sample period in s behind the latest gap decision (NaN
        before the second interval).

    """

    accepted: int = 0
    rejected: dict[str, int] = field(default_factory=lambda: dict.fromkeys(Rejection, 0))
    gaps: int = 0
    resets: int = 0
    longest_gap_s: float = 0.0
    unestimated: int = 0
    dropped_overflow: int = 0
    stalled_outputs: int = 0
    missing_outputs: int = 0
    newest_stamp_ns: int | None = None
    nominal_period_s: float = float('nan')

    @property
    def rejected_total(self) -> int:
        """Rejected samples, all reasons."""
        return sum(self.rejected.values())

    def record(self, screened: Screened) -> None:
        """Add the counts of one screened chunk."""
        self.accepted += int(screened.t_ns.shape[0])
        for reason, count in screened.rejected.items():
            self.rejected[reason] += count
        n_gaps = int(screened.gap_s.shape[0])
        self.gaps += n_gaps
        self.resets += n_gaps
        if n_gaps:
            self.longest_gap_s = max(self.longest_gap_s, float(screened.gap_s.max()))

    def as_dict(self) -> dict[str, int | float]:
        """Flat ``{key: value}`` view for a DiagnosticStatus (reasons as ``rejected.<code>``)."""
        out: dict[str, int | float] = {'accepted': self.accepted,
                                       'rejected': self.rejected_total}
        out.update({f'rejected.{reason}': n for reason, n in self.rejected.items()})
        out.update(gaps=self.gaps, resets=self.resets, longest_gap_s=self.longest_gap_s,
                   unestimated=self.unestimated, dropped_overflow=self.dropped_overflow,
                   stalled_outputs=self.stalled_outputs, missing_outputs=self.missing_outputs,
                   newest_stamp_ns=-1 if self.newest_stamp_ns is None else self.newest_stamp_ns,
                   nominal_period_s=self.nominal_period_s)
        return out
