"""Filtered finite-difference estimation on timestamps: q, qd, qdd and matched forces.

A fixed-lag local-polynomial (Savitzky-Golay style) fit on timestamps, offline (centred,
``lag_s = window_s / 2``) or online (``0 <= lag_s < window_s / 2``), as a batch function
(:func:`estimate`) and as streaming estimators with explicit state; robust screening of bad
samples and gap resets; the zero-lag Butterworth reference (:mod:`.reference`); the
handle velocity of the stroke detector, the same fit on centred windows of a fixed number of
samples (:mod:`.handle_velocity`); and :class:`AdaptiveFilter`, which chooses a window per
channel from the data (:mod:`.adaptive`, :mod:`.bandwidth`, :mod:`.kernels`).
"""

from ergorow_ros.estimation.adaptive import (
    AdaptiveFilter,
    BandwidthTracker,
    BandwidthUpdate,
    ChannelBandwidth,
)
from ergorow_ros.estimation.config import GapPolicy, LocalPolyFilter
from ergorow_ros.estimation.diagnostics import StreamDiagnostics
from ergorow_ros.estimation.handle_velocity import (
    HandleDifferentiator,
    HandleEstimate,
    local_quadratic_velocity,
)
from ergorow_ros.estimation.localpoly import estimate, fit_windows
from ergorow_ros.estimation.reference import butterworth_estimate
from ergorow_ros.estimation.response import (
    centred_response,
    cutoff_for_window,
    cutoff_product,
    window_for_cutoff,
)
from ergorow_ros.estimation.screening import Rejection, Screened, ScreenState, screen
from ergorow_ros.estimation.streaming import Estimates, OwnStampEstimator, StreamEstimator

__all__ = [
    'AdaptiveFilter',
    'BandwidthTracker',
    'BandwidthUpdate',
    'ChannelBandwidth',
    'Estimates',
    'GapPolicy',
    'HandleDifferentiator',
    'HandleEstimate',
    'LocalPolyFilter',
    'OwnStampEstimator',
    'Rejection',
    'ScreenState',
    'Screened',
    'StreamDiagnostics',
    'StreamEstimator',
    'butterworth_estimate',
    'centred_response',
    'cutoff_for_window',
    'cutoff_product',
    'estimate',
    'fit_windows',
    'local_quadratic_velocity',
    'screen',
    'window_for_cutoff',
]
