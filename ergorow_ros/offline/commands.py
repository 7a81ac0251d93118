"""The offline subcommands of ``ergorow``: process, synth, demo, info, recover.

Each ``run_<command>(argv)`` parses its arguments (``argv`` without the program and command
names) and returns the exit status; ``ergorow_ros.cli`` dispatches to them. Option defaults
are read from the configuration objects (:meth:`PipelineConfig.adaptive_offline`,
:class:`InputConfig`, :class:`SynthConfig`), never written out again here. Modules are
imported when a command runs, so ``ergorow info`` does not load the pipeline.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
import sys
import textwrap
from typing import TYPE_CHECKING, TextIO

import numpy as np

if TYPE_CHECKING:
    from ergorow_ros.stream.inputs import InputConfig
    from ergorow_ros.stream.pipeline import PipelineConfig


class HelpFormatter(argparse.HelpFormatter):
    """The ``--help`` layout of every ``ergorow`` command: each option's default is shown.

    An option's help gets `` (default: X)`` unless it states its default already or has
    none to state (a flag, or None, whose meaning the help text gives in words). Numeric
    options state their unit in the help text (``test/test_cli_help.py`` checks both for
    every command). Description and epilog are wrapped line by line: their line breaks are
    kept, and lines that start with a space are printed as they are.
    """

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        lines = []
        for line in text.splitlines():
            if not line.strip() or line.startswith(' '):
                lines.append(indent + line)
            else:
                lines += textwrap.wrap(line, width, initial_indent=indent,
                                       subsequent_indent=indent)
        return '\n'.join(lines)

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ''
        none = (any(action.default is v for v in (None, False, argparse.SUPPRESS))
                or action.default in ([], ()))
        if '(default' in text or 'default:' in text or not action.option_strings or none:
            return text
        return text + ' (default: %(default)s)'


def add_input_options(group: argparse._ActionsContainer) -> None:
    """Options of the joint-state and handle inputs (:class:`InputConfig`)."""
    from ergorow_ros.stream.inputs import HandleForceSense, InputConfig

    inputs = InputConfig()
    group.add_argument('--handle-height', type=float, default=inputs.handle_height_m,
                       metavar='M', help='handle height h in m when the joint states carry no '
                                         'handle_height (0.17 m: scenario A, 0.30 m: B)')
    group.add_argument('--handle-force-sense', choices=[s.value for s in HandleForceSense],
                       default=inputs.handle_force_sense.value,
                       help="what handle/wrench reports: the rower's force on the handle "
                            "(on_handle, pull = -y) or the handle's force on the hands")


def input_config(args: argparse.Namespace) -> InputConfig:
    """The :class:`InputConfig` of :func:`add_input_options`' arguments."""
    from ergorow_ros.stream.inputs import InputConfig

    return InputConfig(handle_height_m=args.handle_height,
                       handle_force_sense=args.handle_force_sense)


ESTIMATORS = ('adaptive', 'fixed')
"""Values of ``--estimator``: the adaptive estimator, or one fixed window for all channels."""


def add_pipeline_options(parser: argparse.ArgumentParser) -> None:
    """Options of the pipeline: :meth:`PipelineConfig.adaptive_offline` by default."""
    from ergorow_ros.model.dynamics import Representation
    from ergorow_ros.stream.pipeline import PipelineConfig

    offline, fixed = PipelineConfig.adaptive_offline(), PipelineConfig.offline()
    g = parser.add_argument_group('pipeline')
    g.add_argument('--estimator', choices=ESTIMATORS, default=None,
                   help='adaptive: a window per channel chosen from the data, zero phase '
                        '(docs/benchmarks.md); fixed: one --window-s for every channel '
                        '(default: fixed with --window-s, else adaptive)')
    g.add_argument('--window-s', type=float, default=None, metavar='S',
                   help=f'local-polynomial window in s for every channel; implies --estimator '
                        f'fixed (default: {fixed.filt.window_s} with --estimator fixed)')
    g.add_argument('--order', type=int, default=None, metavar='N',
                   help=f'local-polynomial order (dimensionless; default: '
                        f'{offline.filt.order} adaptive, {fixed.filt.order} fixed)')
    g.add_argument('--lag-s', type=float, default=None, metavar='S',
                   help='estimator lag in s (default: zero phase, centred windows)')
    add_input_options(g)
    g.add_argument('--representation', choices=[r.value for r in Representation],
                   default=offline.representation.value,
                   help='3D model, or the sagittal 2D one (q6 = q8 = 0)')
    g.add_argument('--paper-only', action='store_true',
                   help='skip the Newton-Euler joint moments')


def pipeline_config(args: argparse.Namespace) -> PipelineConfig:
    """The :class:`PipelineConfig` of the options of :func:`add_pipeline_options`.

    Adaptive (the default): :meth:`PipelineConfig.adaptive_offline` (zero phase), or with
    ``--lag-s`` the live schedule at that lag; fixed (``--estimator fixed`` or a
    ``--window-s``): :meth:`PipelineConfig.offline` with ``--window-s``, ``--order``,
    ``--lag-s``.

    Raises
    ------
    ParameterError
        ``--window-s`` with ``--estimator adaptive``.
    """
    from ergorow_ros.errors import ParameterError
    from ergorow_ros.estimation.adaptive import AdaptiveFilter
    from ergorow_ros.estimation.config import LocalPolyFilter
    from ergorow_ros.stream.pipeline import ARM_GROUP, Formulation, PipelineConfig

    overrides: dict[str, object] = {'inputs': input_config(args),
                                    'representation': args.representation}
    if args.paper_only:
        overrides['formulations'] = (Formulation.PAPER,)
    if args.estimator == 'adaptive' and args.window_s is not None:
        raise ParameterError('--window-s', args.window_s,
                             'applies to --estimator fixed only (adaptive chooses its windows)')
    if args.estimator == 'fixed' or args.window_s is not None:
        fixed = PipelineConfig.offline().filt
        order = fixed.order if args.order is None else args.order
        window = fixed.window_s if args.window_s is None else args.window_s
        return PipelineConfig.offline(filt=LocalPolyFilter(window, order, args.lag_s),
                                      **overrides)
    if args.lag_s is not None:
        order = PipelineConfig.adaptive().filt.order if args.order is None else args.order
        return PipelineConfig.adaptive(filt=AdaptiveFilter(order=order, lag_s=args.lag_s,
                                                           groups=(ARM_GROUP,)), **overrides)
    if args.order is not None:
        overrides['filt'] = AdaptiveFilter.offline(order=args.order, groups=(ARM_GROUP,))
    return PipelineConfig.adaptive_offline(**overrides)


def explicit_options(argv: Sequence[str], add_options) -> list[str]:
    """The options of ``add_options(parser)`` that ``argv`` gives explicitly."""
    probe = argparse.ArgumentParser(add_help=False, argument_default=argparse.SUPPRESS,
                                    allow_abbrev=False)
    add_options(probe)
    for action in probe._actions:
        action.default = argparse.SUPPRESS
    given, _ = probe.parse_known_args(list(argv))
    return sorted('--' + name.replace('_', '-') for name in vars(given))


def online_settings(params_file: str | None):
    """The live node's pipeline and segment table, from its defaults and ``params_file``.

    The same mapping as the node's (:mod:`ergorow_ros.stream.live_config`), so ``ergorow
    process --online`` builds the pipeline the node ran.
    """
    from ergorow_ros.stream.live_config import (
        pipeline_from_values,
        read_params_file,
        segment_params,
    )

    values = read_params_file(params_file) if params_file else {}
    return pipeline_from_values(values), segment_params(values)


def stroke_table(strokes: Sequence) -> str:
    """A readable per-stroke table (the summary printed by process and demo)."""
    head = (f'{"stroke":>6} {"rate":>6} {"drive":>6} {"recov":>6} {"ratio":>5} {"length":>6} '
            f'{"peakF":>6} {"work":>6} {"power":>6} {"T4":>7} {"T7":>7} {"M_lumb":>7}')
    units = (f'{"":>6} {"spm":>6} {"s":>6} {"s":>6} {"":>5} {"m":>6} {"N":>6} {"J":>6} '
             f'{"W":>6} {"N m":>7} {"N m":>7} {"N m":>7}')
    rows = [head, units]
    for s in strokes:
        lumbar = s.peak_loads.get('ne_lumbar_x', float('nan'))
        rows.append(
            f'{s.index:>6d} {s.rate_spm:6.1f} {s.drive_s:6.2f} {s.recovery_s:6.2f} '
            f'{s.ratio:5.2f} {s.drive_length_m:6.2f} {s.peak_force_n:6.0f} {s.work_j:6.0f} '
            f'{s.stroke_power_w:6.0f} {s.peak_loads.get("thoracolumbar_x", float("nan")):7.1f} '
            f'{s.peak_loads.get("elbow_x", float("nan")):7.1f} {lumbar:7.1f}')
    return '\n'.join(rows)


def cycle_table(cycle_torques: np.ndarray, step_pct: int = 10) -> str:
    """Paper torques T1..T8 over the stroke cycle every ``step_pct`` %.

    ``cycle_torques`` is the (101, 8) mean over the strokes on the cycle axis, 0..100 % in
    1 % steps (:attr:`~ergorow_ros.offline.process.ProcessSummary.cycle_torques`). The drive
    is mapped to 0-40 % of the cycle and the recovery to 40-100 %, as in the paper's figures.
    """
    from ergorow_ros.analytics import phase_grid
    from ergorow_ros.model.dynamics import TORQUE_NAMES

    phase_pct = phase_grid(len(cycle_torques))
    rows = ['cycle %  ' + ' '.join(f'{n:>15s}' for n in TORQUE_NAMES)]
    rows.append('         ' + ' '.join(f'{f"T{k} (N m)":>15s}' for k in range(1, 9)))
    for pct in range(0, 100, step_pct):
        k = int(np.argmin(np.abs(phase_pct - pct)))
        rows.append(f'{pct:6d}   ' + ' '.join(f'{v:15.1f}' for v in cycle_torques[k]))
    return '\n'.join(rows)


def print_summary(summary, out: TextIO | None = None) -> None:
    """Print what :func:`~ergorow_ros.offline.process.process_bag` did, strokes included."""
    out = out or sys.stdout
    d = summary.diagnostics
    print(f'output bag: {summary.bag}', file=out)
    if summary.rrd:
        print(f'rerun file: {summary.rrd}   (open with: rerun --bind 127.0.0.1 {summary.rrd})',
              file=out)
    print(f'inputs: {sum(summary.inputs.values())} messages on {len(summary.inputs)} topics; '
          f'outputs: {summary.outputs} messages; {summary.rows} kinematic samples '
          f'in {summary.elapsed_s:.1f} s', file=out)
    for stream, values in d.items():
        rejected = {k.split('.', 1)[1]: v for k, v in values.items()
                    if k.startswith('rejected.') and v}
        print(f'  {stream}: accepted {values["accepted"]}, rejected {values["rejected"]}'
              + (f' {rejected}' if rejected else '') + f', gaps {values["gaps"]}', file=out)
    if summary.decode_errors:
        print(f'  undecodable messages: {summary.decode_errors}', file=out)
    for problem in summary.problems:
        print(f'  problem: {problem}', file=out)
    from ergorow_ros.stream.bandwidth_report import summary_lines

    for line in summary_lines(summary.estimator, summary.bandwidths) if summary.estimator else ():
        print(line, file=out)
    print(f'strokes: {len(summary.strokes)} complete, {summary.partial_strokes} partial; '
          f'lumbar alerts: {summary.alerts}', file=out)
    if summary.strokes:
        print(stroke_table(summary.strokes), file=out)
    if summary.cycle_torques is not None:
        print('\npaper torques over the cycle (mean of the complete strokes; drive 0-40 %):',
              file=out)
        print(cycle_table(summary.cycle_torques), file=out)


def run_process(argv: Sequence[str]) -> int:
    """``ergorow process BAG... -o OUTDIR [-j N]``: run the pipeline over one or more bags."""
    from ergorow_ros.msgs.markers import DEFAULT_RATE_HZ

    p = argparse.ArgumentParser(prog='ergorow process', formatter_class=HelpFormatter,
                                description='Run the pipeline over a bag, write its inputs '
                                            'and outputs (rower/markers included) into a new '
                                            'bag OUTDIR/<name>/ and OUTDIR/<name>.rrd. With '
                                            'several bags (a season of sessions), each gets '
                                            'its own OUTDIR/<name>/ and .rrd, -j of them at '
                                            'a time in parallel processes; one line per bag, '
                                            'and the exit status is 0 when every bag was ok, '
                                            '2 when none was usable, else 1.')
    p.add_argument('bag', nargs='+', help='input bag directories or .mcap files')
    p.add_argument('-o', '--output', required=True, metavar='OUTDIR', help='output directory')
    p.add_argument('-j', '--jobs', type=int, default=1, metavar='N',
                   help='bags processed at a time, one process each (a count, dimensionless)')
    p.add_argument('--compression', choices=('zstd', 'lz4', 'none'), default='zstd',
                   help='chunk compression of the output bag')
    p.add_argument('--marker-rate', type=float, default=DEFAULT_RATE_HZ, metavar='HZ',
                   help='rate of rower/markers (MarkerArray for Foxglove and RViz) in poses '
                        'per second of sensor time, Hz; 0 = no markers')
    p.add_argument('--no-rerun', action='store_true', help='do not write the .rrd')
    p.add_argument('--no-rrd-footer', action='store_true',
                   help="end the .rrd without Rerun's chunk manifest: with it Rerun's file "
                        'sink grows in memory until the end (about 2.6 MB per minute of '
                        'data); for long sessions (docs/benchmarks.md)')
    p.add_argument('--rerun-spawn', action='store_true',
                   help='also open a Rerun viewer (bound to 127.0.0.1) on the results')
    p.add_argument('--rerun-connect', metavar='URL', default=None,
                   help='also stream to a running viewer, e.g. '
                        'rerun+http://127.0.0.1:9876/proxy')
    p.add_argument('-q', '--quiet', action='store_true', help='no progress bar')
    p.add_argument('--online', action='store_true',
                   help="the live node's estimator settings, lag included (its defaults, "
                        'or --params-file): reproduces what the node published from its '
                        'recorded inputs')
    p.add_argument('--params-file', metavar='FILE', default=None,
                   help="with --online: the node's parameter file, as the node takes it "
                        '(e.g. config/ergorow_node.yaml); its subject, model, estimator, sync '
                        'and input parameters apply')
    add_pipeline_options(p)
    args = p.parse_args(argv)
    if args.jobs < 1:
        p.error(f'-j/--jobs must be at least 1, got {args.jobs}')
    params = None
    if args.online:
        given = explicit_options(argv, add_pipeline_options)
        if given:
            p.error(f"--online takes the pipeline settings from the node's parameters; set "
                    f"them in --params-file instead of {', '.join(given)}")
        config, params = online_settings(args.params_file)
    elif args.params_file:
        p.error('--params-file needs --online')
    else:
        config = pipeline_config(args)
    options = {'config': config, 'params': params, 'rerun': not args.no_rerun,
               'marker_rate_hz': args.marker_rate, 'rrd_footer': not args.no_rrd_footer,
               'compression': None if args.compression == 'none' else args.compression}
    if len(args.bag) > 1:
        if args.rerun_spawn or args.rerun_connect:
            p.error('--rerun-spawn and --rerun-connect take one bag')
        from ergorow_ros.offline.batch import exit_status, process_many

        done = process_many(args.bag, args.output, args.jobs, options, progress=not args.quiet)
        status = exit_status(d.outcome for d in done)
        counts = {name: sum(d.outcome.name == name for d in done)
                  for name in ('OK', 'PARTIAL', 'UNUSABLE')}
        print(f'{len(done)} bags: {counts["OK"]} ok, {counts["PARTIAL"]} partial, '
              f'{counts["UNUSABLE"]} unusable; exit status {status}')
        return status
    from ergorow_ros.offline.process import process_bag, summary_problems

    summary = process_bag(args.bag[0], args.output, progress=not args.quiet,
                          rerun_spawn=args.rerun_spawn, rerun_connect=args.rerun_connect,
                          keep_results=False, **options)
    print_summary(summary)
    return warn('process', summary_problems(summary))


def warn(command: str, problems: Sequence[str]) -> int:
    """Print each problem as one warning line on stderr; exit code 1 if any, else 0."""
    for problem in problems:
        print(f'ergorow {command}: warning: {problem}', file=sys.stderr)
    return 1 if problems else 0


def run_synth(argv: Sequence[str]) -> int:
    """``ergorow synth -o BAG``: write a synthetic bag of scenario A or B."""
    from ergorow_ros.synth import SCENARIO_HEIGHTS, SynthConfig

    d = SynthConfig()
    p = argparse.ArgumentParser(prog='ergorow synth', formatter_class=HelpFormatter,
                                description="Write a synthetic bag of the paper's scenarios "
                                            'with ground truth.')
    p.add_argument('-o', '--output', required=True, help='bag directory to create')
    p.add_argument('--scenario', choices=sorted(SCENARIO_HEIGHTS), default=d.scenario,
                   help='A: handle height 0.17 m, B: 0.30 m')
    p.add_argument('--strokes', type=int, default=d.strokes, metavar='N',
                   help='number of strokes')
    p.add_argument('--rate', type=float, default=d.stroke_rate_spm, metavar='SPM',
                   help='stroke rate, spm (strokes per minute)')
    p.add_argument('--kin-rate', type=float, default=d.kin_rate_hz, metavar='HZ',
                   help='joint-state rate, Hz')
    p.add_argument('--force-rate', type=float, default=d.handle_rate_hz, metavar='HZ',
                   help='wrench rate (handle and seat), Hz')
    p.add_argument('--angle-noise', type=float, default=d.angle_noise_deg, metavar='DEG',
                   help='angle noise standard deviation, deg')
    p.add_argument('--handle-noise', type=float, default=d.handle_noise_m, metavar='M',
                   help='handle displacement noise standard deviation, m')
    p.add_argument('--force-noise', type=float, default=d.force_noise_n, metavar='N',
                   help='force noise standard deviation, N')
    p.add_argument('--flare', type=float, default=d.flare_deg, metavar='DEG',
                   help='peak elbow flare out of the sagittal plane, deg')
    p.add_argument('--namespace', default='', help="topic namespace, e.g. '/erg1' (default: /)")
    p.add_argument('--compression', choices=('none', 'zstd'), default='none',
                   help='chunk compression of the bag')
    p.add_argument('--seed', type=int, default=d.seed,
                   help='random seed of the noise and jitter (an integer, dimensionless)')
    from ergorow_ros.offline.crew_synth import add_crew_options, run_crew_synth

    add_crew_options(p)
    args = p.parse_args(argv)
    from ergorow_ros.offline.synth_bag import write_synth_bag
    from ergorow_ros.synth import synthesize

    cfg = SynthConfig(scenario=args.scenario, strokes=args.strokes,
                      stroke_rate_spm=args.rate, kin_rate_hz=args.kin_rate,
                      handle_rate_hz=args.force_rate, seat_rate_hz=args.force_rate,
                      angle_noise_deg=args.angle_noise, force_noise_n=args.force_noise,
                      handle_noise_m=args.handle_noise, flare_deg=args.flare, seed=args.seed)
    if args.crew:
        return run_crew_synth(args, cfg)
    path = write_synth_bag(synthesize(cfg), args.output, namespace=args.namespace,
                           compression=args.compression)
    print(f'wrote {path} (scenario {cfg.scenario}, h = {cfg.h} m, {cfg.strokes} strokes at '
          f'{cfg.stroke_rate_spm} spm, {cfg.duration_s:.1f} s)')
    return 0


def _bag_only(command: str, description: str, argv: Sequence[str]) -> str:
    """The BAG argument of a command that takes nothing else."""
    p = argparse.ArgumentParser(prog=f'ergorow {command}', description=description,
                                formatter_class=HelpFormatter)
    p.add_argument('bag', help='bag directory or .mcap file')
    return p.parse_args(argv).bag


def run_recover(argv: Sequence[str]) -> int:
    """``ergorow recover BAG``: salvage a bag cut by a hard kill."""
    bag = _bag_only('recover', 'Salvage a bag cut by a hard kill.', argv)
    from ergorow_ros.bag import recover_bag

    print(recover_bag(bag))
    return 0


def run_info(argv: Sequence[str]) -> int:
    """``ergorow info BAG``: describe a bag in the manner of ``ros2 bag info``."""
    bag = _bag_only('info', 'Describe a bag as ros2 bag info does: storage, size, duration, '
                    'start and end, message count, compression, and per topic its type, '
                    'count, rate and offered QoS.', argv)
    from ergorow_ros.bag.info import bag_info, format_info

    print(format_info(bag_info(bag)))
    return 0


def run_demo(argv: Sequence[str]) -> int:
    """``ergorow demo``: process the bundled sample bag and show what came out."""
    p = argparse.ArgumentParser(prog='ergorow demo', formatter_class=HelpFormatter,
                                description='Process the bundled sample bag (what make demo '
                                            'runs); OUT is emptied first.')
    p.add_argument('--bag', default='bags/scenario_a', help='input bag')
    p.add_argument('--out', default='out/demo', help='output directory (replaced)')
    p.add_argument('-q', '--quiet', action='store_true', help='no progress bar')
    args = p.parse_args(argv)
    import shutil

    from ergorow_ros.offline.process import process_bag

    out = Path(args.out)
    if out.exists():
        shutil.rmtree(out)
    print(f'ergorow demo: processing {args.bag} (paper scenario, synthetic sensors with '
          'noise) through the live pipeline, offline\n')
    summary = process_bag(args.bag, out, progress=not args.quiet, keep_results=False)
    print_summary(summary)
    print(f'\nNext: open the timeline with  .venv/bin/rerun --bind 127.0.0.1 {summary.rrd}\n'
          f'      inspect the bag with    .venv/bin/ergorow info {summary.bag}')
    return 0
