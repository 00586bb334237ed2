"""Encounter files (schema, validation with field names and lines) and random encounters."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from safeguard_nn.assembly.build import build_scenarios, build_setup
from safeguard_nn.errors import ConfigError
from safeguard_nn.scenarios.files import load_encounters
from safeguard_nn.scenarios.random import MIN_GAP_M, random_encounters
from safeguard_nn.scenarios.sets import ScenarioSet
from safeguard_nn.sim.solve import run_setup
from safeguard_nn.vehicles.otter.equilibrium import steady_speed
from safeguard_nn.vehicles.otter.model import Otter
from safeguard_nn.vehicles.otter.parameters import OtterParameters
from tests.hydra_config import ROOT, SHRINK, compose_config

EXAMPLE = ROOT / "conf" / "encounters" / "example.yaml"

VALID = """\
obstacles: [{center: [20.0, 0.0], radius: 8.5}]
encounters:
  - start: [1.0, -8.0]
    heading_deg: 10.0
    surge_force: 200.0
    path: {type: line, origin: [1.0, -8.0], heading_deg: 0.0}
  - start: [0.0, 0.0]
    speed: 2.0
    path: {type: circle, center: [0.0, 40.0], radius: 40.0, clockwise: true}
  - start: [0.0, 1.0]
    speed: 3.0
    path: {type: circle, center: [0.0, 40.0], radius: 30.0}
    obstacles: [{center: [-30.0, 0.0], radius: 5.0}, {center: [60.0, 0.0], radius: 3.0}]
    current: {speed: 0.5, direction_deg: 90.0}
"""


def scenarios_of(path: Path | str, vehicle: str = "otter") -> ScenarioSet:
    cfg = compose_config(
        "evaluate", ["scenario=file", f"scenario.path={path}", f"vehicle={vehicle}", *SHRINK]
    )
    return build_scenarios(cfg)


def write(tmp_path: Path, text: str, name: str = "enc.yaml") -> Path:
    f = tmp_path / name
    f.write_text(text)
    return f


def test_example_file_builds_for_both_vehicles() -> None:
    for vehicle in ("otter", "unicycle"):
        sc = scenarios_of(EXAMPLE, vehicle)
        assert len(sc) == 4


def test_file_scenario_set_fields(tmp_path: Path) -> None:
    sc = scenarios_of(write(tmp_path, VALID))
    assert sc.labels == ("enc[0]", "enc[1]", "enc[2]")
    # heading: given in degrees → radians; default = path direction at the start (North here)
    assert sc.heading[0].item() == pytest.approx(math.radians(10.0))
    assert sc.heading[1].item() == pytest.approx(0.0, abs=1e-12)
    # on-path starts: p_r(θ0) is the start; off-path: the closest point of the circle
    p0, _ = sc.path.evaluate(sc.theta0)
    assert torch.allclose(p0[:2], sc.start[:2], atol=1e-9)
    closest = torch.tensor([0.0, 40.0]) + 30.0 * torch.tensor([0.0, -1.0])
    assert torch.allclose(p0[2], closest.to(p0), atol=1e-9)
    # obstacles: K = 2, padded by repeating the encounter's last obstacle
    obs = sc.obstacles
    assert obs.shape == (3, 2, 3)
    assert obs[0, 0].tolist() == obs[0, 1].tolist() == [20.0, 0.0, 8.5]
    assert obs[2].tolist() == [[-30.0, 0.0, 5.0], [60.0, 0.0, 3.0]]
    # currents: NED velocity towards direction_deg (90° = flowing East)
    cur = sc.current
    assert cur[2].tolist() == pytest.approx([0.0, 0.5], abs=1e-12)
    assert cur[:2].abs().sum() == 0
    # force ↔ speed through the Otter's steady state (independent check with the model)
    otter = Otter(OtterParameters(), dtype=torch.float64)
    assert sc.surge_force[0].item() == 200.0
    again = steady_speed(otter, sc.surge_force)
    assert torch.allclose(again, sc.speed, atol=1e-8)
    assert sc.speed[1:].tolist() == [2.0, 3.0]


def test_unicycle_ignores_currents(tmp_path: Path) -> None:
    sc = scenarios_of(write(tmp_path, VALID), "unicycle")
    assert float(sc.current.abs().sum()) == 0.0


def test_json_equals_yaml(tmp_path: Path) -> None:
    import yaml

    data = yaml.safe_load(VALID)
    a = scenarios_of(write(tmp_path, VALID))
    b = scenarios_of(write(tmp_path, json.dumps(data, indent=2), "enc.json"))
    for name in ("start", "heading", "theta0", "obstacles", "surge_force", "speed", "current"):
        assert torch.equal(getattr(a, name), getattr(b, name)), name


# (file text, expected message fragments); the line numbers are 1-based lines of the file.
BAD = {
    "unknown key": (
        VALID.replace("heading_deg: 10.0", "heading_dg: 10.0"),
        ["enc.yaml:4:", "encounters[0].heading_dg is not a known field", "'heading_deg'"],
    ),
    "unknown top key": ("obstacle: []\n" + VALID, ["enc.yaml:1:", "obstacle is not a known"]),
    "missing start": (
        VALID.replace("  - start: [0.0, 0.0]\n    speed: 2.0", "  - speed: 2.0"),
        ["enc.yaml:7:", "encounters[1].start is required"],
    ),
    "radius <= 0": (
        VALID.replace("radius: 30.0", "radius: -1"),
        ["enc.yaml:12:", "encounters[2].path.radius must be > 0, got -1"],
    ),
    "obstacle radius 0": (
        VALID.replace("radius: 3.0", "radius: 0"),
        ["enc.yaml:13:", "encounters[2].obstacles[1].radius must be > 0, got 0"],
    ),
    "bad path type": (
        VALID.replace("type: line", "type: spiral"),
        ["enc.yaml:6:", "encounters[0].path.type must be one of line, circle, waypoints", "spiral"],
    ),
    "not a number": (
        VALID.replace("speed: 2.0", "speed: fast"),
        ["enc.yaml:8:", "encounters[1].speed must be a number, got 'fast'"],
    ),
    "bad point": (
        VALID.replace("start: [1.0, -8.0]", "start: [1.0]"),
        ["enc.yaml:3:", "encounters[0].start must be an NED position"],
    ),
    "force and speed": (
        VALID.replace("speed: 2.0", "speed: 2.0\n    surge_force: 100.0"),
        ["enc.yaml:7:", "encounters[1] needs exactly one of surge_force", "got both"],
    ),
    "neither force nor speed": (
        VALID.replace("    speed: 2.0\n", ""),
        ["enc.yaml:7:", "encounters[1] needs exactly one of surge_force"],
    ),
    "start inside obstacle": (
        VALID.replace("start: [1.0, -8.0]", "start: [20.0, 1.0]"),
        ["enc.yaml:3:", "encounters[0].start [20.0, 1.0] lies inside obstacle 0"],
    ),
    "no obstacles": (
        VALID.split("\n", 1)[1],
        ["enc.yaml:2:", "encounters[0] has no obstacles"],
    ),
    "coinciding waypoints": (
        VALID.replace(
            "{type: line, origin: [1.0, -8.0], heading_deg: 0.0}",
            "{type: waypoints, points: [[0, 0], [10, 0], [10, 0]]}",
        ),
        ["enc.yaml:6:", "encounters[0].path.points[2] coincides with points[1]"],
    ),
    "duplicate key": (
        VALID.replace("speed: 2.0", "speed: 2.0\n    speed: 3.0"),
        ["enc.yaml:9:", "encounters[1].speed appears twice"],
    ),
    "empty encounters": ("encounters: []\n", ["enc.yaml:1:", "encounters must be a non-empty"]),
    "empty file": ("", ["the file is empty"]),
    "yaml syntax": (
        VALID.replace("start: [0.0, 1.0]", "start: [0.0, 1.0"),
        ["enc.yaml:", "invalid YAML"],
    ),
    "otter speed out of range": (
        VALID.replace("speed: 3.0", "speed: 9.0"),
        ["encounters[2].speed = 9 m/s is outside the Otter's steady-state range"],
    ),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_invalid_file_names_the_field(tmp_path: Path, case: str) -> None:
    text, fragments = BAD[case]
    with pytest.raises(ConfigError) as info:
        scenarios_of(write(tmp_path, text))
    for fragment in fragments:
        assert fragment in str(info.value), (fragment, str(info.value))


def test_yaml_syntax_error_reports_its_line(tmp_path: Path) -> None:
    text = "encounters:\n  - start: [1.0, 2.0]\n    speed: 2.0\n    path: {type: line\n"
    with pytest.raises(ConfigError, match=r"enc\.yaml:5: invalid YAML"):
        load_encounters(write(tmp_path, text))


def test_json_errors_name_the_field_and_line(tmp_path: Path) -> None:
    import yaml

    data = yaml.safe_load(VALID)
    data["encounters"][1]["path"]["radius"] = -2.5
    f = write(tmp_path, json.dumps(data, indent=2), "enc.json")
    line = 1 + f.read_text().splitlines().index('        "radius": -2.5,')
    with pytest.raises(ConfigError) as info:
        load_encounters(f)
    assert f"enc.json:{line}: encounters[1].path.radius must be > 0, got -2.5" in str(info.value)
    bad = write(tmp_path, '{"encounters": [\n  {"start": [1, 2],\n  }\n]}', "bad.json")
    with pytest.raises(ConfigError, match=r"bad\.json:3: invalid JSON"):
        load_encounters(bad)


def test_missing_file_and_missing_path(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="not found"):
        scenarios_of(tmp_path / "nope.yaml")
    with pytest.raises(ConfigError, match=r"scenario\.path"):
        build_scenarios(compose_config("evaluate", ["scenario=file"]))


def test_evaluate_py_reports_bad_file_without_traceback(tmp_path: Path) -> None:
    f = write(tmp_path, VALID.replace("radius: 30.0", "radius: -1"))
    proc = subprocess.run(
        [
            sys.executable,
            "evaluate.py",
            "scenario=file",
            f"scenario.path={f}",
            "checkpoint=null",
            *SHRINK,
            f"hydra.run.dir={tmp_path / 'run'}",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "HYDRA_FULL_ERROR": "0", "OMP_NUM_THREADS": "1"},
    )
    assert proc.returncode == 2, proc.stderr[-3000:]
    assert "ERROR:" in proc.stderr
    assert "encounters[2].path.radius must be > 0, got -1" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "run" / "metrics.json").exists()


def test_random_encounters_are_deterministic_and_admissible() -> None:
    a = random_encounters(40, seed=3, current_speed_max=0.5)
    b = random_encounters(40, seed=3, current_speed_max=0.5)
    c = random_encounters(40, seed=4, current_speed_max=0.5)
    assert [e.start for e in a] == [e.start for e in b]
    assert [e.obstacles for e in a] == [e.obstacles for e in b]
    assert [e.start for e in a] != [e.start for e in c]
    kinds = set()
    for e in a:
        kinds.add(int(e.path.start.shape[1] > 1) + int(bool((e.path.curvature != 0).any())))
        for n, east, r in e.obstacles:
            assert math.dist(e.start, (n, east)) - r >= MIN_GAP_M
            assert 3.0 <= r <= 10.0
        if len(e.obstacles) == 2:
            (n1, e1, r1), (n2, e2, r2) = e.obstacles
            assert math.dist((n1, e1), (n2, e2)) - r1 - r2 >= MIN_GAP_M
        assert 1.4 <= (e.speed or 0.0) <= 4.0
        assert math.hypot(*e.current) <= 0.5
        # start on or near the path: within 5 m of p_r(θ0)
        start = torch.tensor([e.start], dtype=torch.float64)
        q, _ = e.path.evaluate(e.path.project(start))
        assert float((q - start).norm()) <= 5.0 + 1e-9
    assert kinds == {0, 1, 2}  # lines (1 piece, k = 0), circles (1 piece, k ≠ 0), waypoints


def test_random_encounters_config(tmp_path: Path) -> None:
    base = ["scenario=random_encounters", "scenario.count=5", "scenario.seed=1"]
    sc = build_scenarios(compose_config("evaluate", base))
    assert len(sc) == 5
    assert sc.obstacles.shape[1] in (1, 2)
    with pytest.raises(ConfigError, match="current_speed_max"):
        build_scenarios(
            compose_config("evaluate", [*base, "vehicle=unicycle", "scenario.current_speed_max=1"])
        )
    with pytest.raises(ConfigError, match=r"scenario\.count"):
        build_scenarios(compose_config("evaluate", [*base, "scenario.count=0"]))


@pytest.mark.parametrize(
    "count", [pytest.param(12, id="12"), pytest.param(24, id="24", marks=pytest.mark.slow)]
)
@pytest.mark.parametrize(("seed", "a_max", "step"), [(0, 10.0, 0.02), (1, 2.0, 0.01)])
def test_unicycle_with_fresh_network_never_enters(
    seed: int, a_max: float, step: float, count: int
) -> None:
    """Theorem 2 on random encounters: max B ≤ 1e-6 m for freshly initialised weights
    (12 encounters per case in the default suite, 24 in the slow tier).

    B is recomputed here from the positions and the true radii. A steep σ (small a_max) makes
    rk4 overshoot B at coarse steps: with a_max = 2 m, h = 0.02 s enters by up to 1.2e-4 m,
    h = 0.01 s by < 1e-10 m (docs/encounters.md).
    """
    cfg = compose_config(
        "evaluate",
        [
            "vehicle=unicycle",
            "scenario=random_encounters",
            f"scenario.count={count}",
            f"scenario.seed={10 + seed}",
            "saturation=neural",
            f"saturation.seed={seed}",
            f"saturation.a_max={a_max}",
            "checkpoint=null",
            "sim.horizon_s=40.0",
            "sim.samples=801",
            f"sim.step_s={step}",
            "sim.compile=false",
        ],
    )
    setup = build_setup(cfg)
    with torch.no_grad():
        traj = run_setup(setup)
    p = traj.p.numpy()  # (N, S, 2)
    obs = setup.scenarios.obstacles.numpy()  # (S, K, 3)
    barrier = obs[None, :, :, 2] - np.linalg.norm(p[:, :, None, :] - obs[None, :, :, :2], axis=-1)
    assert barrier.max() <= 1e-6, float(barrier.max())
    # the guarantee was tested where it matters: most scenarios left 𝒩 and came close
    evasive = (~traj.nominal.numpy()).any(axis=0)
    assert evasive.mean() >= 0.5
    assert (barrier.max(axis=(0, 2)) > -1.0).sum() >= 3
