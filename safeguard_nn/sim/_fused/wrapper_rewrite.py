"""Handle-free intermediate buffers in AOTInductor's generated C++ wrapper (a source rewrite).

AOTInductor's CPU wrapper represents every intermediate buffer as a tensor handle: one per
buffer taken from a memory-planning pool (``aoti_torch__alloc_from_pool``) and one per view of
a concatenation or reused buffer (``reinterpret_tensor_wrapper``), each a heap-allocated
``TensorImpl`` that is created and destroyed on every call. The fused kernels only read the
handle's data pointer, so for the closed loop's stage (166 handles) and its VJP (234) this
bookkeeping was ≈ 0.2 µs per handle, about a third of a call (docs/benchmarks.md).

:func:`slim_wrapper` rewrites the generated ``run_impl`` so that every buffer whose only uses
are data pointers handed to fused kernels becomes a raw pointer into its pool (or into the
buffer it views). Buffers that reach an extern kernel (``mm``/``addmm``), an output or any other
use keep their handles, and so do the buffers they are views of; pointers go only into pool
memory (which lives until the pool's own reset, after every use), so without Inductor's
``memory_planning`` nothing changes. The rewrite is textual and conservative: a line it does
not recognise leaves the buffers in it as they are. This module is pure string processing: it is
hooked into AOTInductor by :func:`safeguard_nn.sim._fused.torch_internals.rewriting_wrappers`,
only on the torch versions it was tested on, and :mod:`safeguard_nn.sim._fused.packages`
compiles the wrapper as generated if the rewritten one fails to compile or its package differs
from eager evaluation. ``tests/test_aoti_wrapper.py`` checks it on hand-written snippets and
compiled packages against eager evaluation. Measured (81 paper
scenarios, one call): right-hand side ≈ 82 → 60 µs, VJP ≈ 188 → 155 µs.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

__all__ = ["VERSION", "slim_wrapper"]

#: Part of the compiled packages' cache key: bump when the rewrite changes.
VERSION = "1"

_BEGIN = "void AOTInductorModel::run_impl("
_END = "} // AOTInductorModel::run_impl"
_BUF = re.compile(r"\bbuf\d+\b")
_DECL = re.compile(r"^\s*AtenTensorHandle (tmp_tensor_handle_\d+);\s*$")
_POOL = re.compile(
    r"^(\s*)AOTI_TORCH_ERROR_CODE_CHECK\(aoti_torch__alloc_from_pool\((\w+), (\d+)L?, "
    r"[^&]*&(tmp_tensor_handle_\d+)\)\);\s*$"
)
_RAII = re.compile(r"^(\s*)auto (buf\d+) = RAIIAtenTensorHandle\((tmp_tensor_handle_\d+)\);\s*$")
_VIEW = re.compile(
    r"^(\s*)auto (buf\d+) = wrap_with_raii_handle_if_needed\(reinterpret_tensor_wrapper\("
    r"(\w+), \d+, \w+, \w+, (\d+)L?\)\);\s*//\s*(?:alias|reuse)\s*$"
)
_MOVE = re.compile(r"^(\s*)auto (buf\d+) = std::move\((buf\d+)\);\s*//\s*reuse\s*$")
_CAST = re.compile(r"\((const )?([A-Za-z_][\w:]*)\*\)\((buf\d+)\.data_ptr\(\)\)")
_RESET = re.compile(r"\b(buf\d+)\.reset\(\);\s*")
_SIZEOF = {"double": 8, "float": 4, "int64_t": 8, "int32_t": 4, "int16_t": 2, "int8_t": 1}
_SIZEOF |= {"uint8_t": 1, "bool": 1, "half": 2, "bfloat16": 2}


@dataclass
class _Buffer:
    kind: str  # "pool" | "view" | "move"
    line: int  # the line that becomes the pointer's definition
    base: str  # pool name (pool), viewed buffer (view), moved-from buffer (move)
    offset: int = 0  # bytes (pool) or elements of the base (view)
    defines: set[int] = field(default_factory=set)  # lines on which the name is defined
    drop: set[int] = field(default_factory=set)  # lines that go with the handle
    types: set[str] = field(default_factory=set)  # element types of its data-pointer casts
    other_use: bool = False


def slim_wrapper(code: str) -> tuple[str, int]:
    """Rewrite the ``run_impl`` of AOTInductor wrapper source ``code`` (module docstring).

    Returns:
        The new source and the number of tensor handles it no longer creates per call.
    """
    start, end = code.find(_BEGIN), code.find(_END)
    if start < 0 or end < start:
        return code, 0
    lines = code[start:end].split("\n")
    bufs = _parse(lines)
    convert = set(bufs) - _handles_needed(bufs)
    if not convert:
        return code, 0
    body = "\n".join(_rewrite(lines, bufs, convert))
    return code[:start] + body + code[end:], len(convert)


def _parse(lines: list[str]) -> dict[str, _Buffer]:
    """The buffers defined in ``lines``, with how each one is used."""
    bufs: dict[str, _Buffer] = {}
    decl: dict[str, int] = {}
    pool_of: dict[str, tuple[int, str, int]] = {}  # tmp handle -> (line, pool, offset)
    for i, line in enumerate(lines):
        if m := _DECL.match(line):
            decl[m.group(1)] = i
        elif m := _POOL.match(line):
            pool_of[m.group(4)] = (i, m.group(2), int(m.group(3)))
        elif (m := _RAII.match(line)) and m.group(3) in pool_of:
            at, pool, off = pool_of[m.group(3)]
            drop = {i} | ({decl[m.group(3)]} if m.group(3) in decl else set())
            bufs[m.group(2)] = _Buffer("pool", at, pool, off, defines={i}, drop=drop)
        elif m := _VIEW.match(line):
            bufs[m.group(2)] = _Buffer("view", i, m.group(3), int(m.group(4)), defines={i})
        elif m := _MOVE.match(line):
            bufs[m.group(2)] = _Buffer("move", i, m.group(3), defines={i})
    bases = {(b.line, b.base) for b in bufs.values() if b.kind != "pool"}
    for i, line in enumerate(lines):
        for m in _CAST.finditer(line):
            if m.group(3) in bufs:
                bufs[m.group(3)].types.add(m.group(2))
        rest = _RESET.sub("", _CAST.sub("", line))
        for name in _BUF.findall(rest):
            b = bufs.get(name)
            if b is not None and i not in b.defines and (i, name) not in bases:
                b.other_use = True  # an extern kernel, an output, anything else
    return bufs


def _handles_needed(bufs: dict[str, _Buffer]) -> set[str]:
    """Buffers that must stay tensor handles (a fixed point over views and moves)."""
    keep = {n for n, b in bufs.items() if b.other_use}
    keep |= {n for n, b in bufs.items() if b.kind == "view" and b.offset and _size(b) is None}
    # a pointer is only safe into pool memory (alive until the pool's own reset, after every
    # use): a view or move whose chain does not start at a pool buffer keeps its handle
    keep |= {n for n in bufs if _root(n, bufs) is None}
    changed = True
    while changed:
        changed = False
        for name, b in bufs.items():
            if b.kind == "pool" or b.base not in bufs:
                continue
            if b.kind == "view" and name in keep and b.base not in keep:
                keep.add(b.base)  # a kept view is made from its base's handle
                changed = True
            elif b.kind == "move" and (name in keep) != (b.base in keep):
                keep |= {name, b.base}  # one buffer under two names
                changed = True
    return keep


def _root(name: str, bufs: dict[str, _Buffer]) -> str | None:
    """The pool buffer at the start of ``name``'s chain of views and moves (None: none)."""
    seen: set[str] = set()
    while name in bufs and name not in seen:
        seen.add(name)
        b = bufs[name]
        if b.kind == "pool":
            return name
        name = b.base
    return None


def _size(b: _Buffer) -> int | None:
    """Element size of a buffer from the casts of its data pointer (None: unknown/mixed)."""
    sizes = {_SIZEOF.get(t) for t in b.types}
    return sizes.pop() if len(sizes) == 1 and None not in sizes else None


def _rewrite(lines: list[str], bufs: dict[str, _Buffer], convert: set[str]) -> list[str]:
    drop: set[int] = set()
    new: dict[int, str] = {}
    for name in convert:
        b = bufs[name]
        indent = lines[b.line][: len(lines[b.line]) - len(lines[b.line].lstrip())]
        if b.kind == "pool":
            drop |= b.drop
            ptr = f"static_cast<char*>({b.base}.data_ptr()) + {b.offset}"
        elif b.kind == "view":
            base = f"{b.base}_p" if b.base in convert else f"{b.base}.data_ptr()"
            ptr = f"static_cast<char*>({base}) + {b.offset * (_size(b) or 0)}"
        else:
            ptr = f"{b.base}_p"
        new[b.line] = f"{indent}void* {name}_p = {ptr};"

    def cast(m: re.Match[str]) -> str:
        if m.group(3) not in convert:
            return m.group(0)
        return f"({m.group(1) or ''}{m.group(2)}*)({m.group(3)}_p)"

    def reset(m: re.Match[str]) -> str:
        return "" if m.group(1) in convert else m.group(0)

    out = []
    for i, line in enumerate(lines):
        if i in new:
            out.append(new[i])
        elif i not in drop:
            text = _RESET.sub(reset, _CAST.sub(cast, line))
            if text.strip() or not line.strip():  # drop lines that held only removed resets
                out.append(text)
    return out
