"""LOS guidance, eqs. (5)–(9), against an independent numpy implementation of the paper."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from safeguard_nn.geometry import paths
from safeguard_nn.guidance import (
    los_course,
    los_vector,
    nominal_guidance,
    path_errors,
    path_speed,
    theta_rate,
)
from tests.conftest import f64, generator, uniform, unit_batch

pytestmark = pytest.mark.usefixtures("single_thread")

N = 5000


def _R(z: np.ndarray) -> np.ndarray:
    """R(z) = (z  Sz) as explicit (..., 2, 2) matrices."""
    out = np.empty((*z.shape[:-1], 2, 2))
    out[..., 0, 0], out[..., 0, 1] = z[..., 0], -z[..., 1]
    out[..., 1, 0], out[..., 1, 1] = z[..., 1], z[..., 0]
    return out


def _matvec(m: np.ndarray, x: np.ndarray) -> np.ndarray:
    return np.einsum("...ij,...j->...i", m, x)


def ref_eps(p: np.ndarray, p_r: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """(5): ε = R(τ)ᵀ (p − p_r)."""
    return _matvec(np.swapaxes(_R(tau), -1, -2), p - p_r)


def ref_z_delta(eps2: np.ndarray, lookahead: float) -> np.ndarray:
    """(7): z_Δ = (Δ, −ε₂) / √(Δ² + ε₂²)."""
    return (
        np.stack((np.full_like(eps2, lookahead), -eps2), -1)
        / np.sqrt(lookahead**2 + eps2**2)[..., None]
    )


def ref_course(z_delta: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """(6): κ̄ = R(z_Δ) τ."""
    return _matvec(_R(z_delta), tau)


def ref_theta_rate(
    z_delta: np.ndarray, v: np.ndarray, p: np.ndarray, p_r: np.ndarray, dp_r: np.ndarray, mu: float
) -> np.ndarray:
    """(8)–(9): θ̇ = e₁ᵀ z_Δ v / |p_r'| + μ (p − p_r)ᵀ p_r'."""
    v_s = v / np.linalg.norm(dp_r, axis=-1)
    return z_delta[..., 0] * v_s + mu * np.sum((p - p_r) * dp_r, -1)


def _wrap(a: np.ndarray) -> np.ndarray:
    return np.arctan2(np.sin(a), np.cos(a))


def test_path_errors_eq5() -> None:
    g = generator(0)
    p = torch.randn(N, 2, generator=g, dtype=torch.float64) * 50
    p_r = torch.randn(N, 2, generator=g, dtype=torch.float64) * 50
    tau = unit_batch(g, N)
    eps = path_errors(p, p_r, tau)
    assert eps.shape == (N, 2)
    np.testing.assert_allclose(
        eps.numpy(), ref_eps(p.numpy(), p_r.numpy(), tau.numpy()), atol=1e-12
    )
    # |ε| = |p − p_r| (a rotation)
    torch.testing.assert_close(eps.norm(dim=-1), (p - p_r).norm(dim=-1))


def test_path_errors_signs_ned() -> None:
    """Path going North: a vehicle ahead has ε₁ > 0, one to the East (starboard) has ε₂ > 0;
    path going East: a vehicle to the South (starboard) has ε₂ > 0."""
    tau = f64([[1.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    p = f64([[5.0, 0.0], [0.0, 3.0], [0.0, 0.0]])
    p_r = f64([[0.0, 0.0], [0.0, 0.0], [2.0, 0.0]])
    torch.testing.assert_close(path_errors(p, p_r, tau), f64([[5.0, 0.0], [0.0, 3.0], [0.0, 2.0]]))


def test_los_vector_eq7() -> None:
    g = generator(1)
    eps2 = torch.cat(
        (torch.randn(N, generator=g, dtype=torch.float64) * 30, f64([0.0, 1e-300, 1e8]))
    )
    for lookahead in (0.5, 10.0, 37.0):
        z = los_vector(eps2, lookahead)
        np.testing.assert_allclose(z.numpy(), ref_z_delta(eps2.numpy(), lookahead), atol=1e-15)
        torch.testing.assert_close(z.norm(dim=-1), torch.ones(len(eps2)).double())
    assert torch.equal(los_vector(f64([0.0]), 10.0), f64([[1.0, 0.0]]))
    # batched lookahead
    lk = uniform(g, (3, 4), 1.0, 20.0)
    e2 = torch.randn(3, 4, generator=g, dtype=torch.float64) * 10
    np.testing.assert_allclose(
        los_vector(e2, lk).numpy(),
        np.stack((lk.numpy(), -e2.numpy()), -1)
        / np.sqrt(lk.numpy() ** 2 + e2.numpy() ** 2)[..., None],
        atol=1e-15,
    )


def test_los_course_eq6_and_angle_sum() -> None:
    """κ̄ = R(z_Δ)τ, and its course angle is the sum of the angles of z_Δ and τ (mod 2π)."""
    g = generator(2)
    tau = unit_batch(g, (10, N // 10))
    eps2 = torch.randn(10, N // 10, generator=g, dtype=torch.float64) * 20
    z = los_vector(eps2, 8.0)
    k = los_course(z, tau)
    assert k.shape == (10, N // 10, 2)
    np.testing.assert_allclose(
        k.numpy(), ref_course(ref_z_delta(eps2.numpy(), 8.0), tau.numpy()), atol=1e-14
    )
    chi = np.arctan2(k[..., 1].numpy(), k[..., 0].numpy())
    chi_sum = np.arctan2(z[..., 1].numpy(), z[..., 0].numpy()) + np.arctan2(
        tau[..., 1].numpy(), tau[..., 0].numpy()
    )
    assert float(np.abs(_wrap(chi - chi_sum)).max()) < 1e-12
    # the LOS angle is −atan(ε₂/Δ): a vehicle to starboard of the path is steered to port
    np.testing.assert_allclose(
        _wrap(chi - np.arctan2(tau[..., 1].numpy(), tau[..., 0].numpy())),
        -np.arctan(eps2.numpy() / 8.0),
        atol=1e-12,
    )


def test_path_speed_eq8() -> None:
    g = generator(3)
    dp = torch.randn(N, 2, generator=g, dtype=torch.float64) * 3  # not unit on purpose
    v = uniform(g, N, 0.1, 6.0)
    np.testing.assert_allclose(
        path_speed(v, dp).numpy(), v.numpy() / np.linalg.norm(dp.numpy(), axis=-1), rtol=1e-14
    )


def test_theta_rate_eq9() -> None:
    g = generator(4)
    p = torch.randn(N, 2, generator=g, dtype=torch.float64) * 40
    p_r = torch.randn(N, 2, generator=g, dtype=torch.float64) * 40
    dp = torch.randn(N, 2, generator=g, dtype=torch.float64) * 2
    v = uniform(g, N, 0.5, 5.0)
    eps2 = torch.randn(N, generator=g, dtype=torch.float64) * 10
    z = los_vector(eps2, 6.0)
    for mu in (0.0, 0.3, 2.0):
        out = theta_rate(z, path_speed(v, dp), p, p_r, dp, mu)
        ref = ref_theta_rate(z.numpy(), v.numpy(), p.numpy(), p_r.numpy(), dp.numpy(), mu)
        np.testing.assert_allclose(out.numpy(), ref, rtol=1e-12, atol=1e-11)


def _mixed_paths() -> paths.Path:
    return paths.concat(
        [
            paths.line(f64([[0.0, 0.0], [5.0, 5.0]]), f64([0.3, -2.0])),
            paths.circle(
                f64([[10.0, 0.0], [0.0, -20.0]]), f64([15.0, 40.0]), torch.tensor([True, False])
            ),
            paths.waypoints(
                f64(
                    [
                        [[0.0, 0.0], [30.0, 10.0], [40.0, 50.0]],
                        [[0.0, 0.0], [0.0, 30.0], [30.0, 30.0]],
                    ]
                )
            ),
        ]
    )


def test_nominal_guidance_composes_5_to_9() -> None:
    path = _mixed_paths()
    g = generator(5)
    s = path.batch_size
    theta = uniform(g, (50, s), -20.0, 120.0)
    p = path.evaluate(theta)[0] + torch.randn(50, s, 2, generator=g, dtype=torch.float64) * 25
    v = uniform(g, s, 0.5, 5.0)
    lookahead, mu = 7.5, 0.4
    out = nominal_guidance(path, p, theta, v, lookahead, mu)
    p_r, dp = (x.numpy() for x in path.evaluate(theta))
    tau = dp / np.linalg.norm(dp, axis=-1, keepdims=True)
    eps = ref_eps(p.numpy(), p_r, tau)
    z = ref_z_delta(eps[..., 1], lookahead)
    np.testing.assert_allclose(out.p_r.numpy(), p_r, atol=1e-14)
    np.testing.assert_allclose(out.tau.numpy(), tau, atol=1e-15)
    np.testing.assert_allclose(out.eps.numpy(), eps, atol=1e-12)
    np.testing.assert_allclose(out.z_delta.numpy(), z, atol=1e-14)
    np.testing.assert_allclose(out.course.numpy(), ref_course(z, tau), atol=1e-14)
    ref_rate = ref_theta_rate(z, np.broadcast_to(v.numpy(), theta.shape), p.numpy(), p_r, dp, mu)
    np.testing.assert_allclose(out.theta_dot.numpy(), ref_rate, atol=1e-11)


def test_on_the_path_the_law_follows_the_tangent() -> None:
    """On 𝒜 (p = p_r(θ)): ε = 0, z_Δ = e₁, κ̄ = τ and θ̇ = v_s = v (|p_r'| = 1)."""
    path = _mixed_paths()
    theta = uniform(generator(6), (20, path.batch_size), -20.0, 120.0)
    p_r, dp = path.evaluate(theta)
    v = torch.full((path.batch_size,), 2.5, dtype=torch.float64)
    out = nominal_guidance(path, p_r, theta, v, 10.0, 0.5)
    assert torch.equal(out.eps, torch.zeros_like(out.eps))
    assert torch.equal(out.z_delta, torch.tensor([1.0, 0.0]).double().expand_as(out.z_delta))
    torch.testing.assert_close(out.course, dp, atol=1e-15, rtol=0)
    torch.testing.assert_close(out.theta_dot, torch.full_like(theta, 2.5), atol=1e-14, rtol=0)


def test_nominal_guidance_gradients_are_finite_and_correct() -> None:
    path = _mixed_paths()
    g = generator(7)
    s = path.batch_size
    theta = uniform(g, s, 1.0, 30.0).requires_grad_()
    p = (
        path.evaluate(theta.detach())[0] + torch.randn(s, 2, generator=g, dtype=torch.float64) * 5
    ).requires_grad_()
    v = uniform(g, s, 0.5, 5.0)

    def f(p: torch.Tensor, theta: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        out = nominal_guidance(path, p, theta, v, 6.0, 0.5)
        return out.course, out.theta_dot

    assert torch.autograd.gradcheck(f, (p, theta), eps=1e-6, atol=1e-6)


def test_lookahead_limits() -> None:
    """Far off the path the LOS course points (almost) straight at it; Δ → ∞ recovers τ."""
    tau = f64([[1.0, 0.0]])
    far = los_course(los_vector(f64([1e6]), 1.0), tau)  # far to starboard: steer West
    torch.testing.assert_close(far, f64([[0.0, -1.0]]), atol=1e-6, rtol=0)
    near = los_course(los_vector(f64([3.0]), 1e9), tau)
    torch.testing.assert_close(near, tau, atol=1e-8, rtol=0)
    assert not math.isnan(float(far.sum()))
