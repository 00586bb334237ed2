"""Constant model terms of the Otter USV derived from :class:`OtterParameters`.

Everything is computed in float64 with Fossen's textbook names (Fossen 2021, Handbook of Marine
Craft Hydrodynamics and Motion Control, 2nd ed.), in the way PythonVehicleSimulator's
``vehicles/otter.py`` (2024-03) derives them, so that the model reproduces that reference:

* rigid-body inertia MRB = H(r_g)ᵀ diag(m I₃, I_g) H(r_g) about CO (Ch. 3, system transformation
  matrix H(r) of Hmtrx), with the combined CG r_g = (m r_g,hull + m_p r_p) / (m + m_p);
* added mass MA = −diag(X_u̇, Y_v̇, Z_ẇ, K_ṗ, M_q̇, N_ṙ) from "best practice" ratios (Ch. 6);
* system inertia M = MRB + MA and its inverse;
* restoring matrix G = H(r_LCF)ᵀ G_CF H(r_LCF) from waterplane areas and metacentric heights of the
  two pontoons (Ch. 4, hydrostatics of surface vessels; KB by Morrish's formula);
* linear damping D = −diag(X_u, Y_v, Z_w, K_p, M_q, N_r) from the maximum speed at full thrust,
  time constants and relative damping ratios of the heave/roll/pitch modes (Ch. 6);
* cross-flow drag strip positions and Hoerner's 2-D drag coefficient (Ch. 6, strip theory).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import NamedTuple

import torch
from torch import Tensor

from safeguard_nn.vehicles.otter.parameters import OtterParameters

__all__ = ["HOERNER_CD_2D", "Hmtrx", "OtterMatrices", "Smtrx", "hoerner_cd", "otter_matrices"]

_F64 = torch.float64

#: Hoerner's 2-D cross-flow drag coefficient C_D versus B / (2T) for a rectangular-ish section
#: (Hoerner 1965, digitised in Fossen's MSS/PVS ``Hoerner``): pairs (B/2T [-], C_D [-]).
HOERNER_CD_2D: tuple[tuple[float, float], ...] = (
    (0.0109, 1.9661),
    (0.1766, 1.9657),
    (0.3530, 1.8976),
    (0.4519, 1.7872),
    (0.4728, 1.5837),
    (0.4929, 1.2786),
    (0.4933, 1.2108),
    (0.5585, 1.0836),
    (0.6464, 0.9986),
    (0.8336, 0.8796),
    (0.9880, 0.8284),
    (1.3081, 0.7599),
    (1.6392, 0.6914),
    (1.8600, 0.6571),
    (2.3129, 0.6307),
    (2.6000, 0.5962),
    (3.0088, 0.5868),
    (3.4508, 0.5859),
    (3.7379, 0.5599),
    (4.0031, 0.5593),
)


def hoerner_cd(beam: float, draft: float) -> float:
    """2-D cross-flow drag coefficient of a section of width ``beam`` and ``draft`` [m] [-].

    Piecewise-linear interpolation of :data:`HOERNER_CD_2D` in B / (2T), held constant outside the
    table (as ``numpy.interp``).
    """
    ratio = beam / (2.0 * draft)
    table = HOERNER_CD_2D
    if ratio <= table[0][0]:
        return table[0][1]
    for (x0, y0), (x1, y1) in itertools.pairwise(table):
        if ratio <= x1:
            return y0 + (ratio - x0) * (y1 - y0) / (x1 - x0)
    return table[-1][1]


def Smtrx(a: Tensor) -> Tensor:
    """Skew-symmetric matrix S(a) (..., 3, 3) with S(a) b = a × b (Fossen 2021, Ch. 3)."""
    z = torch.zeros_like(a[..., 0])
    a1, a2, a3 = a.unbind(-1)
    return torch.stack(
        (
            torch.stack((z, -a3, a2), dim=-1),
            torch.stack((a3, z, -a1), dim=-1),
            torch.stack((-a2, a1, z), dim=-1),
        ),
        dim=-2,
    )


def Hmtrx(r: Tensor) -> Tensor:
    """System transformation matrix H(r) = [[I₃, S(r)ᵀ], [0, I₃]] (6, 6) (Fossen 2021, Ch. 3).

    For r = r_g (CO → CG): M_CO = H(r_g)ᵀ M_CG H(r_g).
    """
    H = torch.eye(6, dtype=r.dtype)
    H[0:3, 3:6] = Smtrx(r).transpose(-1, -2)
    return H


@dataclass(frozen=True)
class OtterMatrices:
    """Derived constant terms of the Otter model (float64 tensors, SI units).

    Attributes:
        m_total: Total mass m + m_p [kg].
        r_g: Combined centre of gravity w.r.t. CO (3,) [m].
        r_payload: Payload position r_p (3,) [m].
        Ig: Inertia dyadic I_g (3, 3) [kg m²] as PVS forms it: m diag(R44², R55², R66²)
            − m S(r_g)² − m_p S(r_p)² (the hull term is shifted with the *combined* CG r_g).
        H_rg: H(r_g) (6, 6) [-, m].
        MRB: Rigid-body inertia about CO (6, 6) [kg, kg m, kg m²].
        MA: Added mass (6, 6), diagonal, positive [kg, kg m²].
        M: System inertia MRB + MA (6, 6).
        M_inv: Inverse of M (6, 6).
        D: Linear damping (6, 6), diagonal, positive [N s/m, N m s/rad].
        G: Restoring matrix about CO acting on η = (n, e, d, φ, θ, ψ) (6, 6) [N/m, N, N m/rad].
        nabla: Displaced volume ∇ = m_total / ρ [m³].
        draft: Draft T = ∇ / (2 C_b B_pont L) [m].
        GM_T: Transverse metacentric height [m].
        GM_L: Longitudinal metacentric height [m].
        natural_frequencies: (ω3, ω4, ω5) of heave, roll and pitch [rad/s].
        Cd_2D: Hoerner's 2-D cross-flow drag coefficient of a pontoon section [-].
        crossflow_x: Strip positions x_i (n,) [m].
        crossflow_dx: Strip width dx [m].
        payload_weight: m_p g [N].
    """

    m_total: float
    r_g: Tensor
    r_payload: Tensor
    Ig: Tensor
    H_rg: Tensor
    MRB: Tensor
    MA: Tensor
    M: Tensor
    M_inv: Tensor
    D: Tensor
    G: Tensor
    nabla: float
    draft: float
    GM_T: float
    GM_L: float
    natural_frequencies: tuple[float, float, float]
    Cd_2D: float
    crossflow_x: Tensor
    crossflow_dx: float
    payload_weight: float


class _RigidBody(NamedTuple):
    m_total: float
    r_g: Tensor
    r_payload: Tensor
    Ig: Tensor
    H_rg: Tensor
    MRB: Tensor


class _Hydrostatics(NamedTuple):
    nabla: float
    draft: float
    GM_T: float
    GM_L: float
    stiffness: tuple[float, float, float]  # G33, G44, G55
    G: Tensor


def _rigid_body(p: OtterParameters) -> _RigidBody:
    """Mass properties of hull + payload (Fossen 2021, Ch. 3): CG, inertia dyadic, M_RB."""
    m, mp = p.m_hull, p.m_payload
    m_total = m + mp
    L = p.length
    rg_hull = torch.tensor(p.r_cg_hull, dtype=_F64)
    rp = torch.tensor(p.r_payload, dtype=_F64)
    r_g = (m * rg_hull + mp * rp) / m_total
    S_rg, S_rp = Smtrx(r_g), Smtrx(rp)
    R44, R55, R66 = p.gyration_roll * p.beam, p.gyration_pitch * L, p.gyration_yaw * L
    Ig_cg = m * torch.diag(torch.tensor([R44**2, R55**2, R66**2], dtype=_F64))
    Ig = Ig_cg - m * S_rg @ S_rg - mp * S_rp @ S_rp
    H_rg = Hmtrx(r_g)
    MRB_cg = torch.zeros(6, 6, dtype=_F64)
    MRB_cg[0:3, 0:3] = m_total * torch.eye(3, dtype=_F64)
    MRB_cg[3:6, 3:6] = Ig
    return _RigidBody(m_total, r_g, rp, Ig, H_rg, H_rg.T @ MRB_cg @ H_rg)


def _added_mass(p: OtterParameters, Ig: Tensor) -> Tensor:
    """M_A from the "best practice" ratios (Fossen 2021, Ch. 6)."""
    m = p.m_hull
    return torch.diag(
        torch.tensor(
            [
                p.added_mass_surge * m,
                p.added_mass_sway * m,
                p.added_mass_heave * m,
                p.added_mass_roll * float(Ig[0, 0]),
                p.added_mass_pitch * float(Ig[1, 1]),
                p.added_mass_yaw * float(Ig[2, 2]),
            ],
            dtype=_F64,
        )
    )


def _hydrostatics(p: OtterParameters, m_total: float, r_g: Tensor) -> _Hydrostatics:
    """Hydrostatics of the two pontoons (Fossen 2021, Ch. 4): displacement, draft, metacentric
    heights and the restoring matrix G about the centre of flotation."""
    L = p.length
    Bp, Cw, yp = p.pontoon_beam, p.pontoon_waterplane_coeff, p.pontoon_y
    nabla = m_total / p.rho
    draft = nabla / (2.0 * p.pontoon_block_coeff * Bp * L)
    Aw_pont = Cw * L * Bp
    I_T = (
        2.0 * (1.0 / 12.0) * L * Bp**3 * (6.0 * Cw**3 / ((1.0 + Cw) * (1.0 + 2.0 * Cw)))
        + 2.0 * Aw_pont * yp**2
    )
    I_L = p.waterplane_inertia_factor * 2.0 * (1.0 / 12.0) * Bp * L**3
    KB = (1.0 / 3.0) * (5.0 * draft / 2.0 - 0.5 * nabla / (L * Bp))
    KG = draft - float(r_g[2])
    GM_T = KB + I_T / nabla - KG
    GM_L = KB + I_L / nabla - KG
    G33 = p.rho * p.g * (2.0 * Aw_pont)
    G44 = p.rho * p.g * nabla * GM_T
    G55 = p.rho * p.g * nabla * GM_L
    G_cf = torch.diag(torch.tensor([0.0, 0.0, G33, G44, G55, 0.0], dtype=_F64))
    H_lcf = Hmtrx(torch.tensor([p.lcf, 0.0, 0.0], dtype=_F64))
    return _Hydrostatics(nabla, draft, GM_T, GM_L, (G33, G44, G55), H_lcf.T @ G_cf @ H_lcf)


def _linear_damping(
    p: OtterParameters, M: Tensor, stiffness: tuple[float, float, float]
) -> tuple[Tensor, tuple[float, float, float]]:
    """D (Fossen 2021, Ch. 6): surge from full thrust at u_max, sway/yaw from time constants,
    heave/roll/pitch from relative damping ratios of the natural modes (ω3, ω4, ω5)."""
    for name, value in zip(("heave", "roll", "pitch"), stiffness, strict=True):
        if value <= 0.0:
            raise ValueError(f"non-positive hydrostatic stiffness in {name}: {value:.6g}")
    G33, G44, G55 = stiffness
    w3 = math.sqrt(G33 / float(M[2, 2]))
    w4 = math.sqrt(G44 / float(M[3, 3]))
    w5 = math.sqrt(G55 / float(M[4, 4]))
    Xu = -p.bollard_pull_fwd * p.g / p.u_max
    Yv = -float(M[1, 1]) / p.time_constant_sway
    Zw = -2.0 * p.damping_ratio_heave * w3 * float(M[2, 2])
    Kp = -2.0 * p.damping_ratio_roll * w4 * float(M[3, 3])
    Mq = -2.0 * p.damping_ratio_pitch * w5 * float(M[4, 4])
    Nr = -float(M[5, 5]) / p.time_constant_yaw
    return -torch.diag(torch.tensor([Xu, Yv, Zw, Kp, Mq, Nr], dtype=_F64)), (w3, w4, w5)


def otter_matrices(p: OtterParameters) -> OtterMatrices:
    """Derive M, D, G, the inertia dyadic and the cross-flow constants from ``p`` (float64)."""
    body = _rigid_body(p)
    MA = _added_mass(p, body.Ig)
    M = body.MRB + MA
    hydro = _hydrostatics(p, body.m_total, body.r_g)
    D, natural = _linear_damping(p, M, hydro.stiffness)
    # Cross-flow drag strips over the pontoon length (Fossen 2021, Ch. 6).
    n = p.crossflow_strips
    dx = p.length / (n - 1)
    return OtterMatrices(
        m_total=body.m_total,
        r_g=body.r_g,
        r_payload=body.r_payload,
        Ig=body.Ig,
        H_rg=body.H_rg,
        MRB=body.MRB,
        MA=MA,
        M=M,
        M_inv=torch.linalg.inv(M),
        D=D,
        G=hydro.G,
        nabla=hydro.nabla,
        draft=hydro.draft,
        GM_T=hydro.GM_T,
        GM_L=hydro.GM_L,
        natural_frequencies=natural,
        Cd_2D=hoerner_cd(p.pontoon_beam, hydro.draft),
        crossflow_x=-p.length / 2.0 + dx * torch.arange(n, dtype=_F64),
        crossflow_dx=dx,
        payload_weight=p.m_payload * p.g,
    )
