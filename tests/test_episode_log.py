"""``episodes.csv`` holds the task's own episode returns for every algorithm grl builds: what
``Monitor`` (the outermost wrapper of each training env) saw, whatever the algorithm trains on
(PPO trains on scaled rewards, docs/baselines.md)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from guided_rl.experiments.config import TrainConfig
from guided_rl.experiments.logging import RunLogger
from guided_rl.experiments.train import build

SMALL = {
    "copos": {"n_steps": 128},
    "trpo": {"n_steps": 128},
    "ppo": {"n_steps": 128, "batch_size": 64, "n_epochs": 2},
    "recurrentppo": {"n_steps": 128, "batch_size": 64, "n_epochs": 1},
    "sac": {"learning_starts": 200, "batch_size": 32},
}


@pytest.mark.parametrize("algo", sorted(SMALL))
def test_logged_returns_are_the_tasks_returns(tmp_path, algo):
    config = TrainConfig(
        task="guided_rl/Hopper-POMDP-v0",
        algo=algo,
        regime="guided",
        steps=512,
        seed=1,
        n_envs=2,
        algo_kwargs=SMALL[algo],
    )
    venv, model, guidance, _, _ = build(config)
    model.learn(config.steps, callback=[guidance, RunLogger(tmp_path, lambda: 0.0)])
    logged = pd.read_csv(tmp_path / "episodes.csv")
    returns = np.concatenate(venv.env_method("get_episode_rewards"))
    lengths = np.concatenate(venv.env_method("get_episode_lengths"))
    assert len(logged) == len(returns) >= 10
    # Monitor rounds to 6 decimals; the order across envs differs, so compare sorted
    np.testing.assert_allclose(np.sort(logged["return"]), np.sort(returns), atol=1e-5)
    assert sorted(logged["length"]) == sorted(lengths)
