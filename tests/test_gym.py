"""The Gymnasium environments (safeguard_nn.gym): registration, the API checker, seeding, the
observation against independent geometry, the reward against the loss terms (26)–(27) by hand,
termination on entry, and the vector env against N single envs."""

from __future__ import annotations

import ast
import math
import warnings
from pathlib import Path

import gymnasium
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

import safeguard_nn.gym
from safeguard_nn.geometry.obstacles import ENTRY_TOLERANCE_M
from safeguard_nn.gym import (
    ENV_IDS,
    SafetyFilter,
    UnicycleEncounterVectorEnv,
    VectorSafetyFilter,
)
from safeguard_nn.gym.commanded import select_loop
from safeguard_nn.gym.observation import observation_names
from safeguard_nn.sim.solve import simulate

ROOT = Path(__file__).resolve().parents[1]
UNICYCLE, OTTER = ENV_IDS["unicycle"], ENV_IDS["otter"]
SMALL = {"scenario": "random_encounters", "count": 6, "seed": 2}
#: The checker's one expected remark on a wrapped env (it recommends checking env.unwrapped).
WRAPPED = "is different from the unwrapped version"

#: A straight path North through the origin, obstacle (20 m N, 0 m E, r = 5 m); the unicycle at
#: 2 m/s starts 8 m before its centre (B = −3 m), heading North.
HAND_FILE = """
obstacles: [{center: [20.0, 0.0], radius: 5.0}]
encounters:
  - start: [12.0, 0.0]
    heading_deg: 0.0
    speed: 2.0
    path: {type: line, origin: [0.0, 0.0], heading_deg: 0.0}
  - start: [-60.0, 3.0]
    heading_deg: 10.0
    speed: 2.0
    path: {type: line, origin: [0.0, 0.0], heading_deg: 0.0}
"""


@pytest.fixture()
def hand_file(tmp_path: Path) -> Path:
    path = tmp_path / "hand.yaml"
    path.write_text(HAND_FILE)
    return path


def _checked(env: gymnasium.Env, allowed: tuple[str, ...] = ()) -> None:
    """check_env, failing on any warning it raises except ``allowed`` ones."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    problems = [str(w.message) for w in caught if not any(a in str(w.message) for a in allowed)]
    assert not problems, problems


def test_both_envs_are_registered_with_a_vector_entry_point() -> None:
    for env_id in (UNICYCLE, OTTER):
        spec = gymnasium.spec(env_id)
        assert spec.entry_point.startswith("safeguard_nn.gym.envs:")
        assert str(spec.vector_entry_point).startswith("safeguard_nn.gym.vector:")
    vec = gymnasium.make_vec(UNICYCLE, num_envs=2, **SMALL)
    assert isinstance(vec, UnicycleEncounterVectorEnv)
    assert vec.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.NEXT_STEP


@pytest.mark.parametrize("env_id", [UNICYCLE, OTTER])
def test_check_env_passes_without_warnings(env_id: str) -> None:
    env = gymnasium.make(env_id, **SMALL, overrides=["sim.horizon_s=5"])
    _checked(env.unwrapped)
    _checked(env, (WRAPPED,))
    filtered = SafetyFilter(gymnasium.make(env_id, **SMALL, overrides=["sim.horizon_s=5"]))
    _checked(filtered, (WRAPPED,))
    assert env.observation_space.shape == (len(observation_names(env.unwrapped.vehicle)),)
    assert env.action_space.shape == (1,)
    assert env.observation_space.dtype == np.float32


def test_reset_with_a_seed_is_deterministic() -> None:
    env = gymnasium.make(UNICYCLE, scenario="random_encounters", count=50, seed=0)
    first = [env.reset(seed=s) for s in range(6)]
    again = [env.reset(seed=s) for s in range(6)]
    for (o1, i1), (o2, i2) in zip(first, again, strict=True):
        assert np.array_equal(o1, o2) and i1["encounter"] == i2["encounter"]
    assert len({i["encounter"] for _, i in first}) > 1  # seeds pick different encounters
    assert env.reset(options={"encounter": 7})[1]["encounter"] == 7


def _independent_geometry(world: object, info: dict, obs: np.ndarray) -> None:
    """B, z_o (vehicle frame) and the unicycle's speed from the obstacle table and the info."""
    sc = world.scenarios  # type: ignore[attr-defined]
    table = sc.obstacles[info["encounter"]].numpy()
    d = info["position_m"][None, :] - table[:, :2]
    barriers = table[:, 2] - np.linalg.norm(d, axis=1)
    k = int(np.argmax(barriers))
    z_o = d[k] / np.linalg.norm(d[k])
    psi = info["heading_rad"]
    z_body = np.array(
        [
            math.cos(psi) * z_o[0] + math.sin(psi) * z_o[1],
            -math.sin(psi) * z_o[0] + math.cos(psi) * z_o[1],
        ]
    )
    np.testing.assert_allclose(obs[6], barriers[k], rtol=1e-6, atol=1e-5)
    np.testing.assert_allclose(info["B"], barriers[k], rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(obs[7:9], z_body, atol=1e-6)


def test_observation_against_independent_geometry(hand_file: Path) -> None:
    env = gymnasium.make(UNICYCLE, scenario=str(hand_file), action="course")
    rng = np.random.default_rng(0)
    for encounter in (0, 1):
        obs, info = env.reset(seed=1, options={"encounter": encounter})
        for step in range(4):
            p, psi = info["position_m"], info["heading_rad"]
            # the path is the line North through the origin: ε₂ = east, τ = North
            np.testing.assert_allclose(obs[0], p[1], atol=1e-5)
            np.testing.assert_allclose(obs[2:4], [math.cos(psi), math.sin(psi)], atol=1e-6)
            np.testing.assert_allclose(obs[11], 2.0, atol=1e-6)  # speed
            np.testing.assert_allclose(obs[9:11], 0.0)  # static obstacle
            _independent_geometry(env.unwrapped.world, info, obs)
            if step == 0:
                assert psi == pytest.approx(0.0 if encounter == 0 else math.radians(10.0))
            obs, _, terminated, _, info = env.step(rng.uniform(-0.3, 0.3, 1).astype(np.float32))
            assert not terminated


def test_otter_observation_against_independent_geometry() -> None:
    env = gymnasium.make(OTTER, **SMALL)
    obs, info = env.reset(seed=3)
    for _ in range(3):
        _independent_geometry(env.unwrapped.world, info, obs)
        obs, _, _, _, info = env.step(np.array([0.2], dtype=np.float32))
    x = env.unwrapped.core.x[0]
    np.testing.assert_allclose(obs[11:14], x[[7, 8, 12]].numpy(), atol=1e-5)  # u, v, r


def _hand_reward(p: np.ndarray, chi0: float, chi1: float, evasive_only: bool) -> float:
    """−Δt·(l₁ + l₂) of eqs. (26)–(27) with the default loss (c₁ = 1, c₂ = 0.3046 per
    (deg/s)², c₃ = 10 deg/s) and 𝒩 under tanh(B/3), for the hand file's first encounter."""
    dt, c1, c2, c3 = 0.5, 1.0, 0.3046, 10.0
    eps2 = p[1]
    los = np.array([20.0, -eps2]) / math.hypot(20.0, eps2)  # κ̄ on the North line, Δ = 20 m
    d = p - np.array([20.0, 0.0])
    B, z_o = 5.0 - np.linalg.norm(d), d / np.linalg.norm(d)
    evasive = float(z_o @ los) < math.tanh(B / 3.0) or not evasive_only
    omega = abs((chi1 - chi0 + math.pi) % (2 * math.pi) - math.pi) / dt * 180.0 / math.pi
    l1 = c1 * eps2**2 if evasive else 0.0
    l2 = c2 * (omega - c3) ** 2 if evasive and omega >= c3 else 0.0
    return -dt * (l1 + l2)


@pytest.mark.parametrize("reward_on", ["evasive", "always"])
def test_reward_is_the_negated_loss_terms_by_hand(hand_file: Path, reward_on: str) -> None:
    env = gymnasium.make(UNICYCLE, scenario=str(hand_file), action="course", reward_on=reward_on)
    # encounter 0: a course East (a = 0.5: χ = π/2) for 0.5 s, 8 m before the obstacle: evasive
    env.reset(options={"encounter": 0})
    _, reward, terminated, _, info1 = env.step(np.array([0.5], dtype=np.float32))
    np.testing.assert_allclose(info1["position_m"], [12.0, 1.0], atol=1e-12)
    expected = _hand_reward(info1["position_m"], 0.0, math.pi / 2, reward_on == "evasive")
    assert info1["evasive"] and not terminated
    assert reward == pytest.approx(expected, rel=1e-9)
    assert reward < -4000  # the 170 deg/s turn-rate excess dominates
    # encounter 1: 80 m before the obstacle, a small turn: inside 𝒩 (no charge on "evasive")
    env.reset(options={"encounter": 1})
    _, reward, _, _, info2 = env.step(np.array([0.05], dtype=np.float32))
    expected = _hand_reward(info2["position_m"], math.radians(10.0), 0.05 * math.pi, False)
    assert not info2["evasive"]
    assert reward == (pytest.approx(expected, rel=1e-9) if reward_on == "always" else 0.0)


def test_entry_terminates_and_the_filter_prevents_it(hand_file: Path) -> None:
    env = gymnasium.make(UNICYCLE, scenario=str(hand_file), action="course", entry_penalty=500.0)
    env.reset(options={"encounter": 0})
    north = np.array([0.0], dtype=np.float32)
    steps = 0
    for _ in range(10):  # straight at the centre: the boundary is 3 m, i.e. 1.5 s, ahead
        _, reward, terminated, truncated, info = env.step(north)
        steps += 1
        if terminated:
            break
    assert terminated and not truncated and steps == 4  # touched at 1.5 s, entered after
    assert info["entered"] and info["clearance_m"] < -ENTRY_TOLERANCE_M
    assert reward == -500.0  # on the path, not turning: only the entry penalty
    with pytest.raises(gymnasium.error.ResetNeeded):
        env.unwrapped.step(north)
    safe = SafetyFilter(gymnasium.make(UNICYCLE, scenario=str(hand_file), action="course"), a=2.0)
    safe.reset(options={"encounter": 0})
    acted = 0.0
    for _ in range(12):
        _, _, terminated, truncated, info = safe.step(north)
        assert not terminated and info["clearance_m"] >= -ENTRY_TOLERANCE_M
        acted = max(acted, info["filtered"])
    assert acted > math.radians(30)  # κ turned the command away from the obstacle


#: Head-on with a moving obstacle: COLREG Rule 14 prescribes starboard (East), the paper's side
#: rule (sgn with its tie band) takes port for an exactly head-on course.
HEAD_ON_FILE = """
encounters:
  - start: [0.0, 0.0]
    heading_deg: 0.0
    speed: 2.0
    path: {type: line, origin: [0.0, 0.0], heading_deg: 0.0}
    obstacles: [{center: [30.0, 0.0], radius: 5.0, velocity: [-1.0, 0.0]}]
"""


@pytest.mark.parametrize("env_id", [UNICYCLE, OTTER], ids=["unicycle", "otter"])
def test_zero_offset_under_the_filter_is_the_package_law(env_id: str) -> None:
    """δ = 0 through the filter with the reference σ is the closed loop (15)/(17) itself."""
    vec = gymnasium.make_vec(env_id, num_envs=4, **SMALL, overrides=["sim.horizon_s=4"])
    _same_as_the_law(VectorSafetyFilter(vec), 8)


@pytest.mark.parametrize("env_id", [UNICYCLE, OTTER], ids=["unicycle", "otter"])
def test_zero_offset_with_a_moving_obstacle_and_colreg_is_the_package_law(
    env_id: str, tmp_path: Path
) -> None:
    """The same with a moving obstacle, head-on, and ``safeguard.side=colreg``: the filter takes
    the law's COLREG side (starboard, East), not the paper's side (port)."""
    path = tmp_path / "head_on.yaml"
    path.write_text(HEAD_ON_FILE)
    vec = gymnasium.make_vec(
        env_id, num_envs=1, scenario=str(path), overrides=["safeguard.side=colreg"]
    )
    states = _same_as_the_law(VectorSafetyFilter(vec), 16)
    core = vec.unwrapped.core
    assert core.dynamics.moving and core.dynamics.obstacle_side is not None
    assert float(states[..., 1].max()) > 1.0  # evaded to starboard


def _same_as_the_law(vec: VectorSafetyFilter, steps: int) -> torch.Tensor:
    core = vec.unwrapped.core
    n = vec.num_envs
    vec.reset(seed=0, options={"encounters": list(range(n))})
    states = [core.x.clone()]
    for _ in range(steps):
        vec.step(np.zeros((n, 1), dtype=np.float32))
        states.append(core.x.clone())
    world = core.world
    times = torch.arange(steps + 1, dtype=torch.float64) * 0.5
    reference = select_loop(world.loop, torch.arange(n), world.saturation, None)
    traj = simulate(reference, world.x0[:n], times, "rk4", {"step_size": world.step_s})
    torch.testing.assert_close(torch.stack(states), traj.x, rtol=0, atol=1e-9)
    return torch.stack(states)


def _actions(n: int, steps: int) -> np.ndarray:
    return np.random.default_rng(5).uniform(-1, 1, (steps, n, 1)).astype(np.float32)


@pytest.mark.parametrize("filtered", [False, True])
def test_vector_env_equals_single_envs_with_the_same_actions(filtered: bool) -> None:
    n, kwargs = 3, {**SMALL, "overrides": ["sim.horizon_s=1.5"]}
    vec = gymnasium.make_vec(UNICYCLE, num_envs=n, **kwargs)
    singles = [gymnasium.make(UNICYCLE, **kwargs) for _ in range(n)]
    if filtered:
        vec = VectorSafetyFilter(vec)
        singles = [SafetyFilter(e) for e in singles]
    obs, info = vec.reset(seed=11)
    single = [e.reset(seed=11 + i) for i, e in enumerate(singles)]
    np.testing.assert_array_equal(obs, np.stack([o for o, _ in single]))
    pending, resets = np.zeros(n, dtype=bool), 0
    for a in _actions(n, 8):  # 3 steps per episode: two autoresets each
        obs, reward, term, trunc, info = vec.step(a)
        for i, e in enumerate(singles):
            if pending[i]:  # NEXT_STEP: this step resets sub-env i
                o, inf = e.reset()
                resets += 1
                r, te, tr = 0.0, False, False
            else:
                o, r, te, tr, inf = e.step(a[i])
            np.testing.assert_array_equal(obs[i], o)  # bit for bit: one core, N = 1 or 3
            assert reward[i] == r
            assert (term[i], trunc[i]) == (te, tr)
            assert info["encounter"][i] == inf["encounter"]
            assert info["filtered"][i] == inf["filtered"]
        pending = term | trunc
    assert resets >= n


def test_same_step_autoreset_returns_the_final_observation() -> None:
    vec = UnicycleEncounterVectorEnv(
        num_envs=2, autoreset_mode="same_step", **SMALL, overrides=["sim.horizon_s=1"]
    )
    vec.reset(seed=0)
    vec.step(np.zeros((2, 1), dtype=np.float32))
    obs, _, term, trunc, info = vec.step(np.zeros((2, 1), dtype=np.float32))
    assert (trunc & ~term).all() and info["_final_obs"].all()
    assert all(o.shape == obs[0].shape for o in info["final_obs"])
    assert (info["time_s"] == 0.0).all()  # already the next episode's first observation
    np.testing.assert_allclose(info["final_info"]["time_s"], 1.0)


def test_moving_obstacles_are_observed() -> None:
    env = gymnasium.make(
        UNICYCLE, **SMALL, overrides=["scenario.moving_share=1.0", "sim.horizon_s=2"]
    )
    env = SafetyFilter(env)
    obs, _ = env.reset(seed=0)
    assert np.abs(obs[9:11]).max() > 0  # the critical obstacle's velocity
    for _ in range(4):
        obs, _, terminated, truncated, info = env.step(env.action_space.sample())
    assert info["time_s"] == pytest.approx(2.0)
    assert truncated or terminated


def test_nothing_outside_the_gym_package_imports_it() -> None:
    for path in (ROOT / "safeguard_nn").rglob("*.py"):
        if "gym" in path.relative_to(ROOT / "safeguard_nn").parts[:1]:
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            assert not any(n.startswith("safeguard_nn.gym") for n in names), path
    assert safeguard_nn.gym.__name__ == "safeguard_nn.gym"
