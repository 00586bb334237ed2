"""Checkpoints: atomic writes, and loading that never unpickles anything but plain data.

A checkpoint is a ``dict`` saved with ``torch.save`` and loaded with
``torch.load(path, weights_only=True)``. It holds at least:

- ``format``: ``"safeguard_nn.checkpoint/1"``,
- ``model``: the saturation network's ``state_dict``,
- ``saturation``: its constructor arguments (kind, a_max, hidden, activations),
- ``optimizer``: the optimiser's ``state_dict`` (training checkpoints),
- ``iteration``: number of completed iterations,
- ``rng``: RNG states (``torch`` CPU generator and Python's ``random``),
- ``config``: the resolved run config as a YAML string,
- ``metrics``: the last iteration's scalar metrics.

Paths are resolved by :func:`resolve_checkpoint`: ``pretrained/<name>`` names the checkpoint
shipped inside the package when no such file exists relative to the working directory, so the
defaults (``checkpoint: pretrained/otter.ckpt``) work from any directory.
"""

from __future__ import annotations

import os
import pickle
import zipfile
from pathlib import Path
from typing import Any

import torch

from safeguard_nn.common.files import atomic_open
from safeguard_nn.errors import CheckpointError
from safeguard_nn.saturation.laws import INPUTS, NeuralSaturation

__all__ = [
    "FORMAT",
    "PRETRAINED_DIR",
    "CheckpointError",
    "load_checkpoint",
    "load_saturation",
    "resolve_checkpoint",
    "saturation_spec",
    "save_checkpoint",
]

FORMAT = "safeguard_nn.checkpoint/1"
REQUIRED_KEYS = ("format", "model", "saturation", "iteration")

#: The checkpoints shipped with the package (``safeguard_nn/pretrained``, package data).
PRETRAINED_DIR = Path(__file__).resolve().parents[1] / "pretrained"


def resolve_checkpoint(path: str | os.PathLike[str]) -> Path:
    """The file a checkpoint path names, independent of the working directory for shipped ones.

    A path that exists as given wins (so a local ``pretrained/`` folder, e.g. the repository's,
    is used as before). Otherwise a relative path ``pretrained/<name>`` resolves to the file of
    that name in :data:`PRETRAINED_DIR` if it exists there. Anything else is returned as given,
    so that a missing file is reported under the name the user wrote.
    """
    p = Path(path)
    if p.exists() or p.is_absolute():
        return p
    parts = p.parts
    if len(parts) >= 2 and parts[0] == "pretrained":
        packaged = PRETRAINED_DIR.joinpath(*parts[1:])
        if packaged.is_file():
            return packaged
    return p


def _first_line(err: BaseException) -> str:
    """The first line of an exception's message (its type name if the message is empty)."""
    lines = str(err).splitlines()
    return lines[0] if lines else type(err).__name__


def save_checkpoint(path: str | os.PathLike[str], state: dict[str, Any]) -> None:
    """Write ``state`` to ``path`` atomically (:func:`safeguard_nn.common.files.atomic_open`).

    A reader (or a kill at any moment) sees either the previous complete file or the new one.
    """
    with atomic_open(path) as f:
        torch.save(state, f)


def load_checkpoint(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Load a checkpoint with ``weights_only=True`` and check that it is one of ours.

    Raises:
        CheckpointError: with a clear message if the file is missing, truncated/corrupt, contains
            anything but plain tensors and containers (e.g. a pickle that would run code — it is
            refused and its code is never executed), or is not a safeguard_nn checkpoint.

    ``path`` is resolved with :func:`resolve_checkpoint` (``pretrained/<name>`` works anywhere).
    """
    p = resolve_checkpoint(path)
    if not p.is_file():
        raise CheckpointError(f"checkpoint not found: {p}")
    if p.stat().st_size == 0:
        raise CheckpointError(f"checkpoint {p} is truncated or corrupt: the file is empty")
    try:
        state = torch.load(p, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as err:
        raise CheckpointError(
            f"checkpoint {p} was refused: it contains objects other than tensors and plain "
            f"containers, which safeguard_nn never unpickles ({_first_line(err)})"
        ) from err
    except (RuntimeError, EOFError, zipfile.BadZipFile, OSError, ValueError) as err:
        raise CheckpointError(
            f"checkpoint {p} is truncated or corrupt: {_first_line(err)}"
        ) from err
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        raise CheckpointError(
            f"{p} is not a safeguard_nn checkpoint (expected format {FORMAT!r}, "
            f"got {state.get('format') if isinstance(state, dict) else type(state).__name__!r})"
        )
    missing = [k for k in REQUIRED_KEYS if k not in state]
    if missing:
        raise CheckpointError(f"checkpoint {p} lacks the key(s) {', '.join(missing)}")
    return state


def saturation_spec(sat: NeuralSaturation) -> dict[str, Any]:
    """The constructor arguments a checkpoint stores under ``saturation`` (kind, a_max, ...)."""
    return {
        "kind": "neural",
        "a_max": sat.a_max,
        "a_min_time_s": sat.a_min_time_s,
        "hidden": list(sat.hidden),
        "activations": list(sat.activations),
        "inputs": sat.inputs,
        "floor": sat.floor,
        "output": sat.output,
        "init_a_m": sat.init_a_m,
    }


def load_saturation(
    path: str | os.PathLike[str], expect: dict[str, Any] | None = None
) -> NeuralSaturation:
    """Rebuild the trained :class:`NeuralSaturation` stored in a checkpoint.

    Args:
        path: checkpoint file.
        expect: if given, the network shape the config asks for (``a_max``, ``hidden``,
            ``activations``); a mismatch raises :class:`CheckpointError` naming the field.
    """
    state = load_checkpoint(path)
    spec = state["saturation"]
    inputs = str(spec.get("inputs", "paper"))  # older checkpoints: the paper's 5 inputs
    if expect is not None:
        for key in ("hidden", "activations"):
            if key in expect and list(expect[key]) != list(spec[key]):
                raise CheckpointError(
                    f"checkpoint {path} has saturation.{key}={list(spec[key])}, but the config "
                    f"asks for saturation.{key}={list(expect[key])}"
                )
        if "inputs" in expect and str(expect["inputs"]) != inputs:
            raise CheckpointError(
                f"checkpoint {path} is a network with saturation.inputs={inputs} "
                f"({1 + INPUTS.get(inputs, 0)} inputs), but the config asks for "
                f"saturation.inputs={expect['inputs']}: set saturation.inputs={inputs} "
                "(docs/moving_obstacles.md)"
            )
    sat = NeuralSaturation(
        a_max=float(spec["a_max"]),
        hidden=tuple(spec["hidden"]),
        activations=tuple(spec["activations"]),
        a_min_time_s=float(spec.get("a_min_time_s", 0.0)),  # older checkpoints: the paper's 0
        inputs=inputs,
        floor=str(spec.get("floor", "speed")),  # checkpoints before issue 30: speed, logistic
        output=str(spec.get("output", "logistic")),
        init_a_m=float(spec.get("init_a_m", 2.0)),
    ).to(torch.float64)
    try:
        sat.load_state_dict(state["model"])
    except RuntimeError as err:
        raise CheckpointError(
            f"checkpoint {path}: the network does not fit saturation {spec}: {_first_line(err)}"
        ) from err
    return sat
