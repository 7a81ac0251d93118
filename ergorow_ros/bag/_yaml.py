"""Block-style YAML emitter laid out like yaml-cpp's ``YAML::Dump``, as rosbag2 writes it."""

from __future__ import annotations

import json
import re

import yaml

_PLAIN = re.compile(r'[A-Za-z0-9_/][A-Za-z0-9_./\-]*')


def scalar(value: object) -> str:
    """Render one scalar: ``~`` for None, ``true``/``false``, plain or double-quoted strings."""
    if value is None:
        return '~'
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, int):
        return str(value)
    text = str(value)
    if _PLAIN.fullmatch(text) and yaml.safe_load(text) == text:
        return text
    return json.dumps(text)


def dump(node: object, indent: int = 0) -> str:
    """Return ``node`` (nested dicts, lists and scalars) as block YAML without a final newline.

    Sequences inside a mapping are indented by two spaces (yaml-cpp's layout), the first key
    of a mapping inside a sequence shares the ``- `` line, empty containers are ``[]``/``{}``.
    """
    return '\n'.join(_lines(node, indent))


def _lines(node: object, indent: int) -> list[str]:
    pad = ' ' * indent
    if isinstance(node, dict):
        lines = []
        for key, value in node.items():
            if isinstance(value, (dict, list)) and value:
                lines.append(f'{pad}{key}:')
                lines.extend(_lines(value, indent + 2))
            else:
                lines.append(f'{pad}{key}: {_inline(value)}')
        return lines
    if isinstance(node, list):
        lines = []
        for item in node:
            if isinstance(item, (dict, list)) and item:
                inner = _lines(item, indent + 2)
                lines.append(f'{pad}- {inner[0][indent + 2:]}')
                lines.extend(inner[1:])
            else:
                lines.append(f'{pad}- {_inline(item)}')
        return lines
    return [pad + scalar(node)]


def _inline(value: object) -> str:
    if isinstance(value, dict):
        return '{}'
    if isinstance(value, list):
        return '[]'
    return scalar(value)
