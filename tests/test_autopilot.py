"""Course autopilot: error geometry, saturation, gradients and closed-loop step responses.

The step-response test simulates the 6-DOF Otter with the autopilot (integral state appended to the
ODE state) with torchdiffeq for every surge force 100 … 300 N (25 N steps).
"""

from __future__ import annotations

import math
from typing import Any

import pytest
import torch
from torchdiffeq import odeint

from safeguard_nn.geometry.plane import unit
from safeguard_nn.vehicles.otter.autopilot import (
    CourseAutopilot,
    max_yaw_moment,
    pole_placement_gains,
)
from safeguard_nn.vehicles.otter.equilibrium import steady_state
from safeguard_nn.vehicles.otter.model import Otter, OtterState
from tests.conftest import otter_reference_parameters

F64 = torch.float64
SURGE_FORCES = [100.0 + 25.0 * k for k in range(9)]  # 100 … 300 N

STEP_DEG = 30.0
MAX_OVERSHOOT_DEG = 5.0
SETTLE_BAND_DEG = 1.0
SETTLING_TIME_S = 8.0  # documented in safeguard_nn.vehicles.otter.autopilot


def _ref() -> dict[str, Any]:
    return otter_reference_parameters()


def _state(psi_deg: float, u: float, v: float, r: float = 0.0) -> torch.Tensor:
    eta = torch.tensor([0.0, 0.0, 0.0, 0.0, 0.0, math.radians(psi_deg)], dtype=F64)
    nu = torch.tensor([u, v, 0.0, 0.0, 0.0, r], dtype=F64)
    return OtterState.from_euler(eta, nu)


@pytest.fixture(scope="module")
def otter() -> Otter:
    return Otter()


@pytest.fixture(scope="module")
def autopilot(otter: Otter) -> CourseAutopilot:
    return CourseAutopilot(otter)


class _Loop(torch.nn.Module):
    """Open-loop Otter + autopilot; state (..., 14) = (Otter state, autopilot integral)."""

    def __init__(
        self,
        otter: Otter,
        autopilot: CourseAutopilot,
        forces: torch.Tensor,
        z_d: torch.Tensor,
        current: torch.Tensor | None = None,
    ) -> None:
        super().__init__()
        self.otter, self.autopilot, self.forces, self.z_d = otter, autopilot, forces, z_d
        self.current = current

    def forward(self, t: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
        x, xi = s[..., : OtterState.SIZE], s[..., OtterState.SIZE]
        u6, xi_dot = self.autopilot.yaw_moment(self.z_d, x, xi, self.current)
        zero = torch.zeros_like(u6)
        tau = torch.stack((self.forces, zero, zero, zero, zero, u6), dim=-1)
        return torch.cat((self.otter.rates(x, tau, self.current), xi_dot[..., None]), dim=-1)


# --------------------------------------------------------------------------- design numbers
def test_gains_follow_pole_placement_by_hand(autopilot: CourseAutopilot) -> None:
    ref = _ref()
    m66 = ref["M_rigid_body_plus_added"][5][5]
    d66 = ref["D_linear_damping"][5][5]
    wn, zeta = 3.0, 1.0
    assert autopilot.kp == pytest.approx(m66 * wn**2, rel=1e-12)
    assert autopilot.kd == pytest.approx(2 * zeta * wn * m66 - d66, rel=1e-12)
    assert autopilot.ki == pytest.approx(wn / 10 * m66 * wn**2, rel=1e-12)
    assert pole_placement_gains(m66, d66, wn, zeta) == pytest.approx(
        (autopilot.kp, autopilot.ki, autopilot.kd), rel=1e-12
    )
    # Munk coefficient (M_A,22 − M_A,11) from the reference added mass
    ma = ref["M_added_MA"]
    assert autopilot.munk_coeff == pytest.approx(ma[1][1] - ma[0][0], rel=1e-12)


def test_yaw_moment_limit_from_propellers(autopilot: CourseAutopilot) -> None:
    by_hand = (24.4 + 13.6) * 9.81 / 2 * 0.395  # one full ahead, one full astern, 0.395 m arm
    assert max_yaw_moment() == pytest.approx(by_hand, rel=1e-12)
    assert autopilot.u6_max == pytest.approx(73.6, abs=0.05)


# --------------------------------------------------------------------------- course error
@pytest.mark.parametrize(
    ("psi", "u", "v", "chi_d", "expected"),
    [
        (30.0, 2.0, 0.0, 0.0, 30.0),
        (0.0, 2.0, 0.5, 0.0, math.degrees(math.atan2(0.5, 2.0))),  # crab angle counts
        (179.0, 1.0, 0.0, -179.0, -2.0),  # across ±180° without wrap issues
        (-179.0, 1.0, 0.0, 179.0, 2.0),
        (90.0, 1.5, -1.5, 0.0, 45.0),
    ],
)
def test_course_error_is_smallest_signed_course_difference(
    autopilot: CourseAutopilot, psi: float, u: float, v: float, chi_d: float, expected: float
) -> None:
    x = _state(psi, u, v)
    z_d = unit(torch.tensor(math.radians(chi_d), dtype=F64))
    e = autopilot.course_error(z_d, x)
    assert math.degrees(float(e)) == pytest.approx(expected, abs=1e-10)


def test_course_error_blends_to_heading_at_rest(autopilot: CourseAutopilot) -> None:
    z_d = unit(torch.tensor(0.0, dtype=F64))
    # pure sideways drift: course 100°, heading 10°
    fast = autopilot.course_error(z_d, _state(10.0, 0.0, 0.5))
    rest = autopilot.course_error(z_d, _state(10.0, 0.0, 0.0))
    slow = autopilot.course_error(z_d, _state(10.0, 0.0, 0.05))  # half the blend speed
    assert math.degrees(float(fast)) == pytest.approx(100.0, abs=1e-10)
    assert math.degrees(float(rest)) == pytest.approx(10.0, abs=1e-12)
    assert math.degrees(float(slow)) == pytest.approx(10.0 + 0.5 * 90.0, abs=1e-10)


@pytest.mark.parametrize("speed", [0.0, 1e-12, 1e-7, 1e-3, 0.05, 0.1, 2.0])
def test_no_nan_values_or_gradients_near_rest(autopilot: CourseAutopilot, speed: float) -> None:
    x = _state(20.0, speed * 0.6, -speed * 0.8, r=0.01).requires_grad_(True)
    z_d = unit(torch.tensor(0.7, dtype=F64)).requires_grad_(True)
    xi = torch.tensor(0.1, dtype=F64, requires_grad=True)
    u6, xi_dot = autopilot.yaw_moment(z_d, x, xi)
    grads = torch.autograd.grad(u6 + xi_dot, (z_d, x, xi))
    assert torch.isfinite(u6) and torch.isfinite(xi_dot)
    assert all(torch.isfinite(g).all() for g in grads)


# --------------------------------------------------------------------------- control law
def test_derivative_acts_on_yaw_rate_only(autopilot: CourseAutopilot) -> None:
    """No derivative kick: a change of z_d moves u6 by −K_p Δe; ∂u6/∂r = −K_d (linear range)."""
    x = _state(0.0, 2.0, 0.0, r=0.0).requires_grad_(True)
    xi = torch.tensor(0.0, dtype=F64)
    u_a, _ = autopilot.yaw_moment(unit(torch.tensor(0.0, dtype=F64)), x, xi)
    u_b, _ = autopilot.yaw_moment(unit(torch.tensor(math.radians(5.0), dtype=F64)), x, xi)
    assert float((u_b - u_a).detach()) == pytest.approx(autopilot.kp * math.radians(5.0), rel=1e-12)
    (grad,) = torch.autograd.grad(u_a, x)
    assert float(grad[OtterState.R]) == pytest.approx(-autopilot.kd, rel=1e-12)


def test_saturation_bounds_u6_with_finite_nonzero_gradient(autopilot: CourseAutopilot) -> None:
    u = torch.linspace(-1e4, 1e4, 2001, dtype=F64).requires_grad_(True)
    sat = autopilot.saturate(u)
    assert sat.abs().max() <= autopilot.u6_max
    assert sat.abs()[(u.abs() < 2 * autopilot.u6_max)].max() < autopilot.u6_max
    (g,) = torch.autograd.grad(sat.sum(), u)
    assert torch.isfinite(g).all() and (g >= 0).all()
    small = torch.linspace(-0.8, 0.8, 101, dtype=F64) * autopilot.u6_max
    assert torch.equal(autopilot.saturate(small), small)  # exactly linear below the knee
    near = torch.tensor([0.95 * autopilot.u6_max], dtype=F64, requires_grad=True)
    (g_near,) = torch.autograd.grad(autopilot.saturate(near).sum(), near)
    assert 0 < float(g_near) < 1


def test_anti_windup_bounds_and_gates_the_integral(autopilot: CourseAutopilot) -> None:
    z_d = unit(torch.tensor(0.0, dtype=F64))
    big = _state(120.0, 2.0, 0.0)  # e = +120°: u6 saturated negative, integrating would deepen it
    u6, xi_dot = autopilot.yaw_moment(z_d, big, torch.tensor(0.0, dtype=F64))
    assert float(u6) < -0.99 * autopilot.u6_max
    assert float(xi_dot) == 0.0
    small = _state(0.5, 2.0, 0.0)  # linear range: ξ̇ = e_I tanh(e/e_I)
    _, xi_dot = autopilot.yaw_moment(z_d, small, torch.tensor(0.0, dtype=F64))
    e_i = autopilot.integral_error_limit
    assert float(xi_dot) == pytest.approx(e_i * math.tanh(math.radians(0.5) / e_i), rel=1e-10)
    # batched: any leading shape
    xs = torch.stack((big, small)).expand(3, 2, 13)
    u6, xi_dot = autopilot.yaw_moment(z_d.expand(3, 2, 2), xs, torch.zeros(3, 2, dtype=F64))
    assert u6.shape == xi_dot.shape == (3, 2)


# --------------------------------------------------------------------------- closed loop
def test_course_step_30deg_for_every_surge_force(otter: Otter, autopilot: CourseAutopilot) -> None:
    """30° course step from the steady state of each surge force: < 5° overshoot, settles ≤ 8 s."""
    forces = torch.tensor(SURGE_FORCES, dtype=F64)
    n = len(SURGE_FORCES)
    z_d = unit(torch.tensor(math.radians(STEP_DEG), dtype=F64)).expand(n, 2)
    s0 = torch.cat((steady_state(otter, forces), torch.zeros(n, 1, dtype=F64)), dim=-1)
    t = torch.arange(0.0, 20.0 + 1e-9, 0.05, dtype=F64)
    ss = odeint(
        _Loop(otter, autopilot, forces, z_d), s0, t, method="rk4", options={"step_size": 0.05}
    )
    assert torch.isfinite(ss).all()
    x = ss[..., : OtterState.SIZE]
    chi = torch.rad2deg(Otter.course(x))  # (T, n)
    overshoot = chi.max(dim=0).values - STEP_DEG
    outside = (chi - STEP_DEG).abs() > SETTLE_BAND_DEG
    last_out = torch.where(outside, t[:, None].expand_as(chi), torch.zeros_like(chi)).max(0).values
    settling = last_out + 0.05
    u6, _ = autopilot.yaw_moment(z_d, x, ss[..., OtterState.SIZE])
    report = {
        f"{f:.0f} N": f"overshoot {float(o):.2f}°, settling {float(s):.2f} s"
        for f, o, s in zip(SURGE_FORCES, overshoot, settling, strict=True)
    }
    assert (overshoot < MAX_OVERSHOOT_DEG).all(), report
    assert (overshoot > 0.0).all(), report  # it does reach the command
    assert (settling <= SETTLING_TIME_S).all(), report
    assert u6.abs().max() < autopilot.u6_max


def test_course_hold_in_cross_current(otter: Otter, autopilot: CourseAutopilot) -> None:
    """Course North in a 0.5 m/s current towards East (passed to the autopilot): the vessel crabs
    and the course error vanishes."""
    forces = torch.tensor([100.0, 300.0], dtype=F64)
    z_d = unit(torch.tensor(0.0, dtype=F64)).expand(2, 2)
    current = torch.tensor([0.0, 0.5], dtype=F64).expand(2, 2)
    s0 = torch.cat((steady_state(otter, forces), torch.zeros(2, 1, dtype=F64)), dim=-1)
    t = torch.tensor([0.0, 40.0], dtype=F64)
    loop = _Loop(otter, autopilot, forces, z_d, current)
    ss = odeint(loop, s0, t, method="rk4", options={"step_size": 0.05})
    x = ss[-1, :, : OtterState.SIZE]
    assert Otter.course(x).abs().max() < math.radians(0.1)
    crab = Otter.heading(x)
    assert (crab < math.radians(-5.0)).all()  # heading into the current
