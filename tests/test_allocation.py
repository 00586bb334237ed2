"""Analytic properties of the Otter's propellers and control allocation.

Every expected value is written here from the equations (never from the package's own output):

    Tᵢ = k(n̄ᵢ) n̄ᵢ |n̄ᵢ|,  n̄ = sat(n, n_min, n_max),  k = k_pos for n̄ > 0, k_neg otherwise,
    T₁ + T₂ = X,   −l₁T₁ − l₂T₂ = N,   Tᵢ ∈ [T_min, T_max],

with the PVS defaults T_max = ½·24.4 kgf·g = 119.682 N, T_min = −½·13.6 kgf·g = −66.708 N and the
lever arms l₁ = −a, l₂ = a, a = 0.395 m, so that T₁ = (X + N/a)/2, T₂ = (X − N/a)/2 and the box is

    |N| ≤ a (T_max − T_min) = 73.62405 N m,   2T_min + |N|/a ≤ X ≤ 2T_max − |N|/a.

The inverse used by ``yaw_first``/``surge_first`` is n = sgn(T) √(|T|/k(T)) for |T| ≥ ε and the
cubic c T (5/4 − T²/(4ε²)), c = 1/√(k ε), below (module docstring of ``allocation``).
"""

from __future__ import annotations

import math

import pytest
import torch
from torch import Tensor

from safeguard_nn.vehicles.otter.allocation import ALLOCATIONS, ThrustAllocation
from safeguard_nn.vehicles.otter.propellers import PropellerParameters, Propellers

F64 = torch.float64
ATOL = 1e-9  # [N, N m, rad/s]

# Hand values of the PVS defaults (OtterParameters bollard pulls 24.4 / 13.6 kgf, g = 9.81 m/s²,
# pontoon_y = 0.395 m; PropellerParameters k_pos = 0.02216/2, k_neg = 0.01289/2, T_n = 0.1 s).
G = 9.81
K_POS = 0.01108
K_NEG = 0.006445
T_N = 0.1
A = 0.395
T_MAX = 0.5 * 24.4 * G  # 119.682 N
T_MIN = -0.5 * 13.6 * G  # -66.708 N
N_MAX_SHAFT = math.sqrt(T_MAX / K_POS)  # 103.93 rad/s
N_MIN_SHAFT = -math.sqrt(-T_MIN / K_NEG)  # -101.74 rad/s
YAW_MAX = A * (T_MAX - T_MIN)  # 73.62405 N m
EPS = 1.0  # default thrust_blend_newtons [N]
PRIORITY_MODES = ("yaw_first", "surge_first")


# ---------------------------------------------------------------------- hand-written equations
def _hand_thrust(n: Tensor) -> Tensor:
    """Tᵢ = k(n̄ᵢ) n̄ᵢ |n̄ᵢ| of the clipped shaft speeds n̄ = sat(n, n_min, n_max)."""
    nb = n.clamp(N_MIN_SHAFT, N_MAX_SHAFT)
    k = torch.where(nb > 0, torch.full_like(nb, K_POS), torch.full_like(nb, K_NEG))
    return k * nb * nb.abs()


def _hand_split(x: Tensor, yaw: Tensor) -> Tensor:
    """(T₁, T₂) solving T₁ + T₂ = X and a(T₁ − T₂) = N: T₁ = (X + N/a)/2, T₂ = (X − N/a)/2."""
    return torch.stack((0.5 * (x + yaw / A), 0.5 * (x - yaw / A)), dim=-1)


def _hand_force(t: Tensor) -> tuple[Tensor, Tensor]:
    """(X, N) = (T₁ + T₂, −l₁T₁ − l₂T₂) = (T₁ + T₂, a(T₁ − T₂)) of thrusts t (..., 2)."""
    return t[..., 0] + t[..., 1], A * (t[..., 0] - t[..., 1])


def _hand_yaw_first(x: Tensor, yaw: Tensor) -> tuple[Tensor, Tensor]:
    """Yaw first: N* = clamp(N, ±a(T_max − T_min)), X* = clamp(X, 2T_min + |N*|/a,
    2T_max − |N*|/a), the feasible X closest to the demand for that N*."""
    yaw_d = yaw.clamp(-YAW_MAX, YAW_MAX)
    lo = 2.0 * T_MIN + yaw_d.abs() / A
    hi = 2.0 * T_MAX - yaw_d.abs() / A
    return torch.minimum(torch.maximum(x, lo), hi), yaw_d


def _hand_yaw_limit_at_surge(x: Tensor) -> Tensor:
    """|N| ≤ a min(2T_max − X, X − 2T_min) for X held in [2T_min, 2T_max] (0 outside)."""
    return (A * torch.minimum(2.0 * T_MAX - x, x - 2.0 * T_MIN)).clamp_min(0.0)


def _hand_surge_first(x: Tensor, yaw: Tensor) -> tuple[Tensor, Tensor]:
    """Surge first: X* = clamp(X, 2T_min, 2T_max) and
    N* = clamp(N, ±a min(2T_max − X*, X* − 2T_min))."""
    x_d = x.clamp(2.0 * T_MIN, 2.0 * T_MAX)
    limit = _hand_yaw_limit_at_surge(x_d)
    return x_d, torch.minimum(torch.maximum(yaw, -limit), limit)


def _hand_cubic(t: Tensor, eps: float) -> Tensor:
    """The blend n = c T (5/4 − T²/(4ε²)), c = 1/√(k(T) ε), k = k_pos for T > 0, else k_neg."""
    k = torch.where(t > 0, torch.full_like(t, K_POS), torch.full_like(t, K_NEG))
    return t / torch.sqrt(k * eps) * (1.25 - 0.25 * (t / eps) ** 2)


def _hand_sqrt(t: Tensor) -> Tensor:
    """The exact sign-correct inverse n = sgn(T) √(|T| / k(T))."""
    k = torch.where(t > 0, torch.full_like(t, K_POS), torch.full_like(t, K_NEG))
    return torch.sign(t) * torch.sqrt(t.abs() / k)


def _blend_error_max() -> float:
    """max over s = |T|/ε ∈ [0, 1] of |s²(5/4 − s²/4)² − s|: the delivered-thrust error of the
    cubic over ε (k c² = 1/ε, so k n|n| = ε s²(5/4 − s²/4)² for T = ε s), on a fine grid."""
    s = torch.linspace(0.0, 1.0, 2_000_001, dtype=F64)
    return float((s**2 * (1.25 - 0.25 * s**2) ** 2 - s).abs().max())


def _demands(count: int = 4000, seed: int = 0) -> tuple[Tensor, Tensor]:
    """Seeded demands X ∈ [−250, 300] N, N ∈ [−130, 130] N m (feasible and infeasible, both signs),
    plus the corners and axes of the box."""
    gen = torch.Generator().manual_seed(seed)
    x = torch.rand(count, generator=gen, dtype=F64) * 550.0 - 250.0
    yaw = torch.rand(count, generator=gen, dtype=F64) * 260.0 - 130.0
    special_x = torch.tensor(
        [2 * T_MAX, 2 * T_MIN, T_MAX + T_MIN, 0.0, 0.0, 500.0, -500.0], dtype=F64
    )
    special_n = torch.tensor([YAW_MAX, -YAW_MAX, YAW_MAX, 200.0, -200.0, 0.0, 0.0], dtype=F64)
    return torch.cat((x, special_x)), torch.cat((yaw, special_n))


def _feasible_thrusts(count: int = 4000, seed: int = 1) -> Tensor:
    """Seeded thrust pairs uniform in the box [T_min, T_max]² with |Tᵢ| ≥ ε (..., 2)."""
    gen = torch.Generator().manual_seed(seed)
    t = T_MIN + (T_MAX - T_MIN) * torch.rand(count, 2, generator=gen, dtype=F64)
    return t[(t.abs() >= EPS).all(dim=-1)]


def _in_box(t: Tensor) -> bool:
    """Whether every thrust of t lies in [T_min, T_max] (to rounding)."""
    return bool(((t >= T_MIN - ATOL) & (t <= T_MAX + ATOL)).all())


# ---------------------------------------------------------------------- propellers (plant)
def test_resolved_defaults_match_hand_values() -> None:
    """n_max = √(½F_fwd g/k_pos), n_min = −√(½F_rev g/k_neg), T_max = k_pos n_max²,
    T_min = −k_neg n_min², X_max = 2T_max, N_max = a(T_max − T_min) (the hand values above)."""
    p = Propellers()
    assert (p.T_n, p.k_pos, p.k_neg) == pytest.approx((T_N, K_POS, K_NEG), rel=1e-12)
    assert (p.l1, p.l2) == pytest.approx((-A, A), rel=1e-12)
    assert p.n_max == pytest.approx(N_MAX_SHAFT, rel=1e-12)
    assert p.n_min == pytest.approx(N_MIN_SHAFT, rel=1e-12)
    assert p.max_thrust == pytest.approx(119.682, rel=1e-12)
    assert p.min_thrust == pytest.approx(-66.708, rel=1e-12)
    assert p.max_surge_force == pytest.approx(239.364, rel=1e-12)
    assert p.max_yaw_moment == pytest.approx(0.395 * (119.682 + 66.708), rel=1e-12)
    assert pytest.approx(73.62405, rel=1e-12) == YAW_MAX


def test_thrust_force_and_shaft_rate_follow_the_equations() -> None:
    """T = k(n̄) n̄|n̄| (k_pos for n̄ > 0, k_neg otherwise, n̄ clipped), τ = (T₁+T₂, 0, 0, 0, 0,
    −l₁T₁ − l₂T₂), τ = force_of_thrust(T), ṅ = (n_c − n̄)/T_n, for shaft speeds beyond the limits."""
    p = Propellers()
    gen = torch.Generator().manual_seed(2)
    n = torch.rand(3000, 2, generator=gen, dtype=F64) * 300.0 - 150.0
    n_c = torch.rand(3000, 2, generator=gen, dtype=F64) * 300.0 - 150.0
    t = _hand_thrust(n)
    assert torch.allclose(p.thrust(n), t, rtol=0.0, atol=ATOL)
    x_h, yaw_h = _hand_force(t)
    tau = p.force(n)
    assert tau.shape == (3000, 6)
    assert torch.allclose(tau[:, 0], x_h, rtol=0.0, atol=ATOL)
    assert torch.allclose(tau[:, 5], yaw_h, rtol=0.0, atol=ATOL)
    assert bool((tau[:, 1:5] == 0).all())
    assert torch.allclose(p.force_of_thrust(t), tau, rtol=0.0, atol=ATOL)
    n_dot = (n_c - n.clamp(N_MIN_SHAFT, N_MAX_SHAFT)) / T_N
    assert torch.allclose(p.shaft_rate(n, n_c), n_dot, rtol=0.0, atol=ATOL)
    # Beyond the limits the thrust saturates at T_max / T_min.
    big = torch.tensor([[500.0, -500.0]], dtype=F64)
    assert p.thrust(big).tolist()[0] == pytest.approx([T_MAX, T_MIN], rel=1e-12)


# ---------------------------------------------------------------------- feasible demands
@pytest.mark.parametrize("mode", PRIORITY_MODES)
def test_feasible_demands_are_delivered_exactly(mode: str) -> None:
    """Inside the box (|Tᵢ| ≥ ε): the allocated thrusts solve T₁+T₂ = X, −l₁T₁−l₂T₂ = N, the
    commands are n = sgn(T)√(|T|/k(T)) (reverse thrust with k_neg) within [n_min, n_max], and the
    plant's τ(n_c) reproduces (X, N)."""
    p = Propellers()
    alloc = ThrustAllocation(p, mode=mode)
    t = _feasible_thrusts()
    x, yaw = _hand_force(t)
    assert len(t) > 3000 and bool((t < 0).any()) and bool((t > 0).any())
    assert torch.allclose(alloc.thrusts(x, yaw), t, rtol=0.0, atol=ATOL)
    n_c = alloc.shaft_commands(x, yaw)
    assert torch.allclose(n_c, _hand_sqrt(t), rtol=0.0, atol=ATOL)
    tol = 1e-12 * N_MAX_SHAFT
    assert bool(((n_c >= N_MIN_SHAFT - tol) & (n_c <= N_MAX_SHAFT + tol)).all())
    tau = p.force(n_c)
    assert torch.allclose(tau[:, 0], x, rtol=0.0, atol=ATOL)
    assert torch.allclose(tau[:, 5], yaw, rtol=0.0, atol=ATOL)


# ---------------------------------------------------------------------- infeasible demands
def _check_priority(mode: str, x_d: Tensor, yaw_d: Tensor, x: Tensor, yaw: Tensor) -> None:
    """The allocation ``mode`` delivers the hand-clamped demands (x_d, yaw_d) of (x, yaw): many
    demands clamped in each, thrusts in the box and the hand split, and through the plant
    wherever both thrusts are outside the blend band."""
    p = Propellers()
    alloc = ThrustAllocation(p, mode=mode)
    assert int((x_d != x).sum()) > 500 and int((yaw_d != yaw).sum()) > 500  # infeasible covered
    t = alloc.thrusts(x, yaw)
    assert _in_box(t)
    t_hand = _hand_split(x_d, yaw_d)
    assert torch.allclose(t, t_hand, rtol=0.0, atol=ATOL)
    x_t, yaw_t = _hand_force(t)
    assert torch.allclose(yaw_t, yaw_d, rtol=0.0, atol=ATOL)
    assert torch.allclose(x_t, x_d, rtol=0.0, atol=ATOL)
    exact = (t_hand.abs() >= EPS).all(dim=-1)
    tau = p.force(alloc.shaft_commands(x, yaw))
    assert torch.allclose(tau[exact, 0], x_d[exact], rtol=0.0, atol=ATOL)
    assert torch.allclose(tau[exact, 5], yaw_d[exact], rtol=0.0, atol=ATOL)


def test_yaw_first_clamps_yaw_then_surge() -> None:
    """yaw_first: N* = clamp(N, ±a(T_max − T_min)) and X* the feasible surge closest to X for N*
    (clamp to [2T_min + |N*|/a, 2T_max − |N*|/a]); thrusts in the box, delivered by the plant."""
    x, yaw = _demands()
    _check_priority("yaw_first", *_hand_yaw_first(x, yaw), x, yaw)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_yaw_first_full_speed_hard_turn(sign: float) -> None:
    """X = 2T_max = 239.364 N with N = ±73.62405 N m keeps the full yaw moment and delivers
    X = T_max + T_min = 52.974 N (one propeller at T_max, the other at T_min)."""
    p = Propellers()
    alloc = ThrustAllocation(p, mode="yaw_first")
    x = torch.tensor(239.364, dtype=F64)
    yaw = torch.tensor(sign * 73.62405, dtype=F64)
    tau = p.force(alloc.shaft_commands(x, yaw))
    assert float(tau[5]) == pytest.approx(sign * 73.62405, abs=ATOL)
    assert float(tau[0]) == pytest.approx(119.682 - 66.708, abs=ATOL)
    assert float(tau[0]) == pytest.approx(52.974, abs=ATOL)
    expected = [119.682, -66.708] if sign > 0 else [-66.708, 119.682]
    assert alloc.thrusts(x, yaw).tolist() == pytest.approx(expected, abs=ATOL)


def test_surge_first_clamps_surge_then_yaw() -> None:
    """surge_first: X* = clamp(X, 2T_min, 2T_max), N* = clamp(N, ±a min(2T_max − X*, X* − 2T_min));
    thrusts in the box; the limit equals Propellers.yaw_moment_at_surge(X*)."""
    p = Propellers()
    x, yaw = _demands()
    _check_priority("surge_first", *_hand_surge_first(x, yaw), x, yaw)
    limits = _hand_yaw_limit_at_surge(x[:200])
    for xi, li in zip(x[:200].tolist(), limits.tolist(), strict=True):
        assert p.yaw_moment_at_surge(xi) == pytest.approx(li, abs=ATOL), xi


@pytest.mark.parametrize(
    ("x", "yaw_limit"),
    [
        (239.364, 0.0),  # full forward: no yaw moment left
        (200.0, 0.395 * 2.0 * (119.682 - 100.0)),  # T₂ ≥ 200 − T_max: |T₁ − T₂| ≤ 2(T_max − 100)
        (52.974, 0.395 * (119.682 + 66.708)),  # X = T_max + T_min: the full yaw range
        (0.0, 0.395 * 2.0 * 66.708),  # T₁ = −T₂, |Tᵢ| ≤ |T_min|
        (-133.416, 0.0),  # full reverse
        (300.0, 0.0),  # beyond: X clamped to 2T_max
    ],
)
def test_surge_first_yaw_limit_examples(x: float, yaw_limit: float) -> None:
    """Worked examples of |N| ≤ a min(2T_max − X, X − 2T_min) at surge X (surge_first, and
    Propellers.yaw_moment_at_surge), for demands N = ±200 N m."""
    p = Propellers()
    alloc = ThrustAllocation(p, mode="surge_first")
    assert p.yaw_moment_at_surge(x) == pytest.approx(yaw_limit, abs=ATOL)
    for sign in (1.0, -1.0):
        t = alloc.thrusts(torch.tensor(x, dtype=F64), torch.tensor(sign * 200.0, dtype=F64))
        x_t, yaw_t = _hand_force(t)
        assert float(yaw_t) == pytest.approx(sign * yaw_limit, abs=ATOL)
        assert float(x_t) == pytest.approx(min(x, 2 * T_MAX), abs=ATOL)


# ---------------------------------------------------------------------- pvs
def test_pvs_reverse_thrust_is_short_by_k_neg_over_k_pos() -> None:
    """pvs inverts k_pos for both signs: a reverse demand X < 0 (N = 0) gives n = −√(|X|/(2k_pos))
    per propeller and the plant delivers k_neg n|n| · 2 = X k_neg/k_pos (while n ≥ n_min)."""
    p = Propellers()
    alloc = ThrustAllocation(p, mode="pvs")
    x = -torch.linspace(1.0, 220.0, 300, dtype=F64)
    assert bool((-x < 2.0 * K_POS * N_MIN_SHAFT**2).all())  # |X| < 229.4 N: n_c ≥ n_min
    zero = torch.zeros_like(x)
    n_c = alloc.shaft_commands(x, zero)
    assert torch.allclose(n_c, -torch.sqrt(-x / (2.0 * K_POS))[:, None].expand(-1, 2), atol=ATOL)
    delivered = p.force(n_c)[:, 0]
    assert torch.allclose(delivered, x * (K_NEG / K_POS), rtol=0.0, atol=ATOL)
    assert bool((delivered.abs() < x.abs()).all())


def test_pvs_unlimited_commands_and_clipped_plant() -> None:
    """pvs: n_c = sgn(T)√(|T|/k_pos) of the unlimited split T = ((X + N/a)/2, (X − N/a)/2), and
    the plant delivers min(T, T_max) for T > 0, max(T k_neg/k_pos, T_min) for T < 0 (n clipped to
    [n_min, n_max])."""
    p = Propellers()
    alloc = ThrustAllocation(p, mode="pvs")
    x, yaw = _demands()
    t = _hand_split(x, yaw)
    assert torch.allclose(alloc.thrusts(x, yaw), t, rtol=0.0, atol=ATOL)
    n_c = alloc.shaft_commands(x, yaw)
    assert torch.allclose(n_c, torch.sign(t) * torch.sqrt(t.abs() / K_POS), rtol=0.0, atol=ATOL)
    assert bool((n_c > N_MAX_SHAFT).any()) and bool((n_c < N_MIN_SHAFT).any())
    delivered = torch.where(
        t > 0, torch.clamp(t, max=T_MAX), torch.clamp(t * (K_NEG / K_POS), min=T_MIN)
    )
    x_h, yaw_h = _hand_force(delivered)
    tau = p.force(n_c)
    assert torch.allclose(tau[:, 0], x_h, rtol=0.0, atol=ATOL)
    assert torch.allclose(tau[:, 5], yaw_h, rtol=0.0, atol=ATOL)
    # Far beyond the limits both propellers saturate.
    big = alloc.shaft_commands(
        torch.tensor([1000.0, -1000.0], dtype=F64), torch.zeros(2, dtype=F64)
    )
    assert p.force(big)[:, 0].tolist() == pytest.approx([2 * T_MAX, 2 * T_MIN], abs=ATOL)


# ---------------------------------------------------------------------- blend near T = 0
@pytest.mark.parametrize("eps", [1.0, 4.0])
def test_blend_is_the_cubic_below_eps_and_the_root_above(eps: float) -> None:
    """n(T) = c T (5/4 − T²/(4ε²)) for |T| < ε (different from the root strictly inside),
    sgn(T)√(|T|/k(T)) for |T| ≥ ε."""
    alloc = ThrustAllocation(Propellers(), thrust_blend_newtons=eps)
    t = torch.linspace(-3.0 * eps, 3.0 * eps, 6001, dtype=F64)
    n = alloc.shaft_speed_for_thrust(t)
    inner = t.abs() < eps
    assert torch.allclose(n[inner], _hand_cubic(t[inner], eps), rtol=1e-12, atol=1e-300)
    assert torch.allclose(n[~inner], _hand_sqrt(t[~inner]), rtol=1e-12, atol=0.0)
    strict = inner & (t.abs() > 1e-3 * eps)
    assert bool(((n[strict] - _hand_sqrt(t[strict])).abs() > 1e-6).all())


@pytest.mark.parametrize("eps", [1.0, 4.0])
def test_blend_is_continuous_at_eps_and_zero(eps: float) -> None:
    """n is continuous at |T| = ε (cubic c ε = √(ε/k) = root; both sides to 1e-12 relative) and at
    0 (n(0) = 0, |n(T)| ≤ 5c|T|/4 for tiny T)."""
    alloc = ThrustAllocation(Propellers(), thrust_blend_newtons=eps)
    for edge in (eps, -eps):
        e = torch.tensor(edge, dtype=F64)
        inside = torch.nextafter(e, torch.tensor(0.0, dtype=F64))
        outside = torch.nextafter(e, torch.tensor(2.0 * edge, dtype=F64))
        values = alloc.shaft_speed_for_thrust(torch.stack((inside, e, outside)))
        root = float(_hand_sqrt(e))
        assert values.tolist() == pytest.approx([root, root, root], rel=1e-12)
    tiny = torch.tensor([0.0, 1e-300, -1e-300, 1e-200, -1e-200, 1e-12, -1e-12], dtype=F64)
    n = alloc.shaft_speed_for_thrust(tiny)
    assert float(n[0]) == 0.0
    c_max = 1.0 / math.sqrt(K_NEG * eps)
    assert bool((n.abs() <= 1.25 * c_max * tiny.abs() * (1 + 1e-12)).all())
    assert bool((torch.sign(n) == torch.sign(tiny)).all())
    denormal = alloc.shaft_speed_for_thrust(torch.tensor([5e-324, -5e-324], dtype=F64))
    assert bool(torch.isfinite(denormal).all()) and float(denormal.abs().max()) < 1e-320


@pytest.mark.parametrize("eps", [1.0, 4.0])
def test_blend_derivative_is_finite_and_bounded(eps: float) -> None:
    """dn/dT (autograd) is finite everywhere, T = 0 and denormals included, and ≤ 5c/4 =
    1.25/√(k(T) ε); it is positive (the map is monotone)."""
    alloc = ThrustAllocation(Propellers(), thrust_blend_newtons=eps)
    special = torch.tensor(
        [0.0, 5e-324, -5e-324, 1e-300, -1e-300, 1e-12, -1e-12, eps, -eps], dtype=F64
    )
    t = torch.cat((special, torch.linspace(-70.0, 120.0, 20001, dtype=F64))).requires_grad_(True)
    (grad,) = torch.autograd.grad(alloc.shaft_speed_for_thrust(t).sum(), t)
    assert bool(torch.isfinite(grad).all())
    td = t.detach()
    k = torch.where(td > 0, torch.full_like(td, K_POS), torch.full_like(td, K_NEG))
    bound = 1.25 / torch.sqrt(k * eps)
    assert bool((grad <= bound * (1 + 1e-12)).all())
    assert bool((grad > 0).all())
    assert float(grad[0]) == pytest.approx(1.25 / math.sqrt(K_NEG * eps), rel=1e-12)  # k(0) = k_neg
    # Gradients through the whole allocation at zero demand are finite as well.
    for mode in PRIORITY_MODES:
        xy = torch.zeros(2, dtype=F64, requires_grad=True)
        n_c = ThrustAllocation(Propellers(), mode=mode, thrust_blend_newtons=eps)(xy[0], xy[1])
        (g,) = torch.autograd.grad(n_c.sum(), xy)
        assert bool(torch.isfinite(g).all()), mode


@pytest.mark.parametrize("eps", [1.0, 4.0])
def test_blend_thrust_error_is_bounded(eps: float) -> None:
    """The delivered thrust k n|n| of the blended command differs from T by at most
    ε max_s |s²(5/4 − s²/4)² − s| (≈ 0.168 ε, reached at s ≈ 0.355) and not at all for |T| ≥ ε."""
    p = Propellers()
    alloc = ThrustAllocation(p, thrust_blend_newtons=eps)
    e_max = _blend_error_max()
    assert 0.16 < e_max < 0.17
    t = torch.linspace(-eps, eps, 40001, dtype=F64)
    err = (_hand_thrust(alloc.shaft_speed_for_thrust(t)) - t).abs()
    assert float(err.max()) <= e_max * eps * (1 + 1e-9)
    assert float(err.max()) >= e_max * eps * (1 - 1e-4)
    outside = torch.cat((torch.linspace(eps, 66.0, 1000), torch.linspace(-66.0, -eps, 1000)))
    outside = outside.to(F64)
    err_out = (_hand_thrust(alloc.shaft_speed_for_thrust(outside)) - outside).abs()
    assert float(err_out.max()) <= ATOL


def test_zero_blend_is_the_exact_root() -> None:
    """ε = 0: n = sgn(T)√(|T|/k(T)) for every T, tiny ones included, and n(0) = 0."""
    alloc = ThrustAllocation(Propellers(), thrust_blend_newtons=0.0)
    t = torch.tensor(
        [0.0, 5e-324, -5e-324, 1e-300, -1e-300, 1e-12, -1e-12, 0.5, -0.5, 1.0, -1.0, 50.0, -50.0],
        dtype=F64,
    )
    n = alloc.shaft_speed_for_thrust(t)
    assert torch.allclose(n, _hand_sqrt(t), rtol=1e-12, atol=0.0)
    assert float(n[0]) == 0.0


# ---------------------------------------------------------------------- delivered surge
@pytest.mark.parametrize("mode", PRIORITY_MODES)
def test_delivered_surge_force(mode: str) -> None:
    """With N = 0 the delivered surge is X for X ∈ [2ε, 2T_max] and X ∈ [2T_min, −2ε] (each
    propeller X/2, outside the blend), 2T_max above and 2T_min below."""
    alloc = ThrustAllocation(Propellers(), mode=mode)
    fwd = torch.linspace(2.0 * EPS, 2.0 * T_MAX, 500, dtype=F64)
    rev = torch.linspace(2.0 * T_MIN, -2.0 * EPS, 500, dtype=F64)
    for x in (fwd, rev):
        assert torch.allclose(alloc.delivered_surge_force(x), x, rtol=0.0, atol=ATOL)
    above = torch.linspace(2.0 * T_MAX, 600.0, 100, dtype=F64)
    below = torch.linspace(-600.0, 2.0 * T_MIN, 100, dtype=F64)
    assert torch.allclose(
        alloc.delivered_surge_force(above), torch.full_like(above, 239.364), rtol=0.0, atol=ATOL
    )
    assert torch.allclose(
        alloc.delivered_surge_force(below), torch.full_like(below, -133.416), rtol=0.0, atol=ATOL
    )


# ---------------------------------------------------------------------- validation
def test_allocation_modes() -> None:
    """The three documented priorities, in order."""
    assert ALLOCATIONS == ("yaw_first", "surge_first", "pvs")
    assert ThrustAllocation(Propellers()).mode == "yaw_first"
    assert ThrustAllocation(Propellers()).thrust_blend_newtons == 1.0


@pytest.mark.parametrize(
    "kwargs",
    [
        {"mode": "yaw"},
        {"mode": "PVS"},
        {"thrust_blend_newtons": -1e-9},
        {"thrust_blend_newtons": math.nan},
    ],
)
def test_invalid_allocation_arguments_raise(kwargs: dict[str, object]) -> None:
    """An unknown mode, a negative (or NaN) blend width raise ValueError."""
    with pytest.raises(ValueError):
        ThrustAllocation(Propellers(), **kwargs)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "kwargs",
    [
        {"T_n": 0.0},
        {"T_n": -0.1},
        {"T_n": math.nan},
        {"T_n": math.inf},
        {"k_pos": 0.0},
        {"k_neg": -1.0},
        {"n_max": 0.0},
        {"n_min": 1.0},
        {"l1": 0.395, "l2": -0.395},
    ],
)
def test_invalid_propeller_parameters_raise(kwargs: dict[str, float]) -> None:
    """T_n, k_pos, k_neg must be finite and > 0, n_max > 0 > n_min, l1 < 0 < l2."""
    with pytest.raises(ValueError):
        PropellerParameters(**kwargs)


def test_from_dict() -> None:
    """from_dict accepts the field names (values as floats, None kept) and rejects unknown ones."""
    p = PropellerParameters.from_dict({"T_n": 0.2, "k_pos": 1, "n_max": None})
    assert p == PropellerParameters(T_n=0.2, k_pos=1.0)
    assert isinstance(p.k_pos, float)
    with pytest.raises(ValueError, match="unknown"):
        PropellerParameters.from_dict({"T_n": 0.1, "Tn": 0.1})
    with pytest.raises(ValueError):
        PropellerParameters.from_dict({"T_n": 0.0})
