"""Atomic writes: the old file survives a failed write, no temporary is left behind."""

from __future__ import annotations

import os

import pytest

from fingerprint_slam.io import atomic
from fingerprint_slam.io.atomic import atomic_write_bytes, atomic_write_text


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
