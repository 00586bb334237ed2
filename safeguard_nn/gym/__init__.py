"""Gymnasium environments of the safe guidance problem (docs/gym.md).

Importing this package registers

- ``safeguard_nn/UnicycleEncounter-v0``: the unicycle ṗ = v·z (eq. 1) on one encounter;
- ``safeguard_nn/OtterEncounter-v0``: the 6-DOF Otter and its course autopilot on one encounter;

both with a ``vector_entry_point`` (``gymnasium.make_vec(id, num_envs=N)``: N encounters in one
torch batch). The action is a course command (an offset to the LOS course, or an absolute
course); :class:`SafetyFilter` / :class:`VectorSafetyFilter` apply the safeguard κ (eq. 14) to
it at every integration stage. Nothing else in ``safeguard_nn`` imports this package; it needs
``gymnasium`` (``pip install "safeguard-nn[gym]"``).
"""

from __future__ import annotations

import gymnasium

from safeguard_nn.gym.envs import EncounterEnv, OtterEncounterEnv, UnicycleEncounterEnv
from safeguard_nn.gym.safety import SafetyFilter, VectorSafetyFilter
from safeguard_nn.gym.vector import (
    EncounterVectorEnv,
    OtterEncounterVectorEnv,
    UnicycleEncounterVectorEnv,
)

__all__ = [
    "ENV_IDS",
    "EncounterEnv",
    "EncounterVectorEnv",
    "OtterEncounterEnv",
    "OtterEncounterVectorEnv",
    "SafetyFilter",
    "UnicycleEncounterEnv",
    "UnicycleEncounterVectorEnv",
    "VectorSafetyFilter",
]

#: The registered environment ids, by vehicle.
ENV_IDS = {
    "unicycle": "safeguard_nn/UnicycleEncounter-v0",
    "otter": "safeguard_nn/OtterEncounter-v0",
}

_ENTRY_POINTS = {
    "unicycle": ("UnicycleEncounterEnv", "UnicycleEncounterVectorEnv"),
    "otter": ("OtterEncounterEnv", "OtterEncounterVectorEnv"),
}

for _vehicle, _env_id in ENV_IDS.items():
    if _env_id not in gymnasium.registry:
        _single, _vector = _ENTRY_POINTS[_vehicle]
        gymnasium.register(
            id=_env_id,
            entry_point=f"safeguard_nn.gym.envs:{_single}",
            vector_entry_point=f"safeguard_nn.gym.vector:{_vector}",
        )
