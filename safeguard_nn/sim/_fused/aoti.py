"""Ahead-of-time compilation of a closed loop's right-hand side and its VJP (AOTInductor).

The fused integrator (:mod:`safeguard_nn.sim._fused.rk4`) calls the right-hand side f(x) 3,600 times
per training iteration on (81, 15) tensors, where ``torch.compile``'s per-call Python work
(guards, the Inductor wrapper, AOT autograd) costs more than the arithmetic. Here the two
functions it needs are compiled once into C++ with AOTInductor and called through its C++ runner:

* the **stage** ``stage(y, k₁, k₂, k₃, k₄, w, *tensors) -> (ỹ, f(ỹ))`` with
  ỹ = y + Σᵢ wᵢ kᵢ: one Runge–Kutta stage, its state combination included (w = 0: f(y)); for a
  closed loop with ``forward_with_record`` also the guidance record at ỹ
  (:mod:`safeguard_nn.guidance.record`), so that the trajectory needs no second evaluation;
* the **stage VJP** ``vjp(x, a, g_A, g_B, g_C, w, s, q, *tensors) -> (g, s + g, q + flat ctᵀ
  ∂f/∂φ)`` with ct = w₀ a + w₁ g_A + w₂ g_B + w₃ g_C and g = ctᵀ ∂f/∂x, for the parameters φ
  that require grad (s and q: the adjoint sweep's running sums). It recomputes f inside; it is
  compiled on first use, as scalar code (:data:`VJP_INDUCTOR_OPTIONS`).

The combinations are inside the graphs so that the integrator's step loop runs no tensor
operation of its own (they were ≈ 80 ms per forward sweep as separate eager operations).

Every tensor the module holds (parameters, buffers, and plain tensor attributes such as the path
tables, the obstacles and the current, found by :class:`TensorSlots`) is an explicit input, so
in-place or replaced data (a new current each iteration, new network weights) is always seen.
Python numbers on the modules (autopilot gains, Δ, μ, ...) are baked into the graph, and the
integrator re-traces when one changes (:meth:`TensorSlots.signature`). The closed loops are
autonomous, so f is traced at t = 0.

Compiled packages are cached on disk under ``$SAFEGUARD_NN_CACHE_DIR`` (default
``~/.cache/safeguard_nn/aoti``) by :mod:`safeguard_nn.sim._fused.packages`, which checks every
freshly compiled one against eager evaluation of its graph first (at the traced state and slot
tensors, with seeded random k's / cotangents), keyed by the traced graph, every constant in it,
the input shapes and dtypes, the CPU's vector ISA, the thread count, the torch version and
whether the wrapper rewrite is on (private torch internals:
:mod:`safeguard_nn.sim._fused.torch_internals`); a cold compile
takes ≈ 17 s (stage) + 23 s (VJP) on two cores for the Otter closed loop, a warm start (trace +
load) ≈ 5 s. Delete the folder to reclaim its space (a few MB per shape).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from types import MappingProxyType
from typing import Any

import torch
from torch import Tensor, nn

from safeguard_nn.sim._fused import torch_internals as internals
from safeguard_nn.sim._fused.packages import cache_dir, load_or_compile
from safeguard_nn.sim._fused.slots import TensorSlots

__all__ = [
    "CompiledFunctions",
    "TensorSlots",
    "cache_dir",
    "has_record",
    "signature",
    "stage_options",
]

#: Inductor options of the VJP: scalar code. Its fused kernels loop over the scenarios with
#: inner dimensions of 2–21, where 16-lane masked vectors cost more than they save (VJP
#: 277 → 212 µs per call on the 81 paper scenarios; the right-hand side keeps vectorisation:
#: 103 vs 118 µs; docs/benchmarks.md).
#: Both graphs also use Inductor's ``memory_planning``: their ~40 (right-hand side) and ~115
#: (VJP) intermediate buffers come out of one planned pool per call instead of one malloc each
#: (glibc malloc/free were ≈ 25 % of a call in ``perf``; iteration 1.54 → 1.48 s).
VJP_INDUCTOR_OPTIONS: Mapping[str, Any] = MappingProxyType(
    {"cpp.simdlen": 1, "memory_planning": True}
)
#: Inductor options of the stage (see :data:`VJP_INDUCTOR_OPTIONS`).
STAGE_INDUCTOR_OPTIONS: Mapping[str, Any] = MappingProxyType({"memory_planning": True})
#: Below this many rows (scenarios) the kernels are compiled single-threaded (``cpp.threads =
#: 1``) whatever torch's thread count: on the 81 paper scenarios an OpenMP region per loop costs
#: more than it shares (docs/benchmarks.md), while the eager parts around the solver (trajectory,
#: loss) still use every thread. Larger batches (e.g. 10,000 unicycles) use torch's threads.
PARALLEL_MIN_ROWS = 1024
#: Weights w of the check of a freshly compiled stage (small: ỹ stays near the traced state)
#: and of its VJP (:mod:`safeguard_nn.sim._fused.packages`).
_STAGE_CHECK_W = (1e-3, 2e-3, 3e-3, 4e-3)
_VJP_CHECK_W = (1.0, 0.5, 0.25, 0.125)


def stage_options(system: nn.Module, rows: int) -> dict[str, Any]:
    """Inductor options of the stage of ``system`` over ``rows`` rows.

    :data:`STAGE_INDUCTOR_OPTIONS`, single-threaded below :data:`PARALLEL_MIN_ROWS` rows, and
    from there on the closed loop's own ``large_batch_stage_options`` (a mapping) if it has
    them (:class:`~safeguard_nn.vehicles.unicycle.UnicycleClosedLoop` does).
    """
    if rows < PARALLEL_MIN_ROWS:
        return {**STAGE_INDUCTOR_OPTIONS, **_thread_options(rows)}
    return {**STAGE_INDUCTOR_OPTIONS, **getattr(system, "large_batch_stage_options", {})}


def _thread_options(rows: int) -> dict[str, Any]:
    """``cpp.threads = 1`` below :data:`PARALLEL_MIN_ROWS` rows, else none (torch's threads)."""
    return {"cpp.threads": 1} if rows < PARALLEL_MIN_ROWS else {}


def signature(slots: TensorSlots, x: Tensor) -> tuple[Any, ...]:
    """What a compiled pair depends on: the slots' :meth:`TensorSlots.signature` and x."""
    return (slots.signature(), tuple(x.shape), x.stride(), x.dtype, x.device)


class CompiledFunctions:
    """The AOT-compiled stage and (compiled on first use) its VJP, at one shape (module doc).

    Only the slots a function reads are passed to it: unused placeholders are pruned from the
    graphs, so that the runner converts fewer inputs per call.
    """

    def __init__(self, system: nn.Module, x: Tensor, slots: TensorSlots | None = None) -> None:
        self.system, self.x = system, x.detach()
        self.slots = slots if slots is not None else TensorSlots(system)
        self.signature = signature(self.slots, x)
        self.grad_indices = self.slots.grad_indices()
        self.records = has_record(system)  # the stage also returns the guidance record
        values = [t.detach() for t in self.slots.tensors()]
        self.n_flat = sum(values[i].numel() for i in self.grad_indices)
        rows = self.x.numel() // max(1, self.x.shape[-1]) if self.x.dim() else 1
        self._threads = _thread_options(rows)  # the VJP's; the stage's: stage_options
        lead = [*_distinct(self.x, 5), self.x.new_zeros(4)]
        gm = _trace_stage(system, self.slots, lead, values)
        self.stage_inputs = _prune(gm, len(lead))
        tail = [values[i] for i in self.stage_inputs]
        # checked at ỹ = x + Σ wᵢ kᵢ near x, so that the combination is checked too
        check = [self.x, *_probe(self.x, 4), self.x.new_tensor(_STAGE_CHECK_W), *tail]
        self._stage = load_or_compile(
            gm, [*lead, *tail], check, "stage", stage_options(system, rows)
        )
        self._vjp: internals.Runner | None = None
        self.vjp_inputs: list[int] = []

    def ensure_vjp(self) -> None:
        """Compile the VJP now (else on the first :meth:`bind_vjp`)."""
        if self._vjp is not None:
            return
        values = [t.detach() for t in self.slots.tensors()]
        x, a, g_a, g_b, g_c, acc = _distinct(self.x, 6)
        lead = [x, a, g_a, g_b, g_c, self.x.new_zeros(4), acc, self.x.new_zeros(self.n_flat)]
        gm = _trace_vjp(self.system, self.slots, self.grad_indices, lead, values)
        self.vjp_inputs = _prune(gm, len(lead))
        tail = [values[i] for i in self.vjp_inputs]
        a, g_a, g_b, g_c, acc = _probe(self.x, 5)  # a zero cotangent would check nothing
        w = self.x.new_tensor(_VJP_CHECK_W)
        check = [self.x, a, g_a, g_b, g_c, w, acc, _probe(lead[-1], 1)[0], *tail]
        opts = {**VJP_INDUCTOR_OPTIONS, **self._threads}
        self._vjp = load_or_compile(gm, [*lead, *tail], check, "vjp", opts)

    def bind(self, values: Sequence[Tensor]) -> Callable[..., list[Tensor]]:
        """``stage(y, k₁, k₂, k₃, k₄, w) -> [ỹ, f(ỹ)]`` (``[ỹ, f(ỹ), record(ỹ)]`` when
        :attr:`records`), ỹ = y + Σ wᵢ kᵢ (w: (4,)), with the slot tensors ``values``."""
        run, vf = self._stage, [values[i] for i in self.stage_inputs]

        def stage(*lead: Tensor) -> list[Tensor]:
            out: list[Tensor] = run([*lead, *vf])
            return out

        return stage

    def bind_vjp(self, values: Sequence[Tensor]) -> Callable[..., list[Tensor]]:
        """``vjp(y, a, g_A, g_B, g_C, w, s, q) -> [g, s + g, q + flat ctᵀ∂f/∂φ]`` with
        ct = w₀a + w₁g_A + w₂g_B + w₃g_C and g = ctᵀ∂f/∂y, with the slot tensors ``values``
        (q has :attr:`n_flat` entries)."""
        self.ensure_vjp()
        assert self._vjp is not None
        run, vv = self._vjp, [values[i] for i in self.vjp_inputs]

        def vjp(*lead: Tensor) -> list[Tensor]:
            out: list[Tensor] = run([*lead, *vv])
            return out

        return vjp


def has_record(system: nn.Module) -> bool:
    """Whether ``system`` has ``forward_with_record(t, x) -> (dx/dt, record)``
    (:mod:`safeguard_nn.guidance.record`): its compiled stage then returns the record too."""
    return callable(getattr(system, "forward_with_record", None))


def _rhs_fn(
    system: nn.Module, slots: TensorSlots, x: Tensor, record: bool = False
) -> Callable[..., tuple[Tensor, ...]]:
    """``rhs(x, *slot_tensors) -> (f(x),)``, or ``(f(x), record(x))`` with ``record``, at t = 0."""
    t0 = torch.zeros((), dtype=x.dtype, device=x.device)

    def rhs(x: Tensor, *tensors: Tensor) -> tuple[Tensor, ...]:
        with slots.swapped(tensors):
            if record:
                f, rec = system.forward_with_record(t0, x)  # type: ignore[operator]
                return f, rec
            return (system(t0, x),)

    return rhs


def _probe(x: Tensor, n: int) -> list[Tensor]:
    """n seeded random tensors like x: the inputs besides x and the slots at which a freshly
    compiled package is checked against eager evaluation (:mod:`.packages`)."""
    gen = torch.Generator(device=x.device).manual_seed(0)
    return [torch.randn(x.shape, generator=gen, dtype=x.dtype, device=x.device) for _ in range(n)]


def _distinct(x: Tensor, n: int) -> list[Tensor]:
    """n distinct tensors like x (make_fx would trace one tensor passed twice as one input)."""
    return [x] + [torch.zeros_like(x) for _ in range(n - 1)]


def _combine(w: Tensor, terms: Sequence[Tensor]) -> Tensor:
    """Σᵢ wᵢ termsᵢ for w (len(terms),)."""
    out = w[0] * terms[0]
    for i in range(1, len(terms)):
        out = out + w[i] * terms[i]
    return out


def _trace_stage(
    system: nn.Module, slots: TensorSlots, leading: Sequence[Tensor], values: Sequence[Tensor]
) -> torch.fx.GraphModule:
    """FX graph (aten level) of ``stage(y, k₁..k₄, w, *slot_tensors) -> (ỹ, f(ỹ)[, record])``
    (the record when the system :func:`has_record`), traced at
    ``leading`` and ``values``."""
    from torch.fx.experimental.proxy_tensor import make_fx

    rhs = _rhs_fn(system, slots, leading[0], record=has_record(system))

    def stage(
        y: Tensor, k1: Tensor, k2: Tensor, k3: Tensor, k4: Tensor, w: Tensor, *tensors: Tensor
    ) -> tuple[Tensor, ...]:
        ys = y + _combine(w, (k1, k2, k3, k4))
        return (ys, *rhs(ys, *tensors))

    with torch.no_grad():
        return make_fx(stage, tracing_mode="fake")(*leading, *values)


def _trace_vjp(
    system: nn.Module,
    slots: TensorSlots,
    grad_idx: list[int],
    leading: Sequence[Tensor],
    values: Sequence[Tensor],
) -> torch.fx.GraphModule:
    """FX graph of ``vjp(x, a, g_A, g_B, g_C, w, s, q, *slot_tensors) -> (g, s + g, q + flat
    ct ∂f/∂φ)``, traced at ``leading`` = (x, a, g_A, g_B, g_C, w, s, q) and ``values``.

    ct = w₀a + w₁g_A + w₂g_B + w₃g_C; g = ctᵀ ∂f/∂x; φ are the slots ``grad_idx``; s and q are
    running sums that the integrator's adjoint sweep would otherwise update with separate
    (slower, per-call) tensor operations.
    """
    from torch.fx.experimental.proxy_tensor import make_fx

    rhs = _rhs_fn(system, slots, leading[0])

    def vjp(
        x: Tensor,
        a: Tensor,
        g_a: Tensor,
        g_b: Tensor,
        g_c: Tensor,
        w: Tensor,
        s: Tensor,
        q: Tensor,
        *tensors: Tensor,
    ) -> tuple[Tensor, Tensor, Tensor]:
        def f(x: Tensor, *grad_tensors: Tensor) -> Tensor:
            full = list(tensors)
            for i, g in zip(grad_idx, grad_tensors, strict=True):
                full[i] = g
            return rhs(x, *full)[0]

        _, pull = torch.func.vjp(f, x, *(tensors[i] for i in grad_idx))[:2]
        grads = pull(_combine(w, (a, g_a, g_b, g_c)))
        flat = [g.reshape(-1) for g in grads[1:]]
        return grads[0], s + grads[0], (q + torch.cat(flat)) if flat else q.clone()

    return make_fx(vjp, tracing_mode="fake")(*leading, *values)


def _prune(gm: torch.fx.GraphModule, leading: int) -> list[int]:
    """Drop unused slot placeholders (after ``leading`` fixed ones); the kept slot indices."""
    placeholders = [n for n in gm.graph.nodes if n.op == "placeholder"]
    keep = []
    for i, node in enumerate(placeholders[leading:]):
        if node.users:
            keep.append(i)
        else:
            gm.graph.erase_node(node)
    internals.plain_signature(gm)
    return keep
