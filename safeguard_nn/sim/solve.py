"""One verb to simulate any closed loop of the package with torchdiffeq."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from torch import Tensor
from torchdiffeq import odeint, odeint_adjoint

from safeguard_nn.sim.sbmpc import run_sbmpc
from safeguard_nn.sim.setup import SimulationSetup
from safeguard_nn.vehicles.closed_loop import ClosedLoop
from safeguard_nn.vehicles.trajectory import Trajectory

__all__ = ["integrate", "run_setup", "simulate"]


def integrate(
    system: Callable[[Tensor, Tensor], Tensor],
    x0: Tensor,
    t: Tensor,
    method: str = "rk4",
    options: dict[str, Any] | None = None,
    rtol: float = 1e-7,
    atol: float = 1e-9,
) -> Tensor:
    """The states (N, S, n_x) of ``system`` at times ``t`` from ``x0``: torchdiffeq's ``odeint``,
    the one integrator of :func:`simulate` and of the Gymnasium environments (arguments as
    :func:`simulate`'s)."""
    return odeint(system, x0, t, rtol=rtol, atol=atol, method=method, options=options)


def simulate(
    system: ClosedLoop,
    x0: Tensor,
    t: Tensor,
    method: str = "rk4",
    options: dict[str, Any] | None = None,
    rtol: float = 1e-7,
    atol: float = 1e-9,
    adjoint: bool = False,
) -> Trajectory:
    """Integrate ``system`` from ``x0`` and return the :class:`Trajectory` at times ``t``.

    Args:
        system: an ``nn.Module`` with ``forward(t, x)`` and ``trajectory(t, xs)``.
        x0: initial states (S, n_x).
        t: output times [s], (N,), increasing.
        method: any torchdiffeq method name ("rk4", "dopri5", "euler", ...).
        options: solver options, e.g. ``{"step_size": 0.05}`` for fixed-step methods.
        rtol, atol: tolerances of adaptive methods.
        adjoint: use ``torchdiffeq.odeint_adjoint`` (memory O(1) in the number of steps) instead
            of backpropagating through the solver's operations.
    """
    if adjoint:
        params = tuple(p for p in system.parameters() if p.requires_grad)  # type: ignore[attr-defined]
        xs = odeint_adjoint(
            system,
            x0,
            t,
            rtol=rtol,
            atol=atol,
            method=method,
            options=options,
            adjoint_params=params,
        )
    else:
        xs = integrate(system, x0, t, method, options, rtol, atol)
    return system.trajectory(t, xs)


def run_setup(setup: SimulationSetup, constant_guidance: bool = False) -> Trajectory:
    """Simulate a :class:`SimulationSetup` (with its fused integrator when it has one).

    ``constant_guidance``: with the fused integrator and a recorded graph, the Otter
    trajectory's guidance outputs are the solver's records, without gradient (the closed
    loop's ``trajectory``; the unicycle always re-evaluates them); the default differentiates
    every field. A setup with an SB-MPC ``controller`` runs it
    (:func:`~safeguard_nn.sim.sbmpc.run_sbmpc`, the setup's solver between decisions).
    """
    if setup.controller is not None:
        solver: dict[str, Any] = {"method": setup.method, "options": setup.options}
        solver |= {"rtol": setup.rtol, "atol": setup.atol}
        loop: Any = setup.system  # a BehaviourLoop: built with the controller's table
        return run_sbmpc(loop, setup.controller, setup.x0, setup.t, integrate, solver)
    if setup.fused is not None:
        xs, rec = setup.fused.solve_with_record(setup.x0, setup.t)
        return setup.system.trajectory(  # type: ignore[operator]
            setup.t, xs, rec, constant_guidance=constant_guidance
        )
    return simulate(
        setup.rhs,  # type: ignore[arg-type]
        setup.x0,
        setup.t,
        method=setup.method,
        options=setup.options,
        rtol=setup.rtol,
        atol=setup.atol,
        adjoint=setup.adjoint,
    )
