"""Row tables: frozen dataclasses of arrays that share axis 0 (one row per sample)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import fields, replace
from typing import Self

import numpy as np


class RowTable:
    """Mixin for a frozen dataclass whose first field has one row per sample.

    Fields with that many rows are sliced and joined along axis 0; others (an empty
    optional field, say) are kept as they are by :meth:`take`.
    """

    def __len__(self) -> int:
        return int(getattr(self, fields(self)[0].name).shape[0])

    def take(self, index: np.ndarray | slice) -> Self:
        """Rows ``index`` of every per-row field."""
        n = len(self)
        return replace(self, **{f.name: v[index] for f in fields(self)
                                if (v := getattr(self, f.name)).shape[:1] == (n,)})

    @classmethod
    def join(cls, parts: Sequence[Self], empty: Self) -> Self:
        """The rows of ``parts`` in order; ``empty`` when none has a row."""
        parts = [p for p in parts if len(p)]
        if not parts:
            return empty
        return cls(**{f.name: np.concatenate([getattr(p, f.name) for p in parts])
                      for f in fields(cls)})
