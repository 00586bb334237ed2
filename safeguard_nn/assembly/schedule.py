"""Training sets that change every iteration (``scenario=mixed_train``): the schedule of draws
and the in-place redraw of a built setup (the compiled closed loop is reused)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from safeguard_nn.assembly.build import (
    PAPER_SET_SIZE,
    OtterParts,
    mixed_training_set,
    otter_initial_state,
    otter_parts,
)
from safeguard_nn.assembly.moving import colreg_sides
from safeguard_nn.config.scenario_kinds import MixedTrainScenario
from safeguard_nn.config.schema import RunConfig
from safeguard_nn.scenarios.sets import ScenarioSet
from safeguard_nn.sim.setup import SimulationSetup, apply_scenarios
from safeguard_nn.vehicles.otter_closed_loop import OtterClosedLoop
from safeguard_nn.vehicles.unicycle import UnicycleClosedLoop

__all__ = ["ScenarioSchedule", "redraw", "scenario_schedule"]


@dataclass(frozen=True)
class ScenarioSchedule:
    """A training set redrawn every iteration (``scenario=mixed_train``).

    Attributes:
        draw: iteration → the scenario set of that iteration (same shapes every time).
        fixed: the first ``fixed`` scenarios are the same in every draw (the paper's 81); the
            trainer selects ``best.ckpt`` on their loss, which is comparable across iterations.
    """

    draw: Callable[[int], ScenarioSet]
    fixed: int


def scenario_schedule(cfg: RunConfig, parts: OtterParts | None = None) -> ScenarioSchedule | None:
    """The schedule of a redrawn training set (``scenario=mixed_train``), else None (the set of
    :func:`build_scenarios` every iteration); every draw takes its speed maps from ``parts``
    (the run's Otter; built from ``cfg`` when None)."""
    if not isinstance(cfg.scenario, MixedTrainScenario):
        return None
    parts = parts or otter_parts(cfg)
    return ScenarioSchedule(
        lambda iteration: mixed_training_set(cfg, iteration, parts), PAPER_SET_SIZE
    )


def redraw(setup: SimulationSetup, sc: ScenarioSet) -> None:
    """Put the scenario set ``sc`` (same shapes) into ``setup`` in place, with its initial state
    (:func:`~safeguard_nn.sim.setup.apply_scenarios`; the compiled closed loop is reused), with
    the COLREG sides of the new draw when the closed loop has them (``safeguard.side=colreg``)."""
    system = setup.system
    sc = sc.to(setup.x0.dtype, setup.x0.device)
    if isinstance(system, OtterClosedLoop):
        x0 = otter_initial_state(system, sc)
    elif isinstance(system, UnicycleClosedLoop):
        x0 = system.initial_state(sc.start, sc.theta0)
    else:
        raise TypeError(f"cannot redraw scenarios of {type(system).__name__}")
    side = colreg_sides(sc) if system.obstacle_side is not None else None
    apply_scenarios(setup, sc, x0, side)
