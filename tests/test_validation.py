"""Issue 7, point 1: every bad input stops ``train.py``/``evaluate.py`` before any work with one
clear message naming the field and the value, exit status ≠ 0 and no Python traceback.

Most cases run the entry point in-process (:func:`tests.entry_points.run_inprocess`: Hydra's
argument parsing, composition and ``run_cli`` exactly as on the command line, ~1 s each); a few
run it as a real subprocess, once with ``HYDRA_FULL_ERROR=1`` (then the traceback shows); the
further numeric rules are checked on the typed config itself (each kind checks its fields when
:func:`~safeguard_nn.config.composition.to_typed` builds it).
"""

from __future__ import annotations

import math
import re
from dataclasses import replace
from pathlib import Path

import pytest
import torch

from safeguard_nn.assembly.scenario_checks import validate_scenarios
from safeguard_nn.errors import CheckpointError, ConfigError
from safeguard_nn.geometry import paths
from safeguard_nn.saturation.checkpoint import FORMAT, save_checkpoint
from safeguard_nn.saturation.laws import NeuralSaturation
from safeguard_nn.scenarios.sets import paper_training_set
from tests.entry_points import FAST, run_inprocess, run_subprocess
from tests.hydra_config import ROOT, compose_config

TRAIN = [*FAST, "optim.max_iterations=1"]
EVAL = [*FAST, "saturation=tanh", "checkpoint=null"]


def assert_refused(entry: str, args: list[str], run_dir: Path, *patterns: str) -> str:
    """The run fails with exit status 2, one ERROR line matching ``patterns``, no traceback."""
    out = run_inprocess(entry, args, run_dir)
    assert out.returncode == 2, out.output[-3000:]
    assert "Traceback" not in out.output, out.output[-3000:]
    errors = [line for line in out.output.splitlines() if line.startswith("ERROR: ")]
    assert len(errors) == 1, out.output[-3000:]
    for pattern in patterns:
        assert re.search(pattern, errors[0]), (pattern, errors[0])
    for name in ("metrics.json", "last.ckpt", "trajectories.npz"):  # no work was done
        assert not (run_dir / name).exists(), name
    return errors[0]


# The bad inputs of issue 7 point 1, through the entry points:
# (entry, overrides, patterns the ERROR line must match: the field and the value).
CONFIG_CASES = [
    ("train", ["guidance.lookahead_m=-1.0"], [r"guidance\.lookahead_m must be > 0", r"-1\.0"]),
    ("evaluate", ["guidance.lookahead_m=0"], [r"guidance\.lookahead_m must be > 0", r"got 0"]),
    ("evaluate", ["guidance.mu=-0.5"], [r"guidance\.mu must be >= 0", r"-0\.5"]),
    ("evaluate", ["saturation.a=0"], [r"saturation\.a must be > 0", r"got 0"]),
    ("train", ["saturation.a_max=-2"], [r"saturation\.a_max must be > 0", r"-2"]),
    ("train", ["guidance.lookahead_m=nan"], [r"guidance\.lookahead_m must be finite", "nan"]),
    ("evaluate", ["loss.c2=inf"], [r"loss\.c2 must be finite", "inf"]),
    ("train", ["+vehicle.parameters.m_payload=nan"], [r"vehicle\.parameters\.m_payload", "nan"]),
    ("train", ["sim.method=rk5"], [r"sim\.method must be one of .*rk4", "'rk5'"]),
    ("train", ["sim.engine=jit"], [r"sim\.engine must be one of .*fused", "'jit'"]),
    ("evaluate", ["sim.method=rk5"], [r"sim\.method must be one of", "'rk5'"]),
    ("train", ["vehicle.name=boat"], [r"vehicle\.name must be one of otter, unicycle", "'boat'"]),
    ("evaluate", ["vehicle.name=boat"], [r"vehicle\.name must be one of", "'boat'"]),
    ("train", ["sim.horizon_s=0"], [r"sim\.horizon_s must be > 0", "got 0"]),
    ("evaluate", ["sim.horizon_s=-5"], [r"sim\.horizon_s must be > 0", "-5"]),
    ("train", ["sim.step_s=0"], [r"sim\.step_s must be > 0", "got 0"]),
    ("evaluate", ["sim.step_s=-0.1"], [r"sim\.step_s must be > 0", r"-0\.1"]),
    ("train", ["sim.step_s=5.0"], [r"sim\.step_s must not exceed sim\.horizon_s = 2\.0", "5"]),
    (
        "evaluate",
        ["scenario=random_encounters", "scenario.count=0"],
        [r"scenario\.count must be >= 1", "got 0"],
    ),
    ("evaluate", ["scenario=file"], [r"scenario=file needs scenario\.path"]),
]

# Further rules, checked on the library function (milliseconds each): (overrides, pattern).
MORE_CASES = [
    (["optim.phases.0.lr=nan"], r"optim\.phases\[0\]\.lr must be finite, got nan"),
    (["sim.samples=1"], r"sim\.samples must be >= 2, got 1"),
    (["sim.rtol=-1"], r"sim\.rtol must be > 0, got -1"),
    (["sim.atol=0"], r"sim\.atol must be > 0, got 0"),
    (["sim.dtype=float16"], r"sim\.dtype must be one of float64, float32; got 'float16'"),
    (["loss.c1=-1"], r"loss\.c1 must be >= 0, got -1"),
    (["loss.turn_rate_unit=rpm"], r"loss\.turn_rate_unit must be one of .*'rpm'"),
    (["optim.grad_clip=0"], r"optim\.grad_clip must be > 0, got 0"),
    (["optim.max_iterations=-1"], r"optim\.max_iterations must be >= 0, got -1"),
    (["optim.name=sgd"], r"optim\.name must be one of adam; got 'sgd'"),
    (["saturation.hidden=[0,5,5]"], r"saturation\.hidden\[0\] must be >= 1, got 0"),
    (["saturation.activations=[swish,relu,logcosh]"], r"saturation\.activations: .*'relu'"),
    (["saturation.activations=[swish]"], r"saturation\.hidden \(3 layers\)"),
    (["saturation.kind=relu"], r"saturation\.kind must be one of .*'relu'"),
    (["vehicle.autopilot.omega_n=-3"], r"vehicle\.autopilot\.omega_n must be > 0, got -3"),
    (["vehicle.autopilot.zeta=0"], r"vehicle\.autopilot\.zeta must be > 0, got 0"),
    (["vehicle.autopilot.u6_max=-1"], r"vehicle\.autopilot\.u6_max must be > 0, got -1"),
    (["+vehicle.parameters.m_payload=-1"], r"vehicle\.parameters: .*m_payload"),
    (["+vehicle.parameters.nope=1"], r"vehicle\.parameters: unknown OtterParameters field"),
    (["logger.figure_every=-1"], r"logger\.figure_every must be >= 0, got -1"),
    (["guidance.safety_margin_m=-1"], r"guidance\.safety_margin_m must be >= 0, got -1"),
    (["guidance.side_tolerance=-0.1"], r"guidance\.side_tolerance must be >= 0, got -0\.1"),
    (["guidance.side_tolerance=1.5"], r"guidance\.side_tolerance must be < 1, got 1\.5"),
    (["scenario=paper_eval_3_5", "scenario.speed_mps=-2"], r"speed_mps must be > 0, got -2"),
    (["scenario=paper_eval_3_5", "scenario.speed_mps=null"], r"scenario\.speed_mps > 0, got null"),
    (["scenario=random_encounters", "scenario.current_speed_max=-1"], r"current_speed_max.*>= 0"),
    (["scenario=random_encounters", "scenario.current_speed_max=nan"], r"finite, got nan"),
    (["scenario.name=nowhere"], r"scenario\.name must be one of paper_train, .*'nowhere'"),
    (["scenario=paper_train_current", "vehicle=unicycle"], r"currents needs vehicle=otter"),
    (
        ["experiment=current_training", "scenario=paper_train_current"],
        r"either scenario\.currents or scenario\.randomise_current, not both",
    ),
    (
        ["experiment=current_training", "scenario.randomise_current.max_speed_mps=0"],
        r"scenario\.randomise_current\.max_speed_mps must be > 0, got 0",
    ),
    (
        ["scenario=paper_train_current", "scenario.currents.0.speed_mps=-1"],
        r"scenario\.currents\[0\]\.speed_mps must be >= 0, got -1",
    ),
]


@pytest.mark.parametrize(("args", "pattern"), MORE_CASES, ids=[" ".join(c[0]) for c in MORE_CASES])
def test_validate_config_names_the_field(args: list[str], pattern: str) -> None:
    with pytest.raises(ConfigError, match=pattern):
        compose_config("train", args)


def test_missing_checkpoint_files_are_named_before_any_work(tmp_path: Path) -> None:
    with pytest.raises(CheckpointError, match=r"resume=.*nope\.ckpt: checkpoint not found"):
        compose_config("train", [f"resume={tmp_path / 'nope.ckpt'}"])
    with pytest.raises(CheckpointError, match=r"checkpoint=.*nope\.ckpt: checkpoint not found"):
        compose_config("evaluate", [f"checkpoint={tmp_path / 'nope.ckpt'}"])


@pytest.mark.parametrize(
    ("entry", "args", "patterns"), CONFIG_CASES, ids=[" ".join(c[1]) for c in CONFIG_CASES]
)
def test_bad_config_value_is_refused(
    tmp_path: Path, entry: str, args: list[str], patterns: list[str]
) -> None:
    base = TRAIN if entry == "train" else EVAL
    assert_refused(entry, [*base, *args], tmp_path, *patterns)


# ---------------------------------------------------------------------------------------------
# encounter files: the field and (where the format allows) the line

OK_ENCOUNTER = (
    "  - start: [1.0, -2.0]\n    speed: 3.0\n"
    "    path: {type: line, origin: [1.0, -2.0], heading_deg: 0.0}\n"
)
FILE_CASES = {
    "obstacle radius <= 0": (
        "obstacles: [{center: [20.0, 0.0], radius: -1.0}]\nencounters:\n" + OK_ENCOUNTER,
        [r":1: obstacles\[0\]\.radius must be > 0", r"-1\.0"],
    ),
    "start inside an obstacle": (
        "obstacles: [{center: [1.0, -1.0], radius: 3.0}]\nencounters:\n" + OK_ENCOUNTER,
        [r":3: encounters\[0\]\.start", r"\[1\.0, -2\.0\] lies inside obstacle 0"],
    ),
    "circle path radius 0": (
        "obstacles: [{center: [20.0, 0.0], radius: 5.0}]\nencounters:\n"
        "  - start: [0.0, 0.0]\n    speed: 3.0\n"
        "    path: {type: circle, center: [0.0, 40.0], radius: 0.0}\n",
        [r":5: encounters\[0\]\.path\.radius must be > 0", "got 0.0"],
    ),
    "repeated waypoints": (
        "obstacles: [{center: [20.0, 0.0], radius: 5.0}]\nencounters:\n"
        "  - start: [0.0, 0.0]\n    speed: 3.0\n"
        "    path: {type: waypoints, points: [[0, 0], [40, 0], [40, 0]]}\n",
        [r":5: encounters\[0\]\.path\.points\[2\] coincides with points\[1\]", r"\[40\.0, 0\.0\]"],
    ),
    "zero-length path": (
        "obstacles: [{center: [20.0, 0.0], radius: 5.0}]\nencounters:\n"
        "  - start: [0.0, 0.0]\n    speed: 3.0\n    path: {type: waypoints, points: [[3, 3]]}\n",
        [r"encounters\[0\]\.path\.points must be a list of >= 2", r"\[\[3, 3\]\]"],
    ),
    "non-finite speed": (
        "obstacles: [{center: [20.0, 0.0], radius: 5.0}]\nencounters:\n"
        "  - start: [0.0, 0.0]\n    speed: .nan\n"
        "    path: {type: line, origin: [0.0, 0.0], heading_deg: 0.0}\n",
        [r":4: encounters\[0\]\.speed must be finite", "nan"],
    ),
    "empty scenario set": ("encounters: []\n", [r"encounters must be a non-empty list", r"\[\]"]),
    "unknown field": (
        "obstacles: [{center: [20.0, 0.0], radius: 5.0}]\nencounters:\n"
        "  - start: [0.0, 0.0]\n    sped: 3.0\n",
        [r":4: encounters\[0\]\.sped is not a known field", "'speed'"],
    ),
    "YAML syntax error": (
        "encounters:\n  - start: [0.0, 0.0\n    speed: 3.0\n",
        [r"\.yaml:\d+: invalid YAML"],
    ),
}


@pytest.mark.parametrize("case", list(FILE_CASES))
def test_bad_encounter_file_is_refused(tmp_path: Path, case: str) -> None:
    text, patterns = FILE_CASES[case]
    path = tmp_path / "enc.yaml"
    path.write_text(text)
    args = [*EVAL, "vehicle=unicycle", "scenario=file", f"scenario.path={path}"]
    assert_refused("evaluate", args, tmp_path / "run", re.escape(str(path)), *patterns)


def test_missing_encounter_file_is_refused(tmp_path: Path) -> None:
    args = [*EVAL, "scenario=file", f"scenario.path={tmp_path / 'nope.yaml'}"]
    assert_refused("evaluate", args, tmp_path, r"scenario\.path: encounter file not found", "nope")


# ---------------------------------------------------------------------------------------------
# checkpoints: missing, truncated, foreign, network shape that does not fit the config


def _training_checkpoint(path: Path, hidden: tuple[int, ...], acts: tuple[str, ...]) -> None:
    sat = NeuralSaturation(10.0, hidden, acts, seed=0).to(torch.float64)
    opt = torch.optim.Adam(sat.parameters())
    spec = {"kind": "neural", "a_max": 10.0, "hidden": list(hidden), "activations": list(acts)}
    save_checkpoint(
        path,
        {
            "format": FORMAT,
            "model": sat.state_dict(),
            "saturation": spec,
            "optimizer": opt.state_dict(),
            "iteration": 0,
        },
    )


@pytest.fixture(scope="module")
def bad_checkpoints(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("ckpts")
    good = folder / "small.ckpt"
    _training_checkpoint(good, (4,), ("swish",))
    data = good.read_bytes()
    (folder / "truncated.ckpt").write_bytes(data[: len(data) // 2])
    (folder / "empty.ckpt").write_bytes(b"")
    torch.save({"state_dict": {}}, folder / "foreign.ckpt")
    return {
        "missing": folder / "missing.ckpt",
        "truncated": folder / "truncated.ckpt",
        "empty": folder / "empty.ckpt",
        "foreign": folder / "foreign.ckpt",
        "shape": good,
    }


CHECKPOINT_PATTERNS = {
    "missing": r"not found",
    "truncated": r"is truncated or corrupt",
    "empty": r"is truncated or corrupt",
    "foreign": r"is not a safeguard_nn checkpoint",
}


CHECKPOINT_CASES = [
    (entry, case)
    for entry in ("train", "evaluate")
    for case in [*CHECKPOINT_PATTERNS, "shape"]
    if (entry, case) != ("train", "empty")
]


@pytest.mark.parametrize(("entry", "case"), CHECKPOINT_CASES)
def test_bad_checkpoint_is_refused(
    tmp_path: Path, bad_checkpoints: dict[str, Path], entry: str, case: str
) -> None:
    path = bad_checkpoints[case]
    if entry == "train":
        args = [*TRAIN, f"resume={path}"]
        shape = r"holds saturation .*'hidden': \[4\].*but the config asks for .*\[30, 30, 10\]"
    else:
        args = [*FAST, "saturation=neural", f"checkpoint={path}"]
        shape = r"has saturation\.hidden=\[4\], but the config asks for saturation\.hidden=\[30"
    pattern = CHECKPOINT_PATTERNS.get(case, shape)
    assert_refused(entry, args, tmp_path, re.escape(str(path)), pattern)


# ---------------------------------------------------------------------------------------------
# real subprocesses: exit status, message, traceback only with HYDRA_FULL_ERROR=1


def test_evaluate_py_subprocess_refuses_bad_value_and_full_error_shows_traceback(
    tmp_path: Path,
) -> None:
    args = [*EVAL, "sim.method=rk5"]
    proc = run_subprocess("evaluate", args, tmp_path / "a")
    assert proc.returncode == 2, proc.stderr[-3000:]
    assert "ERROR: sim.method must be one of" in proc.stderr and "'rk5'" in proc.stderr
    assert "Traceback" not in proc.stderr + proc.stdout
    full = run_subprocess("evaluate", args, tmp_path / "b", full_error=True)
    assert full.returncode != 0
    assert "Traceback" in full.stderr
    assert "ConfigError: sim.method must be one of" in full.stderr


# ---------------------------------------------------------------------------------------------
# the library functions behind the checks


def test_default_configs_are_valid() -> None:
    for name in ("train", "evaluate"):
        compose_config(name)
    compose_config("evaluate", ["vehicle=unicycle", "solver=dopri5"])


def test_scenario_checks() -> None:
    sc = paper_training_set(lambda f: f / 50.0)
    validate_scenarios(sc, "otter")
    validate_scenarios(sc, "unicycle")
    with pytest.raises(ConfigError, match="is empty"):
        validate_scenarios(sc.subset([]), "otter")
    inside = sc.obstacles.clone()
    inside[4, 0, :2] = sc.start[4]
    with pytest.raises(ConfigError, match=r"scenario 4 .* lies inside obstacle 0"):
        validate_scenarios(replace(sc, obstacles=inside), "otter")
    bad = sc.start.clone()
    bad[7, 1] = math.nan
    with pytest.raises(ConfigError, match=r"scenario 7 .*start must be finite"):
        validate_scenarios(replace(sc, start=bad), "otter")
    radius = sc.obstacles.clone()
    radius[2, 0, 2] = 0.0
    with pytest.raises(ConfigError, match=r"scenario 2 .*obstacle radius must be > 0"):
        validate_scenarios(replace(sc, obstacles=radius), "otter")
    speed = sc.speed.clone()
    speed[3] = 0.0
    with pytest.raises(ConfigError, match=r"scenario 3 .*speed must be > 0"):
        validate_scenarios(replace(sc, speed=speed), "unicycle")


def test_degenerate_paths_are_refused_by_the_constructors() -> None:
    with pytest.raises(ValueError, match="coincide"):
        paths.waypoints([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0]])
    with pytest.raises(ValueError, match="coincide"):
        paths.waypoints([[2.0, 2.0], [2.0, 2.0]])  # zero length
    with pytest.raises(ValueError, match=r"shape \(W >= 2, 2\)"):
        paths.waypoints([[2.0, 2.0]])
    for radius in (0.0, -3.0, math.inf, math.nan):
        with pytest.raises(ValueError, match="radius must be positive and finite"):
            paths.circle([0.0, 0.0], radius)
    with pytest.raises(ValueError, match="start_angle must be finite"):
        paths.circle([0.0, 0.0], 5.0, start_angle=math.nan)
    with pytest.raises(ValueError, match="heading must be finite"):
        paths.line([0.0, 0.0], math.inf)
    with pytest.raises(ValueError, match=r"origin must have shape \(S >= 1, 2\)"):
        paths.line([0.0, 0.0, 1.0], 0.0)
    with pytest.raises(ValueError, match="waypoints must be finite"):
        paths.waypoints([[0.0, 0.0], [math.nan, 1.0]])


def test_reliability_doc_lists_every_config_rule() -> None:
    doc = (ROOT / "docs" / "reliability.md").read_text()
    rules = [c[1] for c in CONFIG_CASES] + [c[0] for c in MORE_CASES]
    for args in rules:
        key = args[-1].split("=")[0].lstrip("+").split(".0.")[0]
        key = re.sub(r"\.parameters\..*", ".parameters", key)
        assert f"`{key}" in doc, key
