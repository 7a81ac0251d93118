"""Every benchmark runs from a fresh clone: each one's smallest configuration, no timing.

The figures of docs/benchmarks.md come from the commands given there; this only keeps each
benchmark runnable (options, imports, the processes it starts), so that none can rot.
"""

import os
from pathlib import Path
import subprocess
import sys

import pytest

ROOT = Path(__file__).resolve().parents[1]
SMALLEST = {
    'bench_model': ['--n', '300', '--rounds', '1'],
    'bench_step': ['--steps', '30', '--rounds', '1', '--baseline', 'HEAD', '--config', 'adaptive'],
    'bench_process': ['--strokes', '1', '--repeat', '1'],
    'bench_rerun': ['--seconds', '2', '--live-s', '0.5', '--footer-rows', '4000'],
    'bench_accuracy': ['--strokes', '1', '--seeds', '1'],
    'bench_node': ['--ergometers', '1,2', '--hosting', 'shared', '--seconds', '2',
                   '--relay-seconds', '1', '--param', 'output.period_s:=0.05'],
}
EXPECT = {
    'bench_model': 'joint_loads (kernel), one batch call',
    'bench_step': 'step (feed + pop + track + encode)',
    'bench_process': 'rerun adds',
    'bench_rerun': ('live: log_live', 'footer off: '),
    'bench_accuracy': 'Selection at lag 60 ms',
    'bench_node': ('| 2 | one process |', 'node parameters: output.period_s:=0.05'),
}
"""What each one's output must hold: a line, or lines."""

ELSEWHERE = {
    'bench_estimation': 'test_estimation_adaptive.py',
    'bench_soak': 'test_stream_faults.py',
    'bench_crew': 'test_bench_crew.py',
}
"""Benchmarks whose smallest configuration runs in the tests of what they measure."""


def test_every_benchmark_has_a_smallest_configuration():
    found = {p.stem for p in (ROOT / 'bench').glob('bench_*.py')}
    assert found == set(SMALLEST) | set(ELSEWHERE)
    for name, test_file in ELSEWHERE.items():
        text = (ROOT / 'test' / test_file).read_text()
        assert f'bench.{name}' in text or f'bench import {name}' in text, (name, test_file)


@pytest.mark.parametrize('name', sorted(SMALLEST))
def test_benchmark_runs(name):
    env = {**os.environ, 'AMENT_PREFIX_PATH': str(Path(sys.executable).parents[1])}
    args = SMALLEST[name]
    if name == 'bench_node':  # the domain of this test run (ROS_DOMAIN_ID), not its default
        args = [*args, '--domain', os.environ.get('ROS_DOMAIN_ID', '77')]
    done = subprocess.run([sys.executable, '-m', f'bench.{name}', *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    expected = EXPECT[name] if isinstance(EXPECT[name], tuple) else (EXPECT[name],)
    for text in expected:
        assert text in done.stdout, done.stdout[-3000:]
