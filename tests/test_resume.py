"""Kill-and-resume: a run killed with SIGKILL and resumed logs exactly what an uninterrupted
run logs (single thread, same seed)."""

import json
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from guided_rl.cli import main
from guided_rl.experiments.checkpoint import CHECKPOINT_NAME, read_checkpoint, write_checkpoint

# RockSample, 5000 steps in iterations of 250, a checkpoint every 750, evaluations every 1000
ON_POLICY = [
    "--task",
    "guided_rl/RockSample-4-4-v0",
    "--steps",
    "5000",
    "--set",
    "n_steps=250",
    "--checkpoint-interval",
    "750",
    "--eval-interval",
    "1000",
    "--eval-episodes",
    "2",
]
RUNS = {
    "on-policy": ["--algo", "trpo", "--regime", "guided", *ON_POLICY],
    # ppo2's reward scaling keeps running sums of the discounted return inside episodes
    # (dense rewards: Hopper's) and its observation filter's statistics
    "ppo": [
        "--task",
        "guided_rl/Hopper-POMDP-v0",
        "--algo",
        "ppo",
        "--regime",
        "guided",
        "--steps",
        "1500",
        "--set",
        "n_steps=250",
        "--set",
        "batch_size=50",
        "--set",
        'policy_kwargs={"net_arch": [16, 16]}',
        "--checkpoint-interval",
        "500",
        "--eval-interval",
        "1000",
        "--eval-episodes",
        "1",
    ],
    # an asymmetric critic's part of the observation is rendered from the history's state
    "guided-asymmetric": ["--algo", "copos", "--regime", "guided-asymmetric", *ON_POLICY],
    # the LSTM's memory at the checkpoint must come back with the model: its checkpoints (400,
    # 800) fall inside episodes (asserted below), where the memory is in flight
    "recurrent": [
        "--task",
        "guided_rl/RockSample-4-4-v0",
        "--algo",
        "recurrentppo",
        "--regime",
        "guided",
        "--steps",
        "1200",
        "--set",
        "n_steps=100",
        "--set",
        "batch_size=100",
        "--set",
        "n_epochs=2",
        "--checkpoint-interval",
        "400",
        "--eval-interval",
        "600",
        "--eval-episodes",
        "2",
    ],
    "off-policy": [
        "--task",
        "guided_rl/Hopper-POMDP-v0",
        "--algo",
        "sac",
        "--regime",
        "guided",
        "--steps",
        "1500",
        "--set",
        "learning_starts=200",
        "--set",
        "batch_size=32",
        "--set",
        'policy_kwargs={"net_arch": [16, 16]}',
        "--checkpoint-interval",
        "600",
        "--eval-interval",
        "1000",
        "--eval-episodes",
        "1",
    ],
}
LOGS = ("episodes.csv", "progress.csv", "eval.csv")


def grl(argv, out):
    return [
        sys.executable,
        "-m",
        "guided_rl.cli",
        "train",
        *argv,
        "--no-progress",
        "--out",
        str(out),
    ]


@pytest.mark.parametrize("kind", sorted(RUNS))
def test_killed_run_resumes_to_identical_logs(tmp_path, kind):
    check_kill_and_resume(tmp_path, RUNS[kind], kind)


def test_killed_distillation_resumes_to_identical_logs(tmp_path):
    """DAgger's aggregated dataset comes back from the checkpoint, its teacher from its folder."""
    teacher = tmp_path / "teacher"
    teach = ["--task", "guided_rl/RockSample-4-4-v0", "--algo", "trpo", "--regime", "full"]
    subprocess.run(grl([*teach, "--steps", "1000", "--set", "n_steps=250"], teacher), check=True)
    argv = [
        *teach[:4], "--regime", "distill", "--teacher", str(teacher), "--steps", "5000",
        "--set", "n_steps=250", "--set", "n_epochs=2", "--checkpoint-interval", "750",
        "--eval-interval", "1000", "--eval-episodes", "2",
    ]  # fmt: skip
    check_kill_and_resume(tmp_path, argv, "distill")


def test_killed_while_its_own_teacher_trains_resumes_the_teacher_then_the_student(tmp_path):
    """``--teacher-steps``: the kill hits the teacher; the same command resumes it, then trains
    the student, and both log what an uninterrupted run logs."""
    argv = [
        "--task", "guided_rl/RockSample-4-4-v0", "--algo", "trpo", "--regime", "distill",
        "--teacher-steps", "3000", "--steps", "1000", "--set", "n_steps=250",
        "--set", "n_epochs=2", "--checkpoint-interval", "750", "--eval-interval", "1000",
        "--eval-episodes", "2",
    ]  # fmt: skip
    check_kill_and_resume(tmp_path, argv, "own-teacher", part="teacher")


def check_kill_and_resume(tmp_path, argv, kind, part=""):
    """Kill ``argv``'s run after the first checkpoint of ``part`` (a subfolder: a student's own
    teacher), resume it with the same command and compare every log with a reference run."""
    reference, killed = tmp_path / "reference", tmp_path / "killed"
    subprocess.run(grl(argv, reference), check=True, capture_output=True)

    proc = subprocess.Popen(grl(argv, killed), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while not (killed / part / CHECKPOINT_NAME).exists():
        assert proc.poll() is None, "the run ended before its first checkpoint"
        assert time.time() < deadline
        time.sleep(0.02)
    time.sleep(random.Random(kind).uniform(0.0, 1.0))  # a random point after a checkpoint
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not (killed / part / "summary.json").exists(), "killed too late: it had finished"

    result = subprocess.run(grl(argv, killed), check=True, capture_output=True, text=True)
    summary = json.loads((killed / part / "summary.json").read_text())
    assert summary["resumed_from_step"] > 0, result.stdout
    if kind == "recurrent":
        rows = (reference / "episodes.csv").read_text().split()[1:]
        ends = {int(row.split(",")[0]) for row in rows}  # the steps at which episodes ended
        assert summary["resumed_from_step"] not in ends, "resumed between episodes: no memory"
    for folder in {part, ""}:
        for name in LOGS:
            theirs, mine = reference / folder / name, killed / folder / name
            assert mine.read_text() == theirs.read_text(), f"{folder}/{name}"
        assert not (killed / folder / CHECKPOINT_NAME).exists()  # finished: no checkpoint


ARGS = [
    "--task",
    "guided_rl/RockSample-4-4-v0",
    "--algo",
    "trpo",
    "--set",
    "n_steps=128",
    "--checkpoint-interval",
    "256",
    "--no-progress",
]


def test_finished_run_is_never_rerun(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", *ARGS, "--steps", "512", "--out", str(out)]) == 0
    before = {n: (out / n).read_bytes() for n in ("episodes.csv", "summary.json", "model.zip")}
    assert main(["train", *ARGS, "--steps", "512", "--out", str(out)]) == 0
    assert "already finished" in capsys.readouterr().err
    assert {n: (out / n).read_bytes() for n in before} == before


def _interrupted_run(tmp_path):
    """A run folder as a kill after its first checkpoint leaves it."""
    out = tmp_path / "run"
    proc = subprocess.Popen(
        grl([*ARGS[:-1], "--steps", "200000"], out),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    while not (out / CHECKPOINT_NAME).exists():
        assert proc.poll() is None
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    return out


def _edit_meta(out: Path, edit) -> None:
    """Change a run's recorded ``_meta`` in place, as another commit or default would have."""
    config = json.loads((out / "config.json").read_text())
    edit(config["_meta"])
    (out / "config.json").write_text(json.dumps(config))


def _refused_resume(out: Path, capsys) -> str:
    """Resume ``out``, expect the one-line refusal, check nothing was touched; the error line."""
    episodes = (out / "episodes.csv").read_bytes()
    assert main(["train", *ARGS, "--steps", "200000", "--out", str(out)]) == 2
    assert (out / "episodes.csv").read_bytes() == episodes  # nothing touched
    return capsys.readouterr().err.strip().splitlines()[-1]


def test_a_checkpoint_of_other_code_names_the_commit_that_wrote_it(tmp_path, capsys):
    out = _interrupted_run(tmp_path)
    checkpoint = read_checkpoint(out / CHECKPOINT_NAME)
    rngs = checkpoint["envs"][0]["replay"]["rng_states"]  # the task's generators
    rngs["env.older_wrapper._np_random"] = rngs.pop(next(iter(rngs)))  # another env stack
    write_checkpoint(out / CHECKPOINT_NAME, checkpoint)
    _edit_meta(out, lambda meta: meta["system"].update(git_commit="0123456789abcdef"))
    err = _refused_resume(out, capsys)
    assert "no random generator at ['env.older_wrapper._np_random']" in err
    assert "started by guided_rl commit 0123456789ab" in err


def test_a_run_resumes_only_with_the_class_that_started_it(tmp_path, capsys):
    # e.g. a run begun before an algorithm's default baseline_style changed
    out = _interrupted_run(tmp_path)
    _edit_meta(out, lambda meta: meta.update(algorithm_class="guided_rl.algos.older:OlderCOPOS"))
    err = _refused_resume(out, capsys)
    assert "was started with guided_rl.algos.older:OlderCOPOS" in err
    assert "trains its config with guided_rl.algos.baselines:BaselinesTRPO" in err


def test_corrupt_checkpoint_is_a_clear_error(tmp_path, capsys):
    out = _interrupted_run(tmp_path)
    data = bytearray((out / CHECKPOINT_NAME).read_bytes())
    data[len(data) // 2] ^= 0xFF
    (out / CHECKPOINT_NAME).write_bytes(bytes(data))
    assert "corrupt" in _refused_resume(out, capsys)

    (out / CHECKPOINT_NAME).write_bytes(b"GRL-CHECKPOINT-1\nabc")  # half-written
    assert main(["train", *ARGS, "--steps", "200000", "--out", str(out)]) == 2
    assert "corrupt or half-written" in capsys.readouterr().err


def test_folder_from_another_config_is_refused(tmp_path, capsys):
    out = _interrupted_run(tmp_path)
    before = (out / "episodes.csv").read_bytes()
    assert main(["train", *ARGS, "--steps", "200000", "--seed", "7", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "different config" in err and "seed" in err
    assert (out / "episodes.csv").read_bytes() == before


def test_a_student_does_not_resume_with_a_teacher_that_changed(tmp_path):
    """The teacher labels every step of a student: a teacher folder that holds another policy
    when the student resumes (here one trained for more steps) is refused, naming both."""
    import shutil
    import signal
    import time

    teach = ["--task", "guided_rl/RockSample-4-4-v0", "--algo", "trpo", "--regime", "full",
             "--set", "n_steps=250"]  # fmt: skip
    teacher, other = tmp_path / "teacher", tmp_path / "other"
    subprocess.run(grl([*teach, "--steps", "1000"], teacher), check=True)
    subprocess.run(grl([*teach, "--steps", "1250"], other), check=True)
    student = tmp_path / "student"
    argv = [*teach[:4], "--regime", "distill", "--teacher", str(teacher), "--steps", "20000",
            "--set", "n_steps=250", "--checkpoint-interval", "500"]  # fmt: skip
    proc = subprocess.Popen(grl(argv, student))
    deadline = time.time() + 120
    while not (student / CHECKPOINT_NAME).exists():
        assert time.time() < deadline and proc.poll() is None
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    shutil.rmtree(teacher)
    shutil.copytree(other, teacher)  # the same folder now holds another teacher
    rerun = subprocess.run(grl(argv, student), capture_output=True, text=True)
    assert rerun.returncode == 2
    assert "has changed since the run started (1000 steps then, 1250 now)" in rerun.stderr
    errors = [line for line in rerun.stderr.splitlines() if "error" in line]
    assert len(errors) == 1 and errors[0].startswith("grl train: error: the teacher of")
