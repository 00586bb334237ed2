"""Every exception the package raises on purpose, in one place.

The command-line entry points (:mod:`safeguard_nn.cli`) turn these into one ``ERROR:`` line and
an exit status (docs/reliability.md): 2 for :class:`ConfigError`, :class:`CheckpointError` and
:class:`ExportError`, 1 for :class:`TrainingError` and :class:`SimulationError`.
This module imports nothing from the package, so every layer may import it.
"""

from __future__ import annotations

__all__ = [
    "CheckpointError",
    "ConfigError",
    "ExportError",
    "OnnxUnavailableError",
    "SafeguardError",
    "SimulationError",
    "TrainingError",
]


class SafeguardError(Exception):
    """Base class of the package's expected errors."""


class ConfigError(SafeguardError, ValueError):
    """A configuration value is invalid; the message names the key and the value."""


class CheckpointError(SafeguardError, RuntimeError):
    """A checkpoint is missing, truncated, foreign, unsafe or does not fit the config."""


class TrainingError(SafeguardError, RuntimeError):
    """Training cannot go on (non-finite loss or gradient); the message says where."""


class SimulationError(SafeguardError, RuntimeError):
    """A simulation produced unusable states; the message names the scenario and the time."""


class ExportError(SafeguardError, ValueError):
    """A bad export argument (unknown key or format, missing value, missing exporter package)."""


class OnnxUnavailableError(SafeguardError, ImportError):
    """onnx or onnxscript is not installed."""
