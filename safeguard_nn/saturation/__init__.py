"""The saturation σ of the safeguard: tanh(B/a) (eq. 20) and the neural σ_φ (eq. 21).

:mod:`safeguard_nn.saturation.laws` holds the laws (one interface ``sat(B, y)``);
:mod:`safeguard_nn.saturation.checkpoint` the checkpoint files a trained σ_φ lives in.
"""

from safeguard_nn.saturation.laws import (
    LogCosh,
    NeuralSaturation,
    Saturation,
    Swish,
    TanhSaturation,
    log_cosh,
)

__all__ = ["LogCosh", "NeuralSaturation", "Saturation", "Swish", "TanhSaturation", "log_cosh"]
