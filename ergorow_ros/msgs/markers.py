"""The rower as ``visualization_msgs/MarkerArray`` on ``rower/markers``, for Foxglove and RViz.

One MarkerArray per drawn pose, in frame ``ergometer``, stamped with the kinematic sample it
shows, decimated to ``rate_hz`` of sensor time as the Rerun 3D view is. The geometry and the
colours are those of :mod:`ergorow_ros.model.scene`, the one source of every 3D view.
Markers of namespace ``rower`` (ids in :data:`MARKER_IDS`):

========== ============ =============================================================
id, name   type         what
========== ============ =============================================================
0 segments LINE_LIST    shank, thigh, pelvis, head-trunk and both arms, a colour each
1 joints   SPHERE_LIST  ankle, knee, hip, lumbar, shoulder, elbows and hands
2 seat     CUBE         the seat block whose top carries the hip
3 handle   CYLINDER     the handle bar along x, at the handle point (0, y7, z7)
4, 5 hands ARROW        force ON each hand, the handle's reaction -(0, F7y, F7z) / 2
6 seat_f   ARROW        the seat force (0, 0, F_seat) at the hip
7 rail     LINE_STRIP   the seat rail along y at z = 0
8 footrest LINE_STRIP   the stretcher (foot plate) at the foot-support angle
========== ============ =============================================================

Arrows are ``force_scale_m_per_n`` long per newton (default 1 m per 1000 N), drawn from
their point of application; a zero force gives a zero-length arrow. Every marker has
``action = ADD`` and an infinite lifetime: the next array replaces it (same ns and id).

For the live node: ``encoder = MarkerEncoder(params, rate_hz)`` once, then for every
:class:`~ergorow_ros.stream.results.Results` chunk ``for stamp_ns, data in
encoder.encode(results): publish(data)`` (CDR bytes; ``stamp_ns`` is the header stamp).
"""

from __future__ import annotations

import math

from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Point, Pose, Quaternion, Vector3
import numpy as np
from rclpy.serialization import serialize_message
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

from ergorow_ros.errors import ParameterError
from ergorow_ros.model import scene
from ergorow_ros.model.params import SegmentParams
from ergorow_ros.stream.results import Results
from ergorow_ros.topics import FRAME_ID

NAMESPACE = 'rower'
MARKER_IDS = {'segments': 0, 'joints': 1, 'seat': 2, 'handle': 3, 'handle_on_hand_r': 4,
              'handle_on_hand_l': 5, 'seat_on_hip': 6, 'rail': 7, 'stretcher': 8}
"""Marker id of each drawn part (namespace :data:`NAMESPACE`)."""

DEFAULT_RATE_HZ = 30.0
"""Poses per second of sensor time, as the Rerun 3D view of the live logger."""

SEGMENT_WIDTH_M = 0.04
JOINT_DIAMETER_M = 0.06
HANDLE_DIAMETER_M = 0.035
RAIL_WIDTH_M = 0.016
STRETCHER_WIDTH_M = 0.024
ARROW_SHAFT_M, ARROW_HEAD_M, ARROW_HEAD_LENGTH_M = 0.02, 0.045, 0.07
"""Line widths, diameters and arrow sizes, m (``Marker.scale``)."""

_X_AXIS = Quaternion(x=0.0, y=math.sqrt(0.5), z=0.0, w=math.sqrt(0.5))
"""Turns a CYLINDER's axis (z) onto x: +90 deg about y."""
_JOINT_COLOR = np.array([235, 235, 235], dtype=np.uint8)


def _color(rgb: np.ndarray, alpha: float = 1.0) -> ColorRGBA:
    r, g, b = (float(c) / 255.0 for c in rgb)
    return ColorRGBA(r=r, g=g, b=b, a=alpha)


def _points(xyz: np.ndarray) -> list[Point]:
    return [Point(x=float(x), y=float(y), z=float(z)) for x, y, z in np.reshape(xyz, (-1, 3))]


class MarkerEncoder:
    """Serialised ``rower/markers`` MarkerArrays of successive result chunks.

    Parameters
    ----------
    params : segment parameters (lengths for the forward kinematics, foot angle).
    rate_hz : poses per second of sensor time (> 0); the first sample of every new
        ``1 / rate_hz`` bin is drawn, whatever the chunking.
    force_scale_m_per_n : arrow length per newton, m/N (> 0).
    frame_id : header frame of every marker.

    Examples
    --------
    >>> encoder = MarkerEncoder(paper_params(), rate_hz=30.0)  # doctest: +SKIP
    >>> for stamp_ns, data in encoder.encode(results):          # doctest: +SKIP
    ...     publisher.publish(data)
    """

    def __init__(self, params: SegmentParams, rate_hz: float = DEFAULT_RATE_HZ,
                 force_scale_m_per_n: float = 1e-3, frame_id: str = FRAME_ID) -> None:
        for name, value in (('rate_hz', rate_hz), ('force_scale_m_per_n', force_scale_m_per_n)):
            if not (math.isfinite(value) and value > 0):
                raise ParameterError(name, value, 'must be finite and positive')
        self.params = params
        self.rate_hz = float(rate_hz)
        self.frame_id = frame_id
        self._period_ns = max(1, round(1e9 / rate_hz))
        self._scale = float(force_scale_m_per_n)
        self._last_bin: int | None = None
        self._rail = _points(scene.rail_strip(params))
        self._stretcher = _points(scene.stretcher_strip(params))
        self._segment_colors = [_color(c) for c in scene.PALETTE[:len(scene.SEGMENT_NAMES)]
                                for _ in range(2)]
        self._template = _Template(self)

    def encode(self, results: Results) -> list[tuple[int, bytes]]:
        """(stamp_ns, CDR bytes) of the MarkerArrays of ``results``' drawn samples, in order.

        Samples whose q is not finite are skipped (nothing to draw); non-finite forces draw
        zero-length arrows.
        """
        stamp = np.asarray(results.stamp_ns, dtype=np.int64)
        keep, self._last_bin = scene.pose_bins(stamp, self._period_ns, self._last_bin)
        q = np.asarray(results.q, dtype=float)
        if len(q):
            keep &= np.isfinite(q).all(axis=1)
        if not keep.any():
            return []
        stamp = stamp[keep]
        forces = [np.nan_to_num(np.asarray(getattr(results, f), dtype=float)[keep])
                  for f in ('handle_fy', 'handle_fz', 'seat_fz')]
        values = _pose_values(scene.body_points(q[keep], self.params), *forces, self._scale)
        return list(zip(stamp.tolist(), self._template.fill(stamp, values), strict=True))

    def _marker(self, header: Header, name: str, kind: int, scale: tuple[float, float, float],
                color: ColorRGBA, **fields: object) -> Marker:
        return Marker(header=header, ns=NAMESPACE, id=MARKER_IDS[name], type=kind,
                      action=Marker.ADD, scale=Vector3(x=scale[0], y=scale[1], z=scale[2]),
                      color=color, lifetime=Duration(), frame_locked=False, **fields)

    def array(self, headers: list[Header], values: np.ndarray) -> MarkerArray:
        """One MarkerArray built field by field (the template of the fast path).

        ``headers`` has one header per marker, ``values`` the (V,) doubles of
        :func:`_pose_values` for one pose.
        """
        seg, joints, seat, handle, arrows = np.split(values, np.cumsum(_VALUE_SIZES)[:-1])
        arrows = arrows.reshape(3, 2, 3)
        white = _color(_JOINT_COLOR)
        m = self._marker
        h = iter(headers)
        markers = [
            m(next(h), 'segments', Marker.LINE_LIST, (SEGMENT_WIDTH_M, 0.0, 0.0), white,
              points=_points(seg), colors=self._segment_colors),
            m(next(h), 'joints', Marker.SPHERE_LIST, (JOINT_DIAMETER_M,) * 3, white,
              points=_points(joints)),
            m(next(h), 'seat', Marker.CUBE, tuple(2 * scene.SEAT_HALF_SIZE_M),
              _color(scene.SEAT_COLOR), pose=Pose(position=_points(seat)[0])),
            m(next(h), 'handle', Marker.CYLINDER,
              (HANDLE_DIAMETER_M, HANDLE_DIAMETER_M, scene.HANDLE_BAR_M),
              _color(scene.HANDLE_COLOR),
              pose=Pose(position=_points(handle)[0], orientation=_X_AXIS)),
        ]
        for name, ends, rgb in zip(scene.FORCE_ARROW_NAMES, arrows, scene.FORCE_COLORS,
                                   strict=True):
            markers.append(m(next(h), name, Marker.ARROW,
                             (ARROW_SHAFT_M, ARROW_HEAD_M, ARROW_HEAD_LENGTH_M), _color(rgb),
                             points=_points(ends)))
        markers.append(m(next(h), 'rail', Marker.LINE_STRIP, (RAIL_WIDTH_M, 0.0, 0.0),
                         _color(scene.RAIL_COLOR), points=self._rail))
        markers.append(m(next(h), 'stretcher', Marker.LINE_STRIP,
                         (STRETCHER_WIDTH_M, 0.0, 0.0), _color(scene.STRETCHER_COLOR),
                         points=self._stretcher))
        return MarkerArray(markers=markers)


_VALUE_SIZES = (len(scene.SEGMENT_NAMES) * 2 * 3, len(scene.POINT_NAMES) * 3, 3, 3,
                len(scene.FORCE_ARROW_NAMES) * 2 * 3)
"""Doubles per pose: segment end points, joint points, seat and handle centres, arrow ends."""


def _pose_values(points: np.ndarray, handle_fy: np.ndarray, handle_fz: np.ndarray,
                 seat_fz: np.ndarray, scale_m_per_n: float) -> np.ndarray:
    """The (M, V) doubles that change from pose to pose, in the order of ``_VALUE_SIZES``."""
    origins, vectors = scene.force_arrows(points, handle_fy, handle_fz, seat_fz, scale_m_per_n)
    m = points.shape[0]
    parts = [scene.segment_strips(points), points, scene.seat_centre(points),
             scene.handle_centre(points), np.stack([origins, origins + vectors], axis=-2)]
    return np.concatenate([p.reshape(m, -1) for p in parts], axis=1)


class _Template:
    """The CDR bytes of one MarkerArray and where its stamps and pose values sit in them.

    rclpy serialises a MarkerArray in about 1 ms (most of it converting the Python objects);
    the poses differ only in fixed-size fields, so the template is serialised once with a
    sentinel in every field that changes, each sentinel is located (it must occur exactly
    once), and each pose is the template with its values written at those offsets: about
    30 us a pose. The sentinels are random per template: rclpy leaves CDR padding bytes
    uninitialised, and they may hold stale copies of an earlier template's fields.
    """

    ATTEMPTS = 4

    def __init__(self, encoder: MarkerEncoder) -> None:
        rng = np.random.default_rng()
        for attempt in range(self.ATTEMPTS):
            try:
                self._build(encoder, rng)
                return
            except ParameterError:
                if attempt == self.ATTEMPTS - 1:
                    raise

    def _build(self, encoder: MarkerEncoder, rng: np.random.Generator) -> None:
        n_markers = len(MARKER_IDS)
        n_values = sum(_VALUE_SIZES)
        # random finite doubles in [2**700, 2**701) and 32-bit integers with no zero byte
        values = rng.uniform(1.0, 2.0, n_values) * 2.0**700
        secs = [int(v) for v in rng.integers(0x41414141, 0x7E7E7E7E, n_markers)]
        nsecs = [int(v) for v in rng.integers(0x81818181, 0xFEFEFEFE, n_markers)]
        headers = [Header(stamp=Time(sec=s, nanosec=n), frame_id=encoder.frame_id)
                   for s, n in zip(secs, nsecs, strict=True)]
        data = serialize_message(encoder.array(headers, values))
        if data[:2] != b'\x00\x01':
            raise ValueError(f'marker template: CDR encapsulation {data[:4].hex()} is not '
                             'little-endian')
        self.bytes = np.frombuffer(data, dtype=np.uint8)
        self.value_offsets = np.array([_find(data, np.float64(v).tobytes()) for v in values])
        self.sec_offsets = np.array([_find(data, np.int32(s).tobytes()) for s in secs])
        self.nsec_offsets = np.array([_find(data, np.uint32(n).tobytes()) for n in nsecs])

    def fill(self, stamp_ns: np.ndarray, values: np.ndarray) -> list[bytes]:
        """The serialised arrays of poses stamped ``stamp_ns`` (M,) with ``values`` (M, V)."""
        m = len(stamp_ns)
        buf = np.tile(self.bytes, (m, 1))
        le = values.astype('<f8').view(np.uint8).reshape(m, -1, 8)
        for j, offset in enumerate(self.value_offsets):
            buf[:, offset:offset + 8] = le[:, j]
        sec = (stamp_ns // 1_000_000_000).astype('<i4').view(np.uint8).reshape(m, 4)
        nsec = (stamp_ns % 1_000_000_000).astype('<u4').view(np.uint8).reshape(m, 4)
        for offset in self.sec_offsets:
            buf[:, offset:offset + 4] = sec
        for offset in self.nsec_offsets:
            buf[:, offset:offset + 4] = nsec
        return [row.tobytes() for row in buf]


def _find(data: bytes, pattern: bytes) -> int:
    """The one offset of ``pattern`` in ``data``."""
    first = data.find(pattern)
    if first < 0 or data.find(pattern, first + 1) >= 0:
        raise ParameterError('marker template', pattern.hex(), 'must occur exactly once')
    return first
