"""Evaluation of a guidance variant on a scenario set: the library function behind ``evaluate.py``.

Variants (config keys as in ``conf/evaluate.yaml``):

- a trained network: ``checkpoint=PATH`` (loaded with ``weights_only=True`` through
  :func:`safeguard_nn.saturation.checkpoint.load_saturation`, its shape checked against
  ``saturation.hidden``/``saturation.activations``);
- tanh(B/a): ``saturation=tanh saturation.a=3.0 checkpoint=null``;
- a freshly initialised network: ``saturation=neural saturation.seed=K checkpoint=null``;
- the SB-MPC baseline: ``guidance=sbmpc`` (σ and the checkpoint unused; docs/sbmpc.md).

Outputs in the run directory, each complete or absent (written to a temporary name in the same
folder and renamed; ``metrics.json`` is written last, so its presence means the run finished):

- ``trajectories.npz``: the arrays listed in :func:`trajectory_arrays` (scenario-first);
- ``metrics.json``: ``{"meta": ..., "scenarios": [...], "summary": {...}}``, see
  :mod:`safeguard_nn.scoring.metrics`;
- ``trajectories.png`` / ``trajectories.pdf``: the trajectories with the obstacles;
- ``tensorboard/``: the summary as scalars (``eval/...``) and the figure.
"""

from __future__ import annotations

import io
import json
import logging
import math
import random
import shutil
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
import torch
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from safeguard_nn.assembly.build import (
    OtterParts,
    build_loss_weights,
    build_saturation,
    build_setup,
    dtype_of,
    otter_parts,
)
from safeguard_nn.common.device import HOST
from safeguard_nn.common.files import atomic_replace_dir, atomic_write_bytes, atomic_write_text
from safeguard_nn.config.guidance_kinds import SbMpcGuidanceConfig
from safeguard_nn.config.schema import EvaluateConfig, NeuralSaturationConfig, TanhSaturationConfig
from safeguard_nn.config.vehicle_kinds import OtterConfig
from safeguard_nn.errors import ConfigError
from safeguard_nn.geometry.plane import angle
from safeguard_nn.plotting.plots import plot_trajectories
from safeguard_nn.saturation.checkpoint import load_saturation
from safeguard_nn.saturation.laws import Saturation, TanhSaturation
from safeguard_nn.scenarios.sets import ScenarioSet
from safeguard_nn.scoring.metrics import (
    RETURN_THRESHOLD_M,
    Array,
    sample_spacing_s,
    scenario_metrics,
    summarize,
)
from safeguard_nn.sim.guards import check_metric_rows, check_trajectory
from safeguard_nn.sim.solve import run_setup
from safeguard_nn.vehicles.trajectory import Trajectory

log = logging.getLogger(__name__)

__all__ = ["EvaluationResult", "build_variant", "evaluate", "plot_evaluation", "trajectory_arrays"]

FILES = ("trajectories.npz", "trajectories.png", "trajectories.pdf", "metrics.json")


@dataclass
class EvaluationResult:
    """Outcome of :func:`evaluate`.

    Attributes:
        run_dir: folder with the outputs.
        variant: what was evaluated, e.g. ``"checkpoint pretrained/paper_otter.ckpt"``.
        status: ``"completed"`` or ``"interrupted"`` (then no output was written).
        metrics: the content of ``metrics.json`` (empty if interrupted).
        files: output name → path of every file written.
        wall_s: wall time [s].
    """

    run_dir: Path
    variant: str
    status: str
    metrics: dict[str, Any] = field(default_factory=dict)
    files: dict[str, Path] = field(default_factory=dict)
    wall_s: float = 0.0


def build_variant(cfg: EvaluateConfig, parts: OtterParts | None = None) -> tuple[Saturation, str]:
    """The σ to evaluate and a one-line description of it (``guidance=sbmpc``: σ unused).

    Raises:
        ConfigError: ``checkpoint`` set together with ``saturation=tanh``.
        CheckpointError: unusable checkpoint or one whose network shape differs from the config.
    """
    ckpt, s = cfg.checkpoint, cfg.saturation
    if isinstance(cfg.guidance, SbMpcGuidanceConfig):  # σ unused: κ does not act under SB-MPC
        return TanhSaturation(1.0).to(dtype_of(cfg)), "SB-MPC (guidance=sbmpc)"
    if ckpt:
        if not isinstance(s, NeuralSaturationConfig):
            raise ConfigError(
                f"checkpoint={ckpt} holds a neural saturation, but saturation.kind={s.kind!r}; "
                "pass checkpoint=null to evaluate saturation=tanh"
            )
        expect = {
            "hidden": [int(h) for h in s.hidden],
            "activations": [str(a) for a in s.activations],
            "inputs": str(s.inputs),
        }
        trained = load_saturation(str(ckpt), expect=expect)
        return trained.to(dtype_of(cfg)), f"checkpoint {ckpt}"
    sat = build_saturation(cfg, parts)
    if isinstance(s, TanhSaturationConfig):
        return sat, f"tanh a={float(s.a):g} m"
    assert isinstance(s, NeuralSaturationConfig)  # the two saturation kinds
    return sat, f"neural seed={int(s.seed)} a_max={float(s.a_max):g} m (fresh weights)"


def _sf(x: torch.Tensor) -> Array:
    """Time-first tensor (N, S, ...) → scenario-first float64 array (S, N, ...)."""
    return np.ascontiguousarray(np.swapaxes(x.detach().to(torch.float64).cpu().numpy(), 0, 1))


def trajectory_arrays(traj: Trajectory, scenarios: ScenarioSet, vehicle: str) -> dict[str, Array]:
    """The arrays of ``trajectories.npz``: scenario-first (S, N, ...), float64, SI, radians.

    Keys: ``t`` (N,) s; ``p`` (S, N, 2) NED m; ``p_ref`` (S, N, 2) the path point p_r(θ) m;
    ``path_course`` (S, N) rad, the path's direction there; ``theta`` (S, N) m; ``heading``,
    ``course`` (S, N) rad; ``course_cmd`` (S, N, 2) the safeguarded course command as unit vectors
    (NED); ``nominal`` (S, N) bool (membership of 𝒩); ``B`` (S, N) m (guidance radius); ``sigma``
    (S, N); ``eps`` (S, N, 2) m (along-track, cross-track); ``turn_rate`` (S, N) rad/s; ``speed``
    (S, N) m/s; ``u`` (S, N, 2) the inputs — Otter: (u₁ N, u₆ N·m); unicycle: (speed over ground
    m/s, course rate rad/s); ``obstacles`` (S, K, 3) (north, east, radius) m with the true radius;
    ``start`` (S, 2) m; ``start_heading`` (S,) rad, the scenario's initial heading (the unicycle's
    ``heading`` at t = 0 is already the safeguarded course); ``surge_force`` (S,) N;
    ``speed_setpoint`` (S,) m/s; ``current`` (S, 2) m/s NED; ``labels`` (S,) str; ``vehicle`` ()
    str; with ``vehicle/actuators=propellers`` also ``shaft_speed`` (S, N, 2) rad/s, the actual (n₁,
    n₂), and ``u`` holds the force and moment the propellers deliver. ``obstacle_velocity`` (S, K,
    2) m/s: each obstacle's constant velocity (zeros: static), so that the disc at t is
    ``obstacles`` + t·``obstacle_velocity``; with moving obstacles also ``threshold`` (S, N), the
    threshold s of κ, and ``infeasible`` (S, N) bool, where no course met it
    (docs/moving_obstacles.md).
    """
    if traj.inputs is not None:
        u = traj.inputs
    else:  # the unicycle's inputs: its speed and its course rate
        u = torch.stack((traj.speed, traj.turn_rate), dim=-1)
    p_ref, tangent = scenarios.path.to(traj.theta.dtype).evaluate(traj.theta.detach())
    sc = scenarios.to(torch.float64)
    arrays = {
        "t": traj.t.detach().to(torch.float64).cpu().numpy(),
        "p": _sf(traj.p),
        "p_ref": _sf(p_ref),
        "path_course": _sf(angle(tangent)),
        "theta": _sf(traj.theta),
        "heading": _sf(traj.heading),
        "course": _sf(traj.course),
        "course_cmd": _sf(traj.course_cmd),
        "nominal": np.ascontiguousarray(np.swapaxes(traj.nominal.cpu().numpy(), 0, 1)),
        "B": _sf(traj.B),
        "sigma": _sf(traj.sigma),
        "eps": _sf(traj.eps),
        "turn_rate": _sf(traj.turn_rate),
        "speed": _sf(traj.speed),
        "u": _sf(u),
        "obstacles": sc.obstacles.numpy(),
        "obstacle_velocity": sc.obstacle_velocity.numpy(),
        "start": sc.start.numpy(),
        "start_heading": sc.heading.numpy(),
        "surge_force": sc.surge_force.numpy(),
        "speed_setpoint": sc.speed.numpy(),
        "current": sc.current.numpy(),
        "labels": np.array(scenarios.labels, dtype=str),
        "vehicle": np.array(vehicle),
    }
    if "shaft_speed" in traj.diagnostics:
        arrays["shaft_speed"] = _sf(traj.diagnostics["shaft_speed"])
    if "threshold" in traj.diagnostics:
        arrays["threshold"] = _sf(traj.diagnostics["threshold"])
        infeasible = traj.diagnostics["infeasible"].detach().cpu().numpy()
        arrays["infeasible"] = np.ascontiguousarray(np.swapaxes(infeasible, 0, 1))
    return arrays


def plot_evaluation(arrays: dict[str, Array], title: str) -> Figure:
    """Trajectories (evasive samples marked) with the obstacles and the reference paths; moving
    obstacles at t = 0 (solid), their centres' tracks (dotted) and their discs at T (dashed)."""
    p = torch.from_numpy(np.swapaxes(arrays["p"], 0, 1))
    nominal = torch.from_numpy(np.swapaxes(arrays["nominal"], 0, 1))
    fig = plot_trajectories(p, torch.from_numpy(arrays["obstacles"]), nominal, title)
    ax = fig.axes[0]
    ref = arrays["p_ref"]
    ax.plot(ref[..., 1].T, ref[..., 0].T, "--", color="0.4", lw=0.6)
    ax.plot(arrays["start"][:, 1], arrays["start"][:, 0], "k.", ms=3)
    w = arrays.get("obstacle_velocity")
    if w is not None and np.any(w):  # moving obstacles: the centres' tracks and the final discs
        c0 = arrays["obstacles"][..., :2]
        c1 = c0 + arrays["t"][-1] * w
        moving = np.any(w != 0, axis=-1)
        for (n0, e0), (n1, e1), r in zip(
            c0[moving], c1[moving], arrays["obstacles"][moving, 2], strict=True
        ):
            ax.plot([e0, e1], [n0, n1], ":", color="tab:red", lw=0.8)
            ax.add_patch(Circle((e1, n1), r, fill=False, ls="--", color="tab:red", lw=0.6))
    return fig


def _figure_bytes(fig: Figure, fmt: str) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt, dpi=150, bbox_inches="tight")
    return buf.getvalue()


def _npz_bytes(arrays: dict[str, Array]) -> bytes:
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)  # type: ignore[arg-type]
    return buf.getvalue()


def _scalars(summary: dict[str, Any]) -> dict[str, float]:
    """Flatten the summary into TensorBoard tags ``eval/<key>[/<stat>]`` (defined values only)."""
    out: dict[str, float] = {}
    for key, value in summary.items():
        items = value.items() if isinstance(value, dict) else [("", value)]
        for stat, v in items:
            if isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v):
                out[f"eval/{key}/{stat}" if stat else f"eval/{key}"] = float(v)
    return out


def _write_tensorboard(run_dir: Path, scalars: dict[str, float], fig: Figure, text: str) -> None:
    from torch.utils.tensorboard import SummaryWriter

    staging = Path(tempfile.mkdtemp(prefix=".tensorboard.", suffix=".tmp", dir=run_dir))
    try:
        writer = SummaryWriter(log_dir=str(staging))
        for tag, value in scalars.items():
            writer.add_scalar(tag, value, 0)
        writer.add_figure("figures/trajectories", fig, 0, close=False)
        writer.add_text("evaluation", text, 0)
        writer.close()
        atomic_replace_dir(staging, run_dir / "tensorboard")
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise


def _remove_outputs(run_dir: Path) -> None:
    """Remove the outputs of :func:`evaluate` from ``run_dir`` (``metrics.json`` first)."""
    for name in ("metrics.json", *FILES):
        (run_dir / name).unlink(missing_ok=True)
    shutil.rmtree(run_dir / "tensorboard", ignore_errors=True)


def _meta(
    cfg: EvaluateConfig,
    variant: str,
    scenario_set: str,
    arrays: dict[str, Array],
    warnings: list[Any],
) -> dict[str, Any]:
    """The ``meta`` block of ``metrics.json``."""
    vehicle = str(cfg.vehicle.name)
    return {
        "variant": variant,
        "vehicle": vehicle,
        "actuators": cfg.vehicle.actuators.kind if isinstance(cfg.vehicle, OtterConfig) else None,
        "scenario_set": scenario_set,
        "samples": int(arrays["t"].shape[0]),
        "horizon_s": float(arrays["t"][-1]),
        "sample_spacing_s": sample_spacing_s(arrays["t"]),
        "return_threshold_m": RETURN_THRESHOLD_M,
        "loss_weights": asdict(cfg.loss),
        "warnings": [w.as_dict() for w in warnings],
    }


def _write_outputs(
    cfg: EvaluateConfig,
    run_dir: Path,
    payload: dict[str, bytes],
    text: str,
    fig: Figure,
    summary: dict[str, Any],
    variant: str,
    title: str,
    arrays: dict[str, Array],
) -> dict[str, Path]:
    """Replace the outputs in ``run_dir`` by this run's: stale files removed, TensorBoard, the
    trajectory files, the animations (``animate``) and ``metrics.json`` last; the animations'
    paths. A failure leaves a partial set, which :func:`evaluate` removes."""
    _remove_outputs(run_dir)  # stale outputs of an earlier run in this folder
    if bool(cfg.logger.tensorboard):
        _write_tensorboard(run_dir, _scalars(summary), fig, f"{variant}\n\n{title}")
    plt.close(fig)
    for name, data in payload.items():
        atomic_write_bytes(run_dir / name, data)
    animated: dict[str, Path] = {}
    if cfg.animate:  # docs/animation.md
        from safeguard_nn.evaluation.animation import animate_evaluation

        animated = animate_evaluation(cfg, arrays, run_dir, variant)
    atomic_write_text(run_dir / "metrics.json", text)
    return animated


def evaluate(cfg: EvaluateConfig, run_dir: str | Path) -> EvaluationResult:
    """Simulate the configured variant on the configured scenarios and write the outputs.

    Args:
        cfg: a typed ``conf/evaluate.yaml`` (:func:`safeguard_nn.config.load_config`).
        run_dir: output folder (created if needed).

    Returns:
        The :class:`EvaluationResult`; on Ctrl-C ``status == "interrupted"``. Every output file
        is complete or absent at any moment; ``metrics.json`` is written last, so a run dir
        with a ``metrics.json`` from this run holds all of this run's outputs. Stale outputs of
        an earlier run in ``run_dir`` are removed just before the new ones are written, and an
        interruption or error while writing removes this run's partial set: the outputs are
        all there or none is (docs/reliability.md).

    Raises:
        ConfigError: invalid configuration or encounter file (before any simulation).
        CheckpointError: unusable checkpoint.
        SimulationError: a run-time guard failed (:mod:`safeguard_nn.sim.guards`); nothing written.
    """
    t0 = time.perf_counter()
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    weights = build_loss_weights(cfg)
    torch.manual_seed(int(cfg.seed))
    random.seed(int(cfg.seed))
    parts = otter_parts(cfg)  # one Otter for the speeds, the floor and the closed loop
    sat, variant = build_variant(cfg, parts)
    vehicle = str(cfg.vehicle.name)
    writing = False
    try:
        setup = build_setup(cfg, saturation=sat, parts=parts)
        log.info(
            "simulating %s on %d scenarios (%s, vehicle %s)",
            variant,
            len(setup.scenarios),
            setup.scenarios.name,
            vehicle,
        )
        with torch.no_grad():
            traj = run_setup(setup).to(HOST)  # scoring, files and figures on the host
        sc = setup.scenarios.to(device=HOST)
        warnings = check_trajectory(
            traj, sc.obstacles, sc.labels, vehicle, obstacle_velocity=sc.velocity_if_moving
        )
        arrays = trajectory_arrays(traj, sc, vehicle)
        rows = scenario_metrics(arrays, weights)
        check_metric_rows(rows)
        summary = summarize(rows)
        meta = _meta(cfg, variant, sc.name, arrays, warnings)
        metrics = {"meta": meta, "scenarios": rows, "summary": summary}
        title = f"{variant} — {sc.name} ({vehicle})"
        fig = plot_evaluation(arrays, title)
        payload = {
            "trajectories.npz": _npz_bytes(arrays),
            "trajectories.png": _figure_bytes(fig, "png"),
            "trajectories.pdf": _figure_bytes(fig, "pdf"),
        }
        text = json.dumps(metrics, indent=1, allow_nan=False) + "\n"
        writing = True
        animated = _write_outputs(cfg, run_dir, payload, text, fig, summary, variant, title, arrays)
    except BaseException as err:
        if writing:  # the outputs are complete or absent: remove this run's partial set
            _remove_outputs(run_dir)
        if not isinstance(err, KeyboardInterrupt):
            raise
        log.warning("interrupted: no evaluation output written to %s", run_dir)
        return EvaluationResult(run_dir, variant, "interrupted", wall_s=time.perf_counter() - t0)
    s = summary
    log.info(
        "%s: total loss %.6g, entered %d/%d, min clearance %s m",
        variant,
        s["loss_sum"]["total"] if s["loss_sum"]["total"] is not None else math.nan,
        s["entered_count"],
        s["scenarios"],
        s["min_clearance_m"]["min"],
    )
    files = {name: run_dir / name for name in FILES} | animated
    if bool(cfg.logger.tensorboard):
        files["tensorboard"] = run_dir / "tensorboard"
    return EvaluationResult(
        run_dir, variant, "completed", metrics, files, wall_s=time.perf_counter() - t0
    )
