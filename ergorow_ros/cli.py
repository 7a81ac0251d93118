"""The ``ergorow`` command line: one dispatcher, each subcommand imported when it runs.

Exit codes (docs/cli.md): 0 done, 1 done with problems (listed on stderr), 2 unusable input,
arguments or output (one line on stderr), 130 interrupted (SIGINT, Ctrl-C), also while the
subcommand's modules are still being imported, without a traceback.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import importlib
import sys

from ergorow_ros.errors import ErgorowError

COMMANDS: dict[str, tuple[str, str, str]] = {
    'process': ('ergorow_ros.offline.commands', 'run_process',
                'run the pipeline over a bag, write outputs and .rrd'),
    'synth': ('ergorow_ros.offline.commands', 'run_synth',
              "write a synthetic bag of the paper's scenarios"),
    'recover': ('ergorow_ros.offline.commands', 'run_recover',
                'salvage a bag cut by a hard kill'),
    'info': ('ergorow_ros.offline.commands', 'run_info',
             "describe a bag: duration, size, compression; topics, counts, rates, QoS"),
    'demo': ('ergorow_ros.offline.commands', 'run_demo',
             'process the bundled sample bag (what make demo runs)'),
    'replay': ('ergorow_ros.ros.replay', 'run_replay',
               "publish a bag's messages with the recorded timing"),
    'record': ('ergorow_ros.ros.record', 'run_record',
               'record topics (or a namespace) to a rosbag2 MCAP bag, without the node'),
    'node': ('ergorow_ros.ros.node', 'run_node', 'run the live node'),
    'crew': ('ergorow_ros.ros.crew_node', 'run_crew',
             'crew metrics of several ergometers: live node or over bags'),
    'report': ('ergorow_ros.report.report', 'run_report',
               "figures in the manner of the paper's Figures 4-13"),
    'import-c3d': ('ergorow_ros.lab.commands', 'run_import_c3d',
                   'a C3D file (markers, analog forces) to an input bag'),
    'export-opensim': ('ergorow_ros.lab.commands', 'run_export_opensim',
                       'an OpenSim model, coordinates, loads and ID setup'),
    'export-csv': ('ergorow_ros.lab.commands', 'run_export_csv',
                   'per-sample results of a bag as CSV'),
}
"""Subcommand -> (module, function, help): ``function(argv)`` parses the arguments after the
subcommand's name and returns the exit status."""


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``ergorow`` (the subcommands parse their own arguments)."""
    parser = argparse.ArgumentParser(
        prog='ergorow', description='Inverse dynamics of a rower on an instrumented '
        'ergometer: live node, bag replay, offline processing and Rerun review.',
        epilog='Each command has --help.')
    sub = parser.add_subparsers(dest='command', required=True)
    for name, (_, _, text) in COMMANDS.items():
        sub.add_parser(name, help=text, add_help=False)
    return parser


INTERRUPTED = 130
"""Exit code after SIGINT: 128 + the signal number, as a shell reports it."""


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``ergorow`` console script."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in COMMANDS:
        build_parser().parse_args(argv)  # help, or a usage error: exits
        return 2
    module, function, _ = COMMANDS[argv[0]]
    try:
        return int(getattr(importlib.import_module(module), function)(argv[1:]) or 0)
    except ErgorowError as exc:
        print(f'ergorow {argv[0]}: error: {exc}', file=sys.stderr)
        return 2
    except OSError as exc:  # a path the command could not read or write
        where = f'{exc.filename}: ' if exc.filename else ''
        print(f'ergorow {argv[0]}: error: {where}{exc.strerror or exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # while importing or running: no traceback
        return INTERRUPTED


def node_main() -> int:
    """Entry point of the ``ergorow_node`` console script.

    It runs :func:`ergorow_ros.ros.node.main`, imported here so that SIGINT while rclpy
    loads exits quietly too (code 130).
    """
    try:
        importlib.import_module('ergorow_ros.ros.node').main()
    except KeyboardInterrupt:
        return INTERRUPTED
    return 0


if __name__ == '__main__':
    sys.exit(main())
