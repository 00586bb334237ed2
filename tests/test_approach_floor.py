"""The slope floor at the actual approach speed and the algebraic output map (issue 30).

References are hand computations: Ḃ = −z_oᵀṗ from the geometry of the input y, the floor
max(T_a·max(Ḃ, 0), 0.3 m) of docs/otter_safety.md, and the derivative of a_φ with respect to
the network's output for both output maps (the logistic's clamp gives exactly 0 below −30).
"""

from __future__ import annotations

import math

import pytest
import torch
from torch import nn

from safeguard_nn.saturation.laws import (
    A_FLOOR_MIN_M,
    NeuralSaturation,
    TanhSaturation,
    approach_speed,
    slope_floor,
)

T_A = 1.27


def _y(bearing_deg: float, u: float, v: float = 0.0) -> torch.Tensor:
    """y = (z_o in the body frame, ν₁, ν₂) for z_o at ``bearing_deg`` from the bow."""
    b = math.radians(bearing_deg)
    return torch.tensor([[math.cos(b), math.sin(b), u, v]], dtype=torch.float64)


@pytest.mark.parametrize(
    ("bearing_deg", "u", "v", "bdot"),
    [
        (180.0, 3.0, 0.0, 3.0),  # obstacle dead ahead: z_o points aft, closing at U
        (0.0, 3.0, 0.0, -3.0),  # obstacle astern: opening at U
        (90.0, 3.0, 0.0, 0.0),  # abeam: tangential
        (120.0, 2.0, 0.0, 1.0),  # z_o 30° aft of the beam: 2·sin 30°
        (90.0, 2.0, -0.5, 0.5),  # abeam to starboard, sway towards it at 0.5 m/s
    ],
)
def test_approach_speed_is_minus_z_o_dot_velocity(
    bearing_deg: float, u: float, v: float, bdot: float
) -> None:
    assert float(approach_speed(_y(bearing_deg, u, v))) == pytest.approx(bdot, abs=1e-12)


def test_moving_inputs_use_the_relative_approach_speed() -> None:
    y = torch.tensor([[1.0, 0.0, 3.0, 0.0, -1.7, 0.4]], dtype=torch.float64)
    assert float(approach_speed(y)) == pytest.approx(-1.7)


@pytest.mark.parametrize(
    ("bearing_deg", "expected"),
    [(180.0, T_A * 3.0), (120.0, T_A * 1.5), (90.0, A_FLOOR_MIN_M), (0.0, A_FLOOR_MIN_M)],
)
def test_the_floor_follows_the_approach_speed(bearing_deg: float, expected: float) -> None:
    y = _y(bearing_deg, 3.0)
    assert float(slope_floor(y, T_A, "approach", 9.0)) == pytest.approx(expected, abs=1e-12)
    assert float(slope_floor(y, T_A, "speed", 9.0)) == pytest.approx(T_A * 3.0, abs=1e-12)
    # tanh under the floor: slope parameter max(a, floor)
    sat = TanhSaturation(0.01, T_A, "approach")
    B = torch.tensor([-2.0], dtype=torch.float64)
    assert float(sat(B, y)) == pytest.approx(math.tanh(-2.0 / expected), abs=1e-12)


def _output_net(output: str, bias: float) -> NeuralSaturation:
    sat = NeuralSaturation(a_max=10.0, seed=0, a_min_time_s=T_A, floor="approach", output=output)
    last = sat.net[-1]
    assert isinstance(last, nn.Linear)
    with torch.no_grad():
        last.weight.zero_()
        last.bias.fill_(bias)
    return sat.double()


@pytest.mark.parametrize("bias", [0.0, -5.0, -31.0, -100.0, -1e4])
def test_the_output_gradient_never_vanishes(bias: float) -> None:
    """a_φ = a_lo + R·½(1 + o/√(1 + o²)): ∂a_φ/∂o = R/(2(1 + o²)^{3/2}) > 0 for every o, at and
    far below the floor, and large enough for Adam (above its ε = 1e-8 down to o ≈ −700);
    the logistic map's clamp gives exactly 0 below o = −30."""
    y = _y(150.0, 3.0)  # Ḃ = 3 cos 30° → a_lo = T_a·2.598
    B = torch.tensor([-2.0], dtype=torch.float64)
    lo = T_A * 3.0 * math.cos(math.radians(30.0))
    span = 10.0 - lo
    sat = _output_net("algebraic", bias)
    a = sat.a_phi(B, y)
    g = 0.5 * (1.0 + bias / math.sqrt(1.0 + bias * bias))
    if bias < 0:  # the same value without cancellation: 1 + o/r = 1/(r (r − o))
        r = math.sqrt(1.0 + bias * bias)
        g = 0.5 / (r * (r - bias))
    assert float(a.detach()) == pytest.approx(lo + span * g, rel=1e-12)
    (grad,) = torch.autograd.grad(a.sum(), sat.net[-1].bias)
    expected = span / (2.0 * (1.0 + bias * bias) ** 1.5)
    assert float(grad) == pytest.approx(expected, rel=1e-6)
    assert float(grad) > 0.0
    # the gradient reaches σ as well
    (g_sigma,) = torch.autograd.grad(sat(B, y).sum(), sat.net[-1].bias)
    assert float(g_sigma) != 0.0
    old = _output_net("logistic", bias)
    (g_old,) = torch.autograd.grad(old.a_phi(B, y).sum(), old.net[-1].bias)
    assert (float(g_old) == 0.0) == (bias < -30.0)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_fresh_network_starts_inside_the_range(seed: int) -> None:
    """The output bias starts at g⁻¹(init/(0.9 a_max)): a_φ − a_lo = R·init/(0.9 a_max) ≈ 1–2 m
    for init 2 m, plus the output weights' small contribution; never on the floor."""
    sat = NeuralSaturation(
        a_max=10.0, seed=seed, a_min_time_s=T_A, floor="approach", output="algebraic"
    ).double()
    g = torch.Generator().manual_seed(seed)
    n = 2000
    B = -10.0 * torch.rand(n, generator=g, dtype=torch.float64)
    ang = 2 * math.pi * torch.rand(n, generator=g, dtype=torch.float64)
    u = 1.5 + 2.5 * torch.rand(n, generator=g, dtype=torch.float64)
    y = torch.stack((ang.cos(), ang.sin(), u, torch.zeros(n, dtype=torch.float64)), -1)
    lo = slope_floor(y, T_A, "approach", 9.0)
    gap = sat.a_phi(B, y).detach() - lo
    expected = (10.0 - lo) * 2.0 / 9.0
    assert float((gap - expected).abs().max()) < 0.5


def test_a_given_approach_speed_replaces_the_one_of_y() -> None:
    """A moving obstacle closing at 1.5 m/s on a vessel that passes it abeam (own Ḃ = 0): the
    law hands the relative Ḃ = −z_oᵀ(ṗ − w) = 1.5 m/s to the floor."""
    y = _y(90.0, 3.0)
    rel = torch.tensor([1.5], dtype=torch.float64)
    assert float(slope_floor(y, T_A, "approach", 9.0)) == pytest.approx(A_FLOOR_MIN_M)
    assert float(slope_floor(y, T_A, "approach", 9.0, rel)) == pytest.approx(T_A * 1.5)
    assert float(slope_floor(y, T_A, "speed", 9.0, rel)) == pytest.approx(T_A * 3.0)
    sat = TanhSaturation(0.01, T_A, "approach")
    B = torch.tensor([-2.0], dtype=torch.float64)
    assert float(sat(B, y, 0.0, rel)) == pytest.approx(math.tanh(-2.0 / (T_A * 1.5)), abs=1e-12)


def test_the_output_map_has_finite_gradients_for_huge_outputs() -> None:
    """Both branches of the map stay finite, so a huge output (either sign) has a finite,
    non-negative gradient, also in float32."""
    for dtype in (torch.float32, torch.float64):
        sat = _output_net("algebraic", 0.0).to(dtype)
        y = _y(150.0, 3.0).to(dtype)
        for bias in (-1e6, 1e6):
            with torch.no_grad():
                sat.net[-1].bias.fill_(bias)
            a = sat.a_phi(torch.tensor([-2.0], dtype=dtype), y)
            (grad,) = torch.autograd.grad(a.sum(), sat.net[-1].bias)
            assert bool(torch.isfinite(grad).all()) and float(grad) >= 0.0


def test_an_unseeded_network_starts_like_a_seeded_one() -> None:
    sat = NeuralSaturation(a_max=10.0, a_min_time_s=T_A, floor="approach", output="algebraic")
    u = 2.0 * 2.0 / 9.0 - 1.0
    assert float(sat.net[-1].bias) == pytest.approx(u / math.sqrt(1.0 - u * u))
