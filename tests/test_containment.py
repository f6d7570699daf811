"""Nothing a run does reaches outside its run directory: a planted link is never written through, the stale-temp
cleanup removes only the project's own temporary files, by name, and written files get the ordinary mode."""

from __future__ import annotations

import os

import pytest

from snakerl.config import ConfigError
from snakerl.training.checkpoint import remove_stale_temps, save_atomic, write_text_atomic
from snakerl.training.rundir import lock


def test_a_linked_run_lock_is_refused_and_its_target_untouched(tmp_path):
    outside = tmp_path / "outside.txt"
    outside.write_text("keep me\n")
    run = tmp_path / "run"
    run.mkdir()
    (run / "run.lock").symlink_to(outside)
    with pytest.raises(ConfigError, match="run.lock"):
        with lock(run):
            pass
    assert outside.read_text() == "keep me\n"


def test_writes_replace_a_planted_link_instead_of_writing_through_it(tmp_path):
    outside = tmp_path / "outside.txt"
    outside.write_text("keep me\n")
    run = tmp_path / "run"
    run.mkdir()
    for name, write in (("table.md", lambda p: write_text_atomic("new\n", p)),
                        ("c1.pt", lambda p: save_atomic({"w": 1}, p))):
        (run / name).symlink_to(outside)
        write(run / name)
        assert not (run / name).is_symlink() and outside.read_text() == "keep me\n"


def test_written_files_get_the_mode_open_would_give_them(tmp_path):
    old = os.umask(0o022)
    try:
        write_text_atomic("x\n", tmp_path / "metrics.json")
    finally:
        os.umask(old)
    assert (tmp_path / "metrics.json").stat().st_mode & 0o777 == 0o644


def test_stale_temp_cleanup_removes_only_the_projects_temps_in_the_run(tmp_path):
    run = tmp_path / "run"
    (run / "pretrain").mkdir(parents=True)
    (run / "other" / "deep").mkdir(parents=True)
    ours = [run / ".run.json.k3j9x0qa.tmp", run / "pretrain" / ".checkpoint.pt.ab12cd34.tmp"]
    theirs = [run / ".notes.txt.tmp", run / "pretrain" / "data.tmp", run / "other" / "deep" / ".x.pt.ab12cd34.tmp"]
    for p in ours + theirs:
        p.write_text("x")
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    (outside / ".c1.pt.ab12cd34.tmp").write_text("x")
    (run / "linked").symlink_to(outside, target_is_directory=True)
    assert sorted(remove_stale_temps(run)) == sorted(ours)
    assert all(p.exists() for p in theirs) and (outside / ".c1.pt.ab12cd34.tmp").exists()
