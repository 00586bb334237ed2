"""Unit-quaternion helpers: conventions against Fossen's formulas and norm preservation."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from torchdiffeq import odeint

from safeguard_nn.geometry.plane import unit
from safeguard_nn.vehicles.otter.autopilot import CourseAutopilot
from safeguard_nn.vehicles.otter.equilibrium import steady_state
from safeguard_nn.vehicles.otter.model import Otter, OtterODE, OtterState
from safeguard_nn.vehicles.quaternion import (
    euler_from_quat,
    quat_conjugate,
    quat_from_euler,
    quat_multiply,
    quat_normalize,
    quat_rate,
    rotate_vector,
    rotation_matrix,
)

F64 = torch.float64


def rzyx(phi: float, theta: float, psi: float) -> np.ndarray:
    """Fossen (2021) eq. for R_zyx written out by hand (BODY → NED)."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return np.array(
        [
            [cp * ct, -sp * cf + cp * st * sf, sp * sf + cp * cf * st],
            [sp * ct, cp * cf + sf * st * sp, -cp * sf + st * sp * cf],
            [-st, ct * sf, ct * cf],
        ]
    )


@pytest.fixture
def angles() -> torch.Tensor:
    gen = torch.Generator().manual_seed(3)
    a = torch.rand(64, 3, generator=gen, dtype=F64) * 2 - 1
    return a * torch.tensor([math.pi, 0.49 * math.pi, math.pi], dtype=F64)


def test_rotation_matrix_equals_fossen_rzyx(angles: torch.Tensor) -> None:
    q = quat_from_euler(angles[:, 0], angles[:, 1], angles[:, 2])
    R = rotation_matrix(q).numpy()
    for k, (phi, theta, psi) in enumerate(angles.tolist()):
        np.testing.assert_allclose(R[k], rzyx(phi, theta, psi), atol=1e-14)


def test_euler_round_trip(angles: torch.Tensor) -> None:
    q = quat_from_euler(angles[:, 0], angles[:, 1], angles[:, 2])
    assert torch.allclose(q.norm(dim=-1), torch.ones(64, dtype=F64), atol=1e-15)
    roll, pitch, yaw = euler_from_quat(q)
    back = torch.stack((roll, pitch, yaw), -1)
    assert (back - angles).abs().max() < 1e-12
    # -q is the same rotation
    roll2, pitch2, yaw2 = euler_from_quat(-q)
    assert (torch.stack((roll2, pitch2, yaw2), -1) - angles).abs().max() < 1e-12


def test_multiply_composes_rotations(angles: torch.Tensor) -> None:
    p = quat_from_euler(angles[:, 0], angles[:, 1], angles[:, 2])
    q = p.flip(0)
    lhs = rotation_matrix(quat_multiply(p, q))
    rhs = rotation_matrix(p) @ rotation_matrix(q)
    assert (lhs - rhs).abs().max() < 1e-14
    ident = quat_multiply(p, quat_conjugate(p))
    assert (ident - torch.tensor([1.0, 0, 0, 0], dtype=F64)).abs().max() < 1e-15
    # Euler composition: q_z(ψ) ⊗ q_y(θ) ⊗ q_x(φ)
    z = torch.zeros(64, dtype=F64)
    composed = quat_multiply(
        quat_multiply(quat_from_euler(z, z, angles[:, 2]), quat_from_euler(z, angles[:, 1], z)),
        quat_from_euler(angles[:, 0], z, z),
    )
    assert (composed - p).abs().max() < 1e-15


def test_rotation_matrix_orthogonal_off_unit_sphere() -> None:
    q = torch.tensor([[0.9, 0.3, -0.2, 0.4], [2.0, 0.0, 0.0, 0.0]], dtype=F64)
    R = rotation_matrix(q)
    eye = torch.eye(3, dtype=F64).expand(2, 3, 3)
    assert (R @ R.transpose(-1, -2) - eye).abs().max() < 1e-15
    assert torch.allclose(torch.linalg.det(R), torch.ones(2, dtype=F64))
    assert torch.allclose(R, rotation_matrix(quat_normalize(q)), atol=1e-15)


def test_quat_rate_integrates_to_analytic_rotation() -> None:
    """Constant body rate ω: q(t) = q0 ⊗ (cos(|ω|t/2), sin(|ω|t/2) ω/|ω|) (closed form)."""
    q0 = quat_from_euler(torch.tensor(0.1, dtype=F64), torch.tensor(-0.2), torch.tensor(1.0))
    omega = torch.tensor([0.05, -0.1, 0.3], dtype=F64)
    t = torch.linspace(0.0, 20.0, 11, dtype=F64)
    qs = odeint(
        lambda _t, q: quat_rate(q, omega, 0.0),
        q0,
        t,
        method="rk4",
        options={"step_size": 0.05},
    )
    w = omega.norm()
    half = 0.5 * w * t
    exact = quat_multiply(
        q0.expand(11, 4),
        torch.cat((torch.cos(half)[:, None], torch.sin(half)[:, None] * omega / w), -1),
    )
    assert (qs - exact).abs().max() < 1e-10


def test_stabilising_term_pulls_norm_back() -> None:
    """Off the sphere the norm error e = |q|² − 1 obeys ė = −γ |q|² e (the ω part is tangent)."""
    q = torch.tensor([1.01, 0.0, 0.0, 0.0], dtype=F64)
    omega = torch.tensor([0.0, 0.0, 0.4], dtype=F64)
    gamma = 2.0
    rate = quat_rate(q, omega, gamma)
    n2 = float((q * q).sum())
    e_dot = float(2.0 * (q * rate).sum())
    assert e_dot == pytest.approx(-gamma * n2 * (n2 - 1.0), rel=1e-12)
    assert float((q * quat_rate(q, omega, 0.0)).sum()) == 0.0
    # On the sphere the term vanishes.
    q1 = quat_normalize(torch.tensor([0.7, 0.1, -0.3, 0.2], dtype=F64))
    assert (quat_rate(q1, omega, gamma) - quat_rate(q1, omega, 0.0)).abs().max() < 1e-15


def _smoothstep5(t: torch.Tensor, duration: float) -> torch.Tensor:
    s = torch.clamp(t / duration, 0.0, 1.0)
    return s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)


def test_norm_preserved_over_100s_open_loop_turn() -> None:
    """|q| stays within 1e-9 of 1 over 100 s of open-loop turning (RK4, 0.05 s steps).

    Surge forces 100/200/300 N and a yaw moment ramped smoothly to ±30 N m and then reversed
    sinusoidally (port and starboard turns at up to ≈ 26 °/s; measured max error ≈ 7.7e-10).
    """
    otter = Otter()
    forces = torch.tensor([100.0, 200.0, 300.0], dtype=F64)
    x0 = steady_state(otter, forces)
    tau = torch.zeros(3, 6, dtype=F64)
    tau[:, 0] = forces

    def tau_fn(t: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        out = tau.clone()
        out[:, 5] = 30.0 * _smoothstep5(t, 10.0) * torch.cos(2.0 * math.pi * t / 50.0)
        return out

    t = torch.linspace(0.0, 100.0, 401, dtype=F64)
    xs = odeint(OtterODE(otter, tau_fn), x0, t, method="rk4", options={"step_size": 0.05})
    assert torch.isfinite(xs).all()
    yaw_rate = xs[..., OtterState.R]
    assert yaw_rate.max() > 0.2 and yaw_rate.min() < -0.2  # it really turns both ways
    norm_err = (xs[..., OtterState.QUAT].norm(dim=-1) - 1.0).abs().max()
    assert norm_err < 1e-9, f"max | |q| - 1 | = {float(norm_err):.3g}"


def test_norm_preserved_over_100s_autopilot_zigzag() -> None:
    """Same with the course autopilot: commanded course 90° sin(0.1 t), RK4 at 0.05 s."""
    otter = Otter()
    autopilot = CourseAutopilot(otter)
    forces = torch.tensor([100.0, 200.0, 300.0], dtype=F64)
    zeros = torch.zeros_like(forces)
    s0 = torch.cat((steady_state(otter, forces), torch.zeros(3, 1, dtype=F64)), dim=-1)

    def rhs(t: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
        x, xi = s[..., : OtterState.SIZE], s[..., OtterState.SIZE]
        z_d = unit(torch.deg2rad(90.0 * torch.sin(0.1 * t)).expand(3))
        u6, xi_dot = autopilot.yaw_moment(z_d, x, xi)
        tau = torch.stack((forces, zeros, zeros, zeros, zeros, u6), dim=-1)
        return torch.cat((otter.rates(x, tau), xi_dot[..., None]), dim=-1)

    t = torch.linspace(0.0, 100.0, 401, dtype=F64)
    ss = odeint(rhs, s0, t, method="rk4", options={"step_size": 0.05})
    assert torch.isfinite(ss).all()
    assert ss[..., OtterState.R].abs().max() > 0.1
    norm_err = (ss[..., OtterState.QUAT].norm(dim=-1) - 1.0).abs().max()
    assert norm_err < 1e-9, f"max | |q| - 1 | = {float(norm_err):.3g}"


def test_rotate_vector_is_the_quaternion_sandwich_also_off_the_unit_sphere() -> None:
    # independent reference: v' = q ⊗ (0, v) ⊗ q* / |q|² (the Hamilton-product form of a
    # rotation, valid for any non-zero q), against the matrix-free R(q) v of rotate_vector
    g = torch.Generator().manual_seed(11)
    q = torch.randn(64, 4, generator=g, dtype=torch.float64)
    q = (
        q
        / q.norm(dim=-1, keepdim=True)
        * (0.5 + torch.rand(64, 1, generator=g, dtype=torch.float64))
    )
    v = torch.randn(64, 3, generator=g, dtype=torch.float64)
    pure = torch.cat((torch.zeros(64, 1, dtype=torch.float64), v), dim=-1)
    ref = quat_multiply(quat_multiply(q, pure), quat_conjugate(q))[:, 1:] / (q * q).sum(
        -1, keepdim=True
    )
    torch.testing.assert_close(rotate_vector(q, v), ref, atol=1e-13, rtol=0)
    by_matrix = (rotation_matrix(q) @ v.unsqueeze(-1)).squeeze(-1)
    torch.testing.assert_close(rotate_vector(q, v), by_matrix, atol=1e-13, rtol=0)
