"""ergorow import-c3d: real C3D files written with ezc3d from a known motion, real bags back.

The C3D files hold the open-chain joint points of the synthesiser's exact motion as markers
(set off laterally) and the forces as calibrated analog channels (handle chain tension and
seat in volts, the vertical handle force in N); see ``c3d_helpers.py``.
"""

from pathlib import Path

from c3d_helpers import HANDLE_GAIN, default_mapping, write_lab_c3d
import numpy as np
import pytest
import yaml

from ergorow_ros.bag import BagReader
from ergorow_ros.cli import main
from ergorow_ros.errors import C3DError, ParameterError
from ergorow_ros.lab.c3d_import import DEFAULT_START_NS, import_c3d
from ergorow_ros.lab.c3d_mapping import default_mapping_path, load_mapping, mapping_from_dict
from ergorow_ros.model.dynamics import paper_torques
from ergorow_ros.model.newton_euler import joint_loads
from ergorow_ros.model.params import paper_params
from ergorow_ros.msgs import convert
from ergorow_ros.offline.process import process_bag
from ergorow_ros.stream.pipeline import Pipeline, PipelineConfig
from ergorow_ros.synth import SynthConfig, exact_state, handle_force, seat_force, synthesize

P = paper_params()
EPS32 = np.finfo(np.float32).eps
# C3D stores points and analog values as float32 (rounding to half an ulp, 6e-8 relative).
# A marker at most 1.2 m from the lab origin is off by at most sqrt(3) * 0.6e-7 * 1.2 m =
# 1.2e-7 m, a segment vector by twice that, and its angle by that over the shortest marker
# line (the pelvis, 0.2 m): 1.25e-6 rad. Forces: |value| * gain * eps/2 with at most 5 V
# (or 100 N) stored, 250-400 N/V: 1.2e-4 N.
Q_TOL = 2 * np.sqrt(3) * 0.5 * EPS32 * 1.2 / 0.2
F_TOL = 0.5 * EPS32 * 5.0 * 400.0


def read_bag(path):
    """Joint states (stamps, names, q) and wrenches (stamps, frames, forces) of a bag."""
    out = {}
    for msg in BagReader(path).messages():
        m = convert.decode(msg.data, msg.msgtype)
        if msg.topic.endswith('joint_states'):
            out.setdefault(msg.topic, []).append(convert.joint_state_fields(m))
        else:
            out.setdefault(msg.topic, []).append(convert.wrench_fields(m))
    return out


def joint_array(rows):
    return (np.array([r[0] for r in rows]), rows[0][1], np.array([r[2] for r in rows]))


def mapping_file(tmp_path, data, name='mapping.yaml'):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def test_default_mapping_file_loads():
    m = load_mapping(default_mapping_path())
    assert m.units == 'auto' and set(m.forces) == {'handle_fy', 'handle_fz', 'seat_fz'}
    assert m.forces['handle_fy'].sign == -1   # a chain load cell reads tension positive
    assert 'HDL_R' in m.markers


def test_noiseless_c3d_gives_the_motion_and_forces_of_the_truth(tmp_path):
    lab = write_lab_c3d(tmp_path / 'a.c3d')
    summary = import_c3d(tmp_path / 'a.c3d', tmp_path / 'bag', mapping_from_dict(lab.mapping))
    bag = read_bag(tmp_path / 'bag')
    assert set(bag) == {'/joint_states', '/handle/wrench', '/seat/wrench'}
    stamps, names, q = joint_array(bag['/joint_states'])
    assert names == tuple(f'q{k}' for k in range(1, 9))
    np.testing.assert_array_equal(stamps, DEFAULT_START_NS + np.round(lab.t * 1e9).astype(int))
    np.testing.assert_allclose(q, lab.q, rtol=0, atol=Q_TOL, err_msg='q from the markers')
    assert np.all(q[:, [5, 7]] == 0.0)   # planar arms: the sagittal projection has no azimuth
    for topic, want in (('/handle/wrench', np.stack([0 * lab.handle_fy, lab.handle_fy,
                                                     lab.handle_fz], 1)),
                        ('/seat/wrench', np.stack([0 * lab.seat_fz, 0 * lab.seat_fz,
                                                   lab.seat_fz], 1))):
        rows = bag[topic]
        assert {r[1] for r in rows} == {'ergometer'}
        np.testing.assert_array_equal([r[0] for r in rows],
                                      DEFAULT_START_NS + np.round(lab.analog_t * 1e9))
        np.testing.assert_allclose([r[2] for r in rows], want, rtol=0, atol=F_TOL,
                                   err_msg=topic)
    # the checks of the summary: lengths and the hand are the model's (float32 rounding)
    for name, length in summary.data.lengths.items():
        assert length == pytest.approx(summary.table_lengths[name], abs=1e-6), name
    assert summary.hip_residual_m < 1e-6 and summary.reach_residual_m < 1e-6
    assert summary.warnings == [] and summary.data.dropouts == {}


def test_metres_and_millimetres_give_the_same_coordinates(tmp_path):
    lab = write_lab_c3d(tmp_path / 'mm.c3d', units='mm', strokes=1)
    write_lab_c3d(tmp_path / 'm.c3d', units='m', strokes=1)
    mapping = mapping_from_dict(lab.mapping)
    mm = import_c3d(tmp_path / 'mm.c3d', tmp_path / 'bag_mm', mapping)
    m = import_c3d(tmp_path / 'm.c3d', tmp_path / 'bag_m', mapping)
    assert mm.data.units.startswith('mm') and m.data.units.startswith('m ')
    np.testing.assert_allclose(m.data.q, mm.data.q, rtol=0, atol=2 * Q_TOL)
    np.testing.assert_allclose(m.data.handle, mm.data.handle, rtol=0, atol=1e-6)
    assert m.data.lengths['trunk'] == pytest.approx(P.l[3], abs=1e-6)
    # a file in metres read as millimetres: the angles survive, the check says why not
    wrong = import_c3d(tmp_path / 'm.c3d', tmp_path / 'bag_wrong',
                       mapping_from_dict({**lab.mapping, 'units': 'mm'}))
    assert any('check the units' in w for w in wrong.warnings)


def test_a_lab_with_y_up_and_x_towards_the_flywheel(tmp_path):
    # lab X = ergometer y (forwards), lab Y = z (up), lab Z = x (right): p_lab = B p_erg
    B = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    lab = write_lab_c3d(tmp_path / 'yup.c3d', strokes=1, lab_from_ergometer=B)
    axes = {'x': '+Z', 'y': '+X', 'z': '+Y'}
    got = import_c3d(tmp_path / 'yup.c3d', tmp_path / 'bag',
                     mapping_from_dict({**lab.mapping, 'axes': axes}))
    np.testing.assert_allclose(got.data.q, lab.q, rtol=0, atol=Q_TOL)
    # the same file read with the default axes is another motion: the axes matter
    wrong = import_c3d(tmp_path / 'yup.c3d', tmp_path / 'bag2', mapping_from_dict(lab.mapping))
    assert np.nanmax(np.abs(wrong.data.q - lab.q)) > 0.5


@pytest.mark.parametrize('axes, field', [({'x': '+X', 'y': '+Y', 'z': '-Z'}, 'axes'),
                                         ({'x': '+X', 'y': '+X', 'z': '+Z'}, 'axes'),
                                         ({'x': 'X', 'y': '+Q', 'z': '+Z'}, 'axes.y')])
def test_axes_must_be_a_rotation(axes, field):
    with pytest.raises(ParameterError, match=rf'^{field} '):
        mapping_from_dict({**default_mapping(), 'axes': axes})


def test_missing_marker_and_channel_are_named(tmp_path, capsys):
    lab = write_lab_c3d(tmp_path / 'a.c3d', strokes=1)
    data = default_mapping()
    data['segments']['shank'] = {'from': 'RANK', 'to': 'RKNEE'}
    with pytest.raises(C3DError, match=r"marker 'RKNEE' \(segments.shank.to\) is not in the "
                       r"C3D; its markers are \['RANK', 'RKNE'"):
        import_c3d(tmp_path / 'a.c3d', tmp_path / 'bag', mapping_from_dict(data))
    data = default_mapping()
    data['forces']['seat_fz']['channel'] = 'Fz_seat'
    path = mapping_file(tmp_path, data)
    code = main(['import-c3d', str(tmp_path / 'a.c3d'), '-o', str(tmp_path / 'bag2'),
                 '--mapping', str(path)])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "analog channel 'Fz_seat' (forces.seat_fz) is not in the C3D" in err
    assert "['HANDLE_F', 'HANDLE_FZ', 'SEAT_FZ']" in err
    assert not (tmp_path / 'bag2').exists()
    assert lab.q.shape[1] == 8


def test_stamps_count_from_the_first_frame_and_the_start_time(tmp_path):
    lab = write_lab_c3d(tmp_path / 'a.c3d', strokes=1, first_frame=250)
    got = import_c3d(tmp_path / 'a.c3d', tmp_path / 'bag', mapping_from_dict(lab.mapping),
                     start_ns=1_765_000_000_000_000_000)
    start = 1_765_000_000_000_000_000 + 2_500_000_000       # frame 250 at 100 Hz
    np.testing.assert_array_equal(got.data.stamp_ns[:3], start + np.array([0, 1, 2]) * 10**7)
    np.testing.assert_array_equal(got.data.analog_stamp_ns[:3], start + np.arange(3) * 10**6)
    assert got.data.dropouts == {}
    with pytest.raises(C3DError, match='start stamp must be positive'):
        import_c3d(tmp_path / 'a.c3d', tmp_path / 'bag2', mapping_from_dict(lab.mapping),
                   start_ns=0)


def test_labels_with_a_subject_prefix_match(tmp_path):
    names = ['Rower:' + n for n in ('RANK', 'RKNE', 'RGTR', 'L1', 'RSHO', 'RELB', 'HDL_R',
                                    'HDL_L')]
    lab = write_lab_c3d(tmp_path / 'a.c3d', strokes=1, labels=names)
    got = import_c3d(tmp_path / 'a.c3d', tmp_path / 'bag', mapping_from_dict(lab.mapping))
    np.testing.assert_allclose(got.data.q, lab.q, rtol=0, atol=Q_TOL)


@pytest.mark.parametrize('edit, field', [
    (lambda d: d['forces']['handle_fy'].update(sign=2), 'forces.handle_fy.sign'),
    (lambda d: d['forces']['seat_fz'].update(scale=-400.0), 'forces.seat_fz.scale'),
    (lambda d: d['forces'].pop('seat_fz'), 'forces.seat_fz.channel'),
    (lambda d: d['segments'].pop('trunk'), 'segments.trunk'),
    (lambda d: d['segments'].update(neck={'from': 'A', 'to': 'B'}), 'segments'),
    (lambda d: d.pop('handle'), 'handle'),
    (lambda d: d.update(units='inch'), 'units'),
    (lambda d: d['segments']['pelvis'].update(offset_deg='ten'), 'segments.pelvis.offset_deg'),
])
def test_mapping_errors_name_the_field(edit, field):
    data = default_mapping()
    edit(data)
    with pytest.raises(ParameterError, match=rf'^{field} '):
        mapping_from_dict(data)


def test_without_a_vertical_handle_channel_the_force_is_zero_and_said(tmp_path):
    lab = write_lab_c3d(tmp_path / 'a.c3d', strokes=1)
    data = default_mapping()
    del data['forces']['handle_fz']
    got = import_c3d(tmp_path / 'a.c3d', tmp_path / 'bag', mapping_from_dict(data))
    assert np.all(got.data.handle_fz == 0.0)
    assert any('vertical handle force is 0 N' in line for line in got.lines())
    assert lab.handle_fz.any()


def test_a_handle_sign_that_looks_wrong_is_warned(tmp_path):
    lab = write_lab_c3d(tmp_path / 'a.c3d', strokes=1)
    data = default_mapping()
    data['forces']['handle_fy']['sign'] = 1
    got = import_c3d(tmp_path / 'a.c3d', tmp_path / 'bag', mapping_from_dict(data))
    assert any('forces.handle_fy.sign' in w for w in got.warnings)
    assert got.data.handle_fy.max() == pytest.approx(-lab.handle_fy.min(), abs=1.0)


def test_marker_dropouts_are_gaps_never_interpolated(tmp_path):
    # RKNE lost for 6 frames (60 ms > 3 periods: a gap that resets the estimator), RELB
    # written as (0, 0, 0) for 2 frames (bridged by the fit over the remaining stamps)
    lab = write_lab_c3d(tmp_path / 'a.c3d', strokes=2, dropouts=[('RKNE', 150, 6)],
                        zero_dropouts=[('RELB', 300, 2)])
    summary = import_c3d(tmp_path / 'a.c3d', tmp_path / 'bag', mapping_from_dict(lab.mapping))
    drops = summary.data.dropouts
    assert set(drops) == {'RKNE', 'RELB'}
    assert (drops['RKNE'].frames, drops['RKNE'].longest_frames) == (6, 6)
    assert drops['RKNE'].first_s == pytest.approx(1.5)
    assert drops['RELB'].frames == 2
    text = '\n'.join(summary.lines())
    assert 'marker RKNE missing in 6 frames' in text and 'never interpolated' in text
    stamps, _, q = joint_array(read_bag(tmp_path / 'bag')['/joint_states'])
    missing = np.zeros(len(stamps), bool)
    missing[150:156] = missing[300:302] = True
    assert len(stamps) == len(lab.t)                     # every frame is written ...
    assert np.all(np.isnan(q[missing])) and np.all(np.isfinite(q[~missing]))  # ... as NaN
    # the fixed 0.15 s window, whose rows lost at the ends and at the gap the 90 % below
    # counts (the adaptive default starts at 0.3 s windows on a recording this short)
    out = process_bag(tmp_path / 'bag', tmp_path / 'out', config=PipelineConfig.offline(),
                      rerun=False, progress=False)
    joints = out.diagnostics['joint_states']
    assert joints['rejected.nonfinite'] == 8 and joints['gaps'] == 1
    assert not np.isin(out.results.stamp_ns, stamps[missing]).any()
    gap = (out.results.stamp_ns > stamps[149]) & (out.results.stamp_ns < stamps[156])
    assert not gap.any()
    assert len(out.results) > 0.9 * len(stamps)


def _errors(stamp_ns, res, t0_ns, cfg, edge_s=0.5):
    """RMS errors vs the exact truth (paper torques, NE x-moments) over interior samples."""
    t = (stamp_ns - t0_ns) * 1e-9
    keep = (t > edge_s) & (t < cfg.duration_s - edge_s) & np.isfinite(res.torques).all(1)
    t = t[keep]
    q, qd, qdd = exact_state(t, cfg)
    fy, fz = handle_force(t, cfg)
    fs = seat_force(t, cfg)
    torques = paper_torques(q, qd, qdd, fs, fy, fz, P)
    moments = joint_loads(q, qd, qdd, fs, fy, fz, P).moments[..., 0]
    rms = lambda a, b: np.sqrt(np.mean((a - b) ** 2, axis=0))  # noqa: E731
    return (rms(res.torques[keep], torques), rms(res.moments[keep][..., 0], moments),
            np.abs(moments).max(0))


def test_round_trip_with_noise_is_as_accurate_as_the_synthetic_sensors(tmp_path, capsys):
    """Markers with 0.5 mm noise and forces with 3 N noise, through the CLI.

    The estimator's accuracy on this motion is what the pipeline achieves on the
    synthesiser's standard sensors (0.3 deg angle noise, 1 mm handle noise, 3 N force
    noise: the bundled bags). With 0.5 mm markers every segment angle carries at most
    sqrt(2) * 0.5 mm / 0.2 m = 0.2 deg of noise, so the C3D route must do as well. Margin
    25 %: the noise enters differently (the synthesiser's arms are reconstructed from the
    handle and elbow angle, the C3D's are measured), so only the order is fixed.
    """
    strokes = 6
    write_lab_c3d(tmp_path / 'trial.c3d', strokes=strokes, marker_noise_m=0.0005,
                  force_noise_n=3.0, seed=3)
    path = mapping_file(tmp_path, default_mapping())
    assert main(['import-c3d', str(tmp_path / 'trial.c3d'), '-o', str(tmp_path / 'bag'),
                 '--mapping', str(path)]) == 0
    assert 'wrote' in capsys.readouterr().out
    assert main(['process', str(tmp_path / 'bag'), '-o', str(tmp_path / 'out'), '-q',
                 '--no-rerun']) == 0
    out = process_bag(tmp_path / 'bag', tmp_path / 'out2', rerun=False, progress=False)
    cfg = SynthConfig(strokes=strokes)
    c3d_t, c3d_m, peak = _errors(out.results.stamp_ns, out.results, DEFAULT_START_NS, cfg)

    s = synthesize(SynthConfig(strokes=strokes, seed=3))
    pipe = Pipeline(PipelineConfig.offline())
    pipe.push_joint_states(s.joint_stamp_ns, s.joint_names, s.joint_position)
    z = np.zeros_like(s.handle_fy)
    pipe.push_handle(s.handle_stamp_ns, 'ergometer', np.stack([z, s.handle_fy, s.handle_fz], 1))
    zs = np.zeros_like(s.seat_fz)
    pipe.push_seat(s.seat_stamp_ns, 'ergometer', np.stack([zs, zs, s.seat_fz], 1))
    res = pipe.flush()
    syn_t, syn_m, _ = _errors(res.stamp_ns, res, cfg.start_ns, cfg)
    overall = lambda x: float(np.sqrt(np.mean(x ** 2)))  # noqa: E731
    print('c3d torques', np.round(c3d_t, 2), 'synth', np.round(syn_t, 2))
    print('c3d moments', np.round(c3d_m, 2), 'synth', np.round(syn_m, 2), 'peak', peak)
    assert overall(c3d_t) <= 1.25 * overall(syn_t)
    assert overall(c3d_m) <= 1.25 * overall(syn_m)
    moving = [0, 1, 2, 3, 4, 6]
    assert np.all(c3d_t[moving] <= 1.25 * syn_t[moving])
    assert np.all(c3d_m <= 1.25 * syn_m)
    assert HANDLE_GAIN > 0


def test_readme_lab_commands_run_as_written(tmp_path, monkeypatch, capsys):
    """The four commands of README.md's "Bring your lab data", on a C3D of this lab."""
    readme = (Path(__file__).resolve().parents[1] / 'README.md').read_text()
    block = readme.split('## Bring your lab data', 1)[1].split('\n\n')[2]
    commands = [line.split('#')[0].split() for line in block.splitlines()]
    assert [c[1] for c in commands] == ['import-c3d', 'process', 'export-opensim', 'export-csv']
    monkeypatch.chdir(tmp_path)
    write_lab_c3d(tmp_path / 'trial.c3d', strokes=2)
    mapping_file(tmp_path, default_mapping(), 'my_lab.yaml')
    for argv in commands:
        assert main(argv[1:]) == 0, argv
    capsys.readouterr()
    assert (tmp_path / 'trial_opensim' / 'rower.osim').is_file()
    assert (tmp_path / 'trial.csv').read_text().startswith('stamp_ns,time_s,q1_rad')
