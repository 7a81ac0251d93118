"""Stroke-profile figures in the manner of the paper's Figures 4-13 (matplotlib, Agg only).

Pure plotting: arrays in, a :class:`matplotlib.figure.Figure` out. The figures are built
with the object-oriented API on :class:`~matplotlib.figure.Figure` (rendered by Agg when
saved), never through ``pyplot``, so no GUI backend is selected and the global matplotlib
state is left alone. Every panel shows curves on the normalised cycle axis 0-100 % (drive
0-40 %, recovery 40-100 %, :mod:`ergorow_ros.analytics.phase`), each as a mean with a shaded
band (mean +- 1 SD over strokes), and marks the drive/recovery boundary.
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
