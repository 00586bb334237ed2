"""The PPO example (python -m safeguard_nn.gym.ppo): stable-baselines3 trains inside the safety
filter for a few thousand steps, and its policy enters no obstacle under the filter."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from safeguard_nn.gym import ppo


def test_ppo_trains_inside_the_filter_and_enters_nothing(tmp_path: Path) -> None:
    import stable_baselines3  # noqa: F401 - in the dev install (extra rl): a missing one fails

    out = tmp_path / "ppo.json"
    argv = ["timesteps=2048", "envs=32", "n_steps=64", "count=64"]
    argv += ["eval_episodes=32", "horizon_s=15", f"out={out}"]
    assert ppo.main(argv) == 0
    report = json.loads(out.read_text())
    assert report["timesteps"] >= 2048  # PPO ran the steps (one rollout of 32 x 64)
    assert report["episodes"] == 32
    assert report["entries"] == 0, report
    assert report["min_clearance_m"] >= -1e-6, report
    assert report["filter_acted_episodes"] > 0, report  # the filter had work to do


def test_missing_stable_baselines3_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)  # import raises ImportError
    with pytest.raises(ImportError, match=r"safeguard-nn\[rl\]"):
        ppo.run_ppo(timesteps=1)
