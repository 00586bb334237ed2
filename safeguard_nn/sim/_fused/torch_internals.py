"""Every use of private torch internals by the fused engine, in one module.

The fused engine (:mod:`safeguard_nn.sim._fused`) compiles with AOTInductor and calls the
compiled code through its C++ runner. What it needs of torch beyond the public API is here and
nowhere else:

* ``torch._inductor.aoti_compile_and_package`` / ``aoti_load_package`` and the loaded
  package's ``loader.run`` (:func:`compile_package`, :func:`load_runner`);
* ``torch._inductor.config`` (the options a package is compiled with, the thread count of its
  kernels) and ``torch._inductor.cpu_vec_isa`` (:func:`inductor_options`, :func:`machine_tag`);
* the hook on ``torch._inductor.codecache.AotCodeCompiler.compile`` through which the generated
  C++ wrapper is rewritten before it is compiled (:func:`rewriting_wrappers`; the rewrite itself
  is string processing in :mod:`safeguard_nn.sim._fused.wrapper_rewrite`);
* ``torch.fx.Graph._codegen`` (:func:`plain_signature`) and the logger of the package loader.

The hook depends on the form of code torch generates, so it is applied only on the torch
versions it was tested on (:data:`TESTED_TORCH_VERSIONS`, :func:`rewrite_supported`): elsewhere
the generated wrapper is compiled unchanged and one warning says so. After a torch upgrade run
``tests/test_aoti_wrapper.py`` and ``tests/test_fused_rk4.py`` at the new version, then add it
(docs/decisions.md).
"""

from __future__ import annotations

import logging
import platform
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import torch
from torch import Tensor

log = logging.getLogger(__name__)

__all__ = [
    "TESTED_TORCH_VERSIONS",
    "Rewrite",
    "Runner",
    "compile_package",
    "export",
    "inductor_options",
    "load_runner",
    "machine_tag",
    "plain_signature",
    "rewrite_supported",
    "rewriting_wrappers",
    "torch_version",
]

#: torch versions (major.minor) on which the wrapper rewrite was tested:
#: ``tests/test_aoti_wrapper.py`` and ``tests/test_fused_rk4.py`` passed there. On any other
#: version wrappers are compiled as generated (correct, ≈ 20–27 % slower per call).
TESTED_TORCH_VERSIONS: tuple[str, ...] = ("2.13",)

#: A loaded package's entry point: ``run(inputs) -> outputs``.
Runner = Callable[[list[Tensor]], list[Tensor]]
#: A wrapper rewrite: ``rewrite(code) -> (new code, tensor handles removed per call)``.
Rewrite = Callable[[str], tuple[str, int]]

_noted: set[str] = set()  # torch versions for which the rewrite-off line was written


def torch_version() -> str:
    """major.minor of the running torch (``"2.13"`` for ``2.13.0+cpu``)."""
    return ".".join(torch.__version__.split("+")[0].split(".")[:2])


def rewrite_supported() -> bool:
    """Whether the running torch is in :data:`TESTED_TORCH_VERSIONS`; if not, one warning per
    process says that the wrapper rewrite is off and why."""
    version = torch_version()
    if version in TESTED_TORCH_VERSIONS:
        return True
    if version not in _noted:
        _noted.add(version)
        log.warning(
            "AOTInductor wrapper rewrite is off: torch %s is not among the versions it was "
            "tested on (%s); wrappers are compiled as generated (correct, ≈ 20-27 %% slower "
            "per call; docs/decisions.md)",
            version,
            ", ".join(TESTED_TORCH_VERSIONS),
        )
    return False


def machine_tag() -> str:
    """What the generated code depends on besides the graph: the CPU's vector ISA, the threads
    its kernels are compiled for (Inductor's ``cpp.threads``, else torch's), the torch version."""
    from torch._inductor.cpu_vec_isa import pick_vec_isa

    threads = torch._inductor.config.cpp.threads
    threads = threads if threads > 0 else torch.get_num_threads()
    return f"{platform.machine()}|{pick_vec_isa()}|{threads}|{torch.__version__}"


class _DropIsaNotice(logging.Filter):
    """Hide the loader's ISA-mismatch notice for packages compiled without vectorisation."""

    def filter(self, record: logging.LogRecord) -> bool:
        return "INVALID_VEC_ISA" not in record.getMessage()


@contextmanager
def inductor_options(options: Mapping[str, Any]) -> Iterator[None]:
    """Inductor ``options`` patched in, torch's export/packaging deprecation notices and the
    loader's ISA notice silenced, while active."""
    loader_log = logging.getLogger("torch.export.pt2_archive._package")
    notice = _DropIsaNotice()
    loader_log.addFilter(notice)
    try:
        with warnings.catch_warnings(), torch._inductor.config.patch(dict(options)):
            warnings.simplefilter("ignore", FutureWarning)
            warnings.simplefilter("ignore", DeprecationWarning)
            yield
    finally:
        loader_log.removeFilter(notice)


def export(gm: torch.fx.GraphModule, args: Sequence[Tensor]) -> torch.export.ExportedProgram:
    """``gm`` exported at ``args`` (non-strict)."""
    return torch.export.export(gm, tuple(args), strict=False)


def compile_package(ep: torch.export.ExportedProgram, path: str) -> None:
    """Compile ``ep`` with AOTInductor into the package ``path`` (the current Inductor options)."""
    torch._inductor.aoti_compile_and_package(ep, package_path=path)


def load_runner(path: str | Path) -> Runner:
    """The entry point ``run(inputs) -> outputs`` of the package at ``path``."""
    run: Runner = torch._inductor.aoti_load_package(str(path)).loader.run
    return run


def plain_signature(gm: torch.fx.GraphModule) -> None:
    """Give ``gm`` a plain positional signature (no pytree codegen) and recompile it."""
    gm.graph._codegen = torch.fx.graph.CodeGen()
    gm.recompile()


@contextmanager
def rewriting_wrappers(rewrite: Rewrite) -> Iterator[list[int]]:
    """While active, AOTInductor compiles ``rewrite(wrapper_code)`` instead of the generated
    wrapper (through a hook on ``AotCodeCompiler.compile``).

    Yields a list that collects the number of handles removed per compiled wrapper. If the hook
    cannot be installed (another torch layout) or ``rewrite`` raises, that wrapper is compiled
    as generated (a warning) and 0 is recorded.
    """
    removed: list[int] = []
    try:
        from torch._inductor.codecache import AotCodeCompiler

        original = AotCodeCompiler.__dict__["compile"]
    except (ImportError, KeyError):
        log.warning("no AotCodeCompiler.compile in this torch: wrappers are compiled as generated")
        yield removed
        return

    def compile(cls: Any, graph: Any, wrapper_code: str, *args: Any, **kwargs: Any) -> Any:
        try:
            code, n = rewrite(wrapper_code)
        except Exception as err:  # the rewrite is an optimisation: never the reason to fail
            log.warning("the wrapper rewrite failed (%r): compiled as generated", err)
            code, n = wrapper_code, 0
        removed.append(n)
        return original.__func__(cls, graph, code, *args, **kwargs)

    AotCodeCompiler.compile = classmethod(compile)  # type: ignore[method-assign,assignment]
    try:
        yield removed
    finally:
        AotCodeCompiler.compile = original  # type: ignore[method-assign]
