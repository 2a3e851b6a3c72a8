"""Atomic writes: the old file survives a failed write, no temporary is left behind."""

from __future__ import annotations

import os
import random
import signal
import stat
import subprocess
import sys
import time

import numpy as np
import pytest

from fingerprint_slam.io import atomic
from fingerprint_slam.io.atomic import atomic_write_bytes, atomic_write_text
from fingerprint_slam.io.mapfile import load_map, map_to_dict, save_map
from tests.fingerprint_slam.slam.factories import chain_map


def test_write_replaces_the_content_and_keeps_the_mode(tmp_path):
    path = tmp_path / "a.txt"
    atomic_write_text(path, "first")
    assert path.read_text() == "first"
    assert (path.stat().st_mode & 0o777) == 0o644
    os.chmod(path, 0o600)
    atomic_write_bytes(path, b"second")
    assert path.read_bytes() == b"second" and (path.stat().st_mode & 0o777) == 0o600
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]


def test_failure_during_the_write_keeps_the_old_file(tmp_path, monkeypatch):
    path = tmp_path / "a.txt"
    atomic_write_text(path, "old")

    def broken_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(atomic.os, "replace", broken_replace)
    with pytest.raises(OSError, match="disk full"):
        atomic_write_text(path, "new")
    assert path.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]


def test_missing_folder_is_an_error(tmp_path):
    with pytest.raises(FileNotFoundError):
        atomic_write_text(tmp_path / "no" / "a.txt", "x")


# --- interrupted saves (issue 15) ----------------------------------------------------------


def _dead_pid() -> int:
    child = subprocess.Popen([sys.executable, "-I", "-c", "pass"])
    child.wait()
    return child.pid


def _temporaries(folder, name="map.json"):
    return sorted(p.name for p in folder.iterdir() if p.name.startswith(f".{name}."))


def test_the_next_save_removes_temporaries_of_dead_writers_only(tmp_path):
    path = tmp_path / "map.json"
    atomic_write_text(path, "v1")
    dead = tmp_path / f".map.json.{_dead_pid()}.abcd1234.tmp"
    alive = tmp_path / f".map.json.{os.getppid()}.efgh5678.tmp"  # a running process
    other = tmp_path / f".other.json.{_dead_pid()}.ijkl9012.tmp"  # another target's
    for leftover in (dead, alive, other):
        leftover.write_text("half a file")
    assert atomic.stale_temporaries(path) == [dead]
    atomic_write_text(path, "v2")
    assert path.read_text() == "v2"
    assert not dead.exists() and alive.exists() and other.exists()


def test_the_folder_is_fsynced_after_the_rename(tmp_path, monkeypatch):
    synced = []
    real_fsync = os.fsync

    def recording_fsync(fd):
        synced.append(stat.S_ISDIR(os.fstat(fd).st_mode))
        real_fsync(fd)

    monkeypatch.setattr(atomic.os, "fsync", recording_fsync)
    atomic_write_bytes(tmp_path / "a.bin", b"data")
    assert synced == [False, True]  # the file, then its folder


# A small process (the atomic module and nothing else) that forks a writer on request: the
# writer saves the two versions in turn, forever, until the test kills it with SIGKILL.
SERVER = r"""
import importlib.util, os, sys
spec = importlib.util.spec_from_file_location("atomic", sys.argv[1])
atomic = importlib.util.module_from_spec(spec)
spec.loader.exec_module(atomic)
target, versions = sys.argv[2], [open(p, "rb").read() for p in sys.argv[3:5]]
for line in sys.stdin:
    if line.startswith("fork"):
        pid = os.fork()
        if pid == 0:
            k = 0
            while True:
                atomic.atomic_write_bytes(target, versions[k % 2])
                k += 1
        print(pid, flush=True)
    elif line.startswith("reap"):
        os.waitpid(int(line.split()[1]), 0)
        print("reaped", flush=True)
"""

KILLS = 60


def test_sigkill_during_saves_leaves_the_old_or_new_map_and_one_temporary_at_most(tmp_path):
    path = tmp_path / "map.json"
    old_map = chain_map(np.random.default_rng(1), n=60, members=3)
    new_map = chain_map(np.random.default_rng(2), n=60, members=3)
    save_map(new_map, path)
    new_text = path.read_bytes()
    save_map(old_map, path)
    old_text = path.read_bytes()
    versions = tmp_path / "versions"
    versions.mkdir()
    (versions / "old").write_bytes(old_text)
    (versions / "new").write_bytes(new_text)
    expected = {old_text: map_to_dict(old_map), new_text: map_to_dict(new_map)}
    rng = random.Random(15)
    server = subprocess.Popen(
        [sys.executable, "-I", "-c", SERVER, atomic.__file__, str(path),
         str(versions / "old"), str(versions / "new")],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
    )

    def ask(line: str) -> str:
        server.stdin.write(line + "\n")
        server.stdin.flush()
        return server.stdout.readline().strip()

    try:
        for kill in range(KILLS):
            writer = int(ask("fork"))
            time.sleep(rng.uniform(0.0, 0.03))
            os.kill(writer, signal.SIGKILL)
            assert ask(f"reap {writer}") == "reaped"
            text = path.read_bytes()
            assert text in expected  # never half a file: the old or the new map, byte for byte
            if kill % 10 == 0:  # and it loads (both versions do; loading is the slow part)
                assert map_to_dict(load_map(path)) == expected[text]
            temporaries = _temporaries(tmp_path)
            assert len(temporaries) <= 1, temporaries
    finally:
        server.stdin.close()
        server.wait(10)
    # the next save removes what the last kill left
    atomic_write_bytes(path, old_text)
    assert _temporaries(tmp_path) == [] and path.read_bytes() == old_text
