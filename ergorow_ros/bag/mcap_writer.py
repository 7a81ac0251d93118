"""A chunked MCAP writer with a fast message path, laid out as ``mcap.writer.Writer`` lays out.

``mcap.writer.Writer`` (mcap 1.6.0) builds every message record through a dataclass and
six buffered writes, about 5 µs a message, which made it the largest cost of
``ergorow process``. :class:`ChunkWriter` keeps that writer's layout with its default
options (chunked, every index, schemas and channels repeated in the summary, statistics,
summary offsets, chunk CRCs, no data-section CRC) and the same record order: schemas and
channels go into the open chunk, metadata records between chunks, each chunk is followed by
its message indexes, and ``finish`` writes the summary, the footer and the closing magic.
Every record but the message is written with ``mcap.records``; a message record is one
``struct`` pack appended to the open chunk. Given the same calls, the file is byte for byte
the one ``mcap.writer.Writer`` writes (``test/test_bag_writer.py``).
"""

from __future__ import annotations

from collections import defaultdict
import struct
from typing import BinaryIO
import zlib

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.writer import MCAP0_MAGIC, CompressionType
import numpy as np
import zstandard

try:
    import lz4.frame as lz4_frame
except ImportError:  # optional, as in mcap: refused only when asked for
    lz4_frame = None

from ergorow_ros.errors import ParameterError

_MESSAGE = struct.Struct('<BQHIQQ')
"""Opcode, record length, channel id, sequence, log time, publish time."""
_INDEX_HEAD = struct.Struct('<BQHI')
"""Opcode, record length, channel id, byte length of the (log time, offset) pairs."""
_MESSAGE_FIXED = 22
"""Bytes of a Message record's content before its data."""
_COMPRESSIONS = {CompressionType.NONE: '', CompressionType.ZSTD: 'zstd',
                 CompressionType.LZ4: 'lz4'}


class ChunkWriter:
    """Write one MCAP file to ``stream`` (module notes); the caller closes the stream.

    Parameters
    ----------
    stream : a binary stream opened for writing.
    chunk_size : bytes of records after which the open chunk is closed (before compression).
    compression : chunk compression.
    """

    def __init__(self, stream: BinaryIO, chunk_size: int,
                 compression: CompressionType = CompressionType.ZSTD) -> None:
        if compression == CompressionType.LZ4 and lz4_frame is None:
            raise ParameterError('compression', 'lz4', 'needs the lz4 package')
        self._stream = stream
        self._chunk_size = chunk_size
        self._compression = compression
        self._chunk = bytearray()
        self._index: defaultdict[int, list[tuple[int, int]]] = defaultdict(list)
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._counts: defaultdict[int, int] = defaultdict(int)
        self._statistics = Statistics(
            attachment_count=0, channel_count=0, channel_message_counts={}, chunk_count=0,
            message_count=0, metadata_count=0, message_start_time=0, message_end_time=0,
            schema_count=0)

    @property
    def pending_bytes(self) -> int:
        """Bytes in the open chunk, not yet in the stream."""
        return len(self._chunk)

    def start(self, profile: str, library: str) -> None:
        """Write the magic and the Header record."""
        self._stream.write(MCAP0_MAGIC)
        self._write_record(Header(profile, library))

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        """Add a schema (into the open chunk); its id, from 1."""
        schema = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=data)
        self._schemas[schema.id] = schema
        self._statistics.schema_count += 1
        self._chunk += _record(schema)
        self._maybe_finish_chunk()
        return schema.id

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: dict[str, str]) -> int:
        """Add a channel (into the open chunk); its id, from 1."""
        channel = Channel(id=len(self._channels) + 1, topic=topic,
                          message_encoding=message_encoding, schema_id=schema_id,
                          metadata=metadata)
        self._channels[channel.id] = channel
        self._statistics.channel_count += 1
        self._chunk += _record(channel)
        self._maybe_finish_chunk()
        return channel.id

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int,
                    sequence: int = 0) -> None:
        """Append one message to the open chunk; times are int ns."""
        chunk = self._chunk
        self._index[channel_id].append((log_time, len(chunk)))
        chunk += _MESSAGE.pack(Opcode.MESSAGE, _MESSAGE_FIXED + len(data), channel_id,
                               sequence, log_time, publish_time)
        chunk += data
        if len(chunk) > self._chunk_size:
            self._finish_chunk()

    def _maybe_finish_chunk(self) -> None:
        if len(self._chunk) > self._chunk_size:
            self._finish_chunk()

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Write a Metadata record between chunks (the open chunk stays open)."""
        offset = self._stream.tell()
        raw = _record(Metadata(name=name, metadata=data))
        self._stream.write(raw)
        self._statistics.metadata_count += 1
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=len(raw), name=name))

    def flush(self) -> None:
        """Close the open chunk (if it holds a message) and flush the stream."""
        self._finish_chunk()
        self._stream.flush()

    def finish(self) -> None:
        """Close the open chunk; write the data end, the summary, the footer and the magic."""
        self._finish_chunk()
        self._write_record(DataEnd(0))
        start = self._stream.tell()
        summary = RecordBuilder()
        offsets = []
        groups = ((Opcode.SCHEMA, self._schemas.values()),
                  (Opcode.CHANNEL, self._channels.values()),
                  (Opcode.STATISTICS, [self._statistics]),
                  (Opcode.CHUNK_INDEX, self._chunk_indexes),
                  (Opcode.ATTACHMENT_INDEX, []),
                  (Opcode.METADATA_INDEX, self._metadata_indexes))
        self._statistics.channel_message_counts = dict(self._counts)
        for opcode, records in groups:
            group_start = summary.count
            for record in records:
                record.write(summary)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=start + group_start,
                                         group_length=summary.count - group_start))
        offset_start = start + summary.count
        for offset in offsets:
            offset.write(summary)
        data = summary.end()
        crc = zlib.crc32(struct.pack('<BQQQ', Opcode.FOOTER, 20, start, offset_start),
                         zlib.crc32(data))
        self._stream.write(data)
        self._write_record(Footer(summary_start=start, summary_offset_start=offset_start,
                                  summary_crc=crc))
        self._stream.write(MCAP0_MAGIC)

    def _write_record(self, record: object) -> None:
        self._stream.write(_record(record))

    def _finish_chunk(self) -> None:
        """Write the open chunk and its message indexes, if it holds a message."""
        index = self._index
        if not index:
            return
        raw = bytes(self._chunk)
        times = [t for records in index.values() for t, _ in records]
        first, last = min(times), max(times)
        stats = self._statistics
        stats.message_start_time = first if not stats.message_count else min(
            first, stats.message_start_time)
        stats.message_end_time = max(last, stats.message_end_time)
        stats.message_count += len(times)
        stats.chunk_count += 1
        for channel, records in index.items():
            self._counts[channel] += len(records)
        if self._compression == CompressionType.ZSTD:
            packed = zstandard.compress(raw)
        elif self._compression == CompressionType.LZ4:
            packed = lz4_frame.compress(raw)
        else:
            packed = raw
        chunk = Chunk(message_start_time=first, message_end_time=last,
                      uncompressed_size=len(raw), uncompressed_crc=zlib.crc32(raw),
                      compression=_COMPRESSIONS[self._compression], data=packed)
        chunk_start = self._stream.tell()
        chunk_raw = _record(chunk)
        self._stream.write(chunk_raw)
        indexes_start = chunk_start + len(chunk_raw)
        offsets, parts, at = {}, [], indexes_start
        for channel, records in index.items():
            offsets[channel] = at
            parts.append(_message_index(channel, records))
            at += len(parts[-1])
        indexes = b''.join(parts)
        self._stream.write(indexes)
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=first, message_end_time=last, chunk_start_offset=chunk_start,
            chunk_length=len(chunk_raw), message_index_offsets=offsets,
            message_index_length=len(indexes), compression=chunk.compression,
            compressed_size=len(packed), uncompressed_size=len(raw)))
        self._chunk = bytearray()
        self._index = defaultdict(list)


def _message_index(channel: int, records: list[tuple[int, int]]) -> bytes:
    """A MessageIndex record: channel id, then the (log time, offset) pairs as uint64."""
    pairs = np.asarray(records, dtype='<u8').tobytes()
    return _INDEX_HEAD.pack(Opcode.MESSAGE_INDEX, 2 + 4 + len(pairs), channel,
                            len(pairs)) + pairs


def _record(record: object) -> bytes:
    """The bytes of one ``mcap.records`` record."""
    builder = RecordBuilder()
    record.write(builder)
    return builder.end()
