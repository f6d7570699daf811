"""Controllers: C1 (option-critic), the tonic mixer, the composed contact-aware policy, the vanilla actor."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type

from snakerl.config import ConfigError, ControllerConfig
from snakerl.controllers import TonicMixer, build_controller
from snakerl.controllers.c1 import C1_MEMORY_KEYS, OptionCriticC1
from snakerl.controllers.r2 import head_contact_index, zeta_entries, zeta_size
from snakerl.controllers.vanilla import make_vanilla

torch.set_num_threads(1)

N = 4
KF = [0.25, 0.5, 1.0]
B = 7


def make_c1(seed: int = 0) -> OptionCriticC1:
    torch.manual_seed(seed)
    return OptionCriticC1(N, KF, hidden=8, layers=2, init_log_std=-1.0)


def observation(prev_option, seed: int = 1) -> torch.Tensor:
    """A batch of flat zeta with the previous option (zeta index 4 + 2n, ``c1_prev_option``) set to
    ``prev_option``; :func:`entries` names its parts."""
    g = torch.Generator().manual_seed(seed)
    prev = torch.as_tensor(prev_option, dtype=torch.float32)
    obs = torch.randn(prev.shape[0], zeta_size(N), generator=g)
    obs[:, 4 + 2 * N] = prev
    return obs


def set_heads(c1: OptionCriticC1, term_logit: float | None = None, option_logits: list[float] | None = None):
    """Make the termination logits and/or the option logits constants (zero weights, fixed bias)."""
    last = c1.actor.net[-1]
    kn = c1.k * c1.n
    with torch.no_grad():
        if term_logit is not None:
            last.weight[kn: kn + c1.k] = 0.0
            last.bias[kn: kn + c1.k] = term_logit
        if option_logits is not None:
            last.weight[kn + c1.k:] = 0.0
            last.bias[kn + c1.k:] = torch.tensor(option_logits)


def entries(obs, **extra) -> TensorDict:
    """The named observations (and C1's memory) of a flat zeta batch, as the env and the primer give them."""
    return TensorDict({**zeta_entries(obs, N), **extra}, batch_size=[obs.shape[0]])


def run_c1(c1, obs):
    return c1(entries(obs))


# ---------------------------------------------------------------------------------------------------- C1
def test_c1_writes_documented_keys_and_shapes():
    c1 = make_c1()
    obs = observation([-1, 0, 1, 2, 0, -1, 1])
    td = run_c1(c1, obs)
    shapes = {"c1_action": (B, N), "c1_log_prob": (B, 1), "option": (B, 1), "option_switched": (B, 1),
              "option_log_prob": (B, 1), "beta": (B, 1), "kf": (B, 1), ("next", "c1_prev_action"): (B, N),
              ("next", "c1_prev_option"): (B, 1), ("next", "c1_prev_beta"): (B, 1)}
    assert set(c1.out_keys) == set(shapes)
    for key, shape in shapes.items():
        assert key in td.keys(True), key
        assert td.get(key).shape == shape, (key, td.get(key).shape)
    assert td["option"].dtype == torch.int64
    assert td["option_switched"].dtype == torch.bool
    assert ((td["option"] >= 0) & (td["option"] < len(KF))).all()
    assert ((td["beta"] >= 0) & (td["beta"] <= 1)).all()
    for key in ("c1_action", "c1_log_prob", "option_log_prob", "beta", "kf", *(("next", k) for k in C1_MEMORY_KEYS)):
        assert torch.isfinite(td[key]).all(), key
    # the memory C1 reads on the next step: (a1, option as float32, beta)
    assert td["next", "c1_prev_option"].dtype == torch.float32
    assert torch.equal(td["next", "c1_prev_action"], td["c1_action"])
    assert torch.equal(td["next", "c1_prev_option"], td["option"].float())
    assert torch.equal(td["next", "c1_prev_beta"], td["beta"])
    # the option log-prob is log pi_Omega(option | s)
    _, _, option_logits, _ = c1.heads(entries(obs))
    expected = option_logits.log_softmax(-1).gather(-1, td["option"])
    torch.testing.assert_close(td["option_log_prob"], expected)


def test_option_persists_when_beta_says_stay():
    c1 = make_c1()
    set_heads(c1, term_logit=-60.0, option_logits=[30.0, -30.0, 0.0])  # beta ~ 1e-26; pi_Omega would pick 0
    prev = torch.tensor([1, 2, 1, 2, 0, 1, 2])
    obs = observation(prev)
    for _ in range(5):
        td = run_c1(c1, obs)
        assert torch.equal(td["option"].squeeze(-1), prev)  # read back from c1_prev_option
        assert not td["option_switched"].any()
        assert (td["beta"] < 1e-20).all()
        assert torch.equal(td["kf"].squeeze(-1), torch.tensor(KF)[prev])


def test_fresh_option_when_previous_is_none():
    c1 = make_c1()
    set_heads(c1, term_logit=-60.0, option_logits=[-30.0, -30.0, 30.0])  # beta says stay, pi_Omega says 2
    prev = torch.tensor([-1, 0, -1, 1, -1, 0, -1])
    td = run_c1(c1, observation(prev))
    fresh = prev < 0
    option = td["option"].squeeze(-1)
    switched = td["option_switched"].squeeze(-1)
    assert torch.equal(switched, fresh)
    assert (option[fresh] == 2).all()
    assert torch.equal(option[~fresh], prev[~fresh])
    assert torch.equal(td["beta"].squeeze(-1)[fresh], torch.ones(int(fresh.sum())))  # no previous option: beta = 1


def test_option_terminates_when_beta_says_go():
    c1 = make_c1()
    set_heads(c1, term_logit=60.0, option_logits=[-30.0, 30.0, -30.0])  # beta ~ 1, pi_Omega picks 1
    prev = torch.tensor([0, 2, 0, 2, 0, 2, 0])
    td = run_c1(c1, observation(prev))
    assert td["option_switched"].all()
    assert (td["option"] == 1).all()


def test_min_termination_floors_switching_only_while_sampling():
    """With beta ~ 0 the previous option ends at the floor's rate when sampling, never when acting
    deterministically; beta itself (what the loss and the echo see) stays beta."""
    c1 = make_c1()
    c1.min_termination = 0.2
    set_heads(c1, term_logit=-60.0, option_logits=[30.0, -30.0, 0.0])  # beta ~ 1e-26; pi_Omega picks 0
    prev = torch.full((4000,), 2)
    obs = torch.zeros(4000, zeta_size(N))
    obs[:, 4 + 2 * N] = 2.0
    torch.manual_seed(0)
    td = run_c1(c1, obs)
    rate = float(td["option_switched"].float().mean())
    assert 0.18 < rate < 0.22, rate
    switched = td["option_switched"].squeeze(-1)
    assert (td["option"].squeeze(-1)[switched] == 0).all() and torch.equal(td["option"].squeeze(-1)[~switched],
                                                                             prev[~switched])
    assert (td["beta"] < 1e-20).all()
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        assert not run_c1(c1, obs)["option_switched"].any()


def test_deterministic_action_is_the_mean_and_repeatable():
    c1 = make_c1()
    obs = observation([-1, 0, 1, 2, 0, -1, 1])
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        td1 = run_c1(c1, obs.clone())
        td2 = run_c1(c1, obs.clone())
    for key in c1.out_keys:
        assert torch.equal(td1[key], td2[key]), key
    means, term_logits, option_logits, prev = c1.heads(entries(obs))
    option = td1["option"].squeeze(-1)
    expected_mean = means[torch.arange(B), option]
    torch.testing.assert_close(td1["c1_action"], expected_mean, rtol=0, atol=0)
    # deterministic switching: terminate iff beta > 0.5, the fresh option is argmax pi_Omega
    beta = torch.where(prev >= 0, term_logits.gather(-1, prev.clamp(min=0)[:, None]).squeeze(-1).sigmoid(),
                       torch.ones(B))
    switch = beta > 0.5
    expected_option = torch.where(switch, option_logits.argmax(-1), prev)
    assert torch.equal(option, expected_option)


def test_deterministic_switching_with_high_beta():
    c1 = make_c1()
    set_heads(c1, term_logit=3.0, option_logits=[0.1, 0.3, 0.2])  # beta ~ 0.95 > 0.5 -> argmax = 1
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        td = run_c1(c1, observation([0, 2, 0, 2, -1, 0, 2]))
    assert (td["option"] == 1).all() and td["option_switched"].all()


def test_log_probs_match_normal_on_chosen_option():
    c1 = make_c1()
    with torch.no_grad():
        c1.log_std.copy_(torch.linspace(-1.5, 0.5, len(KF) * N).reshape(len(KF), N))  # distinct std per option
    obs = observation([-1, 0, 1, 2, 0, -1, 1])
    torch.manual_seed(3)
    td = run_c1(c1, obs)
    means, _, _, _ = c1.heads(entries(obs))
    option = td["option"].squeeze(-1)
    mean = means[torch.arange(B), option]
    std = c1.log_std.exp()[option]
    expected = torch.distributions.Normal(mean, std).log_prob(td["c1_action"]).sum(-1, keepdim=True)
    torch.testing.assert_close(td["c1_log_prob"], expected)
    # sampled, not the mean
    assert not torch.allclose(td["c1_action"], mean)


def test_kf_is_the_chosen_options_kf():
    c1 = make_c1()
    obs = observation([-1, 0, 1, 2, 0, -1, 1] * 3, seed=5)
    torch.manual_seed(4)
    td = c1(entries(obs))
    option = td["option"].squeeze(-1)
    assert torch.equal(td["kf"].squeeze(-1), torch.tensor(KF)[option])
    assert len(set(option.tolist())) > 1  # the check covers more than one option


# ---------------------------------------------------------------------------------------------------- mixer
def mixer_input(event: list[bool]) -> TensorDict:
    g = torch.Generator().manual_seed(7)
    b = len(event)
    return TensorDict({"c1_action": torch.randn(b, N, generator=g) * 2,
                       "r2_action": torch.randn(b, N, generator=g) * 2,
                       "kf": torch.rand(b, 1, generator=g) + 0.25,
                       "event": torch.tensor(event).unsqueeze(-1)}, batch_size=[b])


def test_mixer_mixes_only_on_event_steps():
    w1, w2 = 0.3, 0.7
    event = [True, False, True, False, False, True]
    td = TonicMixer(w1, w2, use_r2=True)(mixer_input(event))
    u1, u2 = torch.sigmoid(td["c1_action"]), torch.sigmoid(td["r2_action"])
    ev = torch.tensor(event)
    u = td["tonic_mixed"]
    assert torch.equal(u[ev], w1 * u1[ev] + w2 * u2[ev])
    assert torch.equal(u[~ev], u1[~ev])
    assert torch.equal(td["action"], torch.cat((u, td["kf"]), -1))
    assert torch.equal(td["action"][:, N:], td["kf"])  # K_f comes from C1 unchanged
    assert torch.equal(td["tonic_c1"], u1) and torch.equal(td["tonic_r2"], u2)
    assert td["action"].shape == (len(event), N + 1)


def test_mixer_without_r2_is_u1():
    td = mixer_input([True, False, True])
    del td["r2_action"]
    mixer = TonicMixer(0.5, 0.5, use_r2=False)
    assert "r2_action" not in mixer.in_keys
    out = mixer(td)
    u1 = torch.sigmoid(out["c1_action"])
    assert torch.equal(out["tonic_mixed"], u1)  # even where the event is set
    assert torch.equal(out["action"], torch.cat((u1, out["kf"]), -1))


# ---------------------------------------------------------------------------------------------------- composed
def test_contact_aware_policy_keeps_players_apart(env_config):
    env_cfg = env_config("train")
    ctl = build_controller(ControllerConfig(name="contact_aware", hidden=8, layers=2), env_cfg)
    assert set(ctl.networks) == {"c1", "r2_actor", "r2_critic"}
    event = torch.tensor([True, False, True, False, True, False, False])
    td = entries(observation([-1, 0, 1, 2, 0, -1, 1]), event=event[:, None])
    torch.manual_seed(0)
    out = ctl.policy(td)
    for key in ("c1_action", "c1_log_prob", "r2_action", "r2_log_prob", "option", "kf", "action"):
        assert key in out.keys(), key
    assert out["c1_action"].shape == out["r2_action"].shape == (B, N)
    assert not torch.equal(out["c1_action"], out["r2_action"])
    assert not torch.equal(out["c1_log_prob"].reshape(B), out["r2_log_prob"].reshape(B))
    # each log-prob belongs to its own player's action
    means, _, _, _ = ctl["c1"].heads(out)
    option = out["option"].squeeze(-1)
    c1_lp = torch.distributions.Normal(means[torch.arange(B), option], ctl["c1"].log_std.exp()[option]) \
        .log_prob(out["c1_action"]).sum(-1)
    torch.testing.assert_close(out["c1_log_prob"].reshape(B), c1_lp)
    r2_lp = torch.distributions.Normal(out["r2_loc"], out["r2_scale"]).log_prob(out["r2_action"]).sum(-1)
    torch.testing.assert_close(out["r2_log_prob"].reshape(B), r2_lp)
    # the action the env gets is the mix of the two
    u1, u2 = torch.sigmoid(out["c1_action"]), torch.sigmoid(out["r2_action"])
    u = torch.where(event[:, None], 0.5 * u1 + 0.5 * u2, u1)
    torch.testing.assert_close(out["action"], torch.cat((u, out["kf"]), -1), rtol=0, atol=0)
    # in the env's action bounds
    assert ((out["action"][:, :N] >= 0) & (out["action"][:, :N] <= 1)).all()


def test_ppoc_cpg_policy_has_no_r2(env_config):
    ctl = build_controller(ControllerConfig(name="ppoc_cpg", hidden=8, layers=2), env_config("free"))
    assert set(ctl.networks) == {"c1"}
    out = ctl.policy(entries(observation([-1] * B)))
    assert "r2_action" not in out.keys()
    torch.testing.assert_close(out["action"][:, :N], torch.sigmoid(out["c1_action"]), rtol=0, atol=0)


# ---------------------------------------------------------------------------------------------------- vanilla
@pytest.mark.parametrize("scale", [1.0, 1000.0])
def test_vanilla_actor_outputs_bounded_commands_from_state(scale):
    torch.manual_seed(0)
    actor, critic = make_vanilla(N, hidden=8, layers=2)
    assert actor.in_keys == critic.in_keys == ["goal", "curvature"]  # s: no contact, no C1 memory
    state = torch.randn(64, 4 + N) * scale  # large inputs saturate the tanh: still inside [-1, 1]
    td = actor(TensorDict({"goal": state[:, :4], "curvature": state[:, 4:]}, batch_size=[64]))
    assert td["action"].shape == (64, N)
    assert ((td["action"] >= -1) & (td["action"] <= 1)).all()
    assert td["action_log_prob"].reshape(-1).shape == (64,)
    if scale == 1.0:
        assert torch.isfinite(td["action_log_prob"]).all()
    assert critic(td)["state_value"].shape == (64, 1)
    with pytest.raises(RuntimeError):  # it reads s (4 + n entries), not more
        actor(TensorDict({"goal": torch.randn(3, 4), "curvature": torch.randn(3, zeta_size(N) - 4)}, batch_size=[3]))


def test_an_r2_that_starts_from_a_reflex_adds_a_learnable_gain_on_the_head_contact(env_config, tmp_path):
    """controller.r2_reflex_gain=k0: R2's head-link mean is the network's plus k (-tanh f1), k a parameter
    starting at k0 and nothing else moved; a plain R2's file is refused naming the setting."""
    from snakerl.training.checkpoint import CheckpointError, load_into

    torch.manual_seed(0)
    reflex = build_controller(ControllerConfig(hidden=16, layers=3, r2_reflex_gain=-1.5), env_config("train"))
    torch.manual_seed(0)
    plain = build_controller(ControllerConfig(hidden=16, layers=3), env_config("train"))
    actor = reflex["r2_actor"]
    gains = [p for name, p in actor.named_parameters() if name.endswith("gain")]
    assert len(gains) == 1 and gains[0].item() == -1.5
    obs = torch.randn(B, zeta_size(N), generator=torch.Generator().manual_seed(5))
    assert head_contact_index(N) == 14
    obs[:, 14] = torch.linspace(-0.8, 0.8, B)  # zeta_15: tanh(f1), the first entry of `contact`
    assert torch.equal(entries(obs)["contact"][:, 0], obs[:, 14])
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        with_reflex = actor(entries(obs))
        without = plain["r2_actor"](entries(obs))
    shift = with_reflex["r2_loc"] - without["r2_loc"]
    assert torch.allclose(shift[:, 0], 1.5 * obs[:, 14], atol=1e-6)  # -k tanh(f1) with k = -1.5
    assert torch.equal(shift[:, 1:], torch.zeros_like(shift[:, 1:]))
    assert torch.equal(with_reflex["r2_scale"], without["r2_scale"])
    with pytest.raises(CheckpointError, match="controller.r2_reflex_gain"):
        load_into(actor, plain["r2_actor"].state_dict(), tmp_path / "r2.pt")
    with pytest.raises(ConfigError, match="controller.r2_reflex_gain"):
        ControllerConfig(r2_reflex_gain=float("nan"))


# ---------------------------------------------------------------------------------------------------- memory
def test_is_init_gives_c1_the_reset_memory_whatever_it_reads():
    """Where ``is_init`` is set C1 acts as on a reset (a1 = 0, option -1, beta = 0: a fresh option), whatever
    memory the td holds; elsewhere it reads its memory."""
    c1 = make_c1()
    set_heads(c1, term_logit=-60.0)  # beta says stay: only a fresh start switches
    obs = observation([0, 1, 2, 0, 1, 2, 0])
    is_init = torch.tensor([True, False, True, False, False, True, False])[:, None]
    reset = obs.clone()
    reset[is_init.squeeze(-1), 4 + N: 4 + 2 * N + 2] = torch.tensor([0.0] * N + [-1.0, 0.0])
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        flagged = c1(entries(obs, is_init=is_init))
        by_hand = c1(entries(reset, is_init=torch.zeros_like(is_init)))
    for key in c1.out_keys:
        assert torch.equal(flagged[key], by_hand[key]), key
    assert torch.equal(flagged["option_switched"], is_init)


def test_make_tensordict_primer_gives_the_reset_memory(env_config):
    from snakerl import make_env
    from torchrl.envs import TensorDictPrimer, TransformedEnv

    ctl = build_controller(ControllerConfig(name="contact_aware", hidden=8, layers=2), env_config("train"))
    primer = ctl["c1"].make_tensordict_primer()
    assert isinstance(primer, TensorDictPrimer) and set(primer.primers.keys()) == set(C1_MEMORY_KEYS)
    env = make_env(env_config("train"), num_envs=3, seed=0, policy=ctl.policy)
    assert isinstance(env, TransformedEnv)
    td = env.reset()
    assert torch.equal(td["c1_prev_action"], torch.zeros(3, N))
    assert torch.equal(td["c1_prev_option"], torch.full((3, 1), -1.0))
    assert torch.equal(td["c1_prev_beta"], torch.zeros(3, 1))
    assert td["is_init"].all()
    # vanilla PPO keeps no memory: its env is the plain SnakeEnv
    vanilla = build_controller(ControllerConfig(name="vanilla_ppo", hidden=8, layers=2), env_config("free"))
    assert type(make_env(env_config("free"), num_envs=2, policy=vanilla.policy)).__name__ == "SnakeEnv"


def test_an_extra_sensor_changes_no_input_or_action_of_c1_or_r2(env_config):
    """A new observation entry (here ``extra_sensor``, in a SnakeEnv subclass) is one more key: C1's and R2's
    inputs are the same named entries and their actions are bit for bit those on the env without it."""
    import numpy as np
    from snakerl import make_env
    from snakerl.env.snake_env import SnakeEnv
    from torchrl.data import Unbounded
    from torchrl.envs import TransformedEnv
    from torchrl.modules.utils import get_primers_from_module

    class WithSensor(SnakeEnv):
        def _make_specs(self):
            super()._make_specs()
            self.observation_spec["extra_sensor"] = Unbounded(shape=(*self.batch_size, 3), dtype=torch.float32)

        def _observe(self, *args):
            out = super()._observe(*args)
            out["extra_sensor"] = np.cos(self.position[:, :1] * np.arange(1, 4))
            return out

    torch.manual_seed(0)
    ctl = build_controller(ControllerConfig(name="contact_aware", hidden=8, layers=2), env_config("train"))
    assert "extra_sensor" not in ctl.policy.in_keys
    plain = make_env(env_config("train"), num_envs=3, seed=0, policy=ctl.policy)
    extra = TransformedEnv(WithSensor(env_config("train"), num_envs=3, seed=0),
                           get_primers_from_module(ctl.policy))
    inputs = [k for k in ctl.policy.in_keys if k not in ("event",)]
    td_a, td_b = plain.reset(), extra.reset()
    assert "extra_sensor" in td_b.keys() and "extra_sensor" not in td_a.keys()
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        for _ in range(12):
            td_a = ctl.policy(td_a)
            td_b = ctl.policy(td_b)
            for key in inputs + ["c1_action", "r2_action", "r2_loc", "option", "action"]:
                assert torch.equal(td_a[key], td_b[key]), key
            td_a, td_b = plain.step_mdp(plain.step(td_a)), extra.step_mdp(extra.step(td_b))


def test_committed_networks_act_as_before():
    """The networks in results/paper/seed0 ({fictitious_play, pretrain}/c1.pt, r2.pt and vanilla/vanilla.pt)
    load unchanged and, on the seeded rollout of tests/fixtures/make_reference_actions.py, read the same zeta
    and take bit for bit the actions (deterministic and sampled) recorded in tests/fixtures/reference_actions.pt
    from the code before the observations had names (commit 58b59aa, flat ``observation``). The rollout runs in
    a subprocess on PyTorch's and NumPy's AVX2 kernels, the ones the fixture was made with (see that script)."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    script = (
        "import sys, torch\n"
        "sys.path.insert(0, 'tests/fixtures')\n"
        "import make_reference_actions as m\n"
        "torch.set_num_threads(1)\n"
        "ref = torch.load(m.FIXTURE)\n"
        "for name, old in ref.items():\n"
        "    stage, mode = name.split('/')\n"
        "    new = m.rollout(stage, mode == 'det')\n"
        "    if 'c1_action' not in old:  # vanilla's env keeps no C1 memory: compare the env's entries of zeta\n"
        "        n = 4\n"
        "        assert (old['zeta'][..., 4 + n:4 + 2 * n + 2] == torch.tensor([0.0] * n + [-1.0, 0.0])).all()\n"
        "        old = dict(old, zeta=torch.cat((old['zeta'][..., :4 + n], old['zeta'][..., 4 + 2 * n + 2:]), -1))\n"
        "    assert set(new) == set(old), (name, set(new) ^ set(old))\n"
        "    for key in old:\n"
        "        assert new[key].dtype == old[key].dtype and torch.equal(new[key], old[key]), (name, key)\n"
        "    print(name, 'identical')\n")
    env = dict(os.environ, PYTHONPATH=str(root), ATEN_CPU_CAPABILITY="avx2",
               NPY_DISABLE_CPU_FEATURES="AVX512F AVX512CD AVX512_SKX AVX512_CLX AVX512_CNL AVX512_ICL AVX512_SPR")
    done = subprocess.run([sys.executable, "-c", script], cwd=root, env=env, capture_output=True, text=True,
                          timeout=900)
    assert done.returncode == 0, done.stdout + done.stderr
    assert done.stdout.count("identical") == 6, done.stdout
