"""Episode statistics from torchrl's RewardSum and StepCounter, and the training scalars through torchrl's loggers:
each ended episode's return is measured, the transforms change neither the data nor the networks, a resumed stage
logs every batch once, the logger is chosen by the ``logger`` config group, and the committed curves still draw."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest
import torch

from snakerl import compose, make_env
from snakerl.config import BudgetConfig, ConfigError, ControllerConfig, LoggerConfig, PPOConfig
from snakerl.controllers import build_controller
from snakerl.evaluation.plots import plot_fictitious_play, read_history
from snakerl.training import collectors
from snakerl.training.checkpoint import load
from snakerl.training.collectors import EPISODE_LENGTH, EPISODE_RETURN, make_collector
from snakerl.training.curves import CURVES_CSV, LOG_DIR
from snakerl.training.learners import make_learner
from snakerl.training.loop import CHECKPOINT, Trainer, batch_metrics
from snakerl.training.rundir import differences

ROOT = Path(__file__).resolve().parent.parent
NUM_ENVS, STEPS = 2, 16  # a batch: 2 snakes x 16 steps
FRAMES = NUM_ENVS * STEPS
PPO = PPOConfig(minibatch_size=16, epochs=1)


def c1(env_cfg):
    torch.manual_seed(7)
    return build_controller(ControllerConfig(name="ppoc_cpg", hidden=16, layers=2), env_cfg)


def trainer(run_dir: Path, env_cfg, logger: LoggerConfig | None = None, checkpoint_every: int = 1):
    ctl = c1(env_cfg)
    budget = BudgetConfig(num_envs=NUM_ENVS, frames_per_batch=FRAMES, checkpoint_every=checkpoint_every)
    return Trainer(run_dir, make_env(env_cfg, NUM_ENVS, seed=0, policy=ctl.policy), ctl,
                   {"C1": make_learner(ctl, "C1", PPO)}, budget, seed=3, logger=logger), ctl


def files(directory: Path) -> dict[str, bytes]:
    return {str(p.relative_to(directory)): p.read_bytes() for p in sorted(directory.rglob("*")) if p.is_file()}


# ------------------------------------------------------------------------------------------- episode statistics
def test_each_ended_episode_has_its_own_return_and_length(env_config):
    env_cfg = env_config("free", "env.episode_steps=8")  # two whole episodes per snake in a batch
    policy = c1(env_cfg).policy
    collector = make_collector(None, make_env(env_cfg, NUM_ENVS, seed=0, policy=policy), policy, FRAMES, FRAMES, 0)
    batch = next(iter(collector))
    collector.shutdown()
    nxt = batch["next"]
    ended = nxt["done"].squeeze(-1)
    assert ended.sum(1).tolist() == [2, 2]
    sums = nxt["reward"].squeeze(-1).reshape(NUM_ENVS, 2, 8).sum(-1)  # per snake, per episode
    assert torch.allclose(nxt[EPISODE_RETURN].squeeze(-1)[ended].reshape(NUM_ENVS, 2), sums, rtol=1e-5, atol=1e-6)
    assert nxt[EPISODE_LENGTH].squeeze(-1)[ended].tolist() == [8] * 4
    row = batch_metrics(batch, env_cfg.episode_steps, env_cfg.control_dt)
    assert row[EPISODE_RETURN] == pytest.approx(float(sums.mean()), rel=1e-5)
    assert row[EPISODE_LENGTH] == 8.0
    unended = batch_metrics(batch[:, :7], env_cfg.episode_steps, env_cfg.control_dt)  # no episode ends in it
    assert EPISODE_RETURN not in unended and EPISODE_LENGTH not in unended
    assert unended["episode_reward"] == unended["episode_reward"]  # the estimate is always there


def test_episode_statistics_change_neither_the_data_nor_the_networks(tmp_path, env_config, monkeypatch):
    """Two segments of two batches with 12-step episodes (ending inside batches and across them), trained with
    and without the transforms: bit-identical networks, and the same history but for the new keys."""
    env_cfg = env_config("free", "env.episode_steps=12")
    with_stats, ctl_with = trainer(tmp_path / "with", env_cfg, checkpoint_every=2)
    with_stats.phase("pretrain", "C1", 4 * FRAMES)
    monkeypatch.setattr(collectors, "with_episode_stats", lambda env: env)
    bare, ctl_bare = trainer(tmp_path / "bare", env_cfg, checkpoint_every=2)
    bare.phase("pretrain", "C1", 4 * FRAMES)
    a, b = ctl_with["c1"].state_dict(), ctl_bare["c1"].state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert all(EPISODE_RETURN in row for row in with_stats.state.history)
    assert not any(EPISODE_RETURN in row for row in bare.state.history)
    stripped = [{k: v for k, v in row.items() if k not in (EPISODE_RETURN, EPISODE_LENGTH)}
                for row in with_stats.state.history]
    assert json.dumps(stripped) == json.dumps(bare.state.history)  # json: nan rows compare equal


# ------------------------------------------------------------------------------------------------- loggers
class Killed(Exception):
    pass


def die_before_the_second_checkpoint(monkeypatch):
    """From now on a Trainer writes its first checkpoint, then is killed where it would write the second; returns
    the real ``Trainer.checkpoint``, to put back."""
    save, saved = Trainer.checkpoint, []

    def checkpoint(self):
        if saved:
            raise Killed
        saved.append(save(self))

    monkeypatch.setattr(Trainer, "checkpoint", checkpoint)
    return save


def test_a_resumed_stage_logs_every_batch_once(tmp_path, env_config, monkeypatch):
    """A stage killed after logging its second batch but before checkpointing it logs that batch again on the
    resume: its CSV logs and curves.csv end byte-identical to an uninterrupted stage's."""
    env_cfg = env_config("free", "env.episode_steps=24")
    whole, _ = trainer(tmp_path / "whole", env_cfg)
    whole.phase("pretrain", "C1", 3 * FRAMES)

    save = die_before_the_second_checkpoint(monkeypatch)
    cut_dir = tmp_path / "cut"
    first, _ = trainer(cut_dir, env_cfg)
    with pytest.raises(Killed):
        first.phase("pretrain", "C1", 3 * FRAMES)
    monkeypatch.setattr(Trainer, "checkpoint", save)
    logged = (cut_dir / LOG_DIR / "scalars" / "iteration.csv").read_text()
    assert logged == f"{FRAMES},1.0\n{2 * FRAMES},2.0\n"  # the second batch went out before the kill
    assert load(cut_dir / CHECKPOINT)["state"]["iteration"] == 1
    assert len((cut_dir / CURVES_CSV).read_text().splitlines()) == 3  # header and both rows

    resumed, _ = trainer(cut_dir, env_cfg)
    resumed.phase("pretrain", "C1", 3 * FRAMES)
    assert files(cut_dir / LOG_DIR) == files(tmp_path / "whole" / LOG_DIR)
    assert (cut_dir / CURVES_CSV).read_bytes() == (tmp_path / "whole" / CURVES_CSV).read_bytes()
    assert len(read_history(cut_dir)) == 3
    assert (cut_dir / LOG_DIR / "scalars" / "C1" / "loss_objective.csv").read_text().count("\n") == 3


def test_curves_csv_is_appended_under_the_header_the_stage_starts_with(tmp_path, env_config, caplog):
    """The header lists every column before the first batch, and each batch appends one line under it."""
    run, _ = trainer(tmp_path, env_config("free"))
    header = (tmp_path / CURVES_CSV).read_text()
    assert header.count("\n") == 1 and "C1/loss_option" in header and "option_usage/2" in header
    with caplog.at_level("WARNING", logger="snakerl.training.curves"):
        run.phase("pretrain", "C1", 2 * FRAMES)
    assert not caplog.records  # every term of every row is a column
    lines = (tmp_path / CURVES_CSV).read_text().splitlines(keepends=True)
    assert lines[0] == header and len(lines) == 3


@pytest.mark.parametrize("controller,player", [("ppoc_cpg", "C1"), ("contact_aware", "R2"),
                                               ("vanilla_ppo", "vanilla")])
def test_each_learner_declares_the_terms_its_update_reports(env_config, controller, player):
    env_cfg = env_config("train" if controller == "contact_aware" else "free",
                         *(["env.actuation=direct"] if controller == "vanilla_ppo" else []))
    ctl = build_controller(ControllerConfig(name=controller, hidden=16, layers=2), env_cfg)
    collector = make_collector(None, make_env(env_cfg, NUM_ENVS, seed=0, policy=ctl.policy), ctl.policy, FRAMES,
                               FRAMES, 0)
    batch = next(iter(collector))
    collector.shutdown()
    if player == "R2":  # R2's policy terms need triggered steps
        batch["event"][:, ::2] = True
    learner = make_learner(ctl, player, PPO)
    assert sorted(learner.update(batch)) == sorted(learner.columns)


def test_logger_none_writes_no_logs(tmp_path, env_config):
    run, _ = trainer(tmp_path, env_config("free"), LoggerConfig(name="none"))
    run.phase("pretrain", "C1", FRAMES)
    run.close()
    assert not (tmp_path / LOG_DIR).exists()
    assert load(tmp_path / CHECKPOINT)["logger"] is None
    assert len((tmp_path / CURVES_CSV).read_text().splitlines()) == 2


def test_the_logger_group_picks_and_checks_the_backend():
    assert compose([]).logger == LoggerConfig(name="csv")
    assert compose(["logger=none"]).logger.name == "none"
    with pytest.raises(ConfigError, match=r"logger.name='mlflow' is invalid: allowed csv\|tensorboard\|wandb\|none"):
        LoggerConfig(name="mlflow")
    missing = [name for name in ("tensorboard", "wandb") if importlib.util.find_spec(name) is None]
    for name in missing:
        with pytest.raises(ConfigError, match=f"pip install {name}"):
            compose([f"logger={name}"])
    # where the scalars stream does not change what training produces: a resume may pick another logger
    assert differences({"seed": 0, "logger": {"name": "csv"}}, {"seed": 0, "logger": {"name": "none"}}) == {}


@pytest.mark.skipif(importlib.util.find_spec("tensorboard") is None, reason="tensorboard is not installed")
def test_a_resumed_tensorboard_log_holds_every_batch_once(tmp_path, env_config, monkeypatch):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    env_cfg = env_config("free")
    tensorboard = LoggerConfig(name="tensorboard")
    save = die_before_the_second_checkpoint(monkeypatch)
    first, _ = trainer(tmp_path, env_cfg, tensorboard)
    with pytest.raises(Killed):
        first.phase("pretrain", "C1", 3 * FRAMES)
    first.close()
    monkeypatch.setattr(Trainer, "checkpoint", save)
    resumed, _ = trainer(tmp_path, env_cfg, tensorboard)
    resumed.phase("pretrain", "C1", 3 * FRAMES)
    resumed.close()
    events = EventAccumulator(str(tmp_path / LOG_DIR))
    events.Reload()
    assert [(e.step, e.value) for e in events.Scalars("iteration")] == [(FRAMES, 1.0), (2 * FRAMES, 2.0),
                                                                          (3 * FRAMES, 3.0)]


def test_fig8_still_draws_from_the_committed_curves(tmp_path):
    """The committed runs' curves.csv (written before the logger) are what Fig. 8 reads."""
    seed0 = ROOT / "results" / "paper" / "seed0"
    assert [r["phase"] for r in read_history(seed0 / "fictitious_play")][:1] == ["evaluation"]
    assert plot_fictitious_play(seed0, tmp_path / "fig8.png") == tmp_path / "fig8.png"
    assert (tmp_path / "fig8.png").stat().st_size > 10_000
