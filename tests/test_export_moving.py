"""Export of the moving-obstacle law (``python -m safeguard_nn.export moving=true``).

References: the barrier inequality of docs/moving_obstacles.md, re-derived here: for the
unicycle law (ē = 0) the exported course κ satisfies z_oᵀκ ≥ σ + z_oᵀw / U wherever that
threshold is ≤ 1, and κ = z_o (straight away from the obstacle) where it is not; with w = 0 the
export equals the static export bit for bit.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
import torch
from torch import Tensor

from safeguard_nn.errors import ExportError
from safeguard_nn.export.artifacts import export_guidance
from safeguard_nn.export.function import example_inputs, input_names
from safeguard_nn.guidance.law import GuidanceParameters
from safeguard_nn.saturation.laws import NeuralSaturation, TanhSaturation

F64 = torch.float64


def _inputs(n: int, seed: int) -> dict[str, Tensor]:
    """One straight path North per vehicle, one disc ahead of it moving at w, headings near
    North (the speed over ground U ∈ [1, 3] m/s)."""
    g = torch.Generator().manual_seed(seed)

    def u(lo: float, hi: float, *shape: int) -> Tensor:
        return lo + (hi - lo) * torch.rand(*shape, generator=g, dtype=F64)

    speed = u(1.0, 3.0, n)
    table = torch.zeros(n, 1, 5, dtype=F64)  # one line piece: start 0, origin (0, 0), course 0
    table[:, 0, 0] = -1e9
    obstacles = torch.stack((u(5.0, 30.0, n), u(-6.0, 6.0, n), u(3.0, 8.0, n)), -1).unsqueeze(1)
    velocity = torch.stack((u(-2.0, 2.0, n), u(-2.0, 2.0, n)), -1).unsqueeze(1)
    heading = u(-0.3, 0.3, n)
    return {
        "position": torch.stack((torch.zeros(n, dtype=F64), u(-4.0, 4.0, n)), -1),
        "heading": heading,
        "body_velocity": torch.stack((speed, torch.zeros(n, dtype=F64)), -1),
        "speed": speed,
        "theta": torch.zeros(n, dtype=F64),
        "path": table,
        "obstacles": obstacles,
        "obstacle_velocity": velocity,
    }


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    folder = tmp_path_factory.mktemp("export_moving")
    sat = NeuralSaturation(seed=3, inputs="moving").double()
    params = GuidanceParameters()
    moving = export_guidance(sat, params, "torchscript", folder / "m.pt", moving=True)
    static_sat = NeuralSaturation(seed=3).double()
    static = export_guidance(static_sat, params, "torchscript", folder / "s.pt")
    return moving, static


def _run(path: Path, x: dict[str, Tensor], names: tuple[str, ...]) -> list[Tensor]:
    ts = torch.jit.load(str(path))
    with torch.no_grad():
        return list(ts(*(x[k] for k in names)))


def test_moving_export_meets_the_moving_barrier_condition(exported: tuple[Path, Path]) -> None:
    x = _inputs(2000, seed=5)
    course, _, barrier, sigma = _run(exported[0], x, input_names(True))
    kappa = torch.stack((torch.cos(course), torch.sin(course)), -1)
    d = x["position"] - x["obstacles"][:, 0, :2]
    z_o = d / d.norm(dim=-1, keepdim=True)
    w = x["obstacle_velocity"][:, 0]
    s = sigma + (z_o * w).sum(-1) / x["speed"]  # the threshold, re-derived
    feasible = s <= 1.0
    assert 100 < int(feasible.sum()) < 2000  # both kinds of state occur
    margin = (z_o * kappa).sum(-1) - s
    assert float(margin[feasible].min()) > -1e-9  # z_oᵀκ ≥ s: Ḃ ≤ −U σ(B)
    # no feasible course: κ = z_o, the course of fastest separation
    assert torch.allclose(kappa[~feasible], z_o[~feasible], atol=1e-9)
    # the barrier output is that of the given (current) disc
    b = x["obstacles"][:, 0, 2] - d.norm(dim=-1)
    assert torch.allclose(barrier, b, atol=1e-12)


def test_static_obstacles_export_as_the_static_law(tmp_path: Path) -> None:
    """w = 0: the moving export of tanh(B/a) (which ignores y) gives exactly the outputs of the
    static export: the moving law reduces to eq. (14) for static obstacles."""
    sat, params = TanhSaturation(6.0), GuidanceParameters()
    moving = export_guidance(sat, params, "torchscript", tmp_path / "m.pt", moving=True)
    static = export_guidance(sat, params, "torchscript", tmp_path / "s.pt")
    x = _inputs(500, seed=6)
    x["obstacle_velocity"] = torch.zeros_like(x["obstacle_velocity"])
    for a, b in zip(
        _run(moving, x, input_names(True)), _run(static, x, input_names(False)), strict=True
    ):
        assert torch.equal(a, b)
    x["obstacle_velocity"][:, 0, 0] = -1.5  # an approaching obstacle changes the course
    a = _run(moving, x, input_names(True))[0]
    assert not torch.equal(a, _run(static, x, input_names(False))[0])


def test_sidecar_lists_the_velocity_input(exported: tuple[Path, Path]) -> None:
    spec = json.loads(Path(str(exported[0]) + ".json").read_text())
    assert [i["name"] for i in spec["inputs"]][-1] == "obstacle_velocity"
    assert spec["moving_obstacles"] is True
    static = json.loads(Path(str(exported[1]) + ".json").read_text())
    assert "obstacle_velocity" not in [i["name"] for i in static["inputs"]]


def test_a_moving_network_is_not_exported_as_static(tmp_path: Path) -> None:
    sat = NeuralSaturation(seed=0, inputs="moving").double()
    with pytest.raises(ExportError, match="moving=true"):
        export_guidance(sat, GuidanceParameters(), "torchscript", tmp_path / "x.pt")


def test_example_inputs_shapes() -> None:
    args = example_inputs(batch=3, obstacles=2, moving=True)
    assert len(args) == 8 and tuple(args[-1].shape) == (3, 2, 2)
    assert len(example_inputs()) == 7
    assert math.isfinite(float(args[-1].abs().sum()))
