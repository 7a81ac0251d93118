"""Read raw CDR messages from a rosbag2 MCAP bag (directory or bare .mcap), damage included.

Intact files are read through their index (``mcap.reader.SeekingReader``), chunk by chunk
when their chunks do not overlap in log time (what rosbag2 and :class:`BagWriter` write):
each chunk's records are parsed in one pass, without mcap's per-message priority queue,
in the same order (log time, then file order). A file without
summary, for instance one cut by a hard kill, is salvaged record by record (see
:mod:`ergorow_ros.bag.scan`) and what went wrong is listed in :attr:`BagReader.problems`.
"""

from __future__ import annotations

from collections.abc import Collection, Iterator
import heapq
import itertools
import operator
import os
from pathlib import Path
import struct
from typing import BinaryIO, NamedTuple
import zlib

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import Chunk, ChunkIndex
from mcap.stream_reader import CRCValidationError, get_chunk_data_stream

from ergorow_ros.bag.metadata import TopicInfo
from ergorow_ros.bag.scan import (
    DECODE_ERRORS,
    FileScan,
    bag_files,
    bag_metadata,
    salvage,
    scan_file,
)
from ergorow_ros.errors import BagError, ParameterError


class BagMessage(NamedTuple):
    """One message: topic, type name, log (receive) time in ns, CDR bytes."""

    topic: str
    msgtype: str
    log_time_ns: int
    data: bytes


class BagReader:
    """Messages and topics of a bag, tolerant of unfinished files.

    Parameters
    ----------
    path : a bag directory (files in metadata.yaml order, or by ``_<N>`` index without it)
        or one .mcap file.

    Attributes
    ----------
    files : the storage files, in order.
    scans : what each present file holds (:class:`~ergorow_ros.bag.scan.FileScan`).
    metadata : :class:`BagMetadata` rebuilt from the files (counts of readable messages).
    problems : one line per damaged file: which file, what was wrong, how many messages
        were salvaged. Empty for an intact bag.

    Raises
    ------
    BagError
        If the path does not exist, holds no .mcap file, or a file is not MCAP at all.

    Notes
    -----
    Salvaged files are sorted in memory when read, intact ones are streamed.
    """

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        self.files = bag_files(self.path)
        self.scans: list[FileScan] = []
        self.problems: list[str] = []
        for file in self.files:
            if not file.is_file():
                self.problems.append(f'{file.name}: listed in metadata.yaml but missing; '
                                     'salvaged 0 messages')
                continue
            scan = scan_file(file)
            self.scans.append(scan)
            if scan.problem:
                self.problems.append(scan.problem)
        self.metadata = bag_metadata(self.scans)

    @property
    def topics(self) -> dict[str, TopicInfo]:
        """Topic name -> :class:`TopicInfo` (type, offered QoS, hash, message count)."""
        return {t.name: t for t in self.metadata.topics}

    @property
    def message_count(self) -> int:
        """Number of readable messages."""
        return self.metadata.message_count

    @property
    def start_time_ns(self) -> int:
        """Earliest log time in ns (2**63 - 1 for a bag without messages)."""
        return self.metadata.starting_time_ns

    @property
    def end_time_ns(self) -> int:
        """Latest log time in ns (0 for a bag without messages)."""
        return self.start_time_ns + self.metadata.duration_ns if self.message_count else 0

    def messages(self, topics: Collection[str] | None = None) -> Iterator[BagMessage]:
        """Yield ``(topic, msgtype, log_time_ns, data)`` in log-time order across all files.

        Messages with equal log times keep file order. ``topics`` None means all topics.
        """
        if topics is not None:
            unknown = sorted(set(topics) - set(self.topics))
            if unknown:
                raise ParameterError('topics', unknown, f'must be among {sorted(self.topics)}')
        streams = [_file_messages(scan, topics) for scan in self.scans]
        if len(streams) == 1:  # one file is in log-time order already: no merge to pay for
            yield from streams[0]
            return
        yield from heapq.merge(*streams, key=lambda m: m.log_time_ns)


def _file_messages(scan: FileScan, topics: Collection[str] | None) -> Iterator[BagMessage]:
    names = {cid: (ch.topic, scan.schemas[ch.schema_id].name if ch.schema_id in scan.schemas
                   else '') for cid, ch in scan.channels.items()}
    wanted = {cid for cid, (topic, _) in names.items() if topics is None or topic in topics}
    if not wanted:
        return
    if scan.intact:
        with open(scan.path, 'rb') as f:
            try:
                reader = SeekingReader(f, validate_crcs=True)
                summary = reader.get_summary()
                chunks = sorted(summary.chunk_indexes if summary else (),
                                key=operator.attrgetter('chunk_start_offset'))
                if chunks and all(a.message_end_time <= b.message_start_time
                                  for a, b in itertools.pairwise(chunks)):
                    wanted_names = {cid: names[cid] for cid in wanted}
                    for index in chunks:
                        yield from _chunk_messages(f, index, wanted_names)
                    return
                for _, channel, message in reader.iter_messages(
                        topics=None if topics is None else list(topics)):
                    topic, msgtype = names[channel.id]
                    yield BagMessage(topic, msgtype, message.log_time, message.data)
            except DECODE_ERRORS as err:
                raise BagError(scan.path, f'damaged data section ({err!r})') from err
        return
    salvaged = [m for m in salvage(FileScan(scan.path)) if m.channel_id in wanted]
    salvaged.sort(key=lambda m: m.log_time)
    for message in salvaged:
        topic, msgtype = names[message.channel_id]
        yield BagMessage(topic, msgtype, message.log_time, message.data)


_MESSAGE_HEAD = struct.Struct('<HIQQ')
"""channel id, sequence, log time, publish time: the fixed part of a Message record."""


def _chunk_messages(f: BinaryIO, index: ChunkIndex,
                    names: dict[int, tuple[str, str]]) -> list[BagMessage]:
    """The messages of one chunk on the channels ``names``, in log-time order (stable).

    The chunk's CRC is checked as ``SeekingReader(validate_crcs=True)`` does.
    """
    f.seek(index.chunk_start_offset + 1 + 8)
    chunk = Chunk.read(ReadDataStream(f))
    stream, size = get_chunk_data_stream(chunk)
    data = stream.read(size)
    if chunk.uncompressed_crc != 0 and zlib.crc32(data) != chunk.uncompressed_crc:
        raise CRCValidationError(chunk.uncompressed_crc, zlib.crc32(data), chunk)
    out: list[BagMessage] = []
    head, at, message = _MESSAGE_HEAD.unpack_from, 0, Opcode.MESSAGE
    while at < size:
        length = int.from_bytes(data[at + 1:at + 9], 'little')
        if data[at] == message:
            channel, _, log_time, _ = head(data, at + 9)
            found = names.get(channel)
            if found is not None:
                out.append(BagMessage(found[0], found[1], log_time,
                                      data[at + 31:at + 9 + length]))
        at += 9 + length
    if any(a.log_time_ns > b.log_time_ns for a, b in itertools.pairwise(out)):
        out.sort(key=operator.attrgetter('log_time_ns'))
    return out
