"""Every ``ergorow`` subcommand's ``--help``: numeric options state their default and unit.

The parsers are caught where ``--help`` prints them (the real code path of each command),
so a command added to ``ergorow_ros.cli.COMMANDS`` is checked without being listed here.
"""

import argparse
import os
from pathlib import Path
import re
import subprocess
import sys

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'OFF')

import pytest

from ergorow_ros import cli

BIN = Path(sys.executable).parent
UNITS = re.compile(r'(?<![\w/])(s|Hz|m|kg|N|N m|deg|rad|bytes|%|dpi|spm|messages|strokes|'
                   r'subscribers|colours|periods|dimensionless)(?![\w])')
"""Units (and counts) an option's help may state; 'dimensionless' for factors and orders."""


def printed_parser(monkeypatch, capsys, command):
    """The parser ``ergorow COMMAND --help`` prints, and the text it printed."""
    seen = []
    original = argparse.ArgumentParser.print_help

    def print_help(self, file=None):
        seen.append(self)
        original(self, file)

    monkeypatch.setattr(argparse.ArgumentParser, 'print_help', print_help)
    with pytest.raises(SystemExit) as stop:
        cli.main([command, '--help'])
    assert stop.value.code == 0
    return seen[-1], capsys.readouterr().out


def numeric(action):
    if isinstance(action, argparse._HelpAction | argparse._StoreTrueAction):
        return False
    values = (action.default, action.const)
    return action.type in (int, float) or any(
        isinstance(v, int | float) and not isinstance(v, bool) for v in values)


@pytest.mark.parametrize('command', sorted(cli.COMMANDS))
def test_numeric_options_state_default_and_unit(monkeypatch, capsys, command):
    parser, text = printed_parser(monkeypatch, capsys, command)
    assert text.startswith('usage: ergorow ' + command)
    formatter = parser._get_formatter()
    for action in parser._actions:
        if not numeric(action):
            continue
        name = '/'.join(action.option_strings) or action.dest
        help_text = formatter._expand_help(action)
        assert '(default' in help_text or 'default:' in help_text, \
            f'ergorow {command} {name}: no default in {help_text!r}'
        assert UNITS.search(help_text), f'ergorow {command} {name}: no unit in {help_text!r}'
        assert help_text.split('(default')[0].strip(), name
    flat = ' '.join(text.split())
    for action in parser._actions:
        if action.help and action.option_strings:
            assert ' '.join(formatter._expand_help(action).split()) in flat


def test_node_parameters_state_units(monkeypatch, capsys):
    from ergorow_ros.ros.parameters import SPECS

    _, text = printed_parser(monkeypatch, capsys, 'node')
    for spec in SPECS:
        line = next(x for x in text.splitlines() if x.strip().startswith(spec.name + ' ='))
        assert f'= {spec.default!r}:' in line
        if isinstance(spec.default, int | float) and not isinstance(spec.default, bool):
            ok = UNITS.search(line.split(':', 1)[1]) or 'port' in line
            assert ok, f'{spec.name}: no unit in {line!r}'


def test_top_level_help_lists_every_command():
    out = subprocess.run([str(BIN / 'ergorow'), '--help'], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0
    for command in cli.COMMANDS:
        assert command in out.stdout
