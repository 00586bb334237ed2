"""The fused engine's guards around private torch internals (:mod:`safeguard_nn.sim._fused`).

* on a torch version the wrapper rewrite was not tested on, the rewrite is not applied, one
  warning says so, and the fused engine still matches torchdiffeq (eager PyTorch);
* a rewritten wrapper that fails to compile costs the rewrite only: the package is compiled as
  generated and the fused engine runs (torchdiffeq is not called);
* a package whose outputs differ from eager evaluation is caught before it is cached: a
  rewritten one is compiled again as generated; a generated one makes the solver run
  torchdiffeq (a warning);
* :func:`~safeguard_nn.sim._fused.packages.mismatch` on hand-made runners.

Every test compiles into its own cache folder (≈ 10–20 s per package on two cores).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest
import torch
from torch import Tensor, nn
from torch.fx.experimental.proxy_tensor import make_fx
from torchdiffeq import odeint

from safeguard_nn.sim._fused import packages, rk4, wrapper_rewrite
from safeguard_nn.sim._fused import torch_internals as internals
from safeguard_nn.sim._fused.rk4 import FusedRK4

STEP = 0.05


class Toy(nn.Module):
    """A small nonlinear closed loop with concatenations (whose buffers the rewrite turns into
    pointers: 5 handles per stage call, 3 per VJP call) and a matrix product."""

    def __init__(self) -> None:
        super().__init__()
        gen = torch.Generator().manual_seed(3)
        self.A = nn.Parameter(0.3 * torch.randn(4, 4, dtype=torch.float64, generator=gen))

    def forward(self, t: Tensor, x: Tensor) -> Tensor:
        h = torch.cat((x[:, :1] * 2.0, x[:, 1:].sin()), dim=-1)
        return torch.tanh(h @ self.A.T) + torch.cat((h[:, 2:].cos(), x[:, :2] * x[:, 2:]), -1) - x


def _problem() -> tuple[Toy, Tensor, Tensor]:
    x0 = torch.randn(3, 4, dtype=torch.float64, generator=torch.Generator().manual_seed(4))
    return Toy(), x0, torch.linspace(0.0, 1.0, 11, dtype=torch.float64)


def _reference(system: nn.Module, x0: Tensor, t: Tensor) -> Tensor:
    """torchdiffeq's rk4 (eager PyTorch) at the same step."""
    return odeint(system, x0, t, method="rk4", options={"step_size": STEP})


@pytest.fixture
def cache(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> Path:
    monkeypatch.setenv("SAFEGUARD_NN_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(internals, "_noted", set())
    return tmp_path


def _no_torchdiffeq(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*args: object, **kwargs: object) -> Tensor:
        raise AssertionError("the fused solver ran torchdiffeq")

    monkeypatch.setattr(rk4, "odeint", refuse)


def _gate_lines(caplog: pytest.LogCaptureFixture) -> list[str]:
    return [r.getMessage() for r in caplog.records if "rewrite is off" in r.getMessage()]


def test_untested_torch_version_compiles_as_generated_with_one_log_line(
    cache: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    monkeypatch.setattr(internals, "TESTED_TORCH_VERSIONS", ("0.0",))
    rewrites: list[str] = []

    def spy(code: str) -> tuple[str, int]:
        rewrites.append(code)
        return wrapper_rewrite.slim_wrapper(code)

    monkeypatch.setattr(wrapper_rewrite, "slim_wrapper", spy)
    _no_torchdiffeq(monkeypatch)
    system, x0, t = _problem()
    x0 = x0.clone().requires_grad_(True)
    solver = FusedRK4(system, STEP)
    with caplog.at_level("INFO"):
        xs = solver.solve(x0, t)
        grads = torch.autograd.grad((xs**2).sum(), [x0, system.A])  # stage and VJP compiled
        solver.solve(x0.detach(), t)
    assert solver.fallback is None and rewrites == []  # never hooked
    lines = _gate_lines(caplog)
    assert len(lines) == 1 and "torch " + internals.torch_version() in lines[0]
    assert len(list(cache.glob("*.pt2"))) == 2
    ref = _reference(system, x0, t)  # torchdiffeq itself, not through the solver
    ref_grads = torch.autograd.grad((ref**2).sum(), [x0, system.A])
    assert float((xs - ref).detach().abs().max()) < 1e-12
    for g, r in zip(grads, ref_grads, strict=True):
        assert float((g - r).abs().max()) < 1e-10


def test_tested_torch_version_writes_no_gate_line(caplog: pytest.LogCaptureFixture) -> None:
    assert internals.torch_version() in internals.TESTED_TORCH_VERSIONS  # the installed torch
    with caplog.at_level("INFO"):
        assert internals.rewrite_supported()
    assert _gate_lines(caplog) == []


def test_a_failing_rewritten_compile_falls_back_to_the_generated_package(
    cache: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    def broken(code: str) -> tuple[str, int]:
        return code + "\n#error a broken rewrite\n", 1

    monkeypatch.setattr(wrapper_rewrite, "slim_wrapper", broken)
    system, x0, t = _problem()
    with torch.no_grad():
        ref = _reference(system, x0, t)
    _no_torchdiffeq(monkeypatch)
    solver = FusedRK4(system, STEP)
    with caplog.at_level("WARNING"), torch.no_grad():
        xs = solver.solve(x0, t)
    assert solver.fallback is None  # the fused engine runs, with the generated wrapper
    assert "rewritten wrapper failed" in caplog.text
    assert float((xs - ref).abs().max()) < 1e-12
    assert len(list(cache.glob("stage*.pt2"))) == 1


def _perturbing_loads(monkeypatch: pytest.MonkeyPatch, bad: int) -> list[str]:
    """Make the first ``bad`` loaded packages return f(ỹ) · (1 + 1e-7); the loaded paths."""
    real: Callable[[str | Path], internals.Runner] = internals.load_runner
    loads: list[str] = []

    def load(path: str | Path) -> internals.Runner:
        run = real(path)
        loads.append(str(path))
        if len(loads) > bad:
            return run

        def wrong(inputs: list[Tensor]) -> list[Tensor]:
            out = run(inputs)
            return [out[0], out[1] * (1.0 + 1e-7), *out[2:]]

        return wrong

    monkeypatch.setattr(internals, "load_runner", load)
    return loads


def test_a_rewritten_package_that_differs_from_eager_is_compiled_again_as_generated(
    cache: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    loads = _perturbing_loads(monkeypatch, bad=1)
    system, x0, t = _problem()
    with torch.no_grad():
        ref = _reference(system, x0, t)
    _no_torchdiffeq(monkeypatch)
    solver = FusedRK4(system, STEP)
    with caplog.at_level("WARNING"), torch.no_grad():
        xs = solver.solve(x0, t)
    assert solver.fallback is None and len(loads) == 2
    assert "rewritten wrapper differs from eager evaluation" in caplog.text
    # the perturbed runner would be off by ≈ 1e-7 · |f| · h per step
    assert float((xs - ref).abs().max()) < 1e-12
    assert len(list(cache.glob("stage*.pt2"))) == 1


def test_a_generated_package_that_differs_from_eager_is_not_cached_or_used(
    cache: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    monkeypatch.setattr(internals, "TESTED_TORCH_VERSIONS", ("0.0",))  # compiled as generated
    loads = _perturbing_loads(monkeypatch, bad=1)
    system, x0, t = _problem()
    solver = FusedRK4(system, STEP)
    with caplog.at_level("WARNING"), torch.no_grad():
        xs = solver.solve(x0, t)
    assert len(loads) == 1 and solver.fallback is not None
    assert "differs from eager evaluation" in solver.fallback
    assert "torchdiffeq rk4 runs instead" in caplog.text
    assert list(cache.glob("*.pt2")) == []
    with torch.no_grad():
        assert float((xs - _reference(system, x0, t)).abs().max()) < 1e-12


def _graph() -> tuple[torch.fx.GraphModule, list[Tensor]]:
    def f(x: Tensor, w: Tensor) -> tuple[Tensor, Tensor]:
        return (x @ w).sin(), x.sum(0)

    gen = torch.Generator().manual_seed(5)
    args = [torch.randn(5, 3, generator=gen, dtype=torch.float64) for _ in range(2)]
    args[1] = args[1][:3]
    return make_fx(f)(*args), args


def test_mismatch_against_eager_on_hand_made_runners() -> None:
    gm, args = _graph()
    want = [o.clone() for o in gm(*args)]

    def runner(*edit: Callable[[list[Tensor]], list[Tensor]]) -> internals.Runner:
        def run(inputs: list[Tensor]) -> list[Tensor]:
            out = [o.clone() for o in want]
            for e in edit:
                out = e(out)
            return out

        return run

    assert packages.mismatch(runner(), gm, args) is None
    assert packages.mismatch(runner(lambda o: [o[0] + 1e-12, o[1]]), gm, args) is None
    msg = packages.mismatch(runner(lambda o: [o[0], o[1] * (1 + 1e-8)]), gm, args)
    assert msg is not None and msg.startswith("output 1 differs")
    assert str(packages.mismatch(runner(lambda o: o[:1]), gm, args)) == "1 outputs, eager 2"
    assert "(3,)" in str(packages.mismatch(runner(lambda o: [o[0], o[1][:2]]), gm, args))
    nan = runner(lambda o: [o[0].index_fill(0, torch.tensor([1]), float("nan")), o[1]])
    assert "non-finite" in str(packages.mismatch(nan, gm, args))
    assert packages.tolerance(torch.float32) == 1e-4 and packages.tolerance(torch.float64) == 1e-9
