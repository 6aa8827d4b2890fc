"""One writer per run folder (issue 10): the lock, a sweep that skips a held run, a sweep that
stops its children on SIGTERM."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

from guided_rl.experiments.checkpoint import CHECKPOINT_NAME
from guided_rl.experiments.lock import LOCK_NAME, RunLock, is_locked
from tests.test_sweep import sweep_cmd

TRAIN = [
    sys.executable,
    "-m",
    "guided_rl.cli",
    "train",
    "--task",
    "guided_rl/RockSample-4-4-v0",
    "--algo",
    "trpo",
    "--regime",
    "partial",
    "--set",
    "n_steps=250",
    "--no-progress",
]


def _wait_for(predicate, proc=None, timeout=120.0):
    deadline = time.time() + timeout
    while not predicate():
        assert time.time() < deadline, "timed out"
        assert proc is None or proc.poll() is None, proc.communicate()
        time.sleep(0.05)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def test_lock_is_exclusive_and_released_by_the_kernel(tmp_path):
    folder = tmp_path / "run"
    with RunLock(folder):
        assert is_locked(folder) == f"process {os.getpid()}"
        child = subprocess.run(
            [
                sys.executable,
                "-c",
                f"from guided_rl.experiments.lock import RunLock; RunLock({str(folder)!r}).acquire()",
            ],
            capture_output=True,
            text=True,
        )
        assert child.returncode != 0 and f"in use by process {os.getpid()}" in child.stderr
    assert is_locked(folder) is None
    # a holder killed with SIGKILL leaves no stale lock
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            f"from guided_rl.experiments.lock import RunLock; import time; RunLock({str(folder)!r}).acquire(); time.sleep(60)",
        ]
    )
    _wait_for(lambda: is_locked(folder) is not None, holder)
    holder.kill()
    holder.wait()
    assert is_locked(folder) is None


def test_second_train_on_a_busy_folder_is_refused(tmp_path):
    out = tmp_path / "run"
    first = subprocess.Popen(
        [*TRAIN, "--steps", "400000", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        _wait_for(lambda: (out / "episodes.csv").exists(), first)
        second = subprocess.run(
            [*TRAIN, "--steps", "400000", "--out", str(out)],
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert second.returncode == 2
        lines = second.stderr.strip().splitlines()
        assert (
            lines[-1]
            == f"grl train: error: {out} is in use by process {first.pid}; wait for it or stop it"
        )
        assert "Traceback" not in second.stderr
    finally:
        first.kill()
        first.wait()
    assert is_locked(out) is None


def test_sweep_skips_a_run_another_process_holds(tmp_path):
    out = tmp_path / "sweep"
    held = out / "RockSample-4-4" / "trpo-guided" / "seed0"
    with RunLock(held):
        done = subprocess.run(sweep_cmd(out), capture_output=True, text=True, timeout=300)
    assert done.returncode == 1, done.stdout
    assert f"trpo-guided/seed0: skipped: in use by process {os.getpid()}" in done.stdout
    assert (out / "RockSample-4-4" / "trpo-partial" / "seed0" / "summary.json").exists()
    assert not (held / "config.json").exists()  # the sweep never wrote into the held folder


def test_sigterm_stops_the_sweep_and_its_runs(tmp_path):
    out = tmp_path / "sweep"
    runs = [out / "RockSample-4-4" / f"trpo-{r}" / "seed0" for r in ("guided", "partial")]
    proc = subprocess.Popen(
        sweep_cmd(out, "--steps", "400000"),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    _wait_for(lambda: all((r / CHECKPOINT_NAME).exists() for r in runs), proc, timeout=240)
    pids = [int((r / LOCK_NAME).read_text()) for r in runs]
    assert all(_alive(pid) for pid in pids)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 128 + signal.SIGTERM
    assert err.strip().splitlines() == [
        "grl sweep: stopped by SIGTERM; 2 running run(s) stopped with it, each resumes from its "
        "last checkpoint: rerun the same command"
    ]
    assert not any(_alive(pid) for pid in pids)  # no orphans
    assert all(is_locked(r) is None and (r / CHECKPOINT_NAME).exists() for r in runs)
