"""``ergorow report BAG [BAG ...] -o DIR``: the paper's Figures 4-13 from recorded bags.

Each bag is run through the offline processor
(:func:`ergorow_ros.offline.process.process_bag`, into a temporary directory, no .rrd)
with the estimator of ``ergorow process``
(:meth:`~ergorow_ros.stream.pipeline.PipelineConfig.adaptive_offline`), which gives the
pipeline's :class:`Results` and the complete strokes. Every signal is resampled stroke by
stroke onto the paper's cycle axis (drive 0-40 %, recovery 40-100 %,
:func:`ergorow_ros.analytics.phase_profile`) and drawn as the mean over the complete
strokes with a +-1 SD band; the bags are overlaid where the paper overlays its A- and
B-cycles. ``DIR`` receives one file per figure (PNG, SVG or PDF:
``--format``), ``index.html`` (static, relative links) and ``summary.csv`` (per-stroke metrics
of every bag).

Beyond the paper, per bag a force curve (handle force against handle travel, stroke by
stroke, as on a PM5), a figure of per-stroke trends (one line per bag), and with several bags
(subjects or sessions) a comparison set: the mean force curves overlaid and the per-stroke
metrics of every bag side by side.

Besides the paper's figures, ``ne_vs_paper_<bag>.png`` sets the Newton-Euler net joint
moments (x components; shoulder and elbow summed over the two arms, as T5 and T7 are) beside
the paper torques of the same joints (docs/newton_euler.md, docs/paper_vs_newton_euler.md).

A bag that cannot be used (not a bag, joint states of another type, no complete stroke) is
left out with a warning on stderr and the exit code is 1; with none left, or an output
directory that cannot be written, 2 (docs/cli.md).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import csv
from dataclasses import replace
import html
from pathlib import Path
import re
import sys
import tempfile

import numpy as np

from ergorow_ros.errors import BagError, ParameterError
from ergorow_ros.model import paper_params
from ergorow_ros.offline.commands import HelpFormatter, add_input_options, input_config
from ergorow_ros.offline.process import output_dir, process_bag
from ergorow_ros.report.catalogue import (
    BagProfile,
    FigureEntry,
    bag_profile,
    paper_figures,
    stroke_figures,
)
from ergorow_ros.report.figures import FORMATS, save_figure
from ergorow_ros.stream.pipeline import PipelineConfig

SUMMARY_FIELDS = ('bag', 'stroke', 'catch_ns', 'finish_ns', 'end_ns', 'rate_spm', 'drive_s',
                  'recovery_s', 'ratio', 'drive_length_m', 'peak_force_n', 'mean_force_n',
                  'work_j', 'drive_power_w', 'stroke_power_w', 'peak_power_w')


def write_summary_csv(path: Path, bags: Sequence[BagProfile]) -> Path:
    """Per-stroke metrics of every bag, plus each load's signed peak (N m) and its phase (%)."""
    loads = list(dict.fromkeys(k for b in bags for s in b.strokes for k in s.peak_loads))
    header = [*SUMMARY_FIELDS, *(f'peak_{k}_nm' for k in loads),
              *(f'peak_{k}_phase_pct' for k in loads)]
    with path.open('w', newline='') as f:
        w = csv.writer(f)
        w.writerow(header)
        for b in bags:
            for s in b.strokes:
                w.writerow([b.label, s.index, s.catch_ns, s.finish_ns, s.end_ns,
                            *(f'{getattr(s, k):.6g}' for k in SUMMARY_FIELDS[5:]),
                            *(f'{s.peak_loads[k]:.6g}' if k in s.peak_loads else ''
                              for k in loads),
                            *(f'{s.peak_load_phase_pct[k]:.4g}' if k in s.peak_load_phase_pct
                              else '' for k in loads)])
    return path


_CSS = ('body{font-family:sans-serif;max-width:1400px;margin:1em auto;padding:0 1em;}'
        'figure{margin:2em 0;}img{max-width:100%;border:1px solid #ddd;}'
        'figcaption{max-width:60em;}table{border-collapse:collapse;}'
        'td,th{border:1px solid #ccc;padding:2px 8px;text-align:right;}')


SECTIONS = {'paper': "The paper's figures (Figures 4-13) and Newton-Euler",
            'strokes': 'Stroke by stroke: force curves and trends',
            'comparison': 'Comparison of the bags'}


def _figure_html(x: FigureEntry) -> str:
    e = html.escape
    if x.file.endswith('.pdf'):
        body = (f'<object data="{e(x.file)}" type="application/pdf" width="100%" '
                f'height="600"><a href="{e(x.file)}">{e(x.file)}</a></object>')
    else:
        body = f'<img src="{e(x.file)}" alt="{e(x.caption)}">'
    return (f'<figure id="{e(x.file)}">{body}<figcaption><b>{e(x.paper)}.</b> '
            f'{e(x.caption)} {e(x.note)}</figcaption></figure>')


def write_index(path: Path, bags: Sequence[BagProfile], entries: Sequence[FigureEntry],
                skipped: Sequence[str]) -> Path:
    """A static index.html: the bags, then the figures by section with caption and note."""
    e = html.escape
    rows = ''.join(
        f'<tr><td>{e(b.label)}</td><td>{e(str(b.path))}</td><td>{len(b.strokes)}</td>'
        f'<td>{np.mean([s.rate_spm for s in b.strokes]):.1f}</td>'
        f'<td>{np.mean([s.drive_s for s in b.strokes]):.2f}</td>'
        f'<td>{np.mean([s.peak_force_n for s in b.strokes]):.0f}</td></tr>' for b in bags)
    figs = ''.join(
        f'<h2>{e(title)}</h2>' + ''.join(_figure_html(x) for x in entries if x.section == key)
        for key, title in SECTIONS.items() if any(x.section == key for x in entries))
    listing = ''.join(f'<li><a href="#{e(x.file)}">{e(x.file)}</a> ({e(x.paper)})</li>'
                      for x in entries)
    missing = ''.join(f'<li>{e(s)}</li>' for s in skipped)
    path.write_text(
        '<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">'
        f'<title>ergorow report</title><style>{_CSS}</style></head><body>'
        '<h1>ergorow report</h1><p>Figures in the manner of Consiglieri &amp; Pires, Figures '
        '4-13: every curve is the mean over the complete strokes of a bag, the band ±1 SD, '
        'on the rowing cycle axis (drive 0-40 %, recovery 40-100 %, the boundary dashed).</p>'
        '<table><tr><th>bag</th><th>path</th><th>strokes</th><th>rate (spm)</th>'
        f'<th>drive (s)</th><th>peak pull (N)</th></tr>{rows}</table>'
        + (f'<p>Bags without a complete stroke (left out):</p><ul>{missing}</ul>'
           if skipped else '')
        + '<p>Per-stroke metrics: <a href="summary.csv">summary.csv</a>.</p>'
        f'<ul>{listing}</ul>{figs}</body></html>\n', encoding='utf-8')
    return path


def _labels(bags: Sequence[str], labels: Sequence[str] | None) -> list[str]:
    if labels is not None and len(labels) != len(bags):
        raise ParameterError('--label', list(labels),
                             f'must be given once per bag ({len(bags)} bags)')
    raw = labels or [Path(b).name.removesuffix('.mcap') or 'bag' for b in bags]
    out: list[str] = []
    for name in raw:
        slug = re.sub(r'[^A-Za-z0-9_.-]+', '_', name).strip('_') or 'bag'
        out.append(slug if slug not in out else f'{slug}_{len(out)}')
    return out


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``ergorow report``."""
    p = argparse.ArgumentParser(
        prog='ergorow report', formatter_class=HelpFormatter,
        description="Process bags offline and write figures in the manner of the paper's "
        'Figures 4-13 (stroke-normalised mean ± 1 SD), Newton-Euler vs paper torque '
        'figures, a force curve per bag, per-stroke trends, with several bags (subjects or '
        'sessions) a comparison set, index.html and summary.csv.')
    p.add_argument('bags', nargs='+', metavar='BAG', help='bag directories or .mcap files')
    p.add_argument('-o', '--output', required=True, help='output directory (created)')
    p.add_argument('--label', action='append', default=None,
                   help='legend label of a bag, once per bag in order (default: bag names)')
    add_input_options(p)
    p.add_argument('--format', choices=FORMATS, default='png',
                   help='file format of the figures (svg and pdf are vector files)')
    p.add_argument('--dpi', type=float, default=90.0,
                   help='resolution of PNG figures (and of the rasters in SVG/PDF), dpi '
                        '(dots per inch)')
    p.add_argument('--colors', type=int, default=128,
                   help='PNG palette size, colours (0 = full colour)')
    p.add_argument('-q', '--quiet', action='store_true', help='no progress bars')
    return p


def run_report(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``ergorow report`` (see the module docstring); returns the exit code."""
    args = build_parser().parse_args(argv)
    labels = _labels(args.bags, args.label)
    out = output_dir(args.output, args.bags)
    params = paper_params()
    config = PipelineConfig.adaptive_offline(inputs=input_config(args))  # as ergorow process
    bags, skipped = [], []
    for bag, label in zip(args.bags, labels, strict=True):
        with tempfile.TemporaryDirectory(prefix='ergorow-report-') as tmp:
            try:
                summary = process_bag(bag, tmp, config=config, params=params, rerun=False,
                                      progress=not args.quiet)
            except BagError as err:
                skipped.append(f'{bag}: {err.reason}')
                print(f'ergorow report: warning: {bag}: {err.reason}, left out',
                      file=sys.stderr)
                continue
        if not summary.strokes:
            skipped.append(f'{bag}: no complete stroke ({summary.partial_strokes} partial)')
            print(f'ergorow report: warning: {bag}: no complete stroke, left out',
                  file=sys.stderr)
            continue
        bags.append(bag_profile(label, Path(bag), summary.results, summary.strokes, params))
    if not bags:
        raise ParameterError('bags', list(args.bags), 'must contain a complete stroke')
    entries = []
    for entry, make in [*paper_figures(bags), *stroke_figures(bags)]:
        path = save_figure(make(), out / entry.file, args.format, args.dpi, args.colors)
        entries.append(replace(entry, file=path.name))
    write_summary_csv(out / 'summary.csv', bags)
    write_index(out / 'index.html', bags, entries, skipped)
    print(f'ergorow report: {len(entries)} figures, index.html and summary.csv in {out} '
          f'({", ".join(b.legend for b in bags)})')
    return 1 if skipped else 0
