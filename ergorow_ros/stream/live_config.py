"""The live node's pipeline settings from parameter values: one mapping for node and offline.

``ergorow_node`` declares its parameters (:mod:`ergorow_ros.ros.parameters`, typed defaults,
ranges, descriptions); the ones that shape the pipeline and the segment table are defined
here, with their defaults (:data:`PIPELINE_DEFAULTS`) and the one function that turns their
values into a :class:`~ergorow_ros.stream.pipeline.PipelineConfig`
(:func:`pipeline_from_values`). ``ergorow process --online`` reads the same values from the
same parameter file (:func:`read_params_file`), so it builds the very pipeline the node
runs, lag included, and a recording processed offline reproduces what the node published.

Estimator modes (``estimator.mode``):

* ``adaptive`` (default): :class:`~ergorow_ros.estimation.adaptive.AdaptiveFilter` with the
  arm group, ``estimator.order`` and ``estimator.lag_s``; every channel starts at
  ``estimator.start_window_s`` or its entry in ``estimator.start_windows`` and adapts after
  the warm-up (:meth:`PipelineConfig.adaptive`).
* ``fixed``: one :class:`~ergorow_ros.estimation.config.LocalPolyFilter` of
  ``estimator.window_s``, ``order`` and ``lag_s`` for every channel.
* ``channels``: fixed per-channel windows (the start windows, never adapted), e.g. the
  final windows of an earlier run (``ergorow.bandwidths`` in its bag's metadata).
"""

from __future__ import annotations

from collections.abc import Mapping
from enum import StrEnum
import math
from pathlib import Path

import yaml

from ergorow_ros.errors import ParameterError
from ergorow_ros.estimation.adaptive import AdaptiveFilter
from ergorow_ros.estimation.config import LocalPolyFilter
from ergorow_ros.model.params import SegmentParams, load_params
from ergorow_ros.model.scaling import subject_params
from ergorow_ros.stream.inputs import InputConfig
from ergorow_ros.stream.pipeline import ARM_GROUP, STRETCHER_CHANNELS, PipelineConfig
from ergorow_ros.stream.plausibility import PlausibilityLimits
from ergorow_ros.stream.sync import FORCE_CHANNELS
from ergorow_ros.topics import GENERALIZED_NAMES

NODE_NAME = 'ergorow'
"""Node name of ``ergorow_node`` (the key of its entry in a parameter file)."""


class EstimatorMode(StrEnum):
    """Values of ``estimator.mode`` (module notes)."""

    ADAPTIVE = 'adaptive'
    FIXED = 'fixed'
    CHANNELS = 'channels'


CHANNELS = (*GENERALIZED_NAMES, *(n for names in FORCE_CHANNELS.values() for n in names),
            *STRETCHER_CHANNELS)
"""Channel names that ``estimator.start_windows`` may name."""

_LIVE = PipelineConfig.adaptive()
_FIXED = PipelineConfig()
_IN = _LIVE.inputs
_LIM = PlausibilityLimits()
PLAUSIBILITY_LIMITS = ('handle_force_n', 'seat_force_bw', 'angle_rate_radps', 'handle_speed_mps',
                       'force_rate_nps', 'angle_accel_radps2', 'torque_nm')
"""The fields of :class:`PlausibilityLimits` that are parameters ``plausibility.<field>``;
the anatomical ranges keep their defaults (docs/node.md, "Plausibility limits")."""
PIPELINE_DEFAULTS: dict[str, object] = {
    'subject.preset': 'paper',
    'subject.mass_kg': 70.0,
    'subject.height_m': 1.70,
    'subject.sex': 'male',
    'subject.segments_file': '',
    'model.representation': _LIVE.representation.value,
    'model.formulations': tuple(f.value for f in _LIVE.formulations),
    'estimator.mode': EstimatorMode.ADAPTIVE.value,
    'estimator.window_s': _FIXED.filt.window_s,
    'estimator.order': _LIVE.filt.order,
    'estimator.lag_s': _LIVE.filt.lag_s,
    'estimator.start_window_s': _LIVE.filt.start_window_s,
    'estimator.start_windows': (),
    'estimator.gap_factor': _LIVE.gap_factor,
    'sync.stall_timeout_s': _LIVE.stall_timeout_s,
    'sync.max_buffer_s': _LIVE.max_buffer_s,
    'sync.confirm_samples': _LIVE.confirm_samples,
    'plausibility.enabled': True,
    **{f'plausibility.{name}': getattr(_LIM, name) for name in PLAUSIBILITY_LIMITS},
    'input.handle_height_m': _IN.handle_height_m,
    'input.elbow_flare_deg': math.degrees(_IN.elbow_flare_rad),
    'input.reach_tolerance_m': _IN.reach_tolerance_m,
    'input.enforce_seat_constraint': _IN.enforce_seat_constraint,
    'input.handle_force_sense': _IN.handle_force_sense.value,
    'input.name_map': (),
    'input.frame_id': _LIVE.frame_id,
}
"""Every parameter that shapes the pipeline or the segment table, and its default: the
node declares them with these defaults, ``ergorow process --online`` falls back to them."""


def parse_start_windows(items: object) -> dict[str, float]:
    """``{channel: window_s}`` of ``estimator.start_windows`` entries ``'channel:window_s'``.

    Raises
    ------
    ParameterError
        An entry is not ``'channel:window_s'`` with a known channel and a positive window.
    """
    out = {}
    for item in items or ():
        name, sep, value = str(item).partition(':')
        try:
            window = float(value) if sep else math.nan
        except ValueError:
            window = math.nan
        if name not in CHANNELS or not (window > 0 and math.isfinite(window)):
            raise ParameterError('estimator.start_windows', list(items),
                                 f"entry {item!r} must be 'channel:window_s' with channel among "
                                 f'{list(CHANNELS)} and a positive window in s')
        out[name] = window
    return out


def _filled(values: Mapping[str, object]) -> dict[str, object]:
    return {name: default if values.get(name) is None else values[name]
            for name, default in PIPELINE_DEFAULTS.items()}


def estimator_filter(values: Mapping[str, object]) -> LocalPolyFilter | AdaptiveFilter:
    """The filter of ``estimator.*`` (module notes); unset values take their defaults.

    The fixed window, order and lag are checked in every mode (``estimator.lag_s <=
    estimator.window_s / 2``), so switching the mode to ``fixed`` never fails.

    Raises
    ------
    ParameterError
        An unknown mode, a lag beyond half the fixed window, a bad start window.
    """
    v = _filled(values)
    try:
        mode = EstimatorMode(v['estimator.mode'])
    except ValueError:
        raise ParameterError('estimator.mode', v['estimator.mode'],
                             f'must be one of {[m.value for m in EstimatorMode]}') from None
    fixed = LocalPolyFilter(v['estimator.window_s'], v['estimator.order'], v['estimator.lag_s'])
    starts = parse_start_windows(v['estimator.start_windows'])
    if mode is EstimatorMode.FIXED:
        return fixed
    return AdaptiveFilter(order=v['estimator.order'], lag_s=v['estimator.lag_s'],
                          start_window_s=v['estimator.start_window_s'], start_windows=starts,
                          adapt=mode is EstimatorMode.ADAPTIVE, groups=(ARM_GROUP,))


def pipeline_from_values(values: Mapping[str, object]) -> PipelineConfig:
    """The node's :class:`PipelineConfig` from ``{name: value}`` (None or absent: default).

    With no values it equals :meth:`PipelineConfig.adaptive` (the node's default).

    Raises
    ------
    ParameterError
        A combination is invalid (see :func:`estimator_filter`; the buffer bound against
        the widest window and the stall timeout); the message names the field and value.
    """
    v = _filled(values)
    name_map = dict(str(item).split(':', 1) for item in v['input.name_map'])
    inputs = InputConfig(name_map=name_map, handle_height_m=v['input.handle_height_m'],
                         elbow_flare_rad=math.radians(v['input.elbow_flare_deg']),
                         reach_tolerance_m=v['input.reach_tolerance_m'],
                         enforce_seat_constraint=v['input.enforce_seat_constraint'],
                         handle_force_sense=v['input.handle_force_sense'])
    pipeline = PipelineConfig(
        filt=estimator_filter(v), gap_factor=v['estimator.gap_factor'],
        stall_timeout_s=v['sync.stall_timeout_s'], max_buffer_s=v['sync.max_buffer_s'],
        inputs=inputs, representation=v['model.representation'],
        formulations=tuple(v['model.formulations']), frame_id=v['input.frame_id'],
        confirm_samples=v['sync.confirm_samples'],
        plausibility=PlausibilityLimits(**{name: v[f'plausibility.{name}']
                                           for name in PLAUSIBILITY_LIMITS})
        if v['plausibility.enabled'] else None)
    pipeline.sync_config()  # checks the buffer bound against window and stall timeout
    return pipeline


def segment_params(values: Mapping[str, object]) -> SegmentParams:
    """The segment table: ``subject.segments_file`` if set, else the subject preset."""
    v = _filled(values)
    if v['subject.segments_file']:
        return load_params(v['subject.segments_file'])
    return subject_params(v['subject.preset'], v['subject.mass_kg'], v['subject.height_m'],
                          v['subject.sex'])


def _flatten(tree: Mapping, prefix: str = '') -> dict[str, object]:
    out: dict[str, object] = {}
    for key, value in tree.items():
        if isinstance(value, Mapping):
            out.update(_flatten(value, f'{prefix}{key}.'))
        else:
            out[f'{prefix}{key}'] = value
    return out


def read_params_file(path: str | Path, node: str = NODE_NAME) -> dict[str, object]:
    """The pipeline parameters a ROS 2 parameter file gives node ``node``.

    The file is what ``--ros-args --params-file`` takes: top-level keys are node names
    (``ergorow``, ``/ergorow``, ``/erg1/ergorow``) or the wildcard ``/**``, each with
    ``ros__parameters``, nested or dotted. Wildcard entries apply first, the node's own
    entry over them (as rclpy does). Parameters that do not shape the pipeline (recording,
    Rerun, QoS) are left out; unknown names are ignored, as the node ignores undeclared
    ones. Values are checked against the defaults' types (an int for a float is accepted).

    Raises
    ------
    ParameterError
        The file cannot be read, has no entry for ``node``, or a value has the wrong type.
    """
    path = Path(path)
    try:
        tree = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as err:
        raise ParameterError('params_file', str(path), f'cannot be read ({err})') from None
    if not isinstance(tree, Mapping):
        raise ParameterError('params_file', str(path), 'must map node names to '
                             'ros__parameters')
    want = node.strip('/')
    wild = [k for k in tree if str(k) in ('/**', '**')]
    own = [k for k in tree if str(k).strip('/') == want]
    if not wild and not own:
        raise ParameterError('params_file', str(path), f'has no entry for node {node!r} '
                             f'(keys: {sorted(map(str, tree))})')
    merged: dict[str, object] = {}
    for key in (*wild, *own):
        entry = tree[key]
        params = entry.get('ros__parameters') if isinstance(entry, Mapping) else None
        if not isinstance(params, Mapping):
            raise ParameterError('params_file', str(path),
                                 f'entry {key!r} must hold ros__parameters')
        merged.update(_flatten(params))
    out = {}
    for name, value in merged.items():
        if name not in PIPELINE_DEFAULTS:
            continue
        default = PIPELINE_DEFAULTS[name]
        if isinstance(default, tuple):
            ok = isinstance(value, list | tuple) and all(isinstance(x, str) for x in value)
            value = tuple(value) if ok else value
        elif isinstance(default, bool):
            ok = isinstance(value, bool)
        elif isinstance(default, float):
            ok = isinstance(value, int | float) and not isinstance(value, bool)
            value = float(value) if ok else value
        else:
            ok = isinstance(value, type(default)) and not isinstance(value, bool)
        if not ok:
            raise ParameterError(name, value, f'must be of the type of its default '
                                 f'{default!r} (in {path})')
        out[name] = value
    return out
