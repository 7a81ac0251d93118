"""What to synthesise: :class:`SynthConfig` and the paper's scenario constants."""

from __future__ import annotations

from dataclasses import dataclass, field

from ergorow_ros.errors import ParameterError
from ergorow_ros.model.params import SegmentParams, paper_params
from ergorow_ros.synth.families import PROFILE_DRIVE, check_family, warp_amplitude

SCENARIO_HEIGHTS = {'A': 0.17, 'B': 0.30}
"""Handle height h (m) of the paper's scenarios."""

DRIVE_FRACTION = PROFILE_DRIVE
"""The drive occupies 0-40 % of the cycle, as in the paper's figures (the default)."""


@dataclass(frozen=True)
class SynthConfig:
    """What to synthesise; every field has a realistic default.

    Attributes
    ----------
    scenario : 'A' or 'B' (sets the handle height), or use ``handle_height`` directly.
    motion : motion family, 'paper' (the paper's scenarios), 'smooth' (few harmonics) or
        'sharp' (a sharp catch, a steep force rise); :mod:`~ergorow_ros.synth.families`.
    drive_share : fraction of the stroke period taken by the drive (0.4: the paper's;
        smaller: a fast drive and a slow recovery), about 0.23 to 0.60.
    stroke_rate_spm : strokes per minute.
    strokes : number of strokes.
    kin_rate_hz, handle_rate_hz, seat_rate_hz : sensor rates.
    jitter : timestamp jitter as a fraction of each stream's period (uniform +-).
    angle_noise_deg, handle_noise_m, force_noise_n : white measurement noise (std).
    peak_handle_force_n, recoil_force_n, peak_vertical_force_n : handle force profile.
    pull_peak_at, vertical_peak_at : where the F7y and F7z drive bells peak, as fractions of
        the drive (0.4 and 0.45: 16 % and 18 % of the cycle).
    seat_base_n, seat_peak_n : seat force profile (base plus a Gaussian bell).
    seat_peak_phase, seat_width : centre and standard deviation of the seat bell, as
        fractions of the cycle (0.42 and 0.09: legs and trunk fully extended).
    flare_deg : peak elbow flare out of the sagittal plane (0 = the 2D arms).
    finish_clearance_m : hand distance in front of the trunk line at the finish.
    start_ns : stamp of the first catch (ns).
    seed : random seed of the noise and jitter.
    """

    scenario: str = 'A'
    handle_height: float | None = None
    motion: str = 'paper'
    drive_share: float = DRIVE_FRACTION
    stroke_rate_spm: float = 26.0
    strokes: int = 6
    kin_rate_hz: float = 100.0
    handle_rate_hz: float = 500.0
    seat_rate_hz: float = 500.0
    jitter: float = 0.05
    angle_noise_deg: float = 0.3
    handle_noise_m: float = 0.001
    force_noise_n: float = 3.0
    peak_handle_force_n: float = 950.0
    recoil_force_n: float = 30.0
    peak_vertical_force_n: float = 80.0
    pull_peak_at: float = 0.40
    vertical_peak_at: float = 0.45
    seat_base_n: float = 300.0
    seat_peak_n: float = 300.0
    seat_peak_phase: float = 0.42
    seat_width: float = 0.09
    flare_deg: float = 0.0
    finish_clearance_m: float = 0.12
    start_ns: int = 1_765_500_000_000_000_000
    seed: int = 0
    params: SegmentParams = field(default_factory=paper_params)

    def __post_init__(self) -> None:
        if self.handle_height is None and self.scenario not in SCENARIO_HEIGHTS:
            raise ParameterError('scenario', self.scenario,
                                 f'must be one of {sorted(SCENARIO_HEIGHTS)}')
        object.__setattr__(self, 'motion', check_family(self.motion).value)
        warp_amplitude(self.drive_share)
        for name in ('stroke_rate_spm', 'kin_rate_hz', 'handle_rate_hz', 'seat_rate_hz',
                     'seat_width'):
            if not getattr(self, name) > 0:
                raise ParameterError(name, getattr(self, name), 'must be positive')
        for name in ('pull_peak_at', 'vertical_peak_at'):
            if not 0 < getattr(self, name) < 1:
                raise ParameterError(name, getattr(self, name), 'must be in (0, 1)')
        if not 0 <= self.seat_peak_phase < 1:
            raise ParameterError('seat_peak_phase', self.seat_peak_phase, 'must be in [0, 1)')
        if self.strokes < 1:
            raise ParameterError('strokes', self.strokes, 'must be at least 1')
        if not 0 <= self.jitter < 0.5:
            raise ParameterError('jitter', self.jitter, 'must be in [0, 0.5)')

    @property
    def h(self) -> float:
        """Handle height in m."""
        return SCENARIO_HEIGHTS[self.scenario] if self.handle_height is None \
            else float(self.handle_height)

    @property
    def period_s(self) -> float:
        """Stroke period in s."""
        return 60.0 / self.stroke_rate_spm

    @property
    def duration_s(self) -> float:
        """Length of the recording in s."""
        return self.strokes * self.period_s
