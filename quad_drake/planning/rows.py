"""Constraint rows by named blocks, for both transcriptions (the output-space planner's node
rows, the direct method's rows; issue 21, docs/decisions.md, The planning core).

A transcription declares its rows once per node set as :class:`RowBlock`\\ s (name, kind, place,
bounds) with :class:`RowBlocks`, and each evaluation fills the blocks by name
(:meth:`RowBlocks.assemble`), which refuses a block whose rows and bounds differ in size, or
rows without bounds: rows and bounds cannot fall out of step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RowBlock:
    """One named block of constraint rows at a node set: its place in the rows (``rows``) and
    its bounds, ``lower <= g[rows] <= upper``."""

    name: str
    kind: str
    """What the block bounds, e.g. ``limit`` (an input or tilt limit at the nodes), ``general``,
    ``obstacle``; each transcription names its own kinds."""
    rows: slice
    lower: np.ndarray
    upper: np.ndarray

    @property
    def size(self) -> int:
        return self.rows.stop - self.rows.start


class RowBlocks:
    """The row blocks of one node set, in row order; built by :meth:`add`."""

    def __init__(self):
        self.blocks: tuple[RowBlock, ...] = ()
        self._kept_sizes = None

    def add(self, name: str, kind: str, upper, lower=None) -> None:
        """Append a block with bounds ``upper`` and ``lower`` (None: unbounded below); its name
        must be new (the evaluation fills the blocks by name)."""
        if any(b.name == name for b in self.blocks):
            raise ValueError(f"row block {name!r} is declared twice")
        start = self.blocks[-1].rows.stop if self.blocks else 0
        upper = np.asarray(upper, dtype=float).ravel()
        lower = np.full(len(upper), -np.inf) if lower is None else np.asarray(lower, dtype=float).ravel()
        if lower.shape != upper.shape:
            raise ValueError(f"row block {name!r}: {len(lower)} lower and {len(upper)} upper bounds")
        self.blocks += (RowBlock(name, kind, slice(start, start + len(upper)), lower, upper),)

    def __iter__(self):
        return iter(self.blocks)

    @property
    def rows(self) -> int:
        """How many rows the blocks hold."""
        return self.blocks[-1].rows.stop if self.blocks else 0

    def of(self, kind: str) -> tuple[RowBlock, ...]:
        """The blocks of one ``kind``, in row order."""
        return tuple(b for b in self.blocks if b.kind == kind)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lower, upper)`` of every row."""
        if not self.blocks:
            return np.zeros(0), np.zeros(0)
        return np.concatenate([b.lower for b in self.blocks]), np.concatenate([b.upper for b in self.blocks])

    def assemble(self, filled: dict) -> tuple[np.ndarray, np.ndarray]:
        """``(values (m,), Jacobian (m, n))`` from ``filled`` (block name: ``(values, Jacobian
        rows)``), in block order; an AssertionError naming a block whose rows and bounds differ
        in size, or rows without bounds."""
        parts = [filled[name] for name, _ in self._sizes]  # a KeyError names a block not filled
        if len(filled) != len(parts):
            names = {name for name, _ in self._sizes}
            raise AssertionError(f"rows without bounds: {', '.join(n for n in filled if n not in names)}")
        for (name, size), (value, _) in zip(self._sizes, parts):
            if len(value) != size:
                raise AssertionError(f"row block {name!r}: {len(value)} rows, its bounds have {size}")
        return np.concatenate([value for value, _ in parts]), np.concatenate([jacobian for _, jacobian in parts])

    @property
    def _sizes(self) -> tuple:
        """``(name, size)`` of every block, in row order (kept for the blocks as they are)."""
        if self._kept_sizes is None or self._kept_sizes[0] is not self.blocks:
            self._kept_sizes = (self.blocks, tuple((b.name, b.size) for b in self.blocks))
        return self._kept_sizes[1]
