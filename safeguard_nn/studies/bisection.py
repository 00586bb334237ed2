"""The one search for the smallest safe value of a parameter: bracket it, then bisect.

Both searches assume that "safe" is (mostly) monotone in the parameter x: unsafe below some
value, safe above it. They keep a bracket [lo, hi] with lo unsafe and hi safe and halve it
(``mid = (lo + hi)/2``: mid becomes hi if safe, else lo) until ``hi − lo < tol`` or the result
at hi is ``good_enough``; the answer is hi, so it is always a value found safe.

- :func:`smallest_safe`: from an initial bracket that is widened as needed: hi is doubled
  while unsafe (lo follows it), then lo is halved while safe (down to ``tol``). Used for a of
  tanh(B/a) (:func:`safeguard_nn.studies.paper_comparison.find_a_min`).
- :func:`smallest_safe_on_grid`: an ascending grid is evaluated up to its first safe value,
  which brackets the answer with the grid value before it. Used for the guidance margin
  (:func:`safeguard_nn.studies.safety.find_margin`).

``evaluate(x)`` is called once per evaluation (no caching: the history lists every call, in
order) and at most ``max_evaluations`` times.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Generic, TypeVar

__all__ = ["SafeSearch", "smallest_safe", "smallest_safe_on_grid"]

R = TypeVar("R")


@dataclass
class SafeSearch(Generic[R]):
    """Outcome of a search.

    Attributes:
        value: the smallest value found safe (the upper end of the final bracket); None if no
            evaluated value was safe.
        lower: the largest value known to be unsafe (the lower end of the bracket); None if
            none was evaluated below ``value``.
        history: every evaluation ``(x, evaluate(x))`` in order.
    """

    value: float | None
    lower: float | None
    history: list[tuple[float, R]] = field(default_factory=list)


class _Probe(Generic[R]):
    """``evaluate`` with a bound on the number of calls and a record of every call."""

    def __init__(self, evaluate: Callable[[float], R], max_evaluations: int, name: str) -> None:
        self.evaluate = evaluate
        self.max_evaluations = max_evaluations
        self.name = name
        self.history: list[tuple[float, R]] = []

    def __call__(self, x: float) -> R:
        if len(self.history) >= self.max_evaluations:
            raise RuntimeError(f"{self.name}: no result within {self.max_evaluations} evaluations")
        r = self.evaluate(x)
        self.history.append((x, r))
        return r


def _bisect(
    probe: _Probe[R],
    safe: Callable[[R], bool],
    lo: float,
    hi: float,
    r_hi: R,
    tol: float,
    good_enough: Callable[[R], bool] | None,
) -> tuple[float, float]:
    """Halve [lo (unsafe), hi (safe)] until ``hi − lo < tol`` or ``good_enough(r_hi)``."""
    while not (good_enough is not None and good_enough(r_hi)) and hi - lo >= tol:
        mid = 0.5 * (lo + hi)
        r = probe(mid)
        if safe(r):
            hi, r_hi = mid, r
        else:
            lo = mid
    return lo, hi


def smallest_safe(
    evaluate: Callable[[float], R],
    safe: Callable[[R], bool],
    lo: float,
    hi: float,
    tol: float,
    good_enough: Callable[[R], bool] | None = None,
    max_evaluations: int = 60,
    name: str = "smallest_safe",
) -> SafeSearch[R]:
    """Smallest safe x from the bracket [lo, hi], widened as needed (module docstring).

    Args:
        evaluate: x → result (e.g. a minimum clearance).
        safe: whether a result is safe.
        lo, hi: initial bracket; hi is doubled while unsafe, lo halved while safe.
        tol: stop when the bracket is narrower than ``tol``; also the smallest lo tried (a lo
            below ``tol`` that is still safe is the answer).
        good_enough: stop as soon as the result at hi satisfies it (e.g. clearance ≤ 1 cm).
        max_evaluations: bound on the calls of ``evaluate``; beyond it, RuntimeError.
        name: names the search in that error.
    """
    probe = _Probe(evaluate, max_evaluations, name)
    r_hi = probe(hi)
    while not safe(r_hi):
        lo, hi = hi, 2 * hi
        r_hi = probe(hi)
    while safe(r_lo := probe(lo)):
        if lo < tol:
            return SafeSearch(lo, None, probe.history)
        hi, r_hi, lo = lo, r_lo, lo / 2
    lo, hi = _bisect(probe, safe, lo, hi, r_hi, tol, good_enough)
    return SafeSearch(hi, lo, probe.history)


def smallest_safe_on_grid(
    evaluate: Callable[[float], R],
    safe: Callable[[R], bool],
    grid: Sequence[float],
    tol: float,
    max_evaluations: int = 40,
    name: str = "smallest_safe_on_grid",
) -> SafeSearch[R]:
    """Smallest safe x: the grid (sorted ascending) up to its first safe value, then bisection.

    The first safe grid value and the grid value before it (unsafe) are bisected until
    ``hi − lo < tol``. If the first grid value is safe it is the answer (``lower`` None); if
    none is, ``value`` is None and ``lower`` the largest grid value.
    """
    probe = _Probe(evaluate, max_evaluations, name)
    lo: float | None = None
    for x in sorted(float(g) for g in grid):
        r = probe(x)
        if safe(r):
            if lo is None:
                return SafeSearch(x, None, probe.history)
            lo, hi = _bisect(probe, safe, lo, x, r, tol, None)
            return SafeSearch(hi, lo, probe.history)
        lo = x
    return SafeSearch(None, lo, probe.history)
