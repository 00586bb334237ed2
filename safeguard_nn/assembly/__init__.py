"""The composition root: the package's objects built from a typed run config.

:mod:`safeguard_nn.config` holds the configuration as data (its schema, one kind per class,
checked when the config is composed); this package wires it: the Otter's parts built once
(:mod:`~safeguard_nn.assembly.otter`), the scenario sets of each scenario kind
(:mod:`~safeguard_nn.assembly.scenario_sets`), the saturation, guidance and loss weights, and
the simulation setup (:func:`build_setup`). Building dispatches on the config's class.
"""

from safeguard_nn.assembly.build import build_setup

__all__ = ["build_setup"]
