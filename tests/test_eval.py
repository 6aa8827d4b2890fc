"""``grl eval`` and ``guided_rl.load``: a trained run comes back from its folder with its
history wrapper, reproduces its own evaluations, and a run still training loads from its
last checkpoint."""

from __future__ import annotations

import csv
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest

import guided_rl
from guided_rl.cli import main
from guided_rl.experiments.checkpoint import CHECKPOINT_NAME

ROCKSAMPLE = [
    "--task",
    "guided_rl/RockSample-4-4-v0",
    "--algo",
    "trpo",
    "--regime",
    "guided",
    "--set",
    "n_steps=500",
    "--n-envs",
    "2",
    "--eval-episodes",
    "4",
]


def _train(out, steps=3000, *extra):
    argv = ["train", *ROCKSAMPLE, "--steps", str(steps), "--eval-interval", "2000", *extra]
    assert main([*argv, "--out", str(out)]) == 0


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("eval") / "run"
    _train(out)
    return out


def test_eval_reproduces_the_final_evaluation(finished_run, capsys):
    assert main(["eval", str(finished_run), "--episodes", "4"]) == 0
    printed = capsys.readouterr().out
    assert "at step 3000 (model.zip)" in printed and "metric discounted_return" in printed
    logged = pd.read_csv(finished_run / "eval.csv")
    final = logged[logged["step"] == 3000].set_index("policy")
    with open(finished_run / "grl_eval.csv") as f:
        rows = {row["policy"]: row for row in csv.DictReader(f)}
    for policy in ("deterministic", "stochastic"):
        assert float(rows[policy]["mean"]) == final.loc[policy, "mean_discounted_return"]
        assert float(rows[policy]["mean_return"]) == final.loc[policy, "mean_return"]
        assert f"{float(rows[policy]['mean']):.3f} ± " in printed


def test_load_gives_the_model_and_its_test_env(finished_run):
    run = guided_rl.load(finished_run)
    assert run.step == 3000 and run.source == "model.zip"
    env = run.make_env()
    obs, _ = env.reset(seed=0)
    frames = obs.reshape(5, -1)
    assert (frames[:, 0] == 0).all(), "the test view carries flag 0"
    action, _ = run.model.predict(obs, deterministic=True)
    assert env.action_space.contains(int(action))
    full, _ = run.make_env("full").reset(seed=0)
    assert full.reshape(5, -1)[0, 0] == 1.0
    with pytest.raises(ValueError, match="unknown view"):
        run.make_env("sideways")


def test_episode_results_shows_each_step_to_its_hook_before_taking_it(finished_run):
    from guided_rl.experiments.evaluation import episode_results

    run = guided_rl.load(finished_run)
    env = run.make_env()
    seen = []

    def record(episode, obs, info, action):
        expected, _ = run.model.predict(obs, deterministic=True)
        seen.append((episode, int(action), int(expected), isinstance(info, dict), obs.copy()))

    results = episode_results(run.model, env, 3, True, seed=5, on_step=record)
    plain = episode_results(run.model, run.make_env(), 3, True, seed=5)
    assert results == plain, "the hook changes nothing the episodes return"
    assert len(seen) == sum(results["length"])
    assert [e for e, *_ in seen] == [e for e, n in enumerate(results["length"]) for _ in range(n)]
    assert all(action == expected and has_info for _, action, expected, has_info, _ in seen), (
        "the hook gets the observation the action was chosen on, and its info"
    )
    fresh = run.make_env()
    starts = np.cumsum([0, *results["length"][:-1]])  # each episode's first step
    for episode, start in enumerate(starts):
        np.testing.assert_array_equal(seen[start][-1], fresh.reset(seed=5 + episode)[0])


def test_a_run_still_training_loads_from_its_last_checkpoint(tmp_path):
    out = tmp_path / "running"
    argv = [
        sys.executable,
        "-m",
        "guided_rl.cli",
        "train",
        *ROCKSAMPLE,
        "--steps",
        "500000",
        "--checkpoint-interval",
        "2000",
        "--out",
        str(out),
    ]
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 300
        while not (out / CHECKPOINT_NAME).exists():
            assert proc.poll() is None and time.time() < deadline, "no checkpoint was written"
            time.sleep(0.5)
        run = guided_rl.load(out)  # read while the run goes on
        assert run.source == CHECKPOINT_NAME and run.step >= 2000 and run.step % 1000 == 0
        rows = guided_rl.experiments.loading.evaluate_run(run, episodes=2)
        assert [r["policy"] for r in rows] == ["deterministic", "stochastic"]
        assert np.isfinite([r["mean"] for r in rows]).all()
    finally:
        proc.kill()
        proc.wait()


def test_a_folder_of_runs_plays_each_finished_run_once(tmp_path, finished_run, capsys):
    """``grl eval SWEEP`` plays every finished run under it and skips, on a second call, the
    runs already played with the same episodes, view and seed; a run that has not finished
    (no model.zip) is left alone, and a run folder named itself is always played."""
    import shutil

    sweep = tmp_path / "sweep"
    for name in ("a", "b"):
        shutil.copytree(finished_run, sweep / "task" / name, ignore=shutil.ignore_patterns("grl_*"))
    unfinished = sweep / "task" / "c"
    shutil.copytree(finished_run, unfinished, ignore=shutil.ignore_patterns("grl_*", "model.zip"))
    assert main(["eval", str(sweep), "--episodes", "2"]) == 0
    printed = capsys.readouterr().out
    assert printed.count("grl eval: ") == 2 and "already played" not in printed
    assert not (unfinished / "grl_eval.csv").exists()
    played = pd.read_csv(sweep / "task" / "a" / "grl_eval.csv")
    assert list(played["policy"]) == ["deterministic", "stochastic"]
    assert main(["eval", str(sweep), "--episodes", "2"]) == 0
    assert "2 of 2 run(s) already played so" in capsys.readouterr().out
    assert main(["eval", str(sweep), "--episodes", "3"]) == 0  # other episodes: played again
    assert capsys.readouterr().out.count(" 3 episodes from seed") == 2
    assert main(["eval", str(sweep / "task" / "a"), "--episodes", "2"]) == 0
    assert len(pd.read_csv(sweep / "task" / "a" / "grl_eval.csv")) == 6


def test_bad_run_folder_and_episodes_are_one_line_errors(tmp_path, finished_run, capsys):
    assert main(["eval", str(tmp_path)]) == 2
    assert "no run folder (config.json with" in capsys.readouterr().err
    assert main(["eval", str(tmp_path / "missing")]) == 2
    assert "run path does not exist" in capsys.readouterr().err
    # a bad run among good ones: refused before any is played
    (tmp_path / "untrained").mkdir()
    (tmp_path / "untrained" / "config.json").write_bytes(
        (finished_run / "config.json").read_bytes()
    )
    log = finished_run / "grl_eval.csv"
    before = log.read_bytes() if log.exists() else None
    assert main(["eval", str(finished_run), str(tmp_path / "untrained")]) == 2
    assert "has no trained model yet" in capsys.readouterr().err
    assert (log.read_bytes() if log.exists() else None) == before
    assert main(["eval", str(finished_run), "--episodes", "0"]) == 2
    err = capsys.readouterr().err
    assert "--episodes must be a positive integer" in err and err.count("\n") == 1
