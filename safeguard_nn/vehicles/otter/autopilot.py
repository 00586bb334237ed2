"""Course autopilot for the Otter: yaw moment u6 from a PID on the course over ground.

**Controlled variable.** PID on the course over ground χ, not on the heading: the LOS guidance law
with the safeguard (paper eq. 15) commands a *course* z_d and the barrier argument (eq. 17) is about
the direction of the velocity over ground, so the autopilot closes the loop on that quantity; any
crab angle β = χ − ψ (sway in turns, an ocean current) is compensated by the measurement itself and
needs no sideslip estimate. The course error is formed without angle-wrapping issues as

    e = ssa(e_ψ + w(U) β),    e_ψ = atan2(z_d × h, z_d · h),    β = atan2(h × v, h · v),

where h = (cos ψ, sin ψ) is the heading vector, v the horizontal velocity over ground, U = |v| and
a × b = a₁b₂ − a₂b₁ (NED). For w = 1 this is exactly ssa(χ − χ_d). The weight
w(U) = smoothstep(U / U_blend) = 3s² − 2s³ (s clamped to [0, 1]) blends from the heading error at
rest (where the course is undefined) to the course error for U ≥ U_blend = 0.1 m/s. Because w ∝ U²
near U = 0 and β is evaluated on a sanitised v, values and gradients are finite everywhere.

**Control law.** Derivative on the measured yaw rate r (a step in z_d gives no derivative kick),
plus cancellation of the Munk yaw moment (see below):

    u_lin = −K_p e − K_d r − K_i ξ + (M_A,22 − M_A,11) u_r v_r,
    u6 = sat(u_lin),    ξ̇ = e_I tanh(e / e_I) · g(u_lin, e).

u_r, v_r are the surge/sway velocities relative to the water (equal to u, v without current; pass
the current to :meth:`CourseAutopilot.yaw_moment` when there is one, as the plant's Munk moment acts
on the relative velocity). The integral state ξ [rad s] is not kept here: ``yaw_moment`` returns ξ̇
and the caller integrates ξ as part of its ODE state.

**Why the Munk-moment term.** The pinned PVS model keeps the added-mass Munk moment
N = −(M_A,22 − M_A,11) u_r v_r = −77 u_r v_r N m, which makes the Otter directionally unstable in
open loop above ≈ 1.2 m/s (linearised sway–roll–yaw pole at +0.18 rad/s for X = 100 N and
+2.65 rad/s for X = 300 N). A plain PID then needs K_p ≈ 400, K_d ≈ 700, saturates the 73.6 N m
limit in every 30° step and just reaches 5° overshoot at 300 N. Cancelling this known model term
(feedback linearisation) restores the yaw dynamics m66 ṙ + d66 r ≈ N that the pole placement
assumes and makes the response nearly independent of the speed.

**Anti-windup.** The integrand is rate-limited to |ξ̇| ≤ e_I = 0.02 rad (integration matters only
near the set-point, so a large course step cannot wind the integrator up, which caused a 7°
overshoot without it) and faded out by the conditional-integration gate
g = 1 − clamp((−sgn(e) u_lin / u6_max − k) / (1 − k), 0, 1) while u_lin is beyond the knee k of
the saturation in the direction the integral would push it further.

**Saturation.** sat(u) = u for |u| ≤ k u6_max (k = 0.8) and
sgn(u) (k u6_max + (1 − k) u6_max tanh((|u| − k u6_max) / ((1 − k) u6_max))) beyond:
continuously differentiable, |u6| ≤ u6_max (strictly below it in exact arithmetic), finite
gradients everywhere (decaying smoothly to zero far beyond the limit, unlike a clamp which is flat
right at it), and exactly linear in the range the linear design uses. u6_max is the largest yaw
moment the Otter's two propellers can produce, one at full forward and one at full reverse thrust:
(24.4 + 13.6) kgf · 9.81 m/s² / 2 · 0.395 m ≈ 73.6 N m (bollard pulls of both propellers together,
lever arm = pontoon centroid distance y_pont).

**Tuning** (Fossen 2021, Ch. 15, PID pole placement). On m66 ṙ + d66 r = N with
m66 = M[5, 5] = 42.65 kg m² and d66 = D[5, 5] = 42.65 N m s (the 1 s yaw time constant), the PD
part places the poles of m66 χ̈ + (d66 + K_d) χ̇ + K_p χ = 0 at ω_n and ζ: K_p = m66 ω_n²,
K_d = 2 ζ ω_n m66 − d66, and K_i = (ω_n / 10) K_p. With ω_n = 3.0 rad/s and ζ = 1:
K_p = 383.9 N m/rad, K_d = 213.3 N m s/rad, K_i = 115.2 N m/(rad s). Why ω_n = 3 rad/s: the
guidance law commands course changes of 60–90° within a few seconds when an obstacle is close
(the paper's training starts are 10.5 m from the obstacle's boundary); with ω_n = 1.25 rad/s the
vessel reached only 40 % of such a command in 2 s and entered the obstacle for every a of
tanh(B/a), with 3 rad/s the tanh guidance keeps every paper scenario outside (see
tests/test_closed_loop.py). Verified on the 6-DOF model (tests/test_autopilot.py): a 30° course
step from the steady state of each surge force 100…300 N overshoots by 1.4…1.7° (limit 5°) and
stays within ±1° of the command after 4.8…5.1 s (settling time ≤ 8 s); a 90° step overshoots by
≤ 1.8° and settles within 7.5 s.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from safeguard_nn.geometry.plane import S, dot, ssa
from safeguard_nn.vehicles.otter.model import Otter, OtterState
from safeguard_nn.vehicles.otter.parameters import OtterParameters

__all__ = ["CourseAutopilot", "max_yaw_moment", "pole_placement_gains"]


def max_yaw_moment(params: OtterParameters | None = None) -> float:
    """Largest yaw moment of the two propellers [N m]: (F_fwd + F_rev) / 2 · y_pont.

    One propeller at full forward (bollard_pull_fwd / 2 kgf), the other at full reverse
    (bollard_pull_rev / 2 kgf), both at lever arm ``pontoon_y``; ≈ 73.6 N m for the defaults.
    """
    p = params if params is not None else OtterParameters()
    return 0.5 * (p.bollard_pull_fwd + p.bollard_pull_rev) * p.g * p.pontoon_y


def pole_placement_gains(
    m66: float, d66: float, omega_n: float, zeta: float
) -> tuple[float, float, float]:
    """PID gains (K_p [N m/rad], K_i [N m/(rad s)], K_d [N m s/rad]) by pole placement.

    For m66 ṙ + d66 r = N (Fossen 2021, Ch. 15): K_p = m66 ω_n², K_d = 2 ζ ω_n m66 − d66,
    K_i = (ω_n / 10) K_p. ``m66`` [kg m²], ``d66`` [N m s], ``omega_n`` [rad/s], ``zeta`` [-].
    """
    kp = m66 * omega_n**2
    kd = 2.0 * zeta * omega_n * m66 - d66
    ki = omega_n / 10.0 * kp
    return kp, ki, kd


class CourseAutopilot(nn.Module):
    """PID course autopilot ``yaw_moment(z_d, x, integral) -> (u6, integral_dot)``.

    See the module docstring for the control law, its justification and the tuning.

    Args:
        otter: Plant whose matrices give m66, d66, the Munk coefficient and ``u6_max``.
        omega_n: Closed-loop natural frequency for pole placement [rad/s].
        zeta: Closed-loop relative damping for pole placement [-].
        kp, ki, kd: Explicit gains overriding pole placement [N m/rad, N m/(rad s), N m s/rad].
        u6_max: Yaw-moment limit [N m]; default :func:`max_yaw_moment` (≈ 73.6 N m).
        knee: Fraction of ``u6_max`` up to which the saturation is the identity [-].
        integral_error_limit: e_I, bound of the integrand |ξ̇| [rad].
        blend_speed: U_blend, speed over ground below which the course error blends to the
            heading error [m/s].
        munk_gain: Fraction of the plant's Munk yaw moment that is cancelled [-] (1 = all,
            0 = plain PID).
    """

    def __init__(
        self,
        otter: Otter | None = None,
        *,
        omega_n: float = 3.0,
        zeta: float = 1.0,
        kp: float | None = None,
        ki: float | None = None,
        kd: float | None = None,
        u6_max: float | None = None,
        knee: float = 0.8,
        integral_error_limit: float = 0.02,
        blend_speed: float = 0.1,
        munk_gain: float = 1.0,
    ) -> None:
        super().__init__()
        plant = otter if otter is not None else Otter()
        mats = plant.matrices
        m66, d66 = float(mats.M[5, 5]), float(mats.D[5, 5])
        self.d66 = d66
        kp0, ki0, kd0 = pole_placement_gains(m66, d66, omega_n, zeta)
        self.kp = float(kp0 if kp is None else kp)
        self.ki = float(ki0 if ki is None else ki)
        self.kd = float(kd0 if kd is None else kd)
        self.u6_max = float(max_yaw_moment(plant.params) if u6_max is None else u6_max)
        self.knee = float(knee)
        self.integral_error_limit = float(integral_error_limit)
        self.blend_speed = float(blend_speed)
        #: munk_gain · (M_A,22 − M_A,11) [kg]: coefficient of the Munk-moment compensation.
        self.munk_coeff = float(munk_gain) * float(mats.MA[1, 1] - mats.MA[0, 0])
        if self.kp <= 0.0 or self.ki < 0.0 or self.kd < 0.0:
            raise ValueError(f"need kp > 0, ki >= 0, kd >= 0, got {self.kp}, {self.ki}, {self.kd}")
        if self.u6_max <= 0.0 or self.blend_speed <= 0.0 or self.integral_error_limit <= 0.0:
            raise ValueError("u6_max, blend_speed and integral_error_limit must be positive")
        if not 0.0 <= self.knee < 1.0:
            raise ValueError(f"knee must be in [0, 1), got {self.knee}")

    @property
    def ramp_lag_s(self) -> float:
        """τ = (d66 + K_d) / K_p [s]: the PD loop lags a course command turning at a constant
        rate ω by τ·ω in steady state (m66 χ̈ + (d66 + K_d) χ̇ = −K_p (χ − χ_d) with χ̇ = ω; the
        integral removes it only slowly, K_i/K_p = ω_n/10). 0.667 s for the default gains."""
        return (self.d66 + self.kd) / self.kp

    def course_error(self, z_d: Tensor, x: Tensor) -> Tensor:
        """Course error e = ssa(χ − χ_d) (...) [rad], blended to ssa(ψ − χ_d) at rest.

        Args:
            z_d: Commanded course as a (unit) NED vector (..., 2); only its direction matters.
            x: Otter state (..., 13).
        """
        h = Otter.heading_vector(x)
        v = Otter.velocity_ned(x)[..., 0:2]
        e_psi = torch.atan2(_cross(z_d, h), dot(z_d, h))
        speed2 = dot(v, v)
        moving = speed2 > (1e-6 * self.blend_speed) ** 2
        v_safe = torch.where(moving[..., None], v, h)
        beta = torch.atan2(_cross(h, v_safe), dot(h, v_safe))
        speed = torch.where(moving, torch.sqrt(torch.where(moving, speed2, 1.0)), 0.0)
        s = torch.clamp(speed / self.blend_speed, 0.0, 1.0)
        weight = s * s * (3.0 - 2.0 * s)
        return ssa(e_psi + weight * beta)

    def saturate(self, u: Tensor) -> Tensor:
        """Smooth saturation to (−u6_max, u6_max): identity for |u| ≤ knee·u6_max, tanh beyond."""
        knee = self.knee * self.u6_max
        band = self.u6_max - knee
        mag = u.abs()
        soft = knee + band * torch.tanh(torch.clamp(mag - knee, min=0.0) / band)
        return torch.where(mag <= knee, u, torch.sign(u) * soft)

    def yaw_moment(
        self, z_d: Tensor, x: Tensor, integral: Tensor, current_ned: Tensor | None = None
    ) -> tuple[Tensor, Tensor]:
        """Yaw moment u6 (...) [N m] and the integral's rate ξ̇ (...) [rad].

        Args:
            z_d: Commanded course unit vector (..., 2), NED.
            x: Otter state (..., 13).
            integral: Integral state ξ (...) [rad s], integrated by the caller.
            current_ned: Ocean-current velocity (V_N, V_E) (..., 2) [m/s] used by the plant (or
                its estimate), for the Munk-moment compensation; None = still water.
        """
        e = self.course_error(z_d, x)
        r = x[..., OtterState.R]
        u_lin = -self.kp * e - self.kd * r - self.ki * integral
        if self.munk_coeff != 0.0:
            u_r, v_r = x[..., OtterState.U], x[..., OtterState.V]
            if current_ned is not None:
                # Current in BODY with the yaw angle only, as the plant (PVS convention).
                h = Otter.heading_vector(x)
                u_r = u_r - dot(current_ned, h)
                v_r = v_r - _cross(h, current_ned)
            u_lin = u_lin + self.munk_coeff * u_r * v_r
        u6 = self.saturate(u_lin)
        e_i = self.integral_error_limit * torch.tanh(e / self.integral_error_limit)
        # Conditional integration: integrating e > 0 lowers u; stop while that deepens saturation.
        push = -u_lin * torch.sign(e) / self.u6_max
        gate = 1.0 - torch.clamp((push - self.knee) / (1.0 - self.knee), 0.0, 1.0)
        return u6, e_i * gate

    def forward(
        self, z_d: Tensor, x: Tensor, integral: Tensor, current_ned: Tensor | None = None
    ) -> tuple[Tensor, Tensor]:
        """Alias of :meth:`yaw_moment`."""
        return self.yaw_moment(z_d, x, integral, current_ned)


def _cross(a: Tensor, b: Tensor) -> Tensor:
    """Planar cross product a₁b₂ − a₂b₁ = (S a)ᵀ b (positive when b is clockwise of a, NED)."""
    return dot(S(a), b)
