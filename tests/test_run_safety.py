"""No finished result lost or silently wrong (issue 10): swapped checkpoints, a deleted
summary, a truncated log in a report, bad values, NaN from a user's env."""

from __future__ import annotations

import json
import shutil

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest
from gymnasium import spaces

from guided_rl.analysis import build_report
from guided_rl.cli import main
from guided_rl.experiments.checkpoint import CHECKPOINT_NAME
from tests.test_resume import ARGS, _interrupted_run


def test_a_checkpoint_from_another_run_is_refused(tmp_path, capsys):
    donor = _interrupted_run(tmp_path / "donor")
    target = tmp_path / "target"
    assert (
        main(
            [
                "train",
                *ARGS,
                "--steps",
                "200000",
                "--seed",
                "1",
                "--checkpoint-interval",
                "100000000",
                "--steps",
                "256",
                "--out",
                str(target),
            ]
        )
        == 0
    )
    # a seed-1 folder, unfinished, with the seed-0 donor's checkpoint copied in
    (target / "summary.json").unlink()
    (target / "model.zip").unlink()
    shutil.copy(donor / CHECKPOINT_NAME, target / CHECKPOINT_NAME)
    config = json.loads((target / "config.json").read_text())
    config["checkpoint_interval"] = 256
    config["steps"] = 200000
    (target / "config.json").write_text(json.dumps(config))
    before = (target / "episodes.csv").read_bytes()
    argv = ["train", *ARGS, "--steps", "200000", "--seed", "1", "--out", str(target)]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "belongs to another run" in err and "seed=0" in err
    assert (target / "episodes.csv").read_bytes() == before  # nothing touched


def test_a_finished_run_without_summary_is_never_wiped(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", *ARGS, "--steps", "512", "--out", str(out)]) == 0
    (out / "summary.json").unlink()
    files = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    assert main(["train", *ARGS, "--steps", "512", "--out", str(out)]) == 2
    assert "no summary.json" in capsys.readouterr().err
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == files


def test_report_excludes_a_run_whose_log_disagrees_with_its_summary(tmp_path):
    runs = tmp_path / "runs"
    for seed in (0, 1):
        assert (
            main(
                [
                    "train",
                    *ARGS,
                    "--steps",
                    "1024",
                    "--seed",
                    str(seed),
                    "--out",
                    str(runs / f"seed{seed}"),
                ]
            )
            == 0
        )
    episodes = runs / "seed1" / "episodes.csv"
    frame = pd.read_csv(episodes)
    frame.iloc[: len(frame) // 2].to_csv(episodes, index=False)  # truncated log
    shutil.copytree(runs / "seed0", runs / "broken")
    (runs / "broken" / "config.json").write_text("{not json")
    report = build_report([runs], tmp_path / "report", n_boot=20)
    table = pd.read_csv(tmp_path / "report" / "runs.csv")
    assert table["seed"].tolist() == [0]
    text = report.read_text()
    assert "## Excluded runs" in text
    assert "seed1" in text and "summary.json" in text and "broken" in text


@pytest.mark.parametrize(
    "setting, message",
    [
        ("n_steps=abc", "n_steps must be a positive integer, got 'abc'"),
        ("gamma=abc", "gamma must be a number in (0, 1], got 'abc'"),
        ("n_steps=-1", "n_steps must be a positive integer, got -1"),
        ("gamma=2", "gamma must be a number in (0, 1], got 2"),
        ("learning_rate=0", "learning_rate must be a number in (0, inf), got 0"),
    ],
)
def test_bad_values_are_one_line_errors_before_anything_is_written(
    tmp_path, capsys, setting, message
):
    out = tmp_path / "run"
    assert main(["train", *ARGS, "--steps", "512", "--set", setting, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"grl train: error: trpo: {message}"]
    assert not out.exists()
    sweep = [
        "sweep",
        "--task",
        "guided_rl/RockSample-4-4-v0",
        "--algo",
        "trpo",
        "--steps",
        "512",
        "--set",
        setting,
        "--out",
        str(tmp_path / "sweep"),
    ]
    assert main(sweep) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "sweep" / "RockSample-4-4").exists()


def test_out_under_a_file_is_an_error(tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    assert main(["train", *ARGS, "--steps", "512", "--out", str(tmp_path / "file" / "run")]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err


class NaNAfterThree(gym.Env):
    """Returns a NaN observation on its third step."""

    observation_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
    action_space = spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(3, np.float32), {}

    def step(self, action):
        self.t += 1
        obs = np.zeros(3, np.float32)
        if self.t == 3:
            obs[1] = np.nan
        return obs, 0.0, False, self.t >= 10, {}


gym.register("grl-test/NaNAfterThree-v0", entry_point=NaNAfterThree)


def test_a_nan_observation_names_task_step_and_field(tmp_path, capsys):
    out = tmp_path / "run"
    argv = [
        "train",
        "--task",
        "grl-test/NaNAfterThree-v0",
        "--algo",
        "trpo",
        "--regime",
        "partial",
        "--steps",
        "256",
        "--set",
        "n_steps=128",
        "--out",
        str(out),
    ]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err == (
        "grl train: error: task grl-test/NaNAfterThree-v0 returned a non-finite "
        "observation at step 3 of the episode (dims [1])"
    )


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--seeds", "0"], "--seeds must be a positive integer, got 0"),
        (["--seeds", "-3"], "--seeds must be a positive integer, got -3"),
        (["--steps-scale", "-1"], "--steps-scale scales a preset's budgets"),
    ],
)
def test_bad_sweep_grids_are_errors(tmp_path, capsys, extra, message):
    argv = [
        "sweep",
        "--task",
        "guided_rl/RockSample-4-4-v0",
        "--algo",
        "trpo",
        "--steps",
        "512",
        *extra,
        "--out",
        str(tmp_path / "sweep"),
    ]
    assert main(argv) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "sweep").exists()


def test_a_failed_checkpoint_write_leaves_no_temporary_file(tmp_path, monkeypatch):
    import errno
    import os

    from guided_rl.experiments import checkpoint

    path = tmp_path / CHECKPOINT_NAME
    path.write_bytes(b"previous")

    def full_disk(src, dst):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "replace", full_disk)
    with pytest.raises(ValueError, match="cannot write checkpoint .*No space left on device"):
        checkpoint.write_checkpoint(path, {"a": 1})
    assert sorted(p.name for p in tmp_path.iterdir()) == [CHECKPOINT_NAME]
    assert path.read_bytes() == b"previous"


def test_a_crashed_start_leaves_the_folder_reusable(tmp_path, capsys):
    out = tmp_path / "run"
    crash = [
        "train",
        "--task",
        "grl-test/NaNAfterThree-v0",
        "--algo",
        "trpo",
        "--regime",
        "partial",
        "--steps",
        "256",
        "--set",
        "n_steps=128",
        "--out",
        str(out),
    ]
    assert main(crash) == 2
    assert (out / "config.json").exists() and not (out / CHECKPOINT_NAME).exists()
    capsys.readouterr()
    assert main(["train", *ARGS, "--steps", "256", "--out", str(out)]) == 0  # corrected command
    assert json.loads((out / "config.json").read_text())["task"] == "guided_rl/RockSample-4-4-v0"


def test_a_full_disk_while_logging_is_one_line_and_the_rerun_resumes(tmp_path, monkeypatch, capsys):
    import errno

    from guided_rl.experiments import logging as run_logging

    args = [
        "train",
        *ARGS,
        "--steps",
        "2000",
        "--checkpoint-interval",
        "500",
        "--set",
        "n_steps=250",
    ]
    reference = tmp_path / "reference"
    assert main([*args, "--out", str(reference)]) == 0
    capsys.readouterr()

    out = tmp_path / "run"
    write, calls = run_logging.CsvLog.write, {"n": 0}

    def fills_up(self, row):
        calls["n"] += 1
        if calls["n"] == 150:  # some episodes after the first checkpoint
            raise OSError(errno.ENOSPC, "No space left on device", str(self.path))
        write(self, row)

    monkeypatch.setattr(run_logging.CsvLog, "write", fills_up)
    assert main([*args, "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert "No space left on device" in err and "rerun the same command to resume" in err
    monkeypatch.setattr(run_logging.CsvLog, "write", write)
    assert main([*args, "--out", str(out)]) == 0  # space freed: the same command resumes
    for name in ("episodes.csv", "progress.csv", "eval.csv"):
        assert (out / name).read_text() == (reference / name).read_text(), name
