"""Reading the PythonVehicleSimulator reference files of ``../shared/reference/`` (or the file an
environment variable names): a missing file FAILS the calling test, and the cases become float64
tensors with the current as an NED velocity and the state in the package's layout."""

from __future__ import annotations

import functools
import json
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pytest
import torch

from safeguard_nn.vehicles.otter.model import OtterState
from safeguard_nn.vehicles.quaternion import quat_from_euler

F64 = torch.float64
SHARED_REFERENCE = Path(__file__).resolve().parents[2] / "shared" / "reference"


def load_reference(env: str, default: Path, what: str) -> dict[str, Any]:
    """The JSON file of ``$env`` (default ``default``); a missing file FAILS the test."""
    return _read(Path(os.environ.get(env, str(default))), env, what)


@functools.cache
def _read(path: Path, env: str, what: str) -> dict[str, Any]:
    if not path.is_file():
        pytest.fail(
            f"{what} not found: {path} (set ${env} or provide the project's shared directory "
            f"at {SHARED_REFERENCE})",
            pytrace=False,
        )
    with path.open() as fh:
        data: dict[str, Any] = json.load(fh)
    return data


def case_tensors(cases: Sequence[dict[str, Any]], keys: Sequence[str]) -> dict[str, torch.Tensor]:
    """``keys`` of every case as float64 tensors, plus ``current`` (B, 2): the current flows
    towards β, its NED velocity is V_c (cos β, sin β), and ``has_current`` (B,)."""

    def col(key: str) -> torch.Tensor:
        return torch.tensor([case[key] for case in cases], dtype=F64)

    speed = col("current_speed")
    beta = col("current_direction_deg") * (math.pi / 180.0)
    out = {key: col(key) for key in keys}
    out["current"] = torch.stack((speed * torch.cos(beta), speed * torch.sin(beta)), dim=-1)
    out["has_current"] = speed > 0
    return out


def state_of(cases: dict[str, torch.Tensor]) -> torch.Tensor:
    """Plant state x (B, 13) from the reference's Euler pose η and body velocity ν."""
    eta = cases["eta"]
    q = quat_from_euler(eta[:, 3], eta[:, 4], eta[:, 5])
    return OtterState.pack(eta[:, 0:3], q, cases["nu"])
