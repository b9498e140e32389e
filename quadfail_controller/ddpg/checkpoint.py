"""A DDPG training run's state on disk, so that `train(..., resume=True)` goes on exactly as if it had
not stopped.

checkpoint.pt is a torch.save'd dict of plain types and tensors (read back with weights_only=True,
which unpickles no code): the networks and optimisers, the run's bookkeeping, every random generator
(numpy's, torch's, the environment's), the exploration noise, the vehicles in flight (the vector
env's public `get_state`, its arrays as tensors) and the pending n-step transitions. buffer.npz holds
the replay buffer. Both are written under a temporary name and moved into place, the buffer first.
"""

from __future__ import annotations

import csv
import os
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch

CHECKPOINT = "checkpoint.pt"
BUFFER = "buffer.npz"


class Saveable(Protocol):
    def save(self, path: Path) -> None: ...


def save(out_dir: Path, state: dict[str, Any], buffer: Saveable) -> None:
    """Write checkpoint.pt (state) and buffer.npz (buffer) in out_dir, each replacing the last at once."""
    path = out_dir / CHECKPOINT
    torch.save(state, path.with_suffix(".tmp"))
    buffer.save(out_dir / "buffer.tmp.npz")
    os.replace(out_dir / "buffer.tmp.npz", out_dir / BUFFER)
    os.replace(path.with_suffix(".tmp"), path)


def load(out_dir: Path) -> dict[str, Any]:
    """The state `save` wrote (the buffer is read by its own `load(out_dir / BUFFER)`)."""
    state: dict[str, Any] = torch.load(out_dir / CHECKPOINT, map_location="cpu", weights_only=True)
    return state


def tensors(values: dict[str, Any]) -> dict[str, Any]:
    """numpy arrays as tensors (copies), everything else as it is: what weights_only loading accepts."""
    return {k: torch.from_numpy(v.copy()) if isinstance(v, np.ndarray) else v for k, v in values.items()}


def arrays(values: dict[str, Any]) -> dict[str, Any]:
    """The inverse of `tensors`."""
    return {k: v.numpy().copy() if isinstance(v, torch.Tensor) else v for k, v in values.items()}


def trim_csv(path: Path, key: str, upto: float) -> None:
    """Drop rows logged after the checkpoint we resume from."""
    if not path.exists():
        return
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
        fields = rows[0].keys() if rows else None
    if fields is None:
        return
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(fields))
        w.writeheader()
        w.writerows(r for r in rows if float(r[key]) <= upto)
