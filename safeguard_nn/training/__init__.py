"""Training of σ_φ by backpropagation through the closed loop (:func:`train`), with its
TensorBoard logging (:mod:`safeguard_nn.training.tensorboard`)."""

from safeguard_nn.training.trainer import TrainResult, learning_rates, train

__all__ = ["TrainResult", "learning_rates", "train"]
