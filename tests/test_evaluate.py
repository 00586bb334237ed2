"""evaluate.py: variants × vehicles, metrics.json vs trajectories.npz, atomic outputs."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from safeguard_nn.common.files import (
    atomic_open,
    atomic_replace_dir,
    atomic_write_bytes,
    atomic_write_text,
)
from safeguard_nn.errors import CheckpointError, ConfigError
from safeguard_nn.evaluation.evaluator import evaluate
from safeguard_nn.training.trainer import train
from tests.conftest import default_sigint
from tests.hydra_config import ROOT, SHRINK, compose_config

ENCOUNTERS = """\
obstacles: [{center: [20.0, 0.0], radius: 8.5}]
encounters:
  - start: [1.0, -1.0]
    speed: 3.5
    path: {type: line, origin: [1.0, -1.0], heading_deg: 0.0}
  - start: [1.0, 7.0]
    speed: 2.0
    path: {type: line, origin: [1.0, 7.0], heading_deg: 0.0}
  - start: [0.0, 0.0]
    heading_deg: 20.0
    speed: 3.0
    path: {type: waypoints, points: [[0.0, 0.0], [30.0, 0.0], [50.0, 20.0]]}
    obstacles: [{center: [25.0, 1.0], radius: 4.0}]
    current: {speed: 0.4, direction_deg: 45.0}
  - start: [0.0, 0.0]
    surge_force: 150.0
    path: {type: circle, center: [0.0, 40.0], radius: 40.0, clockwise: true}
    obstacles: [{center: [28.3, 11.7], radius: 5.0}, {center: [40.0, 80.0], radius: 3.0}]
  - start: [0.0, 5.0]
    speed: 2.5
    path: {type: line, origin: [0.0, 0.0], heading_deg: 0.0}
    obstacles: [{center: [300.0, 0.0], radius: 3.0}]
"""
SMALL = ["scenario=random_encounters", "scenario.count=3", "scenario.seed=5", *SHRINK]
OUTPUTS = ("metrics.json", "trajectories.npz", "trajectories.png", "trajectories.pdf")
NPZ_SHAPES = {
    "p": (2,),
    "heading": (),
    "course": (),
    "course_cmd": (2,),
    "nominal": (),
    "B": (),
    "u": (2,),
    "eps": (2,),
    "turn_rate": (),
}


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny trained checkpoint: one iteration on two random encounters, 2 s horizon."""
    out = tmp_path_factory.mktemp("ckpt")
    cfg = compose_config(
        "train",
        [*SHRINK, "optim.max_iterations=1", "scenario=random_encounters", "scenario.count=2"],
    )
    train(cfg, out)
    return out / "last.ckpt"


def run_evaluate(args: list[str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "evaluate.py", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "HYDRA_FULL_ERROR": "0", "OMP_NUM_THREADS": "1"},
    )


def check_outputs(run: Path, scenarios: int, variant: str) -> dict[str, Any]:
    """Every output exists, is complete, and has the documented layout; returns metrics.json."""
    metrics = json.loads((run / "metrics.json").read_text())
    assert variant in metrics["meta"]["variant"]
    assert len(metrics["scenarios"]) == metrics["summary"]["scenarios"] == scenarios
    with np.load(run / "trajectories.npz", allow_pickle=False) as z:
        n = z["t"].shape[0]
        for key, tail in NPZ_SHAPES.items():
            assert z[key].shape == (scenarios, n, *tail), key
        assert z["nominal"].dtype == bool
        assert z["obstacles"].shape[0::2] == (scenarios, 3)
        assert z["labels"].shape == (scenarios,)
        assert np.allclose(z["p"][:, 0], z["start"])
    assert (run / "trajectories.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (run / "trajectories.pdf").read_bytes()[:5] == b"%PDF-"
    ea = EventAccumulator(str(run / "tensorboard"))
    ea.Reload()
    assert "figures/trajectories" in ea.Tags()["images"]
    scalars = ea.Tags()["scalars"]
    for tag in ("eval/loss_sum/total", "eval/entered_count", "eval/min_clearance_m/min"):
        assert tag in scalars, tag
    total = metrics["summary"]["loss_sum"]["total"]
    assert ea.Scalars("eval/loss_sum/total")[0].value == pytest.approx(total, rel=1e-6)
    assert not [p.name for p in run.iterdir() if p.name.endswith(".tmp")]
    return metrics


# ---------------------------------------------------------------------------------------------
# metrics.json from trajectories.npz alone: an independent numpy implementation of every metric


def reference_metrics(z: Any, w: dict[str, Any]) -> list[dict[str, Any]]:
    t, p, obs = z["t"], z["p"], z["obstacles"]
    nominal, eps, omega, barrier = z["nominal"], z["eps"], z["turn_rate"], z["B"]
    dt = (t[-1] - t[0]) / (len(t) - 1)
    rows = []
    for s in range(p.shape[0]):
        clear_k = np.full(len(t), np.inf)  # per sample: min over obstacles of |p − c| − r
        for n, e, r in obs[s]:
            clear_k = np.minimum(clear_k, np.hypot(p[s, :, 0] - n, p[s, :, 1] - e) - r)
        evasive = ~nominal[s]
        back = None
        if evasive.any():
            last = max(k for k in range(len(t)) if evasive[k])
            later = [k for k in range(last + 1, len(t)) if abs(eps[s, k, 1]) < 0.5]
            back = float(t[later[0]]) if later else None
        scale = 180.0 / math.pi if w["turn_rate_unit"] == "deg_s" else 1.0
        cross = turn = entry = 0.0
        for k in range(1, len(t)):  # eq. (25) sums over k = 1 … N−1
            if evasive[k]:
                cross += w["c1"] * eps[s, k, 1] ** 2
                om = abs(omega[s, k]) * scale
                if om >= w["c3"]:
                    turn += w["c2"] * (om - w["c3"]) ** 2
            entry += w["c_entry"] * max(0.0, -clear_k[k]) ** 2
        seg = np.diff(p[s], axis=0)
        cpa = int(np.argmin(clear_k))  # the first closest approach
        off = [k for k in range(cpa, len(t)) if abs(eps[s, k, 1]) >= 0.5]
        after_cpa = float(t[cpa]) if not off else None
        if off and off[-1] + 1 < len(t):
            after_cpa = float(t[off[-1] + 1])
        length = sum(math.hypot(a, b) for a, b in seg)
        rows.append(
            {
                "index": s,
                "label": str(z["labels"][s]),
                "min_clearance_m": clear_k.min(),
                "entered": bool(clear_k.min() < 0),
                "max_barrier_m": barrier[s].max(),
                "max_abs_cross_track_m": np.abs(eps[s, :, 1]).max(),
                "evasive_time_s": evasive.sum() * dt,
                "return_time_s": back,
                "max_abs_turn_rate_deg_s": math.degrees(np.abs(omega[s]).max()),
                "path_length_m": length,
                "return_after_cpa_s": after_cpa,
                "extra_path_length_m": length - (z["theta"][s, -1] - z["theta"][s, 0]),
                "loss": {
                    "total": cross + turn + entry,
                    "cross_track": cross,
                    "turn_rate": turn,
                    "entry": entry,
                },
            }
        )
    return rows


def assert_same(expected: Any, actual: Any, where: str = "") -> None:
    if isinstance(expected, dict):
        assert set(expected) <= set(actual), where
        for k, v in expected.items():
            assert_same(v, actual[k], f"{where}.{k}")
    elif expected is None or isinstance(expected, bool | str):
        assert actual == expected, (where, actual, expected)
    else:
        assert actual == pytest.approx(float(expected), rel=1e-9, abs=1e-9), where


@pytest.mark.parametrize("vehicle", ["otter", "unicycle"])
def test_metrics_recomputed_from_npz_equal_metrics_json(tmp_path: Path, vehicle: str) -> None:
    enc = tmp_path / "enc.yaml"
    enc.write_text(ENCOUNTERS)
    cfg = compose_config(
        "evaluate",
        [
            f"vehicle={vehicle}",
            "safeguard=paper",  # the paper's law: the Otter enters in one encounter (a branch)
            "saturation=tanh",
            "saturation.a=4.0",
            "checkpoint=null",
            "scenario=file",
            f"scenario.path={enc}",
            "sim.horizon_s=30.0",
            "sim.samples=151",
            "sim.step_s=0.1",
            "sim.compile=false",
            "logger.tensorboard=false",
        ],
    )
    result = evaluate(cfg, tmp_path / "run")
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert metrics == json.loads(json.dumps(result.metrics))
    w = {k: getattr(cfg.loss, k) for k in ("c1", "c2", "c3", "turn_rate_unit", "c_entry")}
    stored = metrics["meta"]["loss_weights"]  # the whole loss group (the objective's too)
    assert {k: stored[k] for k in w} == w and stored["kind"] == cfg.loss.kind
    with np.load(tmp_path / "run" / "trajectories.npz", allow_pickle=False) as z:
        expected = reference_metrics(z, w)
    for exp, act in zip(expected, metrics["scenarios"], strict=True):
        assert_same(exp, act, f"scenario {exp['index']}")
    # the data exercise every branch: evasion or none, a return, the largest |ε₂| at k = 0
    # (the last, off-path start, which never evades), and (Otter) an entry and a non-entry
    assert all(r["evasive_time_s"] > 0 for r in expected[:-1])
    assert expected[-1]["evasive_time_s"] == 0 and expected[-1]["return_time_s"] is None
    assert expected[-1]["max_abs_cross_track_m"] == pytest.approx(5.0)
    assert any(r["return_time_s"] is not None for r in expected)
    if vehicle == "otter":
        assert {r["entered"] for r in expected} == {True, False}
        assert any(r["loss"]["entry"] > 0 for r in expected)
    summary = metrics["summary"]
    assert summary["entered_count"] == sum(r["entered"] for r in expected)
    assert summary["returned_count"] == sum(r["return_time_s"] is not None for r in expected)
    total = sum(r["loss"]["total"] for r in expected)
    assert summary["loss_sum"]["total"] == pytest.approx(total, rel=1e-12)
    for name in ("min_clearance_m", "path_length_m", "return_time_s", "max_abs_turn_rate_deg_s"):
        values = [r[name] for r in expected if r[name] is not None]
        stats = summary[name]
        assert stats["count"] == len(values)
        assert stats["min"] == pytest.approx(min(values), rel=1e-12)
        assert stats["max"] == pytest.approx(max(values), rel=1e-12)
        assert stats["mean"] == pytest.approx(sum(values) / len(values), rel=1e-12)


# ---------------------------------------------------------------------------------------------
# variants × vehicles


@pytest.mark.parametrize("vehicle", ["otter", "unicycle"])
@pytest.mark.parametrize("variant", ["checkpoint", "tanh", "fresh"])
def test_variants_and_vehicles(
    tmp_path: Path, checkpoint: Path, variant: str, vehicle: str
) -> None:
    overrides = {
        "checkpoint": [f"checkpoint={checkpoint}"],
        "tanh": ["saturation=tanh", "saturation.a=3.0", "checkpoint=null"],
        "fresh": ["saturation=neural", "saturation.seed=3", "checkpoint=null"],
    }[variant]
    cfg = compose_config("evaluate", [*SMALL, f"vehicle={vehicle}", *overrides])
    result = evaluate(cfg, tmp_path)
    assert result.status == "completed"
    expect = {"checkpoint": "checkpoint", "tanh": "tanh a=3", "fresh": "seed=3"}[variant]
    metrics = check_outputs(tmp_path, 3, expect)
    assert metrics["meta"]["vehicle"] == vehicle


def test_evaluate_py_with_checkpoint(tmp_path: Path, checkpoint: Path) -> None:
    proc = run_evaluate([*SMALL, f"checkpoint={checkpoint}", f"hydra.run.dir={tmp_path}"])
    assert proc.returncode == 0, proc.stderr[-3000:]
    check_outputs(tmp_path, 3, f"checkpoint {checkpoint}")


def test_evaluate_py_tanh_unicycle(tmp_path: Path) -> None:
    proc = run_evaluate(
        [
            *SMALL,
            "vehicle=unicycle",
            "saturation=tanh",
            "checkpoint=null",
            f"hydra.run.dir={tmp_path}",
        ]
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    check_outputs(tmp_path, 3, "tanh a=3")


def test_checkpoint_problems_are_clear_errors(tmp_path: Path, checkpoint: Path) -> None:
    shape = ["saturation.hidden=[5,5]", "saturation.activations=[swish,swish]"]
    with pytest.raises(CheckpointError, match=r"saturation\.hidden"):
        evaluate(compose_config("evaluate", [*SMALL, f"checkpoint={checkpoint}", *shape]), tmp_path)
    with pytest.raises(ConfigError, match="checkpoint=null"):
        evaluate(
            compose_config("evaluate", [*SMALL, f"checkpoint={checkpoint}", "saturation=tanh"]),
            tmp_path,
        )
    proc = run_evaluate(
        [*SMALL, f"checkpoint={tmp_path / 'missing.ckpt'}", f"hydra.run.dir={tmp_path}"]
    )
    assert proc.returncode == 2
    assert "ERROR:" in proc.stderr and "not found" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "metrics.json").exists()


# ---------------------------------------------------------------------------------------------
# outputs are complete or absent


def test_atomic_writers(tmp_path: Path) -> None:
    target = tmp_path / "a.txt"
    atomic_write_text(target, "old")
    with pytest.raises(KeyboardInterrupt), atomic_open(target) as f:
        f.write(b"half of the new cont")
        raise KeyboardInterrupt
    assert target.read_text() == "old"
    absent = tmp_path / "b.bin"
    with pytest.raises(RuntimeError), atomic_open(absent) as f:
        f.write(b"x")
        raise RuntimeError("disk full")
    assert not absent.exists()
    atomic_write_bytes(absent, b"\x00\x01")
    assert absent.read_bytes() == b"\x00\x01"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "b.bin"]
    staging, folder = tmp_path / "staging", tmp_path / "folder"
    for content in ("first", "second"):
        staging.mkdir()
        (staging / "f").write_text(content)
        atomic_replace_dir(staging, folder)
        assert (folder / "f").read_text() == content
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "b.bin", "folder"]


@pytest.mark.parametrize("where", ["plot_evaluation", "atomic_write_text"])
def test_interrupted_evaluation_leaves_complete_or_no_outputs(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, where: str
) -> None:
    def interrupt(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(f"safeguard_nn.evaluation.evaluator.{where}", interrupt)
    cfg = compose_config("evaluate", [*SMALL, "saturation=tanh", "checkpoint=null"])
    result = evaluate(cfg, tmp_path)
    assert result.status == "interrupted"
    names = sorted(p.name for p in tmp_path.iterdir())
    assert "metrics.json" not in names
    assert not [n for n in names if n.endswith(".tmp")]
    # interrupted before any output, or at the last file: the outputs are all or nothing
    assert names == []


def test_sigint_during_evaluate_py(tmp_path: Path) -> None:
    """Ctrl-C while simulating: exit status 130, no traceback, no partial output."""
    args = [
        "vehicle=unicycle",
        "scenario=random_encounters",
        "scenario.count=100",
        "saturation=tanh",
        "checkpoint=null",
        "sim.horizon_s=120.0",
        "sim.samples=121",
        "sim.step_s=0.005",
        "sim.compile=false",
        f"hydra.run.dir={tmp_path}",
    ]
    proc = subprocess.Popen(
        [sys.executable, "evaluate.py", *args],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "HYDRA_FULL_ERROR": "0", "OMP_NUM_THREADS": "1"},
        preexec_fn=default_sigint,
    )
    assert proc.stdout is not None
    for line in proc.stdout:  # Hydra logs to stdout
        if "simulating" in line:
            break
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err[-3000:]
    assert "Traceback" not in err
    names = [p.name for p in tmp_path.iterdir()]
    assert not set(OUTPUTS) & set(names)
    assert not [n for n in names if n.endswith(".tmp")]
