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
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from safeguard_nn.assembly.build import (
    OtterParts,
    build_loss_weights,
    build_scenarios,
    build_setup,
    device_of,
    otter_parts,
    randomisation,
)
from safeguard_nn.assembly.schedule import scenario_schedule
from safeguard_nn.config.composition import to_yaml
from safeguard_nn.config.schema import NeuralSaturationConfig, TrainConfig
from safeguard_nn.errors import ConfigError
from safeguard_nn.saturation.laws import NeuralSaturation
from safeguard_nn.sim.guards import check_metrics
from safeguard_nn.training.distributed import World, join_world
from safeguard_nn.training.iteration import (
    Checkpoints,
    backward,
    guard,
    iteration_metrics,
    redraw_batch,
    resume,
    simulated_loss,
)
from safeguard_nn.training.tensorboard import TrainLogger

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
        lrs += [float(phase.lr)] * int(phase.iterations)  # ranges: OptimConfig
    cap = cfg.optim.max_iterations
    if cap is not None:
        lrs = lrs[: int(cap)]
    return lrs


def _sharded_setup(cfg: TrainConfig, world: World, otter: OtterParts) -> tuple[Any, range, int]:
    """The setup of this rank's share of the scenarios, the share, and the batch size."""
    if not world.distributed:
        setup = build_setup(cfg, parts=otter)
        return setup, range(len(setup.scenarios)), len(setup.scenarios)
    full = build_scenarios(cfg, otter)
    share = world.share(len(full))
    if not len(share):
        raise ConfigError(
            f"{world.size} processes for {len(full)} scenarios: every rank needs one at least"
        )
    return build_setup(cfg, scenarios=full.subset(list(share)), parts=otter), share, len(full)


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
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    if not isinstance(cfg.saturation, NeuralSaturationConfig):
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
    otter = otter_parts(cfg)  # one Otter for the run: the setup and every redrawn set
    setup, share, batch = _sharded_setup(cfg, world, otter)
    if world.distributed:
        log.info("%s (this is rank %d)", world.describe(batch), world.rank)
    randomised = randomisation(cfg)  # scenario.randomise_current: new currents every iteration
    # scenario=mixed_train: new random encounters every iteration
    schedule = scenario_schedule(cfg, otter)
    sat = setup.saturation
    assert isinstance(sat, NeuralSaturation)
    optimizer = torch.optim.Adam(sat.parameters(), lr=lrs[0] if lrs else 1e-3)
    start, best = resume(cfg, sat, optimizer) if cfg.resume else (0, math.inf)
    checkpoints = Checkpoints(run_dir, world, sat, optimizer, to_yaml(cfg))
    tracker = TrainLogger(cfg, run_dir, total=len(lrs), initial=start) if world.is_main else None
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
            redraw_batch(setup, it, randomised, schedule, world, share, batch)
            fixed = schedule.fixed - share.start if schedule else 0
            traj, lb, parts = simulated_loss(
                setup, weights, str(cfg.vehicle.name), world, it, run_dir, seen, fixed
            )
            loss = parts["loss/total"]
            grad_norm = backward(lb.total, loss, sat, world, cfg.optim.grad_clip, it, run_dir)
            evaluated = {k: v.detach().clone() for k, v in sat.state_dict().items()}
            stepped = True
            optimizer.step()
            train = {
                "train/grad_norm": grad_norm,
                "train/lr": lrs[it],
                "train/iteration_s": time.perf_counter() - t0,
            }
            metrics = iteration_metrics(
                setup, traj, parts, train, world, batch, randomised is not None
            )
            guard(world, it, run_dir, check_metrics, metrics)
            if schedule is not None:  # a redrawn set: select on the part that stays the same
                metrics["loss/fixed_part"] = parts["loss/fixed_part"]
            selection = metrics.get("loss/fixed_part", metrics["loss/total"])
            if selection < best:
                best = selection
                checkpoints.write("best.ckpt", evaluated, it, metrics, best)
            checkpoints.write("last.ckpt", sat.state_dict(), it + 1, metrics, best)
            stepped = False
            if tracker is not None:
                tracker.log_iteration(it, metrics, traj, setup, sat)
        it = len(lrs)
    except KeyboardInterrupt:
        status = "interrupted"
        if not (run_dir / "last.ckpt").exists() and not stepped:
            checkpoints.write("last.ckpt", sat.state_dict(), it, metrics, best)
        log.warning("interrupted: %s holds %d completed iterations", run_dir / "last.ckpt", it)
    finally:
        if tracker is not None:
            tracker.close(metrics, status)
    if status == "completed" and start == len(lrs):
        log.info("nothing to do: the checkpoint already completed %d iterations", start)
    wall = time.perf_counter() - start_wall
    return TrainResult(run_dir, it, status, metrics, best, wall, world.rank)
