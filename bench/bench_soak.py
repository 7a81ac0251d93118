"""Looped-replay soak of the pipeline and the stroke tracker, in-process (issue 13).

Run: ``.venv/bin/python -m bench.bench_soak [--minutes 10] [--bag bags/scenario_a]
[--step-ms 20] [--realtime] [--max-history N] [--loops N]``.

The input messages of a bag are decoded once and fed again and again with their recorded
stamps, as ``ergorow replay --loop`` sends them to the node: in steps of ``--step-ms`` of
log time the decoded samples are queued, pushed in chunks (``InputQueue.feed``), popped, and
pushed into a :class:`~ergorow_ros.stream.stroke_tracker.StrokeTracker` built as the node
builds it (``--max-history`` bounds its history lists). Every pass after the first starts
with a clock jump back. ``--realtime`` paces the steps at the recorded log times (CPU is
then a fraction of a core, as in a node); without it the loop runs flat out and the cost
per pass is the figure.

After every pass it records the process RSS (``/proc/self/status``), the CPU time of the
pass, its rows and its stroke summaries, and prints at the end:

* the RSS slope in MB per minute of wall time (least squares over the passes after the
  first two, which fill caches and allocator pools), and the traced Python heap at the end;
* CPU s per pass, its slope in % of the mean per pass (per pass: flat means no growth);
* per pass, the stroke summaries, and whether their values (all but index and stamps)
  equal those of the first pass within 1e-9; tracker errors, restarts and clock jumps.

A node-level soak (``ergorow replay --loop`` into a real ``ergorow_node``) belongs with the
node's fault-injection suite; ``bench.bench_node`` (c) measures the node's RSS over a
sustained live load.
"""

from __future__ import annotations

import argparse
from dataclasses import fields
import gc
import os
from pathlib import Path
import time

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'OFF')

import numpy as np

from bench.common import load, machine
from ergorow_ros.bag import BagReader
from ergorow_ros.msgs import convert
from ergorow_ros.stream.feed import InputCounters, InputQueue
from ergorow_ros.stream.pipeline import STREAMS, Pipeline
from ergorow_ros.stream.stroke_tracker import StrokeTracker

ROOT = Path(__file__).resolve().parents[1]
_SKIP = {'index', 'catch_ns', 'finish_ns', 'end_ns', 'catch_onset_ns', 'finish_approach_ns'}


def rss_mb() -> float:
    """Resident set size of this process in MB (VmRSS), NaN where /proc is missing."""
    try:
        with open('/proc/self/status') as f:
            for line in f:
                if line.startswith('VmRSS:'):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float('nan')


def bag_samples(path: Path) -> list[tuple[int, str, tuple]]:
    """(log time ns, stream, decoded sample) of every input message, in log-time order."""
    out = []
    for msg in BagReader(path).messages():
        role = msg.topic.lstrip('/')
        if role in convert.INPUT_SAMPLES:
            stream, decode = convert.INPUT_SAMPLES[role]
            out.append((msg.log_time_ns, stream, decode(convert.decode(msg.data, msg.msgtype))))
    return out


def summary_values(summary: object) -> list[float]:
    """The values of a stroke summary as one flat list (index and stamps left out)."""
    out: list[float] = []
    for f in fields(summary):
        if f.name in _SKIP:
            continue
        value = getattr(summary, f.name)
        if isinstance(value, dict):
            out += list(value.values())
        elif isinstance(value, tuple):
            out += list(value)
        else:
            out.append(value)
    return out


def same_values(a: list, b: list, rtol: float = 1e-9) -> bool:
    """True when two passes have as many summaries, with equal values within ``rtol``."""
    return len(a) == len(b) and all(
        np.allclose(summary_values(x), summary_values(y), rtol=rtol, atol=1e-9)
        for x, y in zip(a, b, strict=True))


def slope(x: np.ndarray, y: np.ndarray) -> float:
    """Least-squares slope of y over x (NaN with fewer than two points)."""
    if len(x) < 2:
        return float('nan')
    return float(np.polyfit(x, y, 1)[0])


def run(samples: list, minutes: float, step_ms: float, realtime: bool,
        max_history: int | None, loops: int | None) -> dict:
    """Loop ``samples`` for ``minutes`` of wall time (or ``loops`` passes); the figures."""
    pipe = Pipeline()
    tracker = StrokeTracker(pipe.params, max_history=max_history)
    counters = {s: InputCounters() for s in STREAMS}
    queue = InputQueue()
    step_ns = round(step_ms * 1e6)
    span_s = (samples[-1][0] - samples[0][0]) * 1e-9
    passes: list[dict] = []
    started = time.monotonic()
    cpu_started = time.process_time()

    def track(res: object) -> None:
        # one push per epoch (the node pushes the whole chunk; the tracker splits it the same
        # way), so that every summary is known to belong to its pass
        for epoch in np.unique(res.row_epoch).tolist():
            part = res.take(res.row_epoch == epoch)
            passes[epoch]['rows'] += len(part)
            passes[epoch]['summaries'] += tracker.push(part).summaries

    def step() -> None:
        queue.feed(pipe, counters)
        track(pipe.pop())

    k = 0
    while (loops is None or k < loops) and (
            loops is not None or time.monotonic() - started < minutes * 60):
        t_pass, cpu_pass = time.monotonic(), time.process_time()
        passes.append({'rows': 0, 'summaries': []})
        start = samples[0][0]
        for log_ns, stream, sample in samples:
            if log_ns - start >= step_ns:
                step()
                start = log_ns
                if realtime:
                    delay = t_pass + (log_ns - samples[0][0]) * 1e-9 - time.monotonic()
                    if delay > 0:
                        time.sleep(delay)
            queue.add(stream, sample)
        step()
        passes[-1].update(end_s=time.monotonic() - started, cpu_s=time.process_time() - cpu_pass,
                          wall_s=time.monotonic() - t_pass, rss_mb=rss_mb())
        k += 1
    track(pipe.flush())
    passes[-1]['summaries'] += tracker.close().summaries
    gc.collect()
    body = passes[2:] if len(passes) > 3 else passes
    end = np.array([p['end_s'] for p in body]) / 60.0
    cpu = np.array([p['cpu_s'] for p in body])
    return {
        'passes': passes, 'span_s': span_s,
        'wall_s': time.monotonic() - started, 'cpu_s': time.process_time() - cpu_started,
        'rss_slope_mb_per_min': slope(end, np.array([p['rss_mb'] for p in body])),
        'cpu_s_per_pass': float(cpu.mean()) if len(cpu) else float('nan'),
        'cpu_slope_pct_per_pass': 100 * slope(np.arange(len(cpu)), cpu) / cpu.mean()
        if len(cpu) > 1 else float('nan'),
        'same_summaries': all(same_values(p['summaries'], passes[0]['summaries'])
                              for p in passes) and bool(passes[0]['summaries']),
        'clock_jumps': pipe.clock_jumps, 'tracker': tracker.diagnostics(),
        'history': {n: len(getattr(tracker, n))
                    for n in ('summaries', 'events', 'partials', 'alerts')},
        'callback_errors': sum(c.callback_errors for c in counters.values()),
    }


def main(argv: list[str] | None = None) -> dict:
    """Run the soak and print its figures; return them (``--loops`` for a quick run)."""
    parser = argparse.ArgumentParser(prog='bench.bench_soak', description=__doc__.split('\n')[0])
    parser.add_argument('--minutes', type=float, default=10.0, help='wall time (default 10)')
    parser.add_argument('--bag', type=Path, default=ROOT / 'bags' / 'scenario_a')
    parser.add_argument('--step-ms', type=float, default=20.0,
                        help='log time per pipeline step (default 20, the node timer)')
    parser.add_argument('--realtime', action='store_true', help='pace at the recorded times')
    parser.add_argument('--max-history', type=int, default=None,
                        help='bound of the tracker history lists (default: unbounded)')
    parser.add_argument('--loops', type=int, default=None,
                        help='stop after this many passes instead of --minutes')
    args = parser.parse_args(argv)
    samples = bag_samples(args.bag)
    out = run(samples, args.minutes, args.step_ms, args.realtime, args.max_history, args.loops)
    print(f'machine: {machine()}')
    print(f'{load()} at end')
    print(f'bag {args.bag.name}: {len(samples)} input messages over {out["span_s"]:.1f} s; '
          f'steps of {args.step_ms:g} ms{", real time" if args.realtime else ""}; '
          f'{len(out["passes"])} passes in {out["wall_s"] / 60:.1f} min')
    print(' pass   end_min  cpu_s  wall_s  rss_MB  rows  strokes  same_as_first')
    first = out['passes'][0]['summaries']
    for k, p in enumerate(out['passes']):
        print(f'{k:5d} {p["end_s"] / 60:8.2f} {p["cpu_s"]:6.2f} {p["wall_s"]:7.2f} '
              f'{p["rss_mb"]:7.1f} {p["rows"]:5d} {len(p["summaries"]):8d}  '
              f'{same_values(p["summaries"], first)}')
    print(f'RSS slope {out["rss_slope_mb_per_min"]:+.3f} MB/min (passes 2 on); '
          f'CPU {out["cpu_s_per_pass"]:.2f} s per pass, slope '
          f'{out["cpu_slope_pct_per_pass"]:+.2f} % per pass; '
          f'CPU {out["cpu_s"] / out["wall_s"]:.2f} of a core')
    print(f'every pass has the stroke summaries of the first: {out["same_summaries"]}; '
          f'clock jumps {out["clock_jumps"]}; tracker {out["tracker"]}; history {out["history"]}')
    return out


if __name__ == '__main__':
    main()
