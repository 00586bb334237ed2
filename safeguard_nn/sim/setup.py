"""A ready-to-simulate closed loop (what :func:`safeguard_nn.sim.solve.run_setup` runs), and the
public door to the private fused engine: :func:`fused_engine`, :func:`on_step_grid` and
:func:`fused_cache_dir`."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import torch
from torch import Tensor, nn

from safeguard_nn.guidance.sbmpc import SbMpcParameters
from safeguard_nn.saturation.laws import Saturation
from safeguard_nn.scenarios.currents import relative_steady_velocity
from safeguard_nn.scenarios.sets import ScenarioSet
from safeguard_nn.sim._fused.packages import cache_dir
from safeguard_nn.sim._fused.rk4 import FusedRK4, step_indices
from safeguard_nn.vehicles.otter.model import OtterState
from safeguard_nn.vehicles.otter_closed_loop import OtterLoopState

__all__ = ["SimulationSetup", "apply_current", "apply_scenarios", "fused_cache_dir", "fused_engine"]
__all__ += ["on_step_grid"]


def fused_engine(system: nn.Module, step_s: float) -> FusedRK4:
    """The fused rk4 engine (AOT-compiled stages, discrete adjoint) for ``system`` at step h."""
    return FusedRK4(system, step_s)


def fused_cache_dir() -> Path:
    """Where the fused engine keeps its compiled packages (``$SAFEGUARD_NN_CACHE_DIR``, else
    ``~/.cache/safeguard_nn/aoti``, else a folder in the temp directory)."""
    return cache_dir()


def on_step_grid(t: Tensor, step_s: float) -> bool:
    """Whether the output times ``t`` lie on the grid t₀ + k h the fused engine needs."""
    try:
        step_indices(t, step_s)
    except ValueError:
        return False
    return True


@dataclass
class SimulationSetup:
    """A ready-to-simulate closed loop: the ODE function, x₀, the output times, solver args;
    ``controller``: SB-MPC's tuning when the loop is driven by it (``guidance=sbmpc``:
    :func:`~safeguard_nn.sim.sbmpc.run_sbmpc`), else None (the closed-form law)."""

    system: nn.Module
    x0: Tensor
    t: Tensor
    scenarios: ScenarioSet
    saturation: Saturation
    method: str
    options: dict[str, Any] | None
    rtol: float
    atol: float
    adjoint: bool
    rhs: Callable[[Tensor, Tensor], Tensor] | None = None
    fused: FusedRK4 | None = None
    controller: SbMpcParameters | None = None

    def __post_init__(self) -> None:
        if self.rhs is None:
            self.rhs = self.system


def apply_current(setup: SimulationSetup, current: Tensor) -> None:
    """Set the Otter closed loop's currents (S, 2) [m/s] in place, and its initial state.

    The initial state's BODY (u, v) are shifted by the change of :func:`relative_steady_velocity`,
    so each scenario keeps starting in the steady state relative to the water. Shapes, dtypes and
    tensor identities of ``setup.system.current`` and ``setup.x0`` stay the same (no
    ``torch.compile`` recompilation); ``setup.scenarios`` is replaced with the new currents.

    Args:
        setup: a :class:`SimulationSetup` of the Otter built with non-zero
            currents (so that its closed loop holds a current tensor).
        current: (S, 2) NED currents [m/s].

    Raises:
        ValueError: the setup's closed loop has no current tensor or the shape differs.
    """
    old = getattr(setup.system, "current", None)
    if not isinstance(old, Tensor):
        raise ValueError("apply_current needs an Otter setup built with non-zero currents")
    new = current.to(dtype=old.dtype, device=old.device)
    if new.shape != old.shape:
        raise ValueError(f"current shape {tuple(new.shape)} != {tuple(old.shape)}")
    heading = setup.scenarios.heading.to(dtype=old.dtype, device=old.device)
    delta = relative_steady_velocity(new, heading) - relative_steady_velocity(old, heading)
    uv = OtterLoopState.OTTER.start + OtterState.NU.start
    with torch.no_grad():
        setup.x0[..., uv : uv + 2] += delta.to(setup.x0)
        old.copy_(new)
    setup.scenarios = replace(setup.scenarios, current=old.clone())


def apply_scenarios(
    setup: SimulationSetup, sc: ScenarioSet, x0: Tensor, obstacle_side: Tensor | None = None
) -> None:
    """Put a scenario set of the same shapes into ``setup`` in place, with its initial state x0.

    Copies the path tables, obstacles (and their velocities, and the COLREG sides
    ``obstacle_side`` (S, K) of the new set where the closed loop has them), surge forces (Otter)
    or speeds (unicycle) and currents
    into the tensors the closed loop already holds, and x0 into ``setup.x0``: tensor identities,
    shapes and dtypes stay, so neither ``torch.compile`` nor the fused engine re-traces (the
    training mix, :func:`safeguard_nn.assembly.schedule.redraw`).

    Raises:
        ValueError: a table of ``sc`` or x0 has another shape than the one in ``setup``, or
            ``sc`` has currents and the closed loop was built without (or the reverse).
    """
    system = setup.system
    path = getattr(system, "path")  # noqa: B009 - every closed loop holds its path
    pairs: list[tuple[str, Tensor, Tensor]] = [
        ("path.start", path.start, sc.path.start),
        ("path.origin", path.origin, sc.path.origin),
        ("path.heading", path.heading, sc.path.heading),
        ("path.curvature", path.curvature, sc.path.curvature),
        ("obstacles", _tensor(system, "obstacles"), sc.obstacles),
        ("x0", setup.x0, x0),
    ]
    if isinstance(getattr(system, "obstacle_velocity", None), Tensor):
        velocity = _tensor(system, "obstacle_velocity")
        pairs.append(("obstacle_velocity", velocity, sc.obstacle_velocity))
        if isinstance(getattr(system, "obstacle_side", None), Tensor):
            if obstacle_side is None:
                raise ValueError("the closed loop has COLREG sides: pass those of the new set")
            pairs.append(("obstacle_side", _tensor(system, "obstacle_side"), obstacle_side))
    elif sc.moving:
        raise ValueError("the set has moving obstacles, the closed loop was built without")
    if hasattr(system, "surge_force"):
        pairs.append(("surge_force", _tensor(system, "surge_force"), sc.surge_force))
    if isinstance(getattr(system, "speed", None), Tensor):
        pairs.append(("speed", _tensor(system, "speed"), sc.speed))
    current = getattr(system, "current", None)
    if isinstance(current, Tensor):
        pairs.append(("current", current, sc.current))
    elif bool((sc.current != 0).any()):
        raise ValueError("the scenario set has currents, the closed loop was built without")
    for name, old, new in pairs:
        if tuple(new.shape) != tuple(old.shape):
            raise ValueError(f"{name}: shape {tuple(new.shape)} != {tuple(old.shape)}")
    with torch.no_grad():
        for _, old, new in pairs:
            old.copy_(new.to(old.dtype))
    setup.scenarios = replace(sc, current=sc.current.to(setup.x0))


def _tensor(system: nn.Module, name: str) -> Tensor:
    value = getattr(system, name)
    if not isinstance(value, Tensor):
        raise ValueError(f"the closed loop's {name} is not a tensor: {type(value).__name__}")
    return value
