"""No leak: in partial mode and at test time, no frame carries a hidden value; all flags are 0."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import guided_rl
from guided_rl.experiments.config import TrainConfig
from guided_rl.experiments.train import make_test_env

STEPS = 150


def check_episode_frames(task, seed, regime):
    config = TrainConfig(task=task, algo="trpo", regime=regime, steps=1000, seed=seed)
    env = make_test_env(config)
    history = env.env  # Monitor -> HistoryObservation
    hidden = history.get_wrapper_attr("hidden_indices")
    obs, info = env.reset(seed=seed)
    env.action_space.seed(seed)
    real = 1
    blind_seen = 0
    for t in range(STEPS):
        flags, views, _ = history.split_frames(obs)
        _, full_views, _ = history.split_frames(info["full_obs"])
        assert np.all(flags == 0.0), f"{task}: a flag is set at step {t}"
        np.testing.assert_array_equal(obs, info["partial_obs"])
        if hidden:
            assert np.all(views[:, list(hidden)] == 0.0), f"{task}: hidden dims leak at step {t}"
        if task.endswith("LunarLander-POMDP-v0"):
            blind = views[:real, 8] == -1.0
            blind_seen += int(blind[0])
            assert np.all(views[:real][blind, :8] == 0.0), f"{task}: blind frame leaks at {t}"
            assert np.all(np.isin(views[:real, 8], (-1.0, 1.0)))
        if task.endswith("Noisy-LunarLander-v0"):
            # the clean value never shows through the noise
            assert not np.any(views[:real] == full_views[:real]), f"{task}: clean value at {t}"
        action = env.action_space.sample()
        if task.endswith("LunarLander-POMDP-v0") and t % 2:
            action = np.array([-1.0, action[1]], np.float32)  # engine off: fall through the band
        obs, reward, terminated, truncated, info = env.step(action)
        real = min(real + 1, history.length)
        if terminated or truncated:
            obs, info = env.reset()
            real = 1
    return blind_seen


@pytest.mark.parametrize("task", guided_rl.TASK_IDS)
@settings(
    max_examples=3, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(seed=st.integers(0, 2**31 - 1))
def test_partial_histories_never_leak(task, seed):
    blind = check_episode_frames(task, seed, "partial")
    if task.endswith("LunarLander-POMDP-v0"):
        assert blind > 0, "the lander never entered the blind band: the check was vacuous"
    check_episode_frames(task, seed, "guided")  # the test env of a guided run is partial too
