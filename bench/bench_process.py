"""Cost of ``ergorow process`` with and without the Rerun .rrd, on one 60 s bag.

Run: ``.venv/bin/python -m bench.bench_process [--strokes 26] [--repeat 3]``. A synthetic
scenario-A bag of 60 s (joint states 200 Hz, both wrenches 1 kHz, ~150k messages) is
written once; then ``process_bag`` runs on it alternately with ``rerun=False`` and
``rerun=True`` (best of 3 each, same process). Target (issue 5): Rerun adds at most 50 % to
``ergorow process``.
"""

import argparse
import os
from pathlib import Path
import shutil
import tempfile
import time

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'OFF')

from bench.common import load, machine
from ergorow_ros.offline.process import process_bag
from ergorow_ros.offline.synth_bag import write_synth_bag
from ergorow_ros.synth import SynthConfig, synthesize


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--strokes', type=int, default=26, help='strokes of the bag (26: 60 s)')
    parser.add_argument('--repeat', type=int, default=3, help='pairs of runs')
    args = parser.parse_args(argv)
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
              f'{len(summary.results)} kinematic samples')
        print(f'process without rerun: {base:6.2f} s  ({messages / base:8.0f} msg/s, '
              f'{cfg.duration_s / base:5.1f}x real time); all runs '
              + ', '.join(f'{t:.2f}' for t in times[False]) + ' s')
        print(f'process with rerun:    {with_rrd:6.2f} s; all runs '
              + ', '.join(f'{t:.2f}' for t in times[True]) + ' s')
        print(f'rerun adds {100 * (with_rrd / base - 1):.0f} % best against best '
              f'({min(pairs):.0f} to {max(pairs):.0f} % run by run; target <= 50 %)')
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == '__main__':
    main()
