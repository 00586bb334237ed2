"""The random-number state a run saves and restores (checkpoints, bit-identical resume)."""

from __future__ import annotations

import random
from typing import Any

import torch

__all__ = ["rng_state", "set_rng_state"]


def rng_state() -> dict[str, Any]:
    """The states of torch's CPU generator and Python's ``random`` (plain data for a checkpoint)."""
    return {"torch": torch.get_rng_state(), "python": random.getstate()}


def set_rng_state(state: dict[str, Any]) -> None:
    """Restore a state of :func:`rng_state` (also after a ``weights_only`` load: tuples as
    lists)."""
    torch.set_rng_state(state["torch"])
    py = state["python"]
    random.setstate((py[0], tuple(py[1]), py[2]))
