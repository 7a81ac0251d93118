"""Batch CDR codecs of the node's input and output messages, on raw bytes with numpy.

The node takes every message it receives as raw CDR bytes (rclpy ``raw=True``) and decodes
a step's worth at once here instead of calling rclpy's ``deserialize_message`` per message;
the per-row outputs are encoded here too, a chunk of rows at a time. The layouts are those
of ROS 2's XCDR1 (``rmw_fastrtps``), which ``test/test_cdr.py`` checks against
``rclpy.serialization`` on randomised messages:

* a 4-byte encapsulation header: ``00 01`` little endian, ``00 00`` big endian, then two
  option bytes; every alignment below is relative to the byte after it;
* ``std_msgs/Header``: ``int32 sec``, ``uint32 nanosec``, ``string frame_id`` (a ``uint32``
  length that counts the terminating NUL, the bytes, the NUL);
* a primitive aligns to its size; a sequence is a 4-aligned ``uint32`` count followed by
  its elements, and a sequence of doubles aligns its first element to 8 only when it has
  one (an empty sequence has no padding);
* ``geometry_msgs/WrenchStamped``: the header, then six doubles (force, torque), aligned 8;
* ``sensor_msgs/JointState``: the header, ``string[] name`` (each string 4-aligned), then
  ``position``, ``velocity`` and ``effort`` as double sequences.

Decoders never trust a length: a message whose fields run past its end is reported, with
the reason, and the others decode. A header ``nanosec`` of 1e9 or more is not a time: the
message is not ok, with a reason starting ``invalid_stamp:`` (``invalid_stamps`` counts
them), as :func:`~ergorow_ros.stream.clock.stamp_ns` refuses it. Padding bytes are not
checked (rclpy leaves them uninitialised) and trailing bytes are ignored (rclpy's
JointState buffers carry some).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import struct

import numpy as np

from ergorow_ros.errors import ErgorowError, StampError
from ergorow_ros.topics import JOINT_STATES, STRETCHER_WRENCH

_HEADER = 4
"""Bytes of the encapsulation header before the payload."""
_STAMP = np.dtype([('sec', '<i4'), ('nanosec', '<u4')])


class CdrError(ErgorowError, ValueError):
    """A message is not the CDR of its type: truncated, or an unknown encapsulation."""

    def __init__(self, what: str, detail: str) -> None:
        super().__init__(f'{what}: {detail}')


def _align(offset: int, size: int) -> int:
    return (offset + size - 1) & -size


def _endian(data: bytes, what: str) -> str:
    """'<' or '>' from the encapsulation header; CdrError for anything else."""
    if len(data) < _HEADER + 12:
        raise CdrError(what, f'{len(data)} bytes is shorter than any header')
    kind = data[1]
    if data[0] != 0 or kind > 1:
        raise CdrError(what, f'unknown encapsulation {data[:2].hex()}')
    return '<' if kind == 1 else '>'


def _joined(datas: Sequence[bytes]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All messages in one uint8 buffer, with each message's start and length."""
    lengths = np.fromiter(map(len, datas), dtype=np.int64, count=len(datas))
    starts = np.zeros(len(datas), dtype=np.int64)
    np.cumsum(lengths[:-1], out=starts[1:])
    return np.frombuffer(b''.join(datas), dtype=np.uint8), starts, lengths


def _stamps(st: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nanoseconds of decoded header stamps and the mask of the invalid ones.

    A ``nanosec`` of 1e9 or more is not a time (:class:`~ergorow_ros.errors.StampError`):
    such a stamp is set to 0 and its message counted as ``invalid_stamp``, never moved by
    whole seconds.
    """
    invalid = st['nanosec'] >= 1_000_000_000
    stamp = st['sec'].astype(np.int64) * 1_000_000_000 + st['nanosec']
    if invalid.any():
        stamp[invalid] = 0
    return stamp, invalid


def _invalid_stamp_errors(st: np.ndarray, invalid: np.ndarray,
                          index: np.ndarray) -> list[tuple[int, str]]:
    """(index, reason) of the messages whose stamp ``_stamps`` found invalid."""
    return [(int(k), f'{StampError.reason}: {StampError(int(sec), int(ns))}')
            for k, sec, ns in zip(index[invalid], st['sec'][invalid], st['nanosec'][invalid],
                                  strict=True)]


def _gather(buf: np.ndarray, offsets: np.ndarray, width: int) -> np.ndarray:
    """``width`` bytes at each offset, as an (n, width) contiguous uint8 array."""
    return buf[offsets[:, None] + np.arange(width)]


@dataclass(frozen=True)
class Wrenches:
    """Decoded WrenchStamped messages, one row each; rows with ``ok`` False are not valid.

    Attributes
    ----------
    stamp_ns : (n,) int64 header stamps.
    frame_id : (n,) header frame ids (``''`` where not ok).
    wrench : (n, 6) force x, y, z (N) and torque x, y, z (N m).
    ok : (n,) bool, the message decoded with a valid stamp.
    errors : (index, reason) of every message that did not; the reason of an invalid stamp
        starts with ``invalid_stamp:`` (:attr:`invalid_stamps`).
    """

    stamp_ns: np.ndarray
    frame_id: list[str]
    wrench: np.ndarray
    ok: np.ndarray
    errors: list[tuple[int, str]]

    @property
    def invalid_stamps(self) -> int:
        """Messages refused for a header nanosec of 1e9 or more (reason ``invalid_stamp``)."""
        return _count_invalid(self.errors)


def _count_invalid(errors: list[tuple[int, str]]) -> int:
    prefix = StampError.reason + ':'
    return sum(reason.startswith(prefix) for _, reason in errors)


def _uniform_wrenches(datas: Sequence[bytes]) -> Wrenches | None:
    """The usual batch, one sensor: little endian, one length, one frame id; else None."""
    first = datas[0]
    size = len(first)
    if size < _HEADER + 12 or first[:2] != b'\x00\x01':
        return None
    flen = int.from_bytes(first[_HEADER + 8:_HEADER + 12], 'little')
    at = _HEADER + ((12 + flen + 7) & -8)
    head = first[:2]
    frame = first[_HEADER + 8:_HEADER + 12 + flen]
    if flen < 1 or at + 48 > size or not all(
            len(d) == size and d[:2] == head and d[_HEADER + 8:_HEADER + 12 + flen] == frame
            for d in datas):
        return None
    rows = np.frombuffer(b''.join(datas), dtype=np.uint8).reshape(len(datas), size)
    st = rows[:, _HEADER:_HEADER + 8].copy().view(_STAMP)[:, 0]
    stamp, invalid = _stamps(st)
    text = frame[4:-1].decode('utf-8', 'replace')
    errors = (_invalid_stamp_errors(st, invalid, np.arange(len(datas))) if invalid.any()
              else [])
    return Wrenches(stamp, [text] * len(datas), rows[:, at:at + 48].copy().view('<f8'),
                    ~invalid, errors)


def decode_wrenches(datas: Sequence[bytes]) -> Wrenches:
    """Decode WrenchStamped CDR messages in one pass (module notes for the layout)."""
    n = len(datas)
    stamp = np.zeros(n, dtype=np.int64)
    wrench = np.full((n, 6), np.nan)
    ok = np.zeros(n, dtype=bool)
    frames = [''] * n
    errors: list[tuple[int, str]] = []
    if not n:
        return Wrenches(stamp, frames, wrench, ok, errors)
    fast = _uniform_wrenches(datas)
    if fast is not None:
        return fast
    buf, starts, lengths = _joined(datas)
    short = lengths < _HEADER + 12
    head = _gather(buf, np.where(short, 0, starts), 2) if buf.size >= 2 else np.zeros((n, 2))
    bad = short | (head[:, 0] != 0) | (head[:, 1] > 1)
    for k in np.flatnonzero(bad).tolist():
        errors.append((k, f'CdrError: WrenchStamped: {lengths[k]} bytes with encapsulation '
                          f'{datas[k][:2].hex()}'))
    for kind, end in ((1, '<'), (0, '>')):
        index = np.flatnonzero(~bad & (head[:, 1] == kind))
        if not index.size:
            continue
        s = starts[index] + _HEADER
        flen = _gather(buf, s + 8, 4).view(f'{end}u4')[:, 0].astype(np.int64)
        at = s + ((12 + flen + 7) & -8)
        fits = (flen >= 1) & (at + 48 <= starts[index] + lengths[index])
        for k in index[~fits].tolist():
            errors.append((k, f'CdrError: WrenchStamped: {lengths[k]} bytes is truncated'))
        index, s, flen, at = index[fits], s[fits], flen[fits], at[fits]
        if not index.size:
            continue
        st = _gather(buf, s, 8).view(_STAMP if end == '<' else _STAMP.newbyteorder('>'))[:, 0]
        stamp[index], invalid = _stamps(st)
        wrench[index] = _gather(buf, at, 48).view(f'{end}f8')
        ok[index] = ~invalid
        if invalid.any():
            errors += _invalid_stamp_errors(st, invalid, index)
        size = int(flen[0])
        if (flen == size).all():
            chars = _gather(buf, s + 12, size - 1)
            if (chars == chars[0]).all():
                text = chars[0].tobytes().decode('utf-8', 'replace')
                for k in index.tolist():
                    frames[k] = text
                continue
        for k, lo, size in zip(index.tolist(), (s + 12 - starts[index]).tolist(),
                               (flen - 1).tolist(), strict=True):
            frames[k] = datas[k][lo:lo + size].decode('utf-8', 'replace')
    errors.sort()
    return Wrenches(stamp, frames, wrench, ok, errors)


@dataclass(frozen=True)
class JointStates:
    """Decoded JointState messages (names and positions; velocity and effort are skipped).

    Attributes
    ----------
    stamp_ns : (n,) int64 header stamps.
    names : per message, its tuple of joint names (``()`` where not ok).
    position : per message, its (k,) positions.
    ok : (n,) bool, the message decoded with a valid stamp.
    errors : (index, reason) of every message that did not; the reason of an invalid stamp
        starts with ``invalid_stamp:`` (:attr:`invalid_stamps`).
    """

    stamp_ns: np.ndarray
    names: list[tuple[str, ...]]
    position: list[np.ndarray]
    ok: np.ndarray
    errors: list[tuple[int, str]]

    @property
    def invalid_stamps(self) -> int:
        """Messages refused for a header nanosec of 1e9 or more (reason ``invalid_stamp``)."""
        return _count_invalid(self.errors)


def _joint_state_layout(data: bytes) -> tuple[tuple[str, ...], int, int]:
    """(names, offset of the first position, position count) of one message."""
    end = _endian(data, 'JointState')
    p = memoryview(data)[_HEADER:]
    u32 = struct.Struct(f'{end}I')

    def need(offset: int, size: int) -> None:
        if offset + size > len(p):
            raise CdrError('JointState', f'{len(data)} bytes is truncated')

    need(8, 4)
    o = 12 + u32.unpack_from(p, 8)[0]
    o = _align(o, 4)
    need(o, 4)
    count = u32.unpack_from(p, o)[0]
    o += 4
    names = []
    for _ in range(count):
        o = _align(o, 4)
        need(o, 4)
        size = u32.unpack_from(p, o)[0]
        need(o + 4, size)
        if size < 1:
            raise CdrError('JointState', 'a name without its terminating NUL')
        names.append(bytes(p[o + 4:o + 3 + size]).decode('utf-8', 'replace'))
        o += 4 + size
    o = _align(o, 4)
    need(o, 4)
    n_pos = u32.unpack_from(p, o)[0]
    o += 4
    if n_pos:
        o = _align(o, 8)
    need(o, 8 * n_pos)
    return tuple(names), o + _HEADER, n_pos


def decode_joint_states(datas: Sequence[bytes]) -> JointStates:
    """Decode JointState CDR messages: header stamp, names and positions.

    A message whose bytes from the frame id up to its positions equal those of the
    previous message of its layout (the usual case: one sensor, fixed names) reuses that
    parsed layout without parsing; each layout's messages are read with one numpy view.
    """
    n = len(datas)
    stamp = np.zeros(n, dtype=np.int64)
    names: list[tuple[str, ...]] = [()] * n
    position: list[np.ndarray] = [np.zeros(0)] * n
    ok = np.zeros(n, dtype=bool)
    errors: list[tuple[int, str]] = []
    groups: dict[tuple, list[int]] = {}
    last: tuple | None = None          # (head bytes, layout key) of the previous message
    for k, data in enumerate(datas):
        if last is not None:
            head, key = last
            at, count = key[2], key[3]
            if data[:2] == head[:2] and data[12:at] == head[2:] and len(data) >= at + 8 * count:
                groups[key].append(k)
                continue
        try:
            found, at, count = _joint_state_layout(data)
        except CdrError as err:
            errors.append((k, f'CdrError: {err}'))
            continue
        key = (data[1], found, at, count)
        groups.setdefault(key, []).append(k)
        last = (data[:2] + data[12:at], key)
    for (kind, found, at, count), index in groups.items():
        end = '<' if kind == 1 else '>'
        group = [datas[k] for k in index]
        heads = np.frombuffer(b''.join(g[_HEADER:_HEADER + 8] for g in group),
                              dtype=_STAMP if end == '<' else _STAMP.newbyteorder('>'))
        index_a = np.asarray(index)
        stamp[index_a], invalid = _stamps(heads)
        values = np.frombuffer(b''.join(g[at:at + 8 * count] for g in group),
                               dtype=f'{end}f8').reshape(len(group), count).astype(float)
        ok[index_a] = ~invalid
        if invalid.any():
            errors += _invalid_stamp_errors(heads, invalid, index_a)
        for row, k in enumerate(index):
            names[k] = found
            position[k] = values[row]
    errors.sort()
    return JointStates(stamp, names, position, ok, errors)


@dataclass(frozen=True)
class InputBatch:
    """One input topic's messages of a step, decoded, as the pipeline's queue takes them.

    Attributes
    ----------
    stamp_ns, labels, values : of the messages that decoded: header stamps; the names of
        each joint state or the frame id of each wrench; the positions of each joint state,
        or the (n, 3) forces of the handle and seat wrenches ((n, 6) with the torques for
        the stretcher).
    keep : indices of those messages among the ones given, or None when all decoded.
    errors : (index, reason) of every message that did not (:class:`Wrenches`).
    invalid_stamps : how many of those had a header nanosec of 1e9 or more.
    """

    stamp_ns: np.ndarray
    labels: list
    values: np.ndarray | list[np.ndarray]
    keep: np.ndarray | None
    errors: list[tuple[int, str]]
    invalid_stamps: int


def decode_inputs(topic: str, datas: Sequence[bytes]) -> InputBatch:
    """Decode the messages of the input ``topic`` (relative name) taken in one step."""
    if topic == JOINT_STATES:
        decoded = decode_joint_states(datas)
        labels, values = decoded.names, decoded.position
    else:
        decoded = decode_wrenches(datas)
        labels, values = decoded.frame_id, decoded.wrench
        if topic != STRETCHER_WRENCH:
            values = values[:, :3]
    stamps, keep = decoded.stamp_ns, None
    if decoded.errors:
        keep = np.flatnonzero(decoded.ok)
        stamps = stamps[keep]
        labels = [labels[k] for k in keep]
        values = [values[k] for k in keep] if isinstance(values, list) else values[keep]
    return InputBatch(stamps, labels, values, keep, decoded.errors, decoded.invalid_stamps)


class JointStateEncoder:
    """Encode rows of a JointState with fixed names and frame, a chunk of rows per call.

    Parameters
    ----------
    names : the joint names of every message.
    frame_id : the header frame id.

    Every message carries ``len(names)`` values in each of position, velocity and effort.
    The bytes are those of ``rclpy.serialization.serialize_message`` up to its padding and
    trailing bytes (zero here), so rclpy, rosbags and this module decode them alike.
    """

    def __init__(self, names: Sequence[str], frame_id: str) -> None:
        self.names = tuple(names)
        k = len(self.names)
        body = bytearray()

        def put(raw: bytes, align: int) -> None:
            body.extend(b'\0' * (_align(len(body), align) - len(body)))
            body.extend(raw)

        put(b'\0' * 8, 4)                              # stamp, filled per row
        frame = frame_id.encode() + b'\0'
        put(struct.pack('<I', len(frame)) + frame, 4)
        put(struct.pack('<I', k), 4)
        for name in self.names:
            raw = name.encode() + b'\0'
            put(struct.pack('<I', len(raw)) + raw, 4)
        self._offsets = []
        for _ in range(3):
            put(struct.pack('<I', k), 4)
            if k:
                put(b'', 8)
            self._offsets.append(len(body) + _HEADER)
            body.extend(b'\0' * (8 * k))
        self._template = np.frombuffer(b'\0\x01\0\0' + bytes(body), dtype=np.uint8)

    @property
    def size(self) -> int:
        """Bytes of one message."""
        return int(self._template.size)

    def encode(self, stamp_ns: np.ndarray, position: np.ndarray, velocity: np.ndarray,
               effort: np.ndarray) -> list[bytes]:
        """CDR bytes of one message per row; values of shape (n, len(names)) each."""
        stamp_ns = np.asarray(stamp_ns, dtype=np.int64)
        n, k = stamp_ns.shape[0], len(self.names)
        buf = np.empty((n, self.size), dtype=np.uint8)
        buf[:] = self._template
        st = buf[:, _HEADER:_HEADER + 8].view(_STAMP)[:, 0]
        st['sec'] = stamp_ns // 1_000_000_000
        st['nanosec'] = stamp_ns % 1_000_000_000
        for at, values in zip(self._offsets, (position, velocity, effort), strict=True):
            buf[:, at:at + 8 * k].view('<f8')[:] = np.asarray(values, dtype=float).reshape(n, k)
        raw = buf.tobytes()
        size = self.size
        return [raw[i:i + size] for i in range(0, n * size, size)]
