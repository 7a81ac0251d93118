"""The ``ergorow`` command line: one dispatcher, each subcommand imported when it runs.

Exit codes (docs/cli.md): 0 done, 1 done with problems (listed on stderr), 2 unusable input,
arguments or output (one line on stderr), 130 interrupted (SIGINT, Ctrl-C), also while the
subcommand's modules are still being imported, without a traceback. A SIGINT that lands in
a C extension's initialisation can come out as that library's own error (numpy's
``ImportError: PyCapsule_Import could not import module "datetime"``), so the entry points
remember that a SIGINT came (:func:`_interrupt`) and exit with 130 whatever it became.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
import importlib
import signal
import sys
import threading
from types import FrameType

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

_SIGINT_SEEN = threading.Event()


def _interrupt(signum: int, frame: FrameType | None) -> None:
    """SIGINT before a command handles it: ``KeyboardInterrupt``, remembered.

    Python's default raises it too; remembered, since a C extension being imported may turn
    it into an error of its own.
    """
    _SIGINT_SEEN.set()
    raise KeyboardInterrupt


def _run(entry: Callable[[], int]) -> int:
    """``entry()`` with SIGINT remembered; 130 if it was interrupted, whatever it raised.

    The handler is installed from the main thread only (elsewhere Python refuses one) and
    the previous one is put back afterwards, for callers in the same process.
    """
    _SIGINT_SEEN.clear()
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, _interrupt) if main_thread else None
    try:
        return entry()
    except KeyboardInterrupt:  # while importing or running: no traceback
        return INTERRUPTED
    except Exception:
        if _SIGINT_SEEN.is_set():  # the interrupt, turned into a library's import error
            return INTERRUPTED
        raise
    finally:
        if main_thread:  # None: one installed from C, which Python cannot put back
            signal.signal(signal.SIGINT, signal.default_int_handler if previous is None
                          else previous)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``ergorow`` console script."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in COMMANDS:
        build_parser().parse_args(argv)  # help, or a usage error: exits
        return 2
    module, function, _ = COMMANDS[argv[0]]
    return _run(lambda: _command(argv[0], module, function, argv[1:]))


def _command(name: str, module: str, function: str, args: list[str]) -> int:
    """Import and run one subcommand; an input or output error: one line, status 2."""
    try:
        return int(getattr(importlib.import_module(module), function)(args) or 0)
    except ErgorowError as exc:
        print(f'ergorow {name}: error: {exc}', file=sys.stderr)
        return 2
    except OSError as exc:  # a path the command could not read or write
        where = f'{exc.filename}: ' if exc.filename else ''
        print(f'ergorow {name}: error: {where}{exc.strerror or exc}', file=sys.stderr)
        return 2


def node_main() -> int:
    """Entry point of the ``ergorow_node`` console script.

    It runs :func:`ergorow_ros.ros.node.main`, imported here so that SIGINT while rclpy
    loads exits quietly too (code 130).
    """
    def run() -> int:
        importlib.import_module('ergorow_ros.ros.node').main()
        return 0

    return _run(run)


if __name__ == '__main__':
    sys.exit(main())
