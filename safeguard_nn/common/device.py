"""Where tensors live: the ``device`` key (``cpu`` | ``cuda`` | ``cuda:N`` | ``auto``) and the host.

One rule for the whole package (docs/scaling.md): scenario sets, closed loops and initial states
are built on the host in float64 and moved to the configured device once, by
:func:`safeguard_nn.assembly.build.build_setup`; every tensor created while simulating follows the
device of the tensors it is computed from (``device=x.device``, ``*_like``); results go back to
the :data:`HOST` only at the edges that need NumPy (files, figures, study tables).
"""

from __future__ import annotations

import torch
from torch import nn

__all__ = ["DEVICES", "HOST", "module_device", "resolve_device"]

#: The values of the ``device`` key (``cuda:N`` picks GPU N).
DEVICES = ("cpu", "cuda", "auto")

#: Where results are converted to NumPy and written (files, figures, tables).
HOST = torch.device("cpu")


def resolve_device(name: str) -> torch.device:
    """The torch device of a ``device`` value.

    ``auto`` is CUDA when ``torch.cuda.is_available()``, else the CPU. ``cuda`` is the current
    GPU (under ``torchrun`` each process sets it to its ``LOCAL_RANK``:
    :mod:`safeguard_nn.training.distributed`).

    Raises:
        ValueError: not one of :data:`DEVICES` / ``cuda:N``, or CUDA asked for on a machine (or
            a torch build) without it.
    """
    text = str(name).strip()
    if text == "auto":
        text = "cuda" if torch.cuda.is_available() else "cpu"
    base = text.split(":", 1)[0]
    if base not in ("cpu", "cuda") or (base == "cpu" and text != "cpu"):
        raise ValueError(f"device must be cpu, cuda, cuda:N or auto, got {name!r}")
    try:
        device = torch.device(text)
    except RuntimeError as err:
        raise ValueError(f"device must be cpu, cuda, cuda:N or auto, got {name!r}") from err
    if device.type == "cuda":
        if not torch.cuda.is_available():
            raise ValueError(
                f"device={name}: torch.cuda.is_available() is False (torch {torch.__version__}, "
                f"built {'with' if torch.backends.cuda.is_built() else 'without'} CUDA); "
                "use device=cpu or device=auto"
            )
        count = torch.cuda.device_count()
        if device.index is not None and device.index >= count:
            raise ValueError(f"device={name}: GPU {device.index} asked for, {count} present")
    return device


def module_device(module: nn.Module) -> torch.device:
    """The device of a module's first parameter or buffer (the host for one with neither)."""
    for tensor in (*module.parameters(), *module.buffers()):
        return tensor.device
    return HOST
