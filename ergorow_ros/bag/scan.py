"""Find a bag's MCAP files and check each one, salvaging what a damaged file still holds.

An intact file has a summary with a Statistics record (what rosbag2's reader needs). Any
other file is walked record by record from the magic on: the walk stops at the first record
that runs past the end of the file or has an invalid opcode; each complete record before
that is parsed with ``mcap``'s ``StreamReader`` and each chunk is unpacked with its CRC
checked. A record or chunk that fails is skipped and reported, the records around it kept.
Records after an invalid opcode are lost (the walk cannot find the next record boundary).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
import os
from pathlib import Path
import re
import struct

from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, Footer, Header, McapRecord, Message, Metadata, Schema
from mcap.stream_reader import MAGIC_SIZE, StreamReader, breakup_chunk
from mcap.writer import MCAP0_MAGIC
import yaml

from ergorow_ros.bag.metadata import METADATA_FILE, BagMetadata, FileInfo, TopicInfo, read_metadata
from ergorow_ros.bag.qos_profiles import QosProfile, parse_qos_profiles
from ergorow_ros.errors import BagError, ParameterError

_INDEX = re.compile(r'_(\d+)$')
_KNOWN_OPCODES = frozenset(int(op) for op in Opcode)
DECODE_ERRORS = (McapError, struct.error, ValueError, EOFError, UnicodeDecodeError)


@dataclass
class FileScan:
    """What one MCAP file holds: records besides messages, per-channel counts, damage."""

    path: Path
    profile: str = ''
    library: str = ''
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    metadata: list[Metadata] = field(default_factory=list)
    counts: dict[int, int] = field(default_factory=dict)
    times: dict[int, tuple[int, int]] = field(default_factory=dict)
    """Per channel, the first and last log time in ns of the salvaged messages (damaged
    files only; an intact file's are in its message indexes, :mod:`ergorow_ros.bag.info`)."""
    info: FileInfo = field(default_factory=lambda: FileInfo(''))
    compression: str = ''
    problem: str | None = None
    """None for an intact file, else what is wrong (the file's messages were salvaged)."""

    @property
    def intact(self) -> bool:
        """True if the file has a summary with statistics."""
        return self.problem is None


def bag_files(path: str | os.PathLike, use_metadata: bool = True) -> list[Path]:
    """The .mcap files of a bag directory (metadata.yaml order, else by index), or ``[path]``.

    Raises
    ------
    BagError
        If the path does not exist, a directory holds no .mcap file, or its metadata.yaml
        is unreadable (with ``use_metadata``).
    """
    path = Path(path)
    if path.is_file():
        return [path]
    if not path.is_dir():
        raise BagError(path, 'does not exist')
    if use_metadata and (path / METADATA_FILE).is_file():
        files = [path / Path(f.path).name for f in read_metadata(path).files]
        if files:
            return files
    files = sorted(path.glob('*.mcap'), key=_index_key)
    if not files:
        raise BagError(path, 'is a directory without .mcap files, not a bag')
    return files


def scan_file(path: Path) -> FileScan:
    """Check ``path``: summary of an intact file, or a salvage pass over a damaged one.

    Raises
    ------
    BagError
        If the file does not start with the MCAP magic (a truncated magic is damage).
    """
    size = _check_magic(path)
    scan = FileScan(path, info=FileInfo(path.name))
    with open(path, 'rb') as f:
        try:
            reader = SeekingReader(f)
            summary = reader.get_summary()
            if summary is not None and summary.statistics is not None:
                header = reader.get_header()
                scan.profile, scan.library = header.profile, header.library
                scan.schemas, scan.channels = dict(summary.schemas), dict(summary.channels)
                scan.metadata = list(reader.iter_metadata())
                stats = summary.statistics
                scan.counts = {k: v for k, v in stats.channel_message_counts.items() if v}
                scan.info.message_count = stats.message_count
                if stats.message_count:
                    scan.info.starting_time_ns = stats.message_start_time
                    scan.info.duration_ns = stats.message_end_time - stats.message_start_time
                scan.compression = next(
                    (c.compression for c in summary.chunk_indexes), '')
                return scan
        except DECODE_ERRORS:
            pass
    for _ in salvage(scan, size):
        pass
    return scan


def salvage(scan: FileScan, size: int | None = None) -> Iterator[Message]:
    """Yield the intact messages of ``scan.path`` in file order, filling ``scan`` meanwhile.

    ``scan.problem`` ends as ``'<file>: <damage>; salvaged <n> messages'``.
    """
    size = _check_magic(scan.path) if size is None else size
    scan.schemas, scan.channels, scan.metadata, scan.counts, scan.times = {}, {}, [], {}, {}
    scan.info = FileInfo(scan.path.name)
    if size < MAGIC_SIZE:
        scan.problem = (f'{scan.path.name}: truncated inside the MCAP magic ({size} bytes); '
                        'salvaged 0 messages')
        return
    damage, orphans, footer, end = [], 0, False, MAGIC_SIZE
    with open(scan.path, 'rb') as f:
        spans, cut = _record_spans(f, size)
        for start, end in spans:
            f.seek(start)
            try:
                record = next(StreamReader(f, skip_magic=True, emit_chunks=True,
                                           record_size_limit=None).records)
                inner: list[McapRecord] = [record]
                if isinstance(record, Chunk):
                    scan.compression = record.compression
                    inner = breakup_chunk(record, validate_crc=True)
            except (*DECODE_ERRORS, StopIteration, MemoryError) as err:
                damage.append(f'unreadable record at bytes {start}..{end} ({err!r})')
                continue
            for item in inner:
                if not isinstance(item, Message):
                    _keep(scan, item)
                elif item.channel_id in scan.channels:
                    scan.counts[item.channel_id] = scan.counts.get(item.channel_id, 0) + 1
                    first, last = scan.times.get(item.channel_id, (item.log_time,) * 2)
                    scan.times[item.channel_id] = (min(first, item.log_time),
                                                   max(last, item.log_time))
                    scan.info.add(item.log_time)
                    yield item
                else:
                    orphans += 1
            footer = footer or isinstance(record, Footer)
    damage.extend([cut] if cut else [])
    if orphans:
        damage.append(f'{orphans} messages on undeclared channels dropped')
    if not damage:
        damage.append('footer without summary statistics' if footer else
                      f'unfinished: no summary or footer after byte {end}')
    scan.problem = (f'{scan.path.name}: {"; ".join(damage)}; '
                    f'salvaged {scan.info.message_count} messages')


def bag_metadata(scans: list[FileScan]) -> BagMetadata:
    """BagMetadata rebuilt from the files themselves (channels, schemas, message counts).

    ``custom_data`` comes from the last ``rosbag2`` metadata record found, if any.
    """
    topics: dict[str, TopicInfo] = {}
    custom = None
    for scan in scans:
        for channel_id, channel in scan.channels.items():
            schema = scan.schemas.get(channel.schema_id)
            info = topics.get(channel.topic)
            if info is None:
                info = topics[channel.topic] = TopicInfo(
                    channel.topic, schema.name if schema else '',
                    _qos(channel.metadata.get('offered_qos_profiles')),
                    channel.metadata.get('topic_type_hash', ''),
                    serialization_format=channel.message_encoding)
            info.message_count += scan.counts.get(channel_id, 0)
        for record in scan.metadata:
            if record.name == 'rosbag2' and 'serialized_metadata' in record.metadata:
                custom = _custom_data(record.metadata['serialized_metadata']) or custom
    return BagMetadata(files=[scan.info for scan in scans], topics=list(topics.values()),
                       custom_data=custom)


def _qos(text: str | None) -> tuple[QosProfile, ...]:
    try:
        return parse_qos_profiles(text)
    except ParameterError:  # a foreign writer's profile we cannot parse: offer none
        return ()


def _custom_data(text: str) -> dict[str, str] | None:
    try:
        node = yaml.safe_load(text)
    except yaml.YAMLError:
        return None
    return node.get('custom_data') if isinstance(node, dict) else None


def _keep(scan: FileScan, record: McapRecord) -> None:
    if isinstance(record, Header):
        scan.profile, scan.library = record.profile, record.library
    elif isinstance(record, Schema):
        scan.schemas[record.id] = record
    elif isinstance(record, Channel):
        scan.channels[record.id] = record
    elif isinstance(record, Metadata):
        scan.metadata.append(record)


def _record_spans(f, size: int) -> tuple[list[tuple[int, int]], str | None]:
    """(start, end) byte spans of the complete top-level records, and what cut the file."""
    spans, pos = [], MAGIC_SIZE
    while pos + 9 <= size:
        f.seek(pos)
        opcode, length = struct.unpack('<BQ', f.read(9))
        if opcode not in _KNOWN_OPCODES and opcode < 0x80:
            return spans, f'invalid record opcode 0x{opcode:02x} at byte {pos}'
        if pos + 9 + length > size:
            name = Opcode(opcode).name if opcode in _KNOWN_OPCODES else f'0x{opcode:02x}'
            return spans, (f'truncated at byte {size} inside a {name} record starting at '
                           f'byte {pos} ({9 + length} bytes long)')
        if opcode < 0x80:
            spans.append((pos, pos + 9 + length))
        pos += 9 + length
        if opcode == Opcode.FOOTER:
            return spans, None
    if pos < size:
        return spans, f'truncated at byte {size} inside a record header at byte {pos}'
    return spans, None


def _check_magic(path: Path) -> int:
    try:
        with open(path, 'rb') as f:
            head = f.read(MAGIC_SIZE)
            size = os.fstat(f.fileno()).st_size
    except OSError as err:
        raise BagError(path, f'cannot be read ({err.strerror})') from None
    if head != MCAP0_MAGIC[:len(head)]:
        raise BagError(path, f'is not an MCAP file (starts with {head!r}, not the MCAP magic)')
    return size


def _index_key(path: Path) -> tuple[int, str]:
    match = _INDEX.search(path.stem)
    return (int(match.group(1)) if match else 2**63, path.name)
