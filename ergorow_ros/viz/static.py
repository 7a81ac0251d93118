"""Data logged once per recording: the ergometer drawing, 3D styles and series names."""

from __future__ import annotations

import numpy as np
import rerun as rr

from ergorow_ros.model import scene
from ergorow_ros.model.params import SegmentParams
from ergorow_ros.topics import ANATOMICAL_NAMES
from ergorow_ros.viz import paths
from ergorow_ros.viz.stroke_views import TREND_COLORS

PALETTE = scene.PALETTE
"""Series colours (matplotlib tab10), also the segment colours of the 3D view."""

AXIS_LENGTH_M = 0.3
"""Length of the drawn ergometer frame axes, m."""

EVENT_STYLE = {'catch': ((60, 220, 120), 'up'), 'finish': ((255, 190, 40), 'down'),
               'alert': ((255, 70, 70), 'asterisk')}
"""Colour and marker of each event kind: bright, to show on the viewer's dark theme."""


def series_styles() -> list[tuple[str, list[str], np.ndarray]]:
    """(entity, series names, colours) of every time series.

    Names carry no unit: the view titles give it.
    """
    out = [(paths.q_path(group), [paths.Q_LABELS[k] for k in rows], PALETTE[list(rows)])
           for group, rows in paths.Q_GROUPS.items()]
    out += [
        (paths.ANATOMICAL_ANGLES, list(ANATOMICAL_NAMES), PALETTE[:5]),
        (paths.FORCES, list(paths.FORCE_NAMES), PALETTE[[0, 1, 2]]),
    ]
    for group, rows in paths.TORQUE_GROUPS.items():
        out.append((paths.torque_path(group), [paths.TORQUE_LABELS[k] for k in rows],
                    PALETTE[list(rows)]))
    for axis in 'xyz':
        for group, rows in paths.MOMENT_GROUPS.items():
            out.append((paths.moment_path(axis, group),
                        [f'{paths.MOMENT_JOINTS[k]} M{axis}' for k in rows],
                        PALETTE[list(rows)]))
    return out


def log_static_scene(rec: rr.RecordingStream, params: SegmentParams) -> None:
    """Log the static entities of :mod:`.paths` (``static=True``) to ``rec``.

    Ergometer axes, rail and stretcher; colours, radii and labels of the rower entities,
    whose positions are logged per sample; names and colours of every series; the
    event-marker styles; the styles of the per-stroke trends.
    """
    log = rec.log
    log('/', rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    log(paths.ERGOMETER, rr.TransformAxes3D(AXIS_LENGTH_M), static=True)
    log(paths.RAIL, rr.LineStrips3D([scene.rail_strip(params)], radii=0.008,
                                    colors=[scene.RAIL_COLOR], labels=['rail'],
                                    show_labels=False), static=True)
    log(paths.STRETCHER, rr.LineStrips3D([scene.stretcher_strip(params)], radii=0.012,
                                         colors=[scene.STRETCHER_COLOR], labels=['stretcher'],
                                         show_labels=False), static=True)
    log(paths.SEGMENTS, rr.LineStrips3D.from_fields(
        radii=0.02, colors=PALETTE[:len(scene.SEGMENT_NAMES)], labels=scene.SEGMENT_NAMES,
        show_labels=False), static=True)
    log(paths.HANDLE, rr.Points3D.from_fields(radii=0.025, colors=[scene.HANDLE_COLOR],
                                              labels=['handle'], show_labels=False),
        static=True)
    log(paths.SEAT, rr.Boxes3D.from_fields(half_sizes=[scene.SEAT_HALF_SIZE_M],
                                           colors=[scene.SEAT_COLOR], labels=['seat'],
                                           show_labels=False,
                                           fill_mode=rr.components.FillMode.Solid),
        static=True)
    log(paths.FORCE_ARROWS, rr.Arrows3D.from_fields(
        radii=0.01, colors=scene.FORCE_COLORS, labels=scene.FORCE_ARROW_NAMES,
        show_labels=False), static=True)
    for path, names, colors in series_styles():
        log(path, rr.SeriesLines(names=names, colors=colors), static=True)
    for kind, (color, marker) in EVENT_STYLE.items():
        log(f'{paths.EVENT_MARKERS}/{kind}', rr.SeriesPoints(
            names=[kind], colors=[color], markers=[marker], marker_sizes=[6.0]), static=True)
    for name, label in paths.TREND_NAMES.items():
        log(f'{paths.TRENDS}/{name}', rr.SeriesLines(names=[label], colors=[TREND_COLORS[name]]),
            rr.SeriesPoints(names=[label], colors=[TREND_COLORS[name]], markers=['circle'],
                            marker_sizes=[4.0]), static=True)
