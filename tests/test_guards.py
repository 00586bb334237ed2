"""Issue 7, point 2: run-time guards name the scenario and the time; metrics are never NaN."""

from __future__ import annotations

import json
import logging
import math
from pathlib import Path

import pytest
import torch

from safeguard_nn.errors import SimulationError, TrainingError
from safeguard_nn.evaluation import evaluator as evaluation
from safeguard_nn.scoring import loss as loss_module
from safeguard_nn.sim import solve
from safeguard_nn.sim.guards import (
    check_metric_rows,
    check_metrics,
    check_trajectory,
)
from safeguard_nn.training import trainer as training
from safeguard_nn.vehicles.trajectory import Trajectory
from tests.entry_points import FAST, run_inprocess
from tests.hydra_config import compose_config

N, S = 6, 3
LABELS = ("a", "b", "c")
OBSTACLES = torch.tensor([[[20.0, 0.0, 5.0]]] * S, dtype=torch.float64)


def make_traj(state_size: int = 15) -> Trajectory:
    """A healthy synthetic trajectory: straight North at 2 m/s, far from the obstacle."""
    t = torch.linspace(0.0, 0.5, N, dtype=torch.float64)
    p = torch.zeros(N, S, 2, dtype=torch.float64)
    p[..., 0] = 2.0 * t[:, None]
    p[..., 1] = torch.tensor([-10.0, 0.0, 10.0], dtype=torch.float64)
    x = torch.zeros(N, S, state_size, dtype=torch.float64)
    x[..., :2] = p
    if state_size == 15:
        x[..., 3] = 1.0  # unit quaternion
    zeros = torch.zeros(N, S, dtype=torch.float64)
    unit = torch.zeros(N, S, 2, dtype=torch.float64)
    unit[..., 0] = 1.0
    return Trajectory(
        t=t,
        x=x,
        p=p,
        theta=p[..., 0].clone(),
        course_cmd=unit,
        nominal_course=unit,
        B=zeros - 5.0,
        sigma=zeros - 1.0,
        nominal=torch.ones(N, S, dtype=torch.bool),
        eps=torch.zeros(N, S, 2, dtype=torch.float64),
        course=zeros,
        heading=zeros,
        turn_rate=zeros.clone(),
        speed=zeros + 2.0,
    )


def test_healthy_trajectory_passes() -> None:
    assert check_trajectory(make_traj(), OBSTACLES, LABELS, "otter") == []
    assert check_trajectory(make_traj(3), OBSTACLES, LABELS, "unicycle") == []


def test_non_finite_state_names_scenario_and_time() -> None:
    traj = make_traj()
    traj.x[4, 2, 9] = math.nan
    traj.sigma[3, 1] = math.inf  # earlier: reported first
    with pytest.raises(SimulationError, match=r"scenario 1 at t = 0\.300 s \(b\): .*sigma"):
        check_trajectory(traj, OBSTACLES, LABELS, "otter")


def test_quaternion_drift_is_an_error_for_the_otter_only() -> None:
    traj = make_traj()
    traj.x[2:, 2, 3] = 1.05
    with pytest.raises(SimulationError, match=r"scenario 2 at t = 0\.200 s \(c\): quaternion"):
        check_trajectory(traj, OBSTACLES, LABELS, "otter")
    uni = make_traj(3)
    assert check_trajectory(uni, OBSTACLES, LABELS, "unicycle") == []


def test_vessel_at_the_obstacle_centre_is_an_error() -> None:
    traj = make_traj()
    traj.p[5, 1] = OBSTACLES[1, 0, :2]
    with pytest.raises(SimulationError, match=r"scenario 1 at t = 0\.500 s \(b\): .*centre"):
        check_trajectory(traj, OBSTACLES, LABELS, "otter")


def test_entering_and_low_speed_are_logged_warnings(caplog: pytest.LogCaptureFixture) -> None:
    traj = make_traj()
    traj.p[3:, 0] = torch.tensor([18.0, -2.0], dtype=torch.float64)  # 3.2 m inside
    traj.speed[0, 2] = 0.0  # at t = 0: not reported
    traj.speed[4:, 2] = 0.01
    seen: set[str] = set()
    with caplog.at_level(logging.DEBUG, logger="safeguard_nn.sim.guards"):
        found = check_trajectory(traj, OBSTACLES, LABELS, "otter", seen=seen)
    kinds = {(f.kind, f.scenario, round(f.time_s, 3)) for f in found}
    assert kinds == {("entered", 0, 0.3), ("low_speed", 2, 0.4)}
    entered = next(f for f in found if f.kind == "entered")
    assert entered.value == pytest.approx(5.0 - math.hypot(2.0, 2.0))
    warnings = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 2
    assert "0 at t = 0.30 s (a)" in warnings[0].getMessage()
    assert "2 at t = 0.40 s (c)" in warnings[1].getMessage()
    caplog.clear()
    with caplog.at_level(logging.DEBUG, logger="safeguard_nn.sim.guards"):
        check_trajectory(traj, OBSTACLES, LABELS, "otter", seen=seen)
    assert [r.levelno for r in caplog.records] == [logging.DEBUG, logging.DEBUG]


def test_metric_checks() -> None:
    check_metrics({"loss/total": 1.0})
    with pytest.raises(SimulationError, match=r"metric loss/entry is not finite \(nan\)"):
        check_metrics({"loss/total": 1.0, "loss/entry": math.nan})
    row = {"index": 4, "label": "x", "return_time_s": None, "loss": {"total": 1.0}}
    check_metric_rows([row])
    with pytest.raises(SimulationError, match=r"scenario 4 \(x\): metric loss\.total"):
        check_metric_rows([{**row, "loss": {"total": None}}])


def _patched(monkeypatch: pytest.MonkeyPatch, module: object, edit: object) -> None:
    real = solve.run_setup

    def run(setup: object, **kw: bool) -> Trajectory:
        traj = real(setup, **kw)  # type: ignore[arg-type]
        edit(traj)  # type: ignore[operator]
        return traj

    monkeypatch.setattr(module, "run_setup", run)


def _nan_state(traj: Trajectory) -> None:
    traj.x[4:, 2, 0] = math.nan
    traj.p[4:, 2, 0] = math.nan


def test_evaluate_refuses_non_finite_states(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _patched(monkeypatch, evaluation, _nan_state)
    out = run_inprocess("evaluate", [*FAST, "saturation=tanh", "checkpoint=null"], tmp_path)
    assert out.returncode == 1, out.output[-3000:]
    assert "Traceback" not in out.output
    assert "ERROR: scenario 2 at t = 0.800 s (u=3.5 m/s E=-4 m): first non-finite" in out.output
    assert not (tmp_path / "metrics.json").exists()
    assert not (tmp_path / "trajectories.npz").exists()


def test_evaluate_refuses_overflowing_metrics(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def huge_turn_rate(traj: Trajectory) -> None:
        traj.turn_rate[5:, 1] = 1e200  # finite, but its square in the loss is not
        traj.nominal[:, 1] = False

    _patched(monkeypatch, evaluation, huge_turn_rate)
    cfg = compose_config("evaluate", [*FAST, "saturation=tanh", "checkpoint=null"])
    with pytest.raises(SimulationError, match=r"scenario 1 .*metric loss\.total is not finite"):
        evaluation.evaluate(cfg, tmp_path)
    assert not (tmp_path / "metrics.json").exists()


def test_evaluate_lists_warnings_in_metrics(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def stop(traj: Trajectory) -> None:
        traj.speed[6:, 0] = 0.0

    _patched(monkeypatch, evaluation, stop)
    cfg = compose_config("evaluate", [*FAST, "saturation=tanh", "checkpoint=null"])
    evaluation.evaluate(cfg, tmp_path)
    meta = json.loads((tmp_path / "metrics.json").read_text())["meta"]
    assert meta["warnings"] == [
        {"kind": "low_speed", "scenario": 0, "label": "u=3.5 m/s E=-8 m", "time_s": 1.2, "value": 0}
    ]


def test_training_stops_on_non_finite_states(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _patched(monkeypatch, loss_module, _nan_state)  # the trainer simulates via evaluate_loss
    cfg = compose_config("train", [*FAST, "optim.max_iterations=2", "vehicle=unicycle"])
    expected = r"iteration 0: scenario 2 at t = 0\.800 s \(.*\): first non-finite"
    with pytest.raises(TrainingError, match=expected):
        training.train(cfg, tmp_path)
    assert not (tmp_path / "last.ckpt").exists()
