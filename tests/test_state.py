"""A privileged state of any shape as a task: partial view [obs, zeros], full view [obs, state]."""

import json

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from guided_rl.cli import main
from guided_rl.wrappers.history import HistoryObservation
from guided_rl.wrappers.state import PrivilegedState


class HiddenCounter(gym.Env):
    """Observation: a coin (Discrete 2); state: the step count and the coin (Box)."""

    observation_space = spaces.Discrete(2)
    action_space = spaces.Discrete(2)
    state_space = spaces.Box(0.0, 10.0, (2,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t, self.coin = 0, int(self.np_random.integers(2))
        return self.coin, {}

    def step(self, action):
        self.t += 1
        self.coin = int(self.np_random.integers(2))
        return self.coin, float(action == self.coin), self.t >= 10, False, {}

    def get_state(self):
        return np.array([self.t, self.coin], np.float32)


def test_partial_view_is_obs_and_zeros_full_view_is_obs_and_state():
    env = PrivilegedState(HiddenCounter())
    obs, info = env.reset(seed=0)
    for t in range(1, 6):
        onehot = np.eye(2, dtype=np.float32)[env.unwrapped.coin]
        np.testing.assert_array_equal(obs, np.concatenate([onehot, [0.0, 0.0]]))
        np.testing.assert_array_equal(
            info["full_obs"], np.concatenate([onehot, env.unwrapped.get_state()])
        )
        assert env.observation_space.contains(obs) and env.observation_space.contains(
            info["full_obs"]
        )
        obs, _, _, _, info = env.step(0)
        assert info["full_obs"][2] == t  # the state the observation does not show
    history = HistoryObservation(PrivilegedState(HiddenCounter()), mode="full")
    obs, info = history.reset(seed=0)
    assert obs.shape == info["partial_obs"].shape


def test_an_env_without_a_state_is_a_one_line_error(tmp_path, capsys):
    with pytest.raises(ValueError, match="get_state"):
        PrivilegedState(gym.make("CartPole-v1"))
    argv = [
        "train",
        "--task",
        "CartPole-v1",
        "--state",
        "--algo",
        "trpo",
        "--out",
        str(tmp_path / "x"),
    ]
    assert main(argv) == 2
    assert "--state on CartPole-v1" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_a_popgym_task_trains_guided_end_to_end(tmp_path):
    pytest.importorskip("popgym", reason="the popgym extra (pip install 'guided-rl[popgym]')")
    out = tmp_path / "pop"
    argv = [
        "train", "--task", "popgym:popgym-RepeatPreviousEasy-v0", "--state", "--algo", "trpo",
        "--regime", "guided", "--steps", "512", "--set", "n_steps=128", "--no-progress",
        "--out", str(out),
    ]  # fmt: skip
    assert main(argv) == 0
    config = json.loads((out / "config.json").read_text())
    assert config["state"] is True and config["task"] == "popgym:popgym-RepeatPreviousEasy-v0"
    import pandas as pd

    progress = pd.read_csv(out / "progress.csv")
    assert progress["full_share"].iloc[0] == 1 and progress["full_share"].iloc[-1] == 0
