"""Export the whole guidance law to ONNX or TorchScript for an autopilot (docs/export.md).

Command line (``key=value`` arguments)::

    python -m safeguard_nn.export checkpoint=pretrained/otter.ckpt format=onnx out=g.onnx
    python -m safeguard_nn.export saturation=tanh a=6 format=torchscript out=guidance.pt

Keys: ``format`` (``onnx`` | ``torchscript``, default ``torchscript``), ``out`` (default
``guidance.onnx`` / ``guidance.pt``), ``checkpoint`` (a trained σ_φ; default the shipped
``pretrained/otter.ckpt`` unless ``saturation=tanh``), ``saturation`` (``neural`` with a
checkpoint, or ``tanh`` with ``a`` [m], ``a_min_time_s`` [s], default 0, and ``floor``,
``approach`` (default) or ``speed``), ``lookahead_m``, ``mu``, ``safety_margin_m``,
``side_tolerance``, ``side`` (``nominal`` | ``course``), ``tracking_error_deg`` and
``starboard_band_deg`` (default: the checkpoint's ``guidance`` and ``safeguard``, else the library
defaults; the Otter safeguard of a checkpoint trained with ``safeguard=otter`` is exported with
it, and its floor (speed or approach) travels in the network's ``saturation`` spec), and
``moving`` (``true`` | ``false``; default ``true`` exactly for a network with
``saturation.inputs=moving``): the moving-obstacle law with an eighth input
``obstacle_velocity`` (B, K, 2) [m/s], the discs being those at the current time
(docs/moving_obstacles.md). ``side=colreg`` exports the vehicle's default side: the COLREG
classification is made once per encounter, outside the law.
``--help`` prints this text. Next to the model a JSON sidecar ``<out>.json`` records the
input/output specification, the baked parameters and the checkpoint's SHA-256. Bad arguments or
checkpoints print one ``ERROR`` line and exit with status 2.
"""

from __future__ import annotations

import copy
import hashlib
import io
import json
import math
import os
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch
import yaml

from safeguard_nn.common.files import atomic_write_bytes, atomic_write_text
from safeguard_nn.common.summary import files_summary
from safeguard_nn.errors import CheckpointError, ExportError, OnnxUnavailableError
from safeguard_nn.export.function import (
    PATH_COLUMNS,
    GuidanceFunction,
    example_inputs,
)
from safeguard_nn.export.onnx_format import ONNX_OPSET, onnx_bytes
from safeguard_nn.guidance.law import GuidanceParameters
from safeguard_nn.saturation.checkpoint import (
    load_checkpoint,
    load_saturation,
    resolve_checkpoint,
)
from safeguard_nn.saturation.laws import Saturation, TanhSaturation

__all__ = ["FORMATS", "ONNX_OPSET", "ExportError", "export_guidance", "main", "spec"]

FORMATS = ("onnx", "torchscript")
#: ``format`` when none is given: TorchScript needs no extra package (ONNX needs ``[export]``).
DEFAULT_FORMAT = "torchscript"
#: ``checkpoint`` when none is given (and not ``saturation=tanh``): the shipped model.
DEFAULT_CHECKPOINT = "pretrained/otter.ckpt"
SPEC_FORMAT = "safeguard_nn.export/1"
_KEYS = (
    "checkpoint",
    "format",
    "out",
    "saturation",
    "a",
    "lookahead_m",
    "mu",
    "safety_margin_m",
    "side_tolerance",
    "side",
    "tracking_error_deg",
    "starboard_band_deg",
    "a_min_time_s",
    "floor",
    "moving",
)


def _io(name: str, shape: list[Any], unit: Any, description: str) -> dict[str, Any]:
    return {"name": name, "shape": shape, "dtype": "float64", "unit": unit, "desc": description}


_INPUTS = [
    _io("position", ["B", 2], "m", "NED position (north, east) of the vehicle"),
    _io("heading", ["B"], "rad", "heading psi (yaw of the body x-axis), from North towards East"),
    _io("body_velocity", ["B", 2], "m/s", "body-frame velocity (surge u = nu1, sway v = nu2)"),
    _io("speed", ["B"], "m/s", "speed over ground |dp/dt| (the v of eq. 8), >= 0"),
    _io("theta", ["B"], "m", "path parameter = arc length along the path (integrate theta_dot)"),
    _io("path", ["B", "P", 5], list(PATH_COLUMNS), "path pieces of constant curvature, NED"),
    _io("obstacles", ["B", "K", 3], ["m", "m", "m"], "discs (north, east, radius), NED, K >= 1"),
]
_MOVING = _io(
    "obstacle_velocity",
    ["B", "K", 2],
    ["m/s", "m/s"],
    "moving export only: each disc's NED velocity; the discs are those at the current time",
)
_OUTPUTS = [
    _io("course", ["B"], "rad", "commanded course over ground, from North towards East, [-pi, pi]"),
    _io("theta_dot", ["B"], "m/s", "path-parameter rate d(theta)/dt, eq. (9)"),
    _io("barrier", ["B"], "m", "B = r + margin - |p - p_o| of the most critical obstacle, eq. 12"),
    _io("sigma", ["B"], "1", "saturation sigma(B, y) in (-1, 1), eqs. 20/21"),
]


def spec(
    fmt: str,
    params: GuidanceParameters,
    saturation: dict[str, Any],
    checkpoint: str | None,
    checkpoint_sha256: str | None,
    moving: bool = False,
) -> dict[str, Any]:
    """The JSON sidecar: inputs/outputs (names, shapes, dtype, units, frames), baked parameters."""
    return {
        "format": SPEC_FORMAT,
        "model_format": fmt,
        "onnx_opset": ONNX_OPSET if fmt == "onnx" else None,
        "dtype": "float64",
        "inputs": [*_INPUTS, _MOVING] if moving else _INPUTS,
        "moving_obstacles": moving,
        "outputs": _OUTPUTS,
        "dynamic_axes": {"B": "batch", "P": "path pieces (>= 1)", "K": "obstacles (>= 1)"},
        "path_columns": list(PATH_COLUMNS),
        "guidance": {
            "lookahead_m": params.lookahead_m,
            "mu_per_s": params.mu,
            "safety_margin_m": params.safety_margin_m,
            "side_tolerance": params.side_tolerance,
            "side": params.side,
            "tracking_error_deg": round(math.degrees(params.tracking_error_rad), 9),
            "starboard_band_deg": round(math.degrees(params.starboard_band_rad), 9),
        },
        "saturation": saturation,
        "checkpoint": checkpoint,
        "checkpoint_sha256": checkpoint_sha256,
        "torch_version": torch.__version__,
        "docs": "docs/export.md",
    }


def _torchscript_bytes(
    model: GuidanceFunction, args: tuple[torch.Tensor, ...], spec_json: str
) -> bytes:
    """``torch.jit.trace`` of the law; the sidecar JSON travels inside as extra file spec.json."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", torch.jit.TracerWarning)
        warnings.simplefilter("ignore", DeprecationWarning)  # torch.jit.* (torch >= 2.10)
        traced = torch.jit.trace(model, args, check_trace=False)
        buf = io.BytesIO()
        torch.jit.save(traced, buf, _extra_files={"spec.json": spec_json})
    return buf.getvalue()


def export_guidance(
    saturation: Saturation,
    params: GuidanceParameters,
    fmt: str,
    out: str | os.PathLike[str],
    metadata: dict[str, Any] | None = None,
    moving: bool = False,
) -> Path:
    """Export :class:`GuidanceFunction` (float64) to ``out`` and write ``<out>.json`` beside it.

    Both files are written atomically. Returns the model's path.

    Args:
        saturation: σ (TanhSaturation or a trained NeuralSaturation).
        params: Δ [m], μ [1/s] and the safety margin [m], baked in as constants.
        fmt: ``"onnx"`` (opset 18, dynamic B, P, K) or ``"torchscript"`` (``torch.jit.trace``).
        out: output file.
        metadata: ``saturation``/``checkpoint``/``checkpoint_sha256`` entries for the sidecar.
        moving: export the moving-obstacle law (eighth input ``obstacle_velocity``); required
            for a network with ``saturation.inputs=moving``.
    """
    if fmt not in FORMATS:
        raise ExportError(f"format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    meta = metadata or {}
    if saturation.y_dim > 4 and not moving:
        raise ExportError(
            "a network with saturation.inputs=moving sees the obstacles' velocities: export it "
            "with moving=true (an eighth input obstacle_velocity)"
        )
    side = spec(
        fmt,
        params,
        meta.get("saturation", {"kind": type(saturation).__name__}),
        meta.get("checkpoint"),
        meta.get("checkpoint_sha256"),
        moving,
    )
    text = json.dumps(side, indent=2) + "\n"
    sat = copy.deepcopy(saturation).to(torch.float64).eval()
    model = GuidanceFunction(sat, params, moving).eval()
    args = example_inputs(moving=moving)
    with torch.no_grad():
        if fmt == "onnx":
            data = onnx_bytes(model, args, {SPEC_FORMAT: text})
        else:
            data = _torchscript_bytes(model, args, text)
    target = Path(out)
    atomic_write_bytes(target, data)
    atomic_write_text(target.with_name(target.name + ".json"), text)
    return target


def _parse(argv: Sequence[str]) -> dict[str, str]:
    opts: dict[str, str] = {}
    for arg in argv:
        key, eq, value = arg.partition("=")
        key = key.lstrip("-")
        if not eq or not key:
            raise ExportError(f"arguments are key=value, got {arg!r}")
        if key not in _KEYS:
            raise ExportError(f"unknown key {key!r}; known keys: {', '.join(_KEYS)}")
        opts[key] = value
    return opts


def _number(opts: dict[str, str], key: str, default: float) -> float:
    if key not in opts:
        return default
    try:
        return float(opts[key])
    except ValueError as err:
        raise ExportError(f"{key} must be a number, got {opts[key]!r}") from err


def _checkpoint_guidance(path: str) -> dict[str, Any]:
    """The guidance parameters a checkpoint was trained with: its ``guidance`` group and its
    ``safeguard``'s side rule (checkpoints before issue 29 kept side, tracking_error_deg and
    starboard_band_deg in ``guidance``)."""
    state = load_checkpoint(path)
    cfg = yaml.safe_load(state.get("config") or "") or {}
    out: dict[str, Any] = {}
    for group in ("guidance", "safeguard"):
        node = cfg.get(group) if isinstance(cfg, dict) else None
        out |= dict(node) if isinstance(node, dict) else {}
    return out


def run(argv: Sequence[str]) -> Path:
    """Parse ``key=value`` arguments, build σ and the parameters, and export; see module doc."""
    opts = _parse(argv)
    fmt = opts.get("format", DEFAULT_FORMAT)
    if fmt not in FORMATS:
        raise ExportError(f"format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    if "checkpoint" not in opts and opts.get("saturation") != "tanh":
        opts["checkpoint"] = DEFAULT_CHECKPOINT  # the shipped model
    ckpt = opts.get("checkpoint") or None
    if ckpt:  # pretrained/<name>: the shipped file from any working directory
        ckpt = str(resolve_checkpoint(ckpt))
    kind = opts.get("saturation", "neural" if ckpt else "tanh")
    base = GuidanceParameters()
    defaults = _checkpoint_guidance(ckpt) if ckpt else {}
    try:
        params = GuidanceParameters(
            lookahead_m=_number(opts, "lookahead_m", defaults.get("lookahead_m", base.lookahead_m)),
            mu=_number(opts, "mu", defaults.get("mu", base.mu)),
            safety_margin_m=_number(
                opts, "safety_margin_m", defaults.get("safety_margin_m", base.safety_margin_m)
            ),
            side_tolerance=_number(
                opts, "side_tolerance", defaults.get("side_tolerance", base.side_tolerance)
            ),
            side=str(opts.get("side", defaults.get("side", base.side))),
            tracking_error_rad=math.radians(
                _number(opts, "tracking_error_deg", defaults.get("tracking_error_deg", 0.0))
            ),
            starboard_band_rad=math.radians(
                _number(opts, "starboard_band_deg", defaults.get("starboard_band_deg", 0.0))
            ),
        )
    except ValueError as err:
        raise ExportError(str(err)) from err
    sat: Saturation
    meta: dict[str, Any] = {}
    if kind == "neural":
        if not ckpt:
            raise ExportError(
                "saturation=neural needs checkpoint=PATH (or use saturation=tanh a=A)"
            )
        sat = load_saturation(ckpt)
        meta["saturation"] = dict(load_checkpoint(ckpt)["saturation"])
        meta["checkpoint"] = str(ckpt)
        meta["checkpoint_sha256"] = hashlib.sha256(Path(ckpt).read_bytes()).hexdigest()
    elif kind == "tanh":
        if ckpt:
            raise ExportError("saturation=tanh takes no checkpoint (it has no weights)")
        if "a" not in opts:
            raise ExportError("saturation=tanh needs a=A, the slope parameter [m]")
        try:
            floor = _number(opts, "a_min_time_s", 0.0)
            floor_kind = str(opts.get("floor", "approach"))
            sat = TanhSaturation(_number(opts, "a", 0.0), floor, floor_kind)
        except ValueError as err:
            raise ExportError(str(err)) from err
        meta["saturation"] = {
            "kind": "tanh",
            "a": float(opts["a"]),
            "a_min_time_s": floor,
            "floor": floor_kind,
        }
    else:
        raise ExportError(f"saturation must be neural or tanh, got {kind!r}")
    out = opts.get("out") or ("guidance.onnx" if fmt == "onnx" else "guidance.pt")
    flag = opts.get("moving", "true" if sat.y_dim > 4 else "false").lower()
    if flag not in ("true", "false"):
        raise ExportError(f"moving must be true or false, got {opts['moving']!r}")
    return export_guidance(sat, params, fmt, out, meta, flag == "true")


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point: export, print the written path; errors → ``ERROR`` and exit 2;
    ``--help`` prints the module's description of the keys."""
    args = list(sys.argv[1:] if argv is None else argv)
    if "--help" in args or "-h" in args:
        sys.stdout.write("usage: safeguard-export [key=value ...]\n\n" + (__doc__ or ""))
        return 0
    try:
        path = run(args)
    except (ExportError, CheckpointError, OnnxUnavailableError) as err:
        if os.environ.get("HYDRA_FULL_ERROR") == "1":
            raise
        sys.stderr.write(f"ERROR: {err}\n")
        return 2
    spec_path = path.with_name(path.name + ".json")
    sys.stdout.write(
        files_summary([path, spec_path], f"{spec_path.absolute()} (inputs, outputs, units)")
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
