"""The Otter closed loop (Otter + LOS + safeguard + σ + autopilot) on the paper's scenarios."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import torch

from safeguard_nn.assembly.build import build_guidance, build_scenarios, build_setup
from safeguard_nn.geometry.obstacles import min_clearance
from safeguard_nn.saturation.checkpoint import load_saturation
from safeguard_nn.saturation.laws import NeuralSaturation, TanhSaturation
from safeguard_nn.scenarios.sets import PAPER_OBSTACLE, PAPER_STARTS_EAST_M, PAPER_SURGE_FORCES_N
from safeguard_nn.sim.solve import run_setup, simulate
from safeguard_nn.vehicles.otter.autopilot import CourseAutopilot
from safeguard_nn.vehicles.otter.equilibrium import steady_state
from safeguard_nn.vehicles.otter.model import Otter
from safeguard_nn.vehicles.otter_closed_loop import OtterClosedLoop, OtterLoopState
from tests.hydra_config import compose_config

F64 = torch.float64
CHECKPOINT = Path(__file__).resolve().parents[1] / "pretrained" / "paper_otter.ckpt"
#: a of TanhSaturation used to show that no paper scenario enters the obstacle
SAFE_A = 6.0


def test_paper_training_set_is_figure_3() -> None:
    sc = build_scenarios(compose_config("train"))
    assert len(sc) == 81
    east = torch.tensor(PAPER_STARTS_EAST_M, dtype=F64)
    assert torch.equal(east, torch.arange(-8.0, 8.1, 2.0, dtype=F64))
    assert torch.equal(sc.start[:9, 1], east)
    assert torch.all(sc.start[:, 0] == 1.0)
    assert torch.equal(
        sc.surge_force.reshape(9, 9)[:, 0], torch.tensor(PAPER_SURGE_FORCES_N, dtype=F64)
    )
    assert torch.equal(
        sc.surge_force.reshape(9, 9)[:, 0], 100.0 + 25.0 * torch.arange(9.0, dtype=F64)
    )
    assert torch.all(sc.obstacles == torch.tensor(PAPER_OBSTACLE, dtype=F64))
    # straight paths going North from each start
    p, dp = sc.path.evaluate(torch.full((81,), 10.0, dtype=F64))
    assert torch.allclose(p, sc.start + torch.tensor([10.0, 0.0], dtype=F64))
    assert torch.allclose(dp, torch.tensor([1.0, 0.0], dtype=F64).expand(81, 2))
    # speeds are the Otter's steady speeds of the forces: monotone, 1.38 ... 4.05 m/s
    v = sc.speed.reshape(9, 9)[:, 0]
    assert torch.all(v[1:] > v[:-1])
    assert float(v[0]) == pytest.approx(1.382, abs=2e-3)
    assert float(v[-1]) == pytest.approx(4.052, abs=2e-3)


@pytest.mark.parametrize("heading_error_deg", [0.0, 90.0])
def test_converges_to_path_without_obstacle(heading_error_deg: float) -> None:
    cfg = compose_config("train", [])
    sc = build_scenarios(cfg)
    otter = Otter()
    loop = OtterClosedLoop(
        otter,
        CourseAutopilot(otter),
        sc.path,
        sc.surge_force,
        TanhSaturation(SAFE_A),
        obstacles=None,
        guidance=build_guidance(cfg),
    )
    heading = torch.full((81,), math.radians(heading_error_deg), dtype=F64)
    x0 = loop.initial_state(steady_state(otter, sc.surge_force, heading, sc.start), sc.theta0)
    horizon = float(cfg.sim.horizon_s)
    t = torch.linspace(0.0, horizon, 151, dtype=F64)
    with torch.no_grad():
        traj = simulate(loop, x0, t, method="rk4", options={"step_size": 0.1})
    eps2 = traj.eps[..., 1].abs()
    # |ε2| < 5 cm before T for every one of the 81 start/force pairs
    assert float(eps2[-1].max()) < 0.05, eps2[-1].reshape(9, 9)
    # and it is a convergence, not a crossing: the last 10 s stay within 5 cm
    assert float(eps2[t > horizon - 10.0].max()) < 0.05
    # θ̇ → v_s = v (|p_r'| = 1): the path parameter moves with the speed over ground
    rate = traj.diagnostics["theta_dot"][-1]
    assert torch.allclose(rate, traj.speed[-1], atol=1e-2)


def test_tanh_guidance_keeps_every_paper_scenario_outside() -> None:
    cfg = compose_config("train", ["saturation=tanh", f"saturation.a={SAFE_A}", "sim.step_s=0.1"])
    setup = build_setup(cfg)
    with torch.no_grad():
        traj = run_setup(setup)
    clear = min_clearance(traj.p, setup.scenarios.obstacles).reshape(9, 9)
    per_force = clear.min(dim=1).values
    assert torch.all(per_force > 0.1), per_force
    assert torch.isfinite(traj.x).all()
    # every scenario evades (the obstacle lies on or near every path) and returns
    assert bool((~traj.nominal).any(dim=0).all())


#: The paper scenarios of tests/test_fused_rk4.py and tests/test_accuracy.py: two exactly head-on
#: starts and two off-centre ones; the same batch shares their compiled fused-engine package.
FD_SCENARIOS = (2, 40, 67, 78)


@pytest.mark.parametrize(
    "scenarios",
    [
        pytest.param(FD_SCENARIOS, id="4"),
        pytest.param(tuple(range(81)), id="81", marks=pytest.mark.slow),
    ],
)
def test_gradient_agrees_with_finite_differences(scenarios: tuple[int, ...]) -> None:
    """The default engine's gradient of a smooth closed-loop loss against central differences
    (4 paper scenarios by default; the slow tier runs all 81 and scores every tenth).

    The network is the shipped ``paper_otter.ckpt``: on the 4 scenarios the closed loop is the
    graph of tests/test_fused_rk4.py's engine comparison, so the suite compiles it once."""
    cfg = compose_config(
        "train",
        [
            "sim.horizon_s=4.0",
            "sim.samples=21",
            "sim.step_s=0.1",
        ],
    )
    setup = build_setup(
        cfg,
        scenarios=build_scenarios(cfg).subset(scenarios),
        saturation=load_saturation(CHECKPOINT),
    )
    assert setup.fused is not None  # the default engine's discrete adjoint is what is checked
    sat = setup.saturation
    assert isinstance(sat, NeuralSaturation)
    sel = torch.arange(len(scenarios)) if len(scenarios) < 10 else torch.arange(0, 81, 10)

    def loss() -> torch.Tensor:
        traj = run_setup(setup)
        # a smooth closed-loop loss of the whole trajectory (course, position, yaw moment)
        p = traj.p[:, sel]
        return (p[..., 1] ** 2).sum() + (traj.inputs[:, sel, 1] ** 2).sum() * 1e-3

    w = sat.net[0].weight
    b = sat.net[-1].bias
    value = loss()
    gw, gb = torch.autograd.grad(value, (w, b))
    assert torch.isfinite(gw).all() and torch.isfinite(gb).all()
    assert float(gw.abs().max()) > 0
    for param, grad, index in ((w, gw, (3, 0)), (w, gw, (7, 4)), (b, gb, (0,))):
        h = 1e-6
        with torch.no_grad():
            param[index] += h
            up = loss()
            param[index] -= 2 * h
            down = loss()
            param[index] += h
        fd = (up - down) / (2 * h)
        assert float(grad[index]) == pytest.approx(float(fd), rel=1e-4), (index, grad[index], fd)


def test_closed_loop_state_layout() -> None:
    assert OtterLoopState.SIZE == 15
    assert OtterLoopState.THETA == 13 and OtterLoopState.INTEGRAL == 14
