"""Sweeps on real engines (the ``sweep`` extra, part of ``dev``): a 2-job multirun through
``hydra/launcher=ray_cluster`` on a local Ray cluster that the test starts and stops (loopback
only), and a 2-trial Optuna study on the loss weights (docs/sweeps.md)."""

from __future__ import annotations

import contextlib
import logging
import math
import os
import re
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path

import pytest
import yaml
from hydra.utils import get_method, instantiate

from safeguard_nn.cli.sweep import (
    RAY_CWD_ENV,
    ReferenceObjective,
    collect_returns,
    ray_worker_setup,
)
from safeguard_nn.config.schema import LossConfig
from safeguard_nn.saturation.checkpoint import load_checkpoint
from tests.hydra_config import ROOT, SHRINK, compose_config, compose_hydra_config

#: The smallest training that still has a loss: the unicycle on the paper's set, 2 s horizon.
TINY = ["vehicle=unicycle", "torch_threads=1", *SHRINK]

RAY_START_TIMEOUT_S = 90.0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class RayHead:
    """A one-node Ray cluster started by ``ray start --head --block`` (its own session)."""

    address: str
    env: dict[str, str]
    cwd: Path
    start_s: float


def _stop(proc: subprocess.Popen[bytes]) -> None:
    """End the cluster that ``proc`` (``ray start --block``) started, and only that one.

    SIGTERM to ``ray start --block`` makes it stop its own Ray processes (about 2 s here); any
    process left in its session after 30 s is killed through the session's process group.
    (``ray stop --force`` would kill every Ray process on the machine, other users' included.)
    """
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(timeout=30)
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(proc.pid, signal.SIGKILL)  # the group of the session that proc leads
    proc.wait(timeout=10)


@pytest.fixture
def ray_head(tmp_path: Path) -> Iterator[RayHead]:
    """Start a local Ray head on 127.0.0.1 with 2 CPUs; stop it afterwards, whatever happens.

    ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0`` keeps Ray on the loopback interface (otherwise it
    replaces 127.0.0.1 by the machine's address and listens on all interfaces); every port is a
    free one, so parallel runs do not collide; a random token (``RAY_AUTH_TOKEN``, Ray's token
    authentication) instead of ``~/.ray/auth_token``; a short temp dir (Ray's socket paths).
    """
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    env.update(
        RAY_AUTH_TOKEN=secrets.token_hex(32),
        RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER="0",
        RAY_USAGE_STATS_ENABLED="0",
        DASHBOARD_METRIC_PORT=str(_free_port()),
        AUTOSCALER_METRIC_PORT=str(_free_port()),
        HYDRA_FULL_ERROR="1",
    )
    ray = Path(sys.executable).with_name("ray")
    assert ray.is_file(), f"{ray} is missing: install the sweep extra (pip install -e '.[dev]')"
    port = _free_port()
    ports = [
        "ray-client-server-port",
        "dashboard-port",
        "dashboard-agent-listen-port",
        "dashboard-agent-grpc-port",
        "runtime-env-agent-port",
        "metrics-export-port",
        "node-manager-port",
        "object-manager-port",
    ]
    temp = Path(tempfile.mkdtemp(prefix="ray", dir="/tmp"))
    cwd = tmp_path / "ray_cwd"
    cwd.mkdir()
    cmd = [
        str(ray),
        "start",
        "--head",
        "--block",
        "--node-ip-address=127.0.0.1",
        f"--port={port}",
        "--num-cpus=2",
        "--include-dashboard=false",
        "--disable-usage-stats",
        f"--temp-dir={temp}",
        "--object-store-memory=100000000",
        *(f"--{name}={_free_port()}" for name in ports),
    ]
    address = f"127.0.0.1:{port}"
    log_path = tmp_path / "ray_start.log"
    t0 = time.perf_counter()
    with log_path.open("wb") as log_file:
        proc = subprocess.Popen(
            cmd,
            cwd=cwd,
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=log_file,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
    try:
        status = ""
        while "CPU" not in status:  # the node has registered its resources
            assert proc.poll() is None, f"ray start exited:\n{log_path.read_text()[-3000:]}"
            assert time.perf_counter() - t0 < RAY_START_TIMEOUT_S, (
                f"Ray not up after {RAY_START_TIMEOUT_S} s:\n{log_path.read_text()[-3000:]}"
            )
            time.sleep(0.5)
            check = subprocess.run(
                [str(ray), "status", f"--address={address}"],
                env=env,
                capture_output=True,
                text=True,
                timeout=60,
            )
            status = check.stdout if check.returncode == 0 else ""
        start_s = time.perf_counter() - t0
        print(f"ray start --head: up after {start_s:.1f} s")
        yield RayHead(address, env, cwd, start_s)
    finally:
        t1 = time.perf_counter()
        _stop(proc)
        print(f"ray head stopped in {time.perf_counter() - t1:.1f} s")
        shutil.rmtree(temp, ignore_errors=True)


def test_ray_cluster_sweep_runs_two_jobs_on_a_local_cluster(
    ray_head: RayHead, tmp_path: Path
) -> None:
    driver = tmp_path / "driver"  # not the directory where ray start ran
    driver.mkdir()
    t0 = time.perf_counter()
    proc = subprocess.run(
        [
            sys.executable,
            str(ROOT / "train.py"),
            "-m",
            "hydra/launcher=ray_cluster",
            f"hydra.launcher.ray.init.address={ray_head.address}",
            "loss=paper",  # c2 weighs the paper's loss (25)-(28)
            "loss.c2=0.1,0.2",
            "optim.max_iterations=1",
            *TINY,
            "hydra.sweep.dir=sweep",  # relative: the driver's working directory
        ],
        cwd=driver,
        env=ray_head.env,
        capture_output=True,
        text=True,
        timeout=400,
    )
    print(f"2-job train.py sweep through Ray: {time.perf_counter() - t0:.1f} s")
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-4000:]
    assert "Ray Launcher is launching 2 jobs" in out
    assert f"Connecting to existing Ray cluster at address: {ray_head.address}" in out
    workers = set(re.findall(r"\(_run_job pid=(\d+)\)", out))
    assert len(workers) == 2, out[-3000:]  # each job ran in its own Ray worker process
    records = collect_returns(driver / "sweep")
    assert [r["job_num"] for r in records] == [0, 1]
    assert not (ray_head.cwd / "sweep").exists()  # ray_worker_setup moved the workers
    assert records[0]["overrides"] != records[1]["overrides"]
    for record, c2 in zip(records, (0.1, 0.2), strict=True):
        assert record["status"] == "completed"
        assert f"loss.c2={c2}" in record["overrides"]
        state = load_checkpoint(Path(record["dir"]) / "best.ckpt")
        assert f"c2: {c2}" in state["config"]
        assert math.isfinite(record["return_value"])
        assert record["return_value"] == pytest.approx(state["best_loss"], rel=1e-12)
    assert records[1]["return_value"] > records[0]["return_value"]  # c2 weighs the turn rate
    assert (driver / "sweep" / "multirun.yaml").is_file()


def _params(overrides: list[str]) -> dict[str, str]:
    return dict(o.split("=", 1) for o in overrides)


def test_optuna_sweep_on_the_loss_weights_returns_the_reference_loss(tmp_path: Path) -> None:
    sweep = tmp_path / "optuna"
    t0 = time.perf_counter()
    proc = subprocess.run(
        [
            sys.executable,
            "train.py",
            "-m",
            "experiment=sweep_loss_weights_optuna",
            "hydra/launcher=basic",  # trials one after the other in this process
            "hydra.sweeper.n_trials=2",
            "hydra.sweeper.n_jobs=1",
            "optim.max_iterations=2",
            "optim.phases.0.lr=0.005",  # the step lowers the loss: best.ckpt is iteration 1's
            *TINY,
            f"hydra.sweep.dir={sweep}",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=400,
        env={**os.environ, "HYDRA_FULL_ERROR": "1"},
    )
    print(f"2-trial Optuna sweep: {time.perf_counter() - t0:.1f} s")
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-4000:]
    assert "Sampler: TPESampler" in out
    records = collect_returns(sweep)
    assert [r["job_num"] for r in records] == [0, 1]
    results = yaml.safe_load((sweep / "optimization_results.yaml").read_text())
    assert results["name"] == "optuna"
    assert set(results["best_params"]) == {"loss.c1", "loss.c2"}
    values = [r["return_value"] for r in records]
    assert all(math.isfinite(v) for v in values)
    assert values[0] != values[1]  # two trials, two models, one yardstick
    assert results["best_value"] == pytest.approx(min(values), rel=1e-12)
    best = _params(records[values.index(min(values))]["overrides"])
    for key, value in results["best_params"].items():
        assert float(best[key]) == pytest.approx(value, rel=1e-12)
    paper = ("c1", "c2", "c3", "turn_rate_unit", "c_entry")
    reference = {**{k: getattr(LossConfig(), k) for k in paper}, "objective": None}
    for record in records:
        params = _params(record["overrides"])
        c1, c2 = float(params["loss.c1"]), float(params["loss.c2"])
        assert 0.5 <= c1 <= 2.0 and 0.1 <= c2 <= 1.0
        assert record["status"] == "completed"
        assert record["reference_weights"] == reference
        state = load_checkpoint(Path(record["dir"]) / "best.ckpt")
        assert state["iteration"] == 1  # weights after one Adam step with this trial's loss
        assert record["best_loss"] == pytest.approx(state["best_loss"], rel=1e-12)
        # The returned value is best.ckpt's loss under the reference weights: the trial's own
        # loss parts of best.ckpt, rescaled from its weights (c1, c2) to the reference ones.
        m = state["metrics"]
        expected = (
            m["loss/cross_track"] * reference["c1"] / c1
            + m["loss/turn_rate"] * reference["c2"] / c2
            + m["loss/entry"]
        )
        assert record["return_value"] == pytest.approx(expected, rel=1e-6)


def test_ray_cluster_launcher_composes_for_both_entry_points() -> None:
    for name in ("train", "evaluate"):
        cfg = compose_hydra_config(name, ["hydra/launcher=ray_cluster"])
        launcher = cfg.hydra.launcher
        assert launcher._target_ == "hydra_plugins.hydra_ray_launcher.ray_launcher.RayLauncher"
        assert launcher.ray.init.address == "auto"
        assert launcher.ray.init.object_store_memory is None
        assert launcher.ray.remote == {"num_cpus": 1, "max_retries": 0}
        hook = launcher.ray.init.runtime_env.worker_process_setup_hook
        assert get_method(hook) is ray_worker_setup
        built = instantiate(launcher)
        assert built.ray_cfg.init.runtime_env.env_vars[RAY_CWD_ENV] == str(ROOT)
    # the plugin's own launcher (a private local Ray per sweep) is there too
    plain = compose_hydra_config("train", ["hydra/launcher=ray"]).hydra.launcher
    assert plain.ray.init.address is None


def test_ray_worker_setup_moves_into_the_driver_directory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    monkeypatch.chdir(ROOT)
    monkeypatch.setenv(RAY_CWD_ENV, str(tmp_path))
    ray_worker_setup()
    assert Path.cwd() == tmp_path
    monkeypatch.setenv(RAY_CWD_ENV, str(tmp_path / "elsewhere"))
    with caplog.at_level(logging.WARNING):
        ray_worker_setup()
    assert Path.cwd() == tmp_path
    assert "is not a directory on this node" in caplog.text
    monkeypatch.delenv(RAY_CWD_ENV)
    ray_worker_setup()
    assert Path.cwd() == tmp_path


def test_optuna_experiment_composes_with_the_default_loss_as_reference() -> None:
    cfg = compose_hydra_config("train", ["experiment=sweep_loss_weights_optuna"])
    assert cfg.hydra.sweeper._target_.endswith("optuna_sweeper.OptunaSweeper")
    assert cfg.hydra.launcher._target_.endswith("joblib_launcher.JoblibLauncher")
    assert cfg.hydra.sweeper.sampler.seed == 0
    assert set(cfg.hydra.sweeper.params) == {"loss.c1", "loss.c2"}
    callback = instantiate(cfg.hydra.callbacks.job_return)
    assert isinstance(callback, ReferenceObjective)
    assert callback.checkpoint == "best.ckpt"
    # the reference weights are conf/loss/paper.yaml's (and the schema's defaults): the
    # reference is the paper's loss (25)-(28), whatever the run minimises
    paper = ("c1", "c2", "c3", "turn_rate_unit", "c_entry")
    expected = {k: getattr(compose_config("train", ["loss=paper"]).loss, k) for k in paper}
    assert asdict(callback.weights) == {**expected, "objective": None}
    assert expected == {k: getattr(LossConfig(), k) for k in paper}
    # any launcher: the experiment sets nothing launcher-specific
    other = compose_hydra_config(
        "train", ["experiment=sweep_loss_weights_optuna", "hydra/launcher=ray_cluster"]
    )
    assert other.hydra.launcher.ray.remote.num_cpus == 1


def test_reference_objective_rejects_bad_weights() -> None:
    with pytest.raises(ValueError, match=r"loss\.c2"):
        ReferenceObjective(loss={"c2": -1.0})
    with pytest.raises(TypeError):
        ReferenceObjective(loss={"c4": 1.0})
