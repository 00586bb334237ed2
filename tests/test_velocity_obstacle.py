"""The velocity-obstacle filter (``safeguard.velocity_obstacle=true``, issue 31): the straight-line
clearance by hand, and the unicycle with fresh networks against targets as fast as and faster
than itself, several at once, two of them converging on it from both sides.

The claim (guidance/velocity_obstacle.py, docs/moving_obstacles.md): from any state where some
course is clear of every moving target for good, the filtered law never enters a target disc,
for any σ network. The tests check the hypothesis (a clear course at the start) with their own
closest-approach formula on a 0.5° grid, not with the filter.
"""

from __future__ import annotations

import math
from pathlib import Path as FilePath

import pytest
import torch
from hydra_config import compose_config

from safeguard_nn.assembly.build import build_scenarios, build_setup
from safeguard_nn.geometry.obstacles import clearance
from safeguard_nn.guidance.velocity_obstacle import clear_margin
from safeguard_nn.saturation.laws import NeuralSaturation
from safeguard_nn.scenarios.sets import ScenarioSet
from safeguard_nn.sim.solve import run_setup

F64 = torch.float64
EAGER = ["vehicle=unicycle", "checkpoint=null", "sim.compile=false", "logger.tensorboard=false"]
VO = ["safeguard.velocity_obstacle=true", "saturation.inputs=moving"]


def test_clear_margin_by_hand() -> None:
    """min_t |q − v t|² − R² for a head-on, an offset pass and a receding target."""
    q = torch.tensor([[10.0, 0.0]] * 3, dtype=F64)
    v = torch.tensor([[1.0, 0.0], [1.0, 1.0], [-1.0, 0.0]], dtype=F64)
    got = clear_margin(q, v, torch.full((3,), 2.0, dtype=F64))
    # head-on: passes through the centre; (1, 1): closest at t = 5, |(5, −5)|² = 50; receding: now
    assert got.tolist() == pytest.approx([-4.0, 50.0 - 4.0, 100.0 - 4.0], abs=1e-12)


def _clear_course_exists(sc: ScenarioSet, step_deg: float = 0.5) -> torch.Tensor:
    """Per encounter: some course at the vehicle's speed whose straight line never comes within
    a radius of a moving target, for all t ≥ 0 (closest approach of two straight lines)."""
    start, speed, obs, w = sc.start, sc.speed, sc.obstacles, sc.obstacle_velocity
    chi = torch.arange(0.0, 360.0, step_deg, dtype=F64) * math.pi / 180.0
    own = speed[:, None, None, None] * torch.stack((chi.cos(), chi.sin()), -1)[None, :, None]
    rel = own - w[:, None]  # own velocity relative to each target, (S, C, K, 2)
    q = (obs[:, None, :, :2] - start[:, None, None]).expand_as(rel)
    t = ((q * rel).sum(-1) / (rel * rel).sum(-1).clamp(min=1e-18)).clamp(min=0.0)
    miss = (q - t[..., None] * rel).norm(dim=-1)
    return (miss >= obs[:, None, :, 2]).all(-1).any(-1)


def _encounters(folder: FilePath, text: str) -> FilePath:
    path = folder / "converging.yaml"
    path.write_text(text)
    return path


def test_two_discs_converging_on_the_vessel_between_them(tmp_path: FilePath) -> None:
    """North at 2 m/s between two targets 30 m ahead, 16 m to either side, converging on the
    own line at 1 m/s each (their discs meet and overlap from t ≈ 11 s; (M2) fails): with the
    filter no entry for three fresh networks; the paper's law alone is not asked to pass."""
    enc = _encounters(
        tmp_path,
        """\
encounters:
  - start: [0.0, 0.0]
    speed: 2.0
    path: {type: line, origin: [0.0, 0.0], heading_deg: 0.0}
    obstacles:
      - {center: [30.0, -16.0], radius: 5.0, velocity: [0.0, 1.0]}
      - {center: [30.0, 16.0], radius: 5.0, velocity: [0.0, -1.0]}
""",
    )
    args = [*EAGER, *VO, "scenario=file", f"scenario.path={enc}"]
    args += ["sim.horizon_s=40.0", "sim.samples=401", "sim.step_s=0.1"]
    cfg = compose_config("evaluate", args)
    sc = build_scenarios(cfg)
    assert bool(_clear_course_exists(sc).all())
    for seed in range(3):
        setup = build_setup(cfg, saturation=NeuralSaturation(seed=seed, inputs="moving"))
        with torch.no_grad():
            traj = run_setup(setup)
        sc = setup.scenarios
        c = clearance(traj.p, sc.obstacles, sc.obstacle_velocity, setup.t)
        assert float(c.min()) >= -1e-9, seed


def _random_unavoided(count: int, step_s: float, horizon_s: float, seeds: int) -> None:
    """Random encounters, every obstacle moving at 0.5–3 m/s (the vehicle 1.4–4 m/s: up to
    twice its speed), two per encounter: with the filter and ``seeds`` fresh networks, no entry
    (clearance ≥ −1e-9 m) in every encounter with a clear course at the start."""
    args = [*EAGER, *VO, "scenario=random_encounters", f"scenario.count={count}"]
    args += ["scenario.moving_share=1", "scenario.moving_speed_mps=[0.5,3.0]"]
    args += [f"sim.horizon_s={horizon_s}", f"sim.step_s={step_s}"]
    args.append(f"sim.samples={round(horizon_s / step_s) + 1}")
    cfg = compose_config("evaluate", args)
    sc = build_scenarios(cfg)
    speeds = sc.obstacle_velocity.norm(dim=-1)
    faster = (speeds >= sc.speed[:, None]).any(-1)
    assert int(faster.sum()) >= count // 5  # targets as fast as the vehicle or faster
    feasible = _clear_course_exists(sc)
    assert int(feasible.sum()) >= 0.9 * count
    for seed in range(seeds):
        setup = build_setup(cfg, saturation=NeuralSaturation(seed=seed, inputs="moving"))
        with torch.no_grad():
            traj = run_setup(setup)
        c = clearance(traj.p, sc.obstacles, sc.obstacle_velocity, setup.t).min(dim=0).values
        worst = float(c[feasible].min())
        fast = float(c[feasible & faster].min())
        print(f"\nseed {seed}: worst clearance {worst:.3e} m ({fast:.3e} m with a faster target)")
        assert worst >= -1e-9
        assert float((c[feasible] < 2.0).double().mean()) > 0.2  # real encounters


def test_random_moving_targets_up_to_twice_the_speed_no_entry() -> None:
    _random_unavoided(count=300, step_s=0.1, horizon_s=40.0, seeds=1)


@pytest.mark.slow
def test_random_moving_targets_up_to_twice_the_speed_no_entry_large() -> None:
    _random_unavoided(count=1000, step_s=0.02, horizon_s=40.0, seeds=2)
