"""Learning curves of a stage: each batch's row appended to curves.csv and streamed through torchrl's logger
(config group ``logger``: torchrl.record.loggers.get_logger); curves.png and curves.rrd are drawn from the whole
history when the stage ends, and at a checkpoint at most every ``REDRAW_S`` seconds (a live view of a long run: a
draw costs a second or more, which at every checkpoint of a short run was most of its time).

The logger writes under ``<stage>/logs/``: ``csv`` one file per scalar (``scalars/<name>.csv``, lines ``env
steps,value``), ``tensorboard`` its event files, ``wandb`` the local files of the stage's W&B run (named after the
stage, grouped by the run directory's name, in project ``logger.project``). A resumed stage continues its logger
from the checkpoint (torchrl's logger ``state_dict``, which also resumes the same W&B run) and first drops what a
killed process logged after that checkpoint: the CSV lines past it, and for TensorBoard the events past it
(purged, as ``SummaryWriter(purge_step=...)`` does), so the resumed run's curves are those of an uninterrupted
run. W&B cannot drop what it received: a resumed W&B run gets those batches again (the same values at the same
env steps, a resume being bit-identical).
"""

from __future__ import annotations

import csv
import io
import logging
import math
import os
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from torchrl.record.loggers import Logger, get_logger  # noqa: E402

from snakerl.config import LoggerConfig  # noqa: E402
from snakerl.training.checkpoint import write_text_atomic  # noqa: E402

log = logging.getLogger(__name__)

CURVES_CSV = "curves.csv"
LOG_DIR = "logs"  # <stage>/logs/: the logger's files
REDRAW_S = 300.0


class Curves:
    """One stage's curves, opened on the history a (resumed) trainer starts from.

    ``columns`` (the batch metrics, the trainer's counters and every learner's terms) are curves.csv's header,
    written when the stage starts, so each batch appends one line; a row's cell for a column it lacks is empty
    (no episode ended, a player that did not learn in this phase). A term outside ``columns`` reaches the logger
    only, with one warning."""

    def __init__(self, out_dir: Path, title: str, cfg: LoggerConfig, columns: list[str], history: list[dict],
                 frames: int, saved: dict | None):
        self.out_dir, self.title = Path(out_dir), title
        self.columns = sorted(set(columns))
        self._unlisted: set[str] = set()
        self._write_csv(history)  # a resume: the rows a killed process appended after its checkpoint go
        self.cfg = cfg
        self.logger = open_logger(cfg, self.out_dir, frames, saved)
        self._drawn_at = time.monotonic()

    def add(self, history: list[dict]) -> None:
        """The batch whose row ``history`` has just gained: one line of curves.csv and one step of the logger."""
        row = history[-1]
        self._warn_unlisted(row)
        fd = os.open(self.out_dir / CURVES_CSV, os.O_WRONLY | os.O_APPEND | os.O_NOFOLLOW)  # never through a link
        with os.fdopen(fd, "a", newline="") as f:
            csv.DictWriter(f, fieldnames=self.columns, extrasaction="ignore").writerow(row)
        if self.logger is not None:
            self.logger.log_metrics(scalars(row), step=int(row["frames"]))

    def state(self) -> dict | None:
        """The logger's state (flushed) for a checkpoint; None without a logger."""
        return None if self.logger is None else {"name": self.cfg.name, "state": self.logger.state_dict()}

    def draw(self, history: list[dict], final: bool = False) -> None:
        """curves.png and curves.rrd from the whole history (a picture and a recording are redrawn, not appended):
        when the stage ends (``final``), else if ``REDRAW_S`` seconds have passed since the stage started or last
        drew them."""
        if history and (final or time.monotonic() - self._drawn_at >= REDRAW_S):
            _plot(history, self.out_dir / "curves.png", self.title)
            _rerun(history, self.out_dir / "curves.rrd")
            self._drawn_at = time.monotonic()

    def close(self) -> None:
        if self.logger is not None:
            self.logger.close()

    def _write_csv(self, history: list[dict]) -> None:
        for row in history:
            self._warn_unlisted(row)
        text = io.StringIO(newline="")
        writer = csv.DictWriter(text, fieldnames=self.columns, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(history)
        write_text_atomic(text.getvalue(), self.out_dir / CURVES_CSV)

    def _warn_unlisted(self, row: dict) -> None:
        new = row.keys() - self.columns - self._unlisted
        if new:
            self._unlisted |= new
            log.warning("%s: %s not among curves.csv's columns (a learner's term it does not declare): logged to "
                        "the logger only", self.out_dir, ", ".join(sorted(new)))


def scalars(row: dict) -> dict[str, float]:
    """What the logger gets of a row: its finite numbers but the env steps, which are the step it is logged at."""
    return {k: float(v) for k, v in row.items()
            if k != "frames" and isinstance(v, (int, float)) and math.isfinite(v)}


def open_logger(cfg: LoggerConfig, out_dir: Path, frames: int, saved: dict | None) -> Logger | None:
    """torchrl's ``cfg.name`` logger for a stage directory whose checkpoint is at ``frames`` env steps, continuing
    from ``saved`` (the checkpoint's logger state) where it is that logger's. A logger chosen anew on a resume gets
    the batches from the resume on."""
    if cfg.name == "none":
        return None
    state = None
    if saved is not None and saved["name"] == cfg.name:
        state = saved["state"] | {"log_dir": str(out_dir), "exp_name": LOG_DIR}  # the stage directory may have moved
    (out_dir / LOG_DIR).mkdir(parents=True, exist_ok=True)  # W&B's dir must exist
    logger = get_logger(cfg.name, str(out_dir), LOG_DIR, state_dict=state,
                        wandb_kwargs={"project": cfg.project, "name": out_dir.name, "group": out_dir.parent.name,
                                      "dir": str(out_dir / LOG_DIR)})
    if cfg.name == "csv":
        drop_past(Path(logger.experiment.log_dir) / "scalars", frames)
    elif cfg.name == "tensorboard":  # torchrl's TensorboardLogger takes no purge_step: reopen its writer with one
        from torch.utils.tensorboard import SummaryWriter

        log_dir = logger.experiment.log_dir
        logger.experiment.close()
        logger.experiment = SummaryWriter(log_dir=log_dir, purge_step=frames + 1)
    return logger


def drop_past(scalars_dir: Path, last_step: int) -> None:
    """Drop the lines (``step,value``) of torchrl's CSV scalar files logged after ``last_step``, and a last line a
    kill cut short."""
    for path in scalars_dir.rglob("*.csv"):
        lines = path.read_text().splitlines(keepends=True)
        kept = [line for line in lines if line.endswith("\n") and int(line.split(",")[0]) <= last_step]
        if kept != lines:
            write_text_atomic("".join(kept), path)


def _series(history: list[dict], key: str) -> tuple[list, list]:
    xs, ys = [], []
    for row in history:
        if key in row and row[key] == row[key]:
            xs.append(row["frames"])
            ys.append(row[key])
    return xs, ys


def _plot(history: list[dict], path: Path, title: str) -> None:
    loss_keys = sorted({k for row in history for k in row if "/loss_" in k})
    option_keys = sorted({k for row in history for k in row if k.startswith("option_usage/")})
    panels = [("episode_reward", ["episode_reward"]), ("success rate", ["success_rate"]),
              ("task length (s)", ["task_length_s"]), ("entropy", sorted({k for r in history for k in r
                                                                           if k.endswith("/entropy")})),
              ("losses", loss_keys), ("option usage", option_keys)]
    fig, axes = plt.subplots(2, 3, figsize=(14, 7))
    for ax, (name, keys) in zip(axes.flat, panels):
        for key in keys:
            xs, ys = _series(history, key)
            if xs:
                ax.plot(xs, ys, label=key.split("/")[-1] if len(keys) > 1 else None)
        ax.set_title(name)
        ax.set_xlabel("env steps")
        if len(keys) > 1:
            ax.legend(fontsize=6)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _rerun(history: list[dict], path: Path) -> None:
    import rerun as rr

    rec = rr.RecordingStream("snakerl_curves")
    rec.save(str(path))
    for row in history:
        rec.set_time("frames", sequence=int(row["frames"]))
        for key, value in row.items():
            if key != "frames" and isinstance(value, (int, float)) and value == value:
                rec.log(f"curves/{key}", rr.Scalars(float(value)))
    rec.flush()
