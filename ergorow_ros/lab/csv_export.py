"""Per-sample results as CSV for spreadsheet users: ``ergorow export-csv BAG -o FILE.csv``.

One header row, then one row per kinematic sample; units in the column names, SI, radians:

* ``stamp_ns`` (sensor stamp, ns since the epoch), ``time_s`` (from the first row);
* ``q1_rad .. q8_rad``, ``qd1_rad_s .. qd8_rad_s``, ``qdd1_rad_s2 .. qdd8_rad_s2``: the
  filtered generalised coordinates, rates and accelerations;
* ``seat_fz_n``, ``handle_fy_n``, ``handle_fz_n``: the filtered forces at the kinematic
  stamps (handle: the rower's force on the handle, pull = -y, DESIGN.md section 1);
* ``T1_<name>_nm .. T8_<name>_nm``: the paper torques (equation 5);
* ``ne_<joint>_<axis>_nm``: the Newton-Euler joint moments, frame ``ergometer``;
* ``flags``: the synchroniser's bits (1 handle stalled, 2 seat stalled, 4 handle missing,
  8 seat missing).

A missing value (a stalled force stream) is an empty cell. Numbers have 12 significant
digits. The per-stroke summary is ``ergorow report``'s ``summary.csv``.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from ergorow_ros.model.dynamics import TORQUE_NAMES
from ergorow_ros.msgs.outputs import MOMENT_NAMES
from ergorow_ros.stream.results import Results


def csv_columns(has_moments: bool = True) -> list[str]:
    """The header row."""
    cols = ['stamp_ns', 'time_s']
    cols += [f'q{k}_rad' for k in range(1, 9)] + [f'qd{k}_rad_s' for k in range(1, 9)]
    cols += [f'qdd{k}_rad_s2' for k in range(1, 9)]
    cols += ['seat_fz_n', 'handle_fy_n', 'handle_fz_n']
    cols += [f'T{k}_{name}_nm' for k, name in enumerate(TORQUE_NAMES, start=1)]
    if has_moments:
        cols += [f'ne_{name}_nm' for name in MOMENT_NAMES]
    return [*cols, 'flags']


def _cell(v: float) -> str:
    return f'{v:.12g}' if np.isfinite(v) else ''


def write_csv(results: Results, path: str | Path) -> Path:
    """Write ``results`` to ``path`` (see the module docstring) and return it."""
    path = Path(path)
    has_moments = results.moments.shape[1:] == (8, 3)
    n = len(results)
    t0 = int(results.stamp_ns[0]) if n else 0
    values = [results.q, results.qd, results.qdd, results.seat_fz[:, None],
              results.handle_fy[:, None], results.handle_fz[:, None], results.torques]
    if has_moments:
        values.append(results.moments.reshape(n, 24))
    table = np.concatenate(values, axis=1) if n else np.zeros((0, 1))
    flags = results.flags if len(results.flags) == n else np.zeros(n, dtype=np.uint8)
    with open(path, 'w', newline='', encoding='utf-8') as f:
        writer = csv.writer(f)
        writer.writerow(csv_columns(has_moments))
        for k in range(n):
            stamp = int(results.stamp_ns[k])
            writer.writerow([stamp, f'{(stamp - t0) * 1e-9:.9f}',
                             *(_cell(v) for v in table[k]), int(flags[k])])
    return path
