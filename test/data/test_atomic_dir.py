"""Bag directories replaced in one step, and what killed writers left behind."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

from topo_spn.data.atomic_dir import REPLACED, exchange, replace_directory
from topo_spn.data.bags import StagedBag


def _bag(path: Path, content: str) -> Path:
    path.mkdir(parents=True)
    (path / "metadata.yaml").write_text(content)
    return path


def _dead_pid() -> int:
    process = subprocess.Popen(["true"])
    process.wait()
    return process.pid


def test_exchange_swaps_two_directories(tmp_path) -> None:
    a, b = _bag(tmp_path / "a", "A"), _bag(tmp_path / "b", "B")
    assert exchange(a, b), "this machine's filesystem supports RENAME_EXCHANGE"
    assert (a / "metadata.yaml").read_text() == "B" and (b / "metadata.yaml").read_text() == "A"


def test_a_staged_bag_replaces_the_old_one_and_leaves_nothing_behind(tmp_path) -> None:
    path = _bag(tmp_path / "run", "old")
    staged = StagedBag(path)
    _bag(staged.target, "new")
    staged.commit()
    assert (path / "metadata.yaml").read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_the_two_rename_fallback_keeps_the_old_bag_where_recovery_finds_it(tmp_path) -> None:
    """Where the exchange is unavailable the old bag waits in staging under REPLACED; a
    writer killed between the renames leaves the name empty, and the next writer puts it back."""
    path = _bag(tmp_path / "run", "old")
    staging = tmp_path / f".run.{_dead_pid()}.abcd.tmp"
    staging.mkdir()
    path.rename(staging / REPLACED)  # the first rename of the fallback, then the writer died
    StagedBag(path).discard()
    assert (path / "metadata.yaml").read_text() == "old"
    assert not staging.exists()


def test_stale_staging_folders_are_removed_and_live_ones_kept(tmp_path) -> None:
    path = _bag(tmp_path / "run", "current")
    dead = _bag(tmp_path / f".run.{_dead_pid()}.x1.tmp" / "run", "half-written").parent
    live = _bag(tmp_path / f".run.{os.getpid()}.x2.tmp" / "run", "being written").parent
    staged = StagedBag(path)
    assert not dead.exists() and live.exists()
    assert (path / "metadata.yaml").read_text() == "current"
    staged.discard()


def test_replace_directory_onto_a_free_name_is_a_plain_rename(tmp_path) -> None:
    new = _bag(tmp_path / "staging" / "run", "new")
    replace_directory(new, tmp_path / "run", tmp_path / "staging")
    assert (tmp_path / "run" / "metadata.yaml").read_text() == "new" and not new.exists()
