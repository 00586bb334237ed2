"""Scenario sets as data: the paper's sets, encounter files, random encounters, currents and
curved routes. Nothing here reads a config; :mod:`safeguard_nn.assembly.build` selects and builds
the set a run uses.
"""

from safeguard_nn.scenarios.files import load_encounters, parse_encounters
from safeguard_nn.scenarios.random import random_encounter_set, random_encounters
from safeguard_nn.scenarios.sets import ScenarioSet, paper_evaluation_set, paper_training_set

__all__ = [
    "ScenarioSet",
    "load_encounters",
    "paper_evaluation_set",
    "paper_training_set",
    "parse_encounters",
    "random_encounter_set",
    "random_encounters",
]
