"""Shared helpers for the benchmarks: machine description and timing."""

import os
import platform
import time


def machine() -> str:
    """One line naming the CPU, the core count and Python."""
    model = platform.processor() or 'unknown CPU'
    try:
        with open('/proc/cpuinfo') as f:
            for line in f:
                if line.startswith('model name'):
                    model = line.split(':', 1)[1].strip()
                    break
    except OSError:
        pass
    return f'{model}, {os.cpu_count()} cores, Python {platform.python_version()}'


def best_of(fn, repeat: int = 5) -> float:
    """Best wall time in seconds of ``fn()`` over ``repeat`` runs."""
    best = float('inf')
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best
