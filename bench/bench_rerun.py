"""Cost of the Rerun logging: offline ``log_results`` against ``paper_torques``, and live load.

Run: ``.venv/bin/python -m bench.bench_rerun [--seconds 60] [--live-s 5] [--footer-rows
200000]``. Offline: 60 s of
a 200 Hz stroke-like motion (12 000 samples, all series and the full-rate 3D rower,
Newton-Euler moments included) logged to an .rrd, as a ratio to computing the paper torques of the
same arrays. Wall time is what ``ergorow process`` waits for; CPU time adds Rerun's
background encoder and writer threads. Live: 5 s fed one sample at a time at 200 Hz in real
time; the CPU load is the process CPU time over the wall time, minus the same loop without
logging. Footer: what Rerun's ``FileSink`` keeps for the footer it writes at the end (the
chunk manifest), in Rerun alone: a fresh process logs ``--footer-rows`` and ten times as
many scalar rows in sends (chunks) of 2 000, waiting after each send until it is written,
with and without the footer; its resident set at the end.
"""

import argparse
import os
import subprocess
import sys

os.environ.setdefault('OMP_NUM_THREADS', '1')
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

from pathlib import Path
import tempfile
import time

import numpy as np

from bench.common import best_of, load, machine
from ergorow_ros.model import paper_params, paper_torques
from ergorow_ros.stream.results import Results
from ergorow_ros.viz import RerunLogger

PARAMS = paper_params()
Q_CATCH = np.radians([118.2, 73.4, 75.8, 75.8, 30, 0, 30, 0])


def stroke_arrays(seconds: float, rate_hz: float) -> tuple[np.ndarray, ...]:
    """Stamps, q, qd, qdd and forces of a 0.5 Hz stroke-like sinusoid."""
    n = round(seconds * rate_hz)
    stamp = 1_700_000_000_000_000_000 + np.arange(n, dtype=np.int64) * round(1e9 / rate_hz)
    t = np.arange(n) / rate_hz
    w = 2 * np.pi * 0.5
    amp = np.radians([30, 15, 10, 8, 20, 5, 25, 5])
    s, c = np.sin(w * t)[:, None], np.cos(w * t)[:, None]
    q, qd, qdd = Q_CATCH + amp * s, amp * w * c, -amp * w**2 * s
    seat = 400 + 150 * c[:, 0]
    fy = -900 * np.sin(w * t / 2) ** 2
    fz = -60 + 20 * s[:, 0]
    return stamp, q, qd, qdd, seat, fy, fz


def cpu_load(feed, seconds: float, rate_hz: float) -> float:
    """Process CPU seconds per wall second while ``feed(k)`` runs at ``rate_hz`` in real time."""
    n = round(seconds * rate_hz)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    for k in range(n):
        feed(k)
        delay = wall0 + (k + 1) / rate_hz - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
    return (time.process_time() - cpu0) / (time.perf_counter() - wall0)


FOOTER_SEND_ROWS = 2000
"""Rows per send (one chunk each) of the footer measure."""


def footer_child(footer: bool, rows: int) -> None:
    """Log ``rows`` scalar rows to an .rrd, each send written before the next; print VmRSS."""
    import rerun as rr

    with tempfile.TemporaryDirectory() as tmp:
        rec = rr.RecordingStream('footer', recording_id='footer')
        rec.set_sinks(rr.FileSink(str(Path(tmp) / 'f.rrd'), write_footer=footer))
        for start in range(0, rows, FOOTER_SEND_ROWS):
            stamps = (np.arange(start, start + FOOTER_SEND_ROWS) * 5_000_000)
            rec.send_columns('/x', indexes=[rr.TimeColumn('t', timestamp=stamps.astype(
                'datetime64[ns]'))], columns=rr.Scalars.columns(
                scalars=np.ones(FOOTER_SEND_ROWS)))
            rec.flush()
        with open('/proc/self/status') as f:
            print(next(int(line.split()[1]) for line in f if line.startswith('VmRSS')))


def footer_memory(rows: int) -> list[str]:
    """Resident set after ``rows`` and ``10 rows`` logged, with and without the footer."""
    lines = []
    for footer in (True, False):
        kb = [int(subprocess.run(
            [sys.executable, '-m', 'bench.bench_rerun', '--footer-child', str(int(footer)),
             str(n)], check=True, capture_output=True, text=True).stdout.split()[-1])
            for n in (rows, 10 * rows)]
        chunks = 9 * rows // FOOTER_SEND_ROWS
        lines.append(f'  footer {"on " if footer else "off"}: {kb[0] / 1024:.1f} MB after '
                     f'{rows} rows, {kb[1] / 1024:.1f} MB after {10 * rows}: '
                     f'{(kb[1] - kb[0]) * 1024 / chunks:.0f} bytes per chunk '
                     f'({FOOTER_SEND_ROWS} rows)')
    return lines


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--seconds', type=float, default=60.0, help='offline recording length')
    parser.add_argument('--live-s', type=float, default=5.0, help='live logging duration')
    parser.add_argument('--footer-rows', type=int, default=200_000,
                        help='rows of the footer measure (and ten times as many)')
    parser.add_argument('--footer-child', nargs=2, type=int, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.footer_child:
        footer_child(bool(args.footer_child[0]), args.footer_child[1])
        return
    seconds, rate_hz, live_s = args.seconds, 200.0, args.live_s
    stamp, q, qd, qdd, seat, fy, fz = stroke_arrays(seconds, rate_hz)
    n = stamp.shape[0]
    torques = paper_torques(q, qd, qdd, seat, fy, fz, PARAMS)
    moments = np.repeat(torques[:, :, None], 3, axis=2)  # (N, 8, 3) like NE_JOINTS
    results = Results(stamp, q, qd, qdd, seat, fy, fz, torques, moments)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / 'bench.rrd'

        def offline() -> None:
            with RerunLogger(rrd_path=path, recording_id='bench') as logger:
                logger.log_static(PARAMS)
                logger.log_results(results)

        t_model = best_of(lambda: paper_torques(q, qd, qdd, seat, fy, fz, PARAMS))
        offline()
        t_rerun = best_of(offline)
        cpu0 = time.process_time()
        offline()
        cpu_rerun = time.process_time() - cpu0
        size_mb = path.stat().st_size / 1e6

        rows = [Results(*(getattr(results, f)[k:k + 1] for f in results.__dataclass_fields__))
                for k in range(round(live_s * rate_hz))]
        base = cpu_load(lambda k: None, live_s, rate_hz)
        with RerunLogger(rrd_path=Path(tmp) / 'live.rrd', recording_id='live') as logger:
            logger.log_static(PARAMS)
            live = cpu_load(lambda k: logger.log_live(rows[k]), live_s, rate_hz)

    print(f'machine: {machine()}')
    print(f'{load()} at end')
    print(f'offline: {n} samples ({seconds:.0f} s at {rate_hz:.0f} Hz), .rrd {size_mb:.1f} MB')
    print(f'  paper_torques (one batch call):       {t_model * 1e3:8.1f} ms')
    print(f'  RerunLogger.log_results + close, wall: {t_rerun * 1e3:8.1f} ms '
          f'= {t_rerun / t_model:.1f} x paper_torques')
    print(f'  same, process CPU (all threads):      {cpu_rerun * 1e3:8.1f} ms')
    print(f'live: log_live per sample at {rate_hz:.0f} Hz for {live_s:.0f} s, 3D at 30 Hz: '
          f'{100 * (live - base):.1f} % of one core (feeding loop alone {100 * base:.1f} %)')
    print(f'footer: resident set of Rerun alone, sends of {FOOTER_SEND_ROWS} scalar rows, '
          'each written before the next')
    print('\n'.join(footer_memory(args.footer_rows)))


if __name__ == '__main__':
    main()
