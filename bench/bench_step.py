"""Cost of one node step of four rows: decoding, feeding, popping, strokes, encoding.

Run: ``.venv/bin/python -m bench.bench_step [--steps 1200] [--rounds 3] [--baseline REV]
[--config fixed|adaptive]``.
A synthetic session (200 Hz joint states, 1 kHz handle and seat wrenches, no jitter) is cut
into the messages of 20 ms steps, serialised to CDR, and stepped the way the node steps:
decode the step's messages, queue them, ``InputQueue.feed`` (the pipeline's pushes),
``Pipeline.pop`` (estimation, synchronisation, paper torques and Newton-Euler loads),
``StrokeTracker.push`` and ``encode_results``. Each component is timed per step in CPU time
of the thread (``time.thread_time``), so time spent waiting for a core of the shared machine
does not count; figures are medians over the steps after a 2 s warm-up, the range over
``--rounds`` rounds. Inside ``pop``, the two formulations are timed again on the same rows.

``--baseline REV`` runs the same protocol, in a subprocess, on the package of a git
revision (``git archive REV``) with the interface it has (rclpy decoding per message, one
``InputQueue.add`` per sample when it has no batch path), in the same session, and prints
the ratios: the "old code path" baseline of docs/benchmarks.md.
"""

import argparse
import json
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import time

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
PARTS = ('decode', 'feed', 'pop', 'track', 'encode')


def session(steps: int):
    """Per step: (joint-state CDR messages, handle CDR messages, seat CDR messages)."""
    from ergorow_ros.msgs import convert
    from ergorow_ros.synth import SynthConfig, synthesize

    seconds = (steps + 120) * 0.02
    s = synthesize(SynthConfig(strokes=int(seconds / 2.3) + 2, kin_rate_hz=200.0,
                               handle_rate_hz=1000.0, seat_rate_hz=1000.0, jitter=0.0))
    names = s.joint_names
    joint = [convert.encode(convert.joint_state(int(t), names, x))
             for t, x in zip(s.joint_stamp_ns, s.joint_position, strict=True)]
    handle = [convert.encode(convert.wrench(int(t), [0.0, fy, fz]))
              for t, fy, fz in zip(s.handle_stamp_ns, s.handle_fy, s.handle_fz, strict=True)]
    seat = [convert.encode(convert.wrench(int(t), [0.0, 0.0, fz]))
            for t, fz in zip(s.seat_stamp_ns, s.seat_fz, strict=True)]
    out = []
    for k in range(0, len(joint) - 4, 4):  # 4 joint states, 20 + 20 wrenches per step
        out.append((joint[k:k + 4], handle[5 * k:5 * k + 20], seat[5 * k:5 * k + 20],
                    int(s.joint_stamp_ns[k + 3])))
    return out[:steps + 100]


def clock() -> float:
    """This thread's CPU time in s: on a shared machine, waiting for a core does not count."""
    return time.thread_time()


def run(steps: int, config: str = 'fixed') -> dict[str, list[float]]:
    """Median CPU ms per component over one pass of the session (this process's package).

    ``config``: ``fixed`` (``PipelineConfig()``) or ``adaptive`` (the node's default,
    ``PipelineConfig.adaptive()``; its window updates, which a node computes after
    publishing, run inside ``pop`` here when a row needs them).
    """
    from ergorow_ros.model.dynamics import paper_torques
    from ergorow_ros.model.newton_euler import joint_loads
    from ergorow_ros.msgs import convert
    from ergorow_ros.msgs.outputs import encode_results, report_messages
    from ergorow_ros.stream.feed import InputCounters, InputQueue
    from ergorow_ros.stream.pipeline import STREAMS, Pipeline, PipelineConfig
    from ergorow_ros.stream.stroke_tracker import StrokeTracker

    batch = hasattr(InputQueue, 'add_batch')
    if batch:
        from ergorow_ros.msgs import cdr
    pipe = Pipeline(PipelineConfig.adaptive() if config == 'adaptive' else PipelineConfig())
    tracker = StrokeTracker(pipe.params)
    queue, counters = InputQueue(), {k: InputCounters() for k in STREAMS}
    times = {k: [] for k in (*PARTS, 'paper', 'newton_euler', 'rows')}

    def decode(joint, handle, seat, now_ns):
        if batch:
            j = cdr.decode_joint_states(joint)
            queue.add_batch('joint_states', j.stamp_ns, j.names, j.position, now_ns)
            for stream, datas in (('handle', handle), ('seat', seat)):
                w = cdr.decode_wrenches(datas)
                queue.add_batch(stream, w.stamp_ns, w.frame_id, w.wrench[:, :3], now_ns)
            return
        for stream, datas, msgtype, fields in (
                ('joint_states', joint, 'sensor_msgs/msg/JointState', convert.joint_state_fields),
                ('handle', handle, 'geometry_msgs/msg/WrenchStamped', convert.wrench_fields),
                ('seat', seat, 'geometry_msgs/msg/WrenchStamped', convert.wrench_fields)):
            for data in datas:
                queue.add(stream, fields(convert.decode(data, msgtype)))

    for k, (joint, handle, seat, now_ns) in enumerate(session(steps)):
        t0 = clock()
        decode(joint, handle, seat, now_ns)
        t1 = clock()
        queue.feed(pipe, counters)
        t2 = clock()
        res = pipe.pop()
        t3 = clock()
        report = tracker.push(res)
        t4 = clock()
        list(encode_results(res))
        report_messages(report)
        t5 = clock()
        if k < 100:  # warm-up: the estimator's first windows, 2 s
            continue
        args = (res.q, res.qd, res.qdd, res.seat_fz, res.handle_fy, res.handle_fz, pipe.params)
        t6 = clock()
        paper_torques(*args)
        t7 = clock()
        joint_loads(*args)
        t8 = clock()
        for name, dt in zip((*PARTS, 'paper', 'newton_euler'),
                            (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4, t7 - t6, t8 - t7),
                            strict=True):
            times[name].append(dt * 1e3)
        times['rows'].append(len(res))
    return {k: float(np.median(v)) for k, v in times.items()}


def worker(steps: int, config: str, env: dict[str, str] | None = None) -> dict[str, float]:
    """One round of :func:`run` in a subprocess (``env``: e.g. another package's path)."""
    done = subprocess.run([sys.executable, __file__, '--worker', '--steps', str(steps),
                           '--config', config], env=env, check=True, capture_output=True,
                          text=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def baseline(rev: str, steps: int, rounds: int, config: str) -> list[dict[str, float]]:
    """:func:`run` on the package of git revision ``rev``, in a subprocess per round."""
    with tempfile.TemporaryDirectory() as tmp:
        archive = subprocess.run(['git', 'archive', rev, 'ergorow_ros'], cwd=ROOT,
                                 check=True, capture_output=True).stdout
        subprocess.run(['tar', '-x', '-C', tmp], input=archive, check=True)
        env = {**os.environ, 'PYTHONPATH': tmp}
        return [worker(steps, config, env) for _ in range(rounds)]


def span(values: list[float], fmt: str = '{:.3f}') -> str:
    lo, hi = fmt.format(min(values)), fmt.format(max(values))
    return lo if lo == hi else f'{lo}-{hi}'


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--steps', type=int, default=1200, help='timed steps per round')
    parser.add_argument('--rounds', type=int, default=3)
    parser.add_argument('--baseline', metavar='REV', help='also time git revision REV')
    parser.add_argument('--config', choices=('fixed', 'adaptive'), default='fixed',
                        help='the estimator: the fixed filter or the adaptive (the node\'s)')
    parser.add_argument('--worker', action='store_true', help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        print(json.dumps(run(args.steps, args.config)))
        return
    sys.path.insert(0, str(ROOT))
    from bench.common import load, machine

    print(f'machine: {machine()}')
    print(f'{load()} at start')
    rounds, base = [], []
    for _ in range(args.rounds):  # interleaved with the baseline's rounds
        rounds.append(worker(args.steps, args.config))
        if args.baseline:
            base += baseline(args.baseline, args.steps, 1, args.config)
    step = [sum(r[k] for k in PARTS[1:]) for r in rounds]
    print(f'{args.steps} steps of {rounds[0]["rows"]:.0f} rows per round, {args.rounds} '
          'rounds; median CPU ms per step, range over rounds')
    lines = [('decode (not in the step below)', 'decode')] + [(k, k) for k in PARTS[1:]]
    lines += [('  of pop: paper_torques', 'paper'), ('  of pop: joint_loads', 'newton_euler')]
    for label, key in lines:
        text = f'{label:32s} {span([r[key] for r in rounds]):>13} ms'
        if base:
            ratios = [b[key] / r[key] for b, r in zip(base, rounds, strict=True)]
            text += (f'   baseline {span([b[key] for b in base]):>13} ms, '
                     f'{span(ratios, "{:.1f}")}x')
        print(text)
    text = f'{"step (feed + pop + track + encode)":32s} {span(step):>13} ms'
    if base:
        old = [sum(b[k] for k in PARTS[1:]) for b in base]
        text += (f'   baseline {span(old):>13} ms, '
                 f'{span([o / n for o, n in zip(old, step, strict=True)], "{:.1f}")}x')
    print(text)
    print(f'{load()} at end')


if __name__ == '__main__':
    main()
