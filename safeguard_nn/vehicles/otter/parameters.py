"""Physical parameters of the Maritime Robotics Otter USV (L = 2 m).

Values are those of Fossen's PythonVehicleSimulator (PVS), ``vehicles/otter.py`` as of 2024-03,
which the project pins as its reference model (paper eq. 23; Fossen 2021, Handbook of Marine Craft
Hydrodynamics and Motion Control, 2nd ed.). Only *physical* data live here; every model matrix
(M, C(ν), D, G, the payload load g₀(η), the cross-flow drag) is derived from them in
:mod:`safeguard_nn.vehicles.otter.matrices`. Body axes: x forward, y starboard, z down, origin CO
at the
midship waterline centre.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

__all__ = ["OtterParameters"]

Vector3 = tuple[float, float, float]

_VECTOR_FIELDS = ("r_cg_hull", "r_payload")
_POSITIVE_FIELDS = (
    "g",
    "rho",
    "rho_crossflow",
    "length",
    "beam",
    "m_hull",
    "pontoon_beam",
    "pontoon_y",
    "pontoon_waterplane_coeff",
    "pontoon_block_coeff",
    "waterplane_inertia_factor",
    "gyration_roll",
    "gyration_pitch",
    "gyration_yaw",
    "bollard_pull_fwd",
    "bollard_pull_rev",
    "u_max",
    "time_constant_sway",
    "time_constant_yaw",
)
_NON_NEGATIVE_FIELDS = (
    "m_payload",
    "added_mass_surge",
    "added_mass_sway",
    "added_mass_heave",
    "added_mass_roll",
    "added_mass_pitch",
    "added_mass_yaw",
    "damping_ratio_heave",
    "damping_ratio_roll",
    "damping_ratio_pitch",
    "yaw_damping_nonlinear",
)


@dataclass(frozen=True)
class OtterParameters:
    """Physical parameters of the Otter USV (SI units; defaults = PVS 2024-03).

    Override from a config with :meth:`from_dict` or :func:`dataclasses.replace`; construction
    raises ``ValueError`` naming the field for non-positive masses, lengths, densities, time
    constants and coefficients (the payload mass may be zero, i.e. an empty vessel).

    Attributes:
        g: Acceleration of gravity [m/s²].
        rho: Water density for displacement and hydrostatics [kg/m³].
        rho_crossflow: Water density used by PVS's cross-flow drag strips [kg/m³] (PVS uses
            1026 there, 1025 elsewhere).
        length: Length L of the hull (and of the cross-flow strip integral) [m].
        beam: Overall beam B [m].
        m_hull: Mass m of the hull with its machinery [kg].
        m_payload: Payload mass m_p [kg].
        r_cg_hull: Centre of gravity of the hull alone w.r.t. CO, body axes (x, y, z) [m].
        r_payload: Payload position r_p w.r.t. CO, body axes (x, y, z) [m].
        gyration_roll: Roll radius of gyration over beam, R44 / B [-].
        gyration_pitch: Pitch radius of gyration over length, R55 / L [-].
        gyration_yaw: Yaw radius of gyration over length, R66 / L [-].
        added_mass_surge: −X_u̇ / m_hull [-] (added mass as a fraction of the hull mass).
        added_mass_sway: −Y_v̇ / m_hull [-].
        added_mass_heave: −Z_ẇ / m_hull [-].
        added_mass_roll: −K_ṗ / I_x [-] (fraction of the inertia dyadic's diagonal).
        added_mass_pitch: −M_q̇ / I_y [-].
        added_mass_yaw: −N_ṙ / I_z [-].
        pontoon_beam: Beam of one pontoon B_pont [m] (also the cross-flow section width).
        pontoon_y: Distance from the centre line to a pontoon's waterline centroid [m]; also the
            propellers' lever arm.
        pontoon_waterplane_coeff: Waterplane-area coefficient C_w of one pontoon [-].
        pontoon_block_coeff: Block coefficient C_b of one pontoon [-] (sets the draft).
        lcf: Longitudinal centre of flotation x_LCF w.r.t. CO [m] (negative = aft).
        waterplane_inertia_factor: Reduction factor of the longitudinal waterplane inertia of the
            two pontoons relative to two rectangles L × B_pont [-].
        bollard_pull_fwd: Total forward bollard pull of both propellers [kgf] (kg × g = N).
            Defines the linear surge damping: X_u = −bollard_pull_fwd · g / u_max.
        bollard_pull_rev: Total reverse bollard pull of both propellers [kgf].
        u_max: Maximum forward speed at full forward bollard pull [m/s] (6 kn with PVS's
            0.5144 m/s per knot).
        time_constant_sway: Sway time constant T_v = M22 / (−Y_v) [s].
        time_constant_yaw: Yaw time constant T_r = M66 / (−N_r) [s].
        damping_ratio_heave: Relative damping ζ3 of the heave mode [-].
        damping_ratio_roll: Relative damping ζ4 of the roll mode [-].
        damping_ratio_pitch: Relative damping ζ5 of the pitch mode [-].
        yaw_damping_nonlinear: Quadratic yaw damping as a multiple of the linear one,
            N = −k · D66 · |r| r [-].
        crossflow_strips: Number of strip positions x_i = −L/2 + i L/(n−1), i = 0…n−1, of the
            cross-flow drag integral [-] (PVS: 21, i.e. 20 intervals).
    """

    g: float = 9.81
    rho: float = 1025.0
    rho_crossflow: float = 1026.0
    length: float = 2.0
    beam: float = 1.08
    m_hull: float = 55.0
    m_payload: float = 25.0
    r_cg_hull: Vector3 = (0.2, 0.0, -0.2)
    r_payload: Vector3 = (0.05, 0.0, -0.35)
    gyration_roll: float = 0.4
    gyration_pitch: float = 0.25
    gyration_yaw: float = 0.25
    added_mass_surge: float = 0.1
    added_mass_sway: float = 1.5
    added_mass_heave: float = 1.0
    added_mass_roll: float = 0.2
    added_mass_pitch: float = 0.8
    added_mass_yaw: float = 1.7
    pontoon_beam: float = 0.25
    pontoon_y: float = 0.395
    pontoon_waterplane_coeff: float = 0.75
    pontoon_block_coeff: float = 0.4
    lcf: float = -0.2
    waterplane_inertia_factor: float = 0.8
    bollard_pull_fwd: float = 24.4
    bollard_pull_rev: float = 13.6
    u_max: float = 6 * 0.5144
    time_constant_sway: float = 1.0
    time_constant_yaw: float = 1.0
    damping_ratio_heave: float = 0.3
    damping_ratio_roll: float = 0.2
    damping_ratio_pitch: float = 0.4
    yaw_damping_nonlinear: float = 10.0
    crossflow_strips: int = 21

    def __post_init__(self) -> None:
        """Validate ranges; coerce vectors to float tuples (so list input from configs works)."""
        for name in _VECTOR_FIELDS:
            value = tuple(float(v) for v in getattr(self, name))
            if len(value) != 3 or not all(math.isfinite(v) for v in value):
                raise ValueError(f"OtterParameters.{name} must be 3 finite numbers, got {value}")
            object.__setattr__(self, name, value)
        for name in (*_POSITIVE_FIELDS, *_NON_NEGATIVE_FIELDS, "lcf"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"OtterParameters.{name} must be a finite number, got {value!r}")
        for name in _POSITIVE_FIELDS:
            if (value := getattr(self, name)) <= 0.0:
                raise ValueError(f"OtterParameters.{name} must be positive, got {value}")
        for name in _NON_NEGATIVE_FIELDS:
            if (value := getattr(self, name)) < 0.0:
                raise ValueError(f"OtterParameters.{name} must be non-negative, got {value}")
        for name in ("pontoon_waterplane_coeff", "pontoon_block_coeff"):
            if (value := getattr(self, name)) > 1.0:
                raise ValueError(f"OtterParameters.{name} must be in (0, 1], got {value}")
        strips = self.crossflow_strips
        if isinstance(strips, bool) or not isinstance(strips, int) or strips < 2:
            raise ValueError(f"OtterParameters.crossflow_strips must be an int >= 2, got {strips}")

    @property
    def m_total(self) -> float:
        """Total mass m_hull + m_payload [kg]."""
        return self.m_hull + self.m_payload

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> OtterParameters:
        """Build from a mapping (e.g. a Hydra/OmegaConf config); missing keys keep the defaults.

        Raises:
            ValueError: for unknown keys (typos) or invalid values (naming the field).
        """
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"unknown OtterParameters field(s): {', '.join(unknown)}")
        kwargs: dict[str, Any] = {}
        for key, value in d.items():
            if key in _VECTOR_FIELDS:
                kwargs[key] = tuple(float(v) for v in value)
            elif key == "crossflow_strips":
                if float(value) != int(value):
                    raise ValueError(
                        f"OtterParameters.crossflow_strips must be an int, got {value}"
                    )
                kwargs[key] = int(value)
            else:
                kwargs[key] = float(value)
        return cls(**kwargs)

    def to_dict(self) -> dict[str, Any]:
        """Plain-dict view (vectors as lists), the inverse of :meth:`from_dict`."""
        out = dataclasses.asdict(self)
        for name in _VECTOR_FIELDS:
            out[name] = list(out[name])
        return out
