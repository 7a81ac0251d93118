"""Joint-state inputs to generalised coordinates: name maps, validation, reconstruction.

A ``joint_states`` message carries either the generalised coordinates ``q1..q8`` or the
anatomical angles ``ankle, knee, lumbosacral, thoracolumbar`` (optional ``elbow`` for the
residual, optional ``shoulder`` = measured q5) plus the prismatic ``handle`` (y7, m) and
optional ``handle_height`` (z7, m; default from config). A name map adapts other sensor
names. Samples are checked here (names, lengths, finiteness) and turned into q; every
rejection has a reason code counted by the pipeline.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

from ergorow_ros.errors import ParameterError
from ergorow_ros.model.params import SegmentParams
from ergorow_ros.model.reconstruction import (
    ReconstructionFlag,
    project_seat_constraint,
    reconstruct,
)
from ergorow_ros.topics import (
    ANATOMICAL_NAMES,
    GENERALIZED_NAMES,
    HANDLE_HEIGHT_NAME,
    HANDLE_NAME,
    SHOULDER_NAME,
)


class InputRejection(StrEnum):
    """Reason codes for joint-state samples that never reach the estimator."""

    NAMES = 'unknown_names'
    DUPLICATE_NAMES = 'duplicate_names'
    LENGTH = 'length_mismatch'
    NONFINITE = 'nonfinite'
    ZERO_STAMP = 'zero_stamp'
    UNREACHABLE = 'unreachable_pose'
    DOMAIN = 'arm_domain'


class HandleForceSense(StrEnum):
    """What the ``handle/wrench`` sensor reports (design brief section 1).

    The pipeline works in the topic convention, the force of the rower ON the handle (what a
    handle or chain load cell reports; pull = -y). A sensor that reports the force of the
    handle on the hands is negated once, at the input (:func:`handle_force_to_topic`).
    """

    ON_HANDLE = 'on_handle'
    ON_HANDS = 'on_hands'


def handle_force_to_topic(force: np.ndarray, sense: HandleForceSense) -> np.ndarray:
    """Handle force samples ``(n, 3)`` in the topic convention (rower on the handle).

    >>> handle_force_to_topic(np.array([[5.0, 900.0, 80.0]]), HandleForceSense.ON_HANDS).tolist()
    [[-5.0, -900.0, -80.0]]
    """
    return -force if sense is HandleForceSense.ON_HANDS else force


class InputMode(StrEnum):
    """Which joint-state layout a message uses."""

    GENERALIZED = 'generalized'
    ANATOMICAL = 'anatomical'


@dataclass(frozen=True)
class InputConfig:
    """How joint states map to q.

    Attributes
    ----------
    name_map : sensor name -> canonical name (``q1``, ``ankle``, ``handle``, ...).
    handle_height_m : z7 when ``handle_height`` is not in the message.
    elbow_flare_rad : swivel closure when no ``shoulder`` (q5) is measured (0 = 2D arms).
    reach_tolerance_m : slack of the shoulder-hand reach in m, within which the hand is
        clipped onto the reachable shell instead of flagged unreachable (the arccos of the
        q5 closure keeps :func:`~ergorow_ros.model.reconstruction.reconstruct`'s own
        ``domain_tolerance``).
    enforce_seat_constraint : project (q1, q2) on l1 sin q1 = l2 sin q2 (the seat keeps the
        hip at z = 0); the measured residual is still reported.
    handle_force_sense : what the handle wrench reports (:class:`HandleForceSense`); the
        default is the rower's force on the handle, the topic convention.
    """

    name_map: Mapping[str, str] = field(default_factory=dict)
    handle_height_m: float = 0.17
    elbow_flare_rad: float = 0.0
    reach_tolerance_m: float = 0.02
    enforce_seat_constraint: bool = True
    handle_force_sense: HandleForceSense = HandleForceSense.ON_HANDLE

    def __post_init__(self) -> None:
        try:
            object.__setattr__(self, 'handle_force_sense',
                               HandleForceSense(self.handle_force_sense))
        except ValueError:
            raise ParameterError('handle_force_sense', self.handle_force_sense,
                                 f'must be one of {[s.value for s in HandleForceSense]}'
                                 ) from None
        known = set(GENERALIZED_NAMES) | set(ANATOMICAL_NAMES) | {
            HANDLE_NAME, HANDLE_HEIGHT_NAME, SHOULDER_NAME}
        bad = sorted(v for v in self.name_map.values() if v not in known)
        if bad:
            raise ParameterError('name_map', bad, f'targets must be among {sorted(known)}')
        if not (np.isfinite(self.handle_height_m) and np.isfinite(self.elbow_flare_rad)):
            raise ParameterError('handle_height_m/elbow_flare_rad',
                                 (self.handle_height_m, self.elbow_flare_rad), 'must be finite')
        if not self.reach_tolerance_m >= 0:
            raise ParameterError('reach_tolerance_m', self.reach_tolerance_m,
                                 'must be non-negative')


@dataclass(frozen=True)
class Layout:
    """Column indices of one name layout, resolved once and cached per tuple of names."""

    mode: InputMode
    columns: dict[str, int]
    n_names: int


def resolve_layout(names: Sequence[str], name_map: Mapping[str, str]) -> Layout | None:
    """Find the input mode of a message's names, or None when neither layout is complete."""
    canonical = [name_map.get(n, n) for n in names]
    columns = {c: i for i, c in enumerate(canonical)}
    if len(columns) != len(canonical):
        return None
    if all(n in columns for n in GENERALIZED_NAMES):
        return Layout(InputMode.GENERALIZED, columns, len(names))
    required = (*ANATOMICAL_NAMES[:4], HANDLE_NAME)
    if all(n in columns for n in required):
        return Layout(InputMode.ANATOMICAL, columns, len(names))
    return None


@dataclass(frozen=True)
class Converted:
    """Joint-state samples turned into q: the accepted rows and the rejections.

    ``hip_residual`` is the measured seat-constraint residual l1 sin q1 - l2 sin q2 (m)
    before any projection; ``elbow_residual`` the measured minus implied elbow angle (rad).
    """

    stamp_ns: np.ndarray
    q: np.ndarray
    elbow_residual: np.ndarray
    hip_residual: np.ndarray
    rejected: dict[str, int]


def _reasons(flags: np.ndarray) -> dict[str, int]:
    out: dict[str, int] = {}
    if not flags.any():
        return out
    for flag, reason in ((ReconstructionFlag.NONFINITE, InputRejection.NONFINITE),
                         (ReconstructionFlag.UNREACHABLE, InputRejection.UNREACHABLE),
                         (ReconstructionFlag.DOMAIN, InputRejection.DOMAIN)):
        n = int(np.count_nonzero(flags & flag))
        if n:
            out[reason.value] = n
    return out


def to_generalized(stamp_ns: np.ndarray, position: np.ndarray, layout: Layout,
                   cfg: InputConfig, p: SegmentParams) -> Converted:
    """Convert rows of one layout (shape (N, n_names)) to q, vectorised over samples."""
    stamp_ns = np.asarray(stamp_ns, dtype=np.int64)
    position = np.asarray(position, dtype=float)
    cols = layout.columns
    rejected: dict[str, int] = {}
    zero = stamp_ns <= 0
    if np.any(zero):
        rejected[InputRejection.ZERO_STAMP.value] = int(zero.sum())
    if layout.mode is InputMode.GENERALIZED:
        q = position[:, [cols[n] for n in GENERALIZED_NAMES]]
        finite = np.all(np.isfinite(q), axis=1)
        residual = np.full(len(q), np.nan)
        flags = np.where(finite, 0, int(ReconstructionFlag.NONFINITE))
        hip = p.l[0] * np.sin(q[:, 0]) - p.l[1] * np.sin(q[:, 1])
        if cfg.enforce_seat_constraint:
            q = q.copy()
            q[:, 0], q[:, 1] = project_seat_constraint(q[:, 0], q[:, 1], p)
    else:
        def col(name: str, default: float | None = None) -> np.ndarray | None:
            if name in cols:
                return position[:, cols[name]]
            return None if default is None else np.full(len(position), default)

        rec = reconstruct(
            *(position[:, cols[n]] for n in ANATOMICAL_NAMES[:4]),
            position[:, cols[HANDLE_NAME]], col(HANDLE_HEIGHT_NAME, cfg.handle_height_m), p,
            q5=col(SHOULDER_NAME), flare=cfg.elbow_flare_rad,
            elbow_measured=col('elbow'), tolerance=cfg.reach_tolerance_m,
            enforce_seat=cfg.enforce_seat_constraint)
        q, residual, flags, hip = rec.q, rec.elbow_residual, rec.flags, rec.hip_residual
    flags = np.where(zero, 0, flags)  # counted once, as zero stamps
    for reason, n in _reasons(flags).items():
        rejected[reason] = rejected.get(reason, 0) + n
    keep = (flags == 0) & ~zero
    if keep.all():
        return Converted(stamp_ns, q, residual, hip, rejected)
    return Converted(stamp_ns[keep], q[keep], residual[keep], hip[keep], rejected)
