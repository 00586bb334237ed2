"""Evaluation of a guidance variant on a scenario set (:func:`evaluate`: ``metrics.json``,
``trajectories.npz``, figures) and its animation (:mod:`safeguard_nn.evaluation.animation`)."""

from safeguard_nn.evaluation.evaluator import EvaluationResult, evaluate, trajectory_arrays

__all__ = ["EvaluationResult", "evaluate", "trajectory_arrays"]
