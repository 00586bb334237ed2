"""The training mix (``scenario=mixed_train``): the paper's 81 plus random encounters, redrawn.

Every training iteration k simulates the paper's training set (Fig. 3, the same 81 scenarios
each time) next to ``count`` random encounters (:mod:`safeguard_nn.scenarios.random`: lines,
circles and waypoint paths, 1 … ``max_obstacles`` obstacles, starts off the path and off its
direction, currents up to ``current_speed_max``) drawn with the seed
:func:`iteration_seed` (``seed``, k). A run resumed at iteration k therefore draws the same
encounters as the uninterrupted run. The tables of every draw are padded to the same shapes
(:data:`MIX_PIECES` path pieces, ``max_obstacles`` obstacles), so the compiled closed loop is
reused; see docs/training.md.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor

from safeguard_nn.geometry import paths
from safeguard_nn.geometry.paths import Path
from safeguard_nn.scenarios.sets import ScenarioSet

__all__ = ["MIX_PIECES", "SEED_OFFSET", "concat_sets", "iteration_seed"]

#: Path pieces every mixed set is padded to: a 5-waypoint path has 10 (4 legs, 4 arcs, 2 ends).
MIX_PIECES = 10
#: Offset of the training draws' seeds, keeping them apart from evaluation seeds (0, 1, 777, …).
SEED_OFFSET = 1_000_000


def iteration_seed(seed: int, iteration: int) -> int:
    """Seed of the random encounters of training iteration ``iteration`` (≥ 0).

    ``SEED_OFFSET + 10_000·seed + iteration``: a pure function of (seed, iteration), so a resumed
    run draws what the uninterrupted run drew; distinct for iterations < 10,000.
    """
    if iteration < 0:
        raise ValueError(f"iteration must be >= 0, got {iteration}")
    return SEED_OFFSET + 10_000 * int(seed) + int(iteration)


def _pad_obstacles(obstacles: Tensor, k: int) -> Tensor:
    """Pad (S, K, c) to (S, k, c) by repeating each scenario's last obstacle (changes nothing;
    c = 3 for the discs, 2 for their velocities)."""
    have = obstacles.shape[1]
    if have > k:
        raise ValueError(f"a scenario has {have} obstacles, more than the {k} of the mix")
    return torch.cat((obstacles, obstacles[:, -1:, :].expand(-1, k - have, -1)), 1)


def _check_pieces(p: Path, pieces: int) -> None:
    if p.start.shape[1] > pieces:
        raise ValueError(f"a path has {p.start.shape[1]} pieces, more than the {pieces} of the mix")


def concat_sets(
    sets: Sequence[ScenarioSet], name: str, pieces: int = MIX_PIECES, obstacles: int = 3
) -> ScenarioSet:
    """Concatenate scenario sets, padded to ``pieces`` path pieces and ``obstacles`` obstacles."""
    if not sets:
        raise ValueError("concat_sets needs at least one set")
    dt = sets[0].start.dtype
    padded = [s.to(dt) for s in sets]
    for s in padded:
        _check_pieces(s.path, pieces)

    def cat(field: str) -> Tensor:
        return torch.cat([getattr(s, field) for s in padded], 0)

    path = paths.concat([s.path for s in padded], pieces)
    return ScenarioSet(
        name=name,
        start=cat("start"),
        heading=cat("heading"),
        path=path,
        theta0=cat("theta0"),
        obstacles=torch.cat([_pad_obstacles(s.obstacles, obstacles) for s in padded], 0),
        obstacle_velocity=torch.cat(
            [_pad_obstacles(s.obstacle_velocity, obstacles) for s in padded], 0
        ),
        surge_force=cat("surge_force"),
        speed=cat("speed"),
        current=cat("current"),
        labels=tuple(label for s in padded for label in s.labels),
    )
