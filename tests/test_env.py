"""SnakeEnv as TorchRL sees it (specs, partial resets, bad actions, divergences) and the open-loop gaits the CPG
drives: forward at balanced input, turning with a tonic bias, slower with a larger K_f."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torchrl.envs.utils import check_env_specs

from snakerl import make_env

BALANCED = [0.5] * 4 + [0.5]  # u_e per link, K_f
OBSERVATIONS = ("goal", "curvature", "contact", "nearest_obstacle")


def open_loop_env(env_config, num_envs: int):
    """Free space and a goal too far to be reached, so no task switch interferes with the gait."""
    return make_env(env_config("free", "env.goal.distance=100.0"), num_envs=num_envs, seed=0)


@pytest.mark.parametrize("num_envs", [1, 8])
@pytest.mark.parametrize("scenario", ["free", "train", "test"])
def test_specs(env_config, scenario, num_envs):
    env = make_env(env_config(scenario), num_envs=num_envs, seed=0)
    check_env_specs(env, seed=0)
    keys = set(env.observation_spec.keys())
    assert {*OBSERVATIONS, "is_init", "contact_force"} <= keys
    assert not {"observation", "state", "c1_feedback", "obstacle"} & keys
    widths = {key: env.observation_spec[key].shape[-1] for key in OBSERVATIONS}
    assert widths == {"goal": 4, "curvature": 4, "contact": 10, "nearest_obstacle": 2}
    assert env.observation_spec["is_init"].dtype == torch.bool
    td = env.reset()
    assert td["is_init"].all()
    torch.testing.assert_close(td["contact"], torch.tanh(td["contact_force"] / env.cfg.contact_scale))
    td = env.step(env.rand_action(td))
    assert not td["next", "is_init"].any()


@pytest.mark.parametrize("controller", ["contact_aware", "ppoc_cpg"])
def test_specs_with_the_primer_of_c1s_memory(env_config, controller):
    from snakerl.config import ControllerConfig
    from snakerl.controllers import build_controller

    ctl = build_controller(ControllerConfig(name=controller, hidden=8, layers=2), env_config("train"))
    env = make_env(env_config("train"), num_envs=3, seed=0, policy=ctl.policy)
    check_env_specs(env, seed=0)
    assert {"c1_prev_action", "c1_prev_option", "c1_prev_beta"} <= set(env.observation_spec.keys())
    td = env.reset()
    with torch.no_grad():  # the policy's next memory survives env.step and step_mdp moves it to the root
        td = env.step(ctl.policy(td))
        written = td["next", "c1_prev_option"].clone()
        assert torch.equal(written, td["option"].float())
        assert torch.equal(env.step_mdp(td)["c1_prev_option"], written)


def test_partial_reset_touches_only_masked_snakes(env_config, drive):
    env = make_env(env_config("train"), num_envs=4, seed=0)
    td, _ = drive(env, torch.tensor([BALANCED] * 4), 10)
    state, goal, obstacles = env.physics.state.copy(), env.task.goal.copy(), env.physics.obstacles.copy()
    cpg, steps, before = env.cpg_state.clone(), env.task.steps.copy(), td.clone()
    mask = np.array([True, False, True, False])
    td["_reset"] = torch.from_numpy(mask).unsqueeze(-1)
    out = env.reset(td)
    keep = ~mask
    np.testing.assert_array_equal(env.physics.state[keep], state[keep])
    np.testing.assert_array_equal(env.task.goal[keep], goal[keep])
    np.testing.assert_array_equal(env.physics.obstacles[keep], obstacles[keep])
    assert torch.equal(env.cpg_state[keep], cpg[keep])
    np.testing.assert_array_equal(env.task.steps, np.where(mask, 0, steps))
    for key in OBSERVATIONS:
        assert torch.equal(out[key][keep], before[key][keep]), key
    assert out["is_init"].squeeze(-1).tolist() == mask.tolist()
    np.testing.assert_array_equal(env.physics.state[mask], np.tile(env.physics.initial_state, (2, 1)))
    assert (out["head_position"][mask] == 0).all()
    assert not np.isclose(env.task.goal[mask], goal[mask]).any()
    assert not np.isclose(env.physics.obstacles[mask, :, :2], obstacles[mask, :, :2]).any()


def test_a_failed_task_pays_only_the_potential_field(env_config, drive):
    """A snake crawling away from a goal behind it misses it every few steps; as in the paper, the step a task
    fails pays the potential field's terms and nothing else."""
    cfg = env_config("free", "env.goal.angle_min_deg=180", "env.goal.angle_max_deg=180", "env.jam.missing_steps=3")
    _, out = drive(make_env(cfg, num_envs=2, seed=0), torch.tensor([BALANCED] * 2), 30)
    assert (out["failure"] != 0).sum() >= 4
    torch.testing.assert_close(out["reward"], out["r_goal"] + out["r_att"] + out["r_rep"])


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_action_raises(env_config, bad):
    env = make_env(env_config("free"), num_envs=2, seed=0)
    td = env.reset()
    action = torch.tensor([BALANCED] * 2)
    action[1, 2] = bad
    td["action"] = action
    with pytest.raises(ValueError, match="NaN or inf"):
        env.step(td)


# MuJoCo resets a data whose qpos/qvel/qacc turns NaN, inf or > 1e10 itself inside the rollout; BatchPhysics.step
# detects that by the snake's clock, and catches a velocity that stays finite but above QVEL_LIMIT directly.
@pytest.mark.parametrize("dof, value", [
    pytest.param(2, 500.0, id="launch"),  # 500 m/s upward: stays finite and above the limit
    pytest.param(0, float("nan"), id="nan"),
    pytest.param(0, 1e3, id="slam"),  # 1 km/s along the ground: the contacts blow up
])
def test_divergence_resets_only_that_snake(env_config, drive, monkeypatch, tmp_path, dof, value):
    """Snake 1's state is corrupted before a step: it alone is flagged, counted and reset, and snakes 0 and 2 move
    exactly as in an untouched copy of the env on that step and stay with it afterwards."""
    monkeypatch.chdir(tmp_path)  # MuJoCo writes its warnings to MUJOCO_LOG.TXT in the working directory
    action = torch.tensor([BALANCED] * 3)
    env, ref = open_loop_env(env_config, 3), open_loop_env(env_config, 3)
    td, _ = drive(env, action, 20)
    td_ref, _ = drive(ref, action, 20)
    env.physics.state[1, env.physics.qvel_slice.start + dof] = value
    td, out = drive(env, action, 1, td)
    td_ref, out_ref = drive(ref, action, 1, td_ref)
    out, out_ref = out[:, 0], out_ref[:, 0]

    assert out["diverged"].squeeze(-1).tolist() == [False, True, False]
    assert env.divergence_count == 1 and ref.divergence_count == 0
    np.testing.assert_array_equal(env.physics.state[1], env.physics.initial_state)
    assert env.task.steps[1] == 0 and out["reward"][1, 0] == 0.0
    others = [0, 2]
    np.testing.assert_array_equal(env.physics.state[others], ref.physics.state[others])
    assert torch.equal(out["reward"][others], out_ref["reward"][others])

    _, after = drive(env, action, 30, td)
    _, after_ref = drive(ref, action, 30, td_ref)
    assert not after["diverged"].any() and env.divergence_count == 1
    assert out["is_init"].squeeze(-1).tolist() == [False, True, False]  # the step after the divergence
    assert not after["is_init"].any()
    gap = (after["head_position"][others] - after_ref["head_position"][others]).norm(dim=-1)
    assert gap.max() < 0.01  # only the pressure noise differs: the reset drew from the shared generator


GAITS = {  # case: (u_e for every link, K_f)
    "kf0.25": (0.5, 0.25), "balanced": (0.5, 0.5), "kf0.75": (0.5, 0.75), "kf1.0": (0.5, 1.0),
    "left": (0.4, 0.5), "right": (0.6, 0.5), "head_left": ([0.4, 0.5, 0.5, 0.5], 0.5),
    "head_right": ([0.6, 0.5, 0.5, 0.5], 0.5),
}
GAIT_SECONDS = 30.0


@pytest.fixture(scope="module")
def gaits(env_config, drive):
    """Head positions [case, step, 2] of one open-loop rollout holding every case's action for 30 s."""
    env = open_loop_env(env_config, len(GAITS))
    action = torch.tensor([(u if isinstance(u, list) else [u] * 4) + [kf] for u, kf in GAITS.values()])
    _, out = drive(env, action, int(GAIT_SECONDS / env.cfg.control_dt))
    position = out["head_position"].double().numpy()
    return {name: position[i] for i, name in enumerate(GAITS)}


def speed(path: np.ndarray) -> float:
    return float(np.linalg.norm(path[-1] - path[0]) / GAIT_SECONDS)


def test_balanced_input_crawls_forward(gaits):
    path = gaits["balanced"]
    print(f"balanced speed {speed(path):.3f} m/s, end {path[-1].round(3)}")
    assert speed(path) >= 0.05
    assert path[-1, 0] > 2 * abs(path[-1, 1])  # mostly along the initial heading (+x)


def test_tonic_bias_turns(gaits):
    """u_e < 0.5 ends to the left (+y), u_e > 0.5 to the right (-y), well beyond the balanced gait's drift."""
    left, right, drift = gaits["left"][-1, 1], gaits["right"][-1, 1], gaits["balanced"][-1, 1]
    print(f"lateral displacement: u_e 0.4 {left:.2f} m, 0.5 {drift:.2f} m, 0.6 {right:.2f} m")
    assert left > 0.5 and right < -0.5
    assert left - drift > 0.5 and drift - right > 0.5


def test_a_head_link_bias_alone_turns_the_same_way(gaits):
    """The head link's tonic input alone steers like all four (u > 0.5: right, -y): the convention R2's reflexes
    are read in (docs/research_log.md, An R2 that starts from a reflex)."""
    left, right, drift = gaits["head_left"][-1, 1], gaits["head_right"][-1, 1], gaits["balanced"][-1, 1]
    print(f"lateral displacement, head link only: u_e 0.4 {left:.2f} m, 0.5 {drift:.2f} m, 0.6 {right:.2f} m")
    assert left - drift > 0.3 and drift - right > 0.3


def test_kf_sets_speed_monotonically(gaits):
    speeds = [speed(gaits[name]) for name in ("kf0.25", "balanced", "kf0.75", "kf1.0")]
    print("speed (m/s) at K_f 0.25, 0.5, 0.75, 1.0:", np.round(speeds, 3).tolist())
    assert np.all(np.diff(speeds) < 0)


def test_held_snakes_change_nothing_for_the_others(env_config, drive):
    """Holding snakes (evaluation tests that ended) freezes their bodies and leaves every other snake's outputs
    bit for bit those of an env that steps everyone, the random draws included."""
    action = torch.tensor([BALANCED] * 4)
    env, ref = make_env(env_config("train"), num_envs=4, seed=0), make_env(env_config("train"), num_envs=4, seed=0)
    td, _ = drive(env, action, 5)
    td_ref, _ = drive(ref, action, 5)
    held = np.array([False, True, False, True])
    env.hold(held)
    frozen = env.physics.state[held].copy()
    td, out = drive(env, action, 15, td)
    _, out_ref = drive(ref, action, 15, td_ref)
    np.testing.assert_array_equal(env.physics.state[held], frozen)
    for key in (*OBSERVATIONS, "reward", "head_position", "velocity", "contact_force", "goal_position", "failure"):
        assert torch.equal(out[key][~held], out_ref[key][~held]), key
    np.testing.assert_array_equal(env.physics.state[~held], ref.physics.state[~held])
    env.hold(None)
    td, out = drive(env, action, 2, td)
    assert not np.array_equal(env.physics.state[held], frozen)


def test_a_divergence_sets_is_init_and_c1_chooses_a_fresh_option(env_config, monkeypatch, tmp_path):
    """The step after the env reset a diverged snake has ``is_init`` set for that snake alone: the primer puts
    C1's reset memory (option -1) in that step's ``next`` and C1 chooses a fresh option there, while the other
    snakes keep theirs."""
    from snakerl.config import ControllerConfig
    from snakerl.controllers import build_controller
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    monkeypatch.chdir(tmp_path)  # MuJoCo's warning log
    torch.manual_seed(0)
    ctl = build_controller(ControllerConfig(name="ppoc_cpg", hidden=8, layers=2), env_config("free"))
    c1 = ctl["c1"]
    last, kn = c1.actor.net[-1], c1.k * c1.n
    with torch.no_grad():  # beta ~ 0: an option is kept until a reset; a fresh choice is option 0
        last.weight[kn:] = 0.0
        last.bias[kn: kn + c1.k] = -60.0
        last.bias[kn + c1.k:] = torch.tensor([30.0] + [-30.0] * (c1.k - 1))
    env = make_env(env_config("free", "env.goal.distance=100.0"), num_envs=3, seed=0, policy=ctl.policy)
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        td = env.reset()
        for _ in range(5):
            td = env.step_mdp(env.step(ctl.policy(td)))
        assert (td["c1_prev_option"] == 0).all() and not td["is_init"].any()
        td["c1_prev_option"] = torch.ones(3, 1)  # every snake holds option 1
        env.physics.state[1, env.physics.qvel_slice.start] = float("nan")
        td = env.step(ctl.policy(td))
        assert td["next", "diverged"].squeeze(-1).tolist() == [False, True, False]
        assert td["next", "is_init"].squeeze(-1).tolist() == [False, True, False]
        assert td["next", "c1_prev_option"].squeeze(-1).tolist() == [1.0, -1.0, 1.0]
        assert torch.equal(td["next", "c1_prev_action"][1], torch.zeros(4))
        td = ctl.policy(env.step_mdp(td))
    assert td["option_switched"].squeeze(-1).tolist() == [False, True, False]
    assert td["option"].squeeze(-1).tolist() == [1, 0, 1]
