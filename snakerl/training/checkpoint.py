"""Atomic writes and safe loads of the files a run leaves behind.

Writes go to a temporary file in the same directory, are fsynced, then renamed over the old file, so a reader
(or a resumed run) sees the old file or the new one, never half of one. Loads of ``.pt`` files use torch's
weights-only unpickler, which builds tensors and plain containers (dict, list, str, numbers) and refuses
anything else: loading a file can never run code. A file that cannot be loaded or does not fit the networks
raises :class:`CheckpointError`, whose one-line message names the file.
"""

from __future__ import annotations

import os
import pickle
import re
import tempfile
from pathlib import Path
from typing import Any, Callable

import torch
from torch import nn

from snakerl.config import ConfigError

TEMP_SUFFIX = ".tmp"
UMASK = os.umask(0o022)  # read once (os.umask can only be read by setting it), before any thread writes files
os.umask(UMASK)
# what tempfile.mkstemp names our temporary files: ".<target name>.<8 random characters>.tmp"
TEMP_NAME = re.compile(r"\..+\.[a-z0-9_]{8}" + re.escape(TEMP_SUFFIX))


class CheckpointError(ConfigError):
    """A file the project loads is unreadable, refused, or does not fit; the message names the file."""


def _write_atomic(path: Path, write: Callable[[Any], None], mode: str) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=TEMP_SUFFIX)
    try:
        with os.fdopen(fd, mode) as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~UMASK)  # mkstemp makes 0600; the file gets what open() would have given it
        os.replace(tmp, path)  # replaces a planted link itself, never writes through it
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def save_atomic(obj, path: Path) -> None:
    _write_atomic(path, lambda f: torch.save(obj, f), "wb")


def write_text_atomic(text: str, path: Path) -> None:
    _write_atomic(path, lambda f: f.write(text), "w")


def write_bytes_atomic(data: bytes, path: Path) -> None:
    _write_atomic(path, lambda f: f.write(data), "wb")


def remove_stale_temps(directory: Path) -> list[Path]:
    """Delete the temporary files that writes killed mid-way (SIGKILL skips their cleanup) left in ``directory``
    and its stage directories (one level down, links not followed): only files named as :func:`_write_atomic`
    names them, so another program's files are never touched. Only a process holding the directory's run lock
    may call this."""
    directory = Path(directory)
    places = [directory, *(p for p in directory.iterdir() if p.is_dir() and not p.is_symlink())]
    stale = [p for place in places for p in place.iterdir()
             if TEMP_NAME.fullmatch(p.name) and p.is_file() and not p.is_symlink()]
    for p in stale:
        p.unlink()
    return stale


def load(path: Path) -> Any:
    """Load a ``.pt`` file with the weights-only unpickler; raises CheckpointError naming the file."""
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError:
        raise CheckpointError(f"{path} is refused: it holds Python objects other than tensors and plain data, and "
                              "loading it could run code; allowed a file written by snakerl") from None
    except Exception as err:  # empty, truncated or not a torch file: torch raises many types
        reason = (str(err).strip().splitlines() or [type(err).__name__])[0].split(". ")[0][:160]
        raise CheckpointError(f"{path} cannot be loaded ({reason}); allowed a complete file written by snakerl") \
            from None


def load_into(module: nn.Module, state: Any, path: Path) -> None:
    """``module.load_state_dict(state)``, a missing or misshapen tensor reported as a one-line CheckpointError."""
    try:
        module.load_state_dict(state)
    except (RuntimeError, TypeError, AttributeError, KeyError) as err:
        reason = (str(err).strip().splitlines() or [type(err).__name__])[-1].strip()[:200]
        raise CheckpointError(f"{path} does not fit the configured networks ({reason}); allowed a file trained with "
                              "the same env.robot.n_links, controller.hidden, controller.layers, "
                              "controller.kf_options, controller.c1_extra_inputs (or more of them) and "
                              "controller.r2_reflex_gain (null or not)") from None
