"""Run-time guards: inspect a simulated :class:`~safeguard_nn.vehicles.trajectory.Trajectory`
afterwards.

The guards run once per simulation on the output samples (vectorised, no cost inside the ODE
right-hand side). Each names the scenario (index and label) and the first time [s] at which it
triggers. docs/reliability.md has the table; in short:

========================  =======  =========================================================
guard                     kind     condition
========================  =======  =========================================================
``non_finite``            error    any NaN/inf in the state or a derived quantity
``quaternion_drift``      error    | |q| − 1 | > :data:`QUATERNION_TOLERANCE` (Otter)
``obstacle_centre``       error    |p − p_o| < :data:`CENTRE_FRACTION` · r (z_o undefined)
``entered``               warning  |p − p_o| < r − ENTRY_TOLERANCE_M (true radius, 1 µm)
``low_speed``             warning  speed over ground < :data:`LOW_SPEED_MPS` at some t > 0
========================  =======  =========================================================

Errors raise :class:`SimulationError` (the command-line entry points print one ``ERROR:`` line
and exit with status 1); warnings are logged and returned as :class:`GuardFinding` records
(``evaluate.py`` also lists them in ``metrics.json`` under ``meta.warnings``).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import torch
from torch import Tensor

from safeguard_nn.errors import SimulationError
from safeguard_nn.geometry.obstacles import discs_at, entered
from safeguard_nn.vehicles.trajectory import Trajectory

log = logging.getLogger(__name__)

__all__ = [
    "CENTRE_FRACTION",
    "LOW_SPEED_MPS",
    "QUATERNION_TOLERANCE",
    "GuardFinding",
    "SimulationError",
    "check_metric_rows",
    "check_metrics",
    "check_trajectory",
]

#: Largest tolerated deviation of the Otter's attitude quaternion norm from 1 [-]. The
#: quaternion kinematics feed the norm error back (γ = 0.2/s), so healthy runs stay far below
#: (measured: ≤ 5e-5 on 30 random encounters with currents, rk4 at 0.1 s).
QUATERNION_TOLERANCE = 1e-2
#: |p − p_o| below this fraction of the radius is "at the obstacle's centre": the safeguard's
#: direction z_o = (p − p_o)/|p − p_o| is undefined there and the run is meaningless [-].
CENTRE_FRACTION = 1e-3
#: Speed over ground below which a sample counts as (nearly) at rest [m/s].
LOW_SPEED_MPS = 0.05
#: How many scenarios one warning line lists.
LISTED = 5


@dataclass(frozen=True)
class GuardFinding:
    """One warning of :func:`check_trajectory`.

    Attributes:
        kind: ``"entered"`` or ``"low_speed"``.
        scenario: scenario index.
        label: scenario label.
        time_s: first output time at which the condition holds [s].
        value: the offending value there (depth inside the obstacle [m], or speed [m/s]).
    """

    kind: str
    scenario: int
    label: str
    time_s: float
    value: float

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return asdict(self)


def _label(labels: Sequence[str] | None, s: int) -> str:
    return labels[s] if labels is not None and s < len(labels) else f"scenario {s}"


def _first(mask: Tensor) -> tuple[Tensor, Tensor]:
    """Per scenario of a (N, S) mask: whether it ever holds, and the first sample index."""
    ever = mask.any(dim=0)
    first = torch.argmax(mask.to(torch.int8), dim=0)
    return ever, first


def _samples(t: Tensor, mask: Tensor, value: Tensor) -> list[tuple[int, float, float]]:
    """(scenario, first time, value there) for each scenario where the (N, S) ``mask`` holds."""
    ever, first = _first(mask)
    out = []
    for s in torch.nonzero(ever).flatten().tolist():
        k = int(first[s])
        out.append((s, float(t[k]), float(value[k, s])))
    return out


def _raise_first(
    what: str, t: Tensor, mask: Tensor, value: Tensor, labels: Sequence[str] | None, unit: str
) -> None:
    hits = _samples(t, mask, value)
    if hits:
        s, when, v = min(hits, key=lambda h: h[1])
        others = f" (and {len(hits) - 1} more scenario(s))" if len(hits) > 1 else ""
        raise SimulationError(
            f"scenario {s} at t = {when:.3f} s ({_label(labels, s)}): {what} {v:.6g}{unit}{others}"
        )


def _non_finite(traj: Trajectory, labels: Sequence[str] | None) -> None:
    fields: dict[str, Tensor] = {
        "state x": traj.x,
        "position p": traj.p,
        "barrier B": traj.B,
        "sigma": traj.sigma,
        "course command": traj.course_cmd,
        "error eps": traj.eps,
        "turn rate": traj.turn_rate,
        "speed": traj.speed,
    }
    n, s_count = traj.x.shape[:2]
    first_k, first = n, None
    for name, value in fields.items():
        bad = ~torch.isfinite(value.detach().reshape(n, s_count, -1)).all(dim=-1)
        if bool(bad.any()):
            k, s = (int(i) for i in torch.nonzero(bad)[0])
            if k < first_k:
                first_k, first = k, (s, name)
    if first is not None:
        s, name = first
        raise SimulationError(
            f"scenario {s} at t = {float(traj.t[first_k]):.3f} s ({_label(labels, s)}): "
            f"first non-finite state ({name} is NaN or infinite)"
        )


def check_trajectory(
    traj: Trajectory,
    obstacles: Tensor | None,
    labels: Sequence[str] | None = None,
    vehicle: str = "otter",
    *,
    seen: set[str] | None = None,
    obstacle_velocity: Tensor | None = None,
) -> list[GuardFinding]:
    """Run every guard on a simulated trajectory (time-first tensors (N, S, ...)).

    Args:
        traj: the simulation result.
        obstacles: (S, K, 3) rows (north, east, true radius) [m], or None.
        labels: one label per scenario (for the messages).
        vehicle: ``"otter"`` (the quaternion is checked) or ``"unicycle"``.
        seen: warning kinds already logged at WARNING level in this run; a kind in it is
            logged at DEBUG level (training passes one set for all iterations). Updated.
        obstacle_velocity: (S, K, 2) velocities of moving obstacles [m/s] (the discs of
            ``obstacles`` at t = 0), or None.

    Returns:
        The warnings (entered obstacles, low speeds), each also logged as one line per kind.

    Raises:
        SimulationError: a non-finite state, quaternion drift or a vessel at an obstacle's
            centre, naming the first scenario and time.
    """
    traj = traj.detach()
    t = traj.t
    _non_finite(traj, labels)
    if vehicle == "otter" and traj.x.shape[-1] >= 7:
        from safeguard_nn.vehicles.otter.model import OtterState

        drift = (traj.x[..., OtterState.QUAT].norm(dim=-1) - 1.0).abs()
        _raise_first(
            f"quaternion norm drifted from 1 by more than {QUATERNION_TOLERANCE:g}: | |q| - 1 | =",
            t,
            drift > QUATERNION_TOLERANCE,
            drift,
            labels,
            "",
        )
    findings: list[GuardFinding] = []
    if obstacles is not None and obstacles.numel():
        w = None if obstacle_velocity is None else obstacle_velocity.to(traj.p.dtype)
        obs = discs_at(obstacles.to(traj.p.dtype), w, t)  # (N, S, K, 3) when moving
        dist = (traj.p.unsqueeze(-2) - obs[..., :2]).norm(dim=-1)  # (N, S, K)
        radius = obs[..., 2].expand_as(dist)
        ratio = (dist / radius).min(dim=-1).values
        _raise_first(
            "the vessel reached an obstacle's centre (|p - p_o| / r =",
            t,
            ratio < CENTRE_FRACTION,
            ratio,
            labels,
            "); the safeguard direction is undefined there",
        )
        depth = -(dist - radius).min(dim=-1).values  # (N, S): depth inside the nearest [m]
        findings += [
            GuardFinding("entered", s, _label(labels, s), when, v)
            for s, when, v in _samples(t, entered(-depth), depth)
        ]
    moving = t > t[0]
    slow = (traj.speed < LOW_SPEED_MPS) & moving.unsqueeze(-1)
    findings += [
        GuardFinding("low_speed", s, _label(labels, s), when, v)
        for s, when, v in _samples(t, slow, traj.speed)
    ]
    _log(findings, seen)
    return findings


_WHAT = {
    "entered": ("entered an obstacle (true radius)", "depth {:.3g} m"),
    "low_speed": (f"slowed below {LOW_SPEED_MPS:g} m/s over ground", "speed {:.3g} m/s"),
}


def _log(findings: Sequence[GuardFinding], seen: set[str] | None) -> None:
    for kind, (what, fmt) in _WHAT.items():
        hits = [f for f in findings if f.kind == kind]
        if not hits:
            continue
        level = logging.DEBUG if seen is not None and kind in seen else logging.WARNING
        if seen is not None:
            seen.add(kind)
        listed = ", ".join(
            f"{f.scenario} at t = {f.time_s:.2f} s ({f.label}), {fmt.format(f.value)}"
            for f in hits[:LISTED]
        )
        more = f", and {len(hits) - LISTED} more" if len(hits) > LISTED else ""
        log.log(level, "%d scenario(s) %s: %s%s", len(hits), what, listed, more)


def check_metrics(metrics: Mapping[str, float], where: str = "") -> None:
    """Refuse non-finite scalar metrics (e.g. before they are logged to TensorBoard).

    Raises:
        SimulationError: naming the first non-finite metric.
    """
    for key, value in metrics.items():
        if not math.isfinite(float(value)):
            prefix = f"{where}: " if where else ""
            raise SimulationError(f"{prefix}metric {key} is not finite ({value})")


def check_metric_rows(
    rows: Sequence[Mapping[str, Any]],
    undefined_ok: Sequence[str] = ("return_time_s", "return_after_cpa_s"),
) -> None:
    """Refuse per-scenario metric rows (``metrics.json``) with undefined (``None``) values.

    ``None`` is allowed only for the metrics in ``undefined_ok`` (e.g. no return time, either
    definition).

    Raises:
        SimulationError: naming the scenario and the metric.
    """
    for row in rows:
        flat: dict[str, Any] = {}
        for key, value in row.items():
            if isinstance(value, Mapping):
                flat.update({f"{key}.{k}": v for k, v in value.items()})
            else:
                flat[key] = value
        for key, value in flat.items():
            if value is None and key not in undefined_ok:
                raise SimulationError(
                    f"scenario {row.get('index')} ({row.get('label')}): metric {key} is not "
                    "finite (NaN or infinite); no metrics were written"
                )
