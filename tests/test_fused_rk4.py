"""The fused integrator (``sim.engine=fused``) against independent references.

* a linear ODE dx/dt = A x: the solution against expm(A t) x₀ and the gradient w.r.t. A
  against autograd through ``torch.linalg.matrix_exp`` (exact answers), and both against
  torchdiffeq's rk4 through autograd (the same scheme: agreement to rounding error);
* the Otter closed loop with the shipped network on four paper scenarios: the solution and the
  training-loss gradient against torchdiffeq rk4 (eager, autograd);
* the unicycle: data changed in place or replaced between solves is seen (no stale constants);
* the output-grid rule and the container guard of the tensor discovery.

The first run compiles with AOTInductor (≈ 20–30 s per function on two cores; cached on disk).
"""

from __future__ import annotations

from dataclasses import fields, replace
from functools import cache
from pathlib import Path

import pytest
import torch
from torch import Tensor, nn
from torchdiffeq import odeint

from safeguard_nn.assembly.build import build_scenarios, build_setup, uses_fused
from safeguard_nn.saturation.laws import TanhSaturation
from safeguard_nn.sim._fused.aoti import TensorSlots
from safeguard_nn.sim._fused.rk4 import FusedRK4, step_indices
from safeguard_nn.sim.solve import run_setup
from safeguard_nn.vehicles.trajectory import Trajectory
from tests.engine_runs import otter_loss_and_gradient
from tests.hydra_config import compose_config

ROOT = Path(__file__).resolve().parents[1]
CHECKPOINT = ROOT / "pretrained" / "paper_otter.ckpt"
#: The scenarios of tests/test_accuracy.py (same compiled graph).
SCENARIOS = (2, 40, 67, 78)


class Linear(nn.Module):
    """dx/dt = A x for rows x (S, n)."""

    def __init__(self, a: Tensor) -> None:
        super().__init__()
        self.A = nn.Parameter(a)

    def forward(self, t: Tensor, x: Tensor) -> Tensor:
        return x @ self.A.T


def _linear() -> tuple[Linear, Tensor, Tensor]:
    a = torch.tensor([[-0.3, 1.2, 0.0], [-1.0, -0.2, 0.4], [0.1, 0.0, -0.5]], dtype=torch.float64)
    x0 = torch.tensor([[1.0, 0.0, -1.0], [0.5, 2.0, 0.3]], dtype=torch.float64)
    t = torch.linspace(0.0, 2.0, 21, dtype=torch.float64)
    return Linear(a), x0, t


def test_linear_ode_solution_and_gradient_exact() -> None:
    system, x0, t = _linear()
    w = torch.tensor([0.7, -1.1, 0.4], dtype=torch.float64)
    xs = FusedRK4(system, 0.01).solve(x0, t)
    a = system.A.detach()
    exact = torch.stack([x0 @ torch.linalg.matrix_exp(a * ti).T for ti in t])
    assert float((xs.detach() - exact).abs().max()) < 1e-9
    (xs[-1] @ w).sum().backward()
    grad = system.A.grad
    assert grad is not None
    a_ = a.clone().requires_grad_(True)
    (x0 @ torch.linalg.matrix_exp(a_ * t[-1]).T @ w).sum().backward()
    assert a_.grad is not None
    assert float((grad - a_.grad).abs().max()) < 1e-8


def test_linear_ode_matches_torchdiffeq_rk4_to_rounding() -> None:
    system, x0, t = _linear()
    x0 = x0.clone().requires_grad_(True)
    loss = (FusedRK4(system, 0.05).solve(x0, t) ** 2).sum()
    g_fused = torch.autograd.grad(loss, [x0, system.A])
    ref = odeint(system, x0, t, method="rk4", options={"step_size": 0.05})
    g_ref = torch.autograd.grad((ref**2).sum(), [x0, system.A])
    ref_loss = float((ref**2).sum().detach())
    assert abs(float(loss.detach()) - ref_loss) < 1e-11 * ref_loss
    for a, b in zip(g_fused, g_ref, strict=True):
        assert float((a - b).abs().max()) < 1e-11 * float(b.abs().max())


def test_gradient_of_a_transposed_solution_matches_torchdiffeq() -> None:
    # a loss on xs.transpose(1, 2) sends a cotangent with permuted strides into the adjoint
    # sweep; the compiled VJP must still read it in its own layout
    system, x0, t = _linear()
    w = torch.randn(21, 3, 2, generator=torch.Generator().manual_seed(3), dtype=torch.float64)
    x0 = x0.clone().requires_grad_(True)
    xs = FusedRK4(system, 0.05).solve(x0, t)
    g_fused = torch.autograd.grad((xs.transpose(1, 2) * w).sum(), [x0, system.A])
    ref = odeint(system, x0, t, method="rk4", options={"step_size": 0.05})
    g_ref = torch.autograd.grad((ref.transpose(1, 2) * w).sum(), [x0, system.A])
    for a, b in zip(g_fused, g_ref, strict=True):
        assert float((a - b).abs().max()) < 1e-11 * float(b.abs().max())


class Forced(Linear):
    """dx/dt = A x + b with b a plain tensor attribute (not a parameter)."""

    def __init__(self, a: Tensor, b: Tensor) -> None:
        super().__init__(a)
        self.b = b

    def forward(self, t: Tensor, x: Tensor) -> Tensor:
        return x @ self.A.T + self.b


def test_non_parameter_tensor_requiring_grad_gets_its_gradient() -> None:
    a, x0, t = _linear()
    b = torch.tensor([0.2, -0.1, 0.3], dtype=torch.float64, requires_grad=True)
    system = Forced(a.A.detach().clone(), b)
    loss = FusedRK4(system, 0.05).solve(x0, t)[-1].sum()  # runs torchdiffeq for this solve
    (g_b,) = torch.autograd.grad(loss, [b])
    ref = odeint(system, x0, t, method="rk4", options={"step_size": 0.05})[-1].sum()
    (g_ref,) = torch.autograd.grad(ref, [b])
    assert float((g_b - g_ref).abs().max()) < 1e-12 * float(g_ref.abs().max())
    assert float(g_ref.abs().max()) > 0.1


def test_step_indices() -> None:
    t = torch.linspace(0.0, 90.0, 901, dtype=torch.float64)
    assert step_indices(t, 0.1) == list(range(901))
    assert step_indices(t[::10], 0.1) == list(range(0, 901, 10))
    with pytest.raises(ValueError, match="step grid"):
        step_indices(torch.tensor([0.0, 0.15]), 0.1)
    with pytest.raises(ValueError, match="step grid"):
        step_indices(torch.tensor([0.0, 0.2, 0.2]), 0.1)


def test_uses_fused_applies_the_solvers_grid_rule() -> None:
    assert uses_fused(compose_config("train"))
    assert not uses_fused(compose_config("train", ["sim.samples=451", "sim.step_s=0.3"]))
    # a float32 linspace of [0, 90 s] is off the 0.1 s grid by up to 5e-6 s: torchdiffeq runs
    cfg = compose_config("train", ["sim.dtype=float32"])
    assert not uses_fused(cfg)
    assert build_setup(cfg, scenarios=build_scenarios(cfg).subset((0,))).fused is None


def test_tensor_slots_refuse_tensors_in_containers() -> None:
    m = nn.Module()
    m.table = [torch.zeros(2)]
    with pytest.raises(TypeError, match="container"):
        TensorSlots(m)


@cache
def _otter(engine: str, horizon: float) -> tuple[Tensor, Tensor, float, Trajectory, Trajectory]:
    overrides = [f"sim.horizon_s={horizon}", f"sim.samples={int(horizon * 10) + 1}"]
    setup, traj, grad, loss = otter_loss_and_gradient(engine, overrides, CHECKPOINT, SCENARIOS)
    with torch.no_grad():  # fused: every guidance field from the records, ε included
        plain = run_setup(setup)
    return traj.x.detach(), grad, loss, traj.detach(), plain


def _fields_agree(a: Trajectory, b: Trajectory, tol: float) -> None:
    """Every tensor field (and diagnostic) of a and b agrees within tol."""
    pairs = [(f.name, getattr(a, f.name), getattr(b, f.name)) for f in fields(a)]
    pairs += [(k, v, b.diagnostics[k]) for k, v in a.diagnostics.items()]
    assert set(a.diagnostics) == set(b.diagnostics)
    for name, u, v in pairs:
        if isinstance(u, Tensor):
            assert u.shape == v.shape, name
            assert float((u.double() - v.double()).abs().max()) < tol, name


def test_otter_fused_matches_torchdiffeq_rk4() -> None:
    x_f, g_f, loss_f, *_ = _otter("fused", 20.0)
    x_t, g_t, loss_t, *_ = _otter("torchdiffeq", 20.0)
    assert float((x_f - x_t).abs().max()) < 1e-9
    assert abs(loss_f - loss_t) < 1e-9 * abs(loss_t)
    assert float((g_f - g_t).norm() / g_t.norm()) < 1e-9


def test_otter_trajectory_from_the_solver_records_equals_the_recomputed_one() -> None:
    # fused: under the loss's graph (constant_guidance) the guidance fields come from the
    # compiled stage's records and ε is re-evaluated; without a graph every field comes from
    # the records. torchdiffeq: trajectory() evaluates the guidance law itself
    fused, eager = _otter("fused", 20.0), _otter("torchdiffeq", 20.0)
    for traj_f, traj_t in ((fused[3], eager[3]), (fused[4], eager[4])):
        _fields_agree(traj_f, traj_t, 1e-8)
        assert bool((~traj_f.nominal).any()) and bool(traj_f.nominal.any())  # both sides


def test_records_only_for_closed_loops_that_have_them() -> None:
    system, x0, t = _linear()
    with torch.no_grad():
        xs, rec = FusedRK4(system, 0.05).solve_with_record(x0, t)
    assert rec is None and xs.shape == (21, 2, 3)


def test_unicycle_sees_data_changed_in_place_and_replaced() -> None:
    base = ["vehicle=unicycle", "sim.horizon_s=30.0", "sim.samples=31"]
    cfg = compose_config("train", [*base, "saturation=tanh"])
    sc = build_scenarios(cfg).subset((0, 40, 80))
    fused = build_setup(cfg, scenarios=sc, saturation=TanhSaturation(6.0))
    eager_cfg = compose_config("train", [*base, "saturation=tanh", "sim.compile=false"])
    eager = build_setup(eager_cfg, scenarios=sc, saturation=TanhSaturation(6.0))
    assert fused.fused is not None and eager.fused is None

    def both() -> tuple[Tensor, Tensor]:
        with torch.no_grad():
            return run_setup(fused).p, run_setup(eager).p

    p0, r0 = both()
    assert float((p0 - r0).abs().max()) < 1e-9
    with torch.no_grad():  # the fused trajectory's guidance fields come from its records
        _, rec = fused.fused.solve_with_record(fused.x0, fused.t)
        assert rec is not None and rec.shape == (31, 3, 12)
        _fields_agree(run_setup(fused), run_setup(eager), 1e-9)
    for s in (fused, eager):  # in place: obstacles 3 m further north
        s.system.obstacles[..., 0] += 3.0  # type: ignore[index,operator]
    p1, r1 = both()
    assert float((p1 - r1).abs().max()) < 1e-9
    assert float((p1 - p0).abs().max()) > 0.1
    for s in (fused, eager):  # replaced: a new, larger radius
        obs = s.system.obstacles.clone()  # type: ignore[operator]
        obs[..., 2] += 2.0
        s.system.obstacles = obs
    p2, r2 = both()
    assert float((p2 - r2).abs().max()) < 1e-9
    assert float((p2 - p1).abs().max()) > 0.1
    for s in (fused, eager):  # a Python number baked into the graph: Δ 20 → 35 m re-traces
        s.system.params = replace(s.system.params, lookahead_m=35.0)  # type: ignore[arg-type]
    p3, r3 = both()
    assert float((p3 - r3).abs().max()) < 1e-9
    assert float((p3 - p2).abs().max()) > 0.1


def test_small_batches_compile_single_threaded_kernels_and_key_on_it() -> None:
    # the cache key carries the thread count the kernels are compiled for, not torch's
    import torch._inductor.config as inductor_config

    from safeguard_nn.sim._fused import aoti, torch_internals

    with inductor_config.patch({"cpp.threads": 1}):
        one = torch_internals.machine_tag().split("|")[2]
    with inductor_config.patch({"cpp.threads": 3}):
        three = torch_internals.machine_tag().split("|")[2]
    assert (one, three) == ("1", "3")
    system, x0, _ = _linear()
    fns = aoti.CompiledFunctions(system, x0)  # 2 rows < PARALLEL_MIN_ROWS
    assert fns._threads == {"cpp.threads": 1}


def test_stage_options_by_batch_size_and_closed_loop() -> None:
    """Small batches compile single-threaded; from PARALLEL_MIN_ROWS rows on a closed loop's
    own large-batch options apply (the unicycle's vectorises the strided loops)."""
    from safeguard_nn.geometry import paths
    from safeguard_nn.sim._fused.aoti import (
        PARALLEL_MIN_ROWS,
        STAGE_INDUCTOR_OPTIONS,
        stage_options,
    )
    from safeguard_nn.vehicles.unicycle import UnicycleClosedLoop

    plain = torch.nn.Linear(2, 2)
    uni = UnicycleClosedLoop(paths.line(torch.zeros(1, 2, dtype=torch.float64), 0.0), 1.0)
    small, large = PARALLEL_MIN_ROWS - 1, PARALLEL_MIN_ROWS
    for system in (plain, uni):
        assert stage_options(system, small) == {**STAGE_INDUCTOR_OPTIONS, "cpp.threads": 1}
    assert stage_options(plain, large) == dict(STAGE_INDUCTOR_OPTIONS)
    assert stage_options(uni, large) == {
        **STAGE_INDUCTOR_OPTIONS,
        "cpp.enable_tiling_heuristics": False,
    }


@pytest.mark.parametrize(
    "count", [pytest.param(12, id="small"), pytest.param(1024, id="large", marks=pytest.mark.slow)]
)
def test_unicycle_random_encounters_fused_equals_torchdiffeq(count: int) -> None:
    """The compiled where-chain selections (waypoint paths, two obstacle slots) against eager
    torchdiffeq rk4; ``large`` compiles the large-batch stage (tiling heuristic off, step 19)."""
    base = [
        "vehicle=unicycle",
        "scenario=random_encounters",
        f"scenario.count={count}",
        "sim.horizon_s=20.0",
        "sim.samples=21",
        "saturation=tanh",
    ]
    fused = build_setup(compose_config("train", base))
    eager = build_setup(compose_config("train", [*base, "sim.compile=false"]))
    assert fused.fused is not None and eager.fused is None
    obstacles = fused.system.obstacles
    assert isinstance(obstacles, Tensor) and obstacles.shape[-2] == 2
    assert fused.system.path.start.shape[-1] > 1  # type: ignore[union-attr]
    with torch.no_grad():
        p, r = run_setup(fused).p, run_setup(eager).p
    assert float((p - r).abs().max()) < 1e-9
    assert float((p[-1] - p[0]).norm(dim=-1).min()) > 1.0  # they moved
