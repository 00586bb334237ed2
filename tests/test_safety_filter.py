"""The safety filter on a uniformly random policy: 1,000 unicycle encounters in one batch.

Without the filter the random policy enters obstacles; with it (κ of eq. (14) at every rk4
stage, tanh(B/3) or a checkpoint's σ_φ) it never does (Theorem 2), counted with
:func:`safeguard_nn.geometry.obstacles.entered` on the clearance to the true radii after every
rk4 step. The counts are in docs/gym.md ("Measured").
"""

from __future__ import annotations

import logging
from pathlib import Path

import pytest

from safeguard_nn.geometry.obstacles import ENTRY_TOLERANCE_M
from safeguard_nn.gym import UnicycleEncounterVectorEnv, VectorSafetyFilter
from safeguard_nn.gym.held import held_filter
from safeguard_nn.gym.rollout import rollout, uniform_policy, zero_policy
from safeguard_nn.saturation.laws import TanhSaturation

log = logging.getLogger(__name__)

EPISODES = 1000
HORIZON = ["sim.horizon_s=20"]


@pytest.fixture(scope="module")
def random_encounters() -> UnicycleEncounterVectorEnv:
    return UnicycleEncounterVectorEnv(num_envs=EPISODES, count=EPISODES, seed=1, overrides=HORIZON)


def test_random_policy_enters_without_the_filter_and_never_with_it(
    random_encounters: UnicycleEncounterVectorEnv, record_property: pytest.RecordProperty
) -> None:
    env = random_encounters
    unfiltered = rollout(env, uniform_policy(0), seed=0)
    filtered = rollout(VectorSafetyFilter(env), uniform_policy(0), seed=0)
    counts = (
        f"random policy, {unfiltered['episodes']} episodes: {unfiltered['entries']} entries "
        f"without the filter, {filtered['entries']} with it (filter acted in "
        f"{filtered['filter_acted_episodes']}, {filtered['within_1m_episodes']} came within 1 m, "
        f"smallest clearance {filtered['min_clearance_m']:.3g} m)"
    )
    log.info(counts)
    record_property("entries_unfiltered", unfiltered["entries"])
    record_property("entries_filtered", filtered["entries"])
    assert unfiltered["episodes"] == filtered["episodes"] == EPISODES
    assert unfiltered["entries"] > 0, counts
    assert filtered["entries"] == 0, counts
    assert filtered["min_clearance_m"] >= -ENTRY_TOLERANCE_M, counts
    # the test means something only if the filter had work to do
    assert filtered["filter_acted_episodes"] > EPISODES // 2, counts
    assert filtered["within_1m_episodes"] > EPISODES // 10, counts


def test_filter_with_a_checkpoint_sigma_phi() -> None:
    """The same with the paper's trained σ_φ (pretrained/paper_otter.ckpt), filtered only, on
    300 encounters over 12 s (the batch's cost is per step, hardly per encounter)."""
    env = UnicycleEncounterVectorEnv(
        num_envs=300, count=300, seed=2, overrides=["sim.horizon_s=12"]
    )
    safe = VectorSafetyFilter(env, checkpoint="pretrained/paper_otter.ckpt")
    filtered = rollout(safe, uniform_policy(1), seed=1)
    log.info("sigma_phi filter, random policy: %s", filtered)
    assert type(safe.saturation).__name__ == "NeuralSaturation"
    assert filtered["entries"] == 0, filtered
    assert filtered["min_clearance_m"] >= -ENTRY_TOLERANCE_M, filtered
    assert filtered["filter_acted_episodes"] > 100, filtered  # 132 measured


#: Straight at a disc: the path runs North through the centre (20 m N, r = 5 m), the unicycle
#: starts on it 3 m before the boundary at 2 m/s.
HEAD_ON = """
obstacles: [{center: [20.0, 0.0], radius: 5.0}]
encounters:
  - start: [12.0, 0.0]
    heading_deg: 0.0
    speed: 2.0
    path: {type: line, origin: [0.0, 0.0], heading_deg: 0.0}
"""


def test_kappa_once_per_control_step_is_not_enough(tmp_path: Path) -> None:
    """κ(κ̄, z_o, tanh(B/0.3)) on the LOS course: held over each 0.5-s interval from the
    interval's first state it enters the disc; at every rk4 stage (the filter) it does not."""
    path = tmp_path / "head_on.yaml"
    path.write_text(HEAD_ON)
    kwargs = {"num_envs": 1, "scenario": str(path), "overrides": ["sim.horizon_s=10"]}
    course_env = UnicycleEncounterVectorEnv(action="course", **kwargs)
    once = held_filter(zero_policy, TanhSaturation(0.3))
    held = rollout(course_env, once, with_info=True)
    staged = rollout(VectorSafetyFilter(UnicycleEncounterVectorEnv(**kwargs), a=0.3), zero_policy)
    assert held["entries"] == 1 and held["min_clearance_m"] < -0.05, held
    assert staged["entries"] == 0 and staged["filter_acted_episodes"] == 1, staged
