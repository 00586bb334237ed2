"""The Otter with its propellers (``vehicle/actuators=propellers``): turns, steady states, engines.

References are the thrust limits and the shaft lag in closed form (docs/propellers.md): one
propeller gives T ∈ [−½ F_rev g, ½ F_fwd g] = [−66.708, 119.682] N at lever arm 0.395 m, its shaft
speed follows ṅ = (n_c − n)/T_n, and the generalised-force Otter gets N = u₆ at once.
"""

from __future__ import annotations

import json
import logging
import math
from functools import cache
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from hydra.errors import ConfigCompositionException
from torch import Tensor, nn
from torchdiffeq import odeint

from safeguard_nn.assembly.build import (
    build_actuators,
    build_scenarios,
    build_setup,
)
from safeguard_nn.errors import ConfigError
from safeguard_nn.evaluation.evaluator import evaluate
from safeguard_nn.geometry import paths
from safeguard_nn.saturation.checkpoint import load_saturation
from safeguard_nn.scenarios.encounter_set import Encounter, encounter_scenario_set
from safeguard_nn.scenarios.sets import ScenarioSet
from safeguard_nn.scoring.avoidability import avoidability
from safeguard_nn.sim.solve import run_setup
from safeguard_nn.training.trainer import train
from safeguard_nn.vehicles.otter.actuators import Actuators, GeneralizedForces
from safeguard_nn.vehicles.otter.autopilot import CourseAutopilot
from safeguard_nn.vehicles.otter.equilibrium import steady_speed, steady_state
from safeguard_nn.vehicles.otter.model import Otter, OtterState
from safeguard_nn.vehicles.otter_closed_loop import OtterLoopState
from tests.engine_runs import otter_loss_and_gradient
from tests.hydra_config import ROOT, SHRINK, compose_config

F64 = torch.float64
G = 9.81
T_MAX = 0.5 * 24.4 * G  # one propeller's forward thrust limit [N]
T_MIN = -0.5 * 13.6 * G  # one propeller's reverse thrust limit [N]
ARM = 0.395  # lever arm of each propeller [m]
N_MAX_YAW = ARM * (T_MAX - T_MIN)  # 73.624 N m
X_FULL = 2 * T_MAX  # 239.364 N: both propellers at full forward thrust
T_N = 0.1  # shaft-speed time constant [s]
PROPELLERS = "vehicle/actuators=propellers"


def _actuators(mode: str | None) -> Actuators:
    if mode is None:
        return GeneralizedForces()
    overrides = [PROPELLERS, f"vehicle.actuators.allocation={mode}"]
    return build_actuators(compose_config("train", overrides), Otter())


class _Turn(nn.Module):
    """Otter + actuator states under constant demands (X, N)."""

    def __init__(self, otter: Otter, act: Actuators, x: float, n: float) -> None:
        super().__init__()
        self.otter, self.act = otter, act
        self.x, self.n = torch.tensor(x, dtype=F64), torch.tensor(n, dtype=F64)

    def forward(self, t: Tensor, s: Tensor) -> Tensor:
        tau, a_dot = self.act.force(s[..., OtterState.SIZE :], self.x, self.n)
        return torch.cat((self.otter.rates(s[..., : OtterState.SIZE], tau), a_dot), dim=-1)


def _hard_turn(mode: str | None, surge: float, seconds: float = 3.0) -> tuple[Tensor, Tensor]:
    """Times and the delivered (X, N) (T, 2) of a hard starboard turn from full speed."""
    otter = Otter()
    act = _actuators(mode)
    x0 = steady_state(otter, act.delivered_surge_force(torch.tensor(surge, dtype=F64)))
    a0 = act.initial_state(torch.tensor(surge, dtype=F64))
    t = torch.linspace(0.0, seconds, int(seconds / 0.005) + 1, dtype=F64)
    sys = _Turn(otter, act, surge, N_MAX_YAW)
    with torch.no_grad():
        xs = odeint(sys, torch.cat((x0, a0)), t, method="rk4", options={"step_size": 0.005})
    tau = torch.stack([act.force(s[OtterState.SIZE :], sys.x, sys.n)[0] for s in xs])
    return t, tau[:, (0, 5)]


def test_full_speed_hard_turn_gets_less_yaw_moment_by_the_thrust_limits() -> None:
    """From full speed (both propellers at full thrust) a hard turn demands u₆ = 73.6 N m.

    Generalised forces: N = 73.6 N m at once. Propellers, ``surge_first``: the limits leave
    l·min(2T_max − X, X − 2T_min) = 0 N m at X = 2 T_max. ``yaw_first``: N reaches 73.6 N m only
    when the starboard shaft has reversed; the yaw impulse it misses is
    l ∫ (T₂(n₂(t)) − T_min) dt with n₂(t) = n_min + (n_max − n_min) e^{−t/T_n}, and the surge
    force drops to T_max + T_min = 53 N.
    """
    t, gen = _hard_turn(None, X_FULL)
    assert torch.allclose(gen[:, 1], torch.tensor(N_MAX_YAW, dtype=F64))

    _, surge_first = _hard_turn("surge_first", X_FULL)
    assert float(surge_first[:, 1].abs().max()) < 1e-9  # nothing left for the yaw moment
    _, at200 = _hard_turn("surge_first", 200.0, 2.0)
    assert float(at200[-1, 1]) == pytest.approx(ARM * 2 * (T_MAX - 100.0), rel=1e-6)

    _, yaw_first = _hard_turn("yaw_first", X_FULL)
    assert float(yaw_first[-1, 1]) == pytest.approx(N_MAX_YAW, rel=1e-6)
    assert float(yaw_first[-1, 0]) == pytest.approx(T_MAX + T_MIN, rel=1e-6)
    assert bool((yaw_first[:, 1] <= gen[:, 1] + 1e-9).all())
    # the missed yaw impulse, predicted from the lag of the reversing shaft
    k_pos, k_neg = 0.01108, 0.006445
    n_max, n_min = math.sqrt(T_MAX / k_pos), -math.sqrt(-T_MIN / k_neg)
    n2 = n_min + (n_max - n_min) * torch.exp(-t / T_N)
    t2 = torch.where(n2 > 0, k_pos * n2 * n2, -k_neg * n2 * n2)
    predicted = ARM * torch.trapezoid(t2 - T_MIN, t)
    missed = torch.trapezoid(gen[:, 1] - yaw_first[:, 1], t)
    assert float(missed) == pytest.approx(float(predicted), rel=1e-3)
    assert 0.05 * N_MAX_YAW < float(missed) < 0.2 * N_MAX_YAW  # about 0.1 s of full yaw moment


def test_paper_forces_above_the_propellers_run_saturated_with_a_warning(
    caplog: pytest.LogCaptureFixture,
) -> None:
    """The paper's 250–300 N exceed 2 T_max = 239.4 N: those scenarios start in the steady state
    of 239.4 N with both shafts at n_max, and the build says so."""
    cfg = compose_config("train", [PROPELLERS, "logger=none"])
    sc = build_scenarios(cfg)
    with caplog.at_level(logging.WARNING):
        setup = build_setup(cfg, scenarios=sc)
    assert any("27 of 81 scenarios" in r.getMessage() for r in caplog.records)
    otter = Otter()
    top = float(steady_speed(otter, torch.tensor(X_FULL, dtype=F64)))
    x0 = setup.x0
    u = x0[:, OtterLoopState.OTTER][:, OtterState.U]
    above = sc.surge_force > X_FULL
    assert int(above.sum()) == 27
    assert torch.allclose(u[above], torch.tensor(top, dtype=F64), atol=1e-9)
    assert torch.allclose(sc.speed[above], torch.tensor(top, dtype=F64), atol=1e-9)
    shafts = x0[:, OtterLoopState.actuators(2)]
    assert shafts.shape == (81, 2)
    assert torch.allclose(shafts[above], torch.tensor(math.sqrt(T_MAX / 0.01108), dtype=F64))
    # below the limit: the same start as with generalised forces, thrust = X/2 per shaft
    gen = build_setup(compose_config("train", ["logger=none"]))
    below = ~above
    assert torch.allclose(x0[below, :15], gen.x0[below], atol=1e-12)
    thrust = 0.01108 * shafts[below] ** 2
    assert torch.allclose(thrust.sum(-1), sc.surge_force[below], atol=1e-9)


def test_speeds_above_the_top_speed_run_at_it(caplog: pytest.LogCaptureFixture) -> None:
    """``paper_eval`` at 3.5 m/s: above the propellers' top speed (≈ 3.22 m/s at 239.4 N)."""
    cfg = compose_config("evaluate", [PROPELLERS, "scenario=paper_eval_3_5"])
    sc = build_scenarios(cfg)
    with caplog.at_level(logging.WARNING):
        build_setup(cfg, scenarios=sc)
    assert any("9 of 9 scenarios" in r.getMessage() for r in caplog.records)
    top = float(steady_speed(Otter(), torch.tensor(X_FULL, dtype=F64)))
    assert torch.allclose(sc.surge_force, torch.tensor(X_FULL, dtype=F64))
    assert 3.2 < top < 3.25
    assert torch.allclose(sc.speed, torch.tensor(top, dtype=F64), atol=1e-9)
    ok = build_scenarios(compose_config("evaluate", [PROPELLERS, "scenario=paper_eval_2_2"]))
    gen = build_scenarios(compose_config("evaluate", ["scenario=paper_eval_2_2"]))
    assert torch.allclose(ok.surge_force, gen.surge_force, rtol=1e-12)


def test_propellers_are_an_otter_setting() -> None:
    with pytest.raises(ConfigCompositionException, match=r"vehicle/actuators"):
        compose_config("train", ["vehicle=unicycle", PROPELLERS])  # the unicycle has no such group
    with pytest.raises(ConfigCompositionException, match=r"jets"):
        compose_config("train", ["vehicle/actuators=jets"])  # no such kind
    for extra, match in (
        (["vehicle.actuators.allocation=both"], "allocation"),
        (["vehicle.actuators.T_n=0"], "T_n"),
        (["vehicle.actuators.thrust_blend_newtons=-1"], "thrust_blend_newtons"),
        (["vehicle.actuators.l2=-0.1"], "l1 < 0 < l2"),
    ):
        with pytest.raises(ConfigError, match=match):
            compose_config("train", [PROPELLERS, *extra])


def _head_on(surge: float) -> ScenarioSet:
    """One encounter: heading North at ``surge`` [N] towards a 20 m disc 30 m ahead."""
    otter = Otter()
    enc = Encounter(
        start=(0.0, 0.0),
        path=paths.line([0.0, 0.0], 0.0),
        obstacles=((50.0, 0.0, 20.0),),
        heading=0.0,
        surge_force=surge,
        label="head on",
    )
    return encounter_scenario_set(
        [enc], "head_on", lambda f: steady_speed(otter, f), lambda v: v * float("nan")
    )


def test_avoidability_uses_the_actuators() -> None:
    """At full speed, 30 m from a wide disc: generalised forces turn away in time,
    ``surge_first`` propellers have no yaw moment left at full thrust and cannot."""
    otter = Otter()
    ap = CourseAutopilot(otter)
    sc = _head_on(X_FULL)
    assert bool(avoidability(otter, ap, sc, 20.0).avoidable[0])
    stuck = avoidability(otter, ap, sc, 20.0, actuators=_actuators("surge_first"))
    assert not bool(stuck.avoidable[0])


#: The paper's law and its model (tests/test_accuracy.py says why the dopri5 reference needs the
#: paper's law): both engine tests below then run one closed loop, compiled once.
CHECKPOINT = ROOT / "pretrained" / "paper_otter.ckpt"
SAFEGUARD = "safeguard=paper"
SCENARIOS = (2, 40, 67, 78)  # (100 N, −4 m), (200 N, 0 m), (275 N, 0 m), (300 N, +4 m)


#: The default safeguard with the default model: the same check, its own compiled graph (slow).
OTTER_LAW = ("safeguard=otter", ROOT / "pretrained" / "otter.ckpt")


@cache
def _engine(
    engine: str, law: tuple[str, Path] = (SAFEGUARD, CHECKPOINT)
) -> tuple[Tensor, Tensor, float]:
    safeguard, checkpoint = law
    overrides = [PROPELLERS, safeguard, "logger=none", "sim.horizon_s=20.0", "sim.samples=201"]
    _, traj, grad, loss = otter_loss_and_gradient(engine, overrides, checkpoint, SCENARIOS)
    assert traj.x.shape[-1] == OtterLoopState.SIZE + 2
    return traj.x.detach(), grad, loss


@pytest.mark.parametrize(
    "law",
    [
        pytest.param((SAFEGUARD, CHECKPOINT), id="paper"),
        pytest.param(OTTER_LAW, id="otter", marks=pytest.mark.slow),
    ],
)
def test_fused_engine_matches_torchdiffeq_with_propellers(law: tuple[str, Path]) -> None:
    """Both engines with propellers: the same solution, loss and finite gradient (the
    allocation's smooth √ near zero thrust; a shaft reverses, so the blend is crossed)."""
    x_f, g_f, loss_f = _engine("fused", law)
    x_t, g_t, loss_t = _engine("torchdiffeq", law)
    assert bool(torch.isfinite(g_f).all()) and float(g_f.norm()) > 0
    assert float((x_f - x_t).abs().max()) < 1e-9
    assert abs(loss_f - loss_t) < 1e-9 * abs(loss_t)
    assert float((g_f - g_t).norm() / g_t.norm()) < 1e-9
    shafts = x_f[..., OtterLoopState.SIZE :]
    assert float(shafts.min()) < 0.0  # a propeller reversed: the blend was crossed


def test_fused_engine_within_1cm_of_dopri5_with_propellers() -> None:
    """The accuracy bar of issue 6 (≤ 1 cm against dopri5 at 1e-9) with propellers, on the
    paper's law (tests/test_accuracy.py says why) and its model ``paper_otter.ckpt``."""

    def positions(reference: bool) -> Tensor:
        overrides = [PROPELLERS, "logger=none", SAFEGUARD]
        if reference:
            overrides += ["solver=dopri5", "sim.rtol=1e-9", "sim.atol=1e-9", "sim.compile=false"]
        cfg = compose_config("train", overrides)
        sc = build_scenarios(cfg).subset(SCENARIOS)
        setup = build_setup(cfg, scenarios=sc, saturation=load_saturation(CHECKPOINT))
        assert (setup.fused is None) == reference
        with torch.no_grad():
            return run_setup(setup).p

    err = torch.linalg.vector_norm(positions(False) - positions(True), dim=-1).max(dim=0).values
    assert bool((err <= 0.01).all()), f"position errors {err.tolist()} m"


def test_train_and_evaluate_with_propellers(tmp_path: Path) -> None:
    """A short training run and an evaluation with propellers: finite loss, the checkpoint's
    config says propellers, ``trajectories.npz`` has the shaft speeds within their limits."""
    cfg = compose_config("train", [*SHRINK, PROPELLERS, "optim.max_iterations=2", "logger=none"])
    result = train(cfg, tmp_path / "train")
    assert result.status == "completed" and math.isfinite(result.best_loss)
    ckpt = tmp_path / "train" / "last.ckpt"
    stored = yaml.safe_load(torch.load(ckpt, weights_only=True)["config"])
    assert stored["vehicle"]["actuators"]["kind"] == "propellers"
    ev = compose_config(
        "evaluate", [*SHRINK, PROPELLERS, f"checkpoint={ckpt}", "scenario=paper_eval_2_2"]
    )
    evaluate(ev, tmp_path / "eval")
    metrics = json.loads((tmp_path / "eval" / "metrics.json").read_text())
    assert metrics["meta"]["actuators"] == "propellers"
    with np.load(tmp_path / "eval" / "trajectories.npz") as z:
        n = z["shaft_speed"]
        assert n.shape == (9, 11, 2)
        assert n.max() <= math.sqrt(T_MAX / 0.01108) + 1e-9
        assert n.min() >= -math.sqrt(-T_MIN / 0.006445) - 1e-9
        thrust = np.where(n > 0, 0.01108, 0.006445) * n * np.abs(n)
        assert np.allclose(thrust.sum(-1), z["u"][..., 0], atol=1e-9)
        assert np.allclose(ARM * (thrust[..., 0] - thrust[..., 1]), z["u"][..., 1], atol=1e-9)


def test_pvs_commands_are_limited_by_the_drives() -> None:
    """``pvs`` asks for n beyond n_max at 300 N (√(150/k_pos) = 116 rad/s); the drives limit the
    command, so the actual shaft speed settles at n_max instead of winding up (PVS's clipped
    Euler update never leaves the limits either) and a later turn gets its yaw moment."""
    otter = Otter()
    act = _actuators("pvs")
    n_max = math.sqrt(T_MAX / 0.01108)
    a0 = act.initial_state(torch.tensor(300.0, dtype=F64))
    assert torch.allclose(a0, torch.tensor(n_max, dtype=F64))
    x0 = steady_state(otter, act.delivered_surge_force(torch.tensor(300.0, dtype=F64)))
    t = torch.linspace(0.0, 20.0, 201, dtype=F64)
    with torch.no_grad():
        xs = odeint(_Turn(otter, act, 300.0, 0.0), torch.cat((x0, a0)), t, method="rk4")
    assert float(xs[:, OtterState.SIZE :].max()) <= n_max + 1e-9
