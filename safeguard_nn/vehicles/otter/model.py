"""6-DOF Otter USV equations of motion (paper eq. 23) as a batched PyTorch module.

    η̇ = J(η) ν,        M ν̇_r + C(ν_r) ν_r + d(ν_r) + g(η) = τ      (Fossen 2021, Ch. 6 and 10)

with η = (p ∈ R², p_z, q ∈ S³) and ν = (u, v, w, p, q, r) over ground in BODY. The kinetics follow
Fossen's PythonVehicleSimulator ``otter.py`` (2024-03) term by term, which the project pins as its
reference (``../shared/reference/otter_pvs.json``), evaluated with τ applied directly as a
generalised force (no propeller model, no thrust saturation):

    ν̇ = Dν_c + M⁻¹ (τ + τ_damp + τ_crossflow − C(ν_r) ν_r − G η_Θ + g₀(η))

* ν_r = ν − ν_c is the velocity relative to a constant, irrotational ocean current with NED
  velocity (V_N, V_E) = V_c (cos β_c, sin β_c) [m/s] (flowing *towards* β_c). Following PVS the
  current is rotated into BODY with the yaw angle ψ only:
  ν_c = (V_c cos(β_c − ψ), V_c sin(β_c − ψ), 0, 0, 0, 0), and its rate in BODY is
  Dν_c = (r v_c, −r u_c, 0, 0, 0, 0) (the same yaw-only approximation, exact when φ = θ = 0).
* C(ν_r) = CRB + CA: CRB = H(r_g)ᵀ [[m S(ν₂), 0], [0, −S(I_g ν₂)]] H(r_g) with ν₂ = (p, q, r);
  CA = m2c(MA, ν_r) (Fossen 2021, eq. 3.46 form, Munk moment retained). Evaluated in closed form
  C(ν_r) ν_r with cross products, not as matrices.
* τ_damp = −D ν_r − k D66 |r_r| r_r e₆ (linear damping plus quadratic yaw damping).
* τ_crossflow: strip-theory cross-flow drag over the pontoon length with Hoerner's C_D,
  Y = −½ ρ T C_D Σᵢ |v_r + xᵢ r| (v_r + xᵢ r) dx, N = −½ ρ T C_D Σᵢ xᵢ |…|(…) dx, vectorised.
* G η_Θ: linear restoring forces with η_Θ = (n, e, d, φ, θ, ψ) the Euler-angle pose (zyx angles
  extracted from q), as PVS does; g₀(η) = [f; r_p × f], f = R(q)ᵀ (0, 0, m_p g), the payload weight.

Kinematics: ṗ_ned = R(q) (u, v, w) and q̇ = ½ q ⊗ (0, ω) + (γ/2)(1 − |q|²) q, see
:mod:`safeguard_nn.vehicles.quaternion` (γ = ``quat_gain``). The plant has no integrator and no
controller
state; time integration is the caller's (e.g. ``torchdiffeq.odeint(OtterODE(...), x0, t)``).
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor, nn

from safeguard_nn.geometry.plane import safe_norm
from safeguard_nn.vehicles.otter.matrices import OtterMatrices, otter_matrices
from safeguard_nn.vehicles.otter.parameters import OtterParameters
from safeguard_nn.vehicles.quaternion import (
    euler_from_rotation_matrix,
    quat_from_euler,
    quat_rate,
    rotate_vector,
    rotation_matrix,
)

__all__ = ["Otter", "OtterODE", "OtterState", "TauFn"]

#: Input function ``tau_fn(t, x) -> tau`` (..., 6) of the open-loop ODE.
TauFn = Callable[[Tensor, Tensor], Tensor]


class OtterState:
    """Layout of the Otter state x (..., 13) with named slices (no magic indices).

    ``x = (north, east, down [m], q = (η, ε1, ε2, ε3) [-], u, v, w [m/s], p, q, r [rad/s])``:
    NED position of CO, unit quaternion BODY → NED (scalar first), BODY velocities over ground.
    """

    NE = slice(0, 2)  #: horizontal NED position (north, east) [m]
    DOWN = 2  #: down position p_z [m]
    POS = slice(0, 3)  #: NED position (north, east, down) [m]
    QUAT = slice(3, 7)  #: attitude quaternion [-]
    NU = slice(7, 13)  #: generalised velocity ν [m/s, rad/s]
    LINEAR = slice(7, 10)  #: (u, v, w) [m/s]
    ANGULAR = slice(10, 13)  #: (p, q, r) [rad/s]
    U, V, W, P, Q, R = 7, 8, 9, 10, 11, 12  #: single velocity components
    SIZE = 13

    @staticmethod
    def pack(pos: Tensor, quat: Tensor, nu: Tensor) -> Tensor:
        """Concatenate position (..., 3), quaternion (..., 4) and ν (..., 6) into x (..., 13)."""
        pos, quat, nu = _broadcast_last(pos, quat, nu)
        return torch.cat((pos, quat, nu), dim=-1)

    @staticmethod
    def unpack(x: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Split x (..., 13) into position (..., 3), quaternion (..., 4) and ν (..., 6)."""
        return x[..., OtterState.POS], x[..., OtterState.QUAT], x[..., OtterState.NU]

    @staticmethod
    def from_euler(eta: Tensor, nu: Tensor) -> Tensor:
        """State from the Euler pose η_Θ = (n, e, d, φ, θ, ψ) (..., 6) [m, rad] and ν (..., 6)."""
        q = quat_from_euler(eta[..., 3], eta[..., 4], eta[..., 5])
        return OtterState.pack(eta[..., 0:3], q, nu)

    @staticmethod
    def to_euler(x: Tensor) -> Tensor:
        """Euler pose η_Θ = (n, e, d, φ, θ, ψ) (..., 6) of x; angles in rad."""
        roll, pitch, yaw = euler_from_rotation_matrix(rotation_matrix(x[..., OtterState.QUAT]))
        return torch.cat((x[..., OtterState.POS], torch.stack((roll, pitch, yaw), dim=-1)), -1)


def matvec(A: Tensor, x: Tensor) -> Tensor:
    """A x over the last dimension, A (..., m, n), x (..., n) → (..., m), as a broadcast sum.

    Written elementwise rather than with ``@``: for the 3×3 and 6×6 matrices of the model the
    product is a few dozen multiply-adds that ``torch.compile`` fuses with the surrounding
    arithmetic, while ``@`` is an external BLAS call per product (measured in
    docs/benchmarks.md). Same result to rounding.
    """
    return (A * x.unsqueeze(-2)).sum(dim=-1)


def _broadcast_last(*ts: Tensor) -> list[Tensor]:
    """Broadcast the leading (batch) dimensions of tensors with different last dimensions."""
    shape = torch.broadcast_shapes(*(t.shape[:-1] for t in ts))
    return [t.expand(*shape, t.shape[-1]) for t in ts]


class Otter(nn.Module):
    """Otter USV plant, paper eq. (23): ``rates(x, tau, current_ned) -> ẋ`` on any batch shape.

    Args:
        params: Physical parameters (defaults: PVS 2024-03).
        dtype: Floating dtype of the precomputed buffers (derived in float64, then cast).
        quat_gain: Normalisation-feedback gain γ of the quaternion kinematics [1/s]
            (see :func:`safeguard_nn.vehicles.quaternion.quat_rate`). Default 0.2/s (5 s time
            constant):
            with RK4 at 0.05 s the norm error of a stabilised solution settles at ≈ c γ² (a
            truncation effect of the feedback term itself), while numerical drift is removed at
            rate γ; 0.1…0.3/s minimised max| |q| − 1 | in 100 s turning runs (≈ 5e-11 with the
            course autopilot, < 1e-9 for smooth open-loop turns; discontinuous yaw moments cause
            transients of up to ~1e-8 that decay with this time constant).

    Buffers (cast to ``dtype``): ``M``, ``M_inv``, ``MA``, ``D``, ``G`` (6, 6), ``Ig`` (3, 3),
    ``r_g``, ``r_payload`` (3,), ``crossflow_x`` (n,). Derived float64 terms: ``matrices``.
    """

    M: Tensor
    M_inv: Tensor
    MA: Tensor
    MA_sym: Tensor
    D: Tensor
    G: Tensor
    Ig: Tensor
    r_g: Tensor
    r_payload: Tensor
    crossflow_x: Tensor

    def __init__(
        self,
        params: OtterParameters | None = None,
        *,
        dtype: torch.dtype = torch.float64,
        quat_gain: float = 0.2,
    ) -> None:
        super().__init__()
        self.params = params if params is not None else OtterParameters()
        mats = otter_matrices(self.params)
        self.matrices: OtterMatrices = mats
        self.dtype = dtype
        self.quat_gain = float(quat_gain)
        for name, value in (
            ("M", mats.M),
            ("M_inv", mats.M_inv),
            ("MA", mats.MA),
            ("MA_sym", 0.5 * (mats.MA + mats.MA.T)),
            ("D", mats.D),
            ("G", mats.G),
            ("Ig", mats.Ig),
            ("r_g", mats.r_g),
            ("r_payload", mats.r_payload),
            ("crossflow_x", mats.crossflow_x),
        ):
            self.register_buffer(name, value.to(dtype))
        self.m_total = mats.m_total
        self.payload_weight = mats.payload_weight
        #: ½ ρ T C_D dx [kg/m²]: factor of the cross-flow drag strip sums.
        self.crossflow_coeff = (
            0.5 * self.params.rho_crossflow * mats.draft * mats.Cd_2D * mats.crossflow_dx
        )
        #: k · D66 [N m s²/rad²]: quadratic yaw damping coefficient.
        self.yaw_damping_quadratic = self.params.yaw_damping_nonlinear * float(mats.D[5, 5])

    # ------------------------------------------------------------------ kinetics
    def generalized_force(
        self, x: Tensor, tau: Tensor, current_ned: Tensor | None = None
    ) -> tuple[Tensor, Tensor]:
        """Total generalised force and the current-rate term, ``ν̇ = Dν_c + M⁻¹ F``.

        Args:
            x: State (..., 13), see :class:`OtterState`.
            tau: Generalised control force (X, Y, Z, K, M, N) (..., 6) [N, N m].
            current_ned: Constant current velocity (V_N, V_E) over ground (..., 2) [m/s] or None.

        Returns:
            ``(F, dnu_c)``, both (..., 6): F = τ + τ_damp + τ_crossflow − C(ν_r)ν_r − Gη_Θ + g₀
            [N, N m] and Dν_c [m/s², rad/s²] (zero without current).
        """
        return self._forces(x, rotation_matrix(x[..., OtterState.QUAT]), tau, current_ned)

    def _forces(
        self, x: Tensor, R: Tensor, tau: Tensor, current_ned: Tensor | None
    ) -> tuple[Tensor, Tensor]:
        """:meth:`generalized_force` with the rotation matrix R(q) (..., 3, 3) given."""
        nu = x[..., OtterState.NU]
        roll, pitch, yaw = euler_from_rotation_matrix(R)
        r = nu[..., 5]

        # Relative velocity, current rotated with the yaw angle only (PVS convention).
        if current_ned is None:
            nu_r = nu
            dnu_c = torch.zeros_like(nu)
        else:
            cos_psi, sin_psi = torch.cos(yaw), torch.sin(yaw)
            c_n, c_e = current_ned[..., 0], current_ned[..., 1]
            u_c = c_n * cos_psi + c_e * sin_psi
            v_c = c_e * cos_psi - c_n * sin_psi
            uv_c = torch.stack((u_c, v_c), dim=-1)
            nu_r = torch.cat((nu[..., 0:2] - uv_c, nu[..., 2:]), dim=-1)
            zeros = torch.zeros_like(nu[..., 2:])
            dnu_c = torch.cat((torch.stack((r * v_c, -r * u_c), dim=-1), zeros), dim=-1)

        nu1, w = nu_r[..., 0:3], nu_r[..., 3:6]  # angular part equals ν's (irrotational current)

        # Rigid-body Coriolis CRB(ν₂) ν_r in closed form (Fossen 2021, Ch. 3): H ν_r =
        # (ν₁ + ω × r_g, ω); CRB_CG (·) = (m ω × v_g, ω × I_g ω); Hᵀ(a, b) = (a, r_g × a + b).
        v_g = nu1 + torch.linalg.cross(w, self.r_g.expand_as(w))
        a = self.m_total * torch.linalg.cross(w, v_g)
        b = torch.linalg.cross(w, matvec(self.Ig, w))
        crb = torch.cat((a, torch.linalg.cross(self.r_g.expand_as(a), a) + b), dim=-1)

        # Added-mass Coriolis CA(ν_r) ν_r, m2c form: t = MA ν_r,
        # CA ν_r = (ω × t₁, ν₁ × t₁ + ω × t₂).
        t = matvec(self.MA_sym, nu_r)
        t1, t2 = t[..., 0:3], t[..., 3:6]
        ca = torch.cat(
            (torch.linalg.cross(w, t1), torch.linalg.cross(nu1, t1) + torch.linalg.cross(w, t2)),
            dim=-1,
        )

        # Linear damping plus quadratic yaw damping; cross-flow drag strips.
        r_r = nu_r[..., 5]
        v_r = nu_r[..., 1]
        damp = -matvec(self.D, nu_r)
        flow = v_r[..., None] + self.crossflow_x * r_r[..., None]
        ucf = flow.abs() * flow
        Y_cf = -self.crossflow_coeff * ucf.sum(dim=-1)
        N_cf = -self.crossflow_coeff * (ucf * self.crossflow_x).sum(dim=-1)
        N_extra = N_cf - self.yaw_damping_quadratic * r_r.abs() * r_r
        z = torch.zeros_like(Y_cf)
        extra = torch.stack((z, Y_cf, z, z, z, N_extra), dim=-1)

        # Restoring forces on the Euler pose and the payload weight in BODY.
        eta = torch.cat((x[..., OtterState.POS], torch.stack((roll, pitch, yaw), dim=-1)), dim=-1)
        restoring = matvec(self.G, eta)
        f_p = self.payload_weight * R[..., 2, :]  # Rᵀ (0, 0, m_p g)
        m_p = torch.linalg.cross(self.r_payload.expand_as(f_p), f_p)
        g0 = torch.cat((f_p, m_p), dim=-1)

        F = tau + damp + extra - crb - ca - restoring + g0
        return F, dnu_c

    def nu_dot(self, x: Tensor, tau: Tensor, current_ned: Tensor | None = None) -> Tensor:
        """Body acceleration ν̇ (..., 6) [m/s², rad/s²] for state x (..., 13) and τ (..., 6)."""
        F, dnu_c = self.generalized_force(x, tau, current_ned)
        return dnu_c + matvec(self.M_inv, F)

    def rates(self, x: Tensor, tau: Tensor, current_ned: Tensor | None = None) -> Tensor:
        """State derivative ẋ (..., 13) = (R(q)(u, v, w), q̇, ν̇), paper eq. (23).

        Args:
            x: State (..., 13), see :class:`OtterState`.
            tau: Generalised force (X, Y, Z, K, M, N) (..., 6) [N, N m] applied directly; the paper
                uses (u1, 0, 0, 0, 0, u6).
            current_ned: Constant ocean-current velocity over ground (V_N, V_E) (..., 2) [m/s]
                (flowing towards), or None for still water.
        """
        q = x[..., OtterState.QUAT]
        nu = x[..., OtterState.NU]
        R = rotation_matrix(q)
        pos_dot = matvec(R, nu[..., 0:3])
        q_dot = quat_rate(q, nu[..., 3:6], self.quat_gain)
        F, dnu_c = self._forces(x, R, tau, current_ned)
        nu_dot = dnu_c + matvec(self.M_inv, F)
        pos_dot, q_dot, nu_dot = _broadcast_last(pos_dot, q_dot, nu_dot)
        return torch.cat((pos_dot, q_dot, nu_dot), dim=-1)

    def forward(self, x: Tensor, tau: Tensor, current_ned: Tensor | None = None) -> Tensor:
        """Alias of :meth:`rates`."""
        return self.rates(x, tau, current_ned)

    # ------------------------------------------------------------------ outputs
    @staticmethod
    def velocity_ned(x: Tensor) -> Tensor:
        """Velocity over ground in NED, R(q)(u, v, w) (..., 3) [m/s]."""
        return rotate_vector(x[..., OtterState.QUAT], x[..., OtterState.LINEAR])

    @staticmethod
    def heading_vector(x: Tensor) -> Tensor:
        """Unit vector (cos ψ, sin ψ) (..., 2) of the heading (BODY x-axis projected on NED)."""
        # first column of R(q) (quaternion.rotation_matrix), north and east rows; the 1/qᵀq
        # there cancels in the normalisation
        w, qx, qy, qz = x[..., OtterState.QUAT].unbind(-1)
        h = torch.stack((w * w + qx * qx - qy * qy - qz * qz, 2.0 * (qx * qy + w * qz)), dim=-1)
        return h / torch.linalg.vector_norm(h, dim=-1, keepdim=True)

    @staticmethod
    def heading(x: Tensor) -> Tensor:
        """Heading (yaw) angle ψ (...) [rad] in (−π, π]."""
        return euler_from_rotation_matrix(rotation_matrix(x[..., OtterState.QUAT]))[2]

    @staticmethod
    def speed_over_ground(x: Tensor) -> Tensor:
        """Horizontal speed over ground |ṗ| (...) [m/s], finite gradient at rest."""
        return safe_norm(Otter.velocity_ned(x)[..., 0:2])

    @staticmethod
    def course(x: Tensor, min_speed: float = 1e-6) -> Tensor:
        """Course over ground χ = atan2(ė, ṅ) (...) [rad] in (−π, π].

        Below ``min_speed`` [m/s] (where the course is undefined) the heading vector is used
        instead, so the value and its gradient stay finite at rest.
        """
        v = Otter.velocity_ned(x)[..., 0:2]
        moving = (v * v).sum(dim=-1, keepdim=True) > min_speed**2
        v = torch.where(moving, v, Otter.heading_vector(x))
        return torch.atan2(v[..., 1], v[..., 0])


class OtterODE(nn.Module):
    """Open-loop torchdiffeq ODE function ``forward(t, x) = otter.rates(x, tau_fn(t, x), current)``.

    Example::

        ode = OtterODE(Otter(), lambda t, x: tau)   # tau (..., 6), broadcast against x
        xs = torchdiffeq.odeint(ode, x0, t, method="rk4", options=dict(step_size=0.05))

    Args:
        otter: The plant.
        tau_fn: Input function ``(t, x) -> tau`` (..., 6) [N, N m].
        current_ned: Constant current velocity (V_N, V_E) (..., 2) [m/s] or None.
    """

    current_ned: Tensor | None

    def __init__(self, otter: Otter, tau_fn: TauFn, current_ned: Tensor | None = None) -> None:
        super().__init__()
        self.otter = otter
        self.tau_fn = tau_fn
        self.register_buffer("current_ned", current_ned)

    def forward(self, t: Tensor, x: Tensor) -> Tensor:
        """ẋ (..., 13) at time t [s]."""
        return self.otter.rates(x, self.tau_fn(t, x), self.current_ned)
