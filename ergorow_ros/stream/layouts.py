"""Joint-state name layouts: a bounded cache of resolved layouts, and layout switches.

:class:`LayoutCache` resolves a message's names to a :class:`~ergorow_ros.stream.inputs.Layout`
(or the reason none fits) once per tuple of names and keeps the ``size`` most recently used
(an LRU), so a publisher sending ever new names costs a bounded amount of memory.

:class:`LayoutGate` guards the joint-state stream against a change of layout (generalised
coordinates to anatomical angles or back, or another set of names, which can change how q
is computed). A sample in another layout than the current one is held. If the stream goes
on in the current layout, the held samples are rejected (``layout_switch``) and nothing else
happens: one odd message costs only itself. After ``confirm_samples`` consecutive samples
in the new layout the switch is real: :data:`SWITCH` tells the pipeline to restart the
kinematic estimator (a discontinuity: no window mixes the two layouts), and the held
samples follow. The first layout seen is the current one.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

from ergorow_ros.errors import ParameterError
from ergorow_ros.stream.inputs import InputRejection, Layout, resolve_layout

LAYOUT_CACHE_SIZE = 64
"""Layouts kept by :class:`LayoutCache`: far more than a sensor setup uses (one or two)."""


class LayoutRejection(StrEnum):
    """Reason code of joint-state samples dropped by :class:`LayoutGate`."""

    SWITCH = 'layout_switch'


class LayoutCache:
    """Resolved layouts per tuple of names, the ``size`` most recently used kept.

    Parameters
    ----------
    name_map : sensor name -> canonical name.
    size : entries kept (>= 1).

    Examples
    --------
    >>> cache = LayoutCache({}, size=2)
    >>> cache.get(('q1', 'q2'))
    <InputRejection.NAMES: 'unknown_names'>
    >>> cache.get([f'q{k}' for k in range(1, 9)]).mode.value, len(cache)
    ('generalized', 2)
    """

    def __init__(self, name_map: Mapping[str, str], size: int = LAYOUT_CACHE_SIZE) -> None:
        if isinstance(size, bool) or not isinstance(size, int) or size < 1:
            raise ParameterError('size', size, 'must be an integer >= 1')
        self.name_map = name_map
        self.size = size
        self._entries: OrderedDict[tuple[str, ...], Layout | InputRejection] = OrderedDict()

    def __len__(self) -> int:
        return len(self._entries)

    def get(self, names: Sequence[str]) -> Layout | InputRejection:
        """The column layout of ``names``, or why none fits."""
        key = tuple(names)
        entry = self._entries.get(key)
        if entry is not None:
            self._entries.move_to_end(key)
            return entry
        canonical = [self.name_map.get(n, n) for n in key]
        if len(set(canonical)) != len(canonical):
            entry = InputRejection.DUPLICATE_NAMES
        else:
            entry = resolve_layout(key, self.name_map) or InputRejection.NAMES
        self._entries[key] = entry
        if len(self._entries) > self.size:
            self._entries.popitem(last=False)
        return entry


def layout_key(layout: Layout) -> Hashable:
    """What makes two layouts the same input: the mode and the set of canonical names."""
    return layout.mode, frozenset(layout.columns)


@dataclass(frozen=True)
class Accept:
    """Pass samples ``t`` (n,) and ``x`` (n, C) on to the pipeline."""

    t: np.ndarray
    x: np.ndarray


@dataclass(frozen=True)
class Drop:
    """``count`` samples rejected as ``layout_switch``."""

    count: int
    reason: LayoutRejection = LayoutRejection.SWITCH


class _Switch:
    def __repr__(self) -> str:
        return 'SWITCH'


SWITCH = _Switch()
"""The layout changed for good: restart the kinematic estimator before what follows."""


@dataclass
class _Held:
    key: Hashable
    t: list[np.ndarray] = field(default_factory=list)
    x: list[np.ndarray] = field(default_factory=list)
    count: int = 0


class LayoutGate:
    """Layout-switch confirmation of the joint-state stream (module notes).

    Parameters
    ----------
    confirm_samples : consecutive samples in a new layout that make it the current one
        (>= 2, so a single odd message is never a switch).
    """

    def __init__(self, confirm_samples: int = 3) -> None:
        if isinstance(confirm_samples, bool) or not isinstance(confirm_samples, int) \
                or confirm_samples < 2:
            raise ParameterError('confirm_samples', confirm_samples, 'must be an integer >= 2')
        self.confirm_samples = confirm_samples
        self.current: Hashable | None = None
        self._held: _Held | None = None

    def reset(self) -> None:
        """Drop held samples (the layout stays the current one)."""
        self._held = None

    def push(self, key: Hashable, t: np.ndarray,
             x: np.ndarray) -> list[Accept | Drop | _Switch]:
        """Route samples ``t``, ``x`` in layout ``key``; what to do with them, in order."""
        out: list[Accept | Drop | _Switch] = []
        if not t.shape[0]:
            return out
        if self.current is None:
            self.current = key
        held = self._held
        if key == self.current:
            if held is not None:
                out.append(Drop(held.count))
                self._held = None
            out.append(Accept(t, x))
            return out
        if held is not None and held.key != key:
            out.append(Drop(held.count))
            held = None
        if held is None:
            held = self._held = _Held(key)
        held.t.append(t)
        held.x.append(x)
        held.count += int(t.shape[0])
        if held.count >= self.confirm_samples:
            self.current, self._held = key, None
            out += [SWITCH, Accept(np.concatenate(held.t), np.concatenate(held.x))]
        return out

    def finish(self) -> list[Drop]:
        """End of the data: held samples of an unconfirmed switch are rejected."""
        held, self._held = self._held, None
        return [] if held is None else [Drop(held.count)]
