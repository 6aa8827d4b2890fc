"""Options that reproduce the original LunarLander-POMDP's quirks for the ablations of
docs/results.md: its y scale (and reward shaping) and a history not cleared at reset."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.box2d.lunar_lander import heuristic

import guided_rl  # noqa: F401
from guided_rl.envs.lunar_lander import ORIGINAL_Y_FACTOR
from guided_rl.wrappers.history import HistoryObservation

LL = "guided_rl/LunarLander-POMDP-v0"


def _heuristic_episode(y_scale: str, seed: int):
    env = gym.make(LL, y_scale=y_scale)
    obs, info = env.reset(seed=seed)
    factor = 1.0 if y_scale == "v3" else 1.0 / ORIGINAL_Y_FACTOR
    ys, blind, rewards, done = [], [], [], False
    while not done:
        full = info["full_obs"][:8].copy()
        full[1] *= factor  # the heuristic is written for v3's y: same actions in both scales
        obs, reward, terminated, truncated, info = env.step(heuristic(env.unwrapped, full))
        ys.append(info["full_obs"][1])
        blind.append(info["blind"])
        rewards.append(reward)
        done = terminated or truncated
    return np.array(ys), np.array(blind), np.array(rewards), terminated


@pytest.mark.parametrize("seed", [0, 3])
def test_original_y_scale_same_flight_other_y_and_shaping(seed):
    y3, blind3, r3, term3 = _heuristic_episode("v3", seed)
    yo, blindo, ro, termo = _heuristic_episode("original", seed)
    assert len(y3) == len(yo) and term3 == termo  # the same flight
    np.testing.assert_allclose(yo, y3 * ORIGINAL_Y_FACTOR, rtol=1e-5, atol=1e-6)
    assert np.array_equal(blind3, blindo) and blind3.any()  # the same band in world terms
    assert r3[-1] == ro[-1] == 100.0  # a landing's +100 is not reshaped
    assert not np.allclose(r3[:-1], ro[:-1])
    assert ro.sum() < r3.sum()  # height weighs less in the original shaping


def test_bad_y_scale_is_an_error():
    with pytest.raises(ValueError, match="y_scale must be 'v3' or 'original'"):
        gym.make(LL, y_scale="v2")


def test_history_kept_across_episodes_when_asked():
    env = HistoryObservation(gym.make("guided_rl/RockSample-4-4-v0"), clear_on_reset=False)
    env.reset(seed=0)
    for _ in range(3):
        last, *_ = env.step(1)
    frames_before = last.reshape(env.length, -1)
    obs, _ = env.reset(seed=1)
    frames = obs.reshape(env.length, -1)
    np.testing.assert_array_equal(frames[1:], frames_before[:-1])  # the old episode behind it
    cleared = HistoryObservation(gym.make("guided_rl/RockSample-4-4-v0"))
    cleared.reset(seed=0)
    for _ in range(3):
        cleared.step(1)
    obs, _ = cleared.reset(seed=1)
    assert not obs.reshape(cleared.length, -1)[1:].any()
