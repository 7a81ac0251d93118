"""Cost of ``ergorow process`` with and without the Rerun .rrd, and its memory series.

Run: ``.venv/bin/python -m bench.bench_process [--strokes 26] [--repeat 3]
[--minutes 1,5,10,30,60] [--configs default,adaptive]``.

1. Rerun's share: a synthetic scenario-A bag of 60 s (joint states 200 Hz, both wrenches
   1 kHz, ~150k messages) is written once; then ``process_bag`` runs on it alternately with
   ``rerun=False`` and ``rerun=True`` (best of 3 each, same process). Target (issue 5): Rerun
   adds at most 50 % to ``ergorow process``.
2. Memory series (``--minutes``, issue 14): synthetic bags of each length are generated
   into a temporary directory (never kept); each is processed by a child process
   (``nice -n 10``, the CLI's path: rows not kept) per configuration (``default``:
   :meth:`PipelineConfig.offline`, ``adaptive``: :meth:`PipelineConfig.adaptive_offline`)
   without the .rrd, with it, and with it but without Rerun's footer (its chunk manifest,
   which Rerun keeps in memory to the end). Reported: the child's peak RSS (``VmHWM``), its CPU
   seconds inside ``process_bag`` and the real-time factor, data seconds / those CPU
   seconds. Targets: at least 20x real time on one core; peak RSS within 10 % from the
   shortest to the longest bag.
"""

import argparse
import json
import os
from pathlib import Path
import shutil
import subprocess
import sys
import tempfile
import time

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'OFF')

from bench.common import load, machine
from ergorow_ros.offline.process import process_bag
from ergorow_ros.offline.synth_bag import write_synth_bag
from ergorow_ros.stream.pipeline import PipelineConfig
from ergorow_ros.synth import SynthConfig, synthesize

CONFIGS = {'default': PipelineConfig.offline, 'adaptive': PipelineConfig.adaptive_offline}
"""Pipeline configurations of the memory series, by name."""
RATE_SPM = 26.0
"""Stroke rate of the synthetic bags (the synthesiser's default), strokes per minute."""


RRD_MODES = {'no': {'rerun': False}, 'yes': {'rerun': True},
             'no footer': {'rerun': True, 'rrd_footer': False}}
"""The .rrd variants of the memory series: none, with Rerun's footer, without it."""


def child(bag: str, out: str, config: str, rrd: str) -> None:
    """Process one bag as ``ergorow process`` does and print its CPU seconds as JSON."""
    t0 = time.process_time()
    summary = process_bag(bag, out, config=CONFIGS[config](), progress=False,
                          keep_results=False, **RRD_MODES[rrd])
    cpu_s = time.process_time() - t0
    with open('/proc/self/status') as f:
        hwm_kb = next(int(line.split()[1]) for line in f if line.startswith('VmHWM:'))
    print(json.dumps({'cpu_s': cpu_s, 'rows': summary.rows, 'strokes': len(summary.strokes),
                      'rss_mb': hwm_kb / 1024}))


def measure(bag: Path, out: Path, config: str, rrd: str) -> dict:
    """Run :func:`child` under ``nice -n 10``; its peak RSS (MB), CPU seconds and counts.

    The peak RSS is the child's ``VmHWM`` (its own address space since the exec), not the
    ``ru_maxrss`` of ``os.wait4``: Linux carries the high-water mark of the forked copy of
    this (large) parent across the exec into ``ru_maxrss``.
    """
    cmd = ['nice', '-n', '10', sys.executable, '-m', 'bench.bench_process', '--child',
           str(bag), str(out), config, rrd]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)
    stdout = proc.stdout.read()
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode:
        raise RuntimeError(f'{cmd} failed with status {proc.returncode}')
    found = json.loads(stdout.strip().splitlines()[-1])
    shutil.rmtree(out)
    return {**found, 'child_cpu_s': usage.ru_utime + usage.ru_stime}


def memory_series(minutes: list[float], configs: list[str], rrds: list[str],
                  work: Path) -> None:
    """Generate the bags one at a time, measure every configuration, print the table."""
    print('| data (min) | configuration | .rrd | peak RSS (MB) | CPU in process_bag (s) '
          '| real time factor | child CPU incl. start-up (s) |')
    print('|---|---|---|---|---|---|---|')
    rss: dict[tuple[str, str], list[float]] = {}
    for m in minutes:
        cfg = SynthConfig(strokes=max(1, round(m * RATE_SPM)), stroke_rate_spm=RATE_SPM,
                          kin_rate_hz=200, handle_rate_hz=1000, seat_rate_hz=1000)
        bag = write_synth_bag(synthesize(cfg), work / f'bag_{m:g}')
        for config in configs:
            for rrd in rrds:
                r = measure(bag, work / 'out', config, rrd)
                rss.setdefault((config, rrd), []).append(r['rss_mb'])
                print(f'| {cfg.duration_s / 60:.1f} | {config} | {rrd} '
                      f'| {r["rss_mb"]:.0f} | {r["cpu_s"]:.1f} '
                      f'| {cfg.duration_s / r["cpu_s"]:.1f}x | {r["child_cpu_s"]:.1f} |',
                      flush=True)
        shutil.rmtree(bag)
    for (config, rrd), values in rss.items():
        print(f'peak RSS {config}, .rrd {rrd}: {min(values):.0f} to '
              f'{max(values):.0f} MB ({100 * (max(values) / min(values) - 1):.1f} % from '
              f'shortest to longest; target <= 10 %)')


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--strokes', type=int, default=26, help='strokes of the bag (26: 60 s)')
    parser.add_argument('--repeat', type=int, default=3, help='pairs of runs')
    parser.add_argument('--minutes', default='',
                        help='memory series: bag lengths in minutes, comma-separated '
                             '(e.g. 1,5,10,30,60; empty: none)')
    parser.add_argument('--configs', default='default,adaptive',
                        help=f'memory series: configurations among {sorted(CONFIGS)}')
    parser.add_argument('--rrd', default='no,yes,no footer',
                        help=f'memory series: .rrd variants among {list(RRD_MODES)}')
    parser.add_argument('--child', nargs=4, metavar=('BAG', 'OUT', 'CONFIG', 'RRD'),
                        help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        bag, out, config, rrd = args.child
        child(bag, out, config, rrd)
        return
    repeat = args.repeat
    work = Path(tempfile.mkdtemp(prefix='ergorow-bench-'))
    try:
        cfg = SynthConfig(strokes=args.strokes, kin_rate_hz=200, handle_rate_hz=1000,
                          seat_rate_hz=1000)
        bag = write_synth_bag(synthesize(cfg), work / 'bag')
        times = {False: [], True: []}
        messages = 0
        for k in range(repeat):
            for rerun in (False, True):
                out = work / f'out_{k}_{rerun}'
                t0 = time.perf_counter()
                summary = process_bag(bag, out, rerun=rerun, progress=False)
                times[rerun].append(time.perf_counter() - t0)
                messages = sum(summary.inputs.values())
                shutil.rmtree(out)
        base, with_rrd = min(times[False]), min(times[True])
        pairs = [100 * (b / a - 1) for a, b in zip(times[False], times[True], strict=True)]
        print(f'machine: {machine()}')
        print(f'{load()} at end')
        print(f'bag: {cfg.duration_s:.0f} s, {messages} input messages, '
              f'{summary.rows} kinematic samples')
        print(f'process without rerun: {base:6.2f} s  ({messages / base:8.0f} msg/s, '
              f'{cfg.duration_s / base:5.1f}x real time); all runs '
              + ', '.join(f'{t:.2f}' for t in times[False]) + ' s')
        print(f'process with rerun:    {with_rrd:6.2f} s; all runs '
              + ', '.join(f'{t:.2f}' for t in times[True]) + ' s')
        print(f'rerun adds {100 * (with_rrd / base - 1):.0f} % best against best '
              f'({min(pairs):.0f} to {max(pairs):.0f} % run by run; target <= 50 %)')
        if args.minutes:
            memory_series([float(m) for m in args.minutes.split(',')],
                          args.configs.split(','), args.rrd.split(','), work)
            print(f'{load()} at end')
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == '__main__':
    main()
