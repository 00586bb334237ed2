"""``benchmarks/gpu_check.py`` (issue 20) on a machine without a GPU: it says plainly that the
CUDA path is unverified, and its CPU side (the agreement check's reference and the fused
engine) runs and agrees (float64)."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path
from types import ModuleType

import pytest
import torch

ROOT = Path(__file__).resolve().parents[1]


def _script() -> ModuleType:
    spec = importlib.util.spec_from_file_location("gpu_check", ROOT / "benchmarks" / "gpu_check.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["gpu_check"] = module
    spec.loader.exec_module(module)
    return module


@pytest.mark.skipif(torch.cuda.is_available(), reason="the statement of a machine without a GPU")
def test_without_a_gpu_it_says_unverified(tmp_path: Path) -> None:
    gpu_check = _script()
    out = tmp_path / "gpu.json"
    assert gpu_check.main(["--out", str(out)]) == 0
    result = json.loads(out.read_text())
    assert result["verified"] is False
    assert result["statement"] == "no CUDA device here: the CUDA path is unverified on a GPU"
    assert gpu_check.main(["--require-gpu"]) == 3


@pytest.mark.slow  # its own compiled graph (81 scenarios): the default suite checks the same
# agreement (fused CPU against eager torchdiffeq: loss and gradient of one training iteration)
# in tests/test_fused_rk4.py::test_otter_fused_matches_torchdiffeq_rk4, and main() above
def test_cpu_side_agrees(tmp_path: Path) -> None:
    gpu_check = _script()
    out = tmp_path / "cpu.json"
    assert gpu_check.main(["--device", "cpu", "--quick", "--skip-timings", "--out", str(out)]) == 0
    agreement = json.loads(out.read_text())["agreement"]
    assert agreement["fused_cpu"]["loss_rel"] <= gpu_check.TOLERANCE
    assert agreement["fused_cpu"]["grad_rel"] <= gpu_check.TOLERANCE
