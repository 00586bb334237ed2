"""Multi-process training with ``torch.distributed`` (``torchrun --nproc_per_node N train.py``).

The training loss (28) is a sum over scenarios, so its gradient is the sum of the gradients of
any split of the scenario batch. :class:`World` gives each process (rank) one contiguous share
of the scenarios (:meth:`World.share`); the trainer simulates its share, all-reduces (sums) the
gradients and the loss parts, and rank 0 alone writes checkpoints and TensorBoard. Every rank
holds the same weights and optimiser state after each step, so a resume loads one checkpoint
on every rank.

Outside ``torchrun`` (no ``WORLD_SIZE`` in the environment, or 1) :func:`join_world` returns the
single-process world, and every reduction is the identity: a plain ``python train.py`` never
touches ``torch.distributed``. Backends: gloo on the CPU, nccl on CUDA (docs/scaling.md).
"""

from __future__ import annotations

import logging
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import torch
import torch.distributed as dist
from torch import Tensor

from safeguard_nn.common.device import HOST
from safeguard_nn.errors import ConfigError

__all__ = ["World", "join_world", "shares"]

log = logging.getLogger(__name__)


def shares(count: int, size: int) -> list[range]:
    """Contiguous shares of ``count`` scenarios over ``size`` ranks (the first ranks one more
    where ``count`` is not a multiple of ``size``, as ``numpy.array_split``)."""
    base, extra = divmod(int(count), int(size))
    out, lo = [], 0
    for rank in range(int(size)):
        hi = lo + base + (1 if rank < extra else 0)
        out.append(range(lo, hi))
        lo = hi
    return out


@dataclass(frozen=True)
class World:
    """The processes of one training run.

    Attributes:
        rank: this process's rank (0 … size − 1); rank 0 writes checkpoints and TensorBoard.
        size: the number of processes (the world size).
        local_rank: the rank on this machine (the GPU it uses with CUDA).
        backend: "gloo" or "nccl" (None for a single process).
        device: where the reductions' buffers live (the simulation device: nccl reduces only
            CUDA tensors, gloo CPU ones).
    """

    rank: int = 0
    size: int = 1
    local_rank: int = 0
    backend: str | None = None
    device: torch.device = HOST

    @property
    def is_main(self) -> bool:
        """Whether this process writes the run's files (rank 0)."""
        return self.rank == 0

    @property
    def distributed(self) -> bool:
        """Whether there is more than one process."""
        return self.size > 1

    def share(self, count: int) -> range:
        """This rank's scenarios of a batch of ``count`` (indices into the batch)."""
        return shares(count, self.size)[self.rank]

    def describe(self, count: int) -> str:
        """``world size 2: rank 0 simulates scenarios 0–40, rank 1 simulates scenarios 41–80``
        (0-based, inclusive); an empty share reads "nothing"."""
        parts = [
            f"rank {r} simulates " + (f"scenarios {s.start}–{s.stop - 1}" if len(s) else "nothing")
            for r, s in enumerate(shares(count, self.size))
        ]
        return f"world size {self.size}: " + ", ".join(parts)

    def sum(self, values: Sequence[float]) -> list[float]:
        """The sums over the ranks of ``values`` (one all-reduce, float64)."""
        if not self.distributed:
            return [float(v) for v in values]
        buf = torch.tensor([float(v) for v in values], dtype=torch.float64, device=self.device)
        dist.all_reduce(buf, op=dist.ReduceOp.SUM)
        return [float(v) for v in buf.tolist()]

    def min(self, value: float) -> float:
        """The minimum over the ranks of ``value``."""
        if not self.distributed:
            return float(value)
        buf = torch.tensor([float(value)], dtype=torch.float64, device=self.device)
        dist.all_reduce(buf, op=dist.ReduceOp.MIN)
        return float(buf.item())

    def sum_gradients(self, params: Sequence[Tensor]) -> None:
        """Replace every parameter's gradient by its sum over the ranks (in place; one
        all-reduce of the flattened gradients, so every rank steps with the same numbers)."""
        if not self.distributed:
            return
        grads = [p.grad if p.grad is not None else torch.zeros_like(p) for p in params]
        flat = torch.cat([g.reshape(-1) for g in grads])
        dist.all_reduce(flat, op=dist.ReduceOp.SUM)
        lo = 0
        for p, g in zip(params, grads, strict=True):
            n = g.numel()
            p.grad = flat[lo : lo + n].view_as(g).clone()
            lo += n

    def first_failure(self, message: str | None) -> str | None:
        """Agree on a failure: None if no rank failed, else this rank's message or the lowest
        failing rank's number (every rank stops at the same iteration, none waits forever)."""
        if not self.distributed:
            return message
        flag = float(self.size if message is None else self.rank)
        lowest = int(self.min(flag))
        if lowest == self.size:
            return None
        return message if message is not None else f"rank {lowest} failed (see its log)"

    def close(self) -> None:
        """Leave the process group (no-op for a single process)."""
        if self.distributed and dist.is_initialized():
            dist.destroy_process_group()


def join_world(device: torch.device, env: Mapping[str, str] | None = None) -> World:
    """The world of this process: from ``torchrun``'s environment (``WORLD_SIZE``, ``RANK``,
    ``LOCAL_RANK``, ``MASTER_ADDR``/``MASTER_PORT``), joining the process group with gloo on the
    CPU or nccl on CUDA (each process then uses GPU ``LOCAL_RANK``); the single-process world
    without it.

    Raises:
        ConfigError: ``device=cuda:N`` with more than one process (each takes its own GPU).
    """
    env = os.environ if env is None else env
    size = int(env.get("WORLD_SIZE", "1"))
    if size <= 1:
        return World()
    rank, local = int(env.get("RANK", "0")), int(env.get("LOCAL_RANK", "0"))
    backend = "nccl" if device.type == "cuda" else "gloo"
    if device.type == "cuda":
        if device.index is not None:
            raise ConfigError(
                f"device={device} under torchrun: use device=cuda (each process takes GPU "
                "LOCAL_RANK; CUDA_VISIBLE_DEVICES picks the GPUs)"
            )
        torch.cuda.set_device(local)
        device = torch.device(device.type, local)
    if not dist.is_initialized():
        dist.init_process_group(backend=backend)
    return World(rank, size, local, backend, device)
