"""Initial conditions of the Otter: hydrostatic equilibrium at rest and straight-line steady states.

Scenarios start in the steady state of their surge force (:func:`steady_state`): constant surge
speed u, heave velocity w, down position and trim (pitch) such that ν̇ = 0 and the vessel moves
horizontally (ḋ = 0), heading and horizontal position as given, v = p = q = r = 0, no current.
A scenario that wants another start (e.g. at rest) says so and builds its own state.

Both solvers run Newton's method on the model's own generalised-force balance (F = M(ν̇ − Dν_c),
see :meth:`Otter.generalized_force`) with the exact Jacobian from autograd; the Newton loop runs
over iterations only and is vectorised over the batch.

Model note: in the pinned PVS model the payload weight g₀(η) rotates with the attitude while the
hull's restoring forces are the linear G η_Θ, so at a trimmed attitude θ ≠ 0 the payload weight has
a surge component −m_p g sin θ that nothing balances. Hence the "equilibrium at rest" (zero
velocity, heave/roll/pitch balanced) leaves a small surge force (≈ 6 N at the default trim of
≈ −1.5°) and is not an exact rest point of the full model; with a surge force the steady state
accounts for this term exactly (X − D11 u − m_p g sin θ = 0).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence

import torch
from torch import Tensor

from safeguard_nn.vehicles.otter.model import Otter, OtterState
from safeguard_nn.vehicles.quaternion import quat_from_euler

__all__ = ["hydrostatic_equilibrium", "steady_state"]

_log = logging.getLogger(__name__)

_MAX_ITER = 50


def _newton(fn: Callable[[Tensor], Tensor], z0: Tensor, scale: Tensor) -> Tensor:
    """Solve ``fn(z) = 0`` for z (..., k) by Newton's method (batched, autograd Jacobian).

    ``scale`` (k,) is a typical magnitude of each residual (e.g. the vessel's weight for forces);
    converged when every |residual| ≤ 256 ε · scale or every Newton step ≤ 256 ε (1 + |z|).
    """
    z = z0.detach().clone()
    k = z.shape[-1]
    tol = 256.0 * torch.finfo(z.dtype).eps
    for _ in range(_MAX_ITER):
        with torch.enable_grad():
            zg = z.detach().requires_grad_(True)
            res = fn(zg)
            rows = [
                torch.autograd.grad(res[..., i].sum(), zg, retain_graph=i < k - 1)[0]
                for i in range(k)
            ]
        res = res.detach()
        if bool((res.abs() <= tol * scale).all()):
            return z
        J = torch.stack(rows, dim=-2)
        step = torch.linalg.solve(J, -res[..., None])[..., 0]
        z = z + step
        if bool((step.abs() <= tol * (1.0 + z.abs())).all()):
            return z
    res = fn(z).detach()
    _log.warning("Newton did not converge: max residual %.3g", float(res.abs().max()))
    return z


def _zero_tau(model: Otter, shape: torch.Size) -> Tensor:
    return torch.zeros(*shape, 6, dtype=model.dtype, device=model.M.device)


def hydrostatic_equilibrium(model: Otter) -> tuple[float, float, float]:
    """Down position, roll and pitch at rest: (p_z [m], φ [rad], θ [rad]).

    Solves the heave, roll and pitch force balance of the model with zero velocity and zero input
    (Newton). See the module note: the surge force −m_p g sin θ that remains is not balanced.
    """
    dev, dt = model.M.device, model.dtype
    nu = torch.zeros(6, dtype=dt, device=dev)
    tau = _zero_tau(model, torch.Size())

    def residual(z: Tensor) -> Tensor:
        pos = torch.stack((torch.zeros_like(z[0]), torch.zeros_like(z[0]), z[0]))
        x = OtterState.pack(pos, quat_from_euler(z[1], z[2], torch.zeros_like(z[0])), nu)
        F, _ = model.generalized_force(x, tau)
        return F[2:5]

    weight = model.m_total * model.params.g
    scale = torch.full((3,), weight, dtype=dt, device=dev)
    z = _newton(residual, torch.zeros(3, dtype=dt, device=dev), scale)
    return float(z[0]), float(z[1]), float(z[2])


def steady_state(
    model: Otter,
    surge_force: Tensor | float | Sequence[float],
    heading: Tensor | float = 0.0,
    position_ne: Tensor | None = None,
) -> Tensor:
    """Straight-line steady state x (..., 13) for constant surge forces X (...) [N].

    Unknowns (u, w, p_z, φ, θ); equations: surge, heave, roll and pitch force balance (so ν̇ = 0)
    and ḋ = −u sin θ + w cos θ cos φ = 0 (horizontal motion), with v = p = q = r = 0 and no
    current. Sway and yaw are balanced by port/starboard symmetry (checked, logged otherwise).

    Args:
        model: The plant.
        surge_force: Surge forces X [N], any shape (...).
        heading: Heading ψ [rad], broadcast against ``surge_force``.
        position_ne: Horizontal position (..., 2) [m]; default zero.

    Returns:
        x (..., 13) with the batch shape of ``surge_force`` (broadcast with ``heading`` and
        ``position_ne``), dtype and device of the model; no gradient.
    """
    dev, dt = model.M.device, model.dtype
    X = torch.as_tensor(surge_force, dtype=dt, device=dev).detach()
    psi = torch.as_tensor(heading, dtype=dt, device=dev).detach()
    X, psi = torch.broadcast_tensors(X, psi)
    shape = X.shape
    tau = torch.zeros(*shape, 6, dtype=dt, device=dev)
    tau[..., 0] = X
    zero = torch.zeros(shape, dtype=dt, device=dev)

    def state(z: Tensor) -> Tensor:
        u, w, down, roll, pitch = z.unbind(-1)
        pos = torch.stack((zero, zero, down), dim=-1)
        nu = torch.stack((u, zero, w, zero, zero, zero), dim=-1)
        return OtterState.pack(pos, quat_from_euler(roll, pitch, zero), nu)

    def residual(z: Tensor) -> Tensor:
        x = state(z)
        F, _ = model.generalized_force(x, tau)
        down_rate = model.velocity_ned(x)[..., 2]
        return torch.stack((F[..., 0], F[..., 2], F[..., 3], F[..., 4], down_rate), dim=-1)

    d11 = float(model.D[0, 0])
    z0 = torch.stack((X / d11, zero, zero, zero, zero), dim=-1)
    weight = model.m_total * model.params.g
    scale = torch.tensor([weight, weight, weight, weight, 1.0], dtype=dt, device=dev)
    z = _newton(residual, z0, scale)

    x = state(z)
    F, _ = model.generalized_force(x, tau)
    unbalanced = F[..., [1, 5]].abs().max() if F.numel() else torch.zeros(())
    if float(unbalanced) > 1e-6 * (1.0 + float(X.abs().max() if X.numel() else 0.0)):
        _log.warning("steady_state: sway/yaw not balanced (%.3g); asymmetric vessel?", unbalanced)

    # Set heading and horizontal position (neither enters the still-water force balance).
    u, w, down, roll, pitch = z.unbind(-1)
    ne = (
        torch.zeros(*shape, 2, dtype=dt, device=dev)
        if position_ne is None
        else torch.as_tensor(position_ne, dtype=dt, device=dev).detach()
    )
    nu = torch.stack((u, zero, w, zero, zero, zero), dim=-1)
    q = quat_from_euler(roll, pitch, psi)
    pos_d = down[..., None]
    ne, pos_d, q, nu = _lead(ne, pos_d, q, nu)
    return torch.cat((ne, pos_d, q, nu), dim=-1)


def _lead(*ts: Tensor) -> list[Tensor]:
    """Broadcast leading dimensions of tensors with different trailing sizes (helper)."""
    shape = torch.broadcast_shapes(*(t.shape[:-1] for t in ts))
    return [t.expand(*shape, t.shape[-1]) for t in ts]


def steady_speed(model: Otter, surge_force: Tensor) -> Tensor:
    """Steady surge speed u [m/s] of surge forces X (...) [N], from :func:`steady_state`."""
    return steady_state(model, surge_force)[..., OtterState.U]


def surge_force_for_speed(model: Otter, speed: Tensor | float, iterations: int = 30) -> Tensor:
    """The constant surge force X [N] whose steady surge speed is ``speed`` [m/s] (secant method).

    Starts from the linear-damping guess X = D₁₁ u and converges to ~1e-12 m/s in a few steps.
    """
    u = torch.as_tensor(speed, dtype=model.dtype, device=model.M.device).detach()
    d11 = float(model.D[0, 0])
    x0, x1 = u * d11, u * d11 * 0.95
    f0, f1 = steady_speed(model, x0) - u, steady_speed(model, x1) - u
    for _ in range(iterations):
        denom = torch.where((f1 - f0).abs() > 0, f1 - f0, torch.ones_like(f1))
        x2 = torch.where((f1 - f0).abs() > 0, x1 - f1 * (x1 - x0) / denom, x1)
        x0, f0 = x1, f1
        x1, f1 = x2, steady_speed(model, x2) - u
        if float(f1.abs().max()) < 1e-12:
            break
    return x1
