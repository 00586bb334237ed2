"""The Otter's propellers and control allocation against Fossen's PythonVehicleSimulator (PVS).

The reference file is read from ``$SAFEGUARD_OTTER_ACTUATOR_REFERENCE`` (default: the project's
shared ``../shared/reference/otter_pvs_actuators.json``), so any other file in the same format
(e.g. held-out vectors) is checked by the same tests. A missing file, or one without cases, is a
failure, not a skip.

The file holds PVS ``otter.dynamics`` derivatives (ν̇ of the 6-DOF plant driven by the propeller
force τ(n), and the shaft-speed lag ṅ = (n_c − sat(n)) / T_n) and PVS ``controlAllocation``
outputs n_c(τ_X, τ_N), i.e. the package's ``pvs`` allocation.
"""

from __future__ import annotations

from typing import Any

import pytest
import torch

from safeguard_nn.vehicles.otter.allocation import ThrustAllocation
from safeguard_nn.vehicles.otter.autopilot import max_yaw_moment
from safeguard_nn.vehicles.otter.model import Otter
from safeguard_nn.vehicles.otter.parameters import OtterParameters
from safeguard_nn.vehicles.otter.propellers import PropellerParameters, Propellers
from tests.pvs_reference import SHARED_REFERENCE, case_tensors, load_reference, state_of

F64 = torch.float64
ENV = "SAFEGUARD_OTTER_ACTUATOR_REFERENCE"
DEFAULT_FILE = SHARED_REFERENCE / "otter_pvs_actuators.json"

ATOL = 1e-9  # [m/s², rad/s², rad/s] absolute, all derivatives and commands
PARAM_RTOL = 1e-12  # [-] relative, resolved parameters
PARAMETER_KEYS = ("T_n", "k_pos", "k_neg", "n_max", "n_min", "l1", "l2")


def _reference() -> dict[str, Any]:
    """The reference data (from ``$ENV`` or the shared default); no cases FAILS the test."""
    data = load_reference(ENV, DEFAULT_FILE, "Otter actuator reference file")
    if not data.get("cases"):
        pytest.fail("Otter actuator reference file has no cases", pytrace=False)
    for key in ("source", "frame", "notes", "parameters", "current"):
        if key not in data:
            pytest.fail(f"Otter actuator reference file lacks the key {key!r}", pytrace=False)
    return data


def _cases() -> dict[str, torch.Tensor]:
    """The dynamics cases as float64 tensors (loaded inside each test so a missing file FAILS)."""
    keys = ("eta", "nu", "n_actual", "n_command", "nu_dot", "n_dot")
    return case_tensors(_reference()["cases"], keys)


def _allocation() -> dict[str, torch.Tensor]:
    """The ``controlAllocation`` vectors as float64 tensors; none FAILS the calling test."""
    a = _reference().get("allocation")
    if not a:
        pytest.fail("Otter actuator reference file has no allocation vectors", pytrace=False)
    return {
        "tau_X": torch.tensor([v["tau_X"] for v in a], dtype=F64),
        "tau_N": torch.tensor([v["tau_N"] for v in a], dtype=F64),
        "n": torch.tensor([v["n"] for v in a], dtype=F64),
    }


def _beyond_limits(n: torch.Tensor, params: dict[str, Any]) -> torch.Tensor:
    """Per case (B,): whether a shaft speed of n (B, 2) lies outside [n_min, n_max] of the file."""
    return ((n > float(params["n_max"])) | (n < float(params["n_min"]))).any(dim=-1)


def _worst(err: torch.Tensor, what: str, atol: float, flag: torch.Tensor, flag_name: str) -> str:
    """Failure message: how many rows of ``err`` (B, K) exceed ``atol`` and the worst one."""
    per_case = err.max(dim=-1).values
    k = int(per_case.argmax())
    bad = int((per_case > atol).sum())
    return (
        f"{what}: {bad}/{len(per_case)} cases exceed {atol:g}; worst case index {k} "
        f"({flag_name}: {bool(flag[k])}) error {float(per_case[k]):.3e}, "
        f"component {int(err[k].argmax())}"
    )


def test_reference_covers_current_and_clipping_cases() -> None:
    """The file exercises still water and currents, shaft speeds within and beyond the limits,
    and allocation demands needing both signs of thrust (so every path below is checked)."""
    data = _reference()
    cases = _cases()
    beyond = _beyond_limits(cases["n_actual"], data["parameters"])
    assert bool(cases["has_current"].any()), "no case with an ocean current"
    assert bool((~cases["has_current"]).any()), "no still-water case"
    assert bool(beyond.any()), "no case with n_actual beyond [n_min, n_max] (clipping untested)"
    assert bool((~beyond).any()), "no case with n_actual within [n_min, n_max]"
    n = _allocation()["n"]
    assert bool((n > 0).any()) and bool((n < 0).any()), "allocation lacks one thrust sign"


def _file_propellers() -> Propellers:
    """The propellers of the file's own ``parameters`` (so a file of the same model with other
    values is checked on its own terms; that the defaults are these values is a separate test)."""
    params = _reference().get("parameters") or {}
    keys = ("T_n", "k_pos", "k_neg", "n_max", "n_min", "l1", "l2")
    given = {k: float(params[k]) for k in keys if k in params}
    return Propellers(params=PropellerParameters(**given))  # absent: the package's defaults


def test_nu_dot_matches_pvs_for_every_case() -> None:
    """ν̇ = Otter.nu_dot(x, τ(n_actual), V_c) with τ = (T₁+T₂, 0, 0, 0, 0, −l₁T₁ − l₂T₂) and
    Tᵢ = k(n̄ᵢ) n̄ᵢ|n̄ᵢ| of the clipped shaft speeds n̄ (PVS ``otter.dynamics``)."""
    cases = _cases()
    model = Otter(dtype=F64)
    prop = _file_propellers()
    x = state_of(cases)
    tau = prop.force(cases["n_actual"])
    nu_dot = model.nu_dot(x, tau, cases["current"])
    err = (nu_dot - cases["nu_dot"]).abs()
    msg = _worst(err, "nu_dot", ATOL, cases["has_current"], "current")
    assert float(err.max()) <= ATOL, msg
    # The still-water path (current_ned=None) must agree on the cases without current.
    still = ~cases["has_current"]
    nu_dot0 = model.nu_dot(x[still], tau[still], None)
    err0 = (nu_dot0 - cases["nu_dot"][still]).abs()
    msg0 = _worst(err0, "nu_dot (current_ned=None)", ATOL, still[still], "current")
    assert float(err0.max()) <= ATOL, msg0


def test_shaft_rate_matches_pvs_for_every_case() -> None:
    """ṅ = (n_c − sat(n, n_min, n_max)) / T_n (PVS ``otter.dynamics``, forward Euler with h=1)."""
    data = _reference()
    cases = _cases()
    prop = _file_propellers()
    n_dot = prop.shaft_rate(cases["n_actual"], cases["n_command"])
    err = (n_dot - cases["n_dot"]).abs()
    beyond = _beyond_limits(cases["n_actual"], data["parameters"])
    msg = _worst(err, "n_dot", ATOL, beyond, "n_actual beyond limits")
    assert float(err.max()) <= ATOL, msg


def test_pvs_allocation_matches_control_allocation() -> None:
    """n_c = sgn(u) √|u|, u = B⁻¹ (τ_X, τ_N), B = k_pos [[1, 1], [−l₁, −l₂]] (PVS
    ``controlAllocation``) for every reference vector, with ``mode="pvs"``."""
    data = _reference()
    alloc = _allocation()
    allocator = ThrustAllocation(_file_propellers(), mode="pvs")
    n_c = allocator.shaft_commands(alloc["tau_X"], alloc["tau_N"])
    assert n_c.dtype == F64
    err = (n_c - alloc["n"]).abs()
    beyond = _beyond_limits(alloc["n"], data["parameters"])
    msg = _worst(err, "pvs allocation", ATOL, beyond, "n beyond limits")
    assert float(err.max()) <= ATOL, msg


def test_default_propeller_parameters_match_reference() -> None:
    """The package's default PropellerParameters, resolved by Propellers() (limits from the
    bollard pulls, lever arms ∓pontoon_y), equal the file's ``parameters``."""
    ref = _reference()["parameters"]
    prop = Propellers()
    for key in PARAMETER_KEYS:
        ours = float(getattr(prop, key))
        assert ours == pytest.approx(float(ref[key]), rel=PARAM_RTOL, abs=0.0), (
            f"{key}: ours {ours!r}, reference {ref[key]!r}"
        )


def test_limits_consistent_with_bollard_pulls_and_autopilot() -> None:
    """T_max = ½ F_fwd g, T_min = −½ F_rev g (each propeller half the bollard pull) and
    max |N| = l₂ T_max − l₁ |T_min| equals the course autopilot's u₆_max (max_yaw_moment())."""
    _reference()  # the file's absence fails this test as well
    v = OtterParameters()
    prop = Propellers()
    assert prop.max_thrust == pytest.approx(0.5 * v.bollard_pull_fwd * v.g, rel=PARAM_RTOL)
    assert prop.min_thrust == pytest.approx(-0.5 * v.bollard_pull_rev * v.g, rel=PARAM_RTOL)
    assert prop.k_pos * prop.n_max**2 == pytest.approx(prop.max_thrust, rel=PARAM_RTOL)
    assert -prop.k_neg * prop.n_min**2 == pytest.approx(prop.min_thrust, rel=PARAM_RTOL)
    by_hand = v.pontoon_y * 0.5 * (v.bollard_pull_fwd + v.bollard_pull_rev) * v.g
    assert prop.max_yaw_moment == pytest.approx(by_hand, rel=PARAM_RTOL)
    assert prop.max_yaw_moment == pytest.approx(max_yaw_moment(), rel=PARAM_RTOL)
