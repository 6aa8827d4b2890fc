"""Tests of the public partial-view wrappers (guided_rl.wrappers.partial) on plain Gymnasium envs."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from hypothesis import given, settings
from hypothesis import strategies as st

from guided_rl.wrappers.partial import (
    FunctionObservation,
    MaskedObservation,
    NoisyObservation,
    PartialObservation,
    parse_hidden,
)


def _pair(wrapper_factory, env_id="CartPole-v1", seed=0, steps=200):
    """Step a wrapped env and a plain one with the same seed and actions."""
    env = wrapper_factory(gym.make(env_id))
    base = gym.make(env_id)
    env.action_space.seed(seed)
    obs, info = env.reset(seed=seed)
    bobs, _ = base.reset(seed=seed)
    rows = [(obs, info["full_obs"], bobs, 0.0, 0.0, False, False)]
    for _ in range(steps):
        a = env.action_space.sample()
        obs, r, te, tr, info = env.step(a)
        bobs, br, bte, btr, _ = base.step(a)
        assert (r, te, tr) == (br, bte, btr)
        rows.append((obs, info["full_obs"], bobs, r, br, te, tr))
        if te or tr:
            seed += 1
            obs, info = env.reset(seed=seed)
            bobs, _ = base.reset(seed=seed)
            rows.append((obs, info["full_obs"], bobs, 0.0, 0.0, False, False))
    return env, rows


# --------------------------------------------------------------------------- MaskedObservation


def test_masked_hides_exactly_the_mask_and_keeps_base_trajectory():
    env, rows = _pair(lambda e: MaskedObservation(e, hidden=[1, 3]))
    assert isinstance(env, PartialObservation) and isinstance(env, gym.utils.RecordConstructorArgs)
    assert env.hidden_indices == (1, 3)
    for obs, full, bobs, *_ in rows:
        assert np.array_equal(full, bobs)  # full view = the plain env's observation
        assert obs.dtype == full.dtype and obs.shape == full.shape
        assert obs[1] == 0.0 and obs[3] == 0.0
        assert obs[0] == full[0] and obs[2] == full[2]
        assert obs in env.observation_space


def test_masked_ranges_are_inclusive_and_merged():
    env = MaskedObservation(gym.make("Hopper-v5"), hidden=[(2, 6), 9, 4])
    assert env.hidden_indices == (2, 3, 4, 5, 6, 9)
    env = MaskedObservation(gym.make("CartPole-v1"), hidden=2)
    assert env.hidden_indices == (2,)


def test_masked_custom_fill_widens_only_if_needed_and_inner_space_untouched():
    inner = gym.make("Pendulum-v1")  # bounds [-1, 1], [-1, 1], [-8, 8]
    before = (inner.observation_space.low.copy(), inner.observation_space.high.copy())
    env = MaskedObservation(inner, hidden=[0, 2], fill=5.0)
    assert np.array_equal(inner.observation_space.low, before[0])
    assert np.array_equal(inner.observation_space.high, before[1])
    assert env.observation_space.high.tolist() == [5.0, 1.0, 8.0]
    obs, info = env.reset(seed=0)
    assert obs[0] == 5.0 and obs[2] == 5.0 and obs[1] == info["full_obs"][1]
    assert obs in env.observation_space


@pytest.mark.parametrize(
    "hidden, message",
    [
        (
            [4],
            r"hidden index 4 is out of range for an observation of size 4 \(valid indices: 0\.\.3\)",
        ),
        ([(2, 7)], r"hidden index 7 is out of range for an observation of size 4"),
        ([-1], r"hidden index -1 is negative"),
        ([], r"empty mask"),
        ([1.0], r"hidden index 1\.0 is not an int"),
        ([True], r"hidden index True is not an int"),
        ([(3, 1)], r"hidden range \(3, 1\) has start > stop"),
        (["a"], r"hidden index 'a' is not an int"),
    ],
)
def test_masked_bad_mask_raises(hidden, message):
    with pytest.raises(ValueError, match=message):
        MaskedObservation(gym.make("CartPole-v1"), hidden=hidden)


def test_masked_rejects_non_box_space():
    with pytest.raises(ValueError, match="1-D Box observation space"):
        MaskedObservation(gym.make("FrozenLake-v1"), hidden=[0])


@settings(max_examples=50, deadline=None)
@given(
    st.lists(st.integers(min_value=-3, max_value=12), min_size=1, max_size=6), st.integers(1, 10)
)
def test_parse_hidden_property(indices, size):
    if all(0 <= i < size for i in indices):
        assert parse_hidden(indices, size) == tuple(sorted(set(indices)))
    else:
        bad = next(i for i in indices if not 0 <= i < size)
        with pytest.raises(ValueError, match=f"hidden index {bad} "):
            parse_hidden(indices, size)


def test_masked_check_env_and_spec_rebuild():
    env = MaskedObservation(gym.make("CartPole-v1"), hidden=[(0, 1)])
    check_env(env, skip_render_check=True)
    rebuilt = gym.make(gym.envs.registration.EnvSpec.from_json(env.spec.to_json()))
    assert rebuilt.get_wrapper_attr("hidden_indices") == (0, 1)
    o1, i1 = env.reset(seed=2)
    o2, i2 = rebuilt.reset(seed=2)
    assert np.array_equal(o1, o2) and np.array_equal(i1["full_obs"], i2["full_obs"])


# --------------------------------------------------------------------------- FunctionObservation


def _drop_velocities(obs):
    out = obs.copy()
    out[1::2] = 0.0
    return out


def test_function_view_and_base_trajectory():
    env, rows = _pair(lambda e: FunctionObservation(e, _drop_velocities))
    assert env.hidden_indices is None
    for obs, full, bobs, *_ in rows:
        assert np.array_equal(full, bobs)
        assert np.array_equal(obs, _drop_velocities(full))
    check_env(
        FunctionObservation(gym.make("CartPole-v1"), _drop_velocities), skip_render_check=True
    )


@pytest.mark.parametrize(
    "fn, message",
    [
        (lambda o: o[:2].copy(), r"shape and dtype \(4,\) float32, got \(2,\) float32"),
        (lambda o: o.astype(np.float64), r"got \(4,\) float64"),
        (lambda o: list(o), r"got None None \(list\)"),
        (lambda o: o, r"returned its input object"),
    ],
    ids=["shape", "dtype", "not-array", "same-object"],
)
def test_function_mismatch_raises(fn, message):
    env = FunctionObservation(gym.make("CartPole-v1"), fn)
    with pytest.raises(ValueError, match=message):
        env.reset(seed=0)


def test_function_not_callable():
    with pytest.raises(TypeError, match="fn must be callable"):
        FunctionObservation(gym.make("CartPole-v1"), fn=3)


# --------------------------------------------------------------------------- NoisyObservation


def test_noisy_statistics_and_base_trajectory():
    sigma = 0.05
    env, rows = _pair(lambda e: NoisyObservation(e, sigma=sigma), steps=3000)
    diffs = np.array([obs - full for obs, full, *_ in rows], dtype=np.float64)
    for obs, full, bobs, *_ in rows:
        assert np.array_equal(full, bobs)
        assert obs.dtype == full.dtype and obs in env.observation_space
    n = len(diffs)
    assert np.all(np.abs(diffs.mean(axis=0)) < 5 * sigma / math.sqrt(n))
    assert np.allclose(diffs.std(axis=0), sigma, rtol=0.08)
    # drawn independently per step: no correlation between consecutive steps
    lag = np.corrcoef(diffs[:-1, 0], diffs[1:, 0])[0, 1]
    assert abs(lag) < 5 / math.sqrt(n)


def _noise(seed, steps=20):
    env = NoisyObservation(gym.make("Pendulum-v1"), sigma=0.1)
    obs, info = env.reset(seed=seed)
    out = [obs - info["full_obs"]]
    for _ in range(steps):
        obs, *_, info = env.step(np.zeros(1, dtype=np.float32))
        out.append(obs - info["full_obs"])
    return np.array(out)


def test_noisy_same_seed_same_noise_different_seed_different_noise():
    assert np.array_equal(_noise(1), _noise(1))
    assert not np.allclose(_noise(1), _noise(2))


def test_noisy_unseeded_reset_continues_the_stream():
    env = NoisyObservation(gym.make("Pendulum-v1"), sigma=0.1)
    o1, i1 = env.reset(seed=3)
    o2, i2 = env.reset()
    o3, _i3 = env.reset(seed=3)
    assert np.array_equal(o1, o3)
    assert not np.allclose(o2 - i2["full_obs"], o1 - i1["full_obs"])


def test_noisy_space_widened_or_clipped():
    inner = gym.make("Pendulum-v1")
    env = NoisyObservation(inner, sigma=0.5)
    assert np.allclose(env.observation_space.low, inner.observation_space.low - 10.0)
    assert np.allclose(env.observation_space.high, inner.observation_space.high + 10.0)
    assert env.observation_space is not inner.observation_space
    assert inner.observation_space.high.tolist() == [1.0, 1.0, 8.0]  # untouched
    clipped = NoisyObservation(gym.make("Pendulum-v1"), sigma=5.0, widen_bounds=False)
    assert clipped.observation_space == inner.observation_space
    for seed in range(20):
        obs, _ = clipped.reset(seed=seed)
        assert obs in clipped.observation_space
    check_env(NoisyObservation(gym.make("Pendulum-v1"), sigma=0.05), skip_render_check=True)


def test_noisy_per_dim_sigma():
    env = NoisyObservation(gym.make("Pendulum-v1"), sigma=[0.0, 0.1, 0.0])
    obs, info = env.reset(seed=0)
    d = obs - info["full_obs"]
    assert d[0] == 0.0 and d[2] == 0.0 and d[1] != 0.0


@pytest.mark.parametrize(
    "sigma, message",
    [
        (-0.05, r"sigma must be finite and >= 0 \(a standard deviation\), got -0.05"),
        (float("nan"), r"sigma must be finite"),
        ([0.1, 0.2], r"sigma of shape \(2,\) does not broadcast to the observation shape \(3,\)"),
    ],
)
def test_noisy_bad_sigma_raises(sigma, message):
    with pytest.raises(ValueError, match=message):
        NoisyObservation(gym.make("Pendulum-v1"), sigma=sigma)
