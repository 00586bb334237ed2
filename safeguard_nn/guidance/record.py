"""The guidance quantities a :class:`~safeguard_nn.vehicles.trajectory.Trajectory` records, in one
tensor.

The fused integrator (:mod:`safeguard_nn.sim._fused.rk4`) evaluates the closed loop at every output
state anyway (the first stage of the next step); a closed loop's ``forward_with_record(t, x)``
returns, beside dx/dt, the guidance quantities of that evaluation packed by :func:`pack`, so that
``trajectory(t, xs, record)`` assembles the result without evaluating the guidance law (and its
network) a second time over all N × S states. Column layout (..., 12 + k), float:

    course command (2) | nominal course κ̄ (2) | B | σ | in 𝒩 (1.0 / 0.0) | ε (2) | θ̇ | z_o (2) |
    k extra columns of the closed loop (the Otter: u₆ [N·m])
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import Tensor

from safeguard_nn.guidance.law import SafeGuidance

__all__ = ["GuidanceRecord", "from_guidance", "moving_extra", "moving_fields", "pack", "unpack"]

#: Columns of the packed guidance before the closed loop's extra columns.
WIDTH = 12


@dataclass(frozen=True)
class GuidanceRecord:
    """Unpacked guidance quantities, leading dims (..., S); see :class:`SafeGuidance`."""

    course: Tensor
    nominal_course: Tensor
    B: Tensor
    sigma: Tensor
    nominal_active: Tensor
    eps: Tensor
    theta_dot: Tensor
    z_o: Tensor
    extra: Tensor


def pack(g: SafeGuidance, extra: Sequence[Tensor] = ()) -> Tensor:
    """The record (..., 12 + len(extra)) of guidance ``g`` and extra scalars (...) per state."""
    scalars = (g.B, g.sigma, g.nominal_active.to(g.sigma.dtype))
    columns = [
        g.course,
        g.nominal.course,
        torch.stack(scalars, dim=-1),
        g.nominal.eps,
        g.nominal.theta_dot.unsqueeze(-1),
        g.z_o,
        *(e.unsqueeze(-1) for e in extra),
    ]
    return torch.cat(columns, dim=-1)


def moving_extra(g: SafeGuidance) -> tuple[Tensor, Tensor]:
    """The two extra columns of a closed loop with moving obstacles: the threshold s of κ and
    whether it is feasible (1.0 / 0.0); :func:`moving_fields` reads them back."""
    return g.threshold, g.feasible.to(g.threshold.dtype)


def moving_fields(r: GuidanceRecord, first: int) -> dict[str, Tensor]:
    """``threshold`` and ``infeasible`` (bool) of a record whose extra columns ``first`` and
    ``first + 1`` are :func:`moving_extra`; {} when the record has no such columns."""
    if r.extra.shape[-1] < first + 2:
        return {}
    return {"threshold": r.extra[..., first], "infeasible": r.extra[..., first + 1] < 0.5}


def from_guidance(g: SafeGuidance, extra: Sequence[Tensor] = ()) -> GuidanceRecord:
    """The guidance fields of :func:`pack` taken from ``g`` directly (no copies, gradients
    kept), with ``extra`` columns (...) as the record's extra."""
    return GuidanceRecord(
        course=g.course,
        nominal_course=g.nominal.course,
        B=g.B,
        sigma=g.sigma,
        nominal_active=g.nominal_active,
        eps=g.nominal.eps,
        theta_dot=g.nominal.theta_dot,
        z_o=g.z_o,
        extra=(
            torch.stack(tuple(extra), dim=-1) if extra else g.sigma.new_zeros((*g.sigma.shape, 0))
        ),
    )


def unpack(record: Tensor) -> GuidanceRecord:
    """The fields of a packed ``record`` (..., 12 + k) (views, no copies)."""
    if record.shape[-1] < WIDTH:
        raise ValueError(f"a guidance record has >= {WIDTH} columns, got {record.shape[-1]}")
    return GuidanceRecord(
        course=record[..., 0:2],
        nominal_course=record[..., 2:4],
        B=record[..., 4],
        sigma=record[..., 5],
        nominal_active=record[..., 6] > 0.5,
        eps=record[..., 7:9],
        theta_dot=record[..., 9],
        z_o=record[..., 10:12],
        extra=record[..., WIDTH:],
    )
