"""Helpers every layer may use: atomic file writes (:mod:`~safeguard_nn.common.files`) and the
RNG state of a run (:mod:`~safeguard_nn.common.rng`). Nothing here imports the rest of the package.
"""
