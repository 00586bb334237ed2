"""Training of the neural saturation a_φ by backpropagation through the closed-loop ODE (§4.3).

:func:`train` is the library function behind ``train.py``: Adam, full batch over all scenarios
per iteration, the learning-rate schedule as phases, TensorBoard logging, atomic checkpoints,
bit-identical resume, and a clean stop on Ctrl-C or on a non-finite loss or gradient.
"""

from __future__ import annotations

import logging
import math
import random
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from safeguard_nn.common.rng import rng_state, set_rng_state
from safeguard_nn.config.build import (
    build_loss_weights,
    build_scenarios,
    build_setup,
    device_of,
    otter_parts,
    randomisation,
)
from safeguard_nn.config.composition import to_yaml
from safeguard_nn.config.schedule import redraw, scenario_schedule
from safeguard_nn.config.schema import TrainConfig
from safeguard_nn.config.validate import validate_config
from safeguard_nn.errors import CheckpointError, ConfigError, SimulationError, TrainingError
from safeguard_nn.geometry.obstacles import entered
from safeguard_nn.saturation.checkpoint import (
    FORMAT,
    load_checkpoint,
    saturation_spec,
    save_checkpoint,
)
from safeguard_nn.saturation.laws import NeuralSaturation
from safeguard_nn.scenarios.currents import random_currents
from safeguard_nn.scoring.loss import LossBreakdown, evaluate_loss
from safeguard_nn.sim.guards import check_metrics, check_trajectory
from safeguard_nn.sim.setup import apply_current
from safeguard_nn.training.distributed import World, join_world
from safeguard_nn.training.tensorboard import TrainLogger
from safeguard_nn.vehicles.trajectory import Trajectory

log = logging.getLogger(__name__)

__all__ = ["TrainResult", "learning_rates", "train"]


@dataclass
class TrainResult:
    """Outcome of :func:`train`.

    Attributes:
        run_dir: folder with the checkpoints and TensorBoard events.
        iterations: number of completed iterations.
        status: "completed" or "interrupted".
        metrics: scalar metrics of the last iteration.
        best_loss: lowest selection loss seen (the weights are in ``best.ckpt``): the total loss,
            or with a redrawn set (``scenario=mixed_train``) the loss of its fixed part.
        wall_s: wall time of the run [s].
        rank: this process's rank under ``torchrun`` (0 otherwise; rank 0 wrote the files).
    """

    run_dir: Path
    iterations: int
    status: str
    metrics: dict[str, float] = field(default_factory=dict)
    best_loss: float = math.inf
    wall_s: float = 0.0
    rank: int = 0


def learning_rates(cfg: TrainConfig) -> list[float]:
    """Per-iteration learning rates from ``optim.phases``, capped by ``optim.max_iterations``."""
    lrs: list[float] = []
    for phase in cfg.optim.phases:
        lrs += [float(phase.lr)] * int(phase.iterations)  # ranges: validate_config
    cap = cfg.optim.max_iterations
    if cap is not None:
        lrs = lrs[: int(cap)]
    return lrs


def _locate_nonfinite(traj: Trajectory) -> str:
    bad = ~torch.isfinite(traj.x.detach()).all(dim=-1)
    if not bool(bad.any()):
        return "the states are finite; the loss or gradient overflowed"
    k, s = (int(i) for i in torch.nonzero(bad)[0])
    return f"first non-finite state in scenario {s} at t = {float(traj.t[k]):.3f} s"


def _guard(
    world: World, it: int, run_dir: Path, check: Callable[..., object], *args: Any, **kw: Any
) -> None:
    """Run a guard of :mod:`safeguard_nn.sim.guards`; its failure on any rank stops the
    training on every rank (:meth:`World.first_failure`)."""
    message, cause = None, None
    try:
        check(*args, **kw)
    except SimulationError as err:
        message, cause = str(err), err
    failure = world.first_failure(message)
    if failure is not None:
        raise TrainingError(
            f"iteration {it}: {failure}; the last good checkpoint is {run_dir / 'last.ckpt'}"
        ) from cause


def _loss_parts(world: World, lb: LossBreakdown, fixed: int) -> dict[str, float]:
    """The loss parts of the whole batch: this rank's sums, summed over the ranks (the
    fractions weighted by each rank's samples); ``fixed``: how many of this rank's scenarios
    belong to the fixed part of a redrawn set (``loss/fixed_part``)."""
    per = lb.per_scenario.detach()
    local = {
        "loss/total": float(lb.total.detach()),
        "loss/cross_track": float(lb.cross_track.detach().sum()),
        "loss/turn_rate": float(lb.turn_rate.detach().sum()),
        "loss/entry": float(lb.entry.detach().sum()),
        "loss/penalised_fraction": float(lb.penalised_fraction),
        "loss/evasive_fraction": float(lb.evasive_fraction),
        "loss/fixed_part": float(per[: max(fixed, 0)].sum()),
    }
    if not world.distributed:
        return local
    n = float(per.numel())  # the fractions' weights: this rank's scenarios (same N everywhere)
    keys = list(local)
    values = [local[k] * n if k.endswith("_fraction") else local[k] for k in keys]
    *sums, total_n = world.sum([*values, n])
    summed = dict(zip(keys, sums, strict=True))
    for k in keys:
        if k.endswith("_fraction"):
            summed[k] /= total_n
    return summed


def _sharded_setup(cfg: TrainConfig, world: World) -> tuple[Any, range, int]:
    """The setup of this rank's share of the scenarios, the share, and the batch size."""
    if not world.distributed:
        setup = build_setup(cfg)
        return setup, range(len(setup.scenarios)), len(setup.scenarios)
    parts = otter_parts(cfg)
    full = build_scenarios(cfg, parts)
    share = world.share(len(full))
    if not len(share):
        raise ConfigError(
            f"{world.size} processes for {len(full)} scenarios: every rank needs one at least"
        )
    return build_setup(cfg, scenarios=full.subset(list(share)), parts=parts), share, len(full)


def train(cfg: TrainConfig, run_dir: str | Path) -> TrainResult:
    """Train a_φ as configured by ``cfg`` (a typed ``conf/train.yaml``:
    :func:`safeguard_nn.config.load_config`), writing to ``run_dir``.

    Writes ``last.ckpt`` (every iteration) and ``best.ckpt`` (lowest loss) atomically, and
    TensorBoard events under ``run_dir/tensorboard``. Resumes from ``cfg.resume`` if set.
    Under ``torchrun`` each process simulates its share of the scenarios, the gradients are
    summed over the processes, and rank 0 alone writes (:mod:`safeguard_nn.training.distributed`).

    Raises:
        ConfigError: invalid configuration (before any work).
        CheckpointError: unusable resume checkpoint.
        TrainingError: non-finite state, loss, gradient or metric, or a failed run-time guard
            (:mod:`safeguard_nn.sim.guards`); the last good checkpoint is kept.
    """
    start_wall = time.perf_counter()
    validate_config(cfg)
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    if cfg.saturation.kind != "neural":
        raise ConfigError(
            f"training needs saturation=neural, got saturation.kind={cfg.saturation.kind!r}"
        )
    lrs = learning_rates(cfg)
    weights = build_loss_weights(cfg)
    seed = int(cfg.seed)
    torch.manual_seed(seed)
    random.seed(seed)
    world = join_world(device_of(cfg))
    try:
        return _train(cfg, run_dir, world, start_wall, lrs, weights)
    finally:
        world.close()


def _train(
    cfg: TrainConfig,
    run_dir: Path,
    world: World,
    start_wall: float,
    lrs: list[float],
    weights: Any,
) -> TrainResult:
    setup, share, batch = _sharded_setup(cfg, world)
    if world.distributed:
        log.info("%s (this is rank %d)", world.describe(batch), world.rank)
    randomised = randomisation(cfg)  # scenario.randomise_current: new currents every iteration
    schedule = scenario_schedule(cfg)  # scenario=mixed_train: new random encounters every iteration
    sat = setup.saturation
    assert isinstance(sat, NeuralSaturation)
    optimizer = torch.optim.Adam(sat.parameters(), lr=lrs[0] if lrs else 1e-3)
    start, best = 0, math.inf
    config_yaml = to_yaml(cfg)
    if cfg.resume:
        state = load_checkpoint(str(cfg.resume))
        if "optimizer" not in state:
            raise CheckpointError(f"{cfg.resume} has no optimizer state: not a training checkpoint")
        stored = {"inputs": "paper", **state["saturation"]}  # before issue 19: the paper's inputs
        if stored != saturation_spec(sat):
            raise CheckpointError(
                f"checkpoint {cfg.resume} holds saturation {state['saturation']}, "
                f"but the config asks for {saturation_spec(sat)}"
            )
        sat.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        set_rng_state(state["rng"])
        start, best = int(state["iteration"]), float(state.get("best_loss", math.inf))
        log.info("resumed from %s at iteration %d", cfg.resume, start)
    tracker = TrainLogger(cfg, run_dir, total=len(lrs), initial=start) if world.is_main else None

    def checkpoint(
        name: str, model: dict[str, Any], iteration: int, metrics: dict[str, float]
    ) -> None:
        if not world.is_main:  # rank 0 writes; every rank holds the same numbers
            return
        save_checkpoint(
            run_dir / name,
            {
                "format": FORMAT,
                "model": model,
                "saturation": saturation_spec(sat),
                "optimizer": optimizer.state_dict(),
                "iteration": iteration,
                "rng": rng_state(),
                "config": config_yaml,
                "metrics": metrics,
                "best_loss": best,
            },
        )

    metrics: dict[str, float] = {}
    seen: set[str] = set()  # guard warnings already logged at WARNING level
    status = "completed"
    it = start
    stepped = False
    try:
        for it in range(start, len(lrs)):
            t0 = time.perf_counter()
            for group in optimizer.param_groups:
                group["lr"] = lrs[it]
            optimizer.zero_grad(set_to_none=True)
            if randomised is not None:  # the whole batch's draw, this rank's rows
                drawn = random_currents(batch, *randomised, it, setup.x0.dtype)
                apply_current(setup, drawn[share.start : share.stop])
            if schedule is not None:
                draw = schedule.draw(it)
                redraw(setup, draw.subset(list(share)) if world.distributed else draw)
            guard_args = (setup.scenarios.obstacles, setup.scenarios.labels, str(cfg.vehicle.name))
            traj, lb = evaluate_loss(setup, weights)
            moving = setup.scenarios.velocity_if_moving
            _guard(
                world,
                it,
                run_dir,
                check_trajectory,
                traj,
                *guard_args,
                seen=seen,
                obstacle_velocity=moving,
            )
            parts = _loss_parts(world, lb, schedule.fixed - share.start if schedule else 0)
            if not math.isfinite(parts["loss/total"]):
                raise TrainingError(
                    f"non-finite loss at iteration {it}: {_locate_nonfinite(traj)}; "
                    f"the last good checkpoint is {run_dir / 'last.ckpt'}"
                )
            lb.total.backward()
            world.sum_gradients(list(sat.parameters()))
            grads = [p.grad for p in sat.parameters() if p.grad is not None]
            grad_norm = float(torch.linalg.vector_norm(torch.stack([g.norm() for g in grads])))
            if not math.isfinite(grad_norm):
                raise TrainingError(
                    f"non-finite gradient at iteration {it} (loss {parts['loss/total']:.6g}); "
                    f"the last good checkpoint is {run_dir / 'last.ckpt'}"
                )
            if cfg.optim.grad_clip is not None:
                torch.nn.utils.clip_grad_norm_(sat.parameters(), float(cfg.optim.grad_clip))
            evaluated = {k: v.detach().clone() for k, v in sat.state_dict().items()}
            stepped = True
            optimizer.step()
            clear = setup.scenarios.clearance(traj.p.detach(), traj.t).min(dim=0).values
            metrics = {
                **{k: v for k, v in parts.items() if k != "loss/fixed_part"},
                "safety/min_clearance_m": world.min(float(clear.min())),
                "safety/entered": world.sum([float(entered(clear).sum())])[0],
                "train/grad_norm": grad_norm,
                "train/lr": lrs[it],
                "train/iteration_s": time.perf_counter() - t0,
            }
            if randomised is not None:
                speeds = setup.scenarios.current.norm(dim=-1)
                mean = float(speeds.mean())
                if world.distributed:
                    mean = world.sum([float(speeds.sum())])[0] / batch
                metrics["scenario/current_mean_speed_mps"] = mean
            _guard(world, it, run_dir, check_metrics, metrics)
            if schedule is not None:  # a redrawn set: select on the part that stays the same
                metrics["loss/fixed_part"] = parts["loss/fixed_part"]
            selection = metrics.get("loss/fixed_part", metrics["loss/total"])
            if selection < best:
                best = selection
                checkpoint("best.ckpt", evaluated, it, metrics)
            checkpoint("last.ckpt", sat.state_dict(), it + 1, metrics)
            stepped = False
            if tracker is not None:
                tracker.log_iteration(it, metrics, traj, setup, sat)
        it = len(lrs)
    except KeyboardInterrupt:
        status = "interrupted"
        if not (run_dir / "last.ckpt").exists() and not stepped:
            checkpoint("last.ckpt", sat.state_dict(), it, metrics)
        log.warning("interrupted: %s holds %d completed iterations", run_dir / "last.ckpt", it)
    finally:
        if tracker is not None:
            tracker.close(metrics, status)
    if status == "completed" and start == len(lrs):
        log.info("nothing to do: the checkpoint already completed %d iterations", start)
    wall = time.perf_counter() - start_wall
    return TrainResult(run_dir, it, status, metrics, best, wall, world.rank)
