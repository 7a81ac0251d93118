"""What a bag holds, in the manner of ``ros2 bag info``: :func:`bag_info` and :func:`format_info`.

Storage, size, duration, start and end, message count and compression of the whole bag, and
per topic its type, message count, rate and offered QoS. Everything comes from the files
themselves (summary, chunk and message indexes of an intact file; a salvage pass over a
damaged one, see :mod:`ergorow_ros.bag.scan`), so a bag without metadata.yaml or cut by a
hard kill is described as far as it is readable. No message is decompressed for an intact
file: per-topic times come from the MCAP message indexes.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import UTC, datetime
import os
from pathlib import Path
import struct

import numpy as np
import yaml

from ergorow_ros.bag.metadata import METADATA_FILE, read_metadata
from ergorow_ros.bag.qos_profiles import History, QosProfile
from ergorow_ros.bag.reader import BagReader
from ergorow_ros.bag.scan import DECODE_ERRORS, FileScan
from ergorow_ros.errors import BagError

NO_COMPRESSION = 'none'


@dataclass(frozen=True)
class TopicSummary:
    """One topic: name, type, count, first and last log time (ns, None without messages)."""

    name: str
    msgtype: str
    message_count: int
    first_ns: int | None
    last_ns: int | None
    qos: tuple[QosProfile, ...] = ()
    serialization_format: str = 'cdr'

    @property
    def rate_hz(self) -> float | None:
        """Mean message rate, (count - 1) / (last - first) in Hz; None below two messages."""
        if self.message_count < 2 or self.first_ns is None or self.last_ns == self.first_ns:
            return None
        return (self.message_count - 1) / ((self.last_ns - self.first_ns) * 1e-9)


@dataclass
class BagInfo:
    """A bag's description (see the module docstring); sizes in bytes, times in ns."""

    path: Path
    files: list[tuple[str, int]] = field(default_factory=list)
    storage_id: str = 'mcap'
    ros_distro: str = ''
    message_count: int = 0
    start_ns: int | None = None
    end_ns: int | None = None
    compression: tuple[str, ...] = ()
    topics: list[TopicSummary] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)

    @property
    def size_bytes(self) -> int:
        """Total size of the storage files."""
        return sum(size for _, size in self.files)

    @property
    def duration_ns(self) -> int:
        """Last minus first log time; 0 for a bag without messages."""
        return 0 if self.start_ns is None else self.end_ns - self.start_ns


def _index_times(scan: FileScan) -> dict[int, tuple[int, int]]:
    """Per channel, first and last log time from the message indexes of an intact file."""
    from mcap.reader import SeekingReader

    times: dict[int, tuple[int, int]] = {}
    with open(scan.path, 'rb') as f:
        summary = SeekingReader(f).get_summary()
        indexes = summary.chunk_indexes if summary is not None else []
        for chunk in indexes:
            for channel_id, offset in chunk.message_index_offsets.items():
                f.seek(offset)
                head = f.read(15)
                _, _, _, records_len = struct.unpack('<BQHI', head)
                stamps = np.frombuffer(f.read(records_len), dtype='<u8')[::2]
                if stamps.size:
                    lo, hi = int(stamps.min()), int(stamps.max())
                    first, last = times.get(channel_id, (lo, hi))
                    times[channel_id] = (min(first, lo), max(last, hi))
        if not indexes and scan.counts:  # an unchunked file: read the log times
            f.seek(0)
            for _, channel, message in SeekingReader(f).iter_messages(log_time_order=False):
                t = message.log_time
                first, last = times.get(channel.id, (t, t))
                times[channel.id] = (min(first, t), max(last, t))
    return times


def _compressions(scan: FileScan) -> set[str]:
    if not scan.intact:
        return {scan.compression or NO_COMPRESSION} if scan.counts else set()
    from mcap.reader import SeekingReader

    with open(scan.path, 'rb') as f:
        summary = SeekingReader(f).get_summary()
    return {c.compression or NO_COMPRESSION for c in summary.chunk_indexes}


def _ros_distro(reader: BagReader) -> str:
    if (reader.path / METADATA_FILE).is_file():
        try:
            return read_metadata(reader.path).ros_distro
        except BagError:
            pass
    for scan in reader.scans:
        for record in scan.metadata:
            if record.name == 'rosbag2' and 'serialized_metadata' in record.metadata:
                try:
                    node = yaml.safe_load(record.metadata['serialized_metadata'])
                except yaml.YAMLError:
                    continue
                if isinstance(node, dict) and node.get('ros_distro'):
                    return str(node['ros_distro'])
    return ''


def bag_info(path: str | os.PathLike) -> BagInfo:
    """Describe the bag at ``path`` (a bag directory or one .mcap file).

    Raises
    ------
    BagError
        If the path is not a bag (see :class:`~ergorow_ros.bag.BagReader`).
    """
    reader = BagReader(path)
    info = BagInfo(path=reader.path, ros_distro=_ros_distro(reader),
                   problems=list(reader.problems), message_count=reader.message_count)
    info.files = [(scan.path.name, scan.path.stat().st_size) for scan in reader.scans]
    spans: dict[str, tuple[int, int]] = {}
    compressions: set[str] = set()
    for scan in reader.scans:
        try:
            times = _index_times(scan) if scan.intact else scan.times
            compressions |= _compressions(scan)
        except DECODE_ERRORS as err:
            info.problems.append(f'{scan.path.name}: unreadable indexes ({err!r})')
            continue
        for channel_id, (first, last) in times.items():
            topic = scan.channels[channel_id].topic
            lo, hi = spans.get(topic, (first, last))
            spans[topic] = (min(lo, first), max(hi, last))
    for name, topic in sorted(reader.topics.items()):
        first, last = spans.get(name, (None, None))
        info.topics.append(TopicSummary(name, topic.msgtype, topic.message_count, first, last,
                                        topic.qos, topic.serialization_format))
    if reader.message_count:
        info.start_ns, info.end_ns = reader.start_time_ns, reader.end_time_ns
    info.compression = tuple(sorted(compressions))
    return info


def format_size(size: int) -> str:
    """Bytes as ``ros2 bag info`` prints them: B, KiB, MiB, GiB with one decimal."""
    value, unit = float(size), 'B'
    for unit in ('B', 'KiB', 'MiB', 'GiB', 'TiB'):
        if value < 1024 or unit == 'TiB':
            break
        value /= 1024
    return f'{size} B' if unit == 'B' else f'{value:.1f} {unit}'


def format_time(t_ns: int | None) -> str:
    """An epoch time in ns as UTC date and time with ns, and epoch seconds."""
    if t_ns is None:
        return '- (no messages)'
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    when = datetime.fromtimestamp(sec, tz=UTC).strftime('%b %d %Y %H:%M:%S')
    return f'{when}.{nsec:09d} UTC ({sec}.{nsec:09d})'


def format_qos(profiles: tuple[QosProfile, ...]) -> str:
    """Offered QoS profiles in one line: reliability, durability, history and depth."""
    if not profiles:
        return 'none recorded'
    parts = []
    for p in dict.fromkeys(profiles):
        history = (f'{p.history.value} {p.depth}' if p.history is not History.UNKNOWN
                   else 'history unknown')
        parts.append(f'{p.reliability.value}, {p.durability.value}, {history}')
    offers = f'{len(profiles)} offers: ' if len(profiles) > 1 else ''
    return offers + ' / '.join(parts)


def format_info(info: BagInfo) -> str:
    """The text ``ergorow info`` prints, laid out as ``ros2 bag info`` does."""
    label = 18
    files = [f'{name} ({format_size(size)})' for name, size in info.files] or ['-']
    compression = (', '.join(info.compression) + ' (MCAP chunks)') if info.compression \
        else f'{NO_COMPRESSION} (no chunks)'
    rows = [('Files:', files[0]), *(('', f) for f in files[1:]),
            ('Bag size:', format_size(info.size_bytes)),
            ('Storage id:', info.storage_id),
            ('ROS Distro:', info.ros_distro or 'unknown'),
            ('Duration:', f'{info.duration_ns * 1e-9:.9f}s'),
            ('Start:', format_time(info.start_ns)),
            ('End:', format_time(info.end_ns)),
            ('Messages:', str(info.message_count)),
            ('Compression:', compression)]
    width = max([len(t.name) for t in info.topics] + [1])
    kind = max([len(t.msgtype) for t in info.topics] + [1])
    count = max([len(str(t.message_count)) for t in info.topics] + [1])
    topics = []
    for t in info.topics:
        rate = f'{t.rate_hz:8.2f} Hz' if t.rate_hz is not None else f'{"-":>8s} Hz'
        topics.append(f'Topic: {t.name:<{width}} | Type: {t.msgtype:<{kind}} | '
                      f'Count: {t.message_count:>{count}} | Rate: {rate} | '
                      f'Serialization Format: {t.serialization_format} | '
                      f'QoS: {format_qos(t.qos)}')
    rows += [('Topic information:', topics[0] if topics else '-'),
             *(('', line) for line in topics[1:])]
    rows += [('Problems:' if k == 0 else '', p) for k, p in enumerate(info.problems)]
    return '\n'.join(f'{name:<{label}} {value}'.rstrip() for name, value in rows)
