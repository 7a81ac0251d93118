"""Line plots with axes, ticks and labels drawn as 2D geometry, for Rerun's Spatial2DView.

Rerun's time-series views plot against the active timeline only; a force against handle
travel (a PM5 force curve) or a signal against the cycle % needs another x axis. These plots
are drawn as line strips in a 2D view: :class:`PlotFrame` maps data (x, y) onto canvas
points (``x * x_scale``, ``-y * y_scale``: a 2D view's y axis points down, so y is negated
to point up) and gives the frame, grid lines and tick labels to draw with the curves. Pure
numpy (no rerun import).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math

import numpy as np

from ergorow_ros.errors import ParameterError


@dataclass(frozen=True)
class Axis:
    """One axis: title with unit, data range, tick step, canvas units per data unit."""

    title: str
    lo: float
    hi: float
    step: float
    scale: float

    def __post_init__(self) -> None:
        if not (self.hi > self.lo and self.step > 0 and self.scale > 0):
            raise ParameterError('axis', (self.title, self.lo, self.hi, self.step, self.scale),
                                 'needs hi > lo, step > 0 and scale > 0')

    @property
    def ticks(self) -> np.ndarray:
        """Tick values: the multiples of ``step`` in [lo, hi]."""
        first = math.ceil(self.lo / self.step - 1e-9)
        last = math.floor(self.hi / self.step + 1e-9)
        return np.arange(first, last + 1) * self.step

    def covering(self, lo: float, hi: float) -> Axis:
        """The axis grown (never shrunk) to whole steps covering [lo, hi]; same scale."""
        finite = [v for v in (lo, hi) if math.isfinite(v)]
        if not finite:
            return self
        new_lo = min(self.lo, math.floor(min(finite) / self.step) * self.step)
        new_hi = max(self.hi, math.ceil(max(finite) / self.step) * self.step)
        return replace(self, lo=new_lo, hi=new_hi)


def _label(value: float, step: float) -> str:
    decimals = max(0, -math.floor(math.log10(step) + 1e-9)) if step < 1 else 0
    return f'{value:.{decimals}f}'


@dataclass(frozen=True)
class PlotFrame:
    """The axes of one 2D plot (see the module docstring)."""

    x: Axis
    y: Axis

    def to_canvas(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Data (x, y), each (N,), as (N, 2) canvas points."""
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        return np.stack([x * self.x.scale, -y * self.y.scale], axis=-1)

    def covering(self, x: np.ndarray, y: np.ndarray) -> PlotFrame:
        """The frame grown to cover the finite points (x, y)."""
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        x, y = x[np.isfinite(x)], y[np.isfinite(y)]
        if not x.size or not y.size:
            return self
        return PlotFrame(self.x.covering(x.min(), x.max()), self.y.covering(y.min(), y.max()))

    def frame(self) -> list[np.ndarray]:
        """The plot's box and the zero lines inside it, as canvas strips."""
        x0, x1, y0, y1 = self.x.lo, self.x.hi, self.y.lo, self.y.hi
        strips = [self.to_canvas([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0])]
        if y0 < 0 < y1:
            strips.append(self.to_canvas([x0, x1], [0, 0]))
        if x0 < 0 < x1:
            strips.append(self.to_canvas([0, 0], [y0, y1]))
        return strips

    def grid(self) -> list[np.ndarray]:
        """Grid lines at the inner ticks of both axes, as canvas strips."""
        x0, x1, y0, y1 = self.x.lo, self.x.hi, self.y.lo, self.y.hi
        xs = [t for t in self.x.ticks if x0 < t < x1]
        ys = [t for t in self.y.ticks if y0 < t < y1]
        return ([self.to_canvas([t, t], [y0, y1]) for t in xs]
                + [self.to_canvas([x0, x1], [t, t]) for t in ys])

    def tick_labels(self) -> tuple[np.ndarray, list[str]]:
        """Canvas positions and texts of the tick labels and the two axis titles.

        x labels sit below the box, y labels left of it; the x title below the x labels,
        the y title above the top left corner. Offsets are in canvas units relative to the
        plot's size, so labels keep their place when the scales change.
        """
        w = (self.x.hi - self.x.lo) * self.x.scale
        h = (self.y.hi - self.y.lo) * self.y.scale
        pad = 0.045 * max(w, h)
        pos, text = [], []
        for t in self.x.ticks:
            pos.append(self.to_canvas([t], [self.y.lo])[0] + [0.0, pad])
            text.append(_label(t, self.x.step))
        for t in self.y.ticks:
            pos.append(self.to_canvas([self.x.lo], [t])[0] - [1.6 * pad, 0.0])
            text.append(_label(t, self.y.step))
        pos.append(self.to_canvas([(self.x.lo + self.x.hi) / 2], [self.y.lo])[0]
                   + [0.0, 2.4 * pad])
        text.append(self.x.title)
        pos.append(self.to_canvas([self.x.lo], [self.y.hi])[0] + [w * 0.08, -1.3 * pad])
        text.append(self.y.title)
        return np.array(pos), text

    def bounds(self, margin: float = 0.14) -> tuple[tuple[float, float], tuple[float, float]]:
        """Canvas x and y ranges showing the plot and its labels (for ``VisualBounds2D``)."""
        a = self.to_canvas([self.x.lo, self.x.hi], [self.y.lo, self.y.hi])
        (xa, xb), (ya, yb) = sorted(a[:, 0]), sorted(a[:, 1])
        mx, my = margin * (xb - xa), margin * (yb - ya)
        return (xa - 1.3 * mx, xb + 0.5 * mx), (ya - 1.2 * my, yb + 1.6 * my)
