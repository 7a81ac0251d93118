"""rosbag2 ``BagMetadata`` (metadata.yaml version 9) and its YAML form.

The same document, without the ``rosbag2_bagfile_information`` root, is the
``serialized_metadata`` entry of the ``rosbag2`` metadata record inside each MCAP file.
Field order and layout follow rosbag2's ``rosbag2_storage/yaml.hpp`` (Jazzy).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import os
from pathlib import Path

import yaml

from ergorow_ros.bag import _yaml
from ergorow_ros.bag.qos_profiles import QosProfile, parse_qos_profiles, to_dicts
from ergorow_ros.errors import BagError

VERSION = 9
ROS_DISTRO = 'jazzy'
STORAGE_IDENTIFIER = 'mcap'
METADATA_FILE = 'metadata.yaml'
ROOT_KEY = 'rosbag2_bagfile_information'
NO_MESSAGE_TIME_NS = 2**63 - 1
"""rosbag2's starting time of a bag or file without messages (``nanoseconds::max()``)."""


@dataclass
class TopicInfo:
    """One topic of a bag: name, type, offered QoS, RIHS01 hash and message count."""

    name: str
    msgtype: str
    qos: tuple[QosProfile, ...] = ()
    type_hash: str = ''
    message_count: int = 0
    serialization_format: str = 'cdr'

    def to_dict(self) -> dict[str, object]:
        """The ``topics_with_message_count`` entry."""
        return {
            'topic_metadata': {
                'name': self.name,
                'type': self.msgtype,
                'serialization_format': self.serialization_format,
                'offered_qos_profiles': to_dicts(self.qos),
                'type_description_hash': self.type_hash,
            },
            'message_count': self.message_count,
        }


@dataclass
class FileInfo:
    """One storage file: path relative to the bag directory, time span and message count."""

    path: str
    starting_time_ns: int = NO_MESSAGE_TIME_NS
    duration_ns: int = 0
    message_count: int = 0

    def add(self, log_time_ns: int) -> None:
        """Count one message at ``log_time_ns`` (any order)."""
        if self.message_count == 0:
            self.starting_time_ns, self.duration_ns = log_time_ns, 0
        else:
            end_ns = max(self.starting_time_ns + self.duration_ns, log_time_ns)
            self.starting_time_ns = min(self.starting_time_ns, log_time_ns)
            self.duration_ns = end_ns - self.starting_time_ns
        self.message_count += 1

    def add_span(self, first_ns: int, last_ns: int, count: int) -> None:
        """Count ``count`` messages logged between ``first_ns`` and ``last_ns`` (any order)."""
        if count:
            self.add(first_ns)
            self.add(last_ns)
            self.message_count += count - 2

    def to_dict(self) -> dict[str, object]:
        """The ``files`` entry."""
        return {
            'path': self.path,
            'starting_time': {'nanoseconds_since_epoch': self.starting_time_ns},
            'duration': {'nanoseconds': self.duration_ns},
            'message_count': self.message_count,
        }


@dataclass
class BagMetadata:
    """Contents of metadata.yaml; bag-wide times and counts are derived from ``files``."""

    files: list[FileInfo] = field(default_factory=list)
    topics: list[TopicInfo] = field(default_factory=list)
    custom_data: dict[str, str] | None = None
    ros_distro: str = ROS_DISTRO

    @property
    def message_count(self) -> int:
        """Messages in all files."""
        return sum(f.message_count for f in self.files)

    @property
    def starting_time_ns(self) -> int:
        """Earliest log time, or ``NO_MESSAGE_TIME_NS`` for a bag without messages."""
        return min((f.starting_time_ns for f in self.files if f.message_count),
                   default=NO_MESSAGE_TIME_NS)

    @property
    def duration_ns(self) -> int:
        """Latest minus earliest log time (0 without messages)."""
        used = [f for f in self.files if f.message_count]
        if not used:
            return 0
        return max(f.starting_time_ns + f.duration_ns for f in used) - self.starting_time_ns

    def to_dict(self) -> dict[str, object]:
        """The ``BagMetadata`` map in rosbag2's key order (no root key)."""
        return {
            'version': VERSION,
            'storage_identifier': STORAGE_IDENTIFIER,
            'duration': {'nanoseconds': self.duration_ns},
            'starting_time': {'nanoseconds_since_epoch': self.starting_time_ns},
            'message_count': self.message_count,
            'topics_with_message_count': [t.to_dict() for t in self.topics],
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [f.path for f in self.files],
            'files': [f.to_dict() for f in self.files],
            'custom_data': self.custom_data or None,
            'ros_distro': self.ros_distro,
        }

    def to_yaml(self) -> str:
        """``serialized_metadata`` text of the ``rosbag2`` MCAP metadata record."""
        return _yaml.dump(self.to_dict())

    def to_file_yaml(self) -> str:
        """Text of metadata.yaml (with the root key and a final newline)."""
        return _yaml.dump({ROOT_KEY: self.to_dict()}) + '\n'

    @classmethod
    def from_dict(cls, node: dict) -> BagMetadata:
        """Parse a version 5..9 ``BagMetadata`` map (v<=8 QoS strings included)."""
        files = [FileInfo(f['path'], f['starting_time']['nanoseconds_since_epoch'],
                          f['duration']['nanoseconds'], f['message_count'])
                 for f in node.get('files') or []]
        if not files:
            files = [FileInfo(Path(p).name) for p in node.get('relative_file_paths') or []]
        topics = []
        for entry in node.get('topics_with_message_count') or []:
            meta = entry['topic_metadata']
            topics.append(TopicInfo(
                name=meta['name'], msgtype=meta['type'],
                qos=parse_qos_profiles(meta.get('offered_qos_profiles')),
                type_hash=meta.get('type_description_hash', ''),
                message_count=entry['message_count'],
                serialization_format=meta['serialization_format']))
        return cls(files=files, topics=topics, custom_data=node.get('custom_data') or None,
                   ros_distro=node.get('ros_distro', ''))


def read_metadata(bag_dir: str | os.PathLike) -> BagMetadata:
    """Read ``<bag_dir>/metadata.yaml``.

    Raises
    ------
    BagError
        If the file is missing, not YAML, or lacks required keys.
    """
    path = Path(bag_dir) / METADATA_FILE
    try:
        node = yaml.safe_load(path.read_text(encoding='utf-8'))[ROOT_KEY]
        return BagMetadata.from_dict(node)
    except OSError as err:
        raise BagError(path, f'cannot be read ({err.strerror})') from None
    except yaml.YAMLError as err:
        raise BagError(path, f'is not valid YAML ({err})') from None
    except (KeyError, TypeError, ValueError) as err:
        raise BagError(path, f'is not rosbag2 metadata ({type(err).__name__}: {err})') from None


def write_metadata(bag_dir: str | os.PathLike, metadata: BagMetadata) -> Path:
    """Write ``<bag_dir>/metadata.yaml`` atomically (temporary file, then rename)."""
    path = Path(bag_dir) / METADATA_FILE
    tmp = path.with_name(METADATA_FILE + '.tmp')
    tmp.write_text(metadata.to_file_yaml(), encoding='utf-8')
    os.replace(tmp, path)
    return path
