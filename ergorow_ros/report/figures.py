"""Figures of the report (matplotlib, Agg only): the paper's Figures 4-13 and per-stroke views.

Pure plotting: arrays in, a :class:`matplotlib.figure.Figure` out: :func:`phase_figure` on
the cycle axis, :func:`xy_figure` for curves against any x (force against handle travel,
metrics against the stroke number) and :func:`bar_figure` for per-bag means with their SD.
The figures are built with the object-oriented API on :class:`~matplotlib.figure.Figure`
(rendered by Agg when saved), never through ``pyplot``, so no GUI backend is selected and
the global matplotlib state is left alone. A phase panel shows curves on the normalised
cycle axis 0-100 % (drive 0-40 %, recovery 40-100 %, :mod:`ergorow_ros.analytics.phase`),
each as a mean with a shaded band (mean +- 1 SD over strokes), and marks the drive/recovery
boundary.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import io
from pathlib import Path

from matplotlib.figure import Figure
import numpy as np
from PIL import Image

from ergorow_ros.analytics.phase import PAPER_DRIVE_SHARE
from ergorow_ros.errors import ParameterError, ShapeError

COLORS = ('#1f77b4', '#d62728', '#2ca02c', '#ff7f0e', '#9467bd', '#8c564b', '#17becf')
"""Line colours, in order (tab10 without grey; colour-blind friendly pairs first)."""

LINESTYLES = ('-', '--', ':', '-.')
"""Line styles, in order (used per bag when colour identifies the channel)."""


@dataclass(frozen=True)
class Curve:
    """One mean curve and its spread on the phase axis.

    Attributes
    ----------
    label : legend text.
    mean, std : (P,) mean and standard deviation over strokes, in the panel's unit.
    color : matplotlib colour.
    linestyle : matplotlib line style.

    """

    label: str
    mean: np.ndarray
    std: np.ndarray
    color: str = COLORS[0]
    linestyle: str = '-'


@dataclass(frozen=True)
class Panel:
    """One axes of a figure.

    Attributes
    ----------
    title : panel title, e.g. '(a) lower limbs'.
    ylabel : quantity and unit, e.g. 'angle (deg)'.
    curves : the curves drawn.
    references : horizontal reference lines, (value, legend text) pairs.

    """

    title: str
    ylabel: str
    curves: tuple[Curve, ...]
    references: tuple[tuple[float, str], ...] = ()


def _draw(ax, phase_pct: np.ndarray, panel: Panel, drive_share: float) -> None:
    for c in panel.curves:
        mean, std = np.asarray(c.mean, dtype=float), np.asarray(c.std, dtype=float)
        if mean.shape != phase_pct.shape or std.shape != phase_pct.shape:
            raise ShapeError(f'curve {c.label!r} mean/std', f'{phase_pct.shape}',
                             mean.shape if mean.shape != phase_pct.shape else std.shape)
        ax.fill_between(phase_pct, mean - std, mean + std, color=c.color, alpha=0.18,
                        linewidth=0)
        ax.plot(phase_pct, mean, color=c.color, linestyle=c.linestyle, linewidth=1.6,
                label=c.label)
    for value, text in panel.references:
        ax.axhline(value, color='0.35', linestyle=(0, (1, 2)), linewidth=1.0, label=text)
    boundary = 100.0 * drive_share
    ax.axvline(boundary, color='0.5', linestyle='--', linewidth=1.0)
    ax.text(boundary / 2, 1.0, 'drive', transform=ax.get_xaxis_transform(), ha='center',
            va='bottom', fontsize=8, color='0.35')
    ax.text((boundary + 100.0) / 2, 1.0, 'recovery', transform=ax.get_xaxis_transform(),
            ha='center', va='bottom', fontsize=8, color='0.35')
    ax.set_xlim(0.0, 100.0)
    ax.set_xticks(sorted({0.0, 20.0, boundary, 60.0, 80.0, 100.0}))
    ax.set_xlabel('rowing cycle (%)')
    ax.set_ylabel(panel.ylabel)
    ax.set_title(panel.title, fontsize=10, pad=14)
    ax.grid(True, color='0.9', linewidth=0.6)
    ax.ticklabel_format(axis='y', style='sci', scilimits=(-3, 4), useMathText=True)
    ax.legend(fontsize=7.5, loc='best', framealpha=0.85)


def phase_figure(phase_pct: np.ndarray, panels: Sequence[Panel], title: str,
                 ncols: int | None = None, drive_share: float = PAPER_DRIVE_SHARE,
                 panel_size_in: tuple[float, float] = (6.0, 3.6)) -> Figure:
    """A figure of ``panels`` on the phase axis ``phase_pct`` (%), in a grid of ``ncols``.

    Parameters
    ----------
    phase_pct : (P,) phase axis, % (e.g. :func:`ergorow_ros.analytics.phase_grid`).
    panels : the panels, filled row by row.
    title : figure title.
    ncols : panels per row (default: all in one row, at most 3).
    drive_share : fraction of the axis given to the drive (its end is marked).
    panel_size_in : width and height of one panel, inches.

    Returns
    -------
    matplotlib.figure.Figure
        Not yet saved; see :func:`save_png`.

    Examples
    --------
    >>> p = np.linspace(0.0, 100.0, 101)
    >>> fig = phase_figure(p, [Panel('(a)', 'y (m)', (Curve('y', p, 0 * p),))], 'demo')
    >>> [ax.get_ylabel() for ax in fig.axes]
    ['y (m)']

    """
    phase_pct = np.asarray(phase_pct, dtype=float)
    if phase_pct.ndim != 1 or phase_pct.shape[0] < 2:
        raise ShapeError('phase_pct', '(P,) with P >= 2', phase_pct.shape)
    if not panels:
        raise ParameterError('panels', len(panels), 'must contain at least one panel')
    ncols = min(len(panels), 3) if ncols is None else ncols
    if ncols < 1:
        raise ParameterError('ncols', ncols, 'must be at least 1')
    nrows = -(-len(panels) // ncols)
    fig = Figure(figsize=(panel_size_in[0] * ncols, panel_size_in[1] * nrows + 0.7),
                 layout='constrained')
    axes = fig.subplots(nrows, ncols, squeeze=False).ravel()
    for ax, panel in zip(axes, panels, strict=False):
        _draw(ax, phase_pct, panel, drive_share)
    for ax in axes[len(panels):]:
        ax.set_visible(False)
    fig.suptitle(title, fontsize=10)
    return fig


def save_png(fig: Figure, path: str | Path, dpi: float = 90.0, colors: int = 128) -> Path:
    """Render ``fig`` with Agg to the PNG file ``path`` at ``dpi``; return the path.

    ``colors`` > 0 stores an adaptive palette of that many colours (median cut, no dither),
    which keeps the line art intact and makes the file 3-4 times smaller than full colour
    (the translucent bands otherwise produce thousands of shades); 0 keeps full RGBA.
    Pillow is matplotlib's own image dependency.
    """
    if not dpi > 0:
        raise ParameterError('dpi', dpi, 'must be positive')
    if not 0 <= colors <= 256:
        raise ParameterError('colors', colors, 'must be in [0, 256]')
    path = Path(path)
    if not colors:
        fig.savefig(path, format='png', dpi=dpi)
        return path
    buf = io.BytesIO()
    fig.savefig(buf, format='png', dpi=dpi)
    buf.seek(0)
    with Image.open(buf) as img:
        img.convert('RGB').quantize(colors, method=Image.Quantize.MEDIANCUT,
                                    dither=Image.Dither.NONE).save(path, optimize=True)
    return path


FORMATS = ('png', 'svg', 'pdf')
"""File formats of :func:`save_figure`."""


@dataclass(frozen=True)
class XYCurve:
    """One curve of an :class:`XYPanel`: x and y in the panel's units, optional +-band."""

    label: str
    x: np.ndarray
    y: np.ndarray
    color: str = COLORS[0]
    linestyle: str = '-'
    linewidth: float = 1.6
    alpha: float = 1.0
    marker: str | None = None
    band: np.ndarray | None = None
    """(P,) half-width of a shaded band around ``y`` (e.g. 1 SD), or None."""


@dataclass(frozen=True)
class XYPanel:
    """One axes of :func:`xy_figure`: title, axis labels with units, curves."""

    title: str
    xlabel: str
    ylabel: str
    curves: tuple[XYCurve, ...]
    integer_x: bool = False
    """Integer ticks on x (stroke numbers)."""
    min_rel_span: float = 0.0
    """The y axis spans at least this fraction of the data's mean magnitude (0.1: a 1 %
    change does not fill the panel), centred on the data."""


def _grid(n: int, ncols: int | None, panel_size_in: tuple[float, float]) -> tuple[Figure, list]:
    if n < 1:
        raise ParameterError('panels', n, 'must contain at least one panel')
    ncols = min(n, 3) if ncols is None else ncols
    if ncols < 1:
        raise ParameterError('ncols', ncols, 'must be at least 1')
    nrows = -(-n // ncols)
    fig = Figure(figsize=(panel_size_in[0] * ncols, panel_size_in[1] * nrows + 0.7),
                 layout='constrained')
    axes = list(fig.subplots(nrows, ncols, squeeze=False).ravel())
    for ax in axes[n:]:
        ax.set_visible(False)
    return fig, axes[:n]


def xy_figure(panels: Sequence[XYPanel], title: str, ncols: int | None = None,
              panel_size_in: tuple[float, float] = (6.0, 3.8)) -> Figure:
    """A figure of curves against their own x, one :class:`XYPanel` per axes.

    Examples
    --------
    >>> x = np.linspace(0.0, 1.5, 31)
    >>> fig = xy_figure([XYPanel('(a)', 'travel (m)', 'F (N)', (XYCurve('s1', x, x),))], 'd')
    >>> [(ax.get_xlabel(), ax.get_ylabel()) for ax in fig.axes]
    [('travel (m)', 'F (N)')]

    """
    from matplotlib.ticker import MaxNLocator

    fig, axes = _grid(len(panels), ncols, panel_size_in)
    for ax, panel in zip(axes, panels, strict=True):
        for c in panel.curves:
            x, y = np.asarray(c.x, dtype=float), np.asarray(c.y, dtype=float)
            if x.shape != y.shape:
                raise ShapeError(f'curve {c.label!r} y', f'{x.shape}', y.shape)
            if c.band is not None:
                ax.fill_between(x, y - c.band, y + c.band, color=c.color, alpha=0.18,
                                linewidth=0)
            ax.plot(x, y, color=c.color, linestyle=c.linestyle, linewidth=c.linewidth,
                    alpha=c.alpha, marker=c.marker, markersize=4, label=c.label)
        ax.set_xlabel(panel.xlabel)
        ax.set_ylabel(panel.ylabel)
        ax.set_title(panel.title, fontsize=10)
        ax.grid(True, color='0.9', linewidth=0.6)
        if panel.integer_x:
            ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ys = np.concatenate([np.asarray(c.y, dtype=float).ravel() for c in panel.curves])
        ys = ys[np.isfinite(ys)]
        if panel.min_rel_span > 0 and ys.size:
            lo, hi = ys.min(), ys.max()
            span = panel.min_rel_span * np.abs(ys).mean()
            if hi - lo < span:
                mid = 0.5 * (lo + hi)
                ax.set_ylim(mid - 0.5 * span, mid + 0.5 * span)
        _, labels = ax.get_legend_handles_labels()
        if labels:
            ax.legend(fontsize=7.5, loc='best', framealpha=0.85,
                      ncols=2 if len(labels) > 6 else 1)
    fig.suptitle(title, fontsize=10)
    return fig


@dataclass(frozen=True)
class BarPanel:
    """One axes of :func:`bar_figure`: a bar (mean) with an error bar (SD) per group."""

    title: str
    ylabel: str
    labels: tuple[str, ...]
    means: np.ndarray
    sds: np.ndarray
    colors: tuple[str, ...] = COLORS


def bar_figure(panels: Sequence[BarPanel], title: str, ncols: int | None = None,
               panel_size_in: tuple[float, float] = (3.6, 3.2)) -> Figure:
    """A figure of bar panels, each bar a group's mean with its SD as an error bar."""
    fig, axes = _grid(len(panels), ncols, panel_size_in)
    for ax, panel in zip(axes, panels, strict=True):
        means, sds = np.asarray(panel.means, dtype=float), np.asarray(panel.sds, dtype=float)
        if means.shape != (len(panel.labels),) or sds.shape != means.shape:
            raise ShapeError(f'bar panel {panel.title!r}', f'({len(panel.labels)},)',
                             means.shape if means.shape != (len(panel.labels),) else sds.shape)
        xs = np.arange(len(panel.labels))
        colors = [panel.colors[k % len(panel.colors)] for k in xs]
        ax.bar(xs, means, yerr=sds, color=colors, alpha=0.85, capsize=4, width=0.6)
        for x, m, sd in zip(xs, means, sds, strict=True):   # above the error bar
            tip = m + sd if m >= 0 else m - sd
            ax.annotate(f'{m:.3g}', (x, tip), textcoords='offset points',
                        xytext=(0, 3 if m >= 0 else -3), ha='center',
                        va='bottom' if m >= 0 else 'top', fontsize=7.5)
        ax.set_xticks(xs, panel.labels, rotation=20 if len(xs) > 3 else 0, fontsize=8)
        ax.set_ylabel(panel.ylabel)
        ax.set_title(panel.title, fontsize=10)
        ax.axhline(0.0, color='0.4', linewidth=0.8)
        ax.grid(True, axis='y', color='0.9', linewidth=0.6)
    fig.suptitle(title, fontsize=10)
    return fig


def save_figure(fig: Figure, path: str | Path, fmt: str = 'png', dpi: float = 90.0,
                colors: int = 128) -> Path:
    """Save ``fig`` as ``path`` with its suffix set to ``fmt`` (png, svg or pdf); the path.

    PNG goes through :func:`save_png` (palette); SVG and PDF are vector files, ``dpi``
    only sets the resolution of their embedded rasters (the shaded bands).
    """
    if fmt not in FORMATS:
        raise ParameterError('format', fmt, f'must be one of {FORMATS}')
    path = Path(path).with_suffix(f'.{fmt}')
    if fmt == 'png':
        return save_png(fig, path, dpi, colors)
    if not dpi > 0:
        raise ParameterError('dpi', dpi, 'must be positive')
    metadata = {'Date': None} if fmt == 'svg' else {'CreationDate': None}
    fig.savefig(path, format=fmt, dpi=dpi, metadata=metadata)
    return path
