"""Geometry helpers of the paper's notation section, against hand-written matrices and math.*."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from safeguard_nn.geometry.plane import (
    R,
    S,
    angle,
    dot,
    rotate,
    rotate_T,
    safe_norm,
    safe_sqrt,
    sgn,
    ssa,
    unit,
)
from tests.conftest import f64, generator, uniform, unit_batch

pytestmark = pytest.mark.usefixtures("single_thread")

S_MATRIX = np.array([[0.0, -1.0], [1.0, 0.0]])
LEADING = (2, 3, 4)  # several leading batch dims


def test_S_on_basis_vectors_is_a_quarter_turn_north_to_east() -> None:
    north, east = f64([1.0, 0.0]), f64([0.0, 1.0])
    assert torch.equal(S(north), east)  # NED: S turns North into East (starboard)
    assert torch.equal(S(east), -north)
    assert torch.equal(S(S(north)), -north)


def test_S_matches_the_matrix_on_a_batch() -> None:
    x = torch.randn(*LEADING, 2, generator=generator(0), dtype=torch.float64)
    ref = np.einsum("ij,...j->...i", S_MATRIX, x.numpy())
    out = S(x)
    assert out.shape == x.shape
    np.testing.assert_array_equal(out.numpy(), ref)


def test_R_is_the_hand_written_matrix_z_Sz() -> None:
    z = unit_batch(generator(1), LEADING)
    Rz = R(z)
    assert Rz.shape == (*LEADING, 2, 2)
    z1, z2 = z[..., 0].numpy(), z[..., 1].numpy()
    ref = np.stack((np.stack((z1, -z2), -1), np.stack((z2, z1), -1)), -2)  # rows
    np.testing.assert_array_equal(Rz.numpy(), ref)
    # columns are z and S z
    np.testing.assert_array_equal(Rz[..., :, 0].numpy(), z.numpy())
    np.testing.assert_array_equal(Rz[..., :, 1].numpy(), S(z).numpy())


def test_R_of_a_unit_vector_is_in_SO2() -> None:
    z = unit_batch(generator(2), (*LEADING, 50))
    Rz = R(z)
    eye = torch.eye(2, dtype=torch.float64).expand_as(Rz)
    torch.testing.assert_close(Rz.transpose(-1, -2) @ Rz, eye, atol=1e-15, rtol=0)
    torch.testing.assert_close(torch.linalg.det(Rz), torch.ones(z.shape[:-1]).double())


def test_R_of_heading_rotates_north_onto_heading() -> None:
    a = uniform(generator(3), 100, -math.pi, math.pi)
    north = f64([1.0, 0.0]).expand(100, 2)
    torch.testing.assert_close(R(unit(a)) @ north.unsqueeze(-1), unit(a).unsqueeze(-1))


def test_rotate_and_rotate_T_match_the_matrix_and_are_inverse() -> None:
    g = generator(4)
    z = unit_batch(g, LEADING)
    x = torch.randn(*LEADING, 2, generator=g, dtype=torch.float64)
    Rz = R(z)
    torch.testing.assert_close(rotate(z, x), (Rz @ x.unsqueeze(-1)).squeeze(-1), atol=1e-14, rtol=0)
    torch.testing.assert_close(
        rotate_T(z, x), (Rz.transpose(-1, -2) @ x.unsqueeze(-1)).squeeze(-1), atol=1e-14, rtol=0
    )
    torch.testing.assert_close(rotate_T(z, rotate(z, x)), x, atol=1e-14, rtol=0)
    torch.testing.assert_close(rotate(z, rotate_T(z, x)), x, atol=1e-14, rtol=0)


def test_rotate_adds_angles() -> None:
    g = generator(5)
    a, b = uniform(g, 200, -10, 10), uniform(g, 200, -10, 10)
    torch.testing.assert_close(rotate(unit(a), unit(b)), unit(a + b), atol=1e-13, rtol=0)
    torch.testing.assert_close(rotate_T(unit(a), unit(b)), unit(b - a), atol=1e-13, rtol=0)


def test_rotate_broadcasts_over_leading_dims() -> None:
    g = generator(6)
    z = unit_batch(g, (3, 1))
    x = torch.randn(1, 5, 2, generator=g, dtype=torch.float64)
    out = rotate(z, x)
    assert out.shape == (3, 5, 2)
    for i in range(3):
        for j in range(5):
            torch.testing.assert_close(out[i, j], R(z[i, 0]) @ x[0, j])


def test_dot() -> None:
    g = generator(7)
    a = torch.randn(*LEADING, 2, generator=g, dtype=torch.float64)
    b = torch.randn(*LEADING, 2, generator=g, dtype=torch.float64)
    ref = a[..., 0].numpy() * b[..., 0].numpy() + a[..., 1].numpy() * b[..., 1].numpy()
    np.testing.assert_allclose(dot(a, b).numpy(), ref, rtol=0, atol=1e-15)


def test_sgn_has_sgn_zero_equal_one_and_zero_gradient() -> None:
    x = f64([-3.0, -1e-300, -0.0, 0.0, 1e-300, 2.0, -math.inf, math.inf]).requires_grad_()
    out = sgn(x)
    assert out.tolist() == [-1.0, -1.0, 1.0, 1.0, 1.0, 1.0, -1.0, 1.0]
    assert out.dtype == torch.float64
    # d(sgn(x)·x)/dx = sgn(x): sgn contributes no derivative of its own (and no NaN/inf)
    (grad,) = torch.autograd.grad((out * x).sum(), x)
    assert torch.equal(grad, out.detach())


def test_sgn_batched_values_in_minus_one_one() -> None:
    x = torch.randn(*LEADING, generator=generator(8), dtype=torch.float64)
    out = sgn(x)
    assert out.shape == x.shape
    np.testing.assert_array_equal(out.numpy(), np.where(x.numpy() >= 0, 1.0, -1.0))


def _ssa_reference(x: float) -> float:
    """Independent smallest signed angle in [-π, π): math.remainder maps to [-π, π]."""
    r = math.remainder(x, 2.0 * math.pi)
    return -math.pi if r >= math.pi else r


def _angle_gap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|a − b| modulo 2π, via atan2(sin, cos) (independent of ssa)."""
    d = a - b
    return np.abs(np.arctan2(np.sin(d), np.cos(d)))


def test_ssa_special_values() -> None:
    x = f64([0.0, math.pi, -math.pi, 3 * math.pi / 2, -3 * math.pi / 2, 2 * math.pi, 7.0, -7.0])
    expected = [0.0, -math.pi, -math.pi, -math.pi / 2, math.pi / 2, 0.0, 7.0 - 2 * math.pi]
    expected.append(-7.0 + 2 * math.pi)
    torch.testing.assert_close(ssa(x), f64(expected), atol=1e-15, rtol=0)


def test_ssa_on_many_values_against_math_remainder_and_atan2() -> None:
    g = generator(9)
    x = torch.cat(
        (
            uniform(g, 20000, -1000.0, 1000.0),
            uniform(g, 5000, -7.0, 7.0),
            torch.arange(-20, 21, dtype=torch.float64) * math.pi,  # multiples of π
            torch.arange(-20, 21, dtype=torch.float64) * (math.pi / 2),
        )
    )
    y = ssa(x).numpy()
    assert y.shape == x.shape
    assert bool(np.all(y >= -math.pi)) and bool(np.all(y <= math.pi))
    ref = np.array([_ssa_reference(v) for v in x.tolist()])
    # equal as angles (π and −π are the same angle) ...
    assert float(_angle_gap(y, ref).max()) < 1e-12
    assert float(_angle_gap(y, x.numpy()).max()) < 1e-12
    # ... and equal as numbers wherever the result is not at the ±π seam
    inner = np.abs(ref) < math.pi - 1e-9
    np.testing.assert_allclose(y[inner], ref[inner], rtol=0, atol=1e-12)
    ref_atan2 = np.arctan2(np.sin(x.numpy()), np.cos(x.numpy()))
    np.testing.assert_allclose(y[inner], ref_atan2[inner], rtol=0, atol=1e-10)


@settings(max_examples=300)
@given(st.floats(min_value=-1e4, max_value=1e4, allow_nan=False))
def test_ssa_hypothesis(x: float) -> None:
    y = float(ssa(f64(x)))
    assert -math.pi <= y <= math.pi
    assert float(_angle_gap(np.array(y), np.array(_ssa_reference(x)))) < 1e-11


def test_ssa_range_is_half_open_at_float_edges() -> None:
    """ssa promises [-π, π): the angles just below −π must map to just below +π, never to +π.

    Known bug (reported): ssa(nextafter(-π, -inf)) returns +π (= float(math.pi)) because
    remainder(x + π, 2π) rounds up to 2π.
    """
    edge = [math.nextafter(-math.pi, -math.inf), math.nextafter(math.pi, math.inf)]
    edge += [-math.pi - 2e-16, -3 * math.pi - 1e-15, math.pi - 1e-300]
    y = ssa(f64(edge))
    assert bool((y >= -math.pi).all()) and bool((y < math.pi).all()), y.tolist()


def test_ssa_batched_and_idempotent() -> None:
    x = uniform(generator(10), LEADING, -50.0, 50.0)
    y = ssa(x)
    assert y.shape == x.shape
    torch.testing.assert_close(ssa(y), y, atol=1e-15, rtol=0)
    torch.testing.assert_close(ssa(x + 2 * math.pi * 3), y, atol=1e-12, rtol=0)


def test_unit_and_angle_follow_ned() -> None:
    torch.testing.assert_close(unit(f64(0.0)), f64([1.0, 0.0]))  # course 0: North
    torch.testing.assert_close(unit(f64(math.pi / 2)), f64([0.0, 1.0]), atol=1e-16, rtol=0)  # East
    torch.testing.assert_close(angle(f64([0.0, 1.0])), f64(math.pi / 2))
    assert float(angle(f64([-1.0, 0.0]))) == math.pi  # atan2 range (−π, π]
    a = uniform(generator(11), LEADING, -math.pi + 1e-9, math.pi)
    torch.testing.assert_close(angle(unit(a)), a, atol=1e-14, rtol=0)
    torch.testing.assert_close(S(unit(a)), unit(a + math.pi / 2), atol=1e-15, rtol=0)
    v = torch.randn(*LEADING, 2, generator=generator(12), dtype=torch.float64)
    np.testing.assert_allclose(
        angle(v).numpy(), np.arctan2(v[..., 1].numpy(), v[..., 0].numpy()), rtol=0, atol=1e-15
    )


def test_safe_sqrt_value_and_finite_gradient() -> None:
    eps = torch.finfo(torch.float64).eps
    x = f64([-1.0, -1e-300, 0.0, 1e-300, eps / 4, eps, 2 * eps, 1e-8, 0.25, 4.0, 1e6])
    x.requires_grad_()
    y = safe_sqrt(x)
    ref = np.sqrt(np.maximum(x.detach().numpy(), 0.0))
    np.testing.assert_allclose(y.detach().numpy(), ref, rtol=0, atol=math.sqrt(eps) / 4 + 1e-300)
    big = x.detach().numpy() > eps
    np.testing.assert_allclose(y.detach().numpy()[big], ref[big], rtol=1e-15, atol=0)
    (grad,) = torch.autograd.grad(y.sum(), x)
    assert bool(torch.isfinite(grad).all())
    assert float(grad.max()) <= 1 / math.sqrt(eps) + 1e-6
    np.testing.assert_allclose(grad.numpy()[big], 0.5 / ref[big], rtol=1e-12)


def test_safe_norm_value_and_gradient_at_zero() -> None:
    g = generator(13)
    x = torch.randn(*LEADING, 2, generator=g, dtype=torch.float64)
    x[0, 0, 0] = 0.0
    x.requires_grad_()
    n = safe_norm(x)
    np.testing.assert_allclose(
        n.detach().numpy(), np.linalg.norm(x.detach().numpy(), axis=-1), rtol=1e-15, atol=0
    )
    (grad,) = torch.autograd.grad(n.sum(), x)
    assert bool(torch.isfinite(grad).all())
    assert torch.equal(grad[0, 0, 0], torch.zeros(2, dtype=torch.float64))
    rest = grad[0, 0, 1:]
    torch.testing.assert_close(rest, x.detach()[0, 0, 1:] / n.detach()[0, 0, 1:, None])


@pytest.mark.parametrize("fn", [S, lambda z: rotate(z, z), lambda z: rotate_T(z, S(z))])
def test_batched_equals_elementwise(fn: object) -> None:
    assert callable(fn)
    z = unit_batch(generator(14), LEADING)
    out = fn(z)
    flat = torch.stack([fn(v) for v in z.reshape(-1, 2)])
    torch.testing.assert_close(out.reshape(-1, 2), flat, atol=0, rtol=0)
