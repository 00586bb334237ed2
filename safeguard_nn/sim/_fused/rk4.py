"""The fused fixed-step integrator: torchdiffeq's rk4 scheme with AOT-compiled stages.

``sim.engine=fused`` (the default with ``sim.method=rk4`` and ``sim.compile=true``) integrates the
closed loop with the same scheme as torchdiffeq's ``rk4`` — the 3/8-rule Runge–Kutta method
(Kutta 1901; torchdiffeq's ``rk4_alt_step_func``)::

    k1 = f(y),  k2 = f(y + h k1/3),  k3 = f(y + h (k2 − k1/3)),  k4 = f(y + h (k1 − k2 + k3)),
    y⁺ = y + h (k1 + 3 k2 + 3 k3 + k4) / 8

but calls f through the AOTInductor-compiled functions of :mod:`safeguard_nn.sim._fused.aoti`
(each call one stage, its state combination y + h Σ aᵢⱼ kⱼ included, so the loop runs no
per-stage tensor operation) and differentiates the solution with the **discrete adjoint** of
exactly this scheme (reverse sweep over the stored stage states, one compiled VJP per stage, its
cotangent combination included), so the gradient equals autograd's through the same steps to
rounding error. It needs output times on the step grid
(tᵢ = t₀ + kᵢ h; :meth:`FusedRK4.solve` raises ValueError otherwise) and an autonomous closed
loop (both of the package's are); :func:`safeguard_nn.assembly.build.uses_fused` sends every other
configuration to torchdiffeq (:func:`safeguard_nn.sim.solve.simulate`). If compiling fails, the
solver logs a warning and runs torchdiffeq's eager rk4 instead: that is, if AOTInductor itself
fails or a compiled package differs from eager evaluation even with its wrapper as generated
(a failing or differing wrapper rewrite only costs the rewrite:
:mod:`safeguard_nn.sim._fused.packages`). docs/benchmarks.md has the figures.
"""

from __future__ import annotations

import itertools
import logging
import math
from typing import Any

import torch
from torch import Tensor, nn
from torchdiffeq import odeint

from safeguard_nn.sim._fused.aoti import CompiledFunctions, TensorSlots, _combine, signature

log = logging.getLogger(__name__)

__all__ = ["FusedRK4", "step_indices"]


def step_indices(t: Tensor, step: float) -> list[int]:
    """Step numbers kᵢ with tᵢ = t₀ + kᵢ h; ValueError if an output time is off the grid."""
    rel = ((t.detach().double() - t.detach().double()[0]) / step).tolist()
    idx = [round(r) for r in rel]
    bad = [r for r, k in zip(rel, idx, strict=True) if abs(r - k) > 1e-6]
    if bad or any(b <= a for a, b in itertools.pairwise(idx)):
        raise ValueError(
            f"the fused rk4 needs increasing output times on the step grid (h = {step} s); "
            "use sim.engine=torchdiffeq for other output times"
        )
    return idx


class FusedRK4:
    """3/8-rule rk4 over a closed loop with AOT-compiled f and VJP, and a discrete adjoint.

    Args:
        system: autonomous closed loop (``forward(t, x)`` ignores t).
        step_s: fixed step h [s].
    """

    def __init__(self, system: nn.Module, step_s: float) -> None:
        if not (math.isfinite(step_s) and step_s > 0):
            raise ValueError(f"step must be > 0, got {step_s}")
        self.system = system
        self.step = float(step_s)
        self._fns: CompiledFunctions | None = None
        self.fallback: str | None = None  # why torchdiffeq runs instead, after a failed compile

    def functions(self, x0: Tensor) -> tuple[CompiledFunctions, TensorSlots]:
        """The compiled functions for the current shapes (re-traced when they change)."""
        slots = TensorSlots(self.system)
        if self._fns is None or self._fns.signature != signature(slots, x0):
            self._fns = CompiledFunctions(self.system, x0, slots)
        return self._fns, slots

    def solve(self, x0: Tensor, t: Tensor) -> Tensor:
        """Solution (N, S, n) at the output times t [s] (N,) from x0 (S, n).

        See :meth:`solve_with_record`, of which this is the solution.
        """
        return self.solve_with_record(x0, t)[0]

    def solve_with_record(self, x0: Tensor, t: Tensor) -> tuple[Tensor, Tensor | None]:
        """Solution (N, S, n) at the output times t [s] (N,) from x0 (S, n), and the guidance
        records (N, S, m) of the closed loop's evaluations at those states (None if the
        system has no ``forward_with_record``, or torchdiffeq ran; never differentiable).

        Raises ValueError for output times off the step grid. If compiling fails (no C++
        compiler, an unsupported operation), a warning is logged and this solver runs
        torchdiffeq's eager rk4 from then on (same scheme, same results, slower). Gradients
        flow to x0 and to the module's parameters; a buffer or plain tensor attribute that
        requires grad makes this call run torchdiffeq instead.
        """
        idx = step_indices(t, self.step)
        grad = torch.is_grad_enabled()
        x0c = x0.contiguous()  # the layout the functions are compiled for
        if self.fallback is None:
            try:
                fns, slots = self.functions(x0c)
                current = slots.tensors()
                params = [current[i] for i in fns.grad_indices]
                needs = grad and (x0.requires_grad or any(p.requires_grad for p in params))
                if needs:
                    fns.ensure_vjp()
            except Exception as err:  # no compiler, an unsupported op, ...: stay usable
                self.fallback = f"{type(err).__name__}: {err}"
                log.warning(
                    "fused rk4 unavailable (%s); torchdiffeq rk4 runs instead", self.fallback
                )
        if self.fallback is None:
            grad_set = set(fns.grad_indices)
            other = [v for i, v in enumerate(current) if i not in grad_set and v.requires_grad]
            if grad and other:
                log.info("a non-parameter tensor requires grad: this solve runs torchdiffeq")
        if self.fallback is not None or (grad and other):
            opts = {"step_size": self.step}
            return odeint(self.system, x0, t, method="rk4", options=opts), None
        values = [v.detach() for v in current]
        if needs:
            out, rec = _Solve.apply(self, fns, values, idx, x0c, *params)
            return out, (rec if fns.records else None)
        with torch.no_grad():
            return _forward(fns, values, x0c.detach(), self.step, idx, store=None)


def _weights(y: Tensor, h: float) -> dict[str, Tensor]:
    """The (4,) combination weights of the stages (forward) and of the stage cotangents
    (adjoint) of the 3/8 rule, for step h (module docstring)."""
    rows = {
        "none": (0.0, 0.0, 0.0, 0.0),
        "y2": (h / 3, 0.0, 0.0, 0.0),  # y + h k1/3
        "y3": (-h / 3, h, 0.0, 0.0),  # y + h (k2 − k1/3)
        "y4": (h, -h, h, 0.0),  # y + h (k1 − k2 + k3)
        "next": (h / 8, 3 * h / 8, 3 * h / 8, h / 8),  # y + h (k1 + 3 k2 + 3 k3 + k4)/8
        # cotangents of k4, k3, k2, k1 from ā (a) and the stage gradients g4, g3, g2:
        "ct4": (h / 8, 0.0, 0.0, 0.0),  # ā h/8
        "ct3": (3 * h / 8, h, 0.0, 0.0),  # ā 3h/8 + h g4
        "ct2": (3 * h / 8, -h, h, 0.0),  # ā 3h/8 + h (g3 − g4)
        "ct1": (h / 8, h, -h / 3, h / 3),  # ā h/8 + h g4 + h (g2 − g3)/3
    }
    return {k: torch.tensor(v, dtype=y.dtype, device=y.device) for k, v in rows.items()}


def _forward(
    fns: CompiledFunctions,
    values: list[Tensor],
    y: Tensor,
    h: float,
    idx: list[int],
    store: list[tuple[Tensor, Tensor, Tensor, Tensor]] | None,
) -> tuple[Tensor, Tensor | None]:
    """The rk4 sweep: the solution at the output steps ``idx`` and, when the stage returns
    them, the guidance records there; appends (y, Y2, Y3, Y4) of each step to ``store``.

    Every stage is one call of the compiled stage function, which also forms the stage state;
    the next step's start y⁺ comes with its k1 (and its record) from the same kind of call.
    """
    stage = fns.bind(values)
    w = _weights(y, h)
    outs: list[Tensor] = []
    recs: list[Tensor] = []
    j, last = 0, idx[-1]
    y, k1, *rec = stage(y, y, y, y, y, w["none"])
    while j < len(idx) and idx[j] == 0:
        outs.append(y)
        recs += rec
        j += 1
    for k in range(1, last + 1):
        y2, k2, *_ = stage(y, k1, y, y, y, w["y2"])
        y3, k3, *_ = stage(y, k1, k2, y, y, w["y3"])
        y4, k4, *_ = stage(y, k1, k2, k3, y, w["y4"])
        if store is not None:
            store.append((y, y2, y3, y4))
        if k < last or fns.records:  # the record at the end point needs its evaluation
            y, k1, *rec = stage(y, k1, k2, k3, k4, w["next"])
        else:  # the last step: the same combination, but no f at the end point
            y = y + _combine(w["next"], (k1, k2, k3, k4))
        while j < len(idx) and idx[j] == k:
            outs.append(y)
            recs += rec
            j += 1
    return torch.stack(outs), (torch.stack(recs) if recs else None)


class _Solve(torch.autograd.Function):
    """Solution of the fused rk4 with the scheme's discrete adjoint as backward."""

    @staticmethod
    def forward(
        ctx: Any,
        solver: FusedRK4,
        fns: CompiledFunctions,
        values: list[Tensor],
        idx: list[int],
        x0: Tensor,
        *params: Tensor,
    ) -> tuple[Tensor, Tensor]:
        """The rk4 sweep, keeping the stage states for the backward; the solution and the
        records (an empty tensor without), which are not differentiable."""
        store: list[tuple[Tensor, Tensor, Tensor, Tensor]] = []
        out, rec = _forward(fns, values, x0.detach(), solver.step, idx, store)
        ctx.solver, ctx.fns, ctx.values, ctx.idx, ctx.store = solver, fns, values, idx, store
        ctx.shapes = [p.shape for p in params]
        rec = rec if rec is not None else out.new_zeros(0)
        ctx.mark_non_differentiable(rec)
        return out, rec

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx: Any, grad_out: Tensor, _grad_rec: Tensor | None) -> tuple[Tensor | None, ...]:
        """Reverse sweep: the adjoint of every step, from the last output to t₀."""
        if ctx.store is None:
            raise RuntimeError("the fused rk4 solution was already backpropagated once")
        h, idx = ctx.solver.step, ctx.idx
        # the compiled VJP reads its inputs as contiguous (AOTInductor does not check strides):
        # a cotangent through e.g. xs.transpose(1, 2) arrives with another dense layout
        grad_out = grad_out.contiguous()
        vjp = ctx.fns.bind_vjp(ctx.values)
        store = ctx.store
        a = torch.zeros_like(grad_out[0])
        acc = a.new_zeros(ctx.fns.n_flat)
        w = _weights(a, h)
        j = len(idx) - 1
        for k in range(idx[-1], 0, -1):  # adjoint of step k-1 → k
            while j >= 0 and idx[j] == k:
                a = a + grad_out[j]
                j -= 1
            y1, y2, y3, y4 = store[k - 1]
            # s (the new ā) and acc collect every stage's share; ā of this step is a
            g4, s, acc = vjp(y4, a, a, a, a, w["ct4"], a, acc)
            g3, s, acc = vjp(y3, a, g4, a, a, w["ct3"], s, acc)
            g2, s, acc = vjp(y2, a, g4, g3, a, w["ct2"], s, acc)
            _, a, acc = vjp(y1, a, g4, g3, g2, w["ct1"], s, acc)
        while j >= 0 and idx[j] == 0:
            a = a + grad_out[j]
            j -= 1
        ctx.store = None
        grads: list[Tensor | None] = []
        offset = 0
        for shape in ctx.shapes:
            n = math.prod(shape)
            grads.append(acc[offset : offset + n].view(shape))
            offset += n
        return (None, None, None, None, a if ctx.needs_input_grad[4] else None, *grads)
