"""``pip install .`` (not editable) into a fresh venv; the console scripts run from another folder.

Two fast checks (shipped checkpoints resolve from any directory; the closing block of a run), then
the install test, marked slow (2 to 3 minutes on the shared 2-core CI machine, most of it the
``quick=true`` safety report): ``bash .ci/test.sh -m slow``.
Nothing is downloaded: the new venv sees
this environment's dependencies through a ``.pth`` file that names a folder of links to this
environment's site-packages *without* the editable safeguard_nn (its finder and dist-info); the
venv is made ``--without-pip`` and pip, run by the venv's interpreter, comes from that folder too,
with ``--no-index --no-deps --no-build-isolation`` (the build backend is this environment's
setuptools). The package is built from a copy of ``pyproject.toml``, ``README.md`` and
``safeguard_nn/``, so that no ``build/`` folder appears in the working tree. The runs are shrunk (2
iterations, short horizons, ``sim.compile=false``) but use every default that matters here: the
packaged configs, the default output folders under the working directory and, for the evaluation,
the default checkpoint ``pretrained/paper_otter.ckpt`` (the copy shipped inside the installed
package: the working directory has no ``pretrained/``), a packaged encounter file
(``scenario=bend``), the packaged Imazu cases (``scenario=imazu``) and every other packaged
scenario kind (composed and built in one process). The default suite checks the wheel's contents
without building it: every data file of the package is package data. Not covered: dependency
resolution and the torch range (the dependencies are this environment's), and a
``safeguard-paper-comparison`` run (minutes; only its script is checked;
``tests/test_paper_comparison.py`` runs the comparison itself).
"""

from __future__ import annotations

import os
import re
import shutil
import site
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest
import tomllib

from safeguard_nn.common.summary import run_summary
from safeguard_nn.errors import CheckpointError
from safeguard_nn.saturation.checkpoint import PRETRAINED_DIR, load_checkpoint, resolve_checkpoint

ROOT = Path(__file__).resolve().parents[1]

#: Shrinks a run to seconds (compile off: the AOT compilation alone would take minutes).
SMALL = ["sim.horizon_s=4.0", "sim.samples=41", "sim.compile=false", "logger.figure_every=0"]


#: Composes ``evaluate`` with each scenario kind named on the command line and builds its set
#: (``file`` needs a user's path and is skipped); prints the kinds that built.
BUILD_EVERY_KIND = """
import sys
from safeguard_nn.assembly.build import build_scenarios
from safeguard_nn.config.composition import compose, to_typed
from safeguard_nn.config.schema import EvaluateConfig
for kind in sys.argv[1:]:
    if kind != "file":
        cfg = to_typed(compose("evaluate", [f"scenario={kind}"]), EvaluateConfig)
        assert build_scenarios(cfg).start.shape[0] > 0, kind
        print(kind)
# the nested actuator kinds and the safeguard kinds come from the package's conf/ too
cfg = to_typed(compose("evaluate", ["vehicle/actuators=propellers"]), EvaluateConfig)
assert type(cfg.vehicle.actuators).__name__ == "PropellerActuatorsConfig"
for option, kind in (("paper", "Paper"), ("unicycle", "Paper"), ("otter_speed", "Otter")):
    vehicle = ["vehicle=unicycle"] if option == "unicycle" else []
    cfg = to_typed(compose("evaluate", [f"safeguard={option}", *vehicle]), EvaluateConfig)
    assert type(cfg.safeguard).__name__ == f"{kind}SafeguardConfig", option
"""


def _editable_leftover(name: str) -> bool:
    """Entries of this environment's site-packages that belong to the editable safeguard_nn."""
    return name.startswith(("__editable__", "safeguard_nn", "safeguard-nn"))


def _deps_dir(tmp: Path) -> Path:
    """A folder of links to this environment's site-packages, the editable install left out."""
    deps = tmp / "deps"
    deps.mkdir()
    for sp in [*site.getsitepackages(), sysconfig.get_paths()["purelib"]]:
        if not Path(sp).is_dir():
            continue
        for entry in Path(sp).iterdir():
            link = deps / entry.name
            if _editable_leftover(entry.name) or link.exists() or entry.suffix == ".pth":
                continue
            link.symlink_to(entry)
    return deps


def _run(cmd: list[str], cwd: Path, env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    proc = subprocess.run(
        cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=600, check=False
    )
    assert proc.returncode == 0, f"{cmd} exited {proc.returncode}:\n{proc.stdout}\n{proc.stderr}"
    return proc


def _run_dir(output: str) -> Path:
    """The folder named by the closing block of a train / evaluate run."""
    found = re.findall(r"Run directory: (.+)", output)
    assert found, f"no 'Run directory:' line in\n{output}"
    return Path(found[-1].strip())


def test_pretrained_paths_resolve_from_any_directory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)  # no pretrained/ here
    shipped = resolve_checkpoint("pretrained/paper_otter.ckpt")
    assert shipped == PRETRAINED_DIR / "paper_otter.ckpt" and shipped.is_file()
    assert load_checkpoint("pretrained/paper_otter.ckpt")["format"]
    # a missing file keeps the name the user wrote, in the error too
    assert resolve_checkpoint("pretrained/nope.ckpt") == Path("pretrained/nope.ckpt")
    with pytest.raises(
        CheckpointError, match=re.escape("checkpoint not found: pretrained/nope.ckpt")
    ):
        load_checkpoint("pretrained/nope.ckpt")
    assert resolve_checkpoint("paper_otter.ckpt") == Path("paper_otter.ckpt")
    # a file that exists as given wins over the shipped one
    (tmp_path / "pretrained").mkdir()
    (tmp_path / "pretrained" / "paper_otter.ckpt").write_bytes(b"")
    assert resolve_checkpoint("pretrained/paper_otter.ckpt") == Path("pretrained/paper_otter.ckpt")


def test_every_data_file_of_the_package_is_package_data() -> None:
    """What the package reads at run time (configs, checkpoints, the Imazu cases) is in the
    wheel: every non-Python file under safeguard_nn/ matches a ``package-data`` glob."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    globs = project["tool"]["setuptools"]["package-data"]["safeguard_nn"]
    pkg = ROOT / "safeguard_nn"
    shipped = {p for g in globs for p in pkg.glob(g) if p.is_file()}
    data = {
        p
        for p in pkg.rglob("*")
        if p.is_file() and p.suffix not in (".py", ".pyc") and "__pycache__" not in p.parts
    }
    assert pkg / "scenarios" / "data" / "imazu.json" in data  # the check sees package data
    assert not data - shipped, sorted(str(p.relative_to(pkg)) for p in data - shipped)


def test_run_summary_names_the_folder_its_files_and_tensorboard(tmp_path: Path) -> None:
    (tmp_path / "tensorboard").mkdir()
    for name in ("best.ckpt", "last.ckpt", "train.log"):
        (tmp_path / name).write_text("")
    lines = run_summary(tmp_path, "train")
    assert lines[0] == f"Run directory: {tmp_path}"
    assert "best.ckpt, last.ckpt, tensorboard/, train.log" in lines[1]
    assert any(f"tensorboard --logdir {tmp_path / 'tensorboard'}" in line for line in lines)
    assert any(f"checkpoint={tmp_path / 'best.ckpt'}" in line for line in lines)
    (tmp_path / "metrics.json").write_text("{}")
    assert f"  metrics: {tmp_path / 'metrics.json'}" in run_summary(tmp_path, "evaluate")


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_wheel_install_and_console_scripts(tmp_path: Path) -> None:
    src = tmp_path / "src"
    src.mkdir()
    shutil.copy2(ROOT / "pyproject.toml", src)
    shutil.copy2(ROOT / "README.md", src)
    shutil.copytree(
        ROOT / "safeguard_nn", src / "safeguard_nn", ignore=shutil.ignore_patterns("__pycache__")
    )

    venv = tmp_path / "venv"
    # --without-pip: Python's bundled setuptools would shadow this environment's (the backend
    # needs setuptools>=77); pip and setuptools come from the linked site-packages
    subprocess.run(
        [sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=300
    )
    py = venv / "bin" / "python"
    purelib = subprocess.run(
        [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    (Path(purelib) / "_safeguard_test_deps.pth").write_text(f"{_deps_dir(tmp_path)}\n")

    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env.update(
        OMP_NUM_THREADS="1", PIP_NO_INPUT="1", PIP_DISABLE_PIP_VERSION_CHECK="1", MPLBACKEND="Agg"
    )
    env["PATH"] = f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    install = _run(
        [str(py), "-m", "pip", "install", "--no-index", "--no-deps", "--no-build-isolation", "."],
        cwd=src,
        env=env,
    )
    pip_output = install.stdout + install.stderr
    assert "deprecat" not in pip_output.lower(), pip_output
    assert "Warning" not in pip_output, pip_output

    work = tmp_path / "elsewhere"  # no conf/, no pretrained/: everything comes from the package
    work.mkdir()
    where = _run(
        [str(py), "-c", "import safeguard_nn; print(safeguard_nn.__file__)"], cwd=work, env=env
    ).stdout.strip()
    assert Path(where).resolve().is_relative_to(Path(purelib).resolve()), where

    bin_ = venv / "bin"
    trained = _run([str(bin_ / "safeguard-train"), "optim.max_iterations=2", *SMALL], work, env)
    out = trained.stdout + trained.stderr
    run_dir = _run_dir(out)
    assert run_dir.is_relative_to(work / "outputs" / "train"), run_dir
    for name in ("best.ckpt", "last.ckpt", "tensorboard", "train.log"):
        assert (run_dir / name).exists(), name
    assert f"tensorboard --logdir {run_dir / 'tensorboard'}" in out
    assert "returning best total loss" in out

    evaluated = _run([str(bin_ / "safeguard-evaluate"), *SMALL], work, env)  # default checkpoint
    out = evaluated.stdout + evaluated.stderr
    eval_dir = _run_dir(out)
    assert eval_dir.is_relative_to(work / "outputs" / "evaluate"), eval_dir
    assert (eval_dir / "metrics.json").is_file()
    assert "otter.ckpt" in (eval_dir / "metrics.json").read_text()
    assert f"metrics: {eval_dir / 'metrics.json'}" in out

    # a scenario whose encounter file the packaged configs name (conf/encounters/bend.yaml)
    bend = _run([str(bin_ / "safeguard-evaluate"), "scenario=bend", *SMALL], work, env)
    assert "file_bend" in (_run_dir(bend.stdout + bend.stderr) / "metrics.json").read_text()

    # the packaged Imazu cases (package data, no benchmarks/ here), on the unicycle
    imazu = ["scenario.cases=[imazu01]", "vehicle=unicycle", "saturation=tanh", "checkpoint=null"]
    run = _run([str(bin_ / "safeguard-evaluate"), "scenario=imazu", *imazu, *SMALL], work, env)
    assert "imazu" in (_run_dir(run.stdout + run.stderr) / "metrics.json").read_text()
    # every packaged scenario kind composes and builds from the installed package
    kinds = sorted(p.stem for p in (ROOT / "safeguard_nn" / "conf" / "scenario").glob("*.yaml"))
    built = _run([str(py), "-c", BUILD_EVERY_KIND, *kinds], work, env).stdout.split()
    assert built == [k for k in kinds if k != "file"], built

    report = _run([str(bin_ / "safeguard-safety-report"), "quick=true", "out=safety"], work, env)
    for name in ("report.json", "report.md"):
        assert (work / "safety" / name).is_file(), name
    assert f"Output folder: {work / 'safety'}" in report.stdout

    exported = _run([str(bin_ / "safeguard-export")], work, env)  # defaults: the shipped model
    assert (work / "guidance.pt").is_file() and (work / "guidance.pt.json").is_file()
    assert "otter.ckpt" in (work / "guidance.pt.json").read_text()
    assert f"Output folder: {work}" in exported.stdout

    for script in ("train", "evaluate", "export", "safety-report", "paper-comparison"):
        assert (bin_ / f"safeguard-{script}").is_file(), script
