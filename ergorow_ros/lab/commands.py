"""The ``import-c3d``, ``export-opensim`` and ``export-csv`` subcommands of ``ergorow``.

Each ``run_<command>(argv)`` parses its arguments (``argv`` without the program and command
names) and returns the exit status; ``ergorow_ros.cli`` dispatches to them. The exports take
the pipeline options of ``ergorow process`` (same defaults), so they process a bag exactly
as it does.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from ergorow_ros.model.params import SegmentParams


def _add_subject_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group('segment table')
    g.add_argument('--segments', metavar='YAML', default=None,
                   help='segment table file (layout of config/paper_segments.yaml); '
                        'overrides --preset (default: none)')
    g.add_argument('--preset', choices=('paper', 'de_leva'), default='paper',
                   help="'paper': Tables 1-2 (scaled when --mass-kg/--height-m are given), "
                        "'de_leva': de Leva 1996 (needs both); default paper, as "
                        'ergorow process uses')
    g.add_argument('--mass-kg', type=float, default=None,
                   help='body mass in kg (default: the table unscaled)')
    g.add_argument('--height-m', type=float, default=None,
                   help='stature in m (default: the table unscaled)')
    g.add_argument('--sex', choices=('male', 'female'), default='male',
                   help='de Leva table (default male)')


def _params(args: argparse.Namespace) -> SegmentParams:
    from ergorow_ros.model.params import load_params
    from ergorow_ros.model.scaling import subject_params

    if args.segments:
        return load_params(args.segments)
    return subject_params(args.preset, args.mass_kg, args.height_m, args.sex)


BAG_HELP = ('input bag (a recording, an import-c3d or synth bag) or an output bag of '
            'ergorow process; its input topics are processed in memory with the options '
            'below, and recorded outputs, if any, are checked against them')


def import_c3d_parser() -> argparse.ArgumentParser:
    """The options of ``ergorow import-c3d``."""
    from ergorow_ros.offline.commands import HelpFormatter

    p = argparse.ArgumentParser(prog='ergorow import-c3d', formatter_class=HelpFormatter,
                                description='A C3D file (markers, analog forces) to an input '
                                'bag that ergorow process takes (docs/lab.md).')
    p.add_argument('c3d', help='the C3D file')
    p.add_argument('-o', '--output', required=True, help='bag directory to create')
    p.add_argument('--mapping', metavar='YAML', default=None,
                   help='markers of each segment, force channels, units and axes '
                        '(default: config/c3d_mapping.yaml; format in docs/lab.md)')
    p.add_argument('--start-time', type=float, default=1.0,
                   help="stamp of the C3D's first frame in s since the Unix epoch (a C3D has "
                        'no wall-clock time; default 1.0, since a zero stamp means unset)')
    p.add_argument('--namespace', default='', help="topic namespace, e.g. '/erg1' "
                   '(default: none)')
    _add_subject_options(p)
    return p


def run_import_c3d(argv: Sequence[str]) -> int:
    """``ergorow import-c3d``: turn a C3D file into an input bag."""
    from ergorow_ros.lab.c3d_import import import_c3d
    from ergorow_ros.lab.c3d_mapping import default_mapping_path, load_mapping

    args = import_c3d_parser().parse_args(argv)
    mapping = load_mapping(args.mapping or default_mapping_path())
    summary = import_c3d(args.c3d, args.output, mapping, _params(args),
                         start_ns=round(args.start_time * 1e9), namespace=args.namespace)
    print('\n'.join(summary.lines()))
    print(f'next: ergorow process {summary.bag} -o OUTDIR')
    return 0


def _export_parser(name: str, description: str, output: str) -> argparse.ArgumentParser:
    from ergorow_ros.offline.commands import HelpFormatter, add_pipeline_options

    p = argparse.ArgumentParser(prog=f'ergorow {name}', description=description,
                                formatter_class=HelpFormatter)
    p.add_argument('bag', help=BAG_HELP)
    p.add_argument('-o', '--output', required=True, help=output)
    _add_subject_options(p)
    add_pipeline_options(p)
    return p


def _results(args: argparse.Namespace):
    from ergorow_ros.lab.bag_results import bag_results
    from ergorow_ros.offline.commands import pipeline_config

    params = _params(args)
    found = bag_results(args.bag, pipeline_config(args), params)
    print('\n'.join(found.lines()))
    return found.results, params


def export_opensim_parser() -> argparse.ArgumentParser:
    """The options of ``ergorow export-opensim``."""
    p = _export_parser('export-opensim', 'An OpenSim model of the rower, its coordinates, '
                       'the external loads and an inverse-dynamics setup (docs/lab.md).',
                       'directory to write the files to')
    g = p.add_argument_group('opensim')
    g.add_argument('--run', type=int, default=None,
                   help='which gap-free run to export, an index (dimensionless), 0 = the '
                        'first (default: the longest)')
    g.add_argument('--upsample', type=int, default=10,
                   help='rate factor of coordinates.mot, dimensionless: the quintic through '
                        'q, qd, qdd '
                        'between samples, so that OpenSim recovers our qd, qdd (default 10; '
                        '1 = the filtered q at the kinematic stamps only)')
    g.add_argument('--lowpass-hz', type=float, default=-1.0,
                   help="cut-off in Hz of OpenSim's own low-pass of the coordinates in the "
                        'setup (default -1: none, the coordinates are filtered already)')
    return p


def run_export_opensim(argv: Sequence[str]) -> int:
    """``ergorow export-opensim``: model, coordinates, loads and setup for a bag."""
    from ergorow_ros.lab.opensim_export import export_opensim

    args = export_opensim_parser().parse_args(argv)
    results, params = _results(args)
    ex = export_opensim(results, params, args.output, run=args.run, upsample=args.upsample,
                        lowpass_hz=args.lowpass_hz)
    print(f'exported {len(ex.rows)} samples, time 0 = stamp {ex.t0_ns} ns, to '
          f'{ex.directory}:')
    for path in ex.files.values():
        print(f'  {path.name}')
    if len(ex.runs) > 1:
        spans = ', '.join(f'{k}: {a:.2f}-{b:.2f} s' for k, (a, b) in enumerate(ex.runs))
        print(f'  the results have {len(ex.runs)} gap-free runs ({spans}); --run K '
              'exports another')
    print(f'run OpenSim in {ex.directory}: python -c "import opensim; '
          "opensim.InverseDynamicsTool('setup_inverse_dynamics.xml').run()\"")
    return 0


def export_csv_parser() -> argparse.ArgumentParser:
    """The options of ``ergorow export-csv``."""
    return _export_parser('export-csv', 'Per-sample results of a bag (q, qd, qdd, forces, '
                          'T1..T8, Newton-Euler moments) as CSV (docs/lab.md).',
                          'CSV file to write')


def run_export_csv(argv: Sequence[str]) -> int:
    """``ergorow export-csv``: per-sample results of a bag as CSV."""
    from ergorow_ros.lab.csv_export import write_csv

    args = export_csv_parser().parse_args(argv)
    results, _ = _results(args)
    path = write_csv(results, args.output)
    print(f'wrote {path} ({len(results)} rows)')
    return 0
