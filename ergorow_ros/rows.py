"""Row tables: frozen dataclasses of arrays that share axis 0 (one row per sample)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields
from functools import cache
from typing import Self

import numpy as np


class RowTable:
    """Mixin for a frozen dataclass whose first field has one row per sample.

    Fields with that many rows are sliced and joined along axis 0; others (an empty
    optional field, say) are kept as they are by :meth:`take`. A subclass defines
    ``empty(*shape)``, the table without rows, which :meth:`concatenate` returns for no rows.
    """

    def __len__(self) -> int:
        return int(getattr(self, _names(type(self))[0]).shape[0])

    def take(self, index: np.ndarray | slice) -> Self:
        """Rows ``index`` of every per-row field."""
        names = _names(type(self))
        n = int(getattr(self, names[0]).shape[0])
        return type(self)(**{name: v[index] if v.shape[:1] == (n,) else v
                             for name in names for v in (getattr(self, name),)})

    @classmethod
    def concatenate(cls, parts: Sequence[Self], *shape: int) -> Self:
        """The rows of ``parts`` in time order; ``cls.empty(*shape)`` when none has a row."""
        parts = [p for p in parts if len(p)]
        if not parts:
            return cls.empty(*shape)
        if len(parts) == 1:
            return parts[0]
        return cls(**{name: np.concatenate([getattr(p, name) for p in parts])
                      for name in _names(cls)})


@cache
def _names(cls: type) -> tuple[str, ...]:
    """The field names of a row table class, in order (looked up once per class)."""
    return tuple(f.name for f in fields(cls))


@dataclass(frozen=True)
class KinematicRows(RowTable):
    """The row schema of a kinematic sample: its stamp, state and the forces at that stamp.

    Shared by the synchroniser's output, the pipeline's results and the synthesiser's truth,
    which add their own fields after these.

    Attributes
    ----------
    stamp_ns : (N,) int64 stamps of the kinematic samples, ns.
    q, qd, qdd : (N, C) coordinates and their first and second time derivatives (the
        generalised coordinates q1..q8 in rad, rad/s, rad/s^2, C = 8, unless stated).
    seat_fz, handle_fy, handle_fz : (N,) seat force F_seat and handle force (F7y, F7z) at
        the stamps, N.

    """

    stamp_ns: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    seat_fz: np.ndarray
    handle_fy: np.ndarray
    handle_fz: np.ndarray
