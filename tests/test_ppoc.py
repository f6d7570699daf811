"""PPOCLoss on small hand-computed cases, and the direction each term pushes the parameters."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict

from snakerl.config import PPOConfig
from snakerl.losses.ppoc import PPOCLoss
from snakerl.controllers.c1 import OptionCriticC1, c1_input_size
from snakerl.controllers.r2 import R2_IN_KEYS, zeta_entries, zeta_size

torch.set_num_threads(1)
pytestmark = pytest.mark.filterwarnings("ignore:Converting a tensor with requires_grad")

N = 4
KF = [0.5, 1.0]
EPS = 0.2
CFG = PPOConfig(clip_epsilon=EPS, entropy_coef=0.1, option_entropy_coef=0.2, critic_coef=0.5,
                deliberation_cost=0.05)

# six steps; each row's (ratio, advantage) puts it in a known regime of the clipped surrogate
RATIO = [1.5, 1.5, 0.5, 0.5, 1.1, 0.9]
ADV = [1.0, -1.0, -1.0, 1.0, 2.0, -2.0]
# -min(r A, clip(r) A) by hand: clipped (1.2), unclipped (1.5), clipped (0.8), unclipped (0.5), inside, inside
SURROGATE = [-1.2, 1.5, 0.8, -0.5, -2.2, 1.8]
PREV = [-1, 0, 1, 0, 1, -1]
OPTION = [1, 0, 0, 0, 1, 0]
SWITCHED = [True, False, True, False, True, True]
OPTION_RATIO = [1.5, 2.0, 0.5, 3.0, 1.1, 0.7]  # rows 1 and 3 are not switched: their ratios must not count
# value_target - Q(s, o_taken): two inside smooth_l1's quadratic zone, four in the linear one
TARGET_OFFSET = [0.3, -2.5, 0.1, 4.0, -0.7, 1.5]
SMOOTH_L1 = [0.045, 2.0, 0.005, 3.5, 0.245, 1.0]


def tiny_c1(seed: int = 0) -> OptionCriticC1:
    torch.manual_seed(seed)
    c1 = OptionCriticC1(N, KF, hidden=4, layers=2, init_log_std=-1.0)
    with torch.no_grad():
        c1.log_std.copy_(torch.tensor([[-1.0, -0.5, -0.8, -1.2], [-0.3, -0.6, -1.1, -0.9]]))
    return c1


def observations(prev: list[int], seed: int = 1) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    obs = torch.randn(len(prev), zeta_size(N), generator=g)
    obs[:, 4 + 2 * N] = torch.tensor(prev, dtype=torch.float32)
    return obs


def zeta(td: TensorDict) -> torch.Tensor:
    """The flat zeta of a batch's named entries (C1 reads its first c1_input_size entries)."""
    return torch.cat([td[key] for key in R2_IN_KEYS], -1)


def by_hand(c1: OptionCriticC1, obs: torch.Tensor, option: torch.Tensor):
    """Everything the loss needs, recomputed from the module's heads with plain torch ops, no gathers."""
    with torch.no_grad():
        out = c1.actor(obs[:, : c1_input_size(N)])
        k, n = c1.k, c1.n
        means = out[:, : k * n].reshape(-1, k, n)
        term_logits = out[:, k * n: k * n + k]
        option_logits = out[:, k * n + k:]
        q = c1.critic(obs[:, : c1_input_size(N)])
    rows = range(obs.shape[0])
    mean = torch.stack([means[i, option[i]] for i in rows])
    std = torch.stack([c1.log_std[option[i]].exp().detach() for i in rows])
    return mean, std, term_logits, option_logits, q


def crafted_batch(c1: OptionCriticC1):
    obs = observations(PREV)
    option = torch.tensor(OPTION)
    mean, std, _, option_logits, q = by_hand(c1, obs, option)
    g = torch.Generator().manual_seed(2)
    action = mean + std * torch.randn(mean.shape, generator=g)
    log_prob = torch.distributions.Normal(mean, std).log_prob(action).sum(-1)
    log_pi = option_logits.log_softmax(-1)[torch.arange(len(OPTION)), option]
    td = TensorDict({
        **zeta_entries(obs, N),
        "c1_action": action,
        "c1_log_prob": (log_prob - torch.tensor(RATIO).log()).unsqueeze(-1),
        "option": option.unsqueeze(-1),
        "option_switched": torch.tensor(SWITCHED).unsqueeze(-1),
        "option_log_prob": (log_pi - torch.tensor(OPTION_RATIO).log()).unsqueeze(-1),
        "advantage": torch.tensor(ADV).unsqueeze(-1),
        "value_target": (q[torch.arange(len(OPTION)), option] + torch.tensor(TARGET_OFFSET)).unsqueeze(-1),
    }, batch_size=[len(OPTION)])
    return td


@pytest.fixture()
def case():
    c1 = tiny_c1()
    return c1, crafted_batch(c1), PPOCLoss(c1, CFG)(crafted_batch(c1))


def surrogate(ratio: float, adv: float) -> float:
    return -min(ratio * adv, min(max(ratio, 1 - EPS), 1 + EPS) * adv)


def test_hand_table_is_consistent():
    assert [round(surrogate(r, a), 6) for r, a in zip(RATIO, ADV)] == SURROGATE
    assert [round(0.5 * d * d if abs(d) < 1 else abs(d) - 0.5, 6) for d in TARGET_OFFSET] == SMOOTH_L1


def test_loss_keys(case):
    _, _, out = case
    for key in ("loss_objective", "loss_option", "loss_termination", "loss_entropy", "loss_critic", "entropy",
                "option_entropy"):
        assert key in out.keys(), key
        assert out[key].shape == ()
        assert torch.isfinite(out[key])


def test_clipped_surrogate_both_regimes_both_signs(case):
    _, _, out = case
    expected = sum(SURROGATE) / len(SURROGATE)
    assert float(out["loss_objective"]) == pytest.approx(expected, abs=1e-5)


@pytest.mark.parametrize("row", range(6))
def test_clipped_surrogate_row_by_row(row):
    c1 = tiny_c1()
    td = crafted_batch(c1)[row: row + 1]
    out = PPOCLoss(c1, CFG)(td)
    assert float(out["loss_objective"]) == pytest.approx(SURROGATE[row], abs=1e-5)


def test_option_term_only_on_switched_steps(case):
    c1, td, out = case
    expected = [surrogate(r, a) for r, a, s in zip(OPTION_RATIO, ADV, SWITCHED) if s]
    assert float(out["loss_option"]) == pytest.approx(sum(expected) / len(expected), abs=1e-5)
    # garbage on the unswitched steps changes nothing
    td2 = td.clone()
    keep = ~td2["option_switched"].squeeze(-1)
    td2["option_log_prob"][keep] = -50.0
    assert float(PPOCLoss(c1, CFG)(td2)["loss_option"]) == pytest.approx(float(out["loss_option"]), abs=1e-6)
    # no switched step at all: the term is 0
    td2["option_switched"][:] = False
    assert float(PPOCLoss(c1, CFG)(td2)["loss_option"]) == 0.0


def test_termination_term_on_steps_with_a_previous_option(case):
    c1, td, out = case
    _, _, term_logits, option_logits, q = by_hand(c1, zeta(td), td["option"].squeeze(-1))
    pi = option_logits.softmax(-1)
    terms = []
    for i, prev in enumerate(PREV):
        if prev < 0:
            continue
        v = float((pi[i] * q[i]).sum())
        beta = 1 / (1 + math.exp(-float(term_logits[i, prev])))
        terms.append(beta * (float(q[i, prev]) - v + CFG.deliberation_cost))
    assert len(terms) == 4
    assert float(out["loss_termination"]) == pytest.approx(sum(terms) / len(terms), abs=1e-6)


def test_termination_term_ignores_the_taken_option(case):
    """beta is evaluated on o_prev, whatever option was taken afterwards."""
    c1, td, out = case
    td2 = td.clone()
    td2["option"] = 1 - td2["option"]
    assert float(PPOCLoss(c1, CFG)(td2)["loss_termination"]) == pytest.approx(float(out["loss_termination"]),
                                                                              abs=1e-7)


def test_entropy_terms(case):
    c1, td, out = case
    _, std, _, option_logits, _ = by_hand(c1, zeta(td), td["option"].squeeze(-1))
    gauss = (0.5 + 0.5 * math.log(2 * math.pi) + std.log()).sum(-1).mean()
    p = option_logits.softmax(-1)
    categorical = -(p * p.log()).sum(-1).mean()
    assert float(out["entropy"]) == pytest.approx(float(gauss), abs=1e-5)
    assert float(out["option_entropy"]) == pytest.approx(float(categorical), abs=1e-6)
    expected = -(CFG.entropy_coef * gauss + CFG.option_entropy_coef * categorical)
    assert float(out["loss_entropy"]) == pytest.approx(float(expected), abs=1e-6)


def test_critic_on_the_taken_option(case):
    _, _, out = case
    expected = CFG.critic_coef * sum(SMOOTH_L1) / len(SMOOTH_L1)
    assert float(out["loss_critic"]) == pytest.approx(expected, abs=1e-5)


# ---------------------------------------------------------------------------------------------------- gradient signs
def one_step(c1: OptionCriticC1, td: TensorDict, key: str, lr: float = 1e-2, cfg: PPOConfig = CFG) -> None:
    opt = torch.optim.SGD(c1.parameters(), lr=lr)
    opt.zero_grad()
    PPOCLoss(c1, cfg)(td)[key].backward()
    opt.step()


def single_step_batch(c1: OptionCriticC1, prev: int, option: int, adv: float) -> TensorDict:
    """One step at ratio 1 (old log-probs = current ones)."""
    obs = observations([prev], seed=11)
    mean, std, _, option_logits, q = by_hand(c1, obs, torch.tensor([option]))
    action = mean + 0.7 * std
    return TensorDict({
        **zeta_entries(obs, N), "c1_action": action,
        "c1_log_prob": torch.distributions.Normal(mean, std).log_prob(action).sum(-1, keepdim=True),
        "option": torch.tensor([[option]]), "option_switched": torch.tensor([[True]]),
        "option_log_prob": option_logits.log_softmax(-1)[:, option: option + 1],
        "advantage": torch.tensor([[adv]]), "value_target": q[:, option: option + 1],
    }, batch_size=[1])


def action_log_prob(c1, td) -> float:
    mean, std, *_ = by_hand(c1, zeta(td), td["option"].squeeze(-1))
    return float(torch.distributions.Normal(mean, std).log_prob(td["c1_action"]).sum())


@pytest.mark.parametrize("adv", [1.0, -1.0])
def test_objective_step_moves_the_taken_actions_log_prob_with_the_advantage(adv):
    c1 = tiny_c1()
    td = single_step_batch(c1, prev=0, option=1, adv=adv)
    before = action_log_prob(c1, td)
    one_step(c1, td, "loss_objective")
    after = action_log_prob(c1, td)
    assert (after - before) * adv > 0, (before, after)


@pytest.mark.parametrize("adv", [1.0, -1.0])
def test_option_step_moves_pi_omega_with_the_advantage(adv):
    c1 = tiny_c1()
    td = single_step_batch(c1, prev=-1, option=1, adv=adv)

    def log_pi() -> float:
        return float(by_hand(c1, zeta(td), td["option"].squeeze(-1))[3].log_softmax(-1)[0, 1])

    before = log_pi()
    one_step(c1, td, "loss_option")
    assert (log_pi() - before) * adv > 0


@pytest.mark.parametrize("cost, lowers", [(5.0, True), (-5.0, False)])
def test_termination_step_lowers_beta_when_the_old_option_is_worth_keeping(cost, lowers):
    """A_Omega(s, o_prev) + cost > 0 -> a step on loss_termination lowers beta(s, o_prev); < 0 raises it."""
    cfg = PPOConfig(clip_epsilon=EPS, deliberation_cost=cost)
    c1 = tiny_c1()
    prev = 1
    td = single_step_batch(c1, prev=prev, option=0, adv=0.0)
    _, _, term_logits, option_logits, q = by_hand(c1, zeta(td), td["option"].squeeze(-1))
    a_omega = float(q[0, prev] - (option_logits.softmax(-1) * q).sum())
    assert (a_omega + cost > 0) == lowers  # |A_Omega| of an untrained tiny critic is far below 5

    def beta() -> float:
        return float(by_hand(c1, zeta(td), td["option"].squeeze(-1))[2][0, prev].sigmoid())

    before = beta()
    one_step(c1, td, "loss_termination", lr=0.1, cfg=cfg)
    assert beta() != before
    assert (beta() < before) == lowers, (before, beta())


def test_critic_step_moves_q_of_taken_option_toward_target():
    c1 = tiny_c1()
    td = single_step_batch(c1, prev=0, option=1, adv=0.0)
    td["value_target"] = td["value_target"] + 0.5
    q_before = float(c1.q_values(td)[0, 1])
    one_step(c1, td, "loss_critic")
    q_after = float(c1.q_values(td)[0, 1])
    assert q_before < q_after < q_before + 0.5
