"""Example: stable-baselines3 PPO trained inside the safety filter on the unicycle.

``python -m safeguard_nn.gym.ppo timesteps=4096 out=outputs/gym/ppo.json`` trains PPO
(``MlpPolicy``) for ``timesteps`` steps on ``envs`` unicycle encounters stepped as one torch
batch (:class:`~safeguard_nn.gym.vector.UnicycleEncounterVectorEnv` under
:class:`~safeguard_nn.gym.safety.VectorSafetyFilter`, adapted to stable-baselines3's ``VecEnv``),
then runs the deterministic policy for one episode on each of ``--eval-episodes`` encounters of
another random draw, still filtered, and reports the entries (logged, and a JSON file at
``out``). Needs the optional extra ``rl``: ``pip install "safeguard-nn[rl]"``.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from safeguard_nn.common.device import HOST
from safeguard_nn.common.files import atomic_write_text
from safeguard_nn.common.options import option, parse_options
from safeguard_nn.gym.rollout import rollout
from safeguard_nn.gym.safety import VectorSafetyFilter
from safeguard_nn.gym.vector import EncounterVectorEnv, UnicycleEncounterVectorEnv

__all__ = ["main", "run_ppo"]

log = logging.getLogger(__name__)

_MISSING = (
    'the PPO example needs stable-baselines3: pip install "safeguard-nn[rl]" '
    "(the optional extra rl: gymnasium and stable-baselines3)"
)


def _import_sb3() -> Any:
    try:
        import stable_baselines3
    except ImportError as err:  # the optional extra is not installed
        raise ImportError(_MISSING) from err
    return stable_baselines3


def _sb3_vec_env(env: EncounterVectorEnv | VectorSafetyFilter) -> Any:
    """A stable-baselines3 ``VecEnv`` over a same-step-autoreset encounter vector env."""
    from stable_baselines3.common.vec_env import VecEnv

    class EncounterVecEnv(VecEnv):
        """SB3's API on the batched encounters: dones, list infos, ``terminal_observation``."""

        def __init__(self) -> None:
            self.env = env
            self._actions: np.ndarray | None = None
            super().__init__(env.num_envs, env.single_observation_space, env.single_action_space)

        def reset(self) -> np.ndarray:
            seed = self._seeds[0]
            obs, _ = self.env.reset(seed=seed)
            self._reset_seeds()
            return obs

        def step_async(self, actions: np.ndarray) -> None:
            self._actions = np.asarray(actions, dtype=np.float32).reshape(self.num_envs, 1)

        def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
            assert self._actions is not None
            obs, reward, terminated, truncated, info = self.env.step(self._actions)
            done = terminated | truncated
            infos: list[dict[str, Any]] = []
            for i in range(self.num_envs):
                item: dict[str, Any] = {"entered": bool(info["entered"][i])}
                if done[i]:
                    item["terminal_observation"] = info["final_obs"][i]
                    item["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
                infos.append(item)
            return obs, reward.astype(np.float32), done, infos

        def close(self) -> None:
            self.env.close()

        def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
            if attr_name == "render_mode":
                return [None] * self.num_envs
            return [getattr(self.env, attr_name)] * self.num_envs

        def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
            setattr(self.env, attr_name, value)

        def env_method(
            self, method_name: str, *args: Any, indices: Any = None, **kwargs: Any
        ) -> list[Any]:
            return [getattr(self.env, method_name)(*args, **kwargs)] * self.num_envs

        def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
            return [False] * self.num_envs

    return EncounterVecEnv()


def run_ppo(
    timesteps: int = 4096,
    envs: int = 32,
    n_steps: int = 64,
    seed: int = 0,
    count: int = 200,
    eval_episodes: int = 100,
    horizon_s: float = 20.0,
    a: float | None = None,
    checkpoint: str | None = None,
    baseline: bool = False,
) -> dict[str, Any]:
    """Train PPO inside the safety filter and evaluate it (module docstring); the report.

    ``baseline``: also evaluate the zero action (the LOS law (15) through the filter) on the
    same encounters, under ``"baseline_zero_offset"``, as the reference for the return.
    """
    sb3 = _import_sb3()
    from stable_baselines3 import PPO

    overrides = [f"sim.horizon_s={horizon_s}"]
    kwargs: dict[str, Any] = {"scenario": "random_encounters", "overrides": overrides}
    start = time.perf_counter()
    train_env = VectorSafetyFilter(
        UnicycleEncounterVectorEnv(
            num_envs=envs, autoreset_mode="same_step", count=count, seed=seed, **kwargs
        ),
        a=a,
        checkpoint=checkpoint,
    )
    vec = _sb3_vec_env(train_env)
    vec.seed(seed)
    model = PPO(
        "MlpPolicy",
        vec,
        n_steps=n_steps,
        batch_size=min(256, n_steps * envs),
        n_epochs=4,
        seed=seed,
        device=HOST,  # the policy network on the host (the envs step in torch there)
        verbose=0,
    )
    model.learn(total_timesteps=int(timesteps))
    trained_s = time.perf_counter() - start
    log.info("PPO: %d steps in %.1f s", model.num_timesteps, trained_s)
    eval_env = VectorSafetyFilter(
        UnicycleEncounterVectorEnv(
            num_envs=eval_episodes, count=eval_episodes, seed=seed + 1000, **kwargs
        ),
        a=a,
        checkpoint=checkpoint,
    )

    def policy(obs: np.ndarray) -> np.ndarray:
        actions, _ = model.predict(obs, deterministic=True)
        return np.asarray(actions)

    report = rollout(eval_env, policy, seed)
    if baseline:
        report["baseline_zero_offset"] = rollout(
            eval_env, lambda obs: np.zeros((obs.shape[0], 1), dtype=np.float32), seed
        )
    report.update(
        {
            "timesteps": int(model.num_timesteps),
            "requested_timesteps": int(timesteps),
            "envs": envs,
            "train_encounters": count,
            "horizon_s": horizon_s,
            "saturation": "checkpoint" if checkpoint else "tanh",
            "checkpoint": checkpoint,
            "a_m": a,
            "train_s": round(trained_s, 2),
            "wall_s": round(time.perf_counter() - start, 2),
            "stable_baselines3": str(sb3.__version__),
        }
    )
    log.info(
        "PPO evaluated under the filter: %d entries in %d episodes (smallest clearance %.3g m, "
        "the filter acted in %d)",
        report["entries"],
        report["episodes"],
        report["min_clearance_m"],
        report["filter_acted_episodes"],
    )
    return report


@dataclass
class PPOOptions:
    """The command line's options (``key=value``; ``--help``)."""

    timesteps: int = option(4096, "PPO steps to train")
    envs: int = option(32, "encounters per batch")
    n_steps: int = option(64, "PPO rollout steps per env")
    seed: int = option(0, "the seed of the encounters and of PPO")
    count: int = option(200, "training encounters")
    eval_episodes: int = option(100, "evaluation encounters")
    horizon_s: float = option(20.0, "episode horizon [s]")
    a: float | None = option(None, "tanh's a [m] (null: 3)")
    checkpoint: str | None = option(None, "a checkpoint's sigma_phi instead")
    threads: int = option(1, "torch threads")
    baseline: bool = option(False, "also evaluate the zero offset (the LOS law)")
    out: str = option("outputs/gym/ppo.json", "the JSON report")


def main(argv: Sequence[str] | None = None) -> int:
    """Command line of the example (``--help``)."""
    args, overrides = parse_options(
        PPOOptions,
        argv,
        "python -m safeguard_nn.gym.ppo",
        (__doc__ or "").splitlines()[0],
        "nothing (the example takes no configuration overrides)",
    )
    if overrides:
        raise SystemExit(f"unknown options {overrides} (see python -m safeguard_nn.gym.ppo --help)")
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    torch.set_num_threads(max(1, args.threads))
    report = run_ppo(
        args.timesteps,
        args.envs,
        args.n_steps,
        args.seed,
        args.count,
        args.eval_episodes,
        args.horizon_s,
        args.a,
        args.checkpoint,
        args.baseline,
    )
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out, json.dumps(report, indent=2) + "\n")
    log.info("report: %s", out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
