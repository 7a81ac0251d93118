"""``ergorow report``: phase profiles against exact signals, files written, CLI errors."""

import csv
from html.parser import HTMLParser
from pathlib import Path

from matplotlib.image import imread
import numpy as np
import pytest

from ergorow_ros.analytics import Stroke
from ergorow_ros.cli import main
from ergorow_ros.errors import ParameterError
from ergorow_ros.model import paper_params
from ergorow_ros.model.newton_euler import joint_loads
from ergorow_ros.offline.synth_bag import write_synth_bag
from ergorow_ros.report.catalogue import NE_KEYS, bag_profile, paper_figures, stroke_signals
from ergorow_ros.report.figures import Curve, Panel, phase_figure, save_png
from ergorow_ros.report.report import run_report
from ergorow_ros.stream.results import Results
from ergorow_ros.synth import SynthConfig, handle_force, noiseless, seat_force, synthesize

P = paper_params()


def _truth_results(strokes=3, rate_hz=500.0, scenario='A'):
    cfg = noiseless(SynthConfig(scenario=scenario, strokes=strokes, kin_rate_hz=rate_hz))
    t = synthesize(cfg).truth
    loads = joint_loads(t.q, t.qd, t.qdd, t.seat_fz, t.handle_fy, t.handle_fz, P)
    res = Results(t.stamp_ns, t.q, t.qd, t.qdd, t.seat_fz, t.handle_fy, t.handle_fz,
                  t.torques, loads.moments)
    complete = [Stroke(i, int(t.catch_ns[i]), int(t.finish_ns[i]), int(t.catch_ns[i + 1]),
                       0.0, 0.0, int(t.catch_ns[i + 1])) for i in range(strokes - 1)]
    return cfg, t, loads, res, complete


def test_profiles_follow_the_exact_signals():
    cfg, t, loads, res, strokes = _truth_results()
    prof = bag_profile('A', Path('A'), res, strokes, P)
    p = prof.profile.phase_pct
    # t(p) of the paper's axis in s from the first catch: drive 0-40 %, recovery 40-100 %
    t_s = np.where(p <= 40.0, p / 40.0 * 0.4 * cfg.period_s,
                   0.4 * cfg.period_s + (p - 40.0) / 60.0 * 0.6 * cfg.period_s)
    fy, fz = handle_force(t_s, cfg)
    # linear interpolation of a 950 N bell at 2 ms steps: error below 0.1 N
    np.testing.assert_allclose(prof.mean('F7y'), fy, atol=0.1)
    np.testing.assert_allclose(prof.mean('F7z'), fz, atol=0.1)
    np.testing.assert_allclose(prof.mean('F_seat'), seat_force(t_s, cfg), atol=0.1)
    # identical strokes: spread only from interpolating at different sample offsets
    assert prof.std('F7y').max() < 0.1
    # angles in degrees: straight elbow at 10 %, y7(0) = 0.20 m (scenario A)
    assert prof.mean('elbow')[10] == pytest.approx(180.0, abs=1e-3)
    assert prof.mean('y7')[0] == pytest.approx(0.20, abs=2e-3)
    # per-stroke metrics: signed peaks of the paper torques and of the Newton-Euler moments,
    # each under its own name
    for m in prof.strokes:
        in_stroke = (t.stamp_ns >= m.catch_ns) & (t.stamp_ns <= m.end_ns)
        for name, x in (('ankle_x', t.torques[:, 0]), ('thoracolumbar_x', t.torques[:, 3]),
                        ('ne_ankle_x', loads.moments[:, 0, 0])):
            xs = x[in_stroke]
            assert m.peak_loads[name] == pytest.approx(xs[np.argmax(np.abs(xs))], abs=1.0)
    # Newton-Euler columns: arms summed = the model's own paper layout (T5, T7 slots)
    names, values = stroke_signals(res, P)
    layout = loads.paper_layout()
    np.testing.assert_allclose(values[:, names.index('ne_shoulder_x')], layout[:, 4], rtol=1e-12)
    np.testing.assert_allclose(values[:, names.index('ne_elbow_x')], layout[:, 6], rtol=1e-12)
    np.testing.assert_allclose(values[:, names.index('ne_lumbar_x')], loads.moments[:, 3, 0])


def test_figures_have_units_and_the_drive_boundary():
    bags = []
    for scenario in 'BA':                 # B first: the figure number follows h, not order
        _, _, _, res, strokes = _truth_results(strokes=2, rate_hz=200.0, scenario=scenario)
        bags.append(bag_profile(scenario, Path(scenario), res, strokes, P))
    entries = paper_figures(bags)
    files = [e.file for e, _ in entries]
    assert files[:7] == ['fig04_angles.png', 'fig05_elbow.png', 'fig06_handle_y7.png',
                         'fig07_arm_coordinates.png', 'fig08_seat_force.png',
                         'fig09_handle_forces.png', 'fig10_t6_t8.png']
    assert 'fig11_12_torques_A.png' in files and 'fig11_12_torques_B.png' in files
    assert [e.paper for e, _ in entries if e.file.startswith('fig11_12')] == [
        'Fig. 12 (B-cycle, h = 0.30 m)', 'Fig. 11 (A-cycle, h = 0.17 m)']
    assert 'fig13_torques_overlay.png' in files and 'ne_vs_paper_A.png' in files
    for entry, make in entries:
        fig = make()
        for ax in fig.axes:
            label = ax.get_ylabel()
            assert '(' in label and label.endswith(')'), (entry.file, label)
            assert ax.get_xlabel() == 'rowing cycle (%)'
            assert any(np.allclose(line.get_xdata(), 40.0) for line in ax.lines), entry.file
            assert ax.get_legend() is not None
        if entry.file in ('fig04_angles.png', 'fig05_elbow.png', 'fig07_arm_coordinates.png'):
            assert all('(deg)' in ax.get_ylabel() for ax in fig.axes)


def test_palette_png_keeps_the_picture(tmp_path):
    p = np.linspace(0.0, 100.0, 101)
    curves = tuple(Curve(f'c{k}', np.sin(p / 10 + k), 0.3 + 0 * p, color)
                   for k, color in enumerate(('#1f77b4', '#d62728', '#2ca02c')))
    fig = phase_figure(p, [Panel('(a)', 'x (m)', curves)], 'palette')
    full = imread(save_png(fig, tmp_path / 'full.png', 60, colors=0))[..., :3]
    pal = imread(save_png(fig, tmp_path / 'pal.png', 60, colors=64))[..., :3]
    assert full.shape == pal.shape
    assert len(np.unique(pal.reshape(-1, 3), axis=0)) <= 64
    assert np.abs(full - pal).mean() < 0.01                  # colour values in [0, 1]
    with pytest.raises(ParameterError, match='colors'):
        save_png(fig, tmp_path / 'x.png', 60, colors=300)


class _Links(HTMLParser):
    def __init__(self):
        super().__init__()
        self.refs = []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.refs += [a[k] for k in ('src', 'href') if k in a]


def test_report_end_to_end_through_the_cli(tmp_path):
    bag = write_synth_bag(synthesize(SynthConfig(scenario='B', strokes=4, seed=3)),
                          tmp_path / 'b4')
    out = tmp_path / 'report'
    assert main(['report', str(bag), '-o', str(out), '--label', 'B cycle', '--dpi', '40',
                 '-q']) == 0
    pngs = sorted(p.name for p in out.glob('*.png'))
    assert 'fig11_12_torques_B_cycle.png' in pngs and 'ne_vs_paper_B_cycle.png' in pngs
    for name in pngs:
        img = imread(out / name)
        assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100
    parser = _Links()
    parser.feed((out / 'index.html').read_text(encoding='utf-8'))
    files = {r for r in parser.refs if not r.startswith('#')}
    assert files == {*pngs, 'summary.csv'}                 # relative links, nothing external
    with (out / 'summary.csv').open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) >= 2 and {r['bag'] for r in rows} == {'B_cycle'}
    assert all(float(r['peak_force_n']) == pytest.approx(950.0, abs=15.0) for r in rows)
    # scenario B, truth: T4 -328, T5 -285, NE shoulder -376 N m (both arms; the handle's
    # reaction on the hands flexes the shoulders); per-stroke extremes of noisy signals
    # exceed those by the noise (measured -372 to -381 over seeds 3-5), the bands as wide
    # as before the sign was settled
    assert all(-400.0 < float(r['peak_thoracolumbar_x_nm']) < -300.0 for r in rows)
    assert all(-320.0 < float(r['peak_shoulder_x_nm']) < -270.0 for r in rows)
    assert all(-430.0 < float(r['peak_ne_shoulder_x_nm']) < -340.0 for r in rows)
    assert {f'peak_{k}_nm' for k in NE_KEYS} <= set(rows[0])


def test_labels_and_bags_without_strokes(tmp_path):
    with pytest.raises(ParameterError, match='--label'):
        run_report(['a', 'b', '-o', str(tmp_path), '--label', 'x'])
    with pytest.raises(SystemExit) as e:
        run_report(['--help'])
    assert e.value.code == 0
    short = write_synth_bag(synthesize(SynthConfig(strokes=1)), tmp_path / 'one')
    with pytest.raises(ParameterError, match='complete stroke'):
        run_report([str(short), '-o', str(tmp_path / 'r'), '-q'])


def test_stroke_figures_show_the_strokes_and_compare_the_bags():
    from ergorow_ros.report.catalogue import stroke_figures, stroke_metric

    bags = []
    for scenario in 'AB':
        _, t, _, res, strokes = _truth_results(strokes=3, rate_hz=200.0, scenario=scenario)
        bags.append(bag_profile(scenario, Path(scenario), res, strokes, P))
    entries = dict((e.file, (e, make)) for e, make in stroke_figures(bags))
    assert set(entries) == {'force_curve_A.png', 'force_curve_B.png', 'stroke_trends.png',
                            'compare_force_curves.png', 'compare_metrics.png'}
    assert {e.section for e, _ in entries.values()} == {'strokes', 'comparison'}
    fig = entries['force_curve_A.png'][1]()
    (ax,) = fig.axes
    assert ax.get_xlabel() == 'handle travel from the catch (m)'
    assert ax.get_ylabel() == 'handle force -F7y (N)'
    for line, (travel, pull) in zip(ax.lines, bags[0].force_curves, strict=False):
        np.testing.assert_array_equal(line.get_xdata(), travel)
        np.testing.assert_array_equal(line.get_ydata(), pull)
    assert max(line.get_ydata().max() for line in ax.lines) == pytest.approx(950.0, abs=1.0)
    trends = entries['stroke_trends.png'][1]()
    assert len(trends.axes) == 6
    for ax in trends.axes:
        assert ax.get_xlabel() == 'stroke' and ax.get_ylabel().endswith(')')
    work = trends.axes[1]
    np.testing.assert_allclose(work.lines[1].get_ydata(), [s.work_j for s in bags[1].strokes])
    lumbar = trends.axes[2]
    assert 'Newton-Euler' in lumbar.get_title()
    np.testing.assert_allclose(lumbar.lines[0].get_ydata(),
                               [stroke_metric(s, 'lumbar') for s in bags[0].strokes])
    assert all(v >= 0 for v in lumbar.lines[0].get_ydata())
    low, high = trends.axes[0].get_ylim()      # 950 N each stroke: no exaggerated zoom
    assert high - low >= 0.099 * 950
    bars = entries['compare_metrics.png'][1]()
    heights = [p.get_height() for p in bars.axes[0].patches]
    np.testing.assert_allclose(heights, [np.mean([s.peak_force_n for s in b.strokes])
                                         for b in bags])
    assert [t.get_text() for t in bars.axes[0].get_xticklabels()] == ['A', 'B']
    one = stroke_figures(bags[:1])
    assert [e.file for e, _ in one] == ['force_curve_A.png', 'stroke_trends.png']


@pytest.fixture(scope='module')
def two_bags(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('bags')
    return [write_synth_bag(synthesize(SynthConfig(scenario=s, strokes=3, seed=4)), tmp / s)
            for s in 'AB']


def test_report_svg_for_several_bags(two_bags, tmp_path):
    import xml.etree.ElementTree as ET

    out = tmp_path / 'svg'
    assert main(['report', *map(str, two_bags), '-o', str(out), '--format', 'svg', '-q']) == 0
    files = sorted(p.name for p in out.iterdir() if p.suffix == '.svg')
    assert not list(out.glob('*.png'))
    assert {'compare_force_curves.svg', 'compare_metrics.svg', 'stroke_trends.svg',
            'force_curve_A.svg', 'force_curve_B.svg', 'fig13_torques_overlay.svg'} <= set(files)
    for name in files:
        root = ET.parse(out / name).getroot()
        assert root.tag.endswith('svg'), name
        assert float(root.get('width').removesuffix('pt')) > 100
    parser = _Links()
    parser.feed((out / 'index.html').read_text(encoding='utf-8'))
    assert {r for r in parser.refs if not r.startswith('#')} == {*files, 'summary.csv'}
    text = (out / 'index.html').read_text(encoding='utf-8')
    assert 'Comparison of the bags' in text and 'Stroke by stroke' in text


def test_report_pdf_and_png_sizes(two_bags, tmp_path):
    out = tmp_path / 'pdf'
    assert main(['report', str(two_bags[0]), '-o', str(out), '--format', 'pdf', '-q']) == 0
    pdfs = sorted(out.glob('*.pdf'))
    assert 'force_curve_A.pdf' in {p.name for p in pdfs}
    assert not (out / 'compare_metrics.pdf').exists()      # one bag: nothing to compare
    for pdf in pdfs:
        data = pdf.read_bytes()
        assert data.startswith(b'%PDF-') and data.rstrip().endswith(b'%%EOF'), pdf.name
        assert data.count(b'/Type /Page\n') + data.count(b'/Type /Page ') >= 1, pdf.name
    out = tmp_path / 'png'
    assert main(['report', str(two_bags[1]), '-o', str(out), '--dpi', '50', '-q']) == 0
    from PIL import Image

    with Image.open(out / 'force_curve_B.png') as img:
        assert img.size == (round(7.0 * 50), round((4.4 + 0.7) * 50))
    with Image.open(out / 'stroke_trends.png') as img:
        assert img.size == (round(15.0 * 50), round((2 * 3.2 + 0.7) * 50))
