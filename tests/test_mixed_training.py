"""The training mix (scenario=mixed_train): redrawn every iteration, reproducible, fixed shapes."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from safeguard_nn.assembly.build import PAPER_SET_SIZE, build_setup, mixed_training_set
from safeguard_nn.assembly.schedule import redraw, scenario_schedule
from safeguard_nn.scenarios.mixed import MIX_PIECES, SEED_OFFSET, iteration_seed
from safeguard_nn.scenarios.random import random_encounters
from safeguard_nn.sim.setup import apply_scenarios
from safeguard_nn.training.trainer import train
from tests.hydra_config import SHRINK, compose_config

MIX = ["scenario=mixed_train", "scenario.count=6"]


def test_iteration_seed_is_a_pure_function_apart_from_evaluation_seeds() -> None:
    assert iteration_seed(0, 0) == SEED_OFFSET
    assert iteration_seed(3, 7) == SEED_OFFSET + 30_007
    assert len({iteration_seed(s, k) for s in range(3) for k in range(100)}) == 300
    with pytest.raises(ValueError):
        iteration_seed(0, -1)


def test_each_iteration_draws_new_encounters_of_the_same_shapes() -> None:
    cfg = compose_config("train", MIX)
    a, b, a_again = (mixed_training_set(cfg, k) for k in (0, 1, 0))
    n = PAPER_SET_SIZE + 6
    for sc in (a, b):
        assert len(sc) == n
        assert sc.path.start.shape == (n, MIX_PIECES)
        assert sc.obstacles.shape == (n, 3, 3)
    # the paper's 81 every time, the random part redrawn
    assert torch.equal(a.start[:PAPER_SET_SIZE], b.start[:PAPER_SET_SIZE])
    assert torch.equal(a.obstacles[:PAPER_SET_SIZE], b.obstacles[:PAPER_SET_SIZE])
    assert not torch.equal(a.start[PAPER_SET_SIZE:], b.start[PAPER_SET_SIZE:])
    for field in ("start", "heading", "obstacles", "surge_force", "current", "theta0"):
        assert torch.equal(getattr(a, field), getattr(a_again, field)), field
    # the random part is random_encounters with the iteration's seed (same distribution keys)
    drawn = random_encounters(6, iteration_seed(0, 1), 0.5, max_obstacles=3, min_gap_m=10.0)
    assert [e.start for e in drawn] == [tuple(p) for p in b.start[PAPER_SET_SIZE:].tolist()]
    assert (b.current[PAPER_SET_SIZE:].norm(dim=-1) <= 0.5 + 1e-12).all()


def test_redraw_puts_a_new_set_into_the_same_tensors() -> None:
    cfg = compose_config("evaluate", [*MIX, *SHRINK, "checkpoint=null"])
    setup = build_setup(cfg)
    ids = {id(setup.x0), id(setup.system.obstacles), id(setup.system.path.start)}
    schedule = scenario_schedule(cfg)
    assert schedule is not None and schedule.fixed == PAPER_SET_SIZE
    new = schedule.draw(5)
    redraw(setup, new)
    assert {id(setup.x0), id(setup.system.obstacles), id(setup.system.path.start)} == ids
    assert torch.equal(setup.system.obstacles, new.obstacles)
    assert torch.equal(setup.x0[:, :2], new.start)  # north, east of the Otter state
    assert setup.scenarios.labels == new.labels
    with pytest.raises(ValueError, match="shape"):
        apply_scenarios(setup, new.subset([0, 1]), setup.x0[:2])


def test_a_resumed_mixed_run_draws_the_same_encounters(tmp_path: Path) -> None:
    base = ["vehicle=otter", *MIX, *SHRINK]
    full = train(compose_config("train", [*base, "optim.max_iterations=3"]), tmp_path / "full")
    train(compose_config("train", [*base, "optim.max_iterations=1"]), tmp_path / "half")
    rest = train(
        compose_config(
            "train", [*base, "optim.max_iterations=3", f"resume={tmp_path / 'half' / 'last.ckpt'}"]
        ),
        tmp_path / "rest",
    )
    a = torch.load(tmp_path / "full" / "last.ckpt", weights_only=True)
    b = torch.load(tmp_path / "rest" / "last.ckpt", weights_only=True)
    for key, value in a["model"].items():
        assert torch.equal(value, b["model"][key]), key
    assert full.metrics["loss/total"] == rest.metrics["loss/total"]
    assert full.metrics["loss/fixed_part"] == rest.metrics["loss/fixed_part"]
