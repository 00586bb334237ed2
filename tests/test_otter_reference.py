"""The Otter model against Fossen's PythonVehicleSimulator (PVS) reference vectors.

The reference file is read from ``$SAFEGUARD_OTTER_REFERENCE`` (default: the project's shared
``../shared/reference/otter_pvs.json``), so any other file in the same format (e.g. held-out
vectors) is checked by the same test. ``$SAFEGUARD_OTTER_PARAMETERS`` likewise points at the
parameter/term file (default ``../shared/reference/otter_parameters.json``). A missing file is a
failure, not a skip.
"""

from __future__ import annotations

from typing import Any

import pytest
import torch

from safeguard_nn.vehicles.otter.matrices import otter_matrices
from safeguard_nn.vehicles.otter.model import Otter, OtterState
from safeguard_nn.vehicles.otter.parameters import OtterParameters
from safeguard_nn.vehicles.quaternion import euler_from_quat, quat_from_euler, quat_rate
from tests.pvs_reference import SHARED_REFERENCE, case_tensors, load_reference, state_of

F64 = torch.float64

NU_DOT_ATOL = 1e-9  # [m/s², rad/s²]
POS_RATE_ATOL = 1e-12  # [m/s]


def _reference() -> dict[str, Any]:
    data = load_reference(
        "SAFEGUARD_OTTER_REFERENCE", SHARED_REFERENCE / "otter_pvs.json", "Otter reference file"
    )
    if not data.get("cases"):
        pytest.fail("Otter reference file has no cases", pytrace=False)
    return data


def _ref_params() -> dict[str, Any]:
    return load_reference(
        "SAFEGUARD_OTTER_PARAMETERS",
        SHARED_REFERENCE / "otter_parameters.json",
        "Otter reference file",
    )


def _cases() -> dict[str, torch.Tensor]:
    """Reference cases as float64 tensors (loaded inside each test so a missing file FAILS)."""
    return case_tensors(_reference()["cases"], ("eta", "nu", "tau", "nu_dot", "eta_dot"))


def _worst(err: torch.Tensor, what: str, atol: float, has_current: torch.Tensor) -> str:
    per_case = err.max(dim=-1).values
    k = int(per_case.argmax())
    bad = int((per_case > atol).sum())
    return (
        f"{what}: {bad}/{len(per_case)} cases exceed {atol:g}; worst case index {k} "
        f"(current: {bool(has_current[k])}) error {float(per_case[k]):.3e}, "
        f"component {int(err[k].argmax())}"
    )


def test_reference_covers_current_cases() -> None:
    """The reference exercises both still water and ocean currents (so both are checked)."""
    cases = _cases()
    assert bool(cases["has_current"].any()) and bool((~cases["has_current"]).any())


def test_nu_dot_matches_pvs_for_every_case() -> None:
    cases = _cases()
    model = Otter(dtype=F64)
    x = state_of(cases)
    current = torch.where(cases["has_current"][:, None], cases["current"], 0.0)
    nu_dot = model.nu_dot(x, cases["tau"], current)
    err = (nu_dot - cases["nu_dot"]).abs()
    assert float(err.max()) <= NU_DOT_ATOL, _worst(err, "nu_dot", NU_DOT_ATOL, cases["has_current"])
    # The still-water path (current_ned=None) must agree on the cases without current.
    still = ~cases["has_current"]
    nu_dot0 = model.nu_dot(x[still], cases["tau"][still], None)
    err0 = (nu_dot0 - cases["nu_dot"][still]).abs()
    msg0 = _worst(err0, "nu_dot (current_ned=None)", NU_DOT_ATOL, still[still])
    assert float(err0.max()) <= NU_DOT_ATOL, msg0


def test_position_rate_matches_pvs_for_every_case() -> None:
    cases = _cases()
    model = Otter(dtype=F64)
    x = state_of(cases)
    rates = model.rates(x, cases["tau"], cases["current"])
    err = (rates[:, OtterState.POS] - cases["eta_dot"][:, 0:3]).abs()
    msg = _worst(err, "position rate", POS_RATE_ATOL, cases["has_current"])
    assert float(err.max()) <= POS_RATE_ATOL, msg
    # The state's ν̇ slot carries the same accelerations as nu_dot().
    assert torch.equal(rates[:, OtterState.NU], model.nu_dot(x, cases["tau"], cases["current"]))


def test_quaternion_rate_consistent_with_pvs_euler_rates() -> None:
    """d/dt of the Euler angles of q(t), with q̇ from quat_rate, equals PVS's T_zyx(φ, θ) ω."""
    cases = _cases()
    eta = cases["eta"]
    q = quat_from_euler(eta[:, 3], eta[:, 4], eta[:, 5])
    q_dot = quat_rate(q, cases["nu"][:, 3:6], 0.0)

    def euler(qq: torch.Tensor) -> torch.Tensor:
        return torch.stack(euler_from_quat(qq), dim=-1)

    _, euler_dot = torch.autograd.functional.jvp(euler, (q,), (q_dot,))
    err = (euler_dot - cases["eta_dot"][:, 3:6]).abs()
    assert float(err.max()) <= 1e-12, _worst(err, "Euler rates", 1e-12, cases["has_current"])


def _rel(a: torch.Tensor, b: Any) -> float:
    bt = torch.as_tensor(b, dtype=F64)
    scale = float(bt.abs().max())
    return float((a.to(F64) - bt).abs().max()) / (scale if scale > 0 else 1.0)


def test_derived_terms_match_reference_parameters() -> None:
    ref_params = _ref_params()
    m = otter_matrices(OtterParameters())
    checks = {
        "M": (m.M, ref_params["M_rigid_body_plus_added"]),
        "MA": (m.MA, ref_params["M_added_MA"]),
        "D": (m.D, ref_params["D_linear_damping"]),
        "G": (m.G, ref_params["G_restoring_on_eta_euler"]),
        "Ig": (m.Ig, ref_params["Ig_about_CO"]),
        "H_rg": (m.H_rg, ref_params["H_rg"]),
        "r_g": (m.r_g, ref_params["r_g_with_payload"]),
        "r_payload": (m.r_payload, ref_params["r_payload"]),
        "draft": (torch.tensor(m.draft, dtype=F64), ref_params["draft_T"]),
        "m_total": (torch.tensor(m.m_total, dtype=F64), ref_params["m_total"]),
        "Cd_2D": (torch.tensor(m.Cd_2D, dtype=F64), ref_params["crossflow"]["Cd_2D_hoerner"]),
        "dx": (torch.tensor(m.crossflow_dx, dtype=F64), ref_params["crossflow"]["dx"]),
        "x_first": (m.crossflow_x[0], ref_params["crossflow"]["x_first"]),
    }
    errors = {name: _rel(ours, ref) for name, (ours, ref) in checks.items()}
    assert max(errors.values()) <= 1e-9, {k: v for k, v in errors.items() if v > 1e-9}
    assert len(m.crossflow_x) == ref_params["crossflow"]["strips"]


def test_physical_defaults_match_reference_parameters() -> None:
    ref_params = _ref_params()
    p = OtterParameters()
    pairs = {
        "g": (p.g, ref_params["g"]),
        "rho_hull": (p.rho, ref_params["rho_hull"]),
        "rho_crossflow": (p.rho_crossflow, ref_params["rho_crossflow"]),
        "L": (p.length, ref_params["L"]),
        "B": (p.beam, ref_params["B"]),
        "B_pont": (p.pontoon_beam, ref_params["B_pont"]),
        "m_hull": (p.m_hull, ref_params["m_hull"]),
        "m_payload": (p.m_payload, ref_params["m_payload"]),
        "nonlinear_yaw": (p.yaw_damping_nonlinear, ref_params["nonlinear_yaw_damping_factor"]),
    }
    for name, (ours, ref) in pairs.items():
        assert ours == pytest.approx(ref, rel=1e-12), name
    assert list(p.r_payload) == pytest.approx(ref_params["r_payload"], rel=1e-12)
