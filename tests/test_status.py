"""``grl status``: each run folder's state, steps against budget, score, rate and ETA."""

from __future__ import annotations

import json
import shutil

import pytest

from guided_rl.cli import main
from guided_rl.experiments.lock import RunLock
from guided_rl.experiments.status import run_status, status_report

ROCK = "guided_rl/RockSample-4-4-v0"


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("status") / "rs" / "trpo-partial" / "seed0"
    argv = ["train", "--task", ROCK, "--algo", "trpo", "--regime", "partial", "--steps", "2000",
            "--set", "n_steps=250", "--no-progress", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    return out


def _write(folder, config, progress_rows=(), fps=None):
    folder.mkdir(parents=True)
    (folder / "config.json").write_text(json.dumps({"task": ROCK, **config}))
    if progress_rows:
        lines = ["step,last40_return,last40_discounted_return"]
        lines += [f"{step},{value},{value / 2}" for step, value in progress_rows]
        (folder / "progress.csv").write_text("\n".join(lines) + "\n")
    if fps is not None:
        (folder / "sb3" / "from-0").mkdir(parents=True)
        (folder / "sb3" / "from-0" / "progress.csv").write_text(f"time/fps\n{fps / 2}\n{fps}\n")


def test_a_finished_run_and_a_copy_stopped_before_its_end(finished_run, tmp_path):
    summary = json.loads((finished_run / "summary.json").read_text())
    done = run_status(finished_run)
    assert done.state == "finished" and done.holder is None and done.budget == 2000
    assert done.step == 2000 and done.eta_s is None
    # RockSample's metric is the discounted return, as in the report
    assert done.last40 == pytest.approx(summary["last40_discounted_return"])
    assert done.rate and done.rate > 0

    stopped = tmp_path / "stopped"
    shutil.copytree(finished_run, stopped)
    (stopped / "summary.json").unlink()
    assert run_status(stopped).state == "stopped"
    with RunLock(stopped):  # a process holds it: running, with an ETA from its rate
        running = run_status(stopped)
        assert running.state == "running" and running.holder.startswith("process ")
        assert running.eta_s == pytest.approx(0.0)


def test_a_students_own_teacher_counts_in_its_steps_and_budget(tmp_path):
    student = tmp_path / "runs" / "copos-distill" / "seed0"
    config = {"algo": "copos", "regime": "distill", "steps": 1000, "teacher_steps": 3000}
    _write(student, config)
    _write(student / "teacher", {"algo": "copos", "regime": "full", "steps": 3000},
           [(500, 1.0), (1500, 4.0)], fps=100.0)  # fmt: skip
    with RunLock(student):
        teaching = run_status(student)
    assert (teaching.state, teaching.phase) == ("running", "teacher")
    assert (teaching.step, teaching.budget) == (1500, 4000)
    assert teaching.last40 == 2.0 and teaching.rate == 100.0
    assert teaching.eta_s == pytest.approx(2500 / 100.0)

    (student / "teacher" / "summary.json").write_text("{}")
    (student / "progress.csv").write_text("step,last40_return,last40_discounted_return\n250,6,3\n")
    learning = run_status(student)
    assert (learning.state, learning.phase, learning.step) == ("stopped", "", 3250)

    lines = status_report([tmp_path / "runs"])
    assert lines[0].startswith("copos-distill/seed0  stopped  3,250/4,000 steps (81%)")
    assert lines[-1] == "1 run: 1 stopped"  # the teacher is part of its student's run


def test_a_student_whose_own_teacher_trains_is_one_run_before_its_config_exists(tmp_path):
    """``grl train`` writes a student's config.json once its own teacher is done: until then
    the folder holds the teacher alone (which holds the lock), and status names the student's
    folder, with the teacher's steps and budget said to be the teacher's."""
    student = tmp_path / "runs" / "copos-distill" / "seed2"
    _write(student / "teacher", {"algo": "copos", "regime": "full", "steps": 3000},
           [(600, 1.0)], fps=2.0)  # fmt: skip
    with RunLock(student / "teacher"):
        status = run_status(student)
        lines = status_report([tmp_path / "runs"])
    assert (status.state, status.teacher_only, status.step, status.budget) == (
        "running",
        True,
        600,
        3000,
    )
    assert lines[0].startswith("copos-distill/seed2  running (process ")
    assert "600/3,000 steps (20%) of its own teacher (the student's come after)" in lines[0]
    assert "teacher done in about 20 min" in lines[0]
    assert lines[-1] == "1 run: 1 running"
    assert status_report([student])[0].startswith(f"{student}  stopped")  # the run itself
    assert run_status(student).state == "stopped"  # the lock released, progress kept


def test_the_rate_is_the_recent_one(tmp_path):
    """The ETA follows the machine now: the rate over the last five minutes of the current
    process (its first half at 100 steps/s, the last 300 s at 200), not its average."""
    run = tmp_path / "run"
    _write(run, {"algo": "trpo", "regime": "partial", "steps": 200_000}, [(90_000, 1.0)])
    times = range(0, 601, 60)
    steps = [100 * t if t <= 300 else 30_000 + 200 * (t - 300) for t in times]
    rows = ["time/time_elapsed,time/total_timesteps,time/fps"]
    rows += [f"{t},{n},{n / max(t, 1)}" for t, n in zip(times, steps, strict=True)]
    (run / "sb3" / "from-0").mkdir(parents=True)
    (run / "sb3" / "from-0" / "progress.csv").write_text("\n".join(rows) + "\n")
    with RunLock(run):
        status = run_status(run)
    assert status.rate == pytest.approx(200.0)
    assert status.eta_s == pytest.approx((200_000 - 90_000) / 200.0)


def test_the_command_lists_every_state_and_refuses_a_missing_path(finished_run, tmp_path, capsys):
    root = finished_run.parent.parent
    _write(root / "trpo-guided" / "seed0", {"algo": "trpo", "regime": "guided", "steps": 2000})
    assert main(["status", str(root)]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert out[0].startswith("trpo-guided/seed0  not started  0/2,000 steps (0%)")
    assert out[1].startswith("trpo-partial/seed0  finished  2,000/2,000 steps (100%)  last-40 ")
    assert out[-1] == "2 runs: 1 finished, 1 not started"

    assert main(["status", str(tmp_path / "nothing")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "run path does not exist" in err[0]
