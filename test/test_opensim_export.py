"""ergorow export-opensim checked by OpenSim 4.6 itself: the model, the solver and the tool.

* The model: loaded by OpenSim, its masses, centres of mass and inertias are the segment
  table's, and its joint points at random planar postures are our open-chain points.
* InverseDynamicsSolver in-process on our exact q, qd, qdd with the exported ExternalLoads:
  the generalised forces equal our Newton-Euler x-moments to 1e-6 relative (both arms, for
  the paper's table, de Leva and a YAML table), and without the loads they do not.
* InverseDynamicsTool on the exported files of a lab trial (C3D with noiseless sensors,
  imported, processed, exported): within 2 % of the peak of each joint (the tool
  differentiates the coordinates itself, by splines). With noisy sensors it is not: a
  finding, recorded with its numbers.
"""

from c3d_helpers import default_mapping, write_lab_c3d
import numpy as np
from opensim_helpers import load_model, osim, solver_moments, tool_moments
import pytest
import yaml

from ergorow_ros.cli import main
from ergorow_ros.errors import ParameterError
from ergorow_ros.lab.bag_results import bag_results
from ergorow_ros.lab.opensim_export import FILES, export_opensim, read_storage
from ergorow_ros.lab.opensim_model import OS_FROM_ERGOMETER
from ergorow_ros.model.dynamics import paper_torques
from ergorow_ros.model.newton_euler import NE_JOINTS, joint_loads
from ergorow_ros.model.open_chain import chain_state
from ergorow_ros.model.params import SegmentParams, load_params, paper_params
from ergorow_ros.model.scaling import de_leva_params
from ergorow_ros.stream.pipeline import PipelineConfig
from ergorow_ros.stream.results import Results
from ergorow_ros.synth import SynthConfig, exact_state, handle_force, seat_force

P = paper_params()
FIXED = ('--estimator', 'fixed')
"""The fixed 0.15 s window whose findings docs/lab.md records (the adaptive default
differentiates with other windows, chosen from the data)."""
ANISOTROPIC = SegmentParams(
    m=[6.1, 19.8, 7.8, 27.5, 3.8, 3.1], r=[0.24, 0.24, 0.055, 0.28, 0.16, 0.18],
    l=[0.42, 0.41, 0.14, 0.36, 0.27, 0.33],
    inertia=[0.07, 0.3, 0.05, 0.9, 0.021, 0.013, 0.016, 0.0095], g=9.80665, name='anisotropic')


def tables(tmp_path):
    path = tmp_path / 'segments.yaml'
    path.write_text(yaml.safe_dump(ANISOTROPIC.as_dict()))
    return {'paper': P, 'de_leva': de_leva_params(80.0, 1.85, 'male'),
            'yaml': load_params(path)}


def planar_motion(rng, n):
    """Random planar postures in rowing ranges, random rates, accelerations and forces."""
    low = np.radians([100, 20, 60, 60, 10, 0, 10, 0])
    high = np.radians([170, 80, 120, 120, 110, 0, 110, 0])
    q = rng.uniform(low, high, (n, 8))
    planar = np.array([1, 1, 1, 1, 1, 0, 1, 0], float)
    qd = rng.normal(0.0, 2.0, (n, 8)) * planar
    qdd = rng.normal(0.0, 20.0, (n, 8)) * planar
    return q, qd, qdd, rng.uniform(0, 800, n), rng.uniform(-1200, 0, n), rng.uniform(-200, 200, n)


def results_of(stamp_ns, q, qd, qdd, fs, fy, fz, p):
    moments = joint_loads(q, qd, qdd, fs, fy, fz, p).moments
    return Results(stamp_ns=np.asarray(stamp_ns, np.int64), q=q, qd=qd, qdd=qdd, seat_fz=fs,
                   handle_fy=fy, handle_fz=fz, torques=paper_torques(q, qd, qdd, fs, fy, fz, p),
                   moments=moments, flags=np.zeros(len(q), np.uint8))


def truth_results(p, strokes=1, rate_hz=100.0):
    cfg = SynthConfig(strokes=strokes, params=p)
    t = np.arange(int(cfg.duration_s * rate_hz)) / rate_hz
    q, qd, qdd = exact_state(t, cfg)
    fy, fz = handle_force(t, cfg)
    return results_of(1_000_000_000 + np.round(t * 1e9), q, qd, qdd, seat_force(t, cfg),
                      fy, fz, p)


def test_model_is_the_segment_table_and_its_points_are_ours(tmp_path):
    for name, p in tables(tmp_path).items():
        rng = np.random.default_rng(1)
        q, qd, qdd, fs, fy, fz = planar_motion(rng, 12)
        export_opensim(results_of(1_000_000_000 + np.arange(12) * 10_000_000, q, qd, qdd, fs,
                                  fy, fz, p), p, tmp_path / name, upsample=1)
        model, state = load_model(tmp_path / name, loads=False)
        assert model.getTotalMass(state) == pytest.approx(p.total_mass, rel=1e-12), name
        bodies = model.getBodySet()
        arm = bodies.get('upper_arm_r')
        assert arm.getMass() == pytest.approx(p.m[4] / 2, rel=1e-12)
        np.testing.assert_allclose(arm.getInertia().getMoments().to_numpy(),
                                   [p.inertia[5] / 2, p.inertia[5] / 2, p.inertia[4] / 2])
        np.testing.assert_allclose(bodies.get('thigh').getMassCenter().to_numpy(),
                                   [-p.r[1], 0, 0])
        coords = model.getCoordinateSet()
        points = chain_state(q, qd, qdd, p).points @ OS_FROM_ERGOMETER.T
        frames = {1: ('shank', (p.l[0], 0, 0)), 2: ('thigh', (-p.l[1], 0, 0)),
                  3: ('pelvis', (p.l[2], 0, 0)), 4: ('head_trunk', (p.l[3], 0, 0)),
                  5: ('upper_arm_l', (0, -p.l[4], 0)), 6: ('forearm_hand_r', (0, -p.l[5], 0))}
        from ergorow_ros.lab.opensim_model import COORDINATE_MAP, COORDINATES
        for i in range(len(q)):
            for k, c in enumerate(COORDINATES):
                coords.get(c).setValue(state, float((COORDINATE_MAP @ q[i])[k]), False)
            model.realizePosition(state)
            for row, (body, station) in frames.items():
                got = bodies.get(body).findStationLocationInGround(state, osim.Vec3(*station))
                np.testing.assert_allclose(got.to_numpy(), points[i, row], rtol=0, atol=1e-12,
                                           err_msg=f'{name}: point {row} in {body}')


@pytest.mark.parametrize('table', ['paper', 'de_leva', 'yaml'])
def test_solver_on_our_motion_equals_newton_euler(tmp_path, table):
    p = tables(tmp_path)[table]
    rng = np.random.default_rng(5)
    parts = [truth_results(p), None]
    q, qd, qdd, fs, fy, fz = planar_motion(rng, 25)
    start = int(parts[0].stamp_ns[-1]) + 10_000_000
    parts[1] = results_of(start + np.arange(25) * 10_000_000, q, qd, qdd, fs, fy, fz, p)
    res = Results.concatenate(parts)
    ex = export_opensim(res, p, tmp_path / 'out')
    assert len(ex.rows) == len(res)
    t = (res.stamp_ns - ex.t0_ns) * 1e-9
    got = solver_moments(tmp_path / 'out', t, res.q, res.qd, res.qdd)
    ours = res.moments[..., 0]
    # the loads reach OpenSim through 15-digit text and its splines (exact at the samples):
    # 1e-6 of each joint's peak is far above that rounding (measured about 1e-14)
    peak = np.abs(ours).max(0)
    for k, joint in enumerate(NE_JOINTS):
        np.testing.assert_allclose(got[:, k], ours[:, k], rtol=0, atol=1e-6 * peak[k],
                                   err_msg=f'{table}: {joint}')
    # the loads do enter: without them the moments are another matter
    bare = solver_moments(tmp_path / 'out', t, res.q, res.qd, res.qdd, loads=False)
    assert np.all(np.abs(bare - ours).max(0) > 0.1 * peak)


def worst_and_rms(tool, ours, edge=20):
    """Worst and RMS |tool - ours| per joint over the interior, as fractions of our peak.

    ``edge`` samples are left out at each end: a spline's end derivatives are free.
    """
    d = np.abs(tool[edge:-edge] - ours[edge:-edge])
    peak = np.abs(ours).max(0)
    return d.max(0) / peak, np.sqrt(np.mean(d ** 2, 0)) / peak


def test_tool_on_the_files_of_a_lab_trial(tmp_path, capsys):
    """C3D (noiseless sensors) -> import-c3d -> process -> export-opensim -> OpenSim's tool.

    The tool fits quintic splines to coordinates.mot and differentiates them; through the
    quintic of our q, qd, qdd between samples that recovers our rates and accelerations to
    spline accuracy: within 2 % of each joint's peak.
    """
    write_lab_c3d(tmp_path / 'trial.c3d', strokes=4)
    path = tmp_path / 'mapping.yaml'
    path.write_text(yaml.safe_dump(default_mapping()))
    for argv in (['import-c3d', str(tmp_path / 'trial.c3d'), '-o', str(tmp_path / 'bag'),
                  '--mapping', str(path)],
                 ['process', str(tmp_path / 'bag'), '-o', str(tmp_path / 'p'), '-q', '--no-rerun',
                  *FIXED],
                 ['export-opensim', str(tmp_path / 'p' / 'bag'), '-o', str(tmp_path / 'os'),
                  *FIXED]):
        assert main(argv) == 0, argv
    text = capsys.readouterr().out
    assert 'agree with this run' in text and 'setup_inverse_dynamics.xml' in text
    tool, ours = tool_moments(tmp_path / 'os')
    res = bag_results(tmp_path / 'p' / 'bag', PipelineConfig.offline()).results
    # ergorow_moments.sto holds 15 significant digits
    np.testing.assert_allclose(ours, res.moments[..., 0], rtol=1e-14, atol=1e-12)
    worst, rms = worst_and_rms(tool, ours)
    peak = np.abs(ours).max(0)
    print('\n'.join(f'{j:16s} ours {a:7.1f} opensim {b:7.1f} worst {c:.2%} rms {d:.2%}'
                    for j, a, b, c, d in zip(NE_JOINTS, peak, np.abs(tool).max(0), worst, rms)))
    assert np.all(worst <= 0.02)
    # through the samples alone OpenSim differentiates the smoothed q twice, which is not the
    # estimator's qdd: the sagittal joints move apart (docs/lab.md)
    assert main(['export-opensim', str(tmp_path / 'p' / 'bag'), '-o', str(tmp_path / 'os1'),
                 '--upsample', '1', *FIXED]) == 0
    worst1, _ = worst_and_rms(*tool_moments(tmp_path / 'os1'))
    assert np.all(worst1[:4] > 0.02)


def test_tool_on_noisy_sensors_is_a_finding(tmp_path):
    """The bundled scenario A (0.3 deg, 1 mm, 3 N noise): the tool does not reach 2 %.

    With noise the pipeline's q, qd, qdd are not the derivatives of one curve: each comes
    from its own local fit, and the value keeps noise that the acceleration estimate has
    filtered out. Differentiated twice by OpenSim (no low-pass), any curve through our q
    brings that noise back. Recorded here (docs/lab.md gives the numbers): the quintic
    through q, qd, qdd is far closer to our moments than the samples alone, and OpenSim's
    own 6 Hz low-pass closer still in RMS.
    """
    found = {}
    for name, extra in (('hermite', []), ('samples', ['--upsample', '1']),
                        ('lowpass', ['--lowpass-hz', '6'])):
        assert main(['export-opensim', 'bags/scenario_a', '-o', str(tmp_path / name),
                     *extra, *FIXED]) == 0
        found[name] = worst_and_rms(*tool_moments(tmp_path / name))
        print(name, 'worst', np.round(100 * found[name][0], 1), 'rms',
              np.round(100 * found[name][1], 1))
    sagittal = slice(0, 4)
    assert np.all(found['samples'][1][sagittal] > 2 * found['hermite'][1][sagittal])
    assert np.all(found['lowpass'][1][sagittal] < found['hermite'][1][sagittal])
    assert np.all(found['hermite'][1][sagittal] > 0.02)     # the finding: not within 2 %


def test_arms_out_of_the_plane_are_refused():
    res = truth_results(P)
    q = res.q.copy()
    q[:, 5] = 0.05
    flared = Results(**{**res.__dict__, 'q': q})
    with pytest.raises(ParameterError, match=r'^q6 .*planar arms'):
        export_opensim(flared, P, 'never-written')


def test_one_gap_free_run_is_exported(tmp_path):
    res = truth_results(P)
    keep = np.ones(len(res), bool)
    keep[60:70] = False                # 100 ms without samples: two runs, 60 and 160 rows
    cut = Results(**{k: (v[keep] if isinstance(v, np.ndarray) and len(v) == len(res) else v)
                     for k, v in res.__dict__.items()})
    ex = export_opensim(cut, P, tmp_path / 'a')
    assert len(ex.runs) == 2 and len(ex.rows) == len(res) - 70
    ex0 = export_opensim(cut, P, tmp_path / 'b', run=0)
    assert len(ex0.rows) == 60 and ex0.t0_ns == res.stamp_ns[0]
    _, coords = read_storage(tmp_path / 'b' / FILES['coordinates'])
    assert coords.shape == (59 * 10 + 1, 9)
    with pytest.raises(ParameterError, match='^run '):
        export_opensim(cut, P, tmp_path / 'c', run=2)
