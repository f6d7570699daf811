"""How big each term of the shared reward is where the pair runs: R_att, R_rep and R_goal per step, overall and
on the steps with a contact on the body.

    python experiments/diagnostics/reward_terms.py run_dir=results/paper/seed0 tests=32 seed=123 budget.eval_max_steps=400 env.num_threads=1 out=DIR

The obstacle-aware controller of ``run_dir`` (acting on its means, as in evaluation) drives ``tests`` snakes for
``budget.eval_max_steps`` steps of the training scenario (tasks follow one another, as in training). The
repulsive field is the only part of the reward that says which way to move at a post; if it is orders of
magnitude below the attractive field, R2's reward carries no contact signal beyond progress. Writes
``reward_terms.json`` and ``reward_terms.md`` to ``out``.
"""

from __future__ import annotations


import numpy as np
import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type


from snakerl import make_env
from snakerl.cli import entry, run_and_out, scenario_envs, write_report
from snakerl.evaluation.runner import controller_policy

TERMS = ("r_att", "r_rep", "r_goal", "reward")


def summarise_terms(steps: dict[str, np.ndarray], contact: np.ndarray) -> dict:
    """Mean and mean magnitude of each term over all steps and over the contact steps."""
    def block(mask):
        return {k: {"mean": float(steps[k][mask].mean()), "mean_abs": float(np.abs(steps[k][mask]).mean())}
                for k in TERMS} if mask.any() else None
    return {"steps": int(contact.size), "contact_share": float(contact.mean()),
            "all": block(np.ones_like(contact)), "contact": block(contact)}


@entry
def main(cfg, raw):
    run, out = run_and_out(cfg, "reward-terms table", "fictitious_play")
    env_cfg = scenario_envs(cfg)["train"]
    policy = controller_policy("obstacle_aware_ppoc_cpg", cfg, env_cfg, run)
    env = make_env(env_cfg, num_envs=cfg.tests or 32, seed=cfg.seed, policy=policy)
    steps = {k: [] for k in TERMS}
    contact = []
    td = env.reset()
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        for _ in range(cfg.budget.eval_max_steps):
            td = env.step(policy(td))
            nxt = td.get("next")
            for k in TERMS:
                steps[k].append(nxt.get(k).numpy().ravel())
            contact.append((nxt.get("contact_force").abs().sum(-1) > 0).numpy().ravel())
            td = env.step_mdp(td)
    result = summarise_terms({k: np.concatenate(v) for k, v in steps.items()}, np.concatenate(contact))
    result |= {"run_dir": str(run), "k_rep": env_cfg.reward.k_rep, "k_att": env_cfg.reward.k_att,
               "snakes": cfg.tests or 32, "seed": cfg.seed}
    lines = [f"Reward terms per step, {run} (k_rep {env_cfg.reward.k_rep:g}), {result['snakes']} snakes x "
             f"{cfg.budget.eval_max_steps} steps of the training field, seed {cfg.seed}; contact on "
             f"{result['contact_share']:.0%} of the steps (experiments/reward_terms.py)", "",
             "| steps | " + " | ".join(f"{k} mean / mean abs" for k in TERMS) + " |", "|---" * (len(TERMS) + 1) + "|"]
    for name in ("all", "contact"):
        if result[name]:
            lines.append(f"| {name} | " + " | ".join(f"{result[name][k]['mean']:.4g} / {result[name][k]['mean_abs']:.4g}"
                                                      for k in TERMS) + " |")
    write_report(out, "reward_terms", result, lines)


if __name__ == "__main__":
    main()
