import json
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from guided_rl.cli import main
from guided_rl.experiments.config import TrainConfig
from guided_rl.experiments.logging import EPISODE_FIELDS

TINY = {
    "ppo": ["--set", "n_steps=128", "--set", "batch_size=64", "--set", "n_epochs=2"],
    "trpo": ["--set", "n_steps=128"],
    "copos": ["--set", "n_steps=128"],
    "sac": [
        "--set",
        "learning_starts=64",
        "--set",
        "batch_size=32",
        "--set",
        'policy_kwargs={"net_arch": [16, 16]}',
    ],
}


def train(tmp_path, name, task, algo, regime="guided", steps=512, seed=0, extra=()):
    out = tmp_path / name
    argv = [
        "train",
        "--task",
        task,
        "--algo",
        algo,
        "--regime",
        regime,
        "--steps",
        str(steps),
        "--seed",
        str(seed),
        "--out",
        str(out),
        *TINY[algo],
        *extra,
    ]
    assert main(argv) == 0
    return out


@pytest.mark.parametrize(
    "algo, task",
    [
        ("ppo", "guided_rl/RockSample-4-4-v0"),
        ("trpo", "guided_rl/RockSample-4-4-v0"),
        ("sac", "grl-test/ToyBox-v0"),
    ],
)
def test_run_folder_for_each_algorithm(tmp_path, algo, task):
    out = train(tmp_path, algo, task, algo)
    for name in ("config.json", "episodes.csv", "progress.csv", "model.zip", "summary.json"):
        assert (out / name).stat().st_size > 0, name
    episodes = pd.read_csv(out / "episodes.csv")
    assert tuple(episodes.columns) == EPISODE_FIELDS
    assert len(episodes) > 0  # returns really get logged
    assert episodes["step"].is_monotonic_increasing
    assert episodes["p_full"].is_monotonic_decreasing and episodes["p_full"].iloc[0] > 0.9
    assert episodes["full_share"].between(0, 1).all() and episodes["full_share"].iloc[0] > 0.5
    progress = pd.read_csv(out / "progress.csv")
    assert {"step", "p_full", "entropy"} <= set(progress.columns)
    assert progress["entropy"].notna().all()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["last40_return"] == pytest.approx(episodes["return"].tail(40).mean())
    assert summary["last40_discounted_return"] == pytest.approx(
        episodes["discounted_return"].tail(40).mean()
    )
    config = TrainConfig.load(out / "config.json")  # config.json reruns the run
    assert (config.task, config.algo, config.regime) == (task, algo, "guided")


def test_a_run_records_the_code_it_imported(tmp_path):
    """config.json says which checkout the run's code came from and which commit that was,
    and summary.json the code of the session that finished it."""
    import guided_rl
    from guided_rl.experiments.train import code_identity

    out = train(tmp_path, "ppo-code", "guided_rl/RockSample-4-4-v0", "ppo")
    system = json.loads((out / "config.json").read_text())["_meta"]["system"]
    assert system["code_path"] == str(Path(guided_rl.__file__).resolve().parent)
    assert (system["git_commit"], system["git_dirty"]) == code_identity()
    finished = json.loads((out / "summary.json").read_text())["code"]
    assert (finished["git_commit"], finished["git_dirty"]) == code_identity()


def test_code_identity_is_the_commit_and_whether_the_package_differs_from_it(tmp_path):
    from guided_rl.experiments.train import code_identity

    def git(*args):
        subprocess.run(["git", *args], cwd=tmp_path, check=True, capture_output=True)

    package = tmp_path / "pkg"
    package.mkdir()
    (package / "a.py").write_text("x = 1\n")
    assert code_identity(package) == (None, False)  # not a checkout
    git("init", "-q")
    git("add", "pkg/a.py")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "a")
    head = subprocess.run(
        ["git", "rev-parse", "HEAD"], cwd=tmp_path, capture_output=True, text=True
    ).stdout.strip()
    code_identity.cache_clear()
    (package / "new.py").write_text("")  # untracked: not the code of any commit, not dirty
    (tmp_path / "notes.txt").write_text("")  # outside the package
    assert code_identity(package) == (head, False)
    (package / "a.py").write_text("x = 2\n")
    code_identity.cache_clear()
    assert code_identity(package) == (head, True)
    (package / "a.py").write_text("x = 3\n")
    assert code_identity(package) == (head, True)  # once per process: the code at its start


def test_discounted_return_uses_gamma_095(tmp_path):
    out = train(tmp_path, "r", "guided_rl/RockSample-4-4-v0", "trpo", steps=256)
    ep = pd.read_csv(out / "episodes.csv")
    # RockSample pays only at the end of these short random episodes (+10 exit or -100 bump)
    # unless a rock was sampled; check the episodes with a single nonzero terminal reward.
    single = ep[(ep["return"].isin([10.0, -100.0]))]
    assert len(single) > 0
    expected = single["return"] * 0.95 ** (single["length"] - 1)
    # an episode with a sampled rock +10/-10 can also total 10; allow those to differ
    assert (abs(single["discounted_return"] - expected) < 1e-9).mean() > 0.8


@pytest.mark.parametrize(
    "algo, task", [("trpo", "guided_rl/RockSample-4-4-v0"), ("sac", "grl-test/ToyBox-v0")]
)
def test_same_seed_same_episodes(tmp_path, algo, task):
    a = train(tmp_path, "a", task, algo, seed=3)
    b = train(tmp_path, "b", task, algo, seed=3)
    c = train(tmp_path, "c", task, algo, seed=4)
    text = lambda p: (p / "episodes.csv").read_text()  # noqa: E731
    assert text(a) == text(b)
    assert text(a) != text(c)


def test_regimes_full_and_partial_set_p_full(tmp_path):
    full = pd.read_csv(
        train(tmp_path, "f", "guided_rl/RockSample-4-4-v0", "trpo", "full") / "episodes.csv"
    )
    part = pd.read_csv(
        train(tmp_path, "p", "guided_rl/RockSample-4-4-v0", "trpo", "partial") / "episodes.csv"
    )
    assert (full["full_share"] == 1).all() and (full["p_full"] == 1).all()
    assert (part["full_share"] == 0).all() and (part["p_full"] == 0).all()


def test_guided_p_full_reaches_zero_at_mid_training(tmp_path):
    out = train(tmp_path, "g", "guided_rl/RockSample-4-4-v0", "trpo", steps=128 * 8)
    progress = pd.read_csv(out / "progress.csv")
    assert progress["p_full"].tolist() == pytest.approx([1, 0.75, 0.5, 0.25, 0, 0, 0, 0])
    assert progress["full_share"].tolist() == pytest.approx(
        [1, 96 / 128, 64 / 128, 32 / 128, 0, 0, 0, 0]
    )


def test_schedule_end_above_one_leaves_full_samples_to_the_end(tmp_path):
    # the original's budget accounting can stretch the schedule past the run (docs/results.md)
    out = train(
        tmp_path,
        "g2",
        "guided_rl/RockSample-4-4-v0",
        "trpo",
        steps=128 * 8,
        extra=["--schedule-end", "2.0"],
    )
    progress = pd.read_csv(out / "progress.csv")
    assert progress["p_full"].tolist() == pytest.approx([1 - k / 16 for k in range(8)])


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--task", "guided_rl/RockSample-4-4", "--algo", "trpo"], "unknown task"),
        (["--task", "guided_rl/RockSample-4-4-v0", "--algo", "trop"], "did you mean 'trpo'"),
        (
            ["--task", "guided_rl/RockSample-4-4-v0", "--algo", "trpo", "--regime", "guidde"],
            "unknown regime",
        ),
        (
            ["--task", "guided_rl/RockSample-4-4-v0", "--algo", "trpo", "--set", "n_step=5"],
            "no parameter 'n_step'",
        ),
        (["--task", "guided_rl/RockSample-4-4-v0", "--algo", "trpo", "--steps", "-5"], "steps"),
        (
            ["--task", "guided_rl/RockSample-4-4-v0", "--algo", "trpo", "--schedule-end", "0"],
            "schedule_end",
        ),
        (["--task", "guided_rl/RockSample-4-4-v0", "--algo", "sac"], "Box"),
        (
            ["--task", "guided_rl/Hopper-POMDP-v0", "--algo", "trpo", "--env-set", "verison=v4"],
            "no option 'verison' (did you mean 'version'?)",
        ),
        (["--task", "LunarLander-POMDP", "--algo", "trpo"], "'guided_rl/LunarLander-POMDP-v0'"),
        (["--task", "CartPole-v1", "--algo", "trpo", "--regime", "guided"], 'info["full_obs"]'),
    ],
)
def test_bad_input_is_a_clear_error(tmp_path, capsys, argv, message):
    rc = main(["train", *argv, "--out", str(tmp_path / "x")])
    assert rc == 2
    assert message in capsys.readouterr().err


def test_config_typo_is_named(tmp_path, capsys):
    cfg = tmp_path / "c.json"
    cfg.write_text(json.dumps({"task": "guided_rl/RockSample-4-4-v0", "algo": "trpo", "sede": 1}))
    assert main(["train", "--config", str(cfg), "--out", str(tmp_path / "x")]) == 2
    assert "unknown config key 'sede' (did you mean 'seed'?)" in capsys.readouterr().err


def test_closed_pipe_is_not_a_traceback(tmp_path):
    """`grl sweep --dry-run | head -1`: the reader leaves early; grl stops without a traceback."""
    argv = [sys.executable, "-m", "guided_rl.cli", "sweep", "--preset", "table4.5"]
    argv += ["--seeds", "50", "--dry-run", "--no-cost", "--out", str(tmp_path)]  # ~300 kB
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdout.readline().startswith(b"HalfCheetah-POMDP/")
    proc.stdout.close()
    stderr = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 141
    assert "Traceback" not in stderr, stderr


@pytest.mark.parametrize(
    "algo, task", [("trpo", "guided_rl/RockSample-4-4-v0"), ("sac", "grl-test/ToyBox-v0")]
)
def test_trained_policy_is_evaluated_at_the_last_step(tmp_path, algo, task):
    # 384 steps (3 iterations of 128), evaluations every 256: at 256, then the final one.
    extra = ["--eval-interval", "256", "--eval-episodes", "2"]
    out = train(tmp_path, algo, task, algo, steps=384, extra=extra)
    evals = pd.read_csv(out / "eval.csv")
    steps = sorted(set(evals["step"]))
    assert steps[-1] == json.loads((out / "summary.json").read_text())["steps"] == 384
    assert len(steps) == 2 and 256 <= steps[0] < 384
    for _, policies in evals.groupby("step")["policy"]:
        assert sorted(policies) == ["deterministic", "stochastic"]
