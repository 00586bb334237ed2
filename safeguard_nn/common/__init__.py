"""Helpers every layer may use: atomic file writes (:mod:`~safeguard_nn.common.files`), the
RNG state of a run (:mod:`~safeguard_nn.common.rng`), table formatting
(:mod:`~safeguard_nn.common.tables`) and the closing block of every command
(:mod:`~safeguard_nn.common.summary`). Nothing here imports the rest of the package.
"""
