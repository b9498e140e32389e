"""A transport delay of whole control periods, batched: a ring buffer of (N, ...) arrays.

`push(x)` at period k stores x and returns what was pushed at period k - depth; before the line has
filled it returns `first` (eval and the sim node both give it the first measurement, or the plant's
initial rotor speeds). Depth 0 hands x straight back, the same object: the undelayed path, bit for bit.
With `shape` the ring is there from the start (zeros), and `fill(mask, x)` sets every pending entry of
some rows: the training env's vehicles start their episodes at different times. `ring` and `index` are
the line's whole state (checkpoints).
"""

from __future__ import annotations

import numpy as np


class DelayLine:
    def __init__(self, depth: int, first: np.ndarray | None = None, shape: tuple[int, ...] | None = None):
        if depth < 0:
            raise ValueError(f"a delay is 0 periods or more, got {depth}")
        self.depth = depth
        self.ring: np.ndarray | None = None if shape is None else np.zeros((depth, *shape))
        self._first = None if first is None else np.array(first, dtype=float)
        self.index = 0  # slot of the oldest entry, the one the next push returns

    def push(self, x: np.ndarray) -> np.ndarray:
        if self.depth == 0:
            return x
        if self.ring is None:
            fill = x if self._first is None else np.broadcast_to(self._first, np.shape(x))
            self.ring = np.repeat(np.asarray(fill, dtype=float)[None], self.depth, axis=0)
        out = self.ring[self.index].copy()
        self.ring[self.index] = x
        self.index = (self.index + 1) % self.depth
        return out

    def fill(self, mask: np.ndarray, x: np.ndarray) -> None:
        """Every pending entry of the rows where `mask` is True becomes x (K rows): they start again."""
        if self.depth == 0:
            return
        if self.ring is None:
            raise ValueError("fill needs a line made with its shape")
        self.ring[:, mask] = x
