"""Sensor noise: zero-mean Gaussian added to the measured state, per state, per run.

Run k draws from its own generator seeded (seed, k, 1), so a run's noise is the same whether it flies
alone or in a batch. Draws come in blocks to keep the per-step cost off the Python loop.
"""

from __future__ import annotations

import numpy as np

from quadfail_core.state import N_STATES

BLOCK = 1024  # control steps of noise drawn at once per run


class SensorNoise:
    def __init__(self, std, seed: int, runs: int, first_run: int = 0):
        self.std = np.asarray(std, dtype=float).reshape(N_STATES)
        self.enabled = bool(np.any(self.std > 0.0))
        self.generators = [np.random.default_rng([seed, first_run + k, 1]) for k in range(runs)] if self.enabled else []
        self._block = np.zeros((0, runs, N_STATES))
        self._next = 0

    def apply(self, state: np.ndarray) -> np.ndarray:
        """state (N, 12) plus one draw of noise (the state itself when noise is off)."""
        if not self.enabled:
            return state
        if self._next == len(self._block):
            self._block = np.stack([g.standard_normal((BLOCK, N_STATES)) for g in self.generators], axis=1)
            self._next = 0
        draw = self._block[self._next]
        self._next += 1
        return state + draw * self.std
