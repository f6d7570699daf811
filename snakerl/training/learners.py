"""One player's learner: GAE over the whole batch, then minibatch epochs of its loss, one optimiser.

torchrl provides GAE, ClipPPOLoss, the replay buffer and its sampler; PPOC's loss is ours
(snakerl.losses.ppoc). R2's policy term sees only the steps where the event triggered it (a boolean index on
``event`` inside each minibatch); its critic, like every other critic here, learns from every step.
"""

from __future__ import annotations

import logging

import torch
from tensordict import TensorDictBase
from torch import nn
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.data.replay_buffers import SamplerWithoutReplacement
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

from snakerl.config import ConfigError, PPOConfig
from snakerl.losses.ppoc import PPOCLoss
from snakerl.controllers import CONTROLLERS, C1ArrivalValue, Controller, Player

logging.getLogger("torchrl").setLevel(logging.WARNING)  # quiet the storage-initialised notices


class Learner:
    """Trains ``params`` with ``loss``; ``actor_mask`` names a boolean key restricting the policy terms."""

    def __init__(self, name: str, loss: nn.Module, value_module: nn.Module, value_key: str, params: list,
                 cfg: PPOConfig, actor_mask: str | None = None, critic_loss=None):
        self.name = name
        self.loss = loss
        self.cfg = cfg
        self.actor_mask = actor_mask
        self.critic_loss = critic_loss
        self.gae = GAE(gamma=cfg.gamma, lmbda=cfg.lmbda, value_network=value_module, average_gae=False)
        self.gae.set_keys(value=value_key)
        self.params = params
        self.optimizer = torch.optim.Adam(params, lr=cfg.lr)
        self.columns = [f"{name}/{term}" for term in self._terms()]  # what update reports: curves.csv's columns

    def _terms(self) -> list[str]:
        """The names of the terms :meth:`update` averages. torchrl's ``out_keys`` leaves out the explained
        variance that ClipPPOLoss also reports."""
        if self.actor_mask is not None:
            return ["loss_objective", "loss_entropy", "loss_critic", "triggered_fraction"]
        terms = list(self.loss.out_keys)
        return terms + ["explained_variance"] if isinstance(self.loss, ClipPPOLoss) else terms

    def update(self, batch: TensorDictBase) -> dict[str, float]:
        """One PPO update from ``batch``."""
        with torch.no_grad():
            self.gae(batch)
        flat = batch.reshape(-1)
        adv = flat.get("advantage")
        scope = flat.get(self.actor_mask).squeeze(-1) if self.actor_mask else torch.ones(adv.shape[0], dtype=bool)
        if scope.sum() > 1:
            ref = adv[scope]
            flat.set("advantage", (adv - ref.mean()) / ref.std().clamp(min=1e-6))
        buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(flat.shape[0]),
                                        sampler=SamplerWithoutReplacement(), batch_size=self.cfg.minibatch_size)
        buffer.extend(flat)
        sums: dict[str, float] = {}
        steps = 0
        for _ in range(self.cfg.epochs):
            for _ in range(max(1, flat.shape[0] // self.cfg.minibatch_size)):
                terms = self._losses(buffer.sample())
                total = sum(v for k, v in terms.items() if k.startswith("loss_"))
                self.optimizer.zero_grad(set_to_none=True)
                total.backward()
                torch.nn.utils.clip_grad_norm_(self.params, self.cfg.max_grad_norm)
                self.optimizer.step()
                for k, v in terms.items():
                    sums[k] = sums.get(k, 0.0) + float(v.detach())
                steps += 1
        return {f"{self.name}/{k}": v / steps for k, v in sums.items()}

    def _losses(self, mb: TensorDictBase) -> dict[str, torch.Tensor]:
        if self.actor_mask is None:
            return dict(self.loss(mb).items())
        mask = mb.get(self.actor_mask).squeeze(-1)
        terms = {}
        if mask.any():
            out = self.loss(mb[mask])
            terms = {k: out.get(k).mean() for k in ("loss_objective", "loss_entropy")}
        terms["loss_critic"] = self.critic_loss(mb)[0].mean()
        terms["triggered_fraction"] = mask.float().mean()
        return terms

    def state_dict(self) -> dict:
        return {"optimizer": self.optimizer.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.optimizer.load_state_dict(state["optimizer"])


def make_learner(controller: Controller, player: Player | str, cfg: PPOConfig) -> Learner:
    """The learner of ``player`` (or of the player of that name in the controller's spec): PPOC for C1,
    torchrl's clipped PPO otherwise, its policy terms restricted to ``player.mask`` where it names one (R2: the
    triggered steps)."""
    if isinstance(player, str):
        player = CONTROLLERS[controller.name].player(player)
    actor = controller[player.actor]
    if player.loss == "ppoc":
        return Learner(player.name, PPOCLoss(actor, cfg), C1ArrivalValue(actor), player.value_key,
                       list(actor.parameters()), cfg)
    if player.loss != "ppo":
        raise ConfigError(f"player {player.name}: loss={player.loss!r} is invalid: allowed ppo|ppoc")
    critic = controller[player.critic]
    loss = ClipPPOLoss(actor, critic, clip_epsilon=cfg.clip_epsilon, entropy_coeff=cfg.entropy_coef,
                       critic_coeff=cfg.critic_coef, normalize_advantage=False)
    loss.set_keys(action=player.action_key, sample_log_prob=player.log_prob_key, value=player.value_key)
    return Learner(player.name, loss, critic, player.value_key, list(loss.parameters()), cfg, actor_mask=player.mask,
                   critic_loss=loss.loss_critic if player.mask else None)
