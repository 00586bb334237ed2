"""One setup builds the Otter once (issue 29): the scenario set's force ↔ speed maps, the
saturation's speed floor and the closed loop share one plant, one autopilot, one set of
actuators (and ``vehicle.parameters`` is checked once, when the config is composed).
Counted by wrapping the constructors; before the change ``build_setup`` on the default
configuration built the Otter three times."""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from safeguard_nn.assembly.build import build_setup, otter_parts
from safeguard_nn.assembly.schedule import scenario_schedule
from safeguard_nn.evaluation.evaluator import build_variant
from safeguard_nn.training.trainer import train
from safeguard_nn.vehicles.otter.autopilot import CourseAutopilot
from safeguard_nn.vehicles.otter.model import Otter
from safeguard_nn.vehicles.otter.parameters import OtterParameters
from safeguard_nn.vehicles.otter.propellers import Propellers
from tests.hydra_config import SHRINK, compose_config


@pytest.fixture
def built(monkeypatch: pytest.MonkeyPatch) -> Counter[str]:
    """Counts of constructions of the Otter's parts and of the parameter validation."""
    counts: Counter[str] = Counter()

    def counting(name: str, init: Callable[..., Any]) -> Callable[..., Any]:
        def wrapped(*args: Any, **kwargs: Any) -> Any:
            counts[name] += 1
            return init(*args, **kwargs)

        return wrapped

    for cls in (Otter, CourseAutopilot, Propellers):
        monkeypatch.setattr(cls, "__init__", counting(cls.__name__, cls.__init__))
    validate = OtterParameters.from_dict.__func__  # type: ignore[attr-defined]
    monkeypatch.setattr(
        OtterParameters, "from_dict", classmethod(counting("otter_parameters", validate))
    )
    return counts


@pytest.mark.parametrize(
    ("overrides", "composed", "expected"),
    [
        # the default Otter: generalised forces, the neural σ_φ with its speed floor (no
        # propellers anywhere: since the actuators are a kind, only theirs checks them)
        ([], {"otter_parameters": 1}, {"Otter": 1, "CourseAutopilot": 1}),
        (  # the propellers' kind checks its lever arms on the hull once, when composed
            ["vehicle/actuators=propellers", "saturation=tanh"],
            {"otter_parameters": 1, "Propellers": 1},
            {"Otter": 1, "CourseAutopilot": 1, "Propellers": 1},
        ),
        # the unicycle's sets use the (default) Otter's steady speeds (the same speeds on the
        # same set); the unicycle's config has no Otter parameters to check
        (
            ["vehicle=unicycle"],
            {},
            {"Otter": 1, "CourseAutopilot": 1, "otter_parameters": 1},
        ),
    ],
)
def test_one_setup_builds_the_otter_once(
    built: Counter[str],
    overrides: list[str],
    composed: dict[str, int],
    expected: dict[str, int],
) -> None:
    """Composition checks ``vehicle.parameters`` once; the setup builds each part once and
    checks nothing again."""
    cfg = compose_config("train", [*SHRINK, *overrides])
    assert dict(built) == composed
    built.clear()
    build_setup(cfg)
    assert dict(built) == expected


def test_the_evaluation_and_the_mixed_schedule_share_one_otter(built: Counter[str]) -> None:
    cfg = compose_config("evaluate", [*SHRINK, "checkpoint=null"])
    parts = otter_parts(cfg)
    sat, _ = build_variant(cfg, parts)
    build_setup(cfg, saturation=sat, parts=parts)
    assert built["Otter"] == 1
    mixed = compose_config("train", [*SHRINK, "scenario=mixed_train", "scenario.count=2"])
    schedule = scenario_schedule(mixed)
    assert schedule is not None and built["Otter"] == 2
    schedule.draw(0), schedule.draw(1)
    assert built["Otter"] == 2  # every draw reuses the schedule's Otter


def test_a_mixed_training_run_builds_one_otter(built: Counter[str], tmp_path: Path) -> None:
    """The setup and every redrawn set of a run share the run's Otter (two iterations: one
    redraw after the first)."""
    mix = ["scenario=mixed_train", "scenario.count=2", "optim.max_iterations=2"]
    train(compose_config("train", [*SHRINK, *mix, "logger=none"]), tmp_path)
    assert built["Otter"] == 1 and built["CourseAutopilot"] == 1
