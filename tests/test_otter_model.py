"""Otter model: parameters, state layout, batching, gradients and initial conditions.

The steady-state and hydrostatic checks solve the force balance by hand (below, in plain Python
from the pinned reference terms in ``otter_parameters.json``), independently of the package.
"""

from __future__ import annotations

import builtins
import dataclasses
import io
import math
import pathlib
from typing import Any

import pytest
import torch
from torchdiffeq import odeint

from safeguard_nn.vehicles.otter.equilibrium import hydrostatic_equilibrium, steady_state
from safeguard_nn.vehicles.otter.model import Otter, OtterODE, OtterState
from safeguard_nn.vehicles.otter.parameters import OtterParameters
from safeguard_nn.vehicles.quaternion import quat_from_euler
from tests.conftest import otter_reference_parameters

F64 = torch.float64
SURGE_FORCES = [100.0 + 25.0 * k for k in range(9)]  # 100 … 300 N


def _ref() -> dict[str, Any]:
    return otter_reference_parameters()


# --------------------------------------------------------------------------- hand derivations
def _secant(f: Any, a: float, b: float) -> float:
    fa, fb = f(a), f(b)
    for _ in range(100):
        if fb == fa:
            break
        c = b - fb * (b - a) / (fb - fa)
        a, fa, b, fb = b, fb, c, f(c)
        if abs(b - a) < 1e-15:
            break
    return b


def _hand_steady_state(X: float, ref: dict[str, Any]) -> tuple[float, float, float, float]:
    """(u, w, down, pitch) of straight motion at surge force X, solved from the model's terms.

    With v = p = q = r = φ = 0 the PVS terms reduce to (W = m_p g, f = W(−sin θ, 0, cos θ)):
      surge:  X − D11 u − W sin θ = 0
      heave:  −D33 w − G33 d − G35 θ + W cos θ = 0
      pitch:  (MA33 − MA11) u w − G53 d − G55 θ + (r_pz f_x − r_px f_z) = 0   (Munk + payload)
      level:  ḋ = −u sin θ + w cos θ = 0  ⇒  w = u tan θ.
    """
    D, G, MA = ref["D_linear_damping"], ref["G_restoring_on_eta_euler"], ref["M_added_MA"]
    W = ref["m_payload"] * ref["g"]
    rpx, _, rpz = ref["r_payload"]

    def parts(theta: float) -> tuple[float, float, float, float]:
        u = (X - W * math.sin(theta)) / D[0][0]
        w = u * math.tan(theta)
        d = (W * math.cos(theta) - D[2][2] * w - G[2][4] * theta) / G[2][2]
        fx, fz = -W * math.sin(theta), W * math.cos(theta)
        res = (MA[2][2] - MA[0][0]) * u * w - G[4][2] * d - G[4][4] * theta + rpz * fx - rpx * fz
        return u, w, d, res

    theta = _secant(lambda th: parts(th)[3], -0.01, -0.05)
    u, w, d, _ = parts(theta)
    return u, w, d, theta


def _hand_rest(ref: dict[str, Any]) -> tuple[float, float]:
    """(down, pitch) with zero velocity: heave and pitch balance of G η and the payload weight."""
    G = ref["G_restoring_on_eta_euler"]
    W = ref["m_payload"] * ref["g"]
    rpx, _, rpz = ref["r_payload"]

    def down(theta: float) -> float:
        return (W * math.cos(theta) - G[2][4] * theta) / G[2][2]

    def pitch_res(theta: float) -> float:
        moment = -rpz * W * math.sin(theta) - rpx * W * math.cos(theta)
        return -G[4][2] * down(theta) - G[4][4] * theta + moment

    theta = _secant(pitch_res, 0.0, -0.05)
    return down(theta), theta


# --------------------------------------------------------------------------- parameters
@pytest.mark.parametrize(
    "name", ["m_hull", "length", "beam", "pontoon_beam", "pontoon_y", "u_max", "rho", "g"]
)
@pytest.mark.parametrize("value", [0.0, -1.0])
def test_parameters_reject_non_positive(name: str, value: float) -> None:
    with pytest.raises(ValueError, match=name):
        OtterParameters(**{name: value})


def test_parameters_reject_negative_payload_and_bad_vectors() -> None:
    with pytest.raises(ValueError, match="m_payload"):
        OtterParameters(m_payload=-1.0)
    with pytest.raises(ValueError, match="r_payload"):
        OtterParameters.from_dict({"r_payload": [0.0, 1.0]})
    with pytest.raises(ValueError, match="crossflow_strips"):
        OtterParameters(crossflow_strips=1)


def test_parameters_from_dict_replace_and_round_trip() -> None:
    p = OtterParameters.from_dict({"m_payload": 40, "r_payload": [0.1, 0.0, -0.3]})
    assert p.m_payload == 40.0 and p.r_payload == (0.1, 0.0, -0.3)
    assert OtterParameters.from_dict(p.to_dict()) == p
    assert dataclasses.replace(p, m_payload=25.0).m_payload == 25.0
    with pytest.raises(ValueError, match="m_paylod"):
        OtterParameters.from_dict({"m_paylod": 1.0})
    with pytest.raises(ValueError, match="m_hull"):
        dataclasses.replace(p, m_hull=0.0)


def test_parameter_overrides_change_derived_terms() -> None:
    """M11 = m + m_p + 0.1 m and D11 = bollard pull · g / u_max (hand formulas)."""
    p = OtterParameters(m_payload=40.0, bollard_pull_fwd=30.0)
    model = Otter(p)
    assert float(model.M[0, 0]) == pytest.approx(55.0 + 40.0 + 0.1 * 55.0, rel=1e-14)
    assert float(model.D[0, 0]) == pytest.approx(30.0 * 9.81 / (6 * 0.5144), rel=1e-14)


def test_model_never_reads_files_at_run_time(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError(f"file access at run time: {args!r}")

    monkeypatch.setattr(builtins, "open", refuse)
    monkeypatch.setattr(io, "open", refuse)
    monkeypatch.setattr(pathlib.Path, "open", refuse)
    model = Otter()
    x = steady_state(model, torch.tensor([150.0], dtype=F64))
    assert torch.isfinite(model.rates(x, torch.zeros(1, 6, dtype=F64))).all()


# --------------------------------------------------------------------------- state layout
def test_state_layout_slices_are_consistent() -> None:
    S = OtterState
    assert (S.POS.start, S.POS.stop) == (0, 3) and (S.NE.start, S.NE.stop) == (0, 2)
    assert S.DOWN == 2 and (S.QUAT.start, S.QUAT.stop) == (3, 7)
    assert (S.NU.start, S.NU.stop, S.SIZE) == (7, 13, 13)
    assert (S.LINEAR.start, S.ANGULAR.start) == (S.U, S.P)
    assert list(range(S.NU.start, S.NU.stop)) == [S.U, S.V, S.W, S.P, S.Q, S.R]
    gen = torch.Generator().manual_seed(7)
    pos = torch.randn(4, 3, generator=gen, dtype=F64)
    quat = torch.randn(4, 4, generator=gen, dtype=F64)
    nu = torch.randn(4, 6, generator=gen, dtype=F64)
    x = S.pack(pos, quat, nu)
    assert x.shape == (4, 13)
    for a, b in zip(S.unpack(x), (pos, quat, nu), strict=True):
        assert torch.equal(a, b)
    eta = torch.tensor([[1.0, 2.0, 0.03, 0.1, -0.05, 2.5]], dtype=F64)
    assert torch.allclose(S.to_euler(S.from_euler(eta, nu[:1])), eta, atol=1e-14)


# --------------------------------------------------------------------------- batching, dtypes
def _random_states(n: int, seed: int = 0) -> torch.Tensor:
    gen = torch.Generator().manual_seed(seed)
    eta = torch.randn(n, 6, generator=gen, dtype=F64) * torch.tensor(
        [10.0, 10.0, 0.02, 0.1, 0.1, 2.0], dtype=F64
    )
    nu = torch.randn(n, 6, generator=gen, dtype=F64) * torch.tensor(
        [1.5, 0.4, 0.1, 0.2, 0.2, 0.3], dtype=F64
    )
    nu[:, 0] += 2.0
    return OtterState.from_euler(eta, nu)


def test_rates_batched_over_any_leading_dims() -> None:
    model = Otter()
    x = _random_states(6).reshape(2, 3, 13)
    tau = torch.tensor([150.0, 0, 0, 0, 0, 12.0], dtype=F64)  # broadcast over the batch
    current = torch.tensor([[0.3, -0.2], [0.0, 0.0], [-0.5, 0.1]], dtype=F64)  # (3, 2)
    out = model.rates(x, tau, current)
    assert out.shape == (2, 3, 13)
    for i in range(2):
        for j in range(3):
            single = model.rates(x[i, j], tau, current[j])
            assert torch.allclose(out[i, j], single, rtol=0, atol=1e-13)


def test_float32_model_agrees_with_float64() -> None:
    x = _random_states(5)
    tau = torch.tensor([200.0, 0, 0, 0, 0, -20.0], dtype=F64).expand(5, 6)
    ref = Otter(dtype=F64).rates(x, tau)
    out = Otter(dtype=torch.float32).rates(x.float(), tau.float())
    assert out.dtype == torch.float32
    assert torch.allclose(out.double(), ref, rtol=1e-4, atol=1e-4)


def test_gradcheck_rates_wrt_state_and_input() -> None:
    model = Otter(dtype=F64)
    x = _random_states(3, seed=1).requires_grad_(True)
    tau = torch.tensor(
        [[120.0, 0, 0, 0, 0, 15.0], [250.0, 0, 0, 0, 0, -30.0], [80.0, 1.0, 0, 0, 0, 0.0]],
        dtype=F64,
        requires_grad=True,
    )
    current = torch.tensor([[0.4, -0.3], [0.0, 0.0], [-0.2, 0.6]], dtype=F64)
    assert torch.autograd.gradcheck(lambda a, b: model.rates(a, b, current), (x, tau))
    assert torch.autograd.gradcheck(lambda a, b: model.rates(a, b), (x, tau))


# --------------------------------------------------------------------------- outputs
def test_course_and_speed_over_ground_by_hand() -> None:
    psi, u, v = math.radians(30.0), 2.0, 0.5
    eta = torch.tensor([0.0, 0.0, 0.0, 0.0, 0.0, psi], dtype=F64)
    nu = torch.tensor([u, v, 0.0, 0.0, 0.0, 0.1], dtype=F64)
    x = OtterState.from_euler(eta, nu)
    assert float(Otter.course(x)) == pytest.approx(psi + math.atan2(v, u), abs=1e-14)
    assert float(Otter.speed_over_ground(x)) == pytest.approx(math.hypot(u, v), abs=1e-14)
    assert float(Otter.heading(x)) == pytest.approx(psi, abs=1e-14)


def test_heading_vector_is_cos_sin_of_the_yaw_also_off_the_unit_sphere() -> None:
    # roll and pitch do not change the heading: for zyx Euler angles R e₁ = (cψcθ, sψcθ, −sθ),
    # so the normalised (north, east) part is (cψ, sψ) for any φ and |θ| < π/2; a scaled
    # quaternion is the same rotation
    g = torch.Generator().manual_seed(4)
    psi = (torch.rand(50, generator=g, dtype=F64) * 2 - 1) * math.pi
    small = (torch.rand(50, 2, generator=g, dtype=F64) - 0.5) * 0.2
    eta = torch.cat((torch.zeros(50, 3, dtype=F64), small, psi[:, None]), -1)
    x = OtterState.from_euler(eta, torch.zeros(50, 6, dtype=F64))
    scale = 0.5 + torch.rand(50, 1, generator=g, dtype=F64)
    x = torch.cat((x[:, :3], x[:, 3:7] * scale, x[:, 7:]), -1)
    h = Otter.heading_vector(x)
    # R(q) e₁ for zyx Euler angles: (cψ cθ, sψ cθ); normalised: (cψ, sψ)
    torch.testing.assert_close(h, torch.stack((psi.cos(), psi.sin()), -1), atol=1e-14, rtol=0)


def test_course_and_speed_gradients_finite_at_rest() -> None:
    eta = torch.tensor([0.0, 0.0, 0.03, 0.0, -0.02, 1.0], dtype=F64)
    x = OtterState.from_euler(eta, torch.zeros(6, dtype=F64)).requires_grad_(True)
    chi = Otter.course(x)
    assert float(chi.detach()) == pytest.approx(1.0, abs=1e-14)  # falls back to the heading
    (g_chi,) = torch.autograd.grad(chi, x)
    (g_u,) = torch.autograd.grad(Otter.speed_over_ground(x), x)
    assert torch.isfinite(g_chi).all() and torch.isfinite(g_u).all()


def test_open_loop_ode_with_torchdiffeq_on_a_batch() -> None:
    model = Otter()
    x0 = steady_state(model, torch.tensor([100.0, 200.0], dtype=F64))
    tau = torch.tensor([[100.0, 0, 0, 0, 0, 10.0], [200.0, 0, 0, 0, 0, -10.0]], dtype=F64)
    ode = OtterODE(model, lambda t, x: tau, current_ned=torch.tensor([0.2, 0.1], dtype=F64))
    t = torch.linspace(0.0, 5.0, 11, dtype=F64)
    xs = odeint(ode, x0, t, method="rk4", options={"step_size": 0.05})
    assert xs.shape == (11, 2, 13) and torch.isfinite(xs).all()
    assert torch.equal(ode(t[0], x0), model.rates(x0, tau, ode.current_ned))
    assert xs[-1, 0, OtterState.R] > 0 > xs[-1, 1, OtterState.R]  # turns with the sign of N


# --------------------------------------------------------------------------- initial conditions
def test_hydrostatic_equilibrium_matches_hand_balance() -> None:
    down, roll, pitch = hydrostatic_equilibrium(Otter())
    d_hand, theta_hand = _hand_rest(_ref())
    assert roll == 0.0
    assert down == pytest.approx(d_hand, abs=1e-12)
    assert pitch == pytest.approx(theta_hand, abs=1e-12)
    assert 0.0 < down < 0.1 and -0.05 < pitch < 0.0  # sinks ≈ 3.8 cm, trims ≈ −1.5° (bow down)


def test_steady_speed_matches_hand_derived_surge_equation() -> None:
    ref = _ref()
    model = Otter()
    forces = torch.tensor(SURGE_FORCES, dtype=F64)
    x = steady_state(model, forces, heading=0.4, position_ne=torch.tensor([1.0, -3.0]))
    assert x.shape == (9, 13)
    eta = OtterState.to_euler(x)
    for k, X in enumerate(SURGE_FORCES):
        u, w, d, theta = _hand_steady_state(X, ref)
        assert float(x[k, OtterState.U]) == pytest.approx(u, abs=1e-3), f"X = {X} N"
        # (the solutions agree far tighter than the required 1e-3 m/s)
        assert float(x[k, OtterState.U]) == pytest.approx(u, abs=1e-9)
        assert float(x[k, OtterState.W]) == pytest.approx(w, abs=1e-9)
        assert float(x[k, OtterState.DOWN]) == pytest.approx(d, abs=1e-9)
        assert float(eta[k, 4]) == pytest.approx(theta, abs=1e-9)
        # surge equation by hand: X = D11 u + m_p g sin θ
        D11, W = ref["D_linear_damping"][0][0], ref["m_payload"] * ref["g"]
        assert abs(X - (D11 * u + W * math.sin(theta))) < 1e-9
    assert torch.allclose(eta[:, 5], torch.full((9,), 0.4, dtype=F64), atol=1e-14)
    assert torch.equal(x[:, OtterState.NE], torch.tensor([1.0, -3.0], dtype=F64).expand(9, 2))
    assert torch.all(x[:, [OtterState.V, OtterState.P, OtterState.Q, OtterState.R]] == 0)


def test_steady_state_is_an_equilibrium() -> None:
    model = Otter()
    forces = torch.tensor(SURGE_FORCES, dtype=F64)
    x = steady_state(model, forces, heading=torch.linspace(-3.0, 3.0, 9, dtype=F64))
    tau = torch.zeros(9, 6, dtype=F64)
    tau[:, 0] = forces
    rates = model.rates(x, tau)
    assert rates[:, OtterState.NU].abs().max() < 1e-10
    assert rates[:, OtterState.DOWN].abs().max() < 1e-10  # moves horizontally
    assert rates[:, OtterState.QUAT].abs().max() < 1e-12


def test_steady_speed_matches_long_open_loop_simulation() -> None:
    """From rest (hydrostatic equilibrium) each surge force converges to its steady state."""
    model = Otter()
    down, roll, pitch = hydrostatic_equilibrium(model)
    forces = torch.tensor(SURGE_FORCES, dtype=F64)
    n = len(SURGE_FORCES)
    q = quat_from_euler(torch.tensor(roll), torch.tensor(pitch), torch.tensor(0.0)).to(F64)
    x0 = OtterState.pack(
        torch.tensor([0.0, 0.0, down], dtype=F64).expand(n, 3),
        q.expand(n, 4),
        torch.zeros(n, 6, dtype=F64),
    )
    tau = torch.zeros(n, 6, dtype=F64)
    tau[:, 0] = forces
    t = torch.tensor([0.0, 40.0], dtype=F64)
    xs = odeint(OtterODE(model, lambda t, x: tau), x0, t, method="rk4", options={"step_size": 0.05})
    final = xs[-1]
    target = steady_state(model, forces)
    assert (final[:, OtterState.U] - target[:, OtterState.U]).abs().max() < 1e-3
    assert (final[:, OtterState.DOWN] - target[:, OtterState.DOWN]).abs().max() < 1e-6
    assert (OtterState.to_euler(final)[:, 4] - OtterState.to_euler(target)[:, 4]).abs().max() < 1e-6
