"""Batched unit-quaternion helpers (scalar first, body → NED).

A quaternion ``q = (η, ε1, ε2, ε3)`` (Fossen 2021, §2.2.2, with η the scalar part) is stored in the
last dimension of a tensor of shape (..., 4); every function accepts any number of leading batch
dimensions and broadcasts them. ``q`` rotates BODY vectors into NED: ``v_ned = R(q) v_body``.

Euler angles follow Fossen's zyx convention (roll φ about x, pitch θ about y, yaw ψ about z, all in
rad): ``R(q) = R_zyx(φ, θ, ψ) = R_z(ψ) R_y(θ) R_x(φ)`` (Fossen 2021, §2.2.1), so a quaternion
built with :func:`quat_from_euler` gives the same rotation matrix as Fossen's ``Rzyx``.

Kinematics (Fossen 2021, §2.2.2): for the BODY angular velocity ω = (p, q, r) [rad/s]

    q̇ = ½ q ⊗ (0, ω) + (γ / 2) (1 − qᵀq) q,

where the second term is Fossen's normalisation feedback (γ ≥ 0 [1/s]). It leaves unit quaternions
unchanged (it vanishes on |q| = 1, and the first term is tangent to the unit sphere), while any
numerical drift e = qᵀq − 1 decays as ė ≈ −γ e (e.g. from RK4 truncation or float round-off).
This is chosen instead of renormalising inside the integrator so that the model stays a smooth
ODE right-hand side that any torchdiffeq solver (and its adjoint) can integrate unchanged.
"""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = [
    "euler_from_quat",
    "euler_from_rotation_matrix",
    "quat_conjugate",
    "quat_from_euler",
    "quat_multiply",
    "quat_normalize",
    "quat_rate",
    "rotate_vector",
    "rotation_matrix",
]


def quat_multiply(p: Tensor, q: Tensor) -> Tensor:
    """Hamilton product ``p ⊗ q`` of quaternions of shape (..., 4) (scalar first).

    ``rotation_matrix(p ⊗ q) = rotation_matrix(p) @ rotation_matrix(q)``.
    """
    p0, p1, p2, p3 = p.unbind(-1)
    q0, q1, q2, q3 = q.unbind(-1)
    return torch.stack(
        (
            p0 * q0 - p1 * q1 - p2 * q2 - p3 * q3,
            p0 * q1 + p1 * q0 + p2 * q3 - p3 * q2,
            p0 * q2 - p1 * q3 + p2 * q0 + p3 * q1,
            p0 * q3 + p1 * q2 - p2 * q1 + p3 * q0,
        ),
        dim=-1,
    )


def quat_conjugate(q: Tensor) -> Tensor:
    """Conjugate ``(η, −ε)``; the inverse rotation of a unit quaternion. Shape (..., 4)."""
    return torch.cat((q[..., :1], -q[..., 1:]), dim=-1)


def quat_normalize(q: Tensor) -> Tensor:
    """``q / |q|`` for quaternions of shape (..., 4) (``q`` must be non-zero)."""
    return q / torch.linalg.vector_norm(q, dim=-1, keepdim=True)


def quat_from_euler(roll: Tensor, pitch: Tensor, yaw: Tensor) -> Tensor:
    """Unit quaternion (..., 4) of the zyx Euler angles φ, θ, ψ [rad] (broadcast together).

    ``q = q_z(ψ) ⊗ q_y(θ) ⊗ q_x(φ)`` (Fossen 2021, §2.2.3), hence
    ``rotation_matrix(q) == R_zyx(φ, θ, ψ)``; the scalar part is ≥ 0 for |φ|, |θ|, |ψ| ≤ π/2.
    """
    roll, pitch, yaw = torch.broadcast_tensors(
        torch.as_tensor(roll), torch.as_tensor(pitch), torch.as_tensor(yaw)
    )
    cr, sr = torch.cos(0.5 * roll), torch.sin(0.5 * roll)
    cp, sp = torch.cos(0.5 * pitch), torch.sin(0.5 * pitch)
    cy, sy = torch.cos(0.5 * yaw), torch.sin(0.5 * yaw)
    return torch.stack(
        (
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ),
        dim=-1,
    )


def rotation_matrix(q: Tensor) -> Tensor:
    """Rotation matrix R(q) of shape (..., 3, 3), BODY → NED (Fossen 2021, §2.2.2).

    Written in the homogeneous form divided by ``qᵀq``, so it is an exact rotation matrix also for a
    quaternion that has drifted slightly off the unit sphere (and equals Fossen's
    ``R = I + 2η S(ε) + 2 S(ε)²`` for unit ``q``). ``q`` must be non-zero.
    """
    rows, n = _homogeneous_rows(q)
    return torch.stack([torch.stack(r, dim=-1) for r in rows], dim=-2) / n[..., None, None]


def rotate_vector(q: Tensor, v: Tensor) -> Tensor:
    """R(q) v (..., 3) for quaternions q (..., 4) and vectors v (..., 3), BODY → NED.

    ``rotation_matrix(q) @ v`` to rounding (the same homogeneous form, divided by ``qᵀq``
    after the sum instead of entry by entry) without building the (..., 3, 3) matrix: on a
    whole trajectory (73,000 states) the matrix and its product are the larger part of the
    work.
    """
    rows, n = _homogeneous_rows(q)
    a, b, c = v.unbind(-1)
    out = [r0 * a + r1 * b + r2 * c for r0, r1, r2 in rows]
    return torch.stack(out, dim=-1) / n.unsqueeze(-1)


_Row = tuple[Tensor, Tensor, Tensor]


def _homogeneous_rows(q: Tensor) -> tuple[tuple[_Row, _Row, _Row], Tensor]:
    """The rows of qᵀq·R(q), three entries (...) each, and qᵀq (...) for q (..., 4)."""
    w, x, y, z = q.unbind(-1)
    ww, xx, yy, zz = w * w, x * x, y * y, z * z
    n = ww + xx + yy + zz
    wx, wy, wz = w * x, w * y, w * z
    xy, xz, yz = x * y, x * z, y * z
    rows = (
        (ww + xx - yy - zz, 2.0 * (xy - wz), 2.0 * (xz + wy)),
        (2.0 * (xy + wz), ww - xx + yy - zz, 2.0 * (yz - wx)),
        (2.0 * (xz - wy), 2.0 * (yz + wx), ww - xx - yy + zz),
    )
    return rows, n


def euler_from_rotation_matrix(R: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """zyx Euler angles (roll φ, pitch θ, yaw ψ) [rad], each (...), of matrices R (..., 3, 3).

    Fossen 2021, §2.2.3: ``φ = atan2(R32, R33)``, ``θ = atan2(−R31, hypot(R32, R33))`` (equal to
    Fossen's ``−asin(R31)`` for an orthogonal R but accurate near ±π/2), ``ψ = atan2(R21, R11)``;
    φ, ψ ∈ (−π, π], θ ∈ [−π/2, π/2]. Singular (gimbal lock, NaN gradients) only at θ = ±π/2, far
    outside the motion of a surface vessel.
    """
    roll = torch.atan2(R[..., 2, 1], R[..., 2, 2])
    pitch = torch.atan2(-R[..., 2, 0], torch.hypot(R[..., 2, 1], R[..., 2, 2]))
    yaw = torch.atan2(R[..., 1, 0], R[..., 0, 0])
    return roll, pitch, yaw


def euler_from_quat(q: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """zyx Euler angles (roll φ, pitch θ, yaw ψ) [rad], each (...), of quaternions (..., 4).

    ``euler_from_rotation_matrix(rotation_matrix(q))``; inverse of :func:`quat_from_euler` for
    |θ| < π/2 (angles in (−π, π]).
    """
    return euler_from_rotation_matrix(rotation_matrix(q))


def quat_rate(q: Tensor, omega: Tensor, gain: float | Tensor = 0.0) -> Tensor:
    """Quaternion rate q̇ (..., 4) for BODY angular velocity ω = (p, q, r) (..., 3) [rad/s].

    ``q̇ = ½ q ⊗ (0, ω) + (gain / 2) (1 − qᵀq) q`` (Fossen 2021, §2.2.2): the first term is
    the exact kinematics ``q̇ = ½ T(q) ω``; the second is the normalisation feedback with
    ``gain`` = γ [1/s] ≥ 0 that drives |q| back to 1 (see the module docstring). With explicit
    solvers keep ``gain · step`` well below the solver's stability limit (≈ 2.8 for RK4).
    """
    w, x, y, z = q.unbind(-1)
    p, qq, r = omega.unbind(-1)
    rate = 0.5 * torch.stack(
        (
            -x * p - y * qq - z * r,
            w * p + y * r - z * qq,
            w * qq + z * p - x * r,
            w * r + x * qq - y * p,
        ),
        dim=-1,
    )
    norm_err = 1.0 - (q * q).sum(dim=-1, keepdim=True)
    return rate + (0.5 * gain) * norm_err * q
