"""Tasks of Section IV-A: obstacle fields and goals as configs/env/{train,test}.yaml set them, and the episode
rules (goal reached, jammed, starvation, missed, step budget)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from snakerl import make_env
from snakerl.env.task import (FAILURE_MISSED, FAILURE_NONE, FAILURE_STARVATION, TaskState, gait_window_steps,
                              obstacle_field, sample_goals, update_rules, wrap_angle)

BALANCED = [0.5] * 4 + [0.5]  # u_e per link, K_f


def random_segments(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    start = rng.uniform(-2, 2, (n, 2))
    angle = rng.uniform(-np.pi, np.pi, n)
    return start, start + rng.uniform(1, 3, (n, 1)) * np.stack((np.cos(angle), np.sin(angle)), axis=1)


@pytest.mark.parametrize("scenario, rows, cols", [("train", 3, 3), ("test", 5, 6)])
def test_obstacle_field_layout(env_config, scenario, rows, cols):
    """rows lines of cols cylinders across the path, centre pitch spacing + 2 radius, centred at field_position
    of the way to the goal; the noise moves each coordinate by at most noise_clip."""
    cfg = env_config(scenario)
    ob = cfg.obstacles
    assert (ob.rows, ob.cols) == (rows, cols)
    start, goal = random_segments(20)
    noisy = obstacle_field(cfg, start, goal, np.random.default_rng(1))
    ob.noise_std = 0.0
    clean = obstacle_field(cfg, start, goal, np.random.default_rng(1))
    assert noisy.shape == clean.shape == (20, rows * cols, 2)

    direction = (goal - start) / np.linalg.norm(goal - start, axis=1, keepdims=True)
    normal = np.stack((-direction[:, 1], direction[:, 0]), axis=1)
    centre = start + ob.field_position * (goal - start)
    np.testing.assert_allclose(clean.mean(axis=1), centre, atol=1e-12)
    offset = clean - centre[:, None]
    along = np.einsum("nmk,nk->nm", offset, direction).reshape(-1, rows, cols)
    across = np.einsum("nmk,nk->nm", offset, normal).reshape(-1, rows, cols)
    pitch = ob.spacing + 2 * ob.radius
    np.testing.assert_allclose(np.diff(along, axis=1), pitch, atol=1e-12)
    np.testing.assert_allclose(np.diff(along, axis=2), 0.0, atol=1e-12)  # a row lies across the path
    np.testing.assert_allclose(np.diff(across, axis=2), pitch, atol=1e-12)
    np.testing.assert_allclose(np.diff(across, axis=1), 0.0, atol=1e-12)

    noise = noisy - clean
    assert np.abs(noise).max() <= ob.noise_clip + 1e-12
    assert np.mean(np.isclose(np.abs(noise), ob.noise_clip)) > 0.95  # N(0, 1) clipped to +-0.01 m
    assert 0.0 < ob.field_position < 1.0


@pytest.mark.parametrize("scenario, distance, max_deg", [("train", 1.5, 60.0), ("test", 2.0, 90.0)])
def test_goal_distance_and_angle(env_config, scenario, distance, max_deg):
    """Goals lie at the scenario's distance, |deviation from the heading| uniform in [0, max], either side."""
    cfg = env_config(scenario)
    rng = np.random.default_rng(0)
    position, heading = rng.uniform(-1, 1, (4000, 2)), rng.uniform(-np.pi, np.pi, 4000)
    goal = sample_goals(cfg, position, heading, rng)
    offset = goal - position
    np.testing.assert_allclose(np.linalg.norm(offset, axis=1), distance)
    deviation = np.rad2deg(wrap_angle(np.arctan2(offset[:, 1], offset[:, 0]) - heading))
    assert np.abs(deviation).max() <= max_deg + 1e-9
    assert np.abs(deviation).min() < 1.0 and np.abs(deviation).max() > max_deg - 1.0
    assert 0.45 < np.mean(deviation > 0) < 0.55
    assert abs(np.median(np.abs(deviation)) - max_deg / 2) < 0.05 * max_deg


def rule_steps(cfg, steps: int, contact=True, goal_speed=0.0, reached=False, task=None):
    """Feed update_rules synthetic inputs for ``steps`` steps (each a constant or a function of the step);
    returns (task, jammed [steps], failure [steps])."""
    task = TaskState.zeros(1, 0, gait_window_steps(cfg)) if task is None else task
    value = lambda x, t: x(t) if callable(x) else x  # noqa: E731
    jammed, failure = [], []
    for t in range(steps):
        j, f = update_rules(cfg, task, np.array([value(contact, t)]), np.array([value(goal_speed, t)]),
                            np.array([reached]))
        jammed.append(bool(j[0]))
        failure.append(int(f[0]))
    return task, np.array(jammed), np.array(failure)


def test_jammed_after_jam_time_of_slow_contact(env_config):
    """jam_time = 300 ms = 3 control steps of head contact below v0; contact alone or slowness alone is not."""
    cfg = env_config("train")
    assert (cfg.jam.jam_time, cfg.jam.v0, cfg.control_dt) == (0.3, 0.02, 0.1)
    _, jammed, failure = rule_steps(cfg, 5, goal_speed=0.01)
    assert jammed.tolist() == [False, False, True, True, True]
    assert (failure == FAILURE_NONE).all()
    assert not rule_steps(cfg, 5, goal_speed=0.03)[1].any()
    assert not rule_steps(cfg, 5, contact=False)[1].any()


def test_starvation_after_starvation_time_jammed(env_config):
    """Jammed at 300 ms, starved 900 ms later: failure on step 12 of slow contact, not before."""
    cfg = env_config("train")
    assert cfg.jam.starvation_time == 0.9
    _, _, failure = rule_steps(cfg, 12)
    assert (failure[:11] == FAILURE_NONE).all() and failure[11] == FAILURE_STARVATION


def swinging(t: int) -> float:
    """Goal-direction velocity of a wedged snake whose wave swings it back and forth: +-0.05 m/s, mean 0."""
    return 0.05 * np.sin(2 * np.pi * t / 9)


def test_wedged_swinging_snake_starves(env_config):
    """Head contact on every other step and a goal velocity swinging +-0.05 m/s around 0: the snake starves
    (after the 1.2 s window of jam_time + starvation_time, within two gait cycles), although on half of its
    steps it touches nothing and on some it moves faster than v0."""
    cfg = env_config("test")
    flicker = lambda t: t % 2 == 0  # noqa: E731
    _, jammed, failure = rule_steps(cfg, 40, contact=flicker, goal_speed=swinging)
    starved = np.flatnonzero(failure == FAILURE_STARVATION)
    assert len(starved) and 11 <= starved[0] <= 24 and jammed[: starved[0] + 1].sum() >= 9


def test_jam_rule_spares_progress_and_free_snakes(env_config):
    """The jam rule jams nobody who advances at 2 v0 while touching, nor a slow snake that touches nothing; a new
    task clears its history, so a jam does not carry over to the next goal."""
    cfg = env_config("test")
    assert not rule_steps(cfg, 100, contact=True, goal_speed=0.04)[1].any()
    assert not rule_steps(cfg, 100, contact=False, goal_speed=0.0)[1].any()
    task, jammed, _ = rule_steps(cfg, 6, contact=True, goal_speed=0.0)
    assert jammed[-1]
    task.new_task(np.array([True]))
    assert task.jam_timer[0] == 0 and task.goal_speed_count[0] == 0
    _, jammed, _ = rule_steps(cfg, 3, contact=False, goal_speed=0.0, task=task)
    assert not jammed.any()


def test_missed_after_more_than_missing_steps(env_config):
    """Moving away from the goal for missing_steps (60) steps is allowed; the 61st is a failure."""
    cfg = env_config("train")
    assert cfg.jam.missing_steps == 60
    _, _, failure = rule_steps(cfg, 61, contact=False, goal_speed=-0.1)
    assert (failure[:60] == FAILURE_NONE).all() and failure[60] == FAILURE_MISSED


def test_timers_reset(env_config):
    """jam_time without head contact (a touch counts for jam_time) or progress above v0 over the gait window clears
    the jam and starvation timers, one step toward the goal the miss count, and a reached goal is never a failure."""
    cfg = env_config("train")
    task, _, failure = rule_steps(cfg, 15)
    assert failure[-1] == FAILURE_STARVATION
    rule_steps(cfg, 2, contact=False, task=task)
    assert task.jam_timer[0] > 0.0
    rule_steps(cfg, 1, contact=False, task=task)
    assert task.jam_timer[0] == 0.0
    rule_steps(cfg, 10, task=task)
    assert task.jam_timer[0] > 0.0
    rule_steps(cfg, 12, goal_speed=0.05, task=task)
    assert task.jam_timer[0] == 0.0
    task, _, _ = rule_steps(cfg, 50, contact=False, goal_speed=-0.1)
    rule_steps(cfg, 1, contact=False, goal_speed=0.1, task=task)
    assert task.miss_count[0] == 0
    _, _, failure = rule_steps(cfg, 80, goal_speed=-0.1, reached=True)
    assert (failure == FAILURE_NONE).all()


def test_reaching_the_goal_samples_a_new_one(env_config, drive):
    """Snake 0's goal is moved next to its head: that step is flagged goal_reached, pays R_goal, and a new goal and
    obstacle field are sampled at the goal distance from the head; snake 1 keeps its task."""
    env = make_env(env_config("train"), num_envs=2, seed=0)
    td = env.reset()
    env.task.goal[0] = env.position[0] + [env.radii[env.task.level[0]] / 2, 0.0]  # inside the accepting circle
    goals, obstacles = env.task.goal.copy(), env.physics.obstacles.copy()
    _, out = drive(env, torch.tensor([BALANCED] * 2), 1, td)
    out = out[:, 0]
    assert out["goal_reached"].squeeze(-1).tolist() == [True, False]
    assert out["r_goal"][0, 0] > 0 and out["r_goal"][1, 0] == 0
    assert (out["failure"] == FAILURE_NONE).all()
    new_goal = out["goal_position"].double().numpy()
    assert np.linalg.norm(new_goal[0] - out["head_position"][0].double().numpy()) == pytest.approx(1.5, abs=1e-5)
    np.testing.assert_allclose(new_goal[1], goals[1], atol=1e-6)
    assert not np.allclose(env.physics.obstacles[0], obstacles[0])
    np.testing.assert_array_equal(env.physics.obstacles[1], obstacles[1])


def test_moving_away_misses_and_samples_a_new_goal(env_config, drive):
    """With the goal behind them, crawling snakes fail by missing within 10 s and get a goal ahead."""
    env = make_env(env_config("free"), num_envs=2, seed=0)
    td = env.reset()
    env.task.goal[:] = env.position + [-1.5, 0.0]
    behind = env.task.goal.copy()
    _, out = drive(env, torch.tensor([BALANCED] * 2), 100, td)
    failure = out["failure"].squeeze(-1).numpy()
    for i in range(2):
        steps = np.flatnonzero(failure[i] != FAILURE_NONE)
        assert len(steps) and failure[i, steps[0]] == FAILURE_MISSED
        assert steps[0] >= env.cfg.jam.missing_steps  # the 61st step away at the earliest
        goal = out["goal_position"][i].double().numpy()
        np.testing.assert_allclose(goal[: steps[0]] - behind[i], 0.0, atol=1e-6)
        assert goal[steps[0], 0] > behind[i, 0] + 1.0  # the new goal lies ahead of the heading


def test_episode_truncates_on_step_budget(env_config, drive):
    """done = truncated on step episode_steps, never terminated; a reset starts the count again."""
    env = make_env(env_config("train", "env.episode_steps=5"), num_envs=3, seed=0)
    td, out = drive(env, torch.tensor([BALANCED] * 3), 5)
    done = out["done"].squeeze(-1)
    assert done[:, :4].sum() == 0 and done[:, 4].all()
    assert out["truncated"][:, 4].all() and not out["terminated"].any()
    td, out = drive(env, torch.tensor([BALANCED] * 3), 1)
    assert not out["done"].any()


def test_the_rules_in_torch_follow_numpy(env_config):
    """The same update_rules, obstacle_field and sample_goals on torch tensors (a device's path,
    snakerl.env.arrays) give numpy's results: the timers and failures of 300 random steps of 64 snakes, a field
    and goals from the same points (the draws aside: torch draws its own)."""
    from snakerl.env.arrays import TorchDraws

    cfg = env_config("test")
    n, rng = 64, np.random.default_rng(0)
    host, device = (TaskState.zeros(n, 1, gait_window_steps(cfg), xp=xp) for xp in (np, _compat_torch()))
    assert isinstance(device.jam_timer, torch.Tensor) and device.level.dtype == torch.int64
    for t in range(300):
        contact, speed, reached = rng.random(n) < 0.6, rng.normal(0.0, 0.05, n), rng.random(n) < 0.02
        new = rng.random(n) < 0.05
        out_h = update_rules(cfg, host, contact, speed, reached)
        out_d = update_rules(cfg, device, torch.from_numpy(contact), torch.from_numpy(speed), torch.from_numpy(reached))
        for h, d in zip(out_h, out_d):
            np.testing.assert_array_equal(h, d.numpy())
        host.new_task(new)
        device.new_task(torch.from_numpy(new))
    np.testing.assert_allclose(device.jam_timer.numpy(), host.jam_timer, atol=1e-12)
    np.testing.assert_array_equal(device.since_contact.numpy(), host.since_contact)

    start, goal = random_segments(n)
    cfg.obstacles.noise_std = 0.0  # the same posts where no noise is drawn
    draws = TorchDraws(0, "cpu")
    field = obstacle_field(cfg, torch.from_numpy(start), torch.from_numpy(goal), draws)
    np.testing.assert_allclose(field.numpy(), obstacle_field(cfg, start, goal, rng), atol=1e-12)
    heading = torch.from_numpy(rng.uniform(-np.pi, np.pi, n))
    goals = sample_goals(cfg, torch.from_numpy(start), heading, draws)
    offset = goals.numpy() - start
    np.testing.assert_allclose(np.linalg.norm(offset, axis=1), cfg.goal.distance)
    deviation = np.rad2deg(wrap_angle(np.arctan2(offset[:, 1], offset[:, 0]) - heading.numpy()))
    assert np.abs(deviation).max() <= cfg.goal.angle_max_deg + 1e-9 and (deviation > 0).any() and (deviation < 0).any()


def _compat_torch():
    from array_api_compat import torch as xt

    return xt
