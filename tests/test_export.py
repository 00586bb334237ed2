"""Export of the guidance law (issue 8.1): ONNX (onnxruntime) and TorchScript against the library.

The reference is :func:`safeguard_nn.guidance.law.safe_guidance` called directly on library paths
(``line``, ``circle``, ``waypoints``), independent of :mod:`safeguard_nn.export.function`. The
inputs are seeded random encounters plus points built to lie exactly on the law's switching
surfaces: head-on (κ̄ᵀSz_o = 0, zᵀζ = −1), the obstacle boundary B = 0, p = p_o, v = 0, moving
straight away, and θ exactly at a joint of two path pieces.
"""

from __future__ import annotations

import hashlib
import json
import math
import subprocess
import sys
from pathlib import Path as FsPath

import numpy as np
import pytest
import torch
from torch import Tensor

from safeguard_nn.export.artifacts import main
from safeguard_nn.export.function import INPUT_NAMES, atan2, path_table
from safeguard_nn.geometry import paths
from safeguard_nn.geometry.plane import S, angle, dot, unit
from safeguard_nn.guidance.law import GuidanceParameters, SafeGuidance, safe_guidance
from safeguard_nn.saturation.checkpoint import load_saturation
from safeguard_nn.saturation.laws import Saturation, TanhSaturation

ort = pytest.importorskip("onnxruntime")
pytestmark = pytest.mark.filterwarnings("ignore:`torch.jit:DeprecationWarning")
pytest.importorskip("onnxscript")

CKPT = FsPath(__file__).resolve().parents[1] / "pretrained" / "paper_otter.ckpt"
F64 = torch.float64
TOL = 1e-6
Case = tuple[dict[str, Tensor], SafeGuidance]
PARAMS = GuidanceParameters()  # the checkpoint's guidance config (Δ = 20 m, μ = 0.5, margin 0)


def _cases(n: int, seed: int) -> tuple[paths.Path, dict[str, Tensor]]:
    """n random encounters (a third each on lines, circles and 4-waypoint paths) + exact cases."""
    g = torch.Generator().manual_seed(seed)

    def u(*shape: int, lo: float = 0.0, hi: float = 1.0) -> Tensor:
        return lo + (hi - lo) * torch.rand(*shape, generator=g, dtype=F64)

    m = n // 3
    lines = paths.line(u(m, 2, lo=-50, hi=50), u(m, lo=-math.pi, hi=math.pi))
    circles = paths.circle(
        u(m, 2, lo=-50, hi=50), u(m, lo=20, hi=120), u(m) > 0.5, u(m, lo=-math.pi, hi=math.pi)
    )
    steps = u(m, 3, 2, lo=-60, hi=60) + torch.tensor([60.0, 0.0], dtype=F64)
    wps = paths.waypoints(torch.cat((torch.zeros(m, 1, 2, dtype=F64), steps), 1).cumsum(1))
    # exact cases on a path along North through the origin (all arithmetic below is exact)
    e = 8
    north = paths.line(torch.zeros(e, 2, dtype=F64), torch.zeros(e, dtype=F64))
    path = paths.concat([lines, circles, wps, north])
    s = 3 * m + e

    theta = u(s, lo=-80, hi=250)
    p_r, dp_r = path.evaluate(theta)
    normal = torch.stack((-dp_r[:, 1], dp_r[:, 0]), -1)
    p = p_r + u(s, 1, lo=-25, hi=25) * normal
    theta = theta + u(s, lo=-10, hi=10)
    # obstacle 0 near the path ahead, the vehicle around its boundary for half the cases
    theta_o = theta + u(s, lo=-5, hi=40)
    c0, _ = path.evaluate(theta_o)
    c0 = c0 + u(s, 2, lo=-8, hi=8)
    r0 = u(s, lo=3, hi=15)
    near = u(s) < 0.5
    p = torch.where(near[:, None], c0 + (r0 + u(s, lo=-4, hi=12))[:, None] * unit(u(s, hi=7)), p)
    others = torch.cat((u(s, 2, 2, lo=-150, hi=150), u(s, 2, 1, lo=2, hi=20)), -1)
    obstacles = torch.cat((torch.cat((c0, r0[:, None]), -1)[:, None], others), 1)
    heading = u(s, lo=-math.pi, hi=math.pi)
    speed = u(s, hi=5) * (u(s) > 0.05)
    beta = u(s, lo=-0.3, hi=0.3)
    nu = speed[:, None] * unit(beta)

    # exact cases (last e rows): obstacle at (30, 0) with r = 5 on the North line
    k = slice(3 * m, s)
    obstacles[k] = torch.tensor([[30.0, 0.0, 5.0], [500.0, 500.0, 1.0], [-500.0, 0.0, 1.0]])
    heading[k] = 0.0
    exact_p = [[0.0, 0.0], [20.0, 0.0], [26.0, 0.0], [25.0, 0.0], [27.0, 4.0], [30.0, 0.0]]
    exact_p += [[40.0, 0.0], [34.0, 3.0]]
    p[k] = torch.tensor(exact_p, dtype=F64)
    # head-on (zᵀζ = −1) outside, inside, on the boundary (B = 0) and at a (3, 4, 5) boundary
    # point; p = p_o; moving straight away (κ̄ = ζ); the boundary behind the centre
    theta[k] = p[k][:, 0]
    speed[3 * m : 3 * m + 2] = 0.0  # v = 0
    nu[3 * m : 3 * m + 2] = 0.0
    # θ exactly at the joints of the waypoint paths' pieces
    starts = wps.start[:, 1:3]
    theta[2 * m : 2 * m + m // 2] = starts[: m // 2, 0]
    theta[2 * m + m // 2 : 3 * m] = starts[m // 2 :, 1]
    inputs = {
        "position": p,
        "heading": heading,
        "body_velocity": nu,
        "speed": speed,
        "theta": theta,
        "path": path_table(path),
        "obstacles": obstacles,
    }
    return path, inputs


def _head_on(n: int, seed: int) -> tuple[paths.Path, dict[str, Tensor]]:
    """Vehicles on rotated lines heading at an obstacle centre on the line: κ̄ᵀSz_o ≈ 0."""
    g = torch.Generator().manual_seed(seed)

    def u(*shape: int, lo: float = 0.0, hi: float = 1.0) -> Tensor:
        return lo + (hi - lo) * torch.rand(*shape, generator=g, dtype=F64)

    psi = u(n, lo=-math.pi, hi=math.pi)
    path = paths.line(u(n, 2, lo=-50, hi=50), psi)
    theta = u(n, lo=-20, hi=20)
    p, _ = path.evaluate(theta)
    dist = u(n, lo=5, hi=20)
    c, _ = path.evaluate(theta + dist)
    near = torch.cat((c, (dist * u(n, lo=0.3, hi=1.2))[:, None]), -1)[:, None]
    far = torch.tensor([[[1e4, 1e4, 1.0]]], dtype=F64).expand(n, 1, 3)
    speed = u(n, hi=5)
    inputs = {
        "position": p,
        "heading": psi,
        "body_velocity": torch.stack((speed, torch.zeros_like(speed)), -1),
        "speed": speed,
        "theta": theta,
        "path": path_table(path),
        "obstacles": torch.cat((near, far), 1),
    }
    return path, inputs


def _law(
    sat: Saturation, params: GuidanceParameters, path: paths.Path, x: dict[str, Tensor]
) -> SafeGuidance:
    with torch.no_grad():
        return safe_guidance(
            path,
            x["obstacles"],
            sat,
            params,
            x["position"],
            x["theta"],
            x["speed"],
            unit(x["heading"]),
            x["body_velocity"],
        )


def _outputs(g: SafeGuidance) -> list[Tensor]:
    return [angle(g.course), g.nominal.theta_dot, g.B, g.sigma]


def _course_diff(a: Tensor, b: Tensor) -> Tensor:
    """|a − b| of course angles, wrapped to [0, π] [rad]."""
    return (torch.remainder(a - b + math.pi, 2 * math.pi) - math.pi).abs()


def _diffs(out: list[Tensor], ref: list[Tensor]) -> list[float]:
    """Max abs differences: course (wrapped), θ̇, B, σ."""
    rest = [float((a - b).abs().max()) for a, b in zip(out[1:], ref[1:], strict=True)]
    return [float(_course_diff(out[0], ref[0]).max()), *rest]


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory) -> FsPath:
    """Both formats of the shipped model, written by the command line entry point."""
    out = tmp_path_factory.mktemp("export")
    for fmt, name in (("onnx", "g.onnx"), ("torchscript", "g.pt")):
        assert main([f"checkpoint={CKPT}", f"format={fmt}", f"out={out / name}"]) == 0
    return out


@pytest.fixture(scope="module")
def cases() -> dict[str, Case]:
    """Reference results of the library on the random/exact set and the rotated head-on set."""
    sat = load_saturation(CKPT).eval()
    sets = {"random": _cases(3000, seed=11), "head_on": _head_on(1000, seed=3)}
    return {k: (x, _law(sat, PARAMS, path, x)) for k, (path, x) in sets.items()}


def _run_onnx(exported: FsPath, x: dict[str, Tensor]) -> list[Tensor]:
    sess = ort.InferenceSession(str(exported / "g.onnx"), providers=["CPUExecutionProvider"])
    assert [i.name for i in sess.get_inputs()] == list(INPUT_NAMES)
    assert all(i.type == "tensor(double)" for i in sess.get_inputs())
    return [
        torch.from_numpy(np.asarray(o))
        for o in sess.run(None, {k: v.numpy() for k, v in x.items()})
    ]


def _run_torchscript(folder: FsPath, x: dict[str, Tensor], name: str = "g.pt") -> list[Tensor]:
    ts = torch.jit.load(str(folder / name))
    with torch.no_grad():
        return list(ts(*(x[k] for k in INPUT_NAMES)))


def test_exact_cases_are_on_the_switching_surfaces(cases: dict[str, Case]) -> None:
    _, g = cases["random"]
    course, _, b, sigma = (r[-8:] for r in _outputs(g))
    assert torch.equal(b[[3, 4, 7]], torch.zeros(3, dtype=F64))  # B = 0 exactly, σ(0) = 0
    assert torch.equal(sigma[[3, 4, 7]], torch.zeros(3, dtype=F64))
    assert bool((b[[0, 1]] < 0).all()) and float(b[2]) == 1.0 and float(b[5]) == 5.0  # p = p_o
    ksz = dot(g.nominal.course, S(g.z_o))[-8:]
    assert torch.equal(ksz[[0, 1, 2, 3, 6]], torch.zeros(5, dtype=F64))  # on the sgn surface
    # head-on, outside or on the boundary: sgn(0) = 1 evades to port. (Case 0, 25 m out, is
    # evasive only while σ > −1: the retrained network's tanh(B/a_φ) rounds to −1.0 there, and
    # κ̄ᵀz_o = −1 ≥ σ keeps the nominal course, the boundary of 𝒩, eq. 19.)
    assert bool((course[[1, 3]] < 0).all()) and float(course[3]) == -math.pi / 2
    assert not bool(g.nominal_active[-8:][[1, 2, 3]].any()) and bool(g.nominal_active[-2])
    assert (float(sigma[0]) == -1.0) == bool(g.nominal_active[-8:][0])


@pytest.mark.parametrize("fmt", ["onnx", "torchscript"])
def test_export_matches_library(fmt: str, exported: FsPath, cases: dict[str, Case]) -> None:
    x, g = cases["random"]
    run = _run_onnx if fmt == "onnx" else _run_torchscript
    d = _diffs(run(exported, x), _outputs(g))
    assert max(d) < TOL, f"{fmt}: max abs diffs (course, θ̇, B, σ) on {len(x['theta'])} inputs: {d}"


def test_torchscript_head_on(exported: FsPath, cases: dict[str, Case]) -> None:
    """TorchScript runs torch's own kernels: same side as the library even at rounding level."""
    x, g = cases["head_on"]
    assert max(_diffs(_run_torchscript(exported, x), _outputs(g))) < TOL


def test_onnx_head_on_agrees_with_the_tie_band(exported: FsPath, cases: dict[str, Case]) -> None:
    """Head-on inputs within rounding of the sgn surface: the same side in every runtime.

    |κ̄ᵀSz_o| < 1e-14 on these cases. With the paper's sgn (δ = 0) onnxruntime, whose sin/cos
    differ from torch's by an ulp, took the other (equally safe) side in 179 of 1000 of them;
    the default tie band δ = 1e-4 (``guidance.side_tolerance``) puts them all on +Sz_o.
    """
    x, g = cases["head_on"]
    out, ref = _run_onnx(exported, x), _outputs(g)
    ksz = dot(g.nominal.course, S(g.z_o))
    assert float(ksz.abs().max()) < 1e-14
    assert max(_diffs(out, ref)) < TOL


def test_sidecar(exported: FsPath) -> None:
    spec = json.loads((exported / "g.onnx.json").read_text())
    assert [i["name"] for i in spec["inputs"]] == list(INPUT_NAMES)
    assert spec["checkpoint_sha256"] == hashlib.sha256(CKPT.read_bytes()).hexdigest()
    assert spec["guidance"] == {
        "lookahead_m": 20.0,
        "mu_per_s": 0.5,
        "safety_margin_m": 0.0,
        "side_tolerance": 1e-4,
        "side": "nominal",  # paper_otter.ckpt: trained with safeguard=paper
        "tracking_error_deg": 0.0,
        "starboard_band_deg": 0.0,
    }
    assert spec["model_format"] == "onnx" and spec["dtype"] == "float64"
    sess = ort.InferenceSession(str(exported / "g.onnx"), providers=["CPUExecutionProvider"])
    embedded = sess.get_modelmeta().custom_metadata_map["safeguard_nn.export/1"]
    assert json.loads(embedded) == spec
    files = {"spec.json": ""}
    torch.jit.load(str(exported / "g.pt"), _extra_files=files)
    assert json.loads(files["spec.json"]) == json.loads((exported / "g.pt.json").read_text())


def test_tanh_torchscript_from_cli(tmp_path: FsPath) -> None:
    out = tmp_path / "tanh.pt"
    assert main(["saturation=tanh", "a=6", "format=torchscript", f"out={out}", "mu=0.25"]) == 0
    path, x = _cases(300, seed=5)
    got = _run_torchscript(tmp_path, x, "tanh.pt")
    g = _law(TanhSaturation(6.0), GuidanceParameters(mu=0.25), path, x)
    assert max(_diffs(got, _outputs(g))) < TOL
    assert json.loads((tmp_path / "tanh.pt.json").read_text())["saturation"]["a"] == 6.0


def test_atan2_matches_torch() -> None:
    g = torch.Generator().manual_seed(0)
    y = torch.randn(10000, generator=g, dtype=F64) * torch.logspace(-8, 8, 10000, dtype=F64)
    x = torch.randn(10000, generator=g, dtype=F64)
    special = torch.tensor([0.0, 1.0, -1.0, 1.0, 0.0, -1.0, 1e-300, 3.0], dtype=F64)
    special_x = torch.tensor([1.0, 0.0, 0.0, 1.0, -1.0, -1.0, -1.0, 4.0], dtype=F64)
    y, x = torch.cat((y, special)), torch.cat((x, special_x))
    assert float((atan2(y, x) - torch.atan2(y, x)).abs().max()) < 1e-14
    assert float(atan2(torch.zeros(1, dtype=F64), torch.zeros(1, dtype=F64))) == 0.0


def test_documented_piece_rows() -> None:
    """The line and circle rows of docs/export.md equal the library's tables."""
    c, r, a = torch.tensor([[10.0, -5.0]], dtype=F64), 40.0, 0.3
    for cw, sign in ((True, 1.0), (False, -1.0)):
        row = [0.0, 10.0 + r * math.cos(a), -5.0 + r * math.sin(a), a + sign * math.pi / 2]
        want = torch.tensor([[[*row, sign / r]]], dtype=F64)
        assert torch.allclose(path_table(paths.circle(c, r, cw, a)), want, atol=1e-12)
    line = path_table(paths.line(torch.tensor([[1.0, 2.0]], dtype=F64), 0.7))
    assert torch.equal(line, torch.tensor([[[0.0, 1.0, 2.0, 0.7, 0.0]]], dtype=F64))


@pytest.mark.parametrize(
    "args", [["format=tflite"], ["format=onnx", "colour=red"], ["format=onnx", "saturation=tanh"]]
)
def test_cli_rejects_bad_arguments(args: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert main(args) == 2  # bad format, unknown key, tanh without a
    assert capsys.readouterr().err.startswith("ERROR: ")


def test_cli_exit_status(tmp_path: FsPath) -> None:
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "safeguard_nn.export.artifacts",
            "format=tflite",
            f"out={tmp_path / 'x'}",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2 and "ERROR: format must be one of" in proc.stderr
    assert not list(tmp_path.iterdir())


def test_cli_defaults_export_the_shipped_model_as_torchscript(
    tmp_path: FsPath, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "g.pt"
    assert main([f"out={out}"]) == 0
    spec_json = json.loads(out.with_name("g.pt.json").read_text())
    assert spec_json["model_format"] == "torchscript"
    default = CKPT.with_name("otter.ckpt")  # the default model, exported with its safeguard
    assert FsPath(spec_json["checkpoint"]).resolve() == default.resolve()
    assert spec_json["checkpoint_sha256"] == hashlib.sha256(default.read_bytes()).hexdigest()
    assert spec_json["guidance"]["side"] == "course"
    assert spec_json["guidance"]["tracking_error_deg"] == 30.0
    assert spec_json["guidance"]["starboard_band_deg"] == 1.0  # trained with it (issue 33)
    assert spec_json["saturation"]["a_min_time_s"] > 0
    printed = capsys.readouterr().out
    assert f"Output folder: {tmp_path}" in printed and "look at it:" in printed
