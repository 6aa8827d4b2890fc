"""``grl imitation``: a distill student against its teacher, split by what the view hides."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import guided_rl
from guided_rl.cli import main
from guided_rl.experiments.evaluation import episode_results
from guided_rl.experiments.imitation import imitation

LANDER = "guided_rl/LunarLander-POMDP-v0"
ROCK = "guided_rl/RockSample-4-4-v0"


def _train(out, task, regime, steps, *extra):
    argv = [
        "train", "--task", task, "--algo", "trpo", "--regime", regime, "--steps", str(steps),
        "--set", "n_steps=128", "--no-progress", "--out", str(out), *extra,
    ]  # fmt: skip
    assert main(argv) == 0
    return out


@pytest.fixture(scope="module")
def lander(tmp_path_factory):
    """A LunarLander-POMDP student of 256 steps and its given teacher (full, 512 steps)."""
    root = tmp_path_factory.mktemp("imitation")
    teacher = _train(root / "teacher", LANDER, "full", 512)
    student = _train(root / "student", LANDER, "distill", 256, "--teacher", str(teacher))
    return student, teacher


def test_each_step_is_split_by_the_blind_band_and_labelled_by_the_teacher_on_the_full_view(
    lander,
):
    """Replayed independently: the split is the task's own ``info["blind"]``, the teacher's
    labels are its model's actions on the full history (not the partial one), the executed
    actions are the student's on the test view, and the episodes are those of grl eval."""
    student_folder, teacher_folder = lander
    student, teacher = guided_rl.load(student_folder), guided_rl.load(teacher_folder)
    result = imitation(student, episodes=2, seed=7)
    assert result.hidden.any() and (~result.hidden).any()  # a falling lander crosses the band

    env = student.make_env()  # the test view: zeros where the teacher's part would be
    low, high = env.action_space.low, env.action_space.high
    blind, labels, acted, returns, row = [], [], [], [], 0
    for episode in range(2):
        obs, info = env.reset(seed=7 + episode)
        done, total = False, 0.0
        while not done:
            blind.append(info["blind"])
            labels.append(
                np.clip(teacher.model.predict(info["full_obs"], deterministic=True)[0], low, high)
            )
            acted.append(np.clip(student.model.predict(obs, deterministic=True)[0], low, high))
            obs, reward, terminated, truncated, info = env.step(result.student[row])
            total, row, done = total + reward, row + 1, terminated or truncated
        returns.append(total)
    assert row == len(result.hidden)
    np.testing.assert_array_equal(result.hidden, blind)
    np.testing.assert_allclose(result.teacher, labels, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(result.student, acted, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(result.returns["return"], returns)
    alone = episode_results(student.model, student.make_env(), 2, True, 7)
    np.testing.assert_allclose(result.returns["return"], alone["return"])

    inside = result.group("hidden")
    gap = np.mean((result.student[result.hidden] - result.teacher[result.hidden]) ** 2)
    spread = result.teacher[result.hidden].var(axis=0).mean()
    assert inside.steps == int(result.hidden.sum())
    assert inside.gap == pytest.approx(gap) and inside.explained == pytest.approx(1 - gap / spread)


def test_the_command_prints_both_groups_and_refuses_what_is_not_a_distill_run(
    lander, tmp_path, capsys
):
    student, teacher = lander
    steps = tmp_path / "steps.csv"
    assert main(["imitation", str(student), "--episodes", "2", "--csv", str(steps)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith(f"grl imitation: {student} at step 256") and "return" in lines[0]
    assert [line.split()[0] for line in lines[1:4]] == ["steps", "complete", "hidden"]
    result = imitation(guided_rl.load(student), episodes=2)
    rows = pd.read_csv(steps)
    assert lines[4] == f"  {len(rows)} steps written to {steps}"
    assert list(rows.columns) == [
        "episode", "seed", "step", "hidden", "student_0", "student_1", "teacher_0", "teacher_1"
    ]  # fmt: skip
    np.testing.assert_array_equal(rows["hidden"], result.hidden)
    np.testing.assert_allclose(rows[["student_0", "student_1"]], result.student, rtol=1e-6)
    np.testing.assert_allclose(rows[["teacher_0", "teacher_1"]], result.teacher, rtol=1e-6)
    lengths = rows.groupby("episode")["step"].agg(["min", "max", "count"])
    assert (lengths["min"] == 0).all() and (lengths["max"] + 1 == lengths["count"]).all()
    assert len(lengths) == 2 and rows["seed"].unique().tolist() == [
        result.first_seed + i for i in (0, 1)
    ]

    assert main(["imitation", str(student), "--csv", str(tmp_path / "no" / "steps.csv")]) == 2
    assert "--csv" in capsys.readouterr().err and not (tmp_path / "no").exists()

    assert main(["imitation", str(teacher)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"grl imitation: error: {teacher} is a full run; grl imitation reads "
                   "distill runs (a student and its teacher)"]  # fmt: skip
    assert main(["imitation", str(student), "--episodes", "0"]) == 2
    assert "--episodes must be a positive integer" in capsys.readouterr().err


def test_a_discrete_student_is_scored_by_the_share_of_actions_that_differ(tmp_path, capsys):
    """RockSample's partial view never shows the rocks' qualities: every step is hidden."""
    teacher = _train(tmp_path / "teacher", ROCK, "full", 256)
    student = _train(tmp_path / "student", ROCK, "distill", 256, "--teacher", str(teacher))
    result = imitation(guided_rl.load(student), episodes=3)
    assert result.discrete and result.hidden.all()
    differ = np.mean(result.student != result.teacher)
    assert result.group("hidden").gap == pytest.approx(differ)
    assert result.group("complete").steps == 0
    capsys.readouterr()  # the trainings' output
    assert main(["imitation", str(student), "--episodes", "3"]) == 0
    table = capsys.readouterr().out.splitlines()[1:]
    assert table[0].split()[-2:] == ["actions", "differ"]
    assert table[2].split()[:3] == ["hidden", str(len(result.hidden)), "1.000"]


def test_a_student_whose_teacher_has_gone_is_a_one_line_error(tmp_path, capsys):
    import shutil

    teacher = _train(tmp_path / "teacher", ROCK, "full", 256)
    student = _train(tmp_path / "student", ROCK, "distill", 128, "--teacher", str(teacher))
    shutil.rmtree(teacher)
    capsys.readouterr()  # the trainings' output
    assert main(["imitation", str(student)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        f"grl imitation: error: {student}: its teacher {teacher} is not a run folder here"
    ]
