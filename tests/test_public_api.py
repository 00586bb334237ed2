"""The public API: the root's names resolve lazily, and the names outside code relies on stay."""

from __future__ import annotations

import importlib
import pkgutil
import subprocess
import sys

import torch

import safeguard_nn


def test_every_public_name_resolves_to_its_defining_module() -> None:
    assert 15 <= len(safeguard_nn.__all__) <= 30
    assert sorted(safeguard_nn.__all__) == sorted(["__version__", *safeguard_nn._API])
    for name in safeguard_nn.__all__:
        value = getattr(safeguard_nn, name)
        if name != "__version__":
            module = safeguard_nn._API[name]
            assert getattr(importlib.import_module(module), name) is value


def test_import_of_the_root_is_lazy() -> None:
    code = (
        "import sys, safeguard_nn; print(any(m.startswith('safeguard_nn.') for m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_guidance_safeguard_is_the_function_even_after_every_submodule_is_imported() -> None:
    for info in pkgutil.walk_packages(safeguard_nn.__path__, "safeguard_nn."):
        if not info.name.startswith(("safeguard_nn.cli", "safeguard_nn.export.__main__")):
            importlib.import_module(info.name)
    from safeguard_nn import guidance

    z = torch.tensor([[0.0, 1.0]], dtype=torch.float64)
    zeta = torch.tensor([[1.0, 0.0]], dtype=torch.float64)
    # eq. (14) with s = 1 (σ = 1, far outside the obstacle): κ = ζ (the nominal course kept)
    kappa = guidance.safeguard(z, zeta, torch.ones(1, dtype=torch.float64))
    assert callable(guidance.safeguard)
    torch.testing.assert_close(kappa, zeta)
    # s = 0.5 and z = (-0.6, 0.8): zᵀζ < s, so κ = sζ + sgn(zᵀSζ)√(1 − s²)Sζ with Sζ = (0, 1)
    z = torch.tensor([[-0.6, 0.8]], dtype=torch.float64)
    kappa = guidance.safeguard(z, zeta, torch.tensor([0.5], dtype=torch.float64))
    torch.testing.assert_close(kappa, torch.tensor([[0.5, 0.75**0.5]], dtype=torch.float64))


def test_saturations_keep_their_paths() -> None:
    from safeguard_nn.saturation import NeuralSaturation, TanhSaturation

    b = torch.tensor([-1.0, 0.0, 2.0], dtype=torch.float64)
    torch.testing.assert_close(TanhSaturation(2.0)(b, None), torch.tanh(b / 2.0))
    assert isinstance(NeuralSaturation(a_max=10.0), torch.nn.Module)


def test_no_package_attribute_hides_a_submodule() -> None:
    """``pkg.name`` is the submodule ``pkg.name`` wherever one exists (no function shadows it)."""
    for info in pkgutil.walk_packages(safeguard_nn.__path__, "safeguard_nn."):
        if not info.ispkg:
            continue
        package = importlib.import_module(info.name)
        for sub in pkgutil.iter_modules(package.__path__):
            if sub.name.startswith("__"):
                continue
            value = getattr(package, sub.name, None)
            module = importlib.import_module(f"{info.name}.{sub.name}")
            assert value is None or value is module, f"{info.name}.{sub.name} is {value!r}"


def test_both_closed_loops_follow_the_one_protocol() -> None:
    from safeguard_nn.assembly.build import build_setup
    from safeguard_nn.vehicles import ClosedLoop, OtterClosedLoop, UnicycleClosedLoop
    from tests.hydra_config import SHRINK, compose_config

    for vehicle, cls in (("otter", OtterClosedLoop), ("unicycle", UnicycleClosedLoop)):
        setup = build_setup(compose_config("evaluate", [*SHRINK, f"vehicle={vehicle}"]))
        assert isinstance(setup.system, cls)
        assert isinstance(setup.system, ClosedLoop)
