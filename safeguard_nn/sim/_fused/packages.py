"""The fused engine's compiled packages: compiled, checked against eager evaluation, cached.

:func:`load_or_compile` returns the runner of a traced graph's AOTInductor package, from the
cache under ``$SAFEGUARD_NN_CACHE_DIR`` (default ``~/.cache/safeguard_nn/aoti``) or freshly
compiled. A fresh package goes through this chain before it is cached or used:

1. compiled with the wrapper rewrite (:mod:`~safeguard_nn.sim._fused.wrapper_rewrite`) where
   the torch version allows it (:func:`~safeguard_nn.sim._fused.torch_internals.rewrite_supported`),
   else as generated;
2. if the rewritten wrapper fails to compile: compiled again as generated (a warning); if
   nothing was rewritten the failure is AOTInductor's own and is raised;
3. evaluated once on its check inputs and compared with eager evaluation of the traced graph
   (every output, :func:`tolerance`); a rewritten package that differs is compiled again as
   generated (a warning) and checked again.

Anything raised here (a failed compile, a generated package that still differs from eager
evaluation) reaches :class:`~safeguard_nn.sim._fused.rk4.FusedRK4`, which logs a warning and
runs torchdiffeq's eager rk4 instead. A package loaded from the cache passed the check when it
was written and is not checked again, so calls pay nothing for it.

Processes that need the same package at once (parallel test workers, a torchrun job's ranks)
take turns through an advisory lock file beside it (POSIX ``flock``): the first compiles and
caches it, the others wait and load it, instead of each compiling its own copy.
"""

from __future__ import annotations

import contextlib
import hashlib
import logging
import os
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import torch
from torch import Tensor

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX: no lock, each process compiles its own
    fcntl = None  # type: ignore[assignment]

from safeguard_nn.sim._fused import torch_internals as internals
from safeguard_nn.sim._fused import wrapper_rewrite

log = logging.getLogger(__name__)

__all__ = ["cache_dir", "load_or_compile", "mismatch", "tolerance"]

#: Bump when the traced functions' calling convention changes (4: packages are checked against
#: eager evaluation before they are cached; older ones were not).
_CACHE_VERSION = "4"


def cache_dir() -> Path:
    """Where compiled packages are kept: ``$SAFEGUARD_NN_CACHE_DIR``, else
    ``~/.cache/safeguard_nn/aoti``, else (home not writable) a folder in the temp directory."""
    env = os.environ.get("SAFEGUARD_NN_CACHE_DIR")
    for path in ([Path(env)] if env else []) + [Path.home() / ".cache" / "safeguard_nn" / "aoti"]:
        try:
            path.mkdir(parents=True, exist_ok=True)
            if os.access(path, os.W_OK):
                return path
        except OSError:
            pass
    private = Path(tempfile.gettempdir()) / f"safeguard_nn_aoti_{os.getuid()}"
    private.mkdir(mode=0o700, exist_ok=True)
    if private.stat().st_uid != os.getuid():
        raise PermissionError(f"{private} belongs to another user; set SAFEGUARD_NN_CACHE_DIR")
    return private


def tolerance(dtype: torch.dtype) -> float:
    """Check tolerance (relative to an output's largest entry, plus absolute) for ``dtype``:
    1e-9 for float64, 1e-4 for float32, 1e-2 otherwise."""
    return {torch.float64: 1e-9, torch.float32: 1e-4}.get(dtype, 1e-2)


def mismatch(run: internals.Runner, gm: torch.fx.GraphModule, args: Sequence[Tensor]) -> str | None:
    """How the package ``run`` differs from eager evaluation of ``gm`` at ``args`` (None: it
    does not): output count, shape or dtype, non-finite entries, or the largest difference
    above ``tolerance · (1 + max |eager|)``."""
    with torch.no_grad():
        out = gm(*args)
        want = list(out) if isinstance(out, (tuple, list)) else [out]
        got = run(list(args))
    if len(got) != len(want):
        return f"{len(got)} outputs, eager {len(want)}"
    for i, (g, e) in enumerate(zip(got, want, strict=True)):
        if g.shape != e.shape or g.dtype != e.dtype:
            return f"output {i} is {tuple(g.shape)} {g.dtype}, eager {tuple(e.shape)} {e.dtype}"
        if e.numel() == 0:
            continue
        g64, e64 = g.detach().double(), e.detach().double()
        finite = torch.isfinite(e64)
        if not torch.equal(finite, torch.isfinite(g64)):
            return f"output {i} is non-finite where eager is not, or the other way round"
        if not bool(torch.equal(g64[~finite].nan_to_num(), e64[~finite].nan_to_num())):
            return f"output {i} has other infinities than eager"
        if not bool(finite.any()):
            continue
        err = float((g64 - e64)[finite].abs().max())
        scale = 1.0 + float(e64[finite].abs().max())
        if err > tolerance(e.dtype) * scale:
            return f"output {i} differs by {err:.3g} (tolerance {tolerance(e.dtype) * scale:.3g})"
    return None


def load_or_compile(
    gm: torch.fx.GraphModule,
    args: Sequence[Tensor],
    check_args: Sequence[Tensor],
    what: str,
    options: Mapping[str, Any] | None = None,
) -> internals.Runner:
    """The runner of ``gm``'s package compiled at ``args`` with Inductor ``options``: loaded
    from the cache, or compiled, checked at ``check_args`` (inputs like ``args``) and cached
    (module docstring)."""
    opts = dict(options or {})
    tag = "".join(f"-{k.split('.')[-1]}{v}" for k, v in sorted(opts.items()))
    what = f"{what}{tag}"
    with internals.inductor_options(opts):
        rewrite = internals.rewrite_supported()
        path = cache_dir() / f"{what}-{_key(gm, args, rewrite)}.pt2"
        with _exclusive(path):
            if path.exists():
                log.info("AOTInductor: %s loaded from %s", what, path)
                return internals.load_runner(path)
            log.info("AOTInductor: compiling the %s (cached as %s)", what, path)
            ep = internals.export(gm, args)
            fd, tmp = tempfile.mkstemp(suffix=".pt2", dir=path.parent)
            os.close(fd)
            try:
                run = _compile_checked(ep, gm, check_args, tmp, path.name, rewrite)
                os.replace(tmp, path)
            finally:
                if os.path.exists(tmp):
                    os.unlink(tmp)
            return run


@contextlib.contextmanager
def _exclusive(path: Path) -> Iterator[None]:
    """Hold an advisory lock on ``<path>.lock`` (module docstring); no-op where flock is absent."""
    if fcntl is None:  # pragma: no cover
        yield
        return
    with open(path.with_suffix(".lock"), "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def _compile_checked(
    ep: torch.export.ExportedProgram,
    gm: torch.fx.GraphModule,
    check_args: Sequence[Tensor],
    tmp: str,
    name: str,
    rewrite: bool,
) -> internals.Runner:
    """Compile ``ep`` into ``tmp`` (steps 1–3 of the module docstring); its checked runner."""
    rewritten = _compile(ep, tmp, name, rewrite)
    run = internals.load_runner(tmp)
    bad = mismatch(run, gm, check_args)
    if bad is not None and rewritten:
        log.warning(
            "AOTInductor: the package of %s with the rewritten wrapper differs from eager "
            "evaluation (%s); it is compiled and cached as generated (slower)",
            name,
            bad,
        )
        _compile(ep, tmp, name, rewrite=False)
        run = internals.load_runner(tmp)
        bad = mismatch(run, gm, check_args)
    if bad is not None:
        raise RuntimeError(f"AOTInductor: the compiled {name} differs from eager evaluation: {bad}")
    return run


def _compile(ep: torch.export.ExportedProgram, tmp: str, name: str, rewrite: bool) -> bool:
    """Compile ``ep`` into ``tmp``, with the wrapper rewrite if ``rewrite``, as generated if the
    rewritten wrapper fails; whether the package holds a rewritten wrapper."""
    if not rewrite:
        internals.compile_package(ep, tmp)
        return False
    removed: list[int] = []
    try:
        with internals.rewriting_wrappers(wrapper_rewrite.slim_wrapper) as removed:
            internals.compile_package(ep, tmp)
    except Exception as err:  # the rewrite is an optimisation: never the reason to fail
        if not any(removed):
            raise  # nothing was rewritten: AOTInductor itself failed
        log.warning(
            "AOTInductor: the rewritten wrapper failed (%s); %s is compiled and cached "
            "as generated (slower; delete it to retry)",
            err,
            name,
        )
        internals.compile_package(ep, tmp)
        return False
    log.debug("AOTInductor: %s tensor handles per call removed", removed)
    return any(removed)


def _key(gm: torch.fx.GraphModule, args: Sequence[Tensor], rewrite: bool) -> str:
    h = hashlib.sha256()
    version = wrapper_rewrite.VERSION if rewrite else "off"
    h.update(f"{_CACHE_VERSION}|{version}|{internals.machine_tag()}|".encode())
    h.update(gm.code.encode())
    for name, buf in sorted({**dict(gm.named_buffers()), **_constants(gm)}.items()):
        h.update(name.encode())
        h.update(str((tuple(buf.shape), buf.dtype)).encode())
        h.update(buf.detach().cpu().contiguous().numpy().tobytes())
    for a in args:
        h.update(str((tuple(a.shape), a.dtype, a.device.type)).encode())
    return h.hexdigest()[:32]


def _constants(gm: torch.fx.GraphModule) -> dict[str, Tensor]:
    out = {}
    for node in gm.graph.nodes:
        if node.op == "get_attr":
            val = getattr(gm, str(node.target))
            if isinstance(val, Tensor):
                out[str(node.target)] = val
    return out
