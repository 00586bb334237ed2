"""The velocity-obstacle filter (``safeguard.velocity_obstacle=true``, issue 31): the straight-line
clearance by hand, and the unicycle with fresh networks against targets as fast as and faster
than itself, several at once, two of them converging on it from both sides.

The claim (guidance/velocity_obstacle.py, docs/moving_obstacles.md): from any state where some
course is clear of every moving target for good, the filtered law never enters a target disc,
for any σ network. The tests check the hypothesis (a clear course at the start) with their own
closest-approach formula on a 0.5° grid, not with the filter.
"""

from __future__ import annotations

import math
from pathlib import Path as FilePath

import pytest
import torch
from hydra_config import ROOT, compose_config

from safeguard_nn.assembly.build import build_scenarios, build_setup
from safeguard_nn.evaluation.evaluator import build_variant
from safeguard_nn.geometry.obstacles import clearance
from safeguard_nn.guidance.velocity_obstacle import (
    TurnModel,
    clear_margin,
    velocity_obstacle_filter,
)
from safeguard_nn.saturation.laws import NeuralSaturation
from safeguard_nn.scenarios.sets import ScenarioSet
from safeguard_nn.sim.solve import run_setup
from safeguard_nn.studies.safety_otter import avoidability_section

F64 = torch.float64
EAGER = ["vehicle=unicycle", "checkpoint=null", "sim.compile=false", "logger.tensorboard=false"]
VO = ["safeguard.velocity_obstacle=true", "saturation.inputs=moving"]


def test_clear_margin_by_hand() -> None:
    """min_t |q − v t|² − R² for a head-on, an offset pass and a receding target."""
    q = torch.tensor([[10.0, 0.0]] * 3, dtype=F64)
    v = torch.tensor([[1.0, 0.0], [1.0, 1.0], [-1.0, 0.0]], dtype=F64)
    got = clear_margin(q, v, torch.full((3,), 2.0, dtype=F64))
    # head-on: passes through the centre; (1, 1): closest at t = 5, |(5, −5)|² = 50; receding: now
    assert got.tolist() == pytest.approx([-4.0, 50.0 - 4.0, 100.0 - 4.0], abs=1e-12)


def _clear_course_exists(sc: ScenarioSet, step_deg: float = 0.5) -> torch.Tensor:
    """Per encounter: some course at the vehicle's speed whose straight line never comes within
    a radius of a moving target, for all t ≥ 0 (closest approach of two straight lines)."""
    start, speed, obs, w = sc.start, sc.speed, sc.obstacles, sc.obstacle_velocity
    chi = torch.arange(0.0, 360.0, step_deg, dtype=F64) * math.pi / 180.0
    own = speed[:, None, None, None] * torch.stack((chi.cos(), chi.sin()), -1)[None, :, None]
    rel = own - w[:, None]  # own velocity relative to each target, (S, C, K, 2)
    q = (obs[:, None, :, :2] - start[:, None, None]).expand_as(rel)
    t = ((q * rel).sum(-1) / (rel * rel).sum(-1).clamp(min=1e-18)).clamp(min=0.0)
    miss = (q - t[..., None] * rel).norm(dim=-1)
    return (miss >= obs[:, None, :, 2]).all(-1).any(-1)


def _encounters(folder: FilePath, text: str) -> FilePath:
    path = folder / "converging.yaml"
    path.write_text(text)
    return path


def test_two_discs_converging_on_the_vessel_between_them(tmp_path: FilePath) -> None:
    """North at 2 m/s between two targets 30 m ahead, 16 m to either side, converging on the
    own line at 1 m/s each (their discs meet and overlap from t ≈ 11 s; (M2) fails): with the
    filter no entry for three fresh networks; the paper's law alone is not asked to pass."""
    enc = _encounters(
        tmp_path,
        """\
encounters:
  - start: [0.0, 0.0]
    speed: 2.0
    path: {type: line, origin: [0.0, 0.0], heading_deg: 0.0}
    obstacles:
      - {center: [30.0, -16.0], radius: 5.0, velocity: [0.0, 1.0]}
      - {center: [30.0, 16.0], radius: 5.0, velocity: [0.0, -1.0]}
""",
    )
    args = [*EAGER, *VO, "scenario=file", f"scenario.path={enc}"]
    args += ["sim.horizon_s=40.0", "sim.samples=401", "sim.step_s=0.1"]
    cfg = compose_config("evaluate", args)
    sc = build_scenarios(cfg)
    assert bool(_clear_course_exists(sc).all())
    for seed in range(3):
        setup = build_setup(cfg, saturation=NeuralSaturation(seed=seed, inputs="moving"))
        with torch.no_grad():
            traj = run_setup(setup)
        sc = setup.scenarios
        c = clearance(traj.p, sc.obstacles, sc.obstacle_velocity, setup.t)
        assert float(c.min()) >= -1e-9, seed


def _random_unavoided(count: int, step_s: float, horizon_s: float, seeds: int) -> None:
    """Random encounters, every obstacle moving at 0.5–3 m/s (the vehicle 1.4–4 m/s: up to
    twice its speed), two per encounter: with the filter and ``seeds`` fresh networks, no entry
    (clearance ≥ −1e-9 m) in every encounter with a clear course at the start."""
    args = [*EAGER, *VO, "scenario=random_encounters", f"scenario.count={count}"]
    args += ["scenario.moving_share=1", "scenario.moving_speed_mps=[0.5,3.0]"]
    args += [f"sim.horizon_s={horizon_s}", f"sim.step_s={step_s}"]
    args.append(f"sim.samples={round(horizon_s / step_s) + 1}")
    cfg = compose_config("evaluate", args)
    sc = build_scenarios(cfg)
    speeds = sc.obstacle_velocity.norm(dim=-1)
    faster = (speeds >= sc.speed[:, None]).any(-1)
    assert int(faster.sum()) >= count // 5  # targets as fast as the vehicle or faster
    feasible = _clear_course_exists(sc)
    assert int(feasible.sum()) >= 0.9 * count
    for seed in range(seeds):
        setup = build_setup(cfg, saturation=NeuralSaturation(seed=seed, inputs="moving"))
        with torch.no_grad():
            traj = run_setup(setup)
        c = clearance(traj.p, sc.obstacles, sc.obstacle_velocity, setup.t).min(dim=0).values
        worst = float(c[feasible].min())
        fast = float(c[feasible & faster].min())
        print(f"\nseed {seed}: worst clearance {worst:.3e} m ({fast:.3e} m with a faster target)")
        assert worst >= -1e-9
        assert float((c[feasible] < 2.0).double().mean()) > 0.2  # real encounters


def test_random_moving_targets_up_to_twice_the_speed_no_entry() -> None:
    _random_unavoided(count=300, step_s=0.1, horizon_s=40.0, seeds=1)


@pytest.mark.slow
def test_random_moving_targets_up_to_twice_the_speed_no_entry_large() -> None:
    _random_unavoided(count=1000, step_s=0.02, horizon_s=40.0, seeds=2)


# -- the Otter's turn model: a course is clear when the manoeuvre that reaches it is ----------


def _manoeuvre_clearance(
    p: torch.Tensor, u0: torch.Tensor, course: torch.Tensor, speed: float, obs, w, turn
) -> float:
    """Independent reference: the model manoeuvre integrated with 1 ms steps (straight on u0
    for the delay, a constant-rate turn the shorter way, straight on ``course``), then the
    exact closest approach of the last straight leg; the worst clearance to the moving discs."""
    dt = 1e-3
    chi0 = math.atan2(float(u0[1]), float(u0[0]))
    delta = math.remainder(math.atan2(float(course[1]), float(course[0])) - chi0, 2 * math.pi)
    t_turn = abs(delta) / turn.rate_rad_s
    n = math.ceil((turn.delay_s + t_turn) / dt)
    t = torch.arange(n + 1, dtype=F64) * dt
    s = (t - turn.delay_s).clamp(0.0, t_turn)
    chi = chi0 + math.copysign(1.0, delta) * turn.rate_rad_s * s
    vel = speed * torch.stack((chi.cos(), chi.sin()), -1)
    pos = p + torch.cat((torch.zeros(1, 2, dtype=F64), torch.cumsum(vel[:-1] * dt, 0)))
    centres = obs[None, :, :2] + t[:, None, None] * w[None]
    worst = float(((pos[:, None] - centres).norm(dim=-1) - obs[None, :, 2]).min())
    q = obs[:, :2] + t[-1] * w - pos[-1]  # the last leg, exact (clear_margin's formula)
    rel = speed * course - w
    tc = ((q * rel).sum(-1) / (rel * rel).sum(-1)).clamp(min=0.0)
    miss = (q - tc[:, None] * rel).norm(dim=-1) - obs[:, 2]
    return min(worst, float(miss.min()))


def test_turn_model_rejects_a_course_whose_turn_crosses_a_disc() -> None:
    """Heading north at 2 m/s, κ east: the straight line east clears a target at (6.4, 2.24) m
    (radius 1.5 m, drifting east at 0.06 m/s), but the 15°/s turn to it (radius 7.64 m) passes
    within 0.1 m of its centre. The instantaneous filter keeps κ; the turn model does not, and
    the course it takes is clear by the integrated reference."""
    p = torch.zeros(1, 2, dtype=F64)
    kappa = torch.tensor([[0.0, 1.0]], dtype=F64)
    north = torch.tensor([[1.0, 0.0]], dtype=F64)
    discs = torch.tensor([[[6.4, 2.24, 1.5]]], dtype=F64)
    w = torch.tensor([[[0.0, 0.06]]], dtype=F64)
    moving = torch.ones(1, 1, dtype=torch.bool)
    speed = torch.full((1,), 2.0, dtype=F64)
    same, ok = velocity_obstacle_filter(kappa, p, speed, discs, w, moving)
    assert same.tolist() == kappa.tolist() and bool(ok)
    turn = TurnModel(math.radians(15.0), 0.5)
    assert _manoeuvre_clearance(p[0], north[0], kappa[0], 2.0, discs[0], w[0], turn) < -1.0
    out, ok = velocity_obstacle_filter(kappa, p, speed, discs, w, moving, north, turn)
    assert bool(ok) and float(torch.dot(out[0], kappa[0])) < 1.0 - 1e-6
    assert _manoeuvre_clearance(p[0], north[0], out[0], 2.0, discs[0], w[0], turn) >= 0.0


def test_turn_model_samples_the_start_of_each_leg() -> None:
    """A fast small target (radius 0.6 m, 2.8 m/s) 4 m ahead, κ 179° to starboard: the
    manoeuvre (0.5 s delay, 15°/s) enters its disc within the first second, between the
    position now and the delay leg's first sample. The filter must not call κ clear, and a course
    it calls clear is clear of the disc enlarged by the margin by the integrated reference; a state
    already inside a disc is not feasible (found by a review: the legs' starts were not
    sampled)."""
    turn = TurnModel(math.radians(15.0), 0.5, 1.0)
    p, speed = torch.zeros(1, 2, dtype=F64), torch.full((1,), 2.0, dtype=F64)
    north = torch.tensor([[1.0, 0.0]], dtype=F64)
    a, hd = math.radians(179.0), 3.767042235766815
    kappa = torch.tensor([[math.cos(a), math.sin(a)]], dtype=F64)
    w = 2.7975058555603027 * torch.tensor([[[math.cos(hd), math.sin(hd)]]], dtype=F64)
    discs = torch.tensor([[[3.8039657164720415, 1.458462691164285, 0.5970460593700408]]], dtype=F64)
    moving = torch.ones(1, 1, dtype=torch.bool)
    assert _manoeuvre_clearance(p[0], north[0], kappa[0], 2.0, discs[0], w[0], turn) < 0.0
    out, ok = velocity_obstacle_filter(kappa, p, speed, discs, w, moving, north, turn)
    assert not (torch.equal(out, kappa) and bool(ok))  # κ is not called clear
    if bool(ok):
        big = discs[0] + torch.tensor([0.0, 0.0, 1.0], dtype=F64)
        assert _manoeuvre_clearance(p[0], north[0], out[0], 2.0, big, w[0], turn) >= 0.0
    inside = torch.tensor([[[0.5, 0.0, 0.6]]], dtype=F64)  # 0.1 m inside, moving out
    away = torch.tensor([[[1.0, 0.0]]], dtype=F64)
    south = torch.tensor([[-1.0, 0.0]], dtype=F64)
    _, ok = velocity_obstacle_filter(south, p, speed, inside, away, moving, south, turn)
    assert not bool(ok)


def test_turn_model_best_effort_turns_out_of_the_way() -> None:
    """No manoeuvre clears the enlarged disc (the vessel, 1.55 m/s north, is 1.7 m outside it
    and closing): the best effort must still be a course whose manoeuvre stays out of the true
    disc where one exists, by the integrated reference (κ, straight on, enters by 1.97 m). The
    best effort by the delay leg and the last one, the delay leg being the same for every
    candidate, took a course that entered by 1.1 m (found on random states; in the moving study
    the Otter rode a target's disc inside its edge for tens of seconds with it)."""
    turn = TurnModel(math.radians(15.0), 0.5, 1.0)
    p, speed = torch.zeros(1, 2, dtype=F64), torch.full((1,), 1.548224, dtype=F64)
    north = torch.tensor([[1.0, 0.0]], dtype=F64)
    discs = torch.tensor([[[5.014850, 2.525291, 2.507985]]], dtype=F64)
    w = torch.tensor([[[0.297673, -0.485346]]], dtype=F64)
    moving = torch.ones(1, 1, dtype=torch.bool)
    v = float(speed[0])
    assert _manoeuvre_clearance(p[0], north[0], north[0], v, discs[0], w[0], turn) < -1.0
    out, ok = velocity_obstacle_filter(north, p, speed, discs, w, moving, north, turn)
    assert not bool(ok)
    assert _manoeuvre_clearance(p[0], north[0], out[0], v, discs[0], w[0], turn) >= 0.0


def test_turn_model_is_sound_against_the_integrated_manoeuvre() -> None:
    """300 random states (1–3 targets at 0.2–3 m/s within 10–40 m, the vessel at 1–3.5 m/s on a
    random course, a random κ, random turn rates 8–25°/s and delays 0–1 s): wherever the filter
    says feasible, the manoeuvre to the course it returns is clear of every disc by the
    integrated reference; and the turn model changes the verdict in some of them."""
    g = torch.Generator().manual_seed(31)
    n, k = 300, 3
    u = lambda *shape: torch.rand(*shape, generator=g, dtype=F64)  # noqa: E731
    rng = 10.0 + 30.0 * u(n, k)
    bearing = 2 * math.pi * u(n, k)
    centre = rng[..., None] * torch.stack((bearing.cos(), bearing.sin()), -1)
    radius = 2.0 + 4.0 * u(n, k)
    keep = rng > radius + 1.0  # outside every disc now
    heading = 2 * math.pi * u(n, k)
    w = (0.2 + 2.8 * u(n, k))[..., None] * torch.stack((heading.cos(), heading.sin()), -1)
    moving = (u(n, k) < 0.8) | (torch.arange(k) == 0)
    discs = torch.cat((centre, radius[..., None]), -1)
    p = torch.zeros(n, 2, dtype=F64)
    speed = 1.0 + 2.5 * u(n)
    chi0, chik = 2 * math.pi * u(n), 2 * math.pi * u(n)
    own = torch.stack((chi0.cos(), chi0.sin()), -1)
    kappa = torch.stack((chik.cos(), chik.sin()), -1)
    changed, checked = 0, 0
    for i in range(n):
        if not bool(keep[i].all()):
            continue
        turn = TurnModel(math.radians(8.0 + 17.0 * float(u(1))), float(u(1)))
        args = (discs[i : i + 1], w[i : i + 1], moving[i : i + 1])
        out, ok = velocity_obstacle_filter(
            kappa[i : i + 1], p[i : i + 1], speed[i : i + 1], *args, own[i : i + 1], turn
        )
        inst, _ = velocity_obstacle_filter(kappa[i : i + 1], p[i : i + 1], speed[i : i + 1], *args)
        changed += int(not torch.equal(out, inst))
        if bool(ok):
            m = moving[i]
            c = _manoeuvre_clearance(
                p[i], own[i], out[0], float(speed[i]), discs[i][m], w[i][m], turn
            )
            assert c >= 0.0, (i, c)
            checked += 1
    assert checked >= 150 and changed >= 20, (checked, changed)


@pytest.mark.parametrize("network", ["pretrained/otter.ckpt", "fresh"])
def test_otter_with_the_filter_clears_three_imazu_multi_ship_cases(network: str) -> None:
    """The Otter (6-DOF, autopilot) with the filter and its turn model on imazu12, imazu16 and
    imazu18 (three targets each, at the own ship's speed): no entry, for the default model and a
    fresh network. Without the turn model (courses reached at once) it entered all three, by
    4.2, 6.5 and 8.4 m (docs/imazu.md, issue 31): the command switched between the sides of
    two targets faster than the vessel turns."""
    args = ["vehicle=otter", "scenario=imazu", "scenario.cases=[imazu12,imazu16,imazu18]"]
    args += ["sim.horizon_s=50.0", "sim.step_s=0.1", "sim.samples=501", "sim.compile=false"]
    args += ["logger.tensorboard=false", "safeguard.velocity_obstacle=true"]
    fresh = ["checkpoint=null", "saturation.seed=5"]  # the Otter safeguard's floor and map
    args += fresh if network == "fresh" else [f"checkpoint={ROOT / network}"]
    cfg = compose_config("evaluate", args)
    setup = build_setup(cfg, saturation=build_variant(cfg)[0])
    with torch.no_grad():
        traj = run_setup(setup)
    sc = setup.scenarios
    c = clearance(traj.p, sc.obstacles, sc.obstacle_velocity, setup.t).min(dim=0).values
    assert (sc.obstacle_velocity.norm(dim=-1) > 0).all()  # every target moves
    assert float(c.min()) >= 0.0, c.tolist()


def _time_to_entry(sc: ScenarioSet) -> torch.Tensor:
    """Per encounter: when the vessel, holding its initial heading and speed, would first enter
    a target's disc (+∞: never); the smaller root of |q − (v − w) t| = R by hand."""
    h = torch.stack((sc.heading.cos(), sc.heading.sin()), -1).to(F64)
    v = sc.speed[:, None, None].to(F64) * h[:, None] - sc.obstacle_velocity.to(F64)
    q = sc.obstacles[..., :2].to(F64) - sc.start[:, None].to(F64)
    r = sc.obstacles[..., 2].to(F64)
    a, b, c = (v * v).sum(-1), (q * v).sum(-1), (q * q).sum(-1) - r * r
    d = b * b - a * c
    t = torch.where((b > 0) & (d >= 0), (b - d.clamp(min=0).sqrt()) / a, torch.inf)
    return t.amin(dim=-1)


def test_otter_fresh_networks_random_targets_up_to_and_above_its_speed() -> None:
    """330 random Otter encounters (two targets each, every one moving at 0.5–3 m/s, the Otter
    at 1.5–3.5 m/s, currents ≤ 0.5 m/s), 40 s: the oracle (``scoring.avoidability``, the Otter's
    own turn-and-hold manoeuvres) finds every one avoidable. With the filter (the Otter's
    default) two fresh networks enter none of those detected in time — the ≥ 300 whose initial
    course would not enter a disc within 5 s — including ≥ 60 with a target as fast as the
    Otter or faster. (Of the 8 avoidable ones that start closer, each network enters 2, which
    start 2.0 and 2.4 s from an entry: the filter's turn model finds no clear manoeuvre from
    there, where the oracle's witness is a loiter; docs/moving_obstacles.md.)"""
    args = ["vehicle=otter", "scenario=random_encounters", "scenario.count=330"]
    args += ["scenario.moving_share=1", "scenario.moving_speed_mps=[0.5,3.0]"]
    args += ["scenario.max_obstacles=2", "scenario.current_speed_max=0.5", "scenario.seed=7"]
    args += ["sim.horizon_s=40.0", "sim.step_s=0.1", "sim.samples=401", "sim.compile=false"]
    args += ["logger.tensorboard=false", "checkpoint=null"]
    cfg = compose_config("evaluate", args)
    assert cfg.safeguard.velocity_obstacle  # the Otter's default
    sc = build_scenarios(cfg)
    avoidable = avoidability_section(cfg, sc, 0.1)[1].avoidable
    detected = avoidable & (_time_to_entry(sc) >= 5.0)
    assert int(detected.sum()) >= 300
    faster = (sc.obstacle_velocity.norm(dim=-1) >= sc.speed[:, None]).any(-1)
    assert int((faster & detected).sum()) >= 60
    for seed in (0, 1):
        cfg_k = compose_config("evaluate", [*args, f"saturation.seed={seed}"])
        setup = build_setup(cfg_k, saturation=build_variant(cfg_k)[0])
        with torch.no_grad():
            traj = run_setup(setup)
        c = clearance(traj.p, sc.obstacles, sc.obstacle_velocity, setup.t).min(dim=0).values
        assert float(c[detected].min()) >= 0.0, (seed, int((c[detected] < 0).sum()))
        assert float((c[detected] < 3.0).double().mean()) > 0.2  # real encounters
