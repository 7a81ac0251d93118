"""Default Rerun blueprint: the 3D rower, time series of angles, forces and torques, events."""

from __future__ import annotations

import rerun as rr
import rerun.blueprint as rrb

from ergorow_ros.viz import paths


def make_blueprint(window_s: float | None = None) -> rrb.Blueprint:
    """Return the default layout of an ergorow recording.

    Left: a Spatial3DView of the rower on the ergometer above a TextLogView of the stroke
    events. Right: time series of the anatomical angles and of q1..q8 (tabs, degrees), the
    handle and seat forces (N), the paper torques T1..T8 and the Newton-Euler moments
    (N m); the force and torque plots also show the stroke-event markers. The time panel
    follows the ``ros_time`` timeline.

    Parameters
    ----------
    window_s : float, optional
        Length in s of the scrolling window of the time series, ending at the time
        cursor (useful live); ``None`` shows the whole recording.

    Returns
    -------
    rerun.blueprint.Blueprint

    """
    ranges = None
    if window_s is not None:
        ranges = rr.VisibleTimeRange(
            paths.ROS_TIME,
            start=rr.TimeRangeBoundary.cursor_relative(seconds=-float(window_s)),
            end=rr.TimeRangeBoundary.cursor_relative(),
        )
    markers = f'/{paths.EVENT_MARKERS}'
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(
                    name='Rower (ergometer frame)', origin='/',
                    contents=[f'/{paths.ERGOMETER}/**', f'/{paths.ROWER}/**'],
                ),
                rrb.TextLogView(name='Stroke events', origin=f'/{paths.EVENT_LOG}'),
                row_shares=[3, 1],
            ),
            rrb.Vertical(
                rrb.Tabs(
                    rrb.TimeSeriesView(name='Anatomical angles [deg]',
                                       origin=f'/{paths.ANATOMICAL_ANGLES}', time_ranges=ranges),
                    rrb.TimeSeriesView(name='Generalised coordinates q1..q8 [deg]',
                                       origin=f'/{paths.Q_ANGLES}', time_ranges=ranges),
                ),
                rrb.TimeSeriesView(name='Handle and seat forces [N]', origin=f'/{paths.FORCES}',
                                   contents=['$origin/**', markers], time_ranges=ranges),
                rrb.TimeSeriesView(name='Paper torques T1..T8 [N m]', origin=f'/{paths.TORQUES}',
                                   contents=['$origin/**', markers], time_ranges=ranges),
                rrb.TimeSeriesView(name='Newton-Euler joint moments [N m]',
                                   origin=f'/{paths.MOMENTS}', time_ranges=ranges),
            ),
            column_shares=[2, 3],
        ),
        rrb.TimePanel(timeline=paths.ROS_TIME),
    )
