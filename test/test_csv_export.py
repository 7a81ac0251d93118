"""ergorow export-csv: per-sample results for spreadsheets, read back with the csv module."""

import csv
import subprocess
import sys

import numpy as np
import pytest

from ergorow_ros.cli import main
from ergorow_ros.lab.bag_results import bag_results
from ergorow_ros.lab.csv_export import csv_columns, write_csv
from ergorow_ros.stream.results import Results


def read_csv(path):
    with open(path, newline='', encoding='utf-8') as f:
        rows = list(csv.reader(f))
    return rows[0], rows[1:]


def as_float(cell):
    return float(cell) if cell else np.nan


def test_export_csv_of_a_bag_holds_every_sample(tmp_path, capsys):
    assert main(['export-csv', 'bags/scenario_a', '-o', str(tmp_path / 'a.csv')]) == 0
    assert 'wrote' in capsys.readouterr().out
    header, rows = read_csv(tmp_path / 'a.csv')
    assert header == csv_columns()
    assert header[:3] == ['stamp_ns', 'time_s', 'q1_rad'] and 'ne_lumbar_x_nm' in header
    res = bag_results('bags/scenario_a').results
    assert len(rows) == len(res)
    col = {name: i for i, name in enumerate(header)}
    np.testing.assert_array_equal([int(r[0]) for r in rows], res.stamp_ns)
    table = np.array([[as_float(c) for c in r] for r in rows])
    # 12 significant digits in the file: relative 5e-12 of each value
    for name, want in (('q3_rad', res.q[:, 2]), ('qd5_rad_s', res.qd[:, 4]),
                       ('qdd7_rad_s2', res.qdd[:, 6]), ('handle_fy_n', res.handle_fy),
                       ('seat_fz_n', res.seat_fz), ('T4_thoracolumbar_x_nm', res.torques[:, 3]),
                       ('ne_hip_x_nm', res.moments[:, 2, 0]),
                       ('ne_elbow_left_z_nm', res.moments[:, 7, 2])):
        np.testing.assert_allclose(table[:, col[name]], want, rtol=5e-12, atol=1e-300,
                                   err_msg=name)
    np.testing.assert_allclose(table[:, 1], (res.stamp_ns - res.stamp_ns[0]) * 1e-9, atol=1e-9)


def test_missing_values_are_empty_cells(tmp_path):
    n = 3
    z8 = np.zeros((n, 8))
    torques = z8.copy()
    torques[1, :3] = np.nan                      # a seat stall: T1..T3 unknown
    res = Results(np.array([1, 2, 3]) * 10_000_000, z8, z8, z8, np.array([1.0, np.nan, 1.0]),
                  np.zeros(n), np.zeros(n), torques, np.zeros((n, 8, 3)),
                  np.array([0, 2, 0], np.uint8))
    header, rows = read_csv(write_csv(res, tmp_path / 'b.csv'))
    assert rows[1][header.index('seat_fz_n')] == ''
    assert rows[1][header.index('T1_ankle_x_nm')] == '' and rows[1][header.index('flags')] == '2'
    assert rows[0][header.index('T1_ankle_x_nm')] == '0'


def test_an_output_bag_processed_otherwise_is_reported(tmp_path, capsys):
    assert main(['process', 'bags/scenario_b', '-o', str(tmp_path / 'p'), '-q', '--no-rerun',
                 '--window-s', '0.2']) == 0
    capsys.readouterr()
    out_bag = tmp_path / 'p' / 'scenario_b'
    assert main(['export-csv', str(out_bag), '-o', str(tmp_path / 'c.csv')]) == 0
    text = capsys.readouterr().out
    assert 'kinematics/filtered differ from this run' in text
    assert main(['export-csv', str(out_bag), '-o', str(tmp_path / 'd.csv'),
                 '--window-s', '0.2']) == 0
    text = capsys.readouterr().out
    assert 'kinematics/filtered agree with this run' in text
    assert 'joint_moments agree with this run' in text


@pytest.mark.parametrize('command', ['import-c3d', 'export-opensim', 'export-csv'])
def test_lab_command_help_gives_defaults_and_units(command, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main([command, '--help'])
    assert exit_info.value.code == 0
    text = capsys.readouterr().out
    assert 'default' in text and 'in kg' in text and 'in m' in text


def test_the_runtime_never_imports_opensim():
    """OpenSim is a test dependency only: the lab modules and the CLI work without it."""
    code = ('import sys\n'
            'import ergorow_ros.cli, ergorow_ros.lab.commands, ergorow_ros.lab.opensim_export\n'
            'import ergorow_ros.lab.c3d_import, ergorow_ros.lab.csv_export\n'
            'from ergorow_ros.lab import commands\n'
            'commands.import_c3d_parser(), commands.export_opensim_parser()\n'
            'commands.export_csv_parser(), ergorow_ros.cli.build_parser()\n'
            "print('opensim' in sys.modules)")
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == 'False'
