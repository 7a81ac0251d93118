r"""``ros2msg`` schema text and RIHS01 type hashes, built from the installed interface files.

The schema text follows rosbag2's ``LocalMessageDefinitionSource``: the root ``.msg`` file
verbatim, then every message type it depends on (found with rosbag2's field-type regex,
visited in sorted order depth-first, each once), each appended as ``"\n" + "=" * 80 +
"\nMSG: pkg/Type\n" + text`` with the name spelled as in the referring file. Interface
files are looked up in ``<prefix>/share/<pkg>/msg/<Type>.{msg,json}`` for every prefix in
``AMENT_PREFIX_PATH``, then ``sys.prefix`` (the pip-installed ROS wheels put them there).
"""

from __future__ import annotations

from functools import cache
import json
import os
from pathlib import Path
import re
import sys

from ergorow_ros.errors import ParameterError

FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
"""rosbag2's ``MSG_FIELD_TYPE_REGEX``: the type of each field line in a .msg file."""

PRIMITIVE_TYPES = frozenset((
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string'))

DELIMITER = '=' * 80 + '\n'

_NAME = r'[a-zA-Z][a-zA-Z0-9_]*'
_TYPE_NAME = re.compile(rf'({_NAME})/(?:(msg)/)?({_NAME})')


@cache
def message_definition(msgtype: str) -> str:
    """Full ``ros2msg`` text of ``msgtype`` (``pkg/msg/Type`` or ``pkg/Type``), as rosbag2 has it.

    Raises
    ------
    ParameterError
        If the name is malformed or a ``.msg`` file of the type or a dependency is missing.

    Examples
    --------
    >>> text = message_definition('geometry_msgs/msg/Vector3')
    >>> text.splitlines()[-3:]
    ['float64 x', 'float64 y', 'float64 z']
    """
    seen: set[str] = set()

    def append_recursive(name: str, depth: int) -> str:
        if depth <= 0:
            raise ParameterError('msgtype', msgtype, 'has a recursive definition')
        text = _msg_text(name)
        result = text
        for dep in _dependencies(text, _split(name)[0]):
            if dep not in seen:
                seen.add(dep)
                section = append_recursive(dep, depth - 1)
                result += '\n' + DELIMITER + 'MSG: ' + dep + '\n' + section
        return result

    return append_recursive(msgtype, 50)


@cache
def type_hash(msgtype: str) -> str:
    """RIHS01 hash of ``msgtype`` from ``share/<pkg>/msg/<Type>.json`` (``type_hashes[0]``).

    Raises
    ------
    ParameterError
        If the name is malformed, the JSON file is missing, or it describes another type.
    """
    pkg, typ = _split(msgtype)
    path = _find(msgtype, pkg, f'{typ}.json')
    entry = json.loads(path.read_text(encoding='utf-8'))['type_hashes'][0]
    if entry['type_name'] != f'{pkg}/msg/{typ}':
        raise ParameterError('msgtype', msgtype, f'is not the type described in {path}')
    return entry['hash_string']


def normalize(msgtype: str) -> str:
    """``pkg/msg/Type`` form of ``pkg/Type`` or ``pkg/msg/Type``."""
    pkg, typ = _split(msgtype)
    return f'{pkg}/msg/{typ}'


def share_prefixes() -> list[Path]:
    """Install prefixes searched for interface files, in lookup order."""
    entries = os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)
    prefixes = [Path(p) for p in entries if p] + [Path(sys.prefix)]
    return list(dict.fromkeys(prefixes))


def _split(msgtype: str) -> tuple[str, str]:
    match = _TYPE_NAME.fullmatch(msgtype) if isinstance(msgtype, str) else None
    if match is None:
        raise ParameterError('msgtype', msgtype, "must look like 'pkg/msg/Type' or 'pkg/Type'")
    return match.group(1), match.group(3)


def _find(msgtype: str, pkg: str, filename: str) -> Path:
    prefixes = share_prefixes()
    for prefix in prefixes:
        path = prefix / 'share' / pkg / 'msg' / filename
        if path.is_file():
            return path
    searched = ', '.join(str(p / 'share' / pkg / 'msg' / filename) for p in prefixes)
    raise ParameterError('msgtype', msgtype, f'has no interface file (searched {searched})')


@cache
def _msg_text(msgtype: str) -> str:
    pkg, typ = _split(msgtype)
    with open(_find(msgtype, pkg, f'{typ}.msg'), encoding='utf-8', newline='') as f:
        return f.read()


def _dependencies(text: str, package: str) -> list[str]:
    deps = set()
    for match in FIELD_TYPE.finditer(text):
        name = match.group(1)
        if name not in PRIMITIVE_TYPES:
            deps.add(name if '/' in name else f'{package}/{name}')
    return sorted(deps)
