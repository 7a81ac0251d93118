"""Render the Rerun views and the rower/markers of a bag for docs/figures (run by hand).

    .venv/bin/python -m tools.screenshots [--bag bags/scenario_a] [--at 9.3] [--out docs/figures]

Rerun: the bag is processed (the pipeline of ``ergorow process``), its results up to
``--at`` s of the session are logged to an .rrd whose blueprint starts with the time cursor
following the newest data (so it rests at ``--at``), with the Session or the Strokes tab
active, and the native viewer renders it headless (Xvfb, Mesa's Vulkan driver) with
``rerun --screenshot-to``. Markers: the ``rower/markers`` MarkerArrays of the output bag are
decoded with mcap_ros2 (Foxglove's decoder library) and drawn with matplotlib as a 3D
panel following frame ``ergometer`` draws them (side view, last pose over a trail).
PNGs are reduced to a palette (Pillow) to stay small.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import shutil
import subprocess
import sys
import tempfile

import numpy as np
from PIL import Image

ROOT = Path(__file__).resolve().parents[1]


def quantize(src: Path, dst: Path, colors: int, width: int | None = None) -> Path:
    """A palette PNG of ``src`` (optionally scaled to ``width`` px)."""
    with Image.open(src) as img:
        img = img.convert('RGB')
        if width and img.width > width:
            img = img.resize((width, round(img.height * width / img.width)), Image.LANCZOS)
        img.quantize(colors, method=Image.Quantize.FASTOCTREE,
                     dither=Image.Dither.NONE).save(dst, optimize=True)
    return dst


def rerun_rrd(bag: Path, at_s: float, tab: str, path: Path) -> Path:
    """An .rrd of ``bag``'s results up to ``at_s`` s, the cursor following, ``tab`` active."""
    from ergorow_ros.offline.process import process_bag
    from ergorow_ros.stream.stroke_tracker import StrokeTracker
    from ergorow_ros.viz import RerunLogger, make_blueprint

    with tempfile.TemporaryDirectory() as tmp:
        summary = process_bag(bag, tmp, rerun=False, progress=False, marker_rate_hz=0)
    res = summary.results
    end = res.stamp_ns[0] + round(at_s * 1e9)
    part = res.take(res.stamp_ns <= end)
    from ergorow_ros.model import paper_params

    params = paper_params()
    tracker = StrokeTracker(params)
    tracker.push(part)
    with RerunLogger(rrd_path=path, recording_id=f'screenshot-{tab}',
                     blueprint=make_blueprint(active_tab=tab, follow=True)) as log:
        log.log_static(params)
        log.log_results(part)
        log.log_events([(e.stamp_ns, f'{e.kind} {e.stroke_index}') for e in tracker.events])
        log.log_strokes(tracker.summaries)
    return path


def screenshot(rrd: Path, png: Path, size: str) -> Path:
    """``rerun --screenshot-to`` under Xvfb (Vulkan on Mesa's llvmpipe), viewer on loopback."""
    rerun = str(Path(sys.executable).with_name('rerun'))
    env = {**os.environ, 'WINIT_X11_SCALE_FACTOR': '1'}
    subprocess.run(['xvfb-run', '-a', '-s', '-screen 0 2000x1400x24', rerun, '--bind',
                    '127.0.0.1', '--port', '0', '--renderer', 'vulkan', '--window-size', size,
                    '--screenshot-to', str(png), str(rrd)],
                   check=True, timeout=300, env=env, capture_output=True)
    return png


def _draw_markers(ax, markers, three_d: bool) -> None:
    """Draw one MarkerArray's markers as a 3D panel would (or side on, y-z)."""
    from matplotlib.patches import Rectangle

    def coords(points):
        xyz = np.array([[p.x, p.y, p.z] for p in points])
        return xyz.T if three_d else xyz[:, 1:].T

    for m in markers:
        rgba = (m.color.r, m.color.g, m.color.b, m.color.a)
        if m.type == 5:                                   # LINE_LIST, a colour per point
            pts = coords(m.points)
            for k in range(0, pts.shape[1], 2):
                c = m.colors[k]
                ax.plot(*pts[:, k:k + 2], color=(c.r, c.g, c.b), lw=4.5,
                        solid_capstyle='round', zorder=3)
        elif m.type == 7:                                 # SPHERE_LIST
            ax.scatter(*coords(m.points), s=22, color='0.15', zorder=4, depthshade=False) \
                if three_d else ax.scatter(*coords(m.points), s=22, color='0.15', zorder=4)
        elif m.type == 4:                                 # LINE_STRIP
            ax.plot(*coords(m.points), color=rgba, lw=2.5, zorder=2)
        elif m.type == 0:                                 # ARROW: start and end points
            a, b = coords(m.points).T
            if three_d:
                ax.quiver(*a, *(b - a), color=rgba, lw=2.2, arrow_length_ratio=0.25)
            else:
                ax.annotate('', tuple(b), tuple(a), zorder=5,
                            arrowprops={'arrowstyle': '-|>', 'color': rgba, 'lw': 2.2})
        elif m.type == 1:                                 # CUBE (the seat)
            c, sc = m.pose.position, m.scale
            if three_d:
                ax.bar3d(c.x - sc.x / 2, c.y - sc.y / 2, c.z - sc.z / 2, sc.x, sc.y, sc.z,
                         color=rgba, shade=True)
            else:
                ax.add_patch(Rectangle((c.y - sc.y / 2, c.z - sc.z / 2), sc.y, sc.z,
                                       color=rgba, zorder=2))
        elif m.type == 3:                                 # CYLINDER along x (the handle)
            c, length = m.pose.position, m.scale.z
            if three_d:
                ax.plot([c.x - length / 2, c.x + length / 2], [c.y, c.y], [c.z, c.z],
                        color='0.45', lw=5)
            else:
                ax.scatter([c.y], [c.z], s=90, color='0.6', edgecolor='k', zorder=6)


def markers_figure(bag: Path, png: Path, at_s: float) -> Path:
    """The rower/markers of ``bag`` decoded with mcap_ros2, drawn in 3D and side on.

    The pose shown is the one with the largest pull in the last stroke before ``at_s``.
    """
    from matplotlib.figure import Figure
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from ergorow_ros.offline.process import process_bag

    with tempfile.TemporaryDirectory() as tmp:
        summary = process_bag(bag, tmp, rerun=False, progress=False)
        arrays = []
        for file in sorted(summary.bag.glob('*.mcap')):
            with open(file, 'rb') as f:
                reader = make_reader(f, decoder_factories=[DecoderFactory()])
                for _, channel, _, msg in reader.iter_decoded_messages():
                    if channel.topic.endswith('rower/markers'):
                        arrays.append(msg)
    t0 = arrays[0].markers[0].header.stamp
    start = t0.sec + t0.nanosec * 1e-9

    def t(a):
        s = a.markers[0].header.stamp
        return s.sec + s.nanosec * 1e-9 - start

    def pull(a):
        (p, q) = a.markers[4].points
        return q.y - p.y

    recent = [a for a in arrays if at_s - 2.3 <= t(a) <= at_s]
    shown = max(recent, key=pull)
    fig = Figure(figsize=(10.4, 4.4), layout='constrained')
    fig.get_layout_engine().set(w_pad=0.25)
    ax3 = fig.add_subplot(1, 2, 1, projection='3d')
    _draw_markers(ax3, shown.markers, True)
    ax3.set_xlim(-0.6, 0.6)
    ax3.set_ylim(-1.1, 0.6)
    ax3.set_zlim(-0.1, 1.0)
    ax3.set_box_aspect((1.2, 1.7, 1.1))
    ax3.view_init(elev=18, azim=-28)
    ax3.set_xlabel('x (m)')
    ax3.set_ylabel('y (m)')
    ax3.set_zlabel('z (m)', labelpad=2)
    ax3.set_title('3D, frame ergometer', fontsize=9)
    ax = fig.add_subplot(1, 2, 2)
    _draw_markers(ax, shown.markers, False)
    ax.set_aspect('equal')
    ax.set_xlim(-1.15, 0.7)
    ax.set_ylim(-0.1, 1.0)
    ax.set_xlabel('y (m): towards the flywheel')
    ax.set_ylabel('z (m)')
    ax.grid(True, color='0.9')
    ax.set_title('side view (along x)', fontsize=9)
    fig.suptitle(f'rower/markers, visualization_msgs/MarkerArray in frame ergometer, at '
                 f'{t(shown):.2f} s (peak pull): {len(shown.markers)} markers decoded with '
                 'mcap_ros2\nsegments, joints, seat, handle, rail, stretcher; arrows: forces '
                 'on the body, handle reaction at each hand and seat force (1 m per 1000 N)',
                 fontsize=9)
    raw = png.with_suffix('.raw.png')
    fig.savefig(raw, dpi=90)
    quantize(raw, png, 96)
    raw.unlink()
    return png


def main() -> None:
    """Entry point (see the module docstring)."""
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--bag', type=Path, default=ROOT / 'bags' / 'scenario_a')
    p.add_argument('--at', type=float, default=12.9, help='session time of the shots, s')
    p.add_argument('--out', type=Path, default=ROOT / 'docs' / 'figures')
    p.add_argument('--size', default='1500x900', help='viewer window, logical points')
    p.add_argument('--colors', type=int, default=128, help="PNG palette size")
    p.add_argument('--width', type=int, default=1500, help='PNG width, px')
    args = p.parse_args()
    if not shutil.which('xvfb-run'):
        sys.exit('needs xvfb-run (Debian: apt-get install xvfb mesa-vulkan-drivers)')
    with tempfile.TemporaryDirectory() as tmp:
        for tab in ('Session', 'Strokes'):
            rrd = rerun_rrd(args.bag, args.at, tab, Path(tmp) / f'{tab}.rrd')
            raw = screenshot(rrd, Path(tmp) / f'{tab}.png', args.size)
            out = quantize(raw, args.out / f'rerun_{tab.lower()}.png', args.colors,
                           args.width)
            print(f'{out} ({out.stat().st_size // 1024} kB)')
    out = markers_figure(args.bag, args.out / 'foxglove_markers.png', args.at)
    print(f'{out} ({out.stat().st_size // 1024} kB)')


if __name__ == '__main__':
    main()
