"""Result container shared by the pipeline, the node, the bag writer and the Rerun logger."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ergorow_ros.rows import KinematicRows


@dataclass(frozen=True)
class Results(KinematicRows):
    """Pipeline output for ``N`` kinematic samples, time on axis 0.

    Every row describes the kinematic sample stamped ``stamp_ns`` (ns since the epoch of the
    sensor clock), never the time it was computed. The fields of
    :class:`~ergorow_ros.rows.KinematicRows` (q, qd, qdd filtered, (N, 8); the forces in N,
    filtered like the kinematics and evaluated at the kinematic stamps), then:

    Attributes
    ----------
    torques : (N, 8) paper torques T1..T8 in N m (equation 5).
    moments : (N, 8, 3) Newton-Euler net joint moments in N m in the ``ergometer`` frame, for
        ``ergorow_ros.model.newton_euler.NE_JOINTS`` (ankle, knee, hip, lumbar,
        shoulder_right, elbow_right, shoulder_left, elbow_left), or an empty (N, 0, 3) array
        when not computed.
    flags : (N,) uint8 :class:`~ergorow_ros.stream.sync.SyncFlag` bits (a force stream
        stalled or missing: its force is NaN).
    stretcher_residual : (N, 6) measured minus predicted stretcher force and moment, or an
        empty (N, 0) array without a stretcher stream.
    epoch : (N,) int64 clock epoch of the row: 0, plus one for every clock jump the
        pipeline went through before the row's sample (:mod:`ergorow_ros.stream.clock`).
        Stamps increase within an epoch and start over in the next one, so whoever keeps
        state across rows (the stroke tracker) restarts where it changes.
    quality : (N,) uint16 :class:`~ergorow_ros.stream.plausibility.RowQuality` bits, 0 for
        a plausible row. A flagged row has NaN torques, moments and stretcher residual, and
        NaN in the quantity that is implausible (:mod:`ergorow_ros.stream.plausibility`).

    Tables built by hand may leave ``flags``, ``epoch`` and ``quality`` empty (no rows):
    read them through :attr:`row_epoch` and :attr:`row_quality`.

    """

    torques: np.ndarray
    moments: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 3)))
    flags: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.uint8))
    stretcher_residual: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    epoch: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    quality: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.uint16))

    @classmethod
    def empty(cls) -> Results:
        """Return a result with no rows."""
        z8 = np.zeros((0, 8))
        z = np.zeros(0)
        return cls(np.zeros(0, dtype=np.int64), z8, z8, z8, z, z, z, z8, np.zeros((0, 0, 3)),
                   np.zeros(0, dtype=np.uint8), np.zeros((0, 0)), np.zeros(0, dtype=np.int64),
                   np.zeros(0, dtype=np.uint16))

    @property
    def row_epoch(self) -> np.ndarray:
        """(N,) int64 epoch of every row (all 0 when the table has no ``epoch`` rows)."""
        if self.epoch.shape == self.stamp_ns.shape:
            return self.epoch
        return np.zeros(len(self), dtype=np.int64)

    @property
    def row_quality(self) -> np.ndarray:
        """(N,) uint16 quality bits of every row (all 0 when the table has none)."""
        if self.quality.shape == self.stamp_ns.shape:
            return self.quality
        return np.zeros(len(self), dtype=np.uint16)
