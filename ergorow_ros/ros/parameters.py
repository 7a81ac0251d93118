"""Parameters of ``ergorow_node``: one table of specs, a pure validator, the settings they give.

Every parameter has a typed default, a description and, for numbers, a range; all but
``diagnostics.period_s`` are read-only (they shape the pipeline, the subscriptions or the
sinks, built once at start-up). :func:`validate` is registered before the parameters are
declared, so defaults, ``-p`` overrides and ``--params-file`` values are all checked, and
its reason names the parameter and the value. Constraints between parameters (such as
``estimator.lag_s <= estimator.window_s / 2``) are checked by :func:`settings_from_values`,
which raises :class:`~ergorow_ros.errors.ParameterError`.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
import difflib
import math
from pathlib import Path

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.parameter import Parameter

from ergorow_ros.bag.writer import MIN_BAG_SIZE
from ergorow_ros.errors import ParameterError
from ergorow_ros.model.dynamics import Representation
from ergorow_ros.model.params import SegmentParams
from ergorow_ros.stream.inputs import HandleForceSense
from ergorow_ros.stream.live_config import (
    PIPELINE_DEFAULTS,
    EstimatorMode,
    parse_start_windows,
    pipeline_from_values,
    segment_params,
)
from ergorow_ros.stream.pipeline import Formulation, PipelineConfig
from ergorow_ros.topics import (
    ANATOMICAL_NAMES,
    GENERALIZED_NAMES,
    HANDLE_HEIGHT_NAME,
    HANDLE_NAME,
    SHOULDER_NAME,
)

_D = PIPELINE_DEFAULTS
"""The pipeline parameters' defaults (:mod:`ergorow_ros.stream.live_config`), shared with
``ergorow process --online``."""
RERUN_MODES = ('off', 'file', 'spawn', 'connect', 'serve')
CANONICAL_NAMES = (*GENERALIZED_NAMES, *ANATOMICAL_NAMES, HANDLE_NAME, HANDLE_HEIGHT_NAME,
                   SHOULDER_NAME)


@dataclass(frozen=True)
class Spec:
    """One parameter: name, typed default, description, range or choices, mutability."""

    name: str
    default: bool | int | float | str | tuple[str, ...]
    description: str
    bounds: tuple[float, float] | None = None
    choices: tuple[str, ...] | None = None
    read_only: bool = True

    def descriptor(self) -> ParameterDescriptor:
        """The ParameterDescriptor declared with the parameter."""
        text = self.description
        if self.choices:
            text += f" (one of {', '.join(self.choices)})"
        desc = ParameterDescriptor(description=text, read_only=self.read_only)
        if self.bounds and isinstance(self.default, float):
            desc.floating_point_range = [FloatingPointRange(
                from_value=float(self.bounds[0]), to_value=float(self.bounds[1]), step=0.0)]
        elif self.bounds:
            desc.integer_range = [IntegerRange(
                from_value=int(self.bounds[0]), to_value=int(self.bounds[1]), step=1)]
        return desc

    @property
    def declared_default(self) -> object:
        """The value passed to ``declare_parameter`` (a type for an empty string array)."""
        if isinstance(self.default, tuple):
            return list(self.default) if self.default else Parameter.Type.STRING_ARRAY
        return self.default


def _pipe(name: str, description: str, *args: object, **kwargs: object) -> Spec:
    """The spec of a pipeline parameter, with its shared default (:data:`_D`)."""
    return Spec(name, _D[name], description, *args, **kwargs)


SPECS: tuple[Spec, ...] = (
    _pipe('subject.preset', "segment table: 'paper' (Tables 1-2, scaled by mass / "
         "70 kg and height / 1.70 m) or 'de_leva' (de Leva 1996)", choices=('paper', 'de_leva')),
    _pipe('subject.mass_kg', 'body mass in kg', (20.0, 250.0)),
    _pipe('subject.height_m', 'stature in m', (1.0, 2.5)),
    _pipe('subject.sex', "de Leva table; 'paper' needs 'male'", choices=('male', 'female')),
    _pipe('subject.segments_file', "YAML segment table (layout of "
         "config/paper_segments.yaml); when set it replaces the preset; '' = none"),
    Spec('model.representation', _D['model.representation'],
         "'3d' or the sagittal '2d' model (q6 = q8 = 0)",
         choices=tuple(r.value for r in Representation)),
    Spec('model.formulations', _D['model.formulations'],
         "torques to compute; 'paper' always, 'newton_euler' adds joint_moments",
         choices=tuple(f.value for f in Formulation)),
    _pipe('estimator.mode', "'adaptive': a window per channel chosen "
         "from the data after an 8 s warm-up (docs/benchmarks.md); 'fixed': one window_s for "
         "every channel; 'channels': the start windows, never adapted (reproducible runs)",
         choices=tuple(m.value for m in EstimatorMode)),
    _pipe('estimator.window_s', "local-polynomial window in s of "
         "mode 'fixed'", (0.01, 2.0)),
    _pipe('estimator.order', 'local-polynomial order (dimensionless), '
         'every mode', (2, 6)),
    _pipe('estimator.lag_s', 'fixed output lag in s, every mode; in '
         '[0, window_s / 2] (checked in every mode)', (0.0, 1.0)),
    _pipe('estimator.start_window_s', "window in s of every "
         "channel until its first target (modes 'adaptive', 'channels')", (0.025, 0.8)),
    _pipe('estimator.start_windows', "per-channel start "
         "windows, 'channel:window_s' pairs (channels q1..q8, handle_fy, handle_fz, seat_fz, "
         "stretcher_*); unset = start_window_s for all"),
    _pipe('estimator.gap_factor', 'an interval longer than this many '
         'nominal periods is a gap that restarts the estimator', (1.01, 100.0)),
    _pipe('sync.stall_timeout_s', 'a force stream none of whose '
         'messages arrived for this long (s of arrival time, the node clock) has stopped: '
         'rows waiting for it go out without its force (stalled); late data is waited for',
         (0.01, 10.0)),
    _pipe('sync.max_buffer_s', 'bound of every input buffer in s of stamp '
         'time: rows waiting this long for a force go out without it; must exceed '
         'window_s + stall_timeout_s', (0.5, 600.0)),
    _pipe('sync.confirm_samples', 'messages continuing from a new time '
          '(or in a new joint-state layout) that confirm a clock jump (a layout switch); '
          'fewer are stamp outliers (a stray message), rejected alone', (2, 1000)),
    _pipe('plausibility.enabled', 'reject implausible input samples and flag '
          'implausible result rows (docs/node.md, "Plausibility limits"); false = no checks'),
    _pipe('plausibility.handle_force_n', 'bound of |F_handle|, N', (1.0, 1e6)),
    _pipe('plausibility.seat_force_bw', 'bound of |F_seat| in body '
          'weights (model mass times g; dimensionless)', (0.1, 100.0)),
    _pipe('plausibility.angle_rate_radps', 'bound of a segment angular '
          'speed, rad/s (inputs q1..q4 and the rows)', (0.1, 1e4)),
    _pipe('plausibility.handle_speed_mps', 'bound of the hand speed, m/s', (0.01, 1e3)),
    _pipe('plausibility.force_rate_nps', 'bound of the rate of change of '
          'every force component, N/s', (1.0, 1e9)),
    _pipe('plausibility.angle_accel_radps2', 'bound of the estimated '
          'angular accelerations of the rows, rad/s^2', (1.0, 1e9)),
    _pipe('plausibility.torque_nm', 'bound of every paper torque and '
          'Newton-Euler moment of the rows, N m', (1.0, 1e9)),
    _pipe('input.handle_height_m', 'handle height z7 in m when the joint '
         "states have no 'handle_height'", (-0.5, 1.5)),
    _pipe('input.elbow_flare_deg', 'elbow swivel closure in '
         "deg when no 'shoulder' (q5) is measured; 0 = arms in the sagittal plane",
         (-90.0, 90.0)),
    _pipe('input.reach_tolerance_m', 'slack before an arm pose is '
         'flagged unreachable, m', (0.0, 0.5)),
    _pipe('input.enforce_seat_constraint', 'project measured leg '
         'angles on the seat constraint l1 sin q1 = l2 sin q2 (the residual is reported)'),
    _pipe('input.handle_force_sense', "what handle/wrench "
         "reports: 'on_handle' = the rower's force on the handle (load cell; pull = -y), "
         "'on_hands' = the handle's force on the hands (negated once at the input)",
         choices=tuple(s.value for s in HandleForceSense)),
    _pipe('input.name_map', "sensor names to canonical ones, 'sensor:canonical' pairs "
         f"(canonical: {', '.join(CANONICAL_NAMES)}); unset = none"),
    _pipe('input.frame_id', 'frame the wrench messages must be expressed in'),
    Spec('qos.reliable_inputs', False, 'subscribe the inputs reliable (for lossless replay) '
         'instead of best effort (sensor data)'),
    Spec('qos.depth', 1000, 'keep-last depth of the input subscriptions, messages: 1 s of a 1 kHz '
         'stream, so a node held up by the scheduler catches up instead of dropping',
         (1, 100_000)),
    Spec('qos.output_depth', 10, 'keep-last depth of the reliable output publishers (a '
         'subscriber more than this many messages behind loses the oldest)', (1, 100_000)),
    Spec('output.period_s', 0.02, 'period of the pipeline step (drain inputs, pop, publish) '
         'in s; 0 = one step after every joint-state message', (0.0, 1.0)),
    Spec('output.marker_rate_hz', 30.0, 'rower/markers (visualization_msgs/MarkerArray: the '
         'stick rower, seat, rail, stretcher, handle and force arrows for Foxglove and RViz) '
         'in Hz (poses per second of sensor time); 0 = off', (0.0, 1000.0)),
    Spec('record.path', '', "'' = no recording; an existing directory gets a new bag "
         "ergorow_<YYYYmmdd_HHMMSS> per run; any other path is the bag directory itself"),
    Spec('record.max_bag_size', 0, 'split the bag at this many bytes; 0 = never, else >= '
         f'{MIN_BAG_SIZE}', (0, 2**62)),
    Spec('record.max_bag_duration_s', 0.0, 'split the bag after this many s; 0 = never',
         (0.0, 1e6)),
    Spec('rerun.mode', 'off', "Rerun sink: an .rrd file, a spawned viewer on 127.0.0.1:9876, "
         "a running viewer at rerun.url, or a gRPC server on 127.0.0.1:rerun.port",
         choices=RERUN_MODES),
    Spec('rerun.path', '', "mode 'file': the .rrd path; an existing directory (or '' = the "
         "current one) gets ergorow_<YYYYmmdd_HHMMSS>.rrd"),
    Spec('rerun.url', 'rerun+http://127.0.0.1:9876/proxy', "mode 'connect': viewer URL"),
    Spec('rerun.port', 9877, "mode 'serve': gRPC port on 127.0.0.1", (1, 65535)),
    Spec('diagnostics.period_s', 1.0, 'period of /diagnostics and of its rate measurements, s',
         (0.1, 60.0), read_only=False),
)
"""Every parameter of the node, in declaration order."""

SPEC_BY_NAME = {spec.name: spec for spec in SPECS}


def unknown_parameters(given: Iterable[str], known: Iterable[str]) -> list[str]:
    """One warning per name in ``given`` that is not in ``known``, naming the nearest.

    rclpy ignores an override of a parameter the node never declares (a misspelled
    ``-p`` or a stale line of a params file), so the node says so.

    >>> unknown_parameters(['subject.mas_kg', 'use_sim_time'],
    ...                    ['subject.mass_kg', 'use_sim_time'])  # doctest: +NORMALIZE_WHITESPACE
    ["parameter 'subject.mas_kg' is not a parameter of this node (ignored);
      did you mean 'subject.mass_kg'?"]
    """
    names = sorted(set(known))
    out = []
    for name in sorted(set(given) - set(names)):
        near = difflib.get_close_matches(name, names, n=1, cutoff=0.6)
        hint = f"; did you mean '{near[0]}'?" if near else ' (ergorow node --help lists them)'
        out.append(f"parameter '{name}' is not a parameter of this node (ignored){hint}")
    return out


def _problem(spec: Spec, value: object) -> str | None:
    """Why ``value`` is not acceptable for ``spec`` (beyond type and range), or None."""
    items = list(value) if isinstance(spec.default, tuple) else [value]
    if isinstance(value, float) and not math.isfinite(value):
        return 'must be finite'
    if spec.choices is not None and any(v not in spec.choices for v in items):
        return f'must be among {list(spec.choices)}'
    if spec.name == 'model.formulations':
        if Formulation.PAPER not in items or len(set(items)) != len(items):
            return "must include 'paper', each formulation once"
    elif spec.name == 'input.name_map':
        for item in items:
            sensor, sep, canonical = item.partition(':')
            if not sep or not sensor or canonical not in CANONICAL_NAMES:
                return (f"entry {item!r} must be 'sensor:canonical' with canonical among "
                        f'{list(CANONICAL_NAMES)}')
    elif spec.name == 'estimator.start_windows':
        try:
            parse_start_windows(items)
        except ParameterError as err:
            return str(err)
    elif spec.name == 'record.max_bag_size' and 0 < value < MIN_BAG_SIZE:
        return f'must be 0 (no split) or at least {MIN_BAG_SIZE} bytes'
    elif spec.name == 'subject.segments_file' and value and not Path(value).is_file():
        return 'must be empty or an existing YAML file'
    return None


def validate(parameters: Iterable[Parameter]) -> SetParametersResult:
    """On-set-parameters callback: refuse values the node cannot use, naming them.

    Types and ranges are enforced by rclpy from the descriptors; this checks choices, list
    entries, file existence and split sizes. Unknown names pass (``use_sim_time`` etc.).
    """
    for param in parameters:
        spec = SPEC_BY_NAME.get(param.name)
        if spec is None or param.value is None:
            continue
        problem = _problem(spec, param.value)
        if problem:
            value = list(param.value) if isinstance(spec.default, tuple) else param.value
            return SetParametersResult(successful=False,
                                       reason=f'{param.name} = {value!r}: {problem}')
    return SetParametersResult(successful=True)


@dataclass(frozen=True)
class NodeSettings:
    """What the node is built from, derived once from the parameter values."""

    pipeline: PipelineConfig
    params: SegmentParams
    reliable_inputs: bool
    depth: int
    output_depth: int
    output_period_s: float
    marker_rate_hz: float
    record_path: str
    max_bag_size: int | None
    max_bag_duration_s: float | None
    rerun_mode: str
    rerun_path: str
    rerun_url: str
    rerun_port: int
    diagnostics_period_s: float


def settings_from_values(values: Mapping[str, object]) -> NodeSettings:
    """Build the settings from ``{name: value}`` of every spec (None for an unset array).

    Raises
    ------
    ParameterError
        A combination is invalid (lag beyond half the fixed window, buffer too short,
        subject out of the table's range; :func:`~ergorow_ros.stream.live_config.
        pipeline_from_values`); the message names the field and the value.
    """
    v = {spec.name: spec.default if values.get(spec.name) is None else values[spec.name]
         for spec in SPECS}
    pipeline = pipeline_from_values({name: v[name] for name in PIPELINE_DEFAULTS})
    return NodeSettings(
        pipeline=pipeline, params=segment_params(v), reliable_inputs=v['qos.reliable_inputs'],
        depth=v['qos.depth'], output_depth=v['qos.output_depth'],
        output_period_s=v['output.period_s'], marker_rate_hz=v['output.marker_rate_hz'],
        record_path=v['record.path'], max_bag_size=v['record.max_bag_size'] or None,
        max_bag_duration_s=v['record.max_bag_duration_s'] or None,
        rerun_mode=v['rerun.mode'], rerun_path=v['rerun.path'], rerun_url=v['rerun.url'],
        rerun_port=v['rerun.port'], diagnostics_period_s=v['diagnostics.period_s'])
