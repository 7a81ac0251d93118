"""Stroke analytics: segmentation, per-stroke metrics, phase normalisation, load alerts.

Pure numpy. :class:`StrokeDetector` segments the handle displacement online into catches and
finishes, :func:`summarise` computes the per-stroke metrics of a recording,
:func:`phase_profile` averages signals over strokes on the paper's 0-100 % cycle axis, and
:class:`LoadAlert` raises lumbar-load alerts.
"""

from ergorow_ros.analytics.alerts import (
    AlertEvent,
    AlertKind,
    LoadAlert,
    LoadAlertConfig,
    detect_alerts,
    load_magnitude,
)
from ergorow_ros.analytics.differentiator import (
    HandleDifferentiator,
    HandleEstimate,
    local_quadratic_velocity,
)
from ergorow_ros.analytics.metrics import Channels, StrokeSummary, handle_power, summarise
from ergorow_ros.analytics.phase import (
    PAPER_DRIVE_SHARE,
    PhaseProfile,
    phase_grid,
    phase_normalise,
    phase_of,
    phase_profile,
    phase_times,
)
from ergorow_ros.analytics.stroke_config import StrokeConfig
from ergorow_ros.analytics.stroke_events import (
    EventKind,
    PartialReason,
    PartialStroke,
    Phase,
    Stroke,
    StrokeEvent,
    StrokeUpdate,
)
from ergorow_ros.analytics.strokes import StrokeDetector, detect_strokes

__all__ = [
    'PAPER_DRIVE_SHARE',
    'AlertEvent',
    'AlertKind',
    'Channels',
    'EventKind',
    'HandleDifferentiator',
    'HandleEstimate',
    'LoadAlert',
    'LoadAlertConfig',
    'PartialReason',
    'PartialStroke',
    'Phase',
    'PhaseProfile',
    'Stroke',
    'StrokeConfig',
    'StrokeDetector',
    'StrokeEvent',
    'StrokeSummary',
    'StrokeUpdate',
    'detect_alerts',
    'detect_strokes',
    'handle_power',
    'load_magnitude',
    'local_quadratic_velocity',
    'phase_grid',
    'phase_normalise',
    'phase_of',
    'phase_profile',
    'phase_times',
    'summarise',
]
