"""The safeguard κ (14), its continuity (Lemma 3); B (12), z_o (16), 𝒩 (19), critical obstacle."""

from __future__ import annotations

import importlib
import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from torch import Tensor

from safeguard_nn.geometry.plane import S, dot
from safeguard_nn.guidance import (
    barrier,
    critical_obstacle,
    in_nominal_set,
    obstacle_direction,
    safeguard,
)
from tests.conftest import f64, generator, uniform, unit_batch

# the module (the package re-exports its function of the same name)
safeguard_module = importlib.import_module("safeguard_nn.guidance.kappa")

pytestmark = pytest.mark.usefixtures("single_thread")

EPS = torch.finfo(torch.float64).eps


# --------------------------------------------------------------------------- references
def ref_kappa(z: np.ndarray, zeta: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Eq. (14) literally, in numpy."""
    s_zeta = np.stack((-zeta[..., 1], zeta[..., 0]), -1)
    side = np.where(np.sum(z * s_zeta, -1) >= 0, 1.0, -1.0)
    root = np.sqrt(np.maximum(1.0 - s * s, 0.0))
    evasive = s[..., None] * zeta + (side * root)[..., None] * s_zeta
    return np.where((np.sum(z * zeta, -1) >= s)[..., None], z, evasive)


def ref_kappa_angle_form(z: np.ndarray, zeta: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Eq. (A.2): κ = cos ξ ζ + sin ξ Sζ with ξ(φ, s) of (A.1), φ = atan2(zᵀSζ, zᵀζ) ∈ (−π, π]."""
    s_zeta = np.stack((-zeta[..., 1], zeta[..., 0]), -1)
    phi = np.arctan2(np.sum(z * s_zeta, -1), np.sum(z * zeta, -1))
    phi = np.where(phi == -math.pi, math.pi, phi)  # the paper's atan2 maps to (−π, π]
    sgn_phi = np.where(phi >= 0, 1.0, -1.0)
    xi = np.where(np.cos(phi) >= s, phi, sgn_phi * np.arccos(np.clip(s, -1.0, 1.0)))
    return np.cos(xi)[..., None] * zeta + np.sin(xi)[..., None] * s_zeta


def _random_cases(n: int, seed: int) -> tuple[Tensor, Tensor, Tensor]:
    """n random (z, ζ, s): a third with s uniform, a third near the switching surface zᵀζ = s,
    a third with s near ±1; special rows with s = ±1, zᵀζ = s and z = −ζ exactly."""
    g = generator(seed)
    zeta = unit_batch(g, n)
    z = unit_batch(g, n)
    s = uniform(g, n, -1.0, 1.0)
    third = n // 3
    c = dot(z, zeta)
    s[third : 2 * third] = (c[third : 2 * third] + uniform(g, third, -1e-3, 1e-3)).clamp(-1, 1)
    ends = torch.where(torch.rand(third, generator=g) < 0.5, -1.0, 1.0).double()
    s[2 * third : 3 * third] = ends * (1 - uniform(g, third, 0.0, 1e-6) ** 2)
    # exact specials
    k = n // 20
    s[:k] = 1.0
    s[k : 2 * k] = -1.0
    s[2 * k : 3 * k] = c[2 * k : 3 * k]  # exactly on the switching surface
    z[3 * k : 4 * k] = -zeta[3 * k : 4 * k]  # head-on: zᵀζ ≈ −1 (rounding)
    s[4 * k : 5 * k] = torch.nextafter(c[4 * k : 5 * k], f64(2.0))  # just above zᵀζ
    return z, zeta, s


def _exact_specials() -> tuple[Tensor, Tensor, Tensor]:
    """Every combination of exactly representable special z, ζ and s values (incl. zᵀζ = −1)."""
    vecs = [[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0], [0.6, 0.8], [-0.6, -0.8], [0.8, -0.6]]
    svals = [-1.0, -1.0 + EPS, -0.6, 0.0, 0.6, 0.8, 1.0 - EPS / 2, 1.0]
    rows = [(z, w, s) for z in vecs for w in vecs for s in svals]
    z = f64([r[0] for r in rows])
    zeta = f64([r[1] for r in rows])
    s = f64([r[2] for r in rows])
    assert float(dot(f64([0.6, 0.8]), f64([-0.6, -0.8]))) == -1.0  # exactly head-on rows exist
    return z, zeta, s


def _check_eq14(z: Tensor, zeta: Tensor, s: Tensor) -> None:
    """All properties of κ demanded by the issue, on a batch of unit z, ζ and s ∈ [−1, 1]."""
    kappa = safeguard(z, zeta, s)
    assert kappa.shape == z.shape
    assert bool(torch.isfinite(kappa).all())
    # unit norm
    assert float((kappa.norm(dim=-1) - 1.0).abs().max()) < 1e-12
    c = dot(z, zeta)
    keep = c >= s
    # κ = z exactly where zᵀζ ≥ s
    assert torch.equal(kappa[keep], z[keep])
    # elsewhere the component along ζ is exactly s and κ is on the side sgn(zᵀSζ) of ζ
    ev = ~keep
    along = dot(kappa, zeta)
    if bool(ev.any()):
        assert float((along[ev] - s[ev]).abs().max()) <= 1e-12
        side = torch.where(dot(z, S(zeta)) >= 0, 1.0, -1.0).double()
        assert float((side * dot(S(zeta), kappa))[ev].min()) >= 0.0
    # in both branches the course has zᵀ... ≥ s: the safety property behind Theorem 2
    assert float((along - s).min()) >= -1e-12
    # the literal formula (14); √(1−s²) is approximated within √eps/4 below 1 − s² = eps
    ref = ref_kappa(z.numpy(), zeta.numpy(), s.numpy())
    tight = (1 - s * s).numpy() > EPS
    np.testing.assert_allclose(kappa.numpy()[tight], ref[tight], rtol=0, atol=1e-15)
    np.testing.assert_allclose(kappa.numpy(), ref, rtol=0, atol=math.sqrt(EPS) / 4 + 1e-15)


def _check_finite_gradient(z: Tensor, zeta: Tensor, s: Tensor) -> None:
    z, zeta, s = (x.clone().requires_grad_() for x in (z, zeta, s))
    w = unit_batch(generator(99), z.shape[:-1])
    kappa = safeguard(z, zeta, s)
    grads = torch.autograd.grad((kappa * w).sum(), (z, zeta, s))
    for gr in grads:
        assert bool(torch.isfinite(gr).all())


# --------------------------------------------------------------------------- κ properties
def test_kappa_on_two_hundred_thousand_random_cases() -> None:
    z, zeta, s = _random_cases(200_000, seed=0)
    _check_eq14(z, zeta, s)
    assert int((dot(z, zeta) < s).sum()) > 50_000  # the evasive branch is well covered


def test_kappa_on_exact_special_values() -> None:
    z, zeta, s = _exact_specials()
    _check_eq14(z, zeta, s)
    # zᵀζ = s exactly selects the nominal branch
    c = dot(z, zeta)
    on = _random_cases(3000, seed=1)
    assert torch.equal(safeguard(on[0], on[1], dot(on[0], on[1])), on[0])
    # s = 1: κ = ζ unless z = ζ; s = −1: κ = z
    one = torch.ones_like(s)
    k1 = safeguard(z, zeta, one)
    torch.testing.assert_close(k1, zeta, atol=0, rtol=0)
    assert torch.equal(safeguard(z, zeta, -one), z)
    assert bool((c >= -1).all())


def test_kappa_value_and_gradient_finite_on_the_whole_domain() -> None:
    for z, zeta, s in (_random_cases(30_000, seed=2), _exact_specials()):
        _check_finite_gradient(z, zeta, s)
    # s slightly outside [−1, 1] (rounding of σ) still gives finite values and gradients
    z, zeta, _ = _random_cases(300, seed=3)
    for bad in (1.0 + EPS, -1.0 - EPS):
        s = torch.full((300,), bad, dtype=torch.float64)
        assert bool(torch.isfinite(safeguard(z, zeta, s)).all())
        _check_finite_gradient(z, zeta, s)


_angles = st.floats(min_value=-math.pi, max_value=math.pi, allow_nan=False)
_special_rel = st.sampled_from([0.0, math.pi, -math.pi, math.pi / 2, -math.pi / 2, 1e-12, -1e-12])
_s_mode = st.sampled_from(["free", "free", "surface", "above", "one", "minus_one", "zero"])


@settings(max_examples=2500)
@given(
    a_zeta=_angles,
    rel=st.one_of(_angles, _special_rel, st.just(None)),
    s_free=st.floats(min_value=-1.0, max_value=1.0, allow_nan=False),
    mode=_s_mode,
)
def test_kappa_hypothesis(a_zeta: float, rel: float | None, s_free: float, mode: str) -> None:
    zeta = f64([math.cos(a_zeta), math.sin(a_zeta)])
    z = -zeta if rel is None else f64([math.cos(a_zeta + rel), math.sin(a_zeta + rel)])
    c = float(dot(z, zeta))
    s = {
        "free": s_free,
        "surface": c,
        "above": math.nextafter(c, 2.0),
        "one": 1.0,
        "minus_one": -1.0,
        "zero": 0.0,
    }[mode]
    s = min(max(s, -1.0), 1.0)
    zb, zetab, sb = z[None], zeta[None], f64([s])
    _check_eq14(zb, zetab, sb)
    _check_finite_gradient(zb, zetab, sb)
    if c < s and abs(c) < 1 - 1e-6:
        # away from zᵀζ = ±1 the angle form (A.2) of the appendix agrees
        ref = ref_kappa_angle_form(zb.numpy(), zetab.numpy(), sb.numpy())
        np.testing.assert_allclose(safeguard(zb, zetab, sb).numpy(), ref, atol=1e-7)


def test_kappa_equals_the_angle_form_A2() -> None:
    z, zeta, s = _random_cases(100_000, seed=4)
    away = dot(z, zeta) > -1 + 1e-6
    z, zeta, s = z[away], zeta[away], s[away]
    ref = ref_kappa_angle_form(z.numpy(), zeta.numpy(), s.numpy())
    np.testing.assert_allclose(safeguard(z, zeta, s).numpy(), ref, rtol=0, atol=1e-7)


def _rot(v: Tensor, alpha: Tensor) -> Tensor:
    c, s = torch.cos(alpha), torch.sin(alpha)
    return torch.stack((c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]), -1)


@pytest.mark.parametrize("delta", [1e-3, 1e-6, 1e-9])
def test_kappa_is_continuous_away_from_head_on_lemma3(delta: float) -> None:
    """Lemma 3, as a modulus of continuity: rotating ζ by α_ζ and z by α_z and moving s by δs
    changes κ by at most |α_ζ| + |α_z − α_ζ| + |arccos s' − arccos s| (κ = R(ζ) unit(ξ) and
    |Δξ| ≤ |Δφ| + |Δ arccos s|, eq. A.1–A.2), on points with zᵀζ ≥ −1 + 0.05 concentrated on the
    switching surface zᵀζ = s, where the two branches of (14) meet."""
    g = generator(5)
    n = 200_000
    zeta = unit_batch(g, n)
    phi = uniform(g, n, -math.pi + 0.32, math.pi - 0.32)  # cos φ ≥ −1 + 0.05
    phi[: n // 10] = uniform(g, n // 10, -1e-3, 1e-3)  # near zᵀSζ = 0 on the nominal side
    z = _rot(zeta, phi)
    c = dot(z, zeta)
    s = torch.where(
        torch.rand(n, generator=g) < 0.7,
        c + uniform(g, n, -3 * delta, 3 * delta),
        uniform(g, n, -1, 1),
    ).clamp(-1.0, 1.0)
    a_zeta, a_z = uniform(g, n, -delta, delta), uniform(g, n, -delta, delta)
    s2 = (s + uniform(g, n, -delta, delta)).clamp(-1.0, 1.0)
    k1 = safeguard(z, zeta, s)
    k2 = safeguard(_rot(z, a_z), _rot(zeta, a_zeta), s2)
    # both branches must actually be mixed in the pairs, or the test proves nothing
    switched = (dot(z, zeta) >= s) != (dot(_rot(z, a_z), _rot(zeta, a_zeta)) >= s2)
    assert int(switched.sum()) > 1000
    bound = (
        a_zeta.abs()
        + (a_z - a_zeta).abs()
        + (torch.arccos(s2) - torch.arccos(s)).abs()
        + 1e-8  # safe_sqrt's approximation of √(1−s²) within √eps/4 of s = ±1 (twice)
    )
    excess = (k2 - k1).norm(dim=-1) - bound
    assert float(excess.max()) <= 0.0, float(excess.max())


def test_kappa_is_discontinuous_at_exactly_head_on() -> None:
    """Outside Lemma 3's set: at z = −ζ the side flips with the sign of an arbitrarily small
    rotation of z, while at z = −ζ itself sgn(0) = 1 picks +Sζ."""
    zeta = f64([[0.6, 0.8]])
    z = -zeta
    s = f64([0.3])
    at = safeguard(z, zeta, s)
    root = math.sqrt(1 - 0.09)
    torch.testing.assert_close(at, 0.3 * zeta + root * S(zeta), atol=1e-15, rtol=0)
    # rotating z = −ζ by +α gives zᵀSζ = −sin α < 0: the side −Sζ; by −α: the side +Sζ
    plus = safeguard(_rot(z, f64([1e-9])), zeta, s)
    minus = safeguard(_rot(z, f64([-1e-9])), zeta, s)
    torch.testing.assert_close(minus, at, atol=1e-15, rtol=0)
    torch.testing.assert_close(plus, 0.3 * zeta - root * S(zeta), atol=1e-15, rtol=0)
    assert float((plus - minus).norm()) > 1.9  # a jump of 2√(1 − s²) for a 1e-9 rad change


def test_kappa_gradcheck_off_the_switching_surface() -> None:
    g = generator(6)
    n = 400
    zeta = unit_batch(g, n)
    z = unit_batch(g, n)
    s = uniform(g, n, -0.9, 0.9)
    c = dot(z, zeta)
    ok = ((c - s).abs() > 0.1) & (dot(z, S(zeta)).abs() > 0.1)
    z, zeta, s = z[ok][:24], zeta[ok][:24], s[ok][:24]
    keep = dot(z, zeta) >= s
    assert 4 <= int(keep.sum()) <= 20  # both branches
    inputs = tuple(x.clone().requires_grad_() for x in (z, zeta, s))
    assert torch.autograd.gradcheck(safeguard, inputs, eps=1e-6, atol=1e-8, rtol=1e-6)
    assert torch.autograd.gradgradcheck(safeguard, inputs, eps=1e-6, atol=1e-6, rtol=1e-5)


def test_kappa_batched_over_leading_dims() -> None:
    z, zeta, s = _random_cases(600, seed=7)
    out = safeguard(z.view(2, 3, 100, 2), zeta.view(2, 3, 100, 2), s.view(2, 3, 100))
    assert out.shape == (2, 3, 100, 2)
    torch.testing.assert_close(out.reshape(600, 2), safeguard(z, zeta, s), atol=0, rtol=0)
    # broadcasting one obstacle direction over many courses
    one = safeguard(z, zeta[:1].expand(600, 2), s)
    torch.testing.assert_close(one, safeguard(z, zeta[:1], s), atol=0, rtol=0)


# --------------------------------------------------------------------------- B, z_o, 𝒩
def test_barrier_eq12() -> None:
    g = generator(8)
    p = torch.randn(1000, 2, generator=g, dtype=torch.float64) * 30
    c = torch.randn(1000, 2, generator=g, dtype=torch.float64) * 30
    r = uniform(g, 1000, 0.5, 20.0)
    B = barrier(p, c, r)
    np.testing.assert_allclose(
        B.numpy(), r.numpy() - np.linalg.norm((p - c).numpy(), axis=-1), atol=1e-13
    )
    assert float(barrier(f64([3.0, 4.0]), f64([0.0, 0.0]), f64(5.0))) == 0.0  # on the boundary
    assert float(barrier(f64([0.0, 0.0]), f64([0.0, 0.0]), f64(5.0))) == 5.0  # at the centre
    pc = c.clone().requires_grad_()
    (grad,) = torch.autograd.grad(barrier(c, pc, r).sum(), pc)  # p = p_o: finite gradient
    assert bool(torch.isfinite(grad).all())


def test_obstacle_direction_eq16() -> None:
    g = generator(9)
    p = torch.randn(1000, 2, generator=g, dtype=torch.float64) * 30
    c = torch.randn(1000, 2, generator=g, dtype=torch.float64) * 30
    z_o = obstacle_direction(p, c)
    d = (p - c).numpy()
    np.testing.assert_allclose(
        z_o.numpy(), d / np.linalg.norm(d, axis=-1, keepdims=True), atol=1e-15
    )
    # −∇B = z_o
    pp = p.clone().requires_grad_()
    (grad,) = torch.autograd.grad(barrier(pp, c, torch.ones(1000).double()).sum(), pp)
    torch.testing.assert_close(-grad, z_o, atol=1e-15, rtol=0)
    # at the centre (outside the flow set C): finite, unit, zero gradient
    pc = c[:5].clone().requires_grad_()
    out = obstacle_direction(pc, c[:5])
    assert torch.equal(out.detach(), f64([[1.0, 0.0]]).expand(5, 2))
    (grad,) = torch.autograd.grad(out.sum(), pc)
    assert bool(torch.isfinite(grad).all())


def test_in_nominal_set_eq19_matches_the_kept_branch() -> None:
    z, zeta, s = _random_cases(50_000, seed=10)
    member = in_nominal_set(z, zeta, s)
    assert member.dtype == torch.bool
    np.testing.assert_array_equal(member.numpy(), np.sum(z.numpy() * zeta.numpy(), -1) >= s.numpy())
    kappa = safeguard(z, zeta, s)
    assert torch.equal(kappa[member], z[member])
    clearly_out = dot(z, zeta) < s - 1e-6
    assert bool(((kappa - z).norm(dim=-1)[clearly_out] > 1e-7).all())


@pytest.mark.parametrize("unroll", [True, False])
def test_critical_obstacle_picks_the_largest_barrier(
    unroll: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Both selections (the where chain up to UNROLL_OBSTACLES obstacles, argmax above) pick
    numpy's argmax of the barrier values."""
    monkeypatch.setattr(safeguard_module, "UNROLL_OBSTACLES", 64 if unroll else 0)
    g = generator(11)
    s_, k_ = 40, 5
    obstacles = torch.cat(
        (
            torch.randn(s_, k_, 2, generator=g, dtype=torch.float64) * 40,
            uniform(g, (s_, k_, 1), 1.0, 15.0),
        ),
        -1,
    )
    p = torch.randn(3, s_, 2, generator=g, dtype=torch.float64) * 40  # leading time dim
    B, z_o, idx = critical_obstacle(p, obstacles)
    assert B.shape == idx.shape == (3, s_) and z_o.shape == (3, s_, 2)
    pn, on = p.numpy(), obstacles.numpy()
    d = pn[:, :, None, :] - on[None, :, :, :2]
    b_all = on[None, :, :, 2] - np.linalg.norm(d, axis=-1)
    np.testing.assert_array_equal(idx.numpy(), b_all.argmax(-1))
    np.testing.assert_allclose(B.numpy(), b_all.max(-1), atol=1e-13)
    best = np.take_along_axis(d, b_all.argmax(-1)[..., None, None], axis=2)[:, :, 0]
    np.testing.assert_allclose(
        z_o.numpy(), best / np.linalg.norm(best, axis=-1, keepdims=True), atol=1e-14
    )
    # single obstacle: the same as barrier / obstacle_direction
    B1, z1, i1 = critical_obstacle(p[0], obstacles[:, :1])
    torch.testing.assert_close(B1, barrier(p[0], obstacles[:, 0, :2], obstacles[:, 0, 2]))
    torch.testing.assert_close(z1, obstacle_direction(p[0], obstacles[:, 0, :2]))
    assert bool((i1 == 0).all())


def test_critical_obstacle_ties_and_gradient_agree_between_selections(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Duplicated obstacles (as the random encounters pad them) select the first copy, like
    argmax; value, direction, index and the gradient w.r.t. p are the same for the where chain
    and for argmax/gather."""
    g = generator(12)
    s_ = 30
    base = torch.cat(
        (
            torch.randn(s_, 3, 2, generator=g, dtype=torch.float64) * 30,
            uniform(g, (s_, 3, 1), 1.0, 10.0),
        ),
        -1,
    )
    obstacles = torch.cat((base, base[:, :1], base[:, 1:2]), dim=1)  # copies at 3 and 4
    p = torch.randn(2, s_, 2, generator=g, dtype=torch.float64) * 30
    out = {}
    for unroll in (True, False):
        monkeypatch.setattr(safeguard_module, "UNROLL_OBSTACLES", 64 if unroll else 0)
        q = p.clone().requires_grad_(True)
        B, z_o, idx = critical_obstacle(q, obstacles)
        (grad,) = torch.autograd.grad((B + z_o.sum(-1)).sum(), q)
        out[unroll] = (B.detach(), z_o.detach(), idx, grad)
        assert int(idx.max()) <= 2  # never a later copy of an equal barrier
    for a, b in zip(out[True], out[False], strict=True):
        assert torch.equal(a, b)


def test_kappa_side_tolerance_band() -> None:
    """With a tie band δ the side is +Sζ for zᵀSζ ∈ [−δ, ∞) and −Sζ below −δ (sin α = −zᵀSζ).

    Both sides keep ζᵀκ = s exactly, which is all Theorem 2 needs.
    """
    zeta = f64([[0.6, 0.8]])
    s = f64([0.3])
    root = math.sqrt(1 - 0.09)
    plus_side = 0.3 * zeta + root * S(zeta)
    minus_side = 0.3 * zeta - root * S(zeta)
    delta = 1e-4
    for alpha, expected in (
        (0.5e-4, plus_side),  # zᵀSζ = −sin(0.5e-4) inside the band → +Sζ
        (0.99e-4, plus_side),
        (1.01e-4, minus_side),  # just outside the band → the paper's side
        (-1e-3, plus_side),
    ):
        k = safeguard(_rot(-zeta, f64([alpha])), zeta, s, side_tolerance=delta)
        torch.testing.assert_close(k, expected, atol=1e-15, rtol=0)
        torch.testing.assert_close(dot(k, zeta), s, atol=1e-15, rtol=0)
    # δ = 0 is the paper's sgn: a 1e-9 rad rotation already flips the side
    k0 = safeguard(_rot(-zeta, f64([1e-9])), zeta, s, side_tolerance=0.0)
    torch.testing.assert_close(k0, minus_side, atol=1e-15, rtol=0)
