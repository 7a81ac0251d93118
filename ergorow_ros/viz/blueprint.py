"""Default Rerun blueprint: a session tab (rower, angles, forces, torques) and a strokes tab."""

from __future__ import annotations

import rerun as rr
import rerun.blueprint as rrb

from ergorow_ros.viz import paths
from ergorow_ros.viz.stroke_views import CYCLE_FORCE_FRAME, CYCLE_LUMBAR_FRAME, FORCE_FRAME

SIDE_EYE_M = (1.9, -0.3, 0.4)
SIDE_TARGET_M = (0.0, -0.3, 0.35)
"""The 3D view's camera: on the rower's right (+x), looking along -x at the middle of the
rail, z up, so legs, trunk and arms are seen side on and do not overlap (m, ergometer frame)."""

TABS = ('Session', 'Strokes')


def _side_view(name: str) -> rrb.Spatial3DView:
    return rrb.Spatial3DView(
        name=name, origin='/', contents=[f'/{paths.ERGOMETER}/**', f'/{paths.ROWER}/**'],
        eye_controls=rrb.EyeControls3D(kind=rrb.components.Eye3DKind.Orbital,
                                       position=SIDE_EYE_M, look_target=SIDE_TARGET_M,
                                       eye_up=(0.0, 0.0, 1.0)))


def _plot2d(name: str, origin: str, frame) -> rrb.Spatial2DView:
    x_range, y_range = frame.bounds()
    return rrb.Spatial2DView(name=name, origin=f'/{origin}',
                             visual_bounds=rrb.VisualBounds2D(x_range=x_range, y_range=y_range))


def make_blueprint(window_s: float | None = None, active_tab: str = 'Session',
                   follow: bool = False) -> rrb.Blueprint:
    """Return the default layout of an ergorow recording.

    Tab **Session**: left, the rower on the ergometer seen from its right side (a
    Spatial3DView whose camera looks along -x) above the stroke-event log; right, time series
    of the anatomical angles and q1..q8 (tabs, deg), the handle and seat forces (N) with the
    catch, finish and alert markers, and tabs of the paper torques T1-T4 and T5-T8 and of the
    Newton-Euler x-moments of legs and trunk and of the arms (N m). Tab **Strokes**: the force
    curves (handle force against handle travel, stroke by stroke), the last stroke over the
    mean of the strokes so far on the cycle axis (pull and lumbar moment), and per-stroke
    trends of peak pull, work and peak lumbar moment, beside the side view. Legends sit in a
    left corner, five entries at most per plot. The time panel follows the ``session``
    timeline (s since the first sample; ``ros_time`` holds the sensor stamps).

    Parameters
    ----------
    window_s : float, optional
        Length in s of the scrolling window of the time series (all but the per-stroke
        trends), ending at the time cursor (useful live); ``None`` shows the whole
        recording.
    active_tab : str
        The tab shown first, one of :data:`TABS`.
    follow : bool
        Start with the time cursor following the newest data (live viewing; also how the
        screenshots of docs/figures put the cursor at a chosen moment).

    Returns
    -------
    rerun.blueprint.Blueprint

    """
    ranges = None
    if window_s is not None:
        ranges = [rr.VisibleTimeRange(
            timeline, start=rr.TimeRangeBoundary.cursor_relative(seconds=-float(window_s)),
            end=rr.TimeRangeBoundary.cursor_relative()) for timeline in (paths.SESSION,
                                                                        paths.ROS_TIME)]
    markers = f'/{paths.EVENT_MARKERS}/**'

    def series(name: str, origin: str, events: bool = False, corner: str = 'LeftTop',
               scrolling: bool = True) -> rrb.TimeSeriesView:
        return rrb.TimeSeriesView(
            name=name, origin=f'/{origin}',
            contents=['$origin/**', markers] if events else '$origin/**',
            plot_legend=rrb.PlotLegend(corner=corner, visible=True),
            time_ranges=ranges if scrolling else None)

    session = rrb.Horizontal(
        rrb.Vertical(
            _side_view('Rower, side view (ergometer frame)'),
            rrb.TextLogView(name='Stroke events', origin=f'/{paths.EVENT_LOG}'),
            row_shares=[3, 1],
        ),
        rrb.Vertical(
            rrb.Tabs(series('Anatomical angles [deg]', paths.ANATOMICAL_ANGLES),
                     series('q1..q4: shank, thigh, pelvis, head-trunk [deg]',
                            paths.q_path('lower')),
                     series('q5..q8: upper arm and forearm, polar and azimuth [deg]',
                            paths.q_path('arms'))),
            series('Handle and seat forces [N], catch and finish', paths.FORCES, events=True,
                   corner='LeftBottom'),
            rrb.Tabs(*(series(title, path) for title, path in (
                ('Paper torques T1-T4: legs and trunk [N m]', paths.torque_path('lower')),
                ('Paper torques T5-T8: arms [N m]', paths.torque_path('upper')),
                ('Newton-Euler Mx: legs and trunk [N m]', paths.moment_path('x', 'lower')),
                ('Newton-Euler Mx: arms [N m]', paths.moment_path('x', 'arms')))),
                *(rrb.TimeSeriesView(
                    name=f'Estimator window: {group} [s]', origin=f'/{paths.ESTIMATOR_WINDOWS}',
                    contents=[f'$origin/{name}' for name in names],
                    plot_legend=rrb.PlotLegend(corner='LeftTop', visible=True),
                    time_ranges=ranges) for group, names in paths.WINDOW_GROUPS.items())),
            row_shares=[1, 1, 1.2],
        ),
        column_shares=[2, 3], name=TABS[0],
    )
    strokes = rrb.Horizontal(
        rrb.Vertical(
            _plot2d('Force curve: handle force vs handle travel, stroke by stroke',
                    paths.FORCE_CURVES, FORCE_FRAME),
            _side_view('Rower, side view'),
            row_shares=[3, 2],
        ),
        rrb.Vertical(
            _plot2d('Handle force over the cycle: last stroke over the mean +- SD',
                    paths.CYCLE_FORCE, CYCLE_FORCE_FRAME),
            _plot2d('Lumbar moment over the cycle: last stroke over the mean +- SD',
                    paths.CYCLE_LUMBAR, CYCLE_LUMBAR_FRAME),
        ),
        rrb.Vertical(*(series(f'Per stroke: {label}', f'{paths.TRENDS}/{name}',
                              corner='LeftBottom', scrolling=False)
                       for name, label in paths.TREND_NAMES.items())),
        column_shares=[4, 4, 3], name=TABS[1],
    )
    return rrb.Blueprint(
        rrb.Tabs(session, strokes, active_tab=TABS.index(active_tab)),
        rrb.BlueprintPanel(state='collapsed'),
        rrb.SelectionPanel(state='collapsed'),
        rrb.TimePanel(timeline=paths.SESSION, state='collapsed',
                      play_state='following' if follow else None),
    )
