"""Beyond the paper (issue 8, points 3–4): current sets, per-iteration currents, curved routes."""

from __future__ import annotations

import itertools
import math
from dataclasses import replace
from pathlib import Path

import pytest
import torch
from torch import Tensor

from safeguard_nn.assembly.build import build_scenarios, build_setup
from safeguard_nn.errors import ConfigError
from safeguard_nn.geometry.paths import Path as RefPath
from safeguard_nn.saturation.checkpoint import load_checkpoint
from safeguard_nn.scenarios.currents import random_currents
from safeguard_nn.scenarios.curved import CIRCLE_RADIUS_M
from safeguard_nn.sim.setup import apply_current
from safeguard_nn.studies.currents_and_bends import bend_comparison, current_comparison, markdown
from safeguard_nn.training.trainer import train
from safeguard_nn.vehicles.otter.model import OtterState
from safeguard_nn.vehicles.otter_closed_loop import OtterClosedLoop
from tests.hydra_config import SHRINK, compose_config

F64 = torch.float64
TINY = [*SHRINK, "logger.tensorboard=false", "optim.max_iterations=1"]
RANDOM = ["scenario.randomise_current.max_speed_mps=0.4", "scenario.randomise_current.seed=3"]


@pytest.mark.parametrize(
    ("name", "overrides"),
    [
        ("train", ["experiment=current_training"]),
        ("train", ["experiment=curved_training"]),
        ("train", ["scenario=paper_train_current"]),
        ("evaluate", ["scenario=paper_eval_current"]),
        ("evaluate", ["scenario=bend"]),
    ],
)
def test_configs_compose(name: str, overrides: list[str]) -> None:
    assert len(build_scenarios(compose_config(name, overrides))) > 0


def test_constant_current_vectors_by_hand() -> None:
    train_set = build_scenarios(compose_config("train", ["scenario=paper_train_current"]))
    assert len(train_set) == 81
    expected = torch.tensor([0.5 * math.cos(math.pi / 2), 0.5 * math.sin(math.pi / 2)], dtype=F64)
    assert torch.allclose(train_set.current, expected.expand(81, 2), atol=1e-15)
    ev = build_scenarios(compose_config("evaluate", ["scenario=paper_eval_current"]))
    base = build_scenarios(compose_config("evaluate", ["scenario=paper_eval_2_2"]))
    assert len(ev) == 72
    for c in range(8):
        d = math.radians(45.0 * c)
        want = torch.tensor([0.5 * math.cos(d), 0.5 * math.sin(d)], dtype=F64)
        block = slice(9 * c, 9 * c + 9)
        assert torch.allclose(ev.current[block], want.expand(9, 2), atol=1e-15)
        assert torch.equal(ev.start[block], base.start)
        assert torch.equal(ev.surge_force[block], base.surge_force)


def test_current_config_errors() -> None:
    """The currents rules are checked when the config is built (the scenario kind, the run
    config for the vehicle), their one place."""
    with pytest.raises(ConfigError, match="vehicle=otter"):
        compose_config("train", ["scenario=paper_train_current", "vehicle=unicycle"])
    with pytest.raises(ConfigError, match="not both"):
        compose_config("train", ["scenario=paper_train_current", "experiment=current_training"])
    with pytest.raises(ConfigError, match="max_speed_mps must be > 0"):
        compose_config(
            "train",
            ["experiment=current_training", "scenario.randomise_current.max_speed_mps=0"],
        )


def test_start_is_steady_relative_to_the_water() -> None:
    """x₀ in a cross current: the plant's ν̇ (surge force only) is ~0, as in still water."""
    setup = build_setup(compose_config("train", [*SHRINK, "scenario=paper_train_current"]))
    assert isinstance(setup.system, OtterClosedLoop)
    otter = setup.system.otter
    x = setup.x0[:, OtterState.POS.start : OtterState.SIZE]
    tau = torch.zeros(x.shape[0], 6, dtype=F64)
    tau[:, 0] = setup.scenarios.surge_force
    nu_dot = otter.rates(x, tau, setup.scenarios.current)[:, OtterState.NU]
    assert float(nu_dot.abs().max()) < 1e-6
    # the vessel drifts with the current: over-ground velocity = through-water + current
    vel = otter.velocity_ned(x)[:, :2]
    still = build_setup(compose_config("train", SHRINK))
    vel0 = otter.velocity_ned(still.x0[:, : OtterState.SIZE])[:, :2]
    assert torch.allclose(vel - vel0, setup.scenarios.current, atol=1e-3)


def test_random_currents_differ_per_iteration_and_are_bounded() -> None:
    draws = [random_currents(81, 0.4, 3, it) for it in range(5)]
    for a, b in itertools.pairwise(draws):
        assert not torch.allclose(a, b)
    speeds = torch.stack(draws).norm(dim=-1)
    assert float(speeds.max()) <= 0.4 and float(speeds.max()) > 0.3
    assert torch.equal(random_currents(81, 0.4, 3, 2), draws[2])
    assert not torch.allclose(random_currents(81, 0.4, 4, 2), draws[2])
    # the configured set holds the draw of iteration 0
    cfg = compose_config("train", ["experiment=current_training", *RANDOM])
    assert torch.equal(build_scenarios(cfg).current, draws[0])


def test_apply_current_matches_a_fresh_build() -> None:
    cfg = compose_config("train", [*SHRINK, "experiment=current_training", *RANDOM])
    setup = build_setup(cfg)
    current_id, x0_id = id(setup.system.current), id(setup.x0)
    new = random_currents(81, 0.4, 3, 7)
    apply_current(setup, new)
    assert id(setup.system.current) == current_id and id(setup.x0) == x0_id
    assert isinstance(setup.system, OtterClosedLoop) and setup.system.current is not None
    assert torch.equal(setup.system.current, new)
    fresh = build_setup(cfg, scenarios=replace(build_scenarios(cfg), current=new))
    assert torch.allclose(setup.x0, fresh.x0, atol=1e-12)


def test_randomised_training_is_reproducible_across_resume(tmp_path: Path) -> None:
    base = [*TINY, "experiment=current_training", *RANDOM]
    two = compose_config("train", [*base, "optim.max_iterations=2"])
    train(two, tmp_path / "straight")
    one = compose_config("train", base)
    train(one, tmp_path / "half")
    resumed = compose_config(
        "train", [*base, "optim.max_iterations=2", f"resume={tmp_path / 'half' / 'last.ckpt'}"]
    )
    train(resumed, tmp_path / "resumed")
    a = load_checkpoint(str(tmp_path / "straight" / "last.ckpt"))
    b = load_checkpoint(str(tmp_path / "resumed" / "last.ckpt"))
    h = load_checkpoint(str(tmp_path / "half" / "last.ckpt"))
    for k, v in a["model"].items():
        assert torch.equal(v, b["model"][k]), k
    key = "scenario/current_mean_speed_mps"
    assert a["metrics"][key] == b["metrics"][key]
    assert a["metrics"][key] != h["metrics"][key]  # iteration 1 drew other currents
    mean1 = float(random_currents(81, 0.4, 3, 1).norm(dim=-1).mean())
    assert a["metrics"][key] == pytest.approx(mean1, rel=1e-12)


def _curvature_at_closest(path: RefPath, theta0: Tensor, centres: Tensor) -> tuple[Tensor, Tensor]:
    """Distance of each centre to the path sampled every 1 cm over θ₀ − 5 m … θ₀ + 60 m, and the
    curvature there from finite differences of the sampled positions (±0.2 m)."""
    h = 0.01
    offsets = torch.arange(-5.0, 60.0 + h / 2, h, dtype=F64)
    p, _ = path.evaluate((theta0[None, :] + offsets[:, None]).contiguous())  # (n, S, 2)
    dist, k = (p - centres[None]).norm(dim=-1).min(dim=0)
    kk = k.clamp(20, offsets.numel() - 21)
    idx = torch.arange(path.batch_size)
    a, m, b = p[kk - 20, idx], p[kk, idx], p[kk + 20, idx]
    ta, tb = m - a, b - m
    turn = torch.atan2(ta[:, 0] * tb[:, 1] - ta[:, 1] * tb[:, 0], (ta * tb).sum(-1))
    return dist, turn / (20 * h)


def test_curved_obstacles_sit_on_a_bend() -> None:
    sc = build_scenarios(compose_config("train", ["scenario=curved_train"]))
    assert len(sc) == 60
    centres = sc.obstacles[:, 0, :2]
    dist, kappa = _curvature_at_closest(sc.path, sc.theta0, centres)
    assert float(dist.max()) < 0.01
    assert bool((kappa.abs() > 1e-3).all())
    r = CIRCLE_RADIUS_M  # circles from the origin going North: centre abeam at (0, ±R)
    cw, ccw = torch.tensor([0.0, r], dtype=F64), torch.tensor([0.0, -r], dtype=F64)
    assert torch.allclose((centres[:15] - cw).norm(dim=-1), torch.full((15,), r, dtype=F64))
    assert torch.allclose((centres[15:30] - ccw).norm(dim=-1), torch.full((15,), r, dtype=F64))
    assert torch.allclose(kappa[:15], torch.full((15,), 1 / r, dtype=F64), rtol=1e-3)
    assert torch.allclose(kappa[15:30], torch.full((15,), -1 / r, dtype=F64), rtol=1e-3)
    bend = build_scenarios(compose_config("evaluate", ["scenario=bend"]))
    dist, kappa = _curvature_at_closest(bend.path, bend.theta0, bend.obstacles[:, 0, :2])
    assert float(dist.max()) < 0.01
    assert bool((kappa.abs() > 1e-3).all())


@pytest.mark.parametrize("experiment", ["current_training", "curved_training"])
def test_tiny_training_on_the_new_sets(tmp_path: Path, experiment: str) -> None:
    result = train(compose_config("train", [*TINY, f"experiment={experiment}"]), tmp_path)
    assert result.status == "completed" and result.iterations == 1
    assert math.isfinite(result.metrics["loss/total"])
    assert (tmp_path / "last.ckpt").is_file()


def test_tables_in_shrunk_settings() -> None:
    ckpt = "pretrained/paper_otter.ckpt"
    fast = ["sim.horizon_s=2.0", "sim.samples=11"]
    cur = current_comparison({"a": ckpt, "b": ckpt}, [2.2], fast)
    assert [r["set"] for r in cur["rows"]] == ["currents", "currents", "still water", "still water"]
    assert cur["rows"][0]["scenarios"] == 72
    assert cur["rows"][0] == {**cur["rows"][1], "variant": "a"}
    assert "| currents | 2.2 | a |" in markdown(cur)
    bend = bend_comparison(
        {"shipped": ckpt}, [*fast, "sim.samples=3"], count=2, bracket=(5e-4, 1e-3)
    )
    assert len(bend["rows"]) == 3 and sum(r["best"] for r in bend["rows"]) == 1
    assert "(best safe tanh)" in markdown(bend)
