"""The handle-free buffer rewrite of AOTInductor wrappers.

:mod:`safeguard_nn.sim._fused.wrapper_rewrite`, hooked in by
:func:`safeguard_nn.sim._fused.torch_internals.rewriting_wrappers`:

* on a hand-written ``run_impl`` in the generated code's form: which buffers become pointers
  (byte offsets into their pool, element offsets of views times the element size), which keep
  their handles (extern kernels, outputs, the bases of kept views, both names of a move,
  anything not in pool memory, views of unknown element size);
* the compile falls back to the generated wrapper only when the rewrite changed something, and
  a rewrite that raises leaves the wrapper as generated;
* a compiled graph with concatenations (views) and matrix products (extern kernels), with and
  without memory planning: the rewrite removes handles (only with planning: pointers go only
  into pools), and the package computes what eager PyTorch computes.
"""

from __future__ import annotations

import re
import tempfile
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, contextmanager
from pathlib import Path

import pytest
import torch
import torch._inductor.config as inductor_config
from torch import Tensor
from torch.fx.experimental.proxy_tensor import make_fx

from safeguard_nn.sim._fused import packages
from safeguard_nn.sim._fused import torch_internals as internals
from safeguard_nn.sim._fused.torch_internals import rewriting_wrappers
from safeguard_nn.sim._fused.wrapper_rewrite import slim_wrapper

RUN_IMPL = """\
// header: buf9 outside run_impl is left alone
void AOTInductorModel::run_impl(
    AtenTensorHandle* input_handles, AtenTensorHandle* output_handles) {
    auto arg0_1 = std::move(inputs[0]);
    RAIIAtenTensorHandle pool1(pool1_handle);
    AtenTensorHandle tmp_tensor_handle_0;
    AOTI_TORCH_ERROR_CODE_CHECK(aoti_torch__alloc_from_pool(pool1, 0, cached_torch_dtype_float64, 2, int_array_2, int_array_3, &tmp_tensor_handle_0));
    auto buf0 = RAIIAtenTensorHandle(tmp_tensor_handle_0);
    auto buf1 = wrap_with_raii_handle_if_needed(reinterpret_tensor_wrapper(buf0, 2, int_array_4, int_array_5, 0L));  // alias
    auto buf2 = wrap_with_raii_handle_if_needed(reinterpret_tensor_wrapper(buf0, 2, int_array_4, int_array_5, 3L));  // alias
    AtenTensorHandle tmp_tensor_handle_1;
    AOTI_TORCH_ERROR_CODE_CHECK(aoti_torch__alloc_from_pool(pool1, 1024L, cached_torch_dtype_float64, 2, int_array_2, int_array_3, &tmp_tensor_handle_1));
    auto buf3 = RAIIAtenTensorHandle(tmp_tensor_handle_1);
    auto buf4 = wrap_with_raii_handle_if_needed(reinterpret_tensor_wrapper(buf3, 2, int_array_4, int_array_5, 2L));  // alias
    AtenTensorHandle tmp_tensor_handle_2;
    AOTI_TORCH_ERROR_CODE_CHECK(aoti_torch__alloc_from_pool(pool1, 2048L, cached_torch_dtype_float64, 2, int_array_2, int_array_3, &tmp_tensor_handle_2));
    auto buf5 = RAIIAtenTensorHandle(tmp_tensor_handle_2);
    AtenTensorHandle tmp_tensor_handle_3;
    AOTI_TORCH_ERROR_CODE_CHECK(aoti_torch__alloc_from_pool(pool1, 4096L, cached_torch_dtype_float64, 2, int_array_2, int_array_3, &tmp_tensor_handle_3));
    auto buf6 = RAIIAtenTensorHandle(tmp_tensor_handle_3);
    cpp_fused_0((const double*)(arg0_1.data_ptr()), (double*)(buf1.data_ptr()), (double*)(buf2.data_ptr()), (double*)(buf4.data_ptr()), (double*)(buf5.data_ptr()));
    AOTI_TORCH_ERROR_CODE_CHECK(aoti_torch_cpu_mm_out(buf3, buf4, arg0_1));
    auto buf7 = std::move(buf5);  // reuse
    cpp_fused_1((const double*)(buf0.data_ptr()), (double*)(buf7.data_ptr()), (double*)(buf6.data_ptr()));
    buf1.reset(); buf2.reset(); buf4.reset();
    buf0.reset();
    buf3.reset();
    output_handles[0] = buf6.release();
} // AOTInductorModel::run_impl
"""  # noqa: E501 (the generated code's own long lines)


def _ptr(code: str, name: str) -> str | None:
    m = re.search(rf"void\* {name}_p = (.*);", code)
    return m.group(1) if m else None


def test_kernel_only_buffers_become_pointers_with_their_offsets() -> None:
    code, removed = slim_wrapper(RUN_IMPL)
    # buf0 (pool, offset 0), its views buf1 (+0) and buf2 (+3 doubles), buf5 and its new
    # name buf7: only data pointers for fused kernels
    assert removed == 5
    assert _ptr(code, "buf0") == "static_cast<char*>(pool1.data_ptr()) + 0"
    assert _ptr(code, "buf1") == "static_cast<char*>(buf0_p) + 0"
    assert _ptr(code, "buf2") == "static_cast<char*>(buf0_p) + 24"
    assert _ptr(code, "buf5") == "static_cast<char*>(pool1.data_ptr()) + 2048"
    assert _ptr(code, "buf7") == "buf5_p"
    assert "(const double*)(buf0_p)" in code and "(double*)(buf7_p)" in code
    assert "tmp_tensor_handle_0" not in code and "tmp_tensor_handle_2" not in code
    assert "buf0.reset()" not in code and "buf1.reset()" not in code
    assert "buf9 outside run_impl is left alone" in code


def test_buffers_of_extern_kernels_and_outputs_keep_their_handles() -> None:
    code, _ = slim_wrapper(RUN_IMPL)
    # buf3 is an extern kernel's output, buf4 its input and a view of buf3; buf6 an output
    for name in ("buf3", "buf4", "buf6"):
        assert _ptr(code, name) is None
    assert "auto buf3 = RAIIAtenTensorHandle(tmp_tensor_handle_1);" in code
    assert "reinterpret_tensor_wrapper(buf3, 2, int_array_4, int_array_5, 2L)" in code
    assert "(double*)(buf4.data_ptr())" in code
    assert "output_handles[0] = buf6.release();" in code
    assert "buf4.reset();" in code and "buf3.reset();" in code


EDGES = """\
void AOTInductorModel::run_impl(AtenTensorHandle* input_handles) {
    auto buf1 = std::move(buf0);  // reuse
    auto buf2 = wrap_with_raii_handle_if_needed(reinterpret_tensor_wrapper(arg0_1, 2, int_array_4, int_array_5, 0L));  // alias
    AtenTensorHandle tmp_tensor_handle_0;
    AOTI_TORCH_ERROR_CODE_CHECK(aoti_torch__alloc_from_pool(pool1, 64L, cached_torch_dtype_float32, 2, int_array_2, int_array_3, &tmp_tensor_handle_0));
    auto buf3 = RAIIAtenTensorHandle(tmp_tensor_handle_0);
    auto buf4 = wrap_with_raii_handle_if_needed(reinterpret_tensor_wrapper(buf3, 2, int_array_4, int_array_5, 5L));  // alias
    auto buf5 = wrap_with_raii_handle_if_needed(reinterpret_tensor_wrapper(buf3, 2, int_array_4, int_array_5, 2L));  // alias
    auto buf6 = wrap_with_raii_handle_if_needed(reinterpret_tensor_wrapper(buf5, 1, int_array_4, int_array_5, 1L));  // alias
    cpp_fused_0((float*)(buf1.data_ptr()), (float*)(buf2.data_ptr()), (float*)(buf5.data_ptr()), (const float*)(buf6.data_ptr()));
    buf5.reset();
} // AOTInductorModel::run_impl
"""  # noqa: E501


def test_pointers_only_into_pool_memory_and_only_with_known_element_sizes() -> None:
    code, removed = slim_wrapper(EDGES)
    # buf1: a move of a buffer that is not from a pool; buf2: a view of an input; buf4: an
    # element offset without a typed use (size unknown); buf3 is its base, so kept too
    for name in ("buf1", "buf2", "buf3", "buf4"):
        assert _ptr(code, name) is None, name
    assert removed == 2  # buf5 (float: 2 × 4 bytes) and buf6, a view of a view
    assert _ptr(code, "buf5") == "static_cast<char*>(buf3.data_ptr()) + 8"
    assert _ptr(code, "buf6") == "static_cast<char*>(buf5_p) + 4"
    assert "buf5.reset();" not in code and "\n    \n" not in code


def test_code_without_run_impl_or_without_candidates_is_unchanged() -> None:
    assert slim_wrapper("int main() { return 0; }") == ("int main() { return 0; }", 0)
    # data pointers handed to something that is not a typed kernel argument: all kept
    opaque = RUN_IMPL.replace("(double*)(", "f(").replace("(const double*)(", "f(")
    assert slim_wrapper(opaque) == (opaque, 0)


@pytest.mark.parametrize("planning", [True, False])
def test_a_rewritten_package_computes_what_eager_pytorch_computes(planning: bool) -> None:
    def f(x: Tensor, w: Tensor) -> tuple[Tensor, Tensor]:
        a = torch.stack((x[:, 0] * 2.0, x[:, 1].sin(), x[:, 2] * x[:, 0]), dim=-1)
        b = torch.cat((a, x[:, 3:] + 1.0), dim=-1)
        h = torch.sigmoid(b @ w) * (b @ w)  # matrix products (extern kernels) and reuses
        h = torch.tanh(torch.addmm(x[:, :4], h, w[:4])) + h
        return torch.cat((h, b.cos()), dim=-1), b.sum(-1)

    gen = torch.Generator().manual_seed(0)
    x = torch.randn(7, 5, dtype=torch.float64, generator=gen)
    w = torch.randn(5, 4, dtype=torch.float64, generator=gen)
    ep = torch.export.export(make_fx(f)(x, w), (x, w), strict=False)
    with tempfile.TemporaryDirectory() as tmp:
        path = str(Path(tmp) / "f.pt2")
        with (
            rewriting_wrappers(slim_wrapper) as removed,
            inductor_config.patch(memory_planning=planning),
        ):
            torch._inductor.aoti_compile_and_package(ep, package_path=path)
        run = torch._inductor.aoti_load_package(path).loader.run
        x2 = torch.randn(7, 5, dtype=torch.float64, generator=gen)
        for xi in (x, x2):
            got, want = run([xi, w]), f(xi, w)
            for g, e in zip(got, want, strict=True):
                assert float((g - e).abs().max()) < 1e-13
    assert len(removed) == 1 and (removed[0] > 0) == planning  # pointers only into pools


def test_a_failing_rewritten_compile_is_retried_as_generated_only_if_it_rewrote(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    calls: list[int] = []

    def compile_and_package(ep: object, package_path: str) -> None:
        calls.append(1)
        if len(calls) == 1:
            raise RuntimeError("g++ failed")
        Path(package_path).write_text("package")

    def rewriting(n: int) -> Callable[..., AbstractContextManager[list[int]]]:
        @contextmanager
        def ctx(rewrite: object) -> Iterator[list[int]]:
            yield [n]  # the handles "removed" by the rewrite

        return ctx

    monkeypatch.setattr(torch._inductor, "aoti_compile_and_package", compile_and_package)
    tmp = str(tmp_path / "t.pt2")
    monkeypatch.setattr(internals, "rewriting_wrappers", rewriting(0))  # nothing rewritten: raise
    with pytest.raises(RuntimeError, match="g\\+\\+ failed"):
        packages._compile(None, tmp, "t1", rewrite=True)  # type: ignore[arg-type]
    calls.clear()
    monkeypatch.setattr(internals, "rewriting_wrappers", rewriting(7))  # rewritten: as generated
    with caplog.at_level("WARNING", logger="safeguard_nn.sim._fused.packages"):
        rewritten = packages._compile(None, tmp, "t2", rewrite=True)  # type: ignore[arg-type]
    assert len(calls) == 2 and Path(tmp).read_text() == "package" and not rewritten
    assert "compiled and cached as generated" in caplog.text


def test_a_raising_rewrite_leaves_the_wrapper_as_generated(
    caplog: pytest.LogCaptureFixture,
) -> None:
    """A bug in the rewrite (an exception inside the hook) costs only the rewrite."""
    from torch._inductor.codecache import AotCodeCompiler

    def broken(code: str) -> tuple[str, int]:
        raise IndexError("unexpected line")

    gen = torch.Generator().manual_seed(1)
    x = torch.randn(4, 3, dtype=torch.float64, generator=gen)
    ep = torch.export.export(make_fx(lambda x: (x.sin() * 2.0,))(x), (x,), strict=False)
    original = AotCodeCompiler.__dict__["compile"]
    with tempfile.TemporaryDirectory() as tmp:
        path = str(Path(tmp) / "f.pt2")
        with caplog.at_level("WARNING"), rewriting_wrappers(broken) as removed:
            torch._inductor.aoti_compile_and_package(ep, package_path=path)
        run = torch._inductor.aoti_load_package(path).loader.run
        assert float((run([x])[0] - x.sin() * 2.0).abs().max()) < 1e-14
    assert removed == [0] and "wrapper rewrite failed" in caplog.text
    assert AotCodeCompiler.__dict__["compile"] is original  # the hook is removed again
