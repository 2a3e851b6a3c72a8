"""The thread counts of worker processes: the cores split between them, the user's
settings kept, and the environment restored."""

from __future__ import annotations

import os
import subprocess
import sys

from fingerprint_slam.threads import (
    THREAD_VARIABLES,
    XLA_ONE_THREAD,
    restored_environment,
    thread_environment,
    threads_per_worker,
    worker_threads,
)


def test_the_cores_are_split_between_the_workers_and_each_gets_one_at_least() -> None:
    assert threads_per_worker(2, cores=2) == 1
    assert threads_per_worker(2, cores=8) == 4
    assert threads_per_worker(3, cores=8) == 2
    assert threads_per_worker(4, cores=2) == 1
    assert threads_per_worker(0, cores=2) == 2


def test_a_variable_the_user_set_is_kept_and_xla_gets_one_thread_flags() -> None:
    env = {"NUMBA_NUM_THREADS": "3", "XLA_FLAGS": "--xla_dump_to=/tmp/x"}
    added = thread_environment(1, env)
    assert "NUMBA_NUM_THREADS" not in added
    assert {added[v] for v in THREAD_VARIABLES if v != "NUMBA_NUM_THREADS"} == {"1"}
    assert added["XLA_FLAGS"] == f"--xla_dump_to=/tmp/x {XLA_ONE_THREAD}"
    # more than one thread: XLA keeps its own pool; flags that set it already are kept
    assert "XLA_FLAGS" not in thread_environment(2, {})
    assert "XLA_FLAGS" not in thread_environment(
        1, {"XLA_FLAGS": "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=2"})


def test_a_process_started_within_the_block_inherits_the_counts_and_the_block_restores(
        monkeypatch) -> None:
    for name in (*THREAD_VARIABLES, "XLA_FLAGS"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("OMP_NUM_THREADS", "7")
    expected = str(threads_per_worker(64))  # 64 workers: one thread each on any machine
    with worker_threads(64) as added:
        assert "OMP_NUM_THREADS" not in added
        child = subprocess.run(
            [sys.executable, "-c", "import os; print(os.environ['NUMBA_NUM_THREADS'], "
             "os.environ['OMP_NUM_THREADS'], os.environ['XLA_FLAGS'])"],
            capture_output=True, text=True, check=True).stdout.strip().split(maxsplit=2)
    assert child == [expected, "7", XLA_ONE_THREAD]
    assert os.environ["OMP_NUM_THREADS"] == "7"
    assert all(name not in os.environ for name in ("NUMBA_NUM_THREADS", "XLA_FLAGS"))


def test_restored_environment_puts_back_changed_and_unset_variables(monkeypatch) -> None:
    monkeypatch.setenv("FPSLAM_TEST_KEPT", "a")
    monkeypatch.delenv("FPSLAM_TEST_NEW", raising=False)
    with restored_environment(["FPSLAM_TEST_KEPT", "FPSLAM_TEST_NEW"]):
        os.environ["FPSLAM_TEST_KEPT"] = "b"
        os.environ["FPSLAM_TEST_NEW"] = "c"
    assert os.environ["FPSLAM_TEST_KEPT"] == "a"
    assert "FPSLAM_TEST_NEW" not in os.environ
