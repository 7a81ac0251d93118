"""Print the OpenSim comparison tables of docs/lab.md (needs the test dependency ``opensim``).

1. InverseDynamicsSolver in-process on the exact q, qd, qdd of the synthetic scenario A
   (3 strokes at 100 Hz, Tables 1-2) with the exported loads;
2. InverseDynamicsTool on the exported files of a lab trial: a C3D of the same motion with
   noiseless sensors (100 Hz markers, 1 kHz analog), imported, processed, exported;
3. the same tool on the bundled noisy bag ``bags/scenario_a``.

Run ``.venv/bin/python tools/opensim_comparison.py`` from the repository root; the tests in
test/test_opensim_export.py assert the bounds the tables show.
"""

from __future__ import annotations

from pathlib import Path
import sys
import tempfile

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'test'))
sys.path.insert(0, str(ROOT))

from c3d_helpers import default_mapping, write_lab_c3d  # noqa: E402
from opensim_helpers import solver_moments, tool_moments  # noqa: E402
import yaml  # noqa: E402

from ergorow_ros.cli import main  # noqa: E402
from ergorow_ros.lab.opensim_export import export_opensim  # noqa: E402
from ergorow_ros.model.dynamics import paper_torques  # noqa: E402
from ergorow_ros.model.newton_euler import NE_JOINTS, joint_loads  # noqa: E402
from ergorow_ros.model.params import paper_params  # noqa: E402
from ergorow_ros.stream.results import Results  # noqa: E402
from ergorow_ros.synth import SynthConfig, exact_state, handle_force, seat_force  # noqa: E402

EDGE = 20
"""Samples left out at each end of the tool's runs (a spline's end derivatives are free)."""


def table(title: str, ours: np.ndarray, theirs: np.ndarray, edge: int = 0) -> str:
    """Markdown rows: joint, our peak, OpenSim's peak, worst difference (and of the peak)."""
    inner = slice(edge, len(ours) - edge)
    rows = [f'**{title}**', '',
            '| joint | our peak (N m) | OpenSim peak (N m) | worst difference (N m) | '
            'of our peak |', '|---|---|---|---|---|']
    for k, joint in enumerate(NE_JOINTS):
        peak = np.abs(ours[:, k]).max()
        worst = np.abs(ours[inner, k] - theirs[inner, k]).max()
        rows.append(f'| {joint} | {peak:.1f} | {np.abs(theirs[:, k]).max():.1f} | '
                    f'{worst:.2g} | {worst / peak:.1e} |')
    return '\n'.join(rows)


def main_tables() -> None:
    """Compute and print the three tables."""
    p = paper_params()
    cfg = SynthConfig(strokes=3)
    t = np.arange(int(cfg.duration_s * 100)) / 100
    q, qd, qdd = exact_state(t, cfg)
    fy, fz = handle_force(t, cfg)
    fs = seat_force(t, cfg)
    moments = joint_loads(q, qd, qdd, fs, fy, fz, p).moments
    res = Results(np.round(1e9 + t * 1e9).astype(np.int64), q, qd, qdd, fs, fy, fz,
                  paper_torques(q, qd, qdd, fs, fy, fz, p), moments,
                  np.zeros(len(t), np.uint8))
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        ex = export_opensim(res, p, tmp / 'exact')
        got = solver_moments(tmp / 'exact', (res.stamp_ns - ex.t0_ns) * 1e-9, q, qd, qdd)
        print(table('InverseDynamicsSolver, exact q, qd, qdd of scenario A', moments[..., 0],
                    got), end='\n\n')

        write_lab_c3d(tmp / 'trial.c3d', strokes=4)
        (tmp / 'mapping.yaml').write_text(yaml.safe_dump(default_mapping()))
        for argv in (['import-c3d', str(tmp / 'trial.c3d'), '-o', str(tmp / 'bag'),
                      '--mapping', str(tmp / 'mapping.yaml')],
                     ['export-opensim', str(tmp / 'bag'), '-o', str(tmp / 'trial')],
                     ['export-opensim', str(ROOT / 'bags' / 'scenario_a'), '-o',
                      str(tmp / 'noisy')]):
            assert main(argv) == 0
        tool, ours = tool_moments(tmp / 'trial')
        print(table('InverseDynamicsTool on the exported files of a C3D trial (noiseless '
                    'sensors)', ours, tool, EDGE), end='\n\n')
        tool, ours = tool_moments(tmp / 'noisy')
        print(table('InverseDynamicsTool on the exported files of bags/scenario_a (noisy '
                    'sensors)', ours, tool, EDGE))


if __name__ == '__main__':
    main_tables()
