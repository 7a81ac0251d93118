"""``ergorow process BAG... -j N``: many bags (a season of sessions) in parallel processes.

Each bag is processed by :func:`~ergorow_ros.offline.process.process_bag` in its own worker
process (``spawn``: nothing of the parent's threads or middleware is inherited) into
``OUTDIR/<name>/`` and ``OUTDIR/<name>.rrd``, exactly as a single-bag run, with its rows
not kept (memory flat in each bag's length). One summary line per bag is printed as it
finishes, above a progress bar over the bags, and the exit status of the whole run is
:func:`exit_status` of the bags' outcomes.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from enum import IntEnum
import multiprocessing
from pathlib import Path

from tqdm import tqdm


class Outcome(IntEnum):
    """How one bag went, as the exit codes of ``ergorow process``."""

    OK = 0
    """Processed with nothing to report."""
    PARTIAL = 1
    """Output written, with problems listed (a damaged file, undecodable messages)."""
    UNUSABLE = 2
    """No output: the input or the output is unusable (the error says why)."""


def exit_status(outcomes: Iterable[Outcome]) -> int:
    """The exit status of a run over several bags: 0 all ok, 2 none usable, else 1.

    >>> exit_status([Outcome.OK, Outcome.OK]), exit_status([Outcome.OK, Outcome.UNUSABLE])
    (0, 1)
    >>> exit_status([Outcome.UNUSABLE]), exit_status([])
    (2, 2)
    """
    outcomes = list(outcomes)
    if outcomes and all(o == Outcome.OK for o in outcomes):
        return 0
    if all(o == Outcome.UNUSABLE for o in outcomes):
        return 2
    return 1


@dataclass(frozen=True)
class BagOutcome:
    """What one worker reports about its bag (small, so it crosses processes cheaply)."""

    bag: str
    outcome: Outcome
    line: str
    problems: tuple[str, ...] = ()


def summary_line(summary) -> str:
    """One line about a :class:`~ergorow_ros.offline.process.ProcessSummary`."""
    d = summary.diagnostics
    rejected = sum(v.get('rejected', 0) for v in d.values())
    return (f'{summary.rows} rows, {len(summary.strokes)} strokes, '
            f'{summary.partial_strokes} partial, {rejected} samples rejected, '
            f'{summary.decode_errors} undecodable, {summary.elapsed_s:.1f} s -> {summary.bag}')


def bag_outcome(summary) -> Outcome:
    """OK, or PARTIAL when the run has problems.

    The problems of :func:`~ergorow_ros.offline.process.summary_problems`: damage, unused
    topics, undecodable messages, missing forces, NaN torques.
    """
    from ergorow_ros.offline.process import summary_problems

    return Outcome.PARTIAL if summary_problems(summary) else Outcome.OK


def process_one(bag: str, out_dir: str, options: dict) -> BagOutcome:
    """Process ``bag`` into ``out_dir`` (in a worker); an error is an UNUSABLE outcome."""
    from ergorow_ros.errors import ErgorowError
    from ergorow_ros.offline.process import process_bag

    try:
        summary = process_bag(bag, out_dir, progress=False, keep_results=False, **options)
    except (ErgorowError, OSError, ValueError) as err:
        return BagOutcome(bag, Outcome.UNUSABLE, f'unusable: {type(err).__name__}: {err}')
    from ergorow_ros.offline.process import summary_problems

    return BagOutcome(bag, bag_outcome(summary), summary_line(summary),
                      tuple(summary_problems(summary)))


def bag_names(bags: Sequence[str]) -> list[str]:
    """The output name of each bag (its directory or file name without ``.mcap``)."""
    return [Path(b).name.removesuffix('.mcap') for b in bags]


def process_many(bags: Sequence[str], out_dir: str, jobs: int, options: dict,
                 progress: bool = True) -> list[BagOutcome]:
    """Process ``bags`` with ``jobs`` worker processes; outcomes in the order of ``bags``.

    ``options`` are keyword arguments of ``process_bag`` (config, rerun, compression, ...);
    they must pickle. Bags whose output names collide are refused before any work starts.
    """
    names = bag_names(bags)
    seen: dict[str, str] = {}
    for bag, name in zip(bags, names, strict=True):
        if name in seen:
            from ergorow_ros.errors import ParameterError

            raise ParameterError('bags', [seen[name], bag],
                                 f'both write {out_dir}/{name}; give bags distinct names')
        seen[name] = bag
    results: dict[str, BagOutcome] = {}
    bar = tqdm(total=len(bags), unit='bag', disable=not progress, desc='ergorow process')
    context = multiprocessing.get_context('spawn')
    with ProcessPoolExecutor(max_workers=jobs, mp_context=context) as pool:
        futures = {pool.submit(process_one, bag, out_dir, options): bag for bag in bags}
        for future in as_completed(futures):
            bag = futures[future]
            try:
                done = future.result()
            except Exception as err:  # a worker that died (killed, out of memory)
                done = BagOutcome(bag, Outcome.UNUSABLE,
                                  f'unusable: worker failed: {type(err).__name__}: {err}')
            results[bag] = done
            tqdm.write(f'{done.outcome.name.lower():8s} {bag}: {done.line}')
            for problem in done.problems:
                tqdm.write(f'         problem: {problem}')
            bar.update(1)
    bar.close()
    return [results[bag] for bag in bags]
