"""The collector a training segment iterates over: config group ``collector`` (``local`` | ``ray``).

``local`` is torchrl's :class:`~torchrl.collectors.Collector` on the trainer's own env, built exactly as the
trainer always built it: a fresh one per segment, on the env the trainer has just reseeded, so a killed run
resumes bit-identically.

Both step the env under :func:`with_episode_stats` (torchrl's ``RewardSum`` and ``StepCounter``), so that a batch
holds the return and length of every episode that ended in it.

``ray`` is torchrl's :class:`~torchrl.collectors.distributed.RayCollector` in synchronous mode: ``workers``
remote actors, each a :class:`SegmentCollector` stepping its own ``SnakeEnv`` of ``budget.num_envs / workers``
snakes, ``frames_per_batch / workers`` frames a batch; the learner stays in the driver, and the policy weights
go to every worker before each batch (``update_after_each_batch``). Starting the actors costs seconds, so
one pool lives across the segments and phases of a stage (it is keyed by the trainer's env and policy) and is
shut down when the next stage builds another, or when the process ends; the Ray instance lives as long as
the process. At each segment start every worker
reseeds its env and torch from (segment seed, worker index), takes the curriculum level and resets, the way
the local path starts a fresh Collector; a level the curriculum reaches mid-segment goes to the workers
before the next batch. A run with the same number of workers therefore restarts from its checkpoint the same
way (a killed and resumed run was seen to end bit-identical to an uninterrupted one, but that is not
promised or tested), while ``ray`` and ``local`` runs differ (other snakes get other seeds).

``collector.address`` null starts a local Ray instance (``num_cpus``, ``object_store_mb``); ``auto`` or
``HOST:PORT`` joins a running cluster (``ray start --head`` on one node, ``ray start --address=...`` on the
others). The workers import this checkout's ``snakerl``, shipped to them as a Ray ``py_modules`` runtime env,
so the nodes need the dependencies (``pip install -e ".[cluster]"``) but not the code.
"""

from __future__ import annotations

import atexit
import os
from dataclasses import astuple, replace
from datetime import timedelta
from pathlib import Path
from typing import Iterator

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.collectors import Collector
from torchrl.envs import Compose, RewardSum, StepCounter, TransformedEnv
from torchrl.envs.utils import ExplorationType
from torchrl.weight_update import _ray as _ray_weight_sync

from snakerl.config import CollectorConfig, ConfigError, EnvConfig

PACKAGE_DIR = Path(__file__).resolve().parent.parent  # .../snakerl, shipped to the Ray workers

# torchrl's Ray weight sync gives its torch.distributed rendezvous a fixed 60 s, and the rendezvous waits on a
# ConnectionInfo actor that needs a fresh Ray worker process: on two cores shared with other jobs, starting one took
# longer and the run stopped with a DistStoreError. torchrl 0.15 has no parameter for it: RayWeightSyncScheme takes
# only (strategy, backend), RayCollector passes no timeout to it, the module constant ``_DIST_TIMEOUT`` is what its
# TCPStore and ProcessGroupGloo get on both sides (the ``timeout`` argument of its private
# ``_setup_distributed_connection_sender`` is never read), and the one other documented path, ``weight_updater=``
# (RayWeightUpdater), is deprecated. So the constant is patched; this module is imported by the driver and by every
# worker (SegmentCollector lives here), so both sides get the longer wait.
WEIGHT_SYNC_TIMEOUT = timedelta(minutes=10)
_ray_weight_sync._DIST_TIMEOUT = WEIGHT_SYNC_TIMEOUT

EPISODE_RETURN = "episode_return"  # RewardSum: the reward summed since the episode's reset
EPISODE_LENGTH = "episode_length"  # StepCounter: the steps since the episode's reset


def with_episode_stats(env) -> TransformedEnv:
    """``env`` with torchrl's RewardSum and StepCounter: every step carries its episode's return and length so far,
    so the step that ends an episode holds the episode's own return. Neither transform draws a random number or
    changes another key (StepCounter without ``max_steps`` only counts), so the learners see the same data."""
    # auto_unwrap: an env that has the policy's primer gets one flat chain (the primer cloned, then these), as
    # torchrl 0.15 does by default; said here so that its warning, and a change of its default, do not apply
    return TransformedEnv(env, Compose(RewardSum(in_keys=["reward"], out_keys=[EPISODE_RETURN]),
                                       StepCounter(step_count_key=EPISODE_LENGTH)), auto_unwrap=True)


def make_collector(cfg: CollectorConfig | None, env, policy, frames_per_batch: int, total_frames: int,
                   seed: int):
    """An iterable of ``total_frames / frames_per_batch`` batches [num_envs, T] collected with ``policy``.

    ``env`` has already been reseeded with ``seed`` and set to the curriculum level by the trainer.
    """
    if cfg is None or cfg.name == "local":
        # the networks and the learners run on the CPU; an env on a device (warp on cuda) hands its steps across
        return Collector(with_episode_stats(env), policy, frames_per_batch=frames_per_batch, total_frames=total_frames,
                         exploration_type=ExplorationType.RANDOM, trust_policy=True,
                         auto_register_policy_transforms=False, env_device=env.device, policy_device="cpu",
                         storing_device="cpu")
    return _ray_pool(cfg, env, policy, frames_per_batch).segment(total_frames, seed)


# ---------------------------------------------------------------------------------------------------- ray
class EnvFactory:
    """Picklable env constructor run inside a Ray worker (with the primers of ``policy``, see ``make_env``)."""

    def __init__(self, env_cfg: EnvConfig, num_envs: int, seed: int, policy=None):
        self.env_cfg, self.num_envs, self.seed, self.policy = env_cfg, num_envs, seed, policy

    def __call__(self):
        from snakerl import make_env

        torch.set_num_threads(1)
        os.environ.setdefault("RERUN_ANALYTICS", "0")
        return with_episode_stats(make_env(self.env_cfg, self.num_envs, self.seed, policy=self.policy))


class SegmentCollector(Collector):
    """torchrl's Collector with the two calls a remote worker needs from the trainer."""

    def start_segment(self, seed: int, level: int) -> None:
        """What a fresh local Collector on a reseeded env is: env and torch seeded, level set, env reset."""
        self.env.set_seed(seed)
        self.env.set_level(level)
        torch.manual_seed(seed)
        self.reset()

    def set_level(self, level: int) -> None:
        self.env.set_level(level)

    def divergences(self) -> int:
        return int(self.env.divergence_count)

    def __repr__(self) -> str:  # Ray prefixes the actor's log lines with it: keep it one short line
        return f"SegmentCollector(envs={self.env.num_envs})"


def worker_seed(seed: int, worker: int) -> int:
    """Worker ``worker``'s seed for a segment seeded ``seed`` (distinct per worker, < 2**63)."""
    return int(np.random.SeedSequence([seed, worker]).generate_state(2, np.uint32).view(np.uint64)[0] >> 1)


def ray_init_config(cfg: CollectorConfig) -> dict:
    """``ray.init`` arguments: join ``cfg.address`` or start a small local instance."""
    out = {"address": cfg.address, "include_dashboard": False, "configure_logging": True, "logging_level": "warning",
           "log_to_driver": True, "ignore_reinit_error": True,
           "runtime_env": {"py_modules": [str(PACKAGE_DIR)], "env_vars": {"RERUN_ANALYTICS": "0"}}}
    if cfg.address is None:
        out.update(num_cpus=cfg.num_cpus, object_store_memory=cfg.object_store_mb * 1024 ** 2)
    return out


class _RayPool:
    """``workers`` remote SegmentCollectors behind one torchrl RayCollector, reused segment after segment."""

    def __init__(self, cfg: CollectorConfig, env, policy, frames_per_batch: int):
        try:
            import ray
            from torchrl.collectors.distributed import RayCollector
        except ImportError as err:  # pragma: no cover - depends on the install
            raise ConfigError(f"collector=ray is invalid: allowed only with ray installed "
                              f"(pip install -e \".[cluster]\"): {err}") from err
        w = cfg.workers
        if env.num_envs % w:
            raise ConfigError(f"collector.workers={w} is invalid: allowed a divisor of budget.num_envs "
                              f"({env.num_envs})")
        if frames_per_batch % w:
            raise ConfigError(f"collector.workers={w} is invalid: allowed a divisor of budget.frames_per_batch "
                              f"({frames_per_batch})")
        if not ray.is_initialized():  # started here, not by RayCollector, so that it outlives this pool
            ray.init(**ray_init_config(cfg))
        self.key = pool_key(cfg, env, policy, frames_per_batch)
        self.env, self.policy, self.workers = env, policy, w
        worker_env = replace(env.cfg, num_threads=cfg.cpus_per_worker)
        self.collector = RayCollector(
            [EnvFactory(worker_env, env.num_envs // w, 0, policy) for _ in range(w)], policy,
            frames_per_batch=frames_per_batch, total_frames=2 ** 62, sync=True, update_after_each_batch=True,
            exploration_type=ExplorationType.RANDOM, trust_policy=True, collector_class=SegmentCollector,
            collector_kwargs={"auto_register_policy_transforms": False},
            ray_init_config=ray_init_config(cfg), remote_configs={"num_cpus": cfg.cpus_per_worker})
        self.collector.update_policy_weights_(policy)  # connects the weight sync and sends the first weights
        self.level = None
        self.divergence_base = env.divergence_count

    def _call(self, method: str, *args_per_worker) -> list:
        import ray

        calls = [getattr(c, method).remote(*(a[i] for a in args_per_worker))
                 for i, c in enumerate(self.collector.remote_collectors)]
        return ray.get(calls)

    def segment(self, total_frames: int, seed: int) -> "_RaySegment":
        self.level = int(self.env.task.level[0])
        w = range(self.workers)
        self._call("start_segment", [worker_seed(seed, i) for i in w], [self.level] * self.workers)
        return _RaySegment(self, total_frames)

    def sync_level(self) -> None:
        level = int(self.env.task.level[0])
        if level != self.level:
            self._call("set_level", [level] * self.workers)
            self.level = level

    def sync_divergences(self) -> None:
        base = getattr(self.env, "base_env", self.env)  # the SnakeEnv under a TransformedEnv (its primers)
        base.divergence_count = self.divergence_base + sum(self._call("divergences"))

    def shutdown(self) -> None:
        self.collector.shutdown()


class _RaySegment:
    """One segment's batches from the pool, each reshaped from [workers, envs, T] to [num_envs, T]."""

    def __init__(self, pool: _RayPool, total_frames: int):
        self.pool, self.total_frames = pool, total_frames

    def __iter__(self) -> Iterator[TensorDictBase]:
        frames = 0
        source = self.pool.collector.iterator()
        try:
            while frames < self.total_frames:
                self.pool.sync_level()
                batch = next(source)
                batch = batch.contiguous() if hasattr(batch, "contiguous") else batch
                batch = batch.reshape(-1, batch.shape[-1])
                frames += batch.numel()
                self.pool.sync_divergences()
                yield batch
        finally:
            source.close()  # leaves the remote collectors running for the next segment

    def shutdown(self) -> None:
        """The pool outlives the segment (see the module docstring)."""


_POOL: _RayPool | None = None


def pool_key(cfg: CollectorConfig, env, policy, frames_per_batch: int) -> tuple:
    return (id(env), id(policy), frames_per_batch, astuple(cfg))


def _ray_pool(cfg: CollectorConfig, env, policy, frames_per_batch: int) -> _RayPool:
    global _POOL
    if _POOL is not None and _POOL.key != pool_key(cfg, env, policy, frames_per_batch):
        shutdown_ray_pool()
    if _POOL is None:
        _POOL = _RayPool(cfg, env, policy, frames_per_batch)
    return _POOL


def shutdown_ray_pool(ray_too: bool = False) -> None:
    """Stop the remote workers; with ``ray_too`` also disconnect from Ray (stopping a local instance)."""
    global _POOL
    if _POOL is not None:
        pool, _POOL = _POOL, None
        pool.shutdown()
    if ray_too:
        import ray

        ray.shutdown()


atexit.register(shutdown_ray_pool)
