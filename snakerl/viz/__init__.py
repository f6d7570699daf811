"""Recordings of rollouts for the Rerun viewer."""

from snakerl.viz.rerun_log import TrajectoryRecorder, open_loop_gait, record_rollout

__all__ = ["TrajectoryRecorder", "open_loop_gait", "record_rollout"]
