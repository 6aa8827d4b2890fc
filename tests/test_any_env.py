"""Any environment from the command line: a user's module (``--task module:Env-v0``) and a
fully observable Gymnasium id made partial on the spot (``--hide``, ``--noise``); the run's
config records it, so ``--config`` reruns it; a wrong module, id or mask is a one-line error."""

from __future__ import annotations

import json

import numpy as np
import pytest

from guided_rl.cli import main
from guided_rl.experiments.config import TrainConfig
from guided_rl.experiments.train import make_env

TINY = ["--algo", "trpo", "--set", "n_steps=200", "--n-envs", "2", "--eval-episodes", "1"]


def test_a_users_module_task_trains_guided(tmp_path):
    out = tmp_path / "beacon"
    task = "tests.user_env:user-test/Beacon-v0"
    assert (
        main(
            [
                "train",
                "--task",
                task,
                "--regime",
                "guided",
                "--steps",
                "800",
                *TINY,
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert json.loads((out / "config.json").read_text())["task"] == task
    assert json.loads((out / "summary.json").read_text())["steps"] == 800


def test_hide_makes_a_task_of_a_gymnasium_id_and_config_reruns_it(tmp_path):
    out = tmp_path / "hopper"
    argv = [
        "train",
        "--task",
        "Hopper-v5",
        "--hide",
        "2-6",
        "--regime",
        "guided",
        "--steps",
        "800",
        *TINY,
    ]
    assert main([*argv, "--out", str(out)]) == 0
    config = TrainConfig.load(out / "config.json")
    assert config.hide == "2-6"
    env = make_env(config, "partial")
    obs, info = env.reset(seed=0)
    frame = obs.reshape(5, -1)[0]  # [flag, 11 dims of the view, 3 of the previous action]
    assert frame[0] == 0 and (frame[1 + 2 : 1 + 7] == 0).all() and (frame[1:3] != 0).all()
    full = info["full_obs"].reshape(5, -1)[0]
    assert full[0] == 1 and (full[1 + 2 : 1 + 7] != 0).all()
    again = tmp_path / "again"
    assert main(["train", "--config", str(out / "config.json"), "--out", str(again)]) == 0
    first = np.loadtxt(out / "episodes.csv", delimiter=",", skiprows=1)
    np.testing.assert_array_equal(
        np.loadtxt(again / "episodes.csv", delimiter=",", skiprows=1), first
    )


def test_noise_makes_a_noisy_task(tmp_path):
    config = TrainConfig(task="Pendulum-v1", algo="trpo", regime="guided", noise=0.1)
    obs, info = make_env(config, "partial").reset(seed=0)
    view, full = obs.reshape(5, -1)[0, 1:4], info["full_obs"].reshape(5, -1)[0, 1:4]
    assert not np.allclose(view, full) and np.abs(view - full).max() < 1.0


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--task", "no_such_module:Env-v0"], "cannot import module 'no_such_module'"),
        (
            ["--task", "tests.user_env:user-test/Becon-v0"],
            "registers no env 'user-test/Becon-v0' (did you mean 'user-test/Beacon-v0'?)",
        ),
        (["--task", "Hopper-v5", "--hide", "2-11"], "hidden index 11 is out of range"),
        (["--task", "Hopper-v5", "--hide", "two"], "'two' is not a dim or an inclusive range"),
        (["--task", "Hopper-v5", "--regime", "guided"], 'gives no info["full_obs"]'),
        (["--task", "guided_rl/Hopper-POMDP-v0", "--hide", "1"], "already has a partial view"),
    ],
)
def test_wrong_module_id_or_mask_is_a_one_line_error(tmp_path, capsys, extra, message):
    out = tmp_path / "run"
    assert main(["train", *extra, "--algo", "trpo", "--steps", "800", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not out.exists()
