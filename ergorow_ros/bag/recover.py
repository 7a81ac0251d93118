"""Repair a bag cut by a hard kill: finish its damaged MCAP files, then write metadata.yaml.

After SIGKILL or a power cut, the file being written has no summary or footer, and the bag
directory has no metadata.yaml. :func:`recover_bag` rewrites each damaged ``<name>.mcap``
in place into a complete file (the same header, schemas, channels with their metadata and
every salvaged message in file order, plus a final ``rosbag2`` metadata record), keeping
the original next to it as ``<name>.mcap.damaged``, then writes metadata.yaml from what the
files hold. Running it on an intact bag changes nothing.
"""

from __future__ import annotations

from dataclasses import dataclass
import os
from pathlib import Path

from mcap.well_known import Profile
from mcap.writer import CompressionType, Writer

from ergorow_ros.bag.metadata import METADATA_FILE, BagMetadata, write_metadata
from ergorow_ros.bag.scan import FileScan, bag_files, bag_metadata, salvage, scan_file
from ergorow_ros.bag.writer import DEFAULT_CHUNK_SIZE, LIBRARY, METADATA_KEY, METADATA_RECORD
from ergorow_ros.errors import BagError

BACKUP_SUFFIX = '.damaged'
_COMPRESSION = {'': CompressionType.NONE, 'zstd': CompressionType.ZSTD,
                'lz4': CompressionType.LZ4}


@dataclass(frozen=True)
class FileRecovery:
    """One rewritten file: where it is, where the original went, what was salvaged."""

    path: Path
    backup: Path
    messages: int
    problem: str


@dataclass(frozen=True)
class RecoveryReport:
    """What :func:`recover_bag` did."""

    path: Path
    files: tuple[FileRecovery, ...]
    wrote_metadata: bool

    @property
    def nothing_to_do(self) -> bool:
        """True if the bag was intact and already had its metadata.yaml."""
        return not self.files and not self.wrote_metadata

    @property
    def messages_salvaged(self) -> int:
        """Messages kept in the rewritten files."""
        return sum(f.messages for f in self.files)

    def __str__(self) -> str:
        if self.nothing_to_do:
            return f'{self.path}: intact, nothing to do'
        lines = [f'{self.path}: rewrote {f.path.name} with {f.messages} messages '
                 f'(original kept as {f.backup.name}): {f.problem}' for f in self.files]
        if self.wrote_metadata:
            lines.append(f'{self.path}: wrote {METADATA_FILE}')
        return '\n'.join(lines)


def recover_bag(path: str | os.PathLike) -> RecoveryReport:
    """Make a hard-killed bag readable by rosbag2, rosbags and mcap's indexed reader.

    Parameters
    ----------
    path : bag directory (or a single .mcap file, which is repaired without metadata.yaml).

    Returns
    -------
    RecoveryReport
        Messages salvaged per rewritten file; ``nothing_to_do`` on an intact bag.

    Raises
    ------
    BagError
        If a file is not MCAP at all, or a ``.damaged`` backup from an earlier run would be
        overwritten. An unreadable metadata.yaml is replaced, not an error.
    """
    path = Path(path)
    try:
        files, metadata_ok = bag_files(path), True
    except BagError as err:
        if Path(err.path).name != METADATA_FILE:
            raise
        files, metadata_ok = bag_files(path, use_metadata=False), False
    missing = [f for f in files if not f.is_file()]
    if missing:
        raise BagError(missing[0], f'is listed in {METADATA_FILE} but missing')
    scans = [scan_file(f) for f in files]
    damaged = [s for s in scans if not s.intact]
    for scan in damaged:
        backup = scan.path.with_name(scan.path.name + BACKUP_SUFFIX)
        if backup.exists():
            raise BagError(backup, 'exists already; move it away before recovering again')
    needs_metadata = path.is_dir() and (
        bool(damaged) or not metadata_ok or not (path / METADATA_FILE).is_file())
    if not damaged and not needs_metadata:
        return RecoveryReport(path, (), False)
    metadata = bag_metadata(scans)
    done = []
    for scan in damaged:
        problem = scan.problem or ''
        backup = _rewrite(scan, metadata)
        done.append(FileRecovery(scan.path, backup, scan.info.message_count, problem))
    if needs_metadata:
        write_metadata(path, metadata)
    return RecoveryReport(path, tuple(done), needs_metadata)


def _rewrite(scan: FileScan, metadata: BagMetadata) -> Path:
    """Write a complete copy of the salvaged content, then swap it in; return the backup."""
    tmp = scan.path.with_name(scan.path.name + '.recovering')
    backup = scan.path.with_name(scan.path.name + BACKUP_SUFFIX)
    with open(tmp, 'wb') as stream:
        writer = Writer(stream, chunk_size=DEFAULT_CHUNK_SIZE,
                        compression=_COMPRESSION.get(scan.compression, CompressionType.ZSTD))
        writer.start(profile=scan.profile or Profile.ROS2, library=scan.library or LIBRARY)
        for record in scan.metadata:
            if record.name != METADATA_RECORD:
                writer.add_metadata(record.name, record.metadata)
        writer.add_metadata(METADATA_RECORD, {METADATA_KEY: metadata.to_yaml()})
        schema_ids = {old: writer.register_schema(s.name, s.encoding, s.data)
                      for old, s in sorted(scan.schemas.items())}
        channel_ids = {old: writer.register_channel(c.topic, c.message_encoding,
                                                    schema_ids.get(c.schema_id, 0), c.metadata)
                       for old, c in sorted(scan.channels.items())}
        for message in salvage(FileScan(scan.path)):
            writer.add_message(channel_ids[message.channel_id], message.log_time, message.data,
                               message.publish_time, message.sequence)
        writer.finish()
    os.replace(scan.path, backup)
    os.replace(tmp, scan.path)
    return backup
