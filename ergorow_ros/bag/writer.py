"""rosbag2-compatible MCAP bag writer that takes raw CDR bytes (no rclpy needed).

Layout (rosbag2 Jazzy's ``SequentialWriter`` + ``rosbag2_storage_mcap``): a directory
``<dir>`` with ``<dir.name>_0.mcap``, ``_1.mcap``, ... (one per split) and, at ``close()``,
``metadata.yaml`` version 9. Each MCAP file has profile ``ros2``, one ``ros2msg`` schema per
type, one ``cdr`` channel per topic with metadata ``offered_qos_profiles`` and
``topic_type_hash``, and a ``rosbag2`` metadata record written at open, split and close.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
import operator
import os
from pathlib import Path
import threading
from types import TracebackType

from mcap.well_known import MessageEncoding, Profile, SchemaEncoding
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType

from ergorow_ros import __version__
from ergorow_ros.bag.mcap_writer import ChunkWriter
from ergorow_ros.bag.metadata import BagMetadata, FileInfo, TopicInfo, write_metadata
from ergorow_ros.bag.qos_profiles import RELIABLE, QosProfile, to_yaml_string
from ergorow_ros.bag.schemas import message_definition, normalize, type_hash
from ergorow_ros.errors import BagError, ParameterError

LIBRARY = f'ergorow_ros/{__version__}; {LIBRARY_IDENTIFIER}'
METADATA_RECORD = 'rosbag2'
METADATA_KEY = 'serialized_metadata'
MIN_BAG_SIZE = 1024
"""rosbag2_storage_mcap's minimum split size in bytes."""
DEFAULT_CHUNK_SIZE = 768 * 1024
"""Chunk size of the mcap C++ library vendored by Jazzy (v1.3.0)."""
COMPRESSIONS = {None: CompressionType.NONE, 'zstd': CompressionType.ZSTD,
                'lz4': CompressionType.LZ4}


class BagWriter:
    """Write a rosbag2 bag directory from raw CDR messages.

    Parameters
    ----------
    path : bag directory to create; it must not exist or be empty.
    max_bag_size : split when the current file reaches this many bytes (>= 1024), or None.
    max_bag_duration_s : split when a message is more than this many seconds of log time
        after the first message of the current file, or None.
    flush_period_s : close the open chunk and flush the file once this much log time has
        passed since the last flush, so a hard kill loses at most about that much data.
    compression : chunk compression, None, 'zstd' or 'lz4' (metadata.yaml keeps
        ``compression_format: ""`` since it is storage-level compression).
    chunk_size : chunk size in bytes before compression.
    custom_data : string map stored as metadata.yaml ``custom_data``.

    Notes
    -----
    ``write`` is serialised by a lock, so callbacks of several threads may share one writer.
    Flushing does not fsync: a killed process loses nothing flushed, a power cut may.

    Examples
    --------
    >>> with BagWriter(tmp / 'bag') as bag:  # doctest: +SKIP
    ...     bag.add_topic('joint_states', 'sensor_msgs/msg/JointState', SENSOR_DATA)
    ...     bag.write('joint_states', cdr_bytes, log_time_ns=stamp_ns)
    """

    def __init__(self, path: str | os.PathLike, *, max_bag_size: int | None = None,
                 max_bag_duration_s: float | None = None, flush_period_s: float = 1.0,
                 compression: str | None = None, chunk_size: int = DEFAULT_CHUNK_SIZE,
                 custom_data: Mapping[str, str] | None = None) -> None:
        if max_bag_size is not None and not max_bag_size >= MIN_BAG_SIZE:
            raise ParameterError('max_bag_size', max_bag_size,
                                 f'must be None or at least {MIN_BAG_SIZE} bytes')
        if max_bag_duration_s is not None and not max_bag_duration_s > 0:
            raise ParameterError('max_bag_duration_s', max_bag_duration_s,
                                 'must be None or positive')
        if not flush_period_s >= 0:
            raise ParameterError('flush_period_s', flush_period_s, 'must be non-negative')
        if compression not in COMPRESSIONS:
            raise ParameterError('compression', compression,
                                 f'must be one of {list(COMPRESSIONS)}')
        if not chunk_size > 0:
            raise ParameterError('chunk_size', chunk_size, 'must be positive')
        self.path = Path(path)
        if self.path.exists() and (not self.path.is_dir() or any(self.path.iterdir())):
            raise BagError(self.path, 'already exists and is not an empty directory; '
                           'refusing to overwrite it')
        self.path.mkdir(parents=True, exist_ok=True)
        self._max_size = max_bag_size
        self._max_duration_ns = (None if max_bag_duration_s is None
                                 else round(max_bag_duration_s * 1e9))
        self._flush_period_ns = round(flush_period_s * 1e9)
        self._compression = COMPRESSIONS[compression]
        self._chunk_size = chunk_size
        self._lock = threading.Lock()
        self._topics: dict[str, TopicInfo] = {}
        self._metadata = BagMetadata(custom_data=dict(custom_data) if custom_data else None)
        self._last_flush_ns: int | None = None
        self._last_log_ns: int | None = None
        self._closed = False
        self._open_file()

    @property
    def files(self) -> list[Path]:
        """Storage files written so far, in order."""
        return [self.path / f.path for f in self._metadata.files]

    def add_topic(self, topic: str, msgtype: str,
                  qos: QosProfile | Sequence[QosProfile] | None = None) -> None:
        """Declare ``topic`` of ``msgtype`` (``pkg/msg/Type``) with its offered QoS profiles.

        ``qos`` None means ``(RELIABLE,)``; an empty sequence records no profiles. Adding a
        topic again with the same type is a no-op.
        """
        profiles = (RELIABLE,) if qos is None else (
            (qos,) if isinstance(qos, QosProfile) else tuple(qos))
        if not all(isinstance(p, QosProfile) for p in profiles):
            raise ParameterError('qos', qos, 'must be a QosProfile, a sequence of them or None')
        msgtype = normalize(msgtype)
        with self._lock:
            self._check_open()
            known = self._topics.get(topic)
            if known is not None:
                if known.msgtype != msgtype:
                    raise ParameterError('msgtype', msgtype,
                                         f'differs from {known.msgtype!r} of topic {topic!r}')
                return
            info = TopicInfo(topic, msgtype, profiles, type_hash(msgtype))
            message_definition(msgtype)  # an unknown type fails here, before any change
            self._topics[topic] = info
            self._metadata.topics.append(info)
            self._register(info)

    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        """Append one serialised message; times are int ns (log = receive, publish = send).

        Log times may come in any order. Splits happen before the message, flushes after.
        """
        log_time_ns = _stamp('log_time_ns', log_time_ns)
        publish_time_ns = log_time_ns if publish_time_ns is None else _stamp(
            'publish_time_ns', publish_time_ns)
        with self._lock:
            info, current = self._target(topic, log_time_ns)
            self._writer.add_message(self._channel_ids[topic], log_time_ns, bytes(data),
                                     publish_time_ns)
            current.add(log_time_ns)
            info.message_count += 1
            self._logged(log_time_ns)

    def write_many(self, topic: str, datas: Sequence[bytes], log_time_ns: int,
                   publish_times_ns: Sequence[int | None] | None = None) -> None:
        """Append messages of one topic logged at one time (a node step's take).

        The same as :meth:`write` for each message in turn, under one lock; a split
        happens before the batch, never inside it. ``publish_times_ns`` (one per message,
        None entries or None for all: the log time) are the senders' times.
        """
        if not datas:
            return
        log_time_ns = _stamp('log_time_ns', log_time_ns)
        publish = [log_time_ns if t is None else _stamp('publish_time_ns', t)
                   for t in (publish_times_ns or [None] * len(datas))]
        with self._lock:
            info, current = self._target(topic, log_time_ns)
            channel, add = self._channel_ids[topic], self._writer.add_message
            for data, sent in zip(datas, publish, strict=True):
                add(channel, log_time_ns, bytes(data), sent)
            current.add_span(log_time_ns, log_time_ns, len(datas))
            info.message_count += len(datas)
            self._logged(log_time_ns)

    def _target(self, topic: str, log_time_ns: int) -> tuple:
        """Under the lock: the topic's info and the file for a message at ``log_time_ns``.

        The topic must be declared; a split that is due opens the next file first.
        """
        self._check_open()
        info = self._topics.get(topic)
        if info is None:
            raise ParameterError('topic', topic, 'must be declared with add_topic() first')
        current = self._metadata.files[-1]
        if current.message_count and self._should_split(current, log_time_ns):
            self._finish_file()
            self._open_file()
            current, self._last_flush_ns = self._metadata.files[-1], None
        return info, current

    def _logged(self, log_time_ns: int) -> None:
        """Under the lock, after a write at ``log_time_ns``: flush once a period is due."""
        self._last_log_ns = log_time_ns
        if self._last_flush_ns is None:
            self._last_flush_ns = log_time_ns
        elif log_time_ns - self._last_flush_ns >= self._flush_period_ns:
            self._flush(log_time_ns)

    @property
    def closed(self) -> bool:
        """True once :meth:`close` has run."""
        return self._closed

    def update_custom_data(self, values: Mapping[str, str]) -> None:
        """Add or replace ``custom_data`` entries (strings).

        They are written at the next split and at :meth:`close` (metadata.yaml and the
        ``rosbag2`` metadata record).
        """
        with self._lock:
            self._check_open()
            data = dict(self._metadata.custom_data or {})
            data.update({str(k): str(v) for k, v in values.items()})
            self._metadata.custom_data = data

    def write_batch(self, messages: Sequence[tuple[str, bytes, int]]) -> None:
        """Append ``(topic, data, log_time_ns)`` messages in order (publish time = log time).

        The same as :meth:`write` for each message in turn, under one lock, with the
        bookkeeping done once per batch (a flush after the batch, not inside it) when the
        writer does not split; a splitting writer writes them one by one. Every topic and
        the first and last log times are checked before anything is written.
        """
        if not messages:
            return
        if self._max_size is not None or self._max_duration_ns is not None:
            for topic, data, log_time_ns in messages:
                self.write(topic, data, log_time_ns)
            return
        times = [m[2] for m in messages]
        first = _stamp('log_time_ns', min(times))
        last = _stamp('log_time_ns', max(times))
        counts: dict[str, int] = {}
        for topic, _, _ in messages:
            counts[topic] = counts.get(topic, 0) + 1
        with self._lock:
            self._check_open()
            unknown = sorted(set(counts) - set(self._topics))
            if unknown:
                raise ParameterError('topic', unknown, 'must be declared with add_topic() first')
            ids, add = self._channel_ids, self._writer.add_message
            for topic, data, log_time_ns in messages:
                add(ids[topic], log_time_ns, data, log_time_ns)
            self._metadata.files[-1].add_span(first, last, len(messages))
            for topic, n in counts.items():
                self._topics[topic].message_count += n
            self._last_log_ns = times[-1]
            if self._last_flush_ns is None:
                self._last_flush_ns = times[0]
            if times[-1] - self._last_flush_ns >= self._flush_period_ns:
                self._flush(times[-1])

    def flush(self) -> None:
        """Close the open chunk and flush it to the operating system now."""
        with self._lock:
            self._check_open()
            self._flush(self._last_log_ns)

    def close(self) -> None:
        """Finish the current file (summary, statistics, footer) and write metadata.yaml.

        Safe to call more than once.
        """
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._finish_file()
            write_metadata(self.path, self._metadata)

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def _check_open(self) -> None:
        if self._closed:
            raise BagError(self.path, 'bag writer is closed')

    def _should_split(self, current: FileInfo, log_time_ns: int) -> bool:
        if self._max_size is not None and (self._stream.tell() + self._writer.pending_bytes
                                           >= self._max_size):
            return True
        return (self._max_duration_ns is not None
                and log_time_ns - current.starting_time_ns > self._max_duration_ns)

    def _open_file(self) -> None:
        name = f'{self.path.name}_{len(self._metadata.files)}.mcap'
        self._metadata.files.append(FileInfo(name))
        self._stream = open(self.path / name, 'wb')
        self._writer = ChunkWriter(self._stream, chunk_size=self._chunk_size,
                                   compression=self._compression)
        self._writer.start(profile=Profile.ROS2, library=LIBRARY)
        self._write_metadata_record()
        self._schema_ids: dict[str, int] = {}
        self._channel_ids: dict[str, int] = {}
        for info in self._topics.values():
            self._register(info)
        self._writer.flush()

    def _register(self, info: TopicInfo) -> None:
        if info.msgtype not in self._schema_ids:
            self._schema_ids[info.msgtype] = self._writer.register_schema(
                info.msgtype, SchemaEncoding.ROS2,
                message_definition(info.msgtype).encode('utf-8'))
        self._channel_ids[info.name] = self._writer.register_channel(
            info.name, MessageEncoding.CDR, self._schema_ids[info.msgtype],
            {'offered_qos_profiles': to_yaml_string(info.qos),
             'topic_type_hash': info.type_hash})

    def _write_metadata_record(self) -> None:
        self._writer.add_metadata(METADATA_RECORD, {METADATA_KEY: self._metadata.to_yaml()})

    def _flush(self, log_time_ns: int | None) -> None:
        self._writer.flush()
        self._last_flush_ns = log_time_ns

    def _finish_file(self) -> None:
        self._write_metadata_record()
        self._writer.finish()
        self._stream.close()


def _stamp(name: str, value: object) -> int:
    """``value`` as a Python int of nanoseconds (numpy integers welcome), checked >= 0."""
    try:
        stamp = operator.index(value)
    except TypeError:
        raise ParameterError(name, value, 'must be an integer number of ns') from None
    if not 0 <= stamp < 2**64:
        raise ParameterError(name, value, 'must be a non-negative integer number of ns')
    return stamp
