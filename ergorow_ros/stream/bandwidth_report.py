"""What the estimator chose, for people: /diagnostics, bag metadata, the printed summary.

One source for every place the chosen bandwidths show: :func:`channel_states` (per channel,
the window in use, its target, cutoff, noise estimate and state at a stamp, from
:meth:`Pipeline.bandwidths <ergorow_ros.stream.pipeline.Pipeline.bandwidths>`),
:func:`estimator_settings` (the configured filter), :func:`estimator_status` (a
``/diagnostics`` status), :func:`update_status` (the status of one update, the history an
offline run writes on ``/diagnostics``), :func:`bag_metadata` (the output bag's
``custom_data``) and :func:`summary_lines` (``ergorow process``).

States: ``fixed`` (a fixed filter, or per-channel windows that never adapt), ``warmup``
(the start window, no target yet), ``adapting`` (moving towards its target),
``on_target``.
"""

from __future__ import annotations

from collections.abc import Sequence
import json
import math

import numpy as np

from ergorow_ros.estimation.adaptive import AdaptiveFilter, BandwidthUpdate, ChannelBandwidth
from ergorow_ros.estimation.config import LocalPolyFilter
from ergorow_ros.estimation.kernels import kernel_cutoff_product
from ergorow_ros.stream.pipeline import Pipeline
from ergorow_ros.stream.sync import FORCE_CHANNELS
from ergorow_ros.topics import GENERALIZED_NAMES

METADATA_SETTINGS = 'ergorow.estimator'
"""``custom_data`` key of the estimator settings (JSON)."""
METADATA_BANDWIDTHS = 'ergorow.bandwidths'
"""``custom_data`` key of the per-channel windows at the last row (JSON)."""
FIXED_CHANNELS = (*GENERALIZED_NAMES, *(n for names in FORCE_CHANNELS.values() for n in names))
"""Channels reported for a fixed filter (all share its window)."""
STATES = ('fixed', 'warmup', 'adapting', 'on_target')
_ON_TARGET = 1e-6
"""Relative difference below which a window is at its target."""


def _finite(value: float, digits: int = 6) -> float | None:
    return round(float(value), digits) if math.isfinite(value) else None


def estimator_settings(filt: LocalPolyFilter | AdaptiveFilter) -> dict[str, object]:
    """The configured filter as plain values (JSON-ready)."""
    if isinstance(filt, LocalPolyFilter):
        return {'mode': 'fixed', 'window_s': filt.window_s, 'order': filt.order,
                'lag_s': filt.lag_s, 'kernel': filt.kernel}
    return {'mode': 'adaptive' if filt.adapt else 'channels', 'order': filt.order,
            'lag_s': filt.lag_s, 'kernel': filt.kernel, 'method': filt.method,
            'start_window_s': filt.start_window_s,
            'start_windows': dict(filt.start_windows),
            'lookahead_s': filt.lookahead_s, 'warmup_s': filt.warmup_s,
            'max_rate_octaves_per_s': filt.max_rate,
            'groups': [list(g) for g in filt.groups]}


def state_of(b: ChannelBandwidth, adapt: bool) -> str:
    """The state (:data:`STATES`) of one channel's :class:`ChannelBandwidth`."""
    if not adapt:
        return 'fixed'
    if not b.settled or not math.isfinite(b.target_s):
        return 'warmup'
    return 'on_target' if abs(b.window_s / b.target_s - 1.0) <= _ON_TARGET else 'adapting'


def channel_states(pipeline: Pipeline, stamp_ns: int | None = None) -> dict[str, dict]:
    """Per channel: ``window_s``, ``target_s``, ``cutoff_hz``, ``noise_std``, ``state``.

    At ``stamp_ns`` (default the newest row). A fixed filter gives every channel of the
    three streams its one window; empty before the first row of an adaptive filter.
    """
    filt = pipeline.config.filt
    if isinstance(filt, LocalPolyFilter):
        fc = kernel_cutoff_product(filt.order, filt.kernel) / filt.window_s
        return {name: {'window_s': filt.window_s, 'target_s': None, 'cutoff_hz': _finite(fc, 3),
                       'noise_std': None, 'state': 'fixed'}
                for name in FIXED_CHANNELS}
    return {name: {'window_s': _finite(b.window_s), 'target_s': _finite(b.target_s),
                   'cutoff_hz': _finite(b.cutoff_hz, 3), 'noise_std': _finite(b.noise_std, 9),
                   'state': state_of(b, filt.adapt)}
            for name, b in pipeline.bandwidths(stamp_ns).items()}


def _flat(channels: dict[str, dict]) -> dict[str, object]:
    return {f'{key}.{name}': ('nan' if value is None else value)
            for name, values in channels.items() for key, value in values.items()}


def estimator_status(pipeline: Pipeline, name: str) -> tuple[str, str, str, dict]:
    """The ``/diagnostics`` status ``name`` of the estimator: settings and every channel.

    Keys: ``mode``, ``order``, ``lag_s``, and per channel ``window_s.<ch>``,
    ``target_s.<ch>``, ``cutoff_hz.<ch>``, ``noise_std.<ch>``, ``state.<ch>``
    (docs/node.md). Level OK; the message counts the channels per state.
    """
    filt = pipeline.config.filt
    settings = estimator_settings(filt)
    channels = channel_states(pipeline)
    counts = {s: sum(c['state'] == s for c in channels.values()) for s in STATES}
    text = (f"{settings['mode']}: " + ', '.join(f'{n} {s}' for s, n in counts.items() if n)
            if channels else f"{settings['mode']}: no rows yet")
    values = {'mode': settings['mode'], 'order': settings['order'],
              'lag_s': settings['lag_s'], **_flat(channels)}
    return name, 'ok', text, values


def update_status(updates: Sequence[BandwidthUpdate], name: str) -> tuple[str, str, str, dict]:
    """A status of the updates of one stamp (every stream's): window, target, noise."""
    values: dict[str, object] = {'update_stamp_ns': int(updates[0].stamp_ns),
                                 'applies_ns': int(updates[0].applies_ns)}
    for u in updates:
        for k, ch in enumerate(u.names):
            values[f'window_s.{ch}'] = _finite(u.window_s[k])
            values[f'target_s.{ch}'] = _finite(u.target_s[k])
            values[f'noise_std.{ch}'] = _finite(u.noise_std[k], 9)
    values = {k: ('nan' if v is None else v) for k, v in values.items()}
    return name, 'ok', 'estimator update', values


def group_updates(updates: dict[str, list[BandwidthUpdate]]) -> list[list[BandwidthUpdate]]:
    """Updates of :meth:`Pipeline.pop_bandwidth_updates`, grouped by stamp, in stamp order."""
    by_stamp: dict[int, list[BandwidthUpdate]] = {}
    for stream_updates in updates.values():
        for u in stream_updates:
            by_stamp.setdefault(int(u.stamp_ns), []).append(u)
    return [by_stamp[k] for k in sorted(by_stamp)]


def bag_metadata(pipeline: Pipeline) -> dict[str, str]:
    """The output bag's ``custom_data``: settings and final per-channel windows, as JSON."""
    return {METADATA_SETTINGS: json.dumps(estimator_settings(pipeline.config.filt),
                                          sort_keys=True),
            METADATA_BANDWIDTHS: json.dumps(channel_states(pipeline), sort_keys=True)}


def summary_lines(settings: dict, channels: dict[str, dict]) -> list[str]:
    """The printed summary of :func:`estimator_settings` and :func:`channel_states`.

    The settings, then each channel's window (s), cutoff (Hz) and state at the last row.
    """
    lag = settings['lag_s']
    head = (f"estimator: {settings['mode']}, order {settings['order']}, "
            + ('centred (zero phase)' if lag is None else f'lag {lag:g} s'))
    if settings['mode'] == 'fixed':
        return [head + f", window {settings['window_s']:g} s on every channel"]
    if not channels:
        return [head + ', no rows']
    names = list(channels)
    width = max(9, *(len(n) for n in names))
    rows = [head + ' (windows at the last row):',
            '  ' + ' '.join(f'{n:>{width}}' for n in ['channel', *names])]
    for key, label, fmt in (('window_s', 'window s', '.3f'), ('cutoff_hz', 'cutoff Hz', '.1f')):
        cells = [format(channels[n][key], fmt) if channels[n][key] is not None else 'nan'
                 for n in names]
        rows.append('  ' + ' '.join(f'{c:>{width}}' for c in [label, *cells]))
    states = [channels[n]['state'] for n in names]
    rows.append('  ' + ' '.join(f'{c:>{width}}' for c in ['state', *states]))
    return rows


def windows_now(pipeline: Pipeline, stamp_ns: np.ndarray) -> dict[str, np.ndarray]:
    """Per channel, the window (s) at every stamp (empty for a fixed filter)."""
    return pipeline.windows_at(stamp_ns) if pipeline.adaptive and len(stamp_ns) else {}
