"""Drawing geometry of the rower and the ergometer, pure numpy: what every 3D view draws.

The one source of the stick rower, the seat, rail, stretcher, handle and force arrows for
the Rerun 3D view (:mod:`ergorow_ros.viz`) and the ``rower/markers`` MarkerArray
(:mod:`ergorow_ros.msgs.markers`, for Foxglove and RViz), with their colours, and of the
decimation of poses to a display rate.

Everything is in the ``ergometer`` frame (origin at the ankle, x right, y towards the
flywheel, z up, m) and vectorised over samples on axis 0. The segments are the model's
(paper section 2.1): one sagittal leg, pelvis and head-trunk, and two arms, the left one the
mirror image x -> -x of the right one.
"""

from __future__ import annotations

import numpy as np

from ergorow_ros.model import joint_positions, reconstruction
from ergorow_ros.model.kinematics import mirror_left
from ergorow_ros.model.newton_euler import hand_reaction
from ergorow_ros.model.params import SegmentParams
from ergorow_ros.topics import ANATOMICAL_NAMES

POINT_NAMES: tuple[str, ...] = (
    'ankle', 'knee', 'hip', 'lumbar', 'shoulder', 'elbow_r', 'hand_r', 'elbow_l', 'hand_l',
)
"""Rows of :func:`body_points`: the model's joint points plus the mirrored left arm."""

SEGMENT_NAMES: tuple[str, ...] = (
    'shank', 'thigh', 'pelvis', 'head_trunk',
    'upper_arm_r', 'forearm_r', 'upper_arm_l', 'forearm_l',
)
"""Segments drawn as two-point line strips, in the order of :func:`segment_strips`."""

_SEGMENT_ENDS = np.array([(0, 1), (1, 2), (2, 3), (3, 4), (4, 5), (5, 6), (4, 7), (7, 8)])

FORCE_ARROW_NAMES: tuple[str, ...] = ('handle_on_hand_r', 'handle_on_hand_l', 'seat_on_hip')
"""Rows of :func:`force_arrows`."""

SEAT_HALF_SIZE_M = np.array([0.12, 0.15, 0.025])
"""Half sizes (x, y, z) of the seat block drawn under the hip, m (a drawing, not a model)."""

RAIL_FRONT_M = 0.6
"""How far the rail is drawn ahead of the stretcher (towards the flywheel), m."""

FOOT_LENGTH_M = 0.25
"""Length of the foot plate drawn from the ankle along the foot support, m."""

HANDLE_BAR_M = 0.4
"""Width (along x) of the handle bar drawn at the handle point, m (a drawing)."""

PALETTE = np.array([
    (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40),
    (148, 103, 189), (140, 86, 75), (227, 119, 194), (127, 127, 127),
], dtype=np.uint8)
"""Series colours (matplotlib tab10), also the segment colours, rows as :data:`SEGMENT_NAMES`."""

FORCE_COLORS = np.array([(214, 39, 40), (214, 39, 40), (31, 119, 180)], dtype=np.uint8)
"""Arrow colours, rows as :data:`FORCE_ARROW_NAMES`: handle reaction red, seat force blue."""

SEAT_COLOR = np.array([170, 130, 90], dtype=np.uint8)
HANDLE_COLOR = np.array([230, 230, 230], dtype=np.uint8)
RAIL_COLOR = np.array([150, 150, 150], dtype=np.uint8)
STRETCHER_COLOR = np.array([120, 120, 120], dtype=np.uint8)
"""Colours of the seat, the handle, the rail and the stretcher (readable on dark and light)."""


def body_points(q: np.ndarray, params: SegmentParams) -> np.ndarray:
    """Joint points of both sides, shape ``(N, 9, 3)`` in m, rows as :data:`POINT_NAMES`.

    The first seven rows are :func:`ergorow_ros.model.joint_positions` (hip on the seat at
    z = 0, right arm); the last two are the left elbow and hand, mirrored x -> -x.
    """
    right = joint_positions(q, params)
    return np.concatenate([right, mirror_left(right[..., 5:7, :])], axis=-2)


def segment_strips(points: np.ndarray) -> np.ndarray:
    """Segments as two-point strips, shape ``(N, 8, 2, 3)``, rows as :data:`SEGMENT_NAMES`."""
    return points[..., _SEGMENT_ENDS, :]


def handle_centre(points: np.ndarray) -> np.ndarray:
    """Handle point midway between the hands, (0, y7, z7), shape ``(N, 3)``."""
    return 0.5 * (points[..., 6, :] + points[..., 8, :])


def seat_centre(points: np.ndarray) -> np.ndarray:
    """Centre of the seat block whose top carries the hip, shape ``(N, 3)``."""
    return points[..., 2, :] - np.array([0.0, 0.0, SEAT_HALF_SIZE_M[2]])


def force_arrows(points: np.ndarray, handle_fy: np.ndarray, handle_fz: np.ndarray,
                 seat_fz: np.ndarray, scale_m_per_n: float) -> tuple[np.ndarray, np.ndarray]:
    """Origins and vectors of the external-force arrows, each ``(N, 3, 3)``.

    Rows as :data:`FORCE_ARROW_NAMES`: the forces ON the body where they act, as the
    Newton-Euler formulation applies them: the handle's reaction -(0, F7y, F7z) / 2 at each
    hand (``handle_fy``, ``handle_fz`` being the rower's force on the handle, design brief
    section 1: the arrows point towards the flywheel in the drive) and the vertical seat
    force F_seat at the hip. Vectors are forces times ``scale_m_per_n`` (m per N).
    """
    zero = np.zeros_like(handle_fy, dtype=float)
    half = hand_reaction(handle_fy, handle_fz)
    seat = np.stack([zero, zero, seat_fz], axis=-1)
    vectors = scale_m_per_n * np.stack([half, half, seat], axis=-2)
    origins = points[..., [6, 8, 2], :]
    return origins, vectors


def anatomical_angles(q: np.ndarray, params: SegmentParams) -> np.ndarray:
    """The model's anatomical angles (Fig. 4 caption, plus the elbow) as ``(N, 5)`` in rad."""
    angles = reconstruction.anatomical_angles(q, params)
    return np.stack([angles[name] for name in ANATOMICAL_NAMES], axis=-1)


def rail_strip(params: SegmentParams) -> np.ndarray:
    """The seat rail, a line along y at z = 0, shape ``(2, 3)``.

    It runs from behind the hip's furthest position (legs straight, y = -(l1 + l2)) plus
    the seat length to :data:`RAIL_FRONT_M` ahead of the stretcher.
    """
    back = -(params.l[0] + params.l[1]) - 2 * SEAT_HALF_SIZE_M[1]
    return np.array([[0.0, back, 0.0], [0.0, RAIL_FRONT_M, 0.0]])


def stretcher_strip(params: SegmentParams) -> np.ndarray:
    """The foot plate: from the ankle along the foot support angle alpha, shape ``(2, 3)``."""
    a = params.foot_angle
    return np.array([[0.0, 0.0, 0.0], [0.0, FOOT_LENGTH_M * np.cos(a), FOOT_LENGTH_M * np.sin(a)]])


def pose_bins(stamp_ns: np.ndarray, period_ns: int,
              last_bin: int | None = None) -> tuple[np.ndarray, int | None]:
    """Which samples to draw at one pose per ``period_ns`` of sensor time.

    Keeps the first sample of every new bin ``stamp_ns // period_ns``, so the choice does
    not depend on how a stream is cut into chunks: pass the returned bin of one chunk as
    ``last_bin`` of the next.

    Parameters
    ----------
    stamp_ns : (N,) int64 sample stamps, ns, increasing.
    period_ns : bin length, ns (``round(1e9 / rate_hz)``), at least 1.
    last_bin : bin of the last sample of the previous chunk, or None for the first chunk.

    Returns
    -------
    keep : (N,) bool, the samples to draw.
    last_bin : the bin of the last sample (``last_bin`` unchanged for an empty chunk).

    Examples
    --------
    >>> keep, last = pose_bins(np.array([0, 10, 40, 41, 75]), 25)
    >>> keep.tolist(), last
    ([True, False, True, False, True], 3)
    >>> pose_bins(np.array([80, 100]), 25, last)[0].tolist()
    [False, True]

    """
    stamp_ns = np.asarray(stamp_ns, dtype=np.int64)
    if len(stamp_ns) == 0:
        return np.zeros(0, dtype=bool), last_bin
    bins = stamp_ns // max(1, int(period_ns))
    previous = np.concatenate([[bins[0] - 1 if last_bin is None else last_bin], bins[:-1]])
    return bins != previous, int(bins[-1])


def handle_bar(points: np.ndarray) -> np.ndarray:
    """The handle bar, :data:`HANDLE_BAR_M` wide along x at the handle, shape ``(N, 2, 3)``."""
    centre = handle_centre(points)
    half = np.array([0.5 * HANDLE_BAR_M, 0.0, 0.0])
    return np.stack([centre - half, centre + half], axis=-2)
