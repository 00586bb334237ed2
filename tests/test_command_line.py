"""One command-line style (issue 29): every entry point takes Hydra-style ``key=value``
arguments and prints its options with ``--help``. ``train.py`` / ``evaluate.py`` are Hydra
applications (their ``--help`` is Hydra's, tests/test_train.py and tests/test_evaluate.py run
them); the studies, the Gymnasium examples and the export read their options with
:func:`safeguard_nn.common.options.parse_options`, checked here against hand-written
expectations."""

from __future__ import annotations

import ast
import dataclasses
import importlib
from dataclasses import dataclass
from pathlib import Path

import pytest

from safeguard_nn.common.options import option, parse_options, required

ROOT = Path(__file__).resolve().parents[1]
#: Every command of the package other than the two Hydra applications.
COMMANDS = (
    "safeguard_nn.studies.imazu",
    "safeguard_nn.studies.moving",
    "safeguard_nn.studies.moving_figure",
    "safeguard_nn.studies.paper_comparison",
    "safeguard_nn.studies.tanh_grid",
    "safeguard_nn.studies.safety_report",
    "safeguard_nn.studies.currents_and_bends",
    "safeguard_nn.gym.rollout",
    "safeguard_nn.gym.ppo",
    "safeguard_nn.export.artifacts",
)


@dataclass
class Example:
    table: str = required("which table", ("a", "b"))
    out: str = option("outputs/x", "output folder")
    cases: list[str] | None = option(None, "names")
    speed: list[float] = option([2.2, 3.5], "speeds [m/s]")
    step: float | None = option(None, "step [s]")
    threads: int = option(1, "threads")
    quick: bool = option(False, "small")


def test_own_keys_are_typed_and_the_rest_are_overrides() -> None:
    argv = ["table=b", "cases=[imazu01,imazu05]", "speed=[1.5]", "step=0.05", "quick=true"]
    argv += ["threads=2", "sim.horizon_s=3", "vehicle=unicycle", "+extra=1", "~logger"]
    opts, overrides = parse_options(Example, argv, "prog", "d")
    assert opts == Example("b", "outputs/x", ["imazu01", "imazu05"], [1.5], 0.05, 2, True)
    assert overrides == ["sim.horizon_s=3", "vehicle=unicycle", "+extra=1", "~logger"]
    defaults, none = parse_options(Example, ["table=a"], "prog", "d")
    assert defaults == Example("a", "outputs/x", None, [2.2, 3.5], None, 1, False)
    assert none == []
    assert defaults.speed is not Example("a").speed  # list defaults are not shared


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["table=a", "threads=many"], "threads"),
        (["table=a", "--threads", "2"], "expected key=value, got '--threads'"),
        (["table=c"], "table must be one of a, b, got 'c'"),
        ([], "table"),  # required
    ],
)
def test_bad_arguments_exit_2_with_one_error_line(
    argv: list[str], says: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exit_:
        parse_options(Example, argv, "prog", "d")
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("ERROR: prog: ") and says in err and err.count("\n") == 1


def test_help_lists_every_option_with_its_default(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_:
        parse_options(Example, ["out=y", "--help"], "prog", "The description.")
    assert exit_.value.code == 0
    text = capsys.readouterr().out
    assert text.startswith("usage: prog [key=value ...]") and "The description." in text
    for shown in ("table=(required)  (a | b)", "out=outputs/x", "cases=null", "speed=[2.2,3.5]"):
        assert shown in text
    assert "quick=false" in text and "threads=1" in text


@pytest.mark.parametrize("module", COMMANDS)
def test_every_command_prints_its_options_with_help(
    module: str, capsys: pytest.CaptureFixture[str]
) -> None:
    main = importlib.import_module(module).main
    try:
        assert main(["--help"]) == 0
    except SystemExit as exit_:
        assert exit_.code == 0
    text = capsys.readouterr().out
    assert text.startswith("usage: ") and "key=value" in text
    options = [
        obj
        for obj in vars(importlib.import_module(module)).values()
        if isinstance(obj, type) and obj.__name__.endswith("Options") and obj.__module__ == module
    ]
    for cls in options:  # every declared option is listed
        for f in dataclasses.fields(cls):
            assert f"  {f.name}=" in text, (module, f.name)


def test_no_module_of_the_package_parses_arguments_with_argparse() -> None:
    users = []
    for path in sorted((ROOT / "safeguard_nn").rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            names = (
                [a.name for a in node.names]
                if isinstance(node, ast.Import)
                else [node.module or ""]
                if isinstance(node, ast.ImportFrom)
                else []
            )
            if "argparse" in names:
                users.append(str(path.relative_to(ROOT)))
    assert not users, f"argparse command lines (use common.options.parse_options): {users}"
