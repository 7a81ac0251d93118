"""Run every benchmark in turn at its defaults: ``python -m bench [NAME ...]`` (``make bench``).

Each benchmark's ``main(argv)`` takes its own options (``python -m bench.NAME --help``);
``test/test_benchmarks.py`` runs each one's smallest configuration.
"""

import importlib
import sys

BENCHES = ('bench_model', 'bench_step', 'bench_accuracy', 'bench_estimation', 'bench_process',
           'bench_rerun', 'bench_node', 'bench_soak', 'bench_crew')

if __name__ == '__main__':
    for name in sys.argv[1:] or BENCHES:
        print(f'\n=== bench.{name} ===', flush=True)
        importlib.import_module(f'bench.{name}').main([])
