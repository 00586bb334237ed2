"""Scenario sets: start states, reference paths, obstacles, forces/speeds and currents.

A :class:`ScenarioSet` is a batch of S encounters that both vehicles can simulate. The Otter uses
``surge_force`` (constant u₁, N) and starts in the steady state of that force; the unicycle uses
``speed`` (m/s). Each set carries both so one set serves both vehicles: where a set is defined by
forces, the speed is the Otter's steady surge speed for that force
(:func:`safeguard_nn.vehicles.otter.equilibrium.steady_speed`; 5–7 % above X/D₁₁ because the
payload's
weight has a surge component at the bow-down trim), and where it is defined by speeds, the force
is the one with that steady speed
(:func:`~safeguard_nn.vehicles.otter.equilibrium.surge_force_for_speed`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import torch
from torch import Tensor

from safeguard_nn.geometry import paths
from safeguard_nn.geometry.obstacles import clearance
from safeguard_nn.geometry.paths import Path

__all__ = [
    "PAPER_OBSTACLE",
    "PAPER_SURGE_FORCES_N",
    "ScenarioSet",
    "paper_evaluation_set",
    "paper_training_set",
]

#: The paper's obstacle (§4.3): centre (20 m N, 0 m E), radius 8.5 m.
PAPER_OBSTACLE = (20.0, 0.0, 8.5)
#: The paper's training surge forces: 100 … 300 N in 25 N steps — nine values (the paper's text
#: says "eight values", but that range holds nine; we use all nine, 9 × 9 = 81 scenarios).
PAPER_SURGE_FORCES_N = tuple(100.0 + 25.0 * i for i in range(9))
#: The paper's nine start positions: 1 m North, East −8 … 8 m, 2 m apart (Fig. 3).
PAPER_STARTS_EAST_M = tuple(-8.0 + 2.0 * i for i in range(9))


@dataclass(frozen=True)
class ScenarioSet:
    """A batch of S encounters.

    Attributes:
        name: short name used in logs and file names.
        start: (S, 2) NED start positions [m].
        heading: (S,) initial heading (= course for the unicycle) [rad].
        path: the S reference paths.
        theta0: (S,) initial path parameter [m].
        obstacles: (S, K, 3) rows (north, east, radius) [m].
        surge_force: (S,) constant surge force u₁ for the Otter [N].
        speed: (S,) speed over ground for the unicycle [m/s].
        current: (S, 2) constant ocean-current velocity in NED [m/s] (Otter only).
        labels: one human-readable label per scenario.
        obstacle_velocity: (S, K, 2) constant NED velocity of each obstacle [m/s]: obstacle k's
            centre at time t is ``obstacles[:, k, :2] + t·obstacle_velocity[:, k]`` (the rows of
            ``obstacles`` are the discs at t = 0). None (the default) is stored as zeros.
    """

    name: str
    start: Tensor
    heading: Tensor
    path: Path
    theta0: Tensor
    obstacles: Tensor
    surge_force: Tensor
    speed: Tensor
    current: Tensor
    labels: tuple[str, ...]
    obstacle_velocity: Tensor = None  # type: ignore[assignment]  # None: static, filled below

    def __post_init__(self) -> None:
        if self.obstacle_velocity is None:
            zeros = torch.zeros(*self.obstacles.shape[:-1], 2, dtype=self.obstacles.dtype)
            object.__setattr__(self, "obstacle_velocity", zeros)
        elif tuple(self.obstacle_velocity.shape) != (*self.obstacles.shape[:-1], 2):
            raise ValueError(
                f"obstacle_velocity has shape {tuple(self.obstacle_velocity.shape)}, expected "
                f"{(*self.obstacles.shape[:-1], 2)}"
            )

    @property
    def moving(self) -> bool:
        """Whether any obstacle of the set moves (a non-zero velocity)."""
        return bool((self.obstacle_velocity != 0).any())

    @property
    def velocity_if_moving(self) -> Tensor | None:
        """``obstacle_velocity`` when an obstacle moves, else None (static discs)."""
        return self.obstacle_velocity if self.moving else None

    def clearance(self, p: Tensor, t: Tensor) -> Tensor:
        """Clearance (N, S) [m] of positions p (N, S, 2) at times t (N,) [s] to this set's
        obstacles (moving ones at their positions at t; true radii):
        :func:`safeguard_nn.geometry.obstacles.clearance`."""
        w = self.velocity_if_moving
        return clearance(p, self.obstacles.to(p.dtype), None if w is None else w.to(p.dtype), t)

    def __len__(self) -> int:
        return int(self.start.shape[0])

    def subset(self, idx: Sequence[int]) -> ScenarioSet:
        """The scenarios ``idx`` (in that order), for any kind of path."""
        i = torch.tensor(list(idx), dtype=torch.long)
        p = self.path
        return replace(
            self,
            name=f"{self.name}_subset",
            start=self.start[i],
            heading=self.heading[i],
            path=Path(p.start[i], p.origin[i], p.heading[i], p.curvature[i]),
            theta0=self.theta0[i],
            obstacles=self.obstacles[i],
            obstacle_velocity=self.obstacle_velocity[i],
            surge_force=self.surge_force[i],
            speed=self.speed[i],
            current=self.current[i],
            labels=tuple(self.labels[j] for j in idx),
        )

    def to(
        self, dtype: torch.dtype | None = None, device: torch.device | str | None = None
    ) -> ScenarioSet:
        """Copy with every tensor converted to ``dtype`` and/or moved to ``device``."""

        def conv(t: Tensor) -> Tensor:
            return t.to(dtype=dtype, device=device)

        return replace(
            self,
            start=conv(self.start),
            heading=conv(self.heading),
            path=self.path.to(dtype, None if device is None else torch.device(device)),
            theta0=conv(self.theta0),
            obstacles=conv(self.obstacles),
            obstacle_velocity=conv(self.obstacle_velocity),
            surge_force=conv(self.surge_force),
            speed=conv(self.speed),
            current=conv(self.current),
        )


def _paper_set(name: str, forces: Tensor, speeds: Tensor, tags: list[str]) -> ScenarioSet:
    f64 = torch.float64
    east = torch.tensor(PAPER_STARTS_EAST_M, dtype=f64)
    n_s, n_f = east.numel(), forces.numel()
    start = torch.stack((torch.ones(n_s, dtype=f64), east), dim=-1).repeat(n_f, 1)
    s = start.shape[0]
    heading = torch.zeros(s, dtype=f64)  # paths go North
    obstacles = torch.tensor([PAPER_OBSTACLE], dtype=f64).expand(s, 1, 3).clone()
    labels = tuple(f"{tag} E={e:+.0f} m" for tag in tags for e in PAPER_STARTS_EAST_M)
    return ScenarioSet(
        name=name,
        start=start,
        heading=heading,
        path=paths.line(start, heading),
        theta0=torch.zeros(s, dtype=f64),
        obstacles=obstacles,
        surge_force=forces.repeat_interleave(n_s),
        speed=speeds.repeat_interleave(n_s),
        current=torch.zeros(s, 2, dtype=f64),
        labels=labels,
    )


def paper_training_set(steady_speed: Callable[[Tensor], Tensor]) -> ScenarioSet:
    """The paper's training set (Fig. 3): 9 starts × 9 surge forces = 81 scenarios.

    Scenario index = 9·i_force + i_start (forces 100 … 300 N, starts East −8 … 8 m). Each start
    has its own straight path going North from the start, so every scenario starts on its path
    with θ₀ = 0 and heading North.

    Args:
        steady_speed: maps surge forces [N] to the Otter's steady surge speeds [m/s] (stored as
            ``speed`` for the unicycle).
    """
    forces = torch.tensor(PAPER_SURGE_FORCES_N, dtype=torch.float64)
    tags = [f"u1={f:.0f} N" for f in PAPER_SURGE_FORCES_N]
    return _paper_set("paper_train", forces, steady_speed(forces).to(forces), tags)


def paper_evaluation_set(speed: float, force_for_speed: Callable[[Tensor], Tensor]) -> ScenarioSet:
    """The evaluation set of Figs. 5–6: the 9 training starts at one steady surge speed [m/s].

    Args:
        speed: the steady surge speed [m/s] (3.5 for Fig. 5, 2.2 for Fig. 6).
        force_for_speed: maps speeds [m/s] to the surge forces [N] with those steady speeds.
    """
    v = torch.tensor([speed], dtype=torch.float64)
    force = force_for_speed(v).to(v)
    return _paper_set(f"paper_eval_{speed:g}mps", force, v, [f"u={speed:g} m/s"])
