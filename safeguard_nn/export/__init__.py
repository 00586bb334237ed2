"""The whole guidance law as one function for an autopilot: ONNX or TorchScript
(:func:`export_guidance`; ``python -m safeguard_nn.export`` / ``safeguard-export``,
docs/export.md)."""

from safeguard_nn.export.artifacts import FORMATS, export_guidance
from safeguard_nn.export.function import GuidanceFunction

__all__ = ["FORMATS", "GuidanceFunction", "export_guidance"]
