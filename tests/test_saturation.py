"""Saturation functions σ(B, y): tanh (20), the neural σ_φ (21) of §4.3, and the bound (22)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from torch import Tensor, nn
from torch.func import functional_call

from safeguard_nn.saturation.laws import NeuralSaturation, TanhSaturation, log_cosh
from tests.conftest import generator, uniform

pytestmark = pytest.mark.usefixtures("single_thread")

SEEDS = [0, 1, 2, 7, 123]


def _inputs(n: int, seed: int, b_scale: float = 20.0) -> tuple[Tensor, Tensor]:
    """B (n,) and y (n, 4) = (z_o in the body frame, ν₁, ν₂), float64."""
    g = generator(seed)
    B = torch.randn(n, generator=g, dtype=torch.float64) * b_scale
    a = uniform(g, n, -math.pi, math.pi)
    y = torch.stack(
        (torch.cos(a), torch.sin(a), uniform(g, n, 0.0, 5.0), uniform(g, n, -1.0, 1.0)), -1
    )
    return B, y


def _numpy_a_phi(sat: NeuralSaturation, B: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Independent forward pass of §4.3 from the raw weights (float64 numpy):
    5 → 30 swish → 30 swish → 10 log cosh → 1, then a_max·ς."""
    linears = [m for m in sat.net if isinstance(m, nn.Linear)]
    w = [(m.weight.detach().double().numpy(), m.bias.detach().double().numpy()) for m in linears]
    h = np.concatenate((B[:, None], y), -1)
    swish = lambda x: x / (1.0 + np.exp(-x))  # noqa: E731
    h = swish(h @ w[0][0].T + w[0][1])
    h = swish(h @ w[1][0].T + w[1][1])
    h = np.log(np.cosh(h @ w[2][0].T + w[2][1]))
    out = (h @ w[3][0].T + w[3][1])[:, 0]
    return sat.a_max / (1.0 + np.exp(-out))


# --------------------------------------------------------------------------- tanh, eq. (20)
@pytest.mark.parametrize("a", [0.1, 1.0, 3.0, 17.5])
def test_tanh_saturation_is_tanh_of_B_over_a(a: float) -> None:
    B, y = _inputs(5000, seed=0)
    B = torch.cat((B, torch.tensor([0.0, -0.0, 1e-300, -1e-300, 1e6, -1e6]).double()))
    sat = TanhSaturation(a)
    sigma = sat(B)
    np.testing.assert_allclose(sigma.numpy(), np.tanh(B.numpy() / a), rtol=1e-15, atol=0)
    torch.testing.assert_close(sat(B[:5000], y), sigma[:5000], atol=0, rtol=0)  # y is ignored
    assert sigma.dtype == torch.float64
    assert bool((sigma.abs() <= 1).all())
    nz = B != 0
    assert bool((torch.sign(sigma[nz]) == torch.sign(B[nz])).all())  # xσ(x) > 0
    assert bool((sigma[~nz] == 0).all())
    assert sat(B.float()).dtype == torch.float32
    assert sat(B.view(2, -1).clone()).shape == (2, B.shape[0] // 2)


@pytest.mark.parametrize("a", [0.0, -1.0, math.inf, math.nan])
def test_tanh_saturation_rejects_bad_a(a: float) -> None:
    with pytest.raises(ValueError):
        TanhSaturation(a)


# --------------------------------------------------------------------------- σ_φ, eq. (21)
def test_neural_architecture_is_the_papers() -> None:
    sat = NeuralSaturation()
    assert sat.a_max == 10.0
    layers = list(sat.net)
    assert len(layers) == 7
    shapes = [(m.in_features, m.out_features) for m in layers if isinstance(m, nn.Linear)]
    assert shapes == [(5, 30), (30, 30), (30, 10), (10, 1)]
    assert all(isinstance(layers[i], nn.Linear) for i in (0, 2, 4, 6))
    assert all(m.bias is not None for m in layers if isinstance(m, nn.Linear))
    assert (
        sum(p.numel() for p in sat.parameters()) == 5 * 30 + 30 + 30 * 30 + 30 + 30 * 10 + 10 + 11
    )
    # the activations, numerically (float64)
    x = torch.linspace(-30.0, 30.0, 6001, dtype=torch.float64)
    xn = x.numpy()
    for i in (1, 3):
        np.testing.assert_allclose(
            layers[i](x).numpy(), xn / (1.0 + np.exp(-xn)), rtol=1e-14, atol=1e-300
        )
    np.testing.assert_allclose(layers[5](x).numpy(), np.log(np.cosh(xn)), rtol=1e-13, atol=1e-15)
    # a_φ is the composition above followed by a_max·ς
    B, y = _inputs(2000, seed=1)
    sat64 = NeuralSaturation(seed=5).double()
    np.testing.assert_allclose(
        sat64.a_phi(B, y).detach().numpy(), _numpy_a_phi(sat64, B.numpy(), y.numpy()), rtol=1e-12
    )
    sat32 = NeuralSaturation(seed=5)
    np.testing.assert_allclose(
        sat32.a_phi(B, y).detach().numpy(), _numpy_a_phi(sat32, B.numpy(), y.numpy()), rtol=1e-5
    )


def test_log_cosh_is_overflow_free() -> None:
    x = torch.tensor([-1e4, -800.0, -50.0, -1e-8, 0.0, 1e-8, 50.0, 800.0, 1e4]).double()
    x.requires_grad_()
    out = log_cosh(x)
    ref = (
        np.abs(x.detach().numpy())
        - math.log(2.0)
        + np.log1p(np.exp(-2 * np.abs(x.detach().numpy())))
    )
    np.testing.assert_allclose(out.detach().numpy(), ref, rtol=1e-15, atol=1e-16)
    big = out.detach()[[0, -1]].tolist()
    assert big == [1e4 - math.log(2.0)] * 2
    (grad,) = torch.autograd.grad(out.sum(), x)
    np.testing.assert_allclose(grad.numpy(), np.tanh(x.detach().numpy()), rtol=1e-12, atol=1e-15)
    assert bool(torch.isfinite(log_cosh(x.detach().float())).all())  # float32 too
    xs = torch.linspace(-15, 15, 3001, dtype=torch.float64)
    np.testing.assert_allclose(
        log_cosh(xs).numpy(), np.log(np.cosh(xs.numpy())), rtol=1e-13, atol=1e-15
    )


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("a_max", [0.5, 10.0, 40.0])
def test_a_phi_in_open_interval_and_sign_property(seed: int, a_max: float) -> None:
    sat = NeuralSaturation(a_max=a_max, seed=seed)
    B, y = _inputs(10_000, seed=seed + 100, b_scale=50.0)
    a = sat.a_phi(B, y)
    assert a.dtype == torch.float64 and a.shape == B.shape
    assert bool((a > 0).all()) and bool((a < a_max).all())
    sigma = sat(B, y)
    assert sigma.shape == B.shape and bool(torch.isfinite(sigma).all())
    assert bool((sigma.abs() <= 1).all())
    assert bool((B * sigma > 0).all())  # B ≠ 0 almost surely
    assert bool((sat(torch.zeros_like(B), y) == 0).all())
    # tiny and huge barrier values keep the sign
    for scale in (1e-12, 1e-6, 1e3, 1e8):
        Bs = torch.sign(B) * scale
        assert bool((torch.sign(sat(Bs, y)) == torch.sign(Bs)).all())


@pytest.mark.parametrize("seed", SEEDS)
def test_sign_property_survives_extreme_weights(seed: int) -> None:
    """Whatever the weights (here scaled ×100, saturating the output logistic), a_φ > 0 and
    σ_φ(B, y)·B > 0 for B ≠ 0, σ_φ(0, y) = 0: Theorem 2 holds for any φ."""
    sat = NeuralSaturation(a_max=5.0, seed=seed)
    with torch.no_grad():
        for p in sat.parameters():
            p.mul_(100.0)
    B, y = _inputs(10_000, seed=seed + 200, b_scale=30.0)
    B = B.where(B.abs() > 1e-9, torch.ones_like(B))
    a = sat.a_phi(B, y)
    assert bool((a > 0).all()) and bool((a <= 5.0).all())
    assert bool(torch.isfinite(sat(B, y)).all())
    assert bool((B * sat(B, y) > 0).all())
    assert bool((sat(torch.zeros_like(B), y) == 0).all())


@pytest.mark.parametrize("seed", SEEDS)
def test_bound_eq22(seed: int) -> None:
    """σ_φ(x, y)·x > tanh(x/a_max)·x > 0 for x ≠ 0 (where tanh is not rounded to ±1)."""
    a_max = 4.0
    sat = NeuralSaturation(a_max=a_max, seed=seed).double()
    B, y = _inputs(10_000, seed=seed + 300, b_scale=3.0)
    B = B.where(B.abs() > 1e-9, torch.full_like(B, 0.5))
    lhs = sat(B, y) * B
    rhs = torch.tanh(B / a_max) * B
    ok = (B / sat.a_phi(B, y)).abs() < 15  # tanh(x/a_φ) not rounded to ±1
    assert int(ok.sum()) > 9_500
    assert bool((lhs[ok] > rhs[ok]).all())
    assert bool((rhs > 0).all())
    assert bool((lhs >= rhs).all())


def test_seed_determinism() -> None:
    def flat(m: nn.Module) -> Tensor:
        return torch.cat([p.detach().flatten() for p in m.parameters()])

    torch.manual_seed(0)
    a = NeuralSaturation(seed=3)
    torch.manual_seed(1)  # the global RNG must not matter
    b = NeuralSaturation(seed=3)
    c = NeuralSaturation(seed=4)
    assert torch.equal(flat(a), flat(b))
    assert not torch.allclose(flat(a), flat(c))
    B, y = _inputs(100, seed=0)
    torch.testing.assert_close(a(B, y), b(B, y), atol=0, rtol=0)
    # default nn.Linear scheme: |w|, |b| ≤ 1/√fan_in
    for m in a.net:
        if isinstance(m, nn.Linear):
            bound = 1.0 / math.sqrt(m.in_features)
            w, b_ = m.weight.detach(), m.bias.detach()
            assert float(w.abs().max()) <= bound and float(b_.abs().max()) <= bound
    # re-seeding an existing module reproduces the weights
    c.reset_parameters(3)
    assert torch.equal(flat(a), flat(c))


def test_neural_needs_y_and_validates_arguments() -> None:
    sat = NeuralSaturation(seed=0)
    with pytest.raises(ValueError):
        sat(torch.zeros(3).double())
    for bad in (0.0, -2.0, math.inf):
        with pytest.raises(ValueError):
            NeuralSaturation(a_max=bad)
    with pytest.raises(ValueError):
        NeuralSaturation(hidden=(30, 30), activations=("swish",))
    with pytest.raises(ValueError):
        NeuralSaturation(activations=("swish", "relu", "logcosh"))


def test_neural_batched_over_leading_dims() -> None:
    sat = NeuralSaturation(seed=0).double()
    B, y = _inputs(60, seed=1)
    out = sat(B.view(3, 4, 5), y.view(3, 4, 5, 4))
    assert out.shape == (3, 4, 5)
    torch.testing.assert_close(out.reshape(60), sat(B, y), atol=1e-15, rtol=0)


@pytest.mark.parametrize("seed", [0, 1])
def test_gradcheck_sigma_phi_wrt_B_y_and_weights(seed: int) -> None:
    sat = NeuralSaturation(a_max=6.0, seed=seed).double()
    B, y = _inputs(6, seed=seed + 400, b_scale=5.0)
    names = [n for n, _ in sat.named_parameters()]
    params = tuple(p.detach().clone().requires_grad_() for p in sat.parameters())

    def f(B: Tensor, y: Tensor, *ps: Tensor) -> Tensor:
        return functional_call(sat, dict(zip(names, ps, strict=True)), (B, y))

    inputs = (B.requires_grad_(), y.requires_grad_(), *params)
    assert torch.autograd.gradcheck(f, inputs, eps=1e-6, atol=1e-7, rtol=1e-5)
    # and the gradient w.r.t. the weights is non-zero
    out = f(*inputs).sum()
    grads = torch.autograd.grad(out, params)
    assert all(bool(torch.isfinite(g).all()) for g in grads)
    assert sum(float(g.abs().sum()) for g in grads) > 0


def test_gradients_finite_at_B_zero_and_extremes() -> None:
    sat = NeuralSaturation(a_max=3.0, seed=0)
    B = torch.tensor([0.0, -0.0, 1e-300, -1e6, 1e6, 1e-12]).double().requires_grad_()
    y = _inputs(6, seed=3)[1].requires_grad_()
    out = sat(B, y)
    grads = torch.autograd.grad(out.sum(), (B, y, *sat.parameters()))
    assert all(bool(torch.isfinite(g).all()) for g in grads)
    assert float(grads[0][0]) > 1 / 3.0  # dσ/dB = 1/a_φ > 1/a_max at B = 0
    tanh = TanhSaturation(2.0)
    (gt,) = torch.autograd.grad(tanh(B).sum(), B)
    assert bool(torch.isfinite(gt).all()) and float(gt[0]) == 0.5
